"""Constraints: holonomic equations C(q, t) = 0 between markers or on coordinates, enforced
with Lagrange multipliers (the C_q^T lambda term of the equations of motion).

Units: the residual is in the units of what it constrains (m, rad).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .bodies import Body, Marker, RigidBody2D
from .timefunction import TimeFunction, constant


class Constraint:
    """Holonomic constraint C(q, t) = 0 of ``neq`` equations on a few bodies.

    Implementations give the residual and its Jacobian blocks on their bodies; the default
    :meth:`hessian` differentiates ``C_q^T lambda`` by central differences over the
    constraint's own coordinates, exact ones override it.
    """

    neq: int = 0
    name: str = ""
    row: int = -1  # first global row, set by System.assemble
    #: the Jacobian does not depend on q or t (and the Hessian is zero): System caches it
    constant_jacobian: bool = False

    def bodies(self) -> list[Body]:
        raise NotImplementedError

    def residual(self, qs: list[np.ndarray], t: float) -> np.ndarray:
        raise NotImplementedError

    def jacobian(self, qs, t) -> list[np.ndarray]:
        """One (neq x ndof_b) block per body of :meth:`bodies`."""
        raise NotImplementedError

    def dt(self, qs, t) -> np.ndarray:
        """Partial time derivative dC/dt (zero for scleronomic constraints)."""
        return np.zeros(self.neq)

    def dtt(self, qs, t) -> np.ndarray:
        return np.zeros(self.neq)

    def hessian(self, qs, t, lam) -> list[tuple[int, int, np.ndarray]]:
        """Blocks (i, j, d(J_i^T lam)/d q_j) over body indices of :meth:`bodies`."""
        out = []
        for j, qj in enumerate(qs):
            n = len(qj)
            cols = []
            for k in range(n):
                eps = 1e-7 * max(1.0, abs(qj[k]))
                qp = [q.copy() for q in qs]
                qm = [q.copy() for q in qs]
                qp[j][k] += eps
                qm[j][k] -= eps
                Jp, Jm = self.jacobian(qp, t), self.jacobian(qm, t)
                cols.append([(Jp[i].T @ lam - Jm[i].T @ lam) / (2 * eps) for i in range(len(qs))])
            for i in range(len(qs)):
                out.append((i, j, np.stack([c[i] for c in cols], axis=1)))
        return out


class PointConstraint(Constraint):
    """Two markers coincide (a revolute joint), or one marker stays at a ground point
    (``b`` on the ground): C = p_a - p_b, 2 equations."""

    neq = 2

    def __init__(self, a: Marker, b: Marker, name: str = "pin"):
        if a.body is None:
            a, b = b, a
        if a.body is None:
            raise ValueError(f"constraint '{name}': at least one marker must be on a body")
        self.a, self.b, self.name = a, b, name

    def bodies(self):
        return [m.body for m in (self.a, self.b) if m.body is not None]

    def _p(self, m: Marker, q):
        return m.body.point(q, m.local) if m.body is not None else m.local

    def residual(self, qs, t):
        pb = self._p(self.b, qs[1]) if self.b.body is not None else self.b.local
        return self._p(self.a, qs[0]) - pb

    def jacobian(self, qs, t):
        out = [self.a.body.point_jacobian(qs[0], self.a.local)]
        if self.b.body is not None:
            out.append(-self.b.body.point_jacobian(qs[1], self.b.local))
        return out

    def hessian(self, qs, t, lam):
        out = [(0, 0, self.a.body.point_hessian(qs[0], self.a.local, lam))]
        if self.b.body is not None:
            out.append((1, 1, self.b.body.point_hessian(qs[1], self.b.local, -lam)))
        return out


class PrismaticJoint(Constraint):
    """Marker b slides along the line through marker a with direction ``axis`` (in a's body
    frame, or world when a is ground); relative rotation locked. 2 equations:
    C1 = n_a . (p_b - p_a) (n_a the axis normal), C2 = theta_b - theta_a - (initial value).
    Rigid bodies only."""

    neq = 2

    def __init__(self, a: Marker, b: Marker, axis: Sequence[float], name: str = "prismatic"):
        if b.body is None:
            raise ValueError(f"constraint '{name}': the sliding marker b must be on a body")
        ax = np.asarray(axis, float)
        ax = ax / np.linalg.norm(ax)
        self.a, self.b, self.name = a, b, name
        self.normal = np.array([-ax[1], ax[0]])
        ta = a.body.q0[2] if a.body is not None else 0.0
        self.dtheta0 = b.body.q0[2] - ta

    def bodies(self):
        return [m.body for m in (self.a, self.b) if m.body is not None]

    def _split(self, qs):
        if self.a.body is None:
            return None, qs[0]
        return qs[0], qs[1]

    def residual(self, qs, t):
        qa, qb = self._split(qs)
        pb = self.b.body.point(qb, self.b.local)
        if qa is None:
            pa, n, ta = self.a.local, self.normal, 0.0
        else:
            pa = self.a.body.point(qa, self.a.local)
            n, ta = RigidBody2D._rot(qa[2]) @ self.normal, qa[2]
        return np.array([n @ (pb - pa), qb[2] - ta - self.dtheta0])

    def jacobian(self, qs, t):
        qa, qb = self._split(qs)
        Jb = self.b.body.point_jacobian(qb, self.b.local)
        pb = self.b.body.point(qb, self.b.local)
        if qa is None:
            n = self.normal
            blk_b = np.vstack([n @ Jb, [0.0, 0.0, 1.0]])
            return [blk_b]
        A = RigidBody2D._rot(qa[2])
        n = A @ self.normal
        dn = np.array([-n[1], n[0]])
        pa = self.a.body.point(qa, self.a.local)
        Ja = self.a.body.point_jacobian(qa, self.a.local)
        row_a = -(n @ Ja)
        row_a[2] += dn @ (pb - pa)
        blk_a = np.vstack([row_a, [0.0, 0.0, -1.0]])
        blk_b = np.vstack([n @ Jb, [0.0, 0.0, 1.0]])
        return [blk_a, blk_b]


class CoordinateConstraint(Constraint):
    """One coordinate of a body follows a time function: q_i = f(t) (a locked coordinate is a
    constant f; ``theta = omega t`` or a piston stroke x(t) are others). 1 equation."""

    neq = 1
    constant_jacobian = True

    def __init__(
        self, body: Body, index: int, f: TimeFunction | None = None, name: str = "coordinate"
    ):
        if not 0 <= index < body.ndof:
            raise ValueError(
                f"constraint '{name}': coordinate {index} outside body "
                f"'{body.name}' (ndof {body.ndof})"
            )
        self.body, self.index, self.name = body, index, name
        self.f = f if f is not None else constant(float(body.q0[index]))

    def bodies(self):
        return [self.body]

    def residual(self, qs, t):
        return np.array([qs[0][self.index] - self.f(t)])

    def jacobian(self, qs, t):
        J = np.zeros((1, self.body.ndof))
        J[0, self.index] = 1.0
        return [J]

    def dt(self, qs, t):
        return np.array([-self.f.d1(t)])

    def dtt(self, qs, t):
        return np.array([-self.f.d2(t)])

    def hessian(self, qs, t, lam):
        return []
