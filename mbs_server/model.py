"""The multibody model: bodies, markers, constraints, force elements, loads and FSI surfaces.

The vocabulary follows Exudyn/HOTINT: a **body** owns generalized coordinates; a **marker** is
a point on a body (or on the ground) where something attaches; **constraints** (with Lagrange
multipliers), **force elements** and **loads** act through markers; a **surface** is a
polyline on a body across which the fluid acts. :class:`System` assembles everything into the
index-3 DAE of the paper's eq. 1-3,

    M q'' + C_q^T lambda = Q(q, q', t),        C(q, t) = 0,

with sparse matrices (scipy.sparse), so that flexible bodies (ANCF beams, plane-stress
elements) drop in by implementing the :class:`Body` interface.

Units: SI. In 2D every mass, force and inertia is per unit depth (kg/m, N/m, kg m^2/m).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

DENSE_LIMIT = 64  # unknowns (coordinates + constraint equations) below which matrices are dense

# ============================================================================================
# time functions (prescribed motion, loads)
# ============================================================================================


@dataclass(frozen=True)
class TimeFunction:
    """f(t) = offset + rate t + amplitude sin(omega t + phase), with its two derivatives."""

    offset: float = 0.0
    rate: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0

    def __call__(self, t: float) -> float:
        return self.offset + self.rate * t + self.amplitude * np.sin(self.omega * t + self.phase)

    def d1(self, t: float) -> float:
        return self.rate + self.amplitude * self.omega * np.cos(self.omega * t + self.phase)

    def d2(self, t: float) -> float:
        return -self.amplitude * self.omega**2 * np.sin(self.omega * t + self.phase)


def constant(value: float) -> TimeFunction:
    return TimeFunction(offset=value)


# ============================================================================================
# bodies
# ============================================================================================


class Body:
    """Interface of a body: ``ndof`` coordinates, a constant mass matrix, point kinematics.

    ``q`` and ``v`` passed to the methods are the body's own slices of the global vectors.
    """

    ndof: int = 0
    name: str = ""
    offset: int = -1  # first global coordinate, set by System.assemble
    #: flexible bodies (many coordinates) set this and also provide
    #: ``point_jacobian_sparse(q, s)`` and ``point_velocity_jacobian_q_sparse(q, v, s)``
    #: ((2n x ndof) CSR, rows x0, y0, x1, ...); System's surface paths then stay sparse
    sparse_kinematics: bool = False

    def mass_matrix(self) -> np.ndarray | sp.spmatrix:
        raise NotImplementedError

    def gravity_forces(self, g: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def translation(self, d: Sequence[float]) -> np.ndarray:
        """The coordinate increment that moves every material point by ``d`` (m)."""
        raise NotImplementedError

    def centre_of_mass(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass (m) at coordinates ``q``: with the constant consistent mass matrix
        M and the translation fields t_x, t_y, c_i = t_i^T M q / t_i^T M t_i, since
        t^T M q = int rho (N t) . (N q) dV = int rho x dV and t^T M t = the mass."""
        w = getattr(self, "_com_weights", None)
        if w is None:
            M = self.mass_matrix()
            t = np.stack([self.translation((1.0, 0.0)), self.translation((0.0, 1.0))])
            w = np.stack([M @ t[0], M @ t[1]])
            w /= np.einsum("ij,ij->i", w, t)[:, None]
            self._com_weights = w
        return w @ np.asarray(q, float)

    def internal_forces(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Elastic and damping forces on the right-hand side (None for a rigid body)."""
        return None

    def internal_tangents(self, q, v):
        """(K, D) = (-d f_int / d q, -d f_int / d v), or None."""
        return None

    def point(self, q: np.ndarray, s: np.ndarray) -> np.ndarray:
        """World position of material point ``s`` (shape (2,) or (n, 2))."""
        raise NotImplementedError

    def point_velocity(self, q, v, s) -> np.ndarray:
        raise NotImplementedError

    def point_jacobian(self, q, s) -> np.ndarray:
        """d point / d q: shape (2, ndof) for one point, (n, 2, ndof) for n points."""
        raise NotImplementedError

    def point_hessian(self, q, s, w) -> np.ndarray:
        """d (J(q)^T w) / d q for a fixed vector w at point s (ndof x ndof); ``s`` and ``w``
        may be (n, 2) arrays, the result then being the sum over the points."""
        raise NotImplementedError

    def point_velocity_jacobian_q(self, q, v, s) -> np.ndarray:
        """d point_velocity / d q (same shapes as point_jacobian)."""
        raise NotImplementedError


class RigidBody2D(Body):
    """Planar rigid body; coordinates (x, y, theta) of its centre of mass, m, m, rad.

    Parameters
    ----------
    mass : kg (per unit depth: kg/m)
    inertia : moment of inertia about the centre of mass, kg m^2 (per depth: kg m^2/m)
    q0, v0 : initial (x, y, theta) and (vx, vy, omega)
    """

    ndof = 3

    def __init__(self, name: str, mass: float, inertia: float, q0: Sequence[float],
                 v0: Sequence[float] = (0.0, 0.0, 0.0)):
        if not mass > 0 or not inertia > 0:
            raise ValueError(f"body '{name}': mass and inertia must be > 0")
        self.name = name
        self.mass = float(mass)
        self.inertia = float(inertia)
        self.q0 = np.array(q0, dtype=float)
        self.v0 = np.array(v0, dtype=float)

    def mass_matrix(self):
        return np.diag([self.mass, self.mass, self.inertia])

    def gravity_forces(self, g):
        return np.array([self.mass * g[0], self.mass * g[1], 0.0])

    def translation(self, d):
        return np.array([d[0], d[1], 0.0])

    def centre_of_mass(self, q):
        return np.asarray(q[:2], float)

    @staticmethod
    def _rot(theta):
        c, s = np.cos(theta), np.sin(theta)
        return np.array([[c, -s], [s, c]])

    def point(self, q, s):
        return q[:2] + np.asarray(s) @ self._rot(q[2]).T

    def point_velocity(self, q, v, s):
        r = np.asarray(s) @ self._rot(q[2]).T  # A s
        return v[:2] + v[2] * np.stack([-r[..., 1], r[..., 0]], axis=-1)

    def point_jacobian(self, q, s):
        r = np.asarray(s) @ self._rot(q[2]).T
        dA = np.stack([-r[..., 1], r[..., 0]], axis=-1)  # dA/dtheta s = e_z x (A s)
        shape = r.shape[:-1] + (2, 3)
        J = np.zeros(shape)
        J[..., 0, 0] = 1.0
        J[..., 1, 1] = 1.0
        J[..., :, 2] = dA
        return J

    def point_hessian(self, q, s, w):
        r = np.asarray(s) @ self._rot(q[2]).T  # d2(A s)/dtheta2 = -A s
        H = np.zeros((3, 3))
        H[2, 2] = -np.sum(np.asarray(w) * r)
        return H

    def point_velocity_jacobian_q(self, q, v, s):
        r = np.asarray(s) @ self._rot(q[2]).T
        shape = r.shape[:-1] + (2, 3)
        J = np.zeros(shape)
        J[..., :, 2] = -v[2] * r  # d/dtheta (omega e_z x A s) = -omega A s
        return J


# ============================================================================================
# markers
# ============================================================================================


@dataclass
class Marker:
    """A point: on ``body`` at material coordinates ``local``, or on the ground (body None)
    at world coordinates ``local``."""

    body: Body | None
    local: np.ndarray

    def __post_init__(self):
        self.local = np.asarray(self.local, dtype=float)


# ============================================================================================
# constraints
# ============================================================================================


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

    def __init__(self, body: Body, index: int, f: TimeFunction | None = None,
                 name: str = "coordinate"):
        if not 0 <= index < body.ndof:
            raise ValueError(f"constraint '{name}': coordinate {index} outside body "
                             f"'{body.name}' (ndof {body.ndof})")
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


# ============================================================================================
# force elements and loads
# ============================================================================================


class ForceElement:
    """Generalized forces Q on a few bodies; tangents by central differences unless given."""

    name: str = ""

    def bodies(self) -> list[Body]:
        raise NotImplementedError

    def forces(self, qs, vs, t) -> list[np.ndarray]:
        raise NotImplementedError

    def tangents(self, qs, vs, t) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
        """Blocks (i, j, K_ij, D_ij) with K = -dQ_i/dq_j and D = -dQ_i/dv_j."""
        out = []
        for j in range(len(qs)):
            n = len(qs[j])
            Kc, Dc = [], []
            for k in range(n):
                for which, store in ((0, Kc), (1, Dc)):
                    base = qs if which == 0 else vs
                    eps = 1e-7 * max(1.0, abs(base[j][k]))
                    p = [x.copy() for x in base]
                    m = [x.copy() for x in base]
                    p[j][k] += eps
                    m[j][k] -= eps
                    fp = self.forces(p, vs, t) if which == 0 else self.forces(qs, p, t)
                    fm = self.forces(m, vs, t) if which == 0 else self.forces(qs, m, t)
                    store.append([-(fp[i] - fm[i]) / (2 * eps) for i in range(len(qs))])
            for i in range(len(qs)):
                out.append((i, j, np.stack([c[i] for c in Kc], axis=1),
                            np.stack([c[i] for c in Dc], axis=1)))
        return out


class SpringDamper(ForceElement):
    """Linear spring-damper between two markers, acting along the line joining them:
    tension = k (L - L0) + c dL/dt; k in N/m and c in N s/m (per unit depth in 2D: N/m^2,
    N s/m^2). ``rest_length`` defaults to the initial distance."""

    def __init__(self, a: Marker, b: Marker, stiffness: float, damping: float = 0.0,
                 rest_length: float | None = None, name: str = "spring"):
        if a.body is None and b.body is None:
            raise ValueError(f"spring '{name}': at least one marker must be on a body")
        self.a, self.b, self.k, self.c, self.name = a, b, float(stiffness), float(damping), name
        if rest_length is None:
            pa = a.body.point(a.body.q0, a.local) if a.body else a.local
            pb = b.body.point(b.body.q0, b.local) if b.body else b.local
            rest_length = float(np.linalg.norm(pb - pa))
        self.L0 = rest_length

    def bodies(self):
        return [m.body for m in (self.a, self.b) if m.body is not None]

    def _state(self, m: Marker, it):
        if m.body is None:
            return m.local, np.zeros(2)
        q, v = next(it)
        return m.body.point(q, m.local), m.body.point_velocity(q, v, m.local)

    def forces(self, qs, vs, t):
        it = iter(zip(qs, vs, strict=True))
        pa, va = self._state(self.a, it)
        pb, vb = self._state(self.b, it)
        d = pb - pa
        L = float(np.linalg.norm(d))
        e = d / L if L > 0 else np.zeros(2)
        tension = self.k * (L - self.L0) + self.c * float(e @ (vb - va))
        out, k = [], 0
        for m, sign in ((self.a, 1.0), (self.b, -1.0)):
            if m.body is None:
                continue
            J = m.body.point_jacobian(qs[k], m.local)
            out.append(J.T @ (sign * tension * e))
            k += 1
        return out


class Load(ForceElement):
    """A force (N, per depth N/m) at a marker and/or a torque (N m, per depth N) on a rigid
    body, each a vector of time functions."""

    def __init__(self, marker: Marker, force: Sequence[TimeFunction] = (),
                 torque: TimeFunction | None = None, name: str = "load"):
        if marker.body is None:
            raise ValueError(f"load '{name}' must act on a body")
        self.m, self.force, self.torque, self.name = marker, tuple(force), torque, name

    def bodies(self):
        return [self.m.body]

    def forces(self, qs, vs, t):
        Q = np.zeros(self.m.body.ndof)
        if self.force:
            F = np.array([f(t) for f in self.force])
            Q += self.m.body.point_jacobian(qs[0], self.m.local).T @ F
        if self.torque is not None:
            Q[2] += self.torque(t)
        return [Q]

    def tangents(self, qs, vs, t):
        if not self.force:
            return []
        F = np.array([f(t) for f in self.force])
        H = self.m.body.point_hessian(qs[0], self.m.local, F)
        if sp.issparse(H):
            return [(0, 0, -H, sp.csr_matrix(H.shape))]
        return [(0, 0, -H, np.zeros_like(H))]


# ============================================================================================
# FSI surfaces
# ============================================================================================


class Surface:
    """A polyline on a body across which the fluid acts (the paper's surface mesh in 2D).

    ``points`` are material coordinates (for a rigid body: relative to its centre of mass,
    in the body frame at theta = 0). ``closed`` joins the last node to the first.
    """

    def __init__(self, name: str, body: Body, points: np.ndarray, closed: bool = True):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"surface '{name}': points must be an (n >= 2, 2) array")
        self.name, self.body, self.points, self.closed = name, body, pts, bool(closed)
        self.node_offset = -1  # first global surface node, set by System.assemble

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    def segments(self) -> np.ndarray:
        i = np.arange(self.n_nodes)
        seg = np.stack([i[:-1], i[1:]], axis=1)
        if self.closed:
            seg = np.vstack([seg, [self.n_nodes - 1, 0]])
        return seg


def circle_points(radius: float, n: int) -> np.ndarray:
    """n nodes on a circle, counter-clockwise from angle 0 (m)."""
    phi = 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


# ============================================================================================
# the system
# ============================================================================================


@dataclass
class FluidLoad:
    """Nodal fluid forces held by the system for the current step, with their optional
    linearisation: f(v_nodes) = f0 + D (v_nodes - v_ref) (D sparse, 2N x 2N).

    Treat it as immutable once it is the system's ``fluid``: small systems derive a dense D
    from it and keep results for the last (q, v); a new load is a new FluidLoad."""

    f0: np.ndarray
    D: sp.csr_matrix | None = None
    v_ref: np.ndarray | None = None
    #: the same linearisation as FORCES blocks (rows, cols, dfdv (K, 2, 2)): small (dense)
    #: systems use it directly, without building a sparse matrix every step
    blocks: tuple | None = None
    #: D as a dense (2N, 2N) array, made by small (dense) systems when first needed
    dense: np.ndarray | None = None


class System:
    """Assembles bodies, constraints, forces and surfaces into the global DAE."""

    def __init__(self, gravity: Sequence[float] = (0.0, 0.0)):
        self.gravity = np.asarray(gravity, dtype=float)
        self.bodies: list[Body] = []
        self.constraints: list[Constraint] = []
        self.force_elements: list[ForceElement] = []
        self.surfaces: list[Surface] = []
        self.fluid: FluidLoad | None = None
        self.assembled = False

    def add(self, item):
        if isinstance(item, Body):
            if any(b.name == item.name for b in self.bodies):
                raise ValueError(f"two bodies named '{item.name}'")
            self.bodies.append(item)
        elif isinstance(item, Constraint):
            self.constraints.append(item)
        elif isinstance(item, ForceElement):
            self.force_elements.append(item)
        elif isinstance(item, Surface):
            self.surfaces.append(item)
        else:
            raise TypeError(f"cannot add {type(item).__name__} to a System")
        self.assembled = False
        return item

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    # -- assembly -----------------------------------------------------------------------------
    def assemble(self) -> None:
        off = 0
        for b in self.bodies:
            b.offset = off
            off += b.ndof
        self.n_q = off
        row = 0
        for c in self.constraints:
            c.row = row
            row += c.neq
        self.n_c = row
        node = 0
        for s in self.surfaces:
            s.node_offset = node
            node += s.n_nodes
        self.n_nodes = node
        # small systems use dense matrices (scipy.sparse overhead dominates below ~64
        # unknowns); large ones (flexible bodies) stay sparse throughout
        self.dense = self.n_q + self.n_c <= DENSE_LIMIT
        blocks = [sp.csr_matrix(b.mass_matrix()) for b in self.bodies]
        M = sp.block_diag(blocks, format="csr") if blocks else sp.csr_matrix((0, 0))
        self.M = M.toarray() if self.dense else M
        self.Q_gravity = np.concatenate([b.gravity_forces(self.gravity) for b in self.bodies]) \
            if self.bodies else np.zeros(0)
        self._cq_const = None  # C_q, once known to be constant
        self._fcache = None  # dense fluid load at the last (q, v): see _fluid_dense
        self.assembled = True

    def q0(self) -> np.ndarray:
        return np.concatenate([b.q0 for b in self.bodies])

    def v0(self) -> np.ndarray:
        return np.concatenate([b.v0 for b in self.bodies])

    def _sl(self, b: Body) -> slice:
        return slice(b.offset, b.offset + b.ndof)

    # -- constraints --------------------------------------------------------------------------
    def constraint_residual(self, q, t) -> np.ndarray:
        out = np.empty(self.n_c)
        for c in self.constraints:
            out[c.row:c.row + c.neq] = c.residual([q[self._sl(b)] for b in c.bodies()], t)
        return out

    def constraint_jacobian(self, q, t) -> sp.csr_matrix:
        """C_q (dense or CSR, as the system is). Do not modify it: when every constraint has
        a constant Jacobian the same (read-only) matrix is returned every time."""
        if self._cq_const is not None:
            return self._cq_const
        Cq = self._constraint_jacobian(q, t)
        if self.constraints and all(c.constant_jacobian for c in self.constraints):
            if self.dense:
                Cq.flags.writeable = False
            self._cq_const = Cq
        return Cq

    def _constraint_jacobian(self, q, t):
        rows, cols, vals = [], [], []
        for c in self.constraints:
            bodies = c.bodies()
            for b, blk in zip(bodies, c.jacobian([q[self._sl(b)] for b in bodies], t),
                              strict=True):
                r, k = np.nonzero(blk) if blk.size else ([], [])
                rows.append(c.row + r)
                cols.append(b.offset + k)
                vals.append(blk[r, k])
        return self._mat(rows, cols, vals, (self.n_c, self.n_q))

    def constraint_dt(self, q, t) -> np.ndarray:
        out = np.zeros(self.n_c)
        for c in self.constraints:
            out[c.row:c.row + c.neq] = c.dt([q[self._sl(b)] for b in c.bodies()], t)
        return out

    def constraint_hessian(self, q, t, lam) -> sp.csr_matrix:
        """d (C_q^T lambda) / d q."""
        rows, cols, vals = [], [], []
        for c in self.constraints:
            bodies = c.bodies()
            for i, j, blk in c.hessian([q[self._sl(b)] for b in bodies], t,
                                       lam[c.row:c.row + c.neq]):
                _add_block(rows, cols, vals, bodies[i].offset, bodies[j].offset, blk)
        return self._mat(rows, cols, vals, (self.n_q, self.n_q))

    def constraint_accel_rhs(self, q, v, t) -> np.ndarray:
        """gamma with C_q q'' = gamma: -(d/dt)(C_q v + C_t) at q'' = 0 (central differences)."""
        eps = 1e-6 * max(1.0, float(np.max(np.abs(v))) if len(v) else 1.0)
        h = eps / (float(np.max(np.abs(v))) + 1.0)

        def g(s):
            qs, ts = q + s * v, t + s
            return self.constraint_jacobian(qs, ts) @ v + self.constraint_dt(qs, ts)

        return -(g(h) - g(-h)) / (2 * h)

    # -- forces -------------------------------------------------------------------------------
    def forces(self, q, v, t) -> np.ndarray:
        """Q(q, v, t): gravity, internal, force elements, loads and the fluid."""
        Q = self.Q_gravity.copy()
        for b in self.bodies:
            f = b.internal_forces(q[self._sl(b)], v[self._sl(b)])
            if f is not None:
                Q[self._sl(b)] += f
        for fe in self.force_elements:
            bodies = fe.bodies()
            fs = fe.forces([q[self._sl(b)] for b in bodies], [v[self._sl(b)] for b in bodies], t)
            for b, f in zip(bodies, fs, strict=True):
                Q[self._sl(b)] += f
        if self.fluid is not None:
            Q += self.fluid_generalized(q, v)
        return Q

    def force_tangents(self, q, v, t) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """K = -dQ/dq and D = -dQ/dv (sparse)."""
        rk, ck, vk, rd, cd, vd = [], [], [], [], [], []
        for b in self.bodies:
            tg = b.internal_tangents(q[self._sl(b)], v[self._sl(b)])
            if tg is not None:
                _add_block(rk, ck, vk, b.offset, b.offset, tg[0])
                _add_block(rd, cd, vd, b.offset, b.offset, tg[1])
        for fe in self.force_elements:
            bodies = fe.bodies()
            for i, j, K, D in fe.tangents([q[self._sl(b)] for b in bodies],
                                          [v[self._sl(b)] for b in bodies], t):
                _add_block(rk, ck, vk, bodies[i].offset, bodies[j].offset, K)
                _add_block(rd, cd, vd, bodies[i].offset, bodies[j].offset, D)
        K = self._mat(rk, ck, vk, (self.n_q, self.n_q))
        D = self._mat(rd, cd, vd, (self.n_q, self.n_q))
        if self.fluid is not None:
            Kf, Df = self.fluid_tangents(q, v)
            K, D = K + Kf, D + Df
        return K, D

    # -- surfaces -----------------------------------------------------------------------------
    def surface_nodes(self, q) -> np.ndarray:
        out = np.empty((self.n_nodes, 2))
        for s in self.surfaces:
            out[s.node_offset:s.node_offset + s.n_nodes] = s.body.point(q[self._sl(s.body)],
                                                                        s.points)
        return out

    def surface_velocities(self, q, v) -> np.ndarray:
        out = np.empty((self.n_nodes, 2))
        for s in self.surfaces:
            sl = self._sl(s.body)
            out[s.node_offset:s.node_offset + s.n_nodes] = s.body.point_velocity(q[sl], v[sl],
                                                                                 s.points)
        return out

    def surface_segments(self) -> np.ndarray:
        if not self.surfaces:
            return np.zeros((0, 2), np.int64)
        return np.vstack([s.segments() + s.node_offset for s in self.surfaces])

    def node_offsets(self) -> np.ndarray:
        return np.array([s.node_offset for s in self.surfaces] + [self.n_nodes], np.int64)

    def surface_jacobian(self, q) -> sp.csr_matrix:
        """d (surface node positions, flattened 2N) / d q."""
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            if getattr(s.body, "sparse_kinematics", False):  # flexible bodies
                Js = s.body.point_jacobian_sparse(q[self._sl(s.body)], s.points).tocoo()
                rows.append(2 * s.node_offset + Js.row.astype(np.int64))
                cols.append(s.body.offset + Js.col.astype(np.int64))
                vals.append(Js.data)
                continue
            J = s.body.point_jacobian(q[self._sl(s.body)], s.points)  # (n, 2, ndof)
            n, _, nd = J.shape
            r = (2 * (s.node_offset + np.arange(n)))[:, None, None] + np.arange(2)[None, :, None]
            c = s.body.offset + np.arange(nd)[None, None, :]
            rows.append(np.broadcast_to(r, J.shape).ravel())
            cols.append(np.broadcast_to(c, J.shape).ravel())
            vals.append(J.ravel())
        return self._mat(rows, cols, vals, (2 * self.n_nodes, self.n_q))

    def _fluid_dense(self, q, v):
        """Small (dense) systems: the node Jacobian Jn (2N, n_q), the node velocities and
        forces (N, 2) and the dense linearisation D_f (2N, 2N) or None, at (q, v). Kept for
        the last point, since the forces and their tangents are asked for at the same one."""
        fl = self.fluid
        c = self._fcache
        if c is not None and c[0] is fl and np.array_equal(c[1], q) and np.array_equal(c[2], v):
            return c[3]
        if fl.dense is None and (fl.blocks is not None or fl.D is not None):
            n2 = 2 * self.n_nodes
            if fl.blocks is not None:
                r, c, vals = _block_entries(*fl.blocks)
                fl.dense = np.bincount(r * n2 + c, weights=vals,
                                       minlength=n2 * n2).reshape(n2, n2)
            else:
                fl.dense = fl.D.toarray()
        Jn = self._node_jacobians(q).reshape(2 * self.n_nodes, self.n_q)
        vn = (Jn @ v).reshape(-1, 2)  # the node velocities: no body moves its nodes in time
        f = fl.f0
        if fl.dense is not None:
            f = f + (fl.dense @ (vn - fl.v_ref).reshape(-1)).reshape(-1, 2)
        out = (Jn, vn, f, fl.dense)
        self._fcache = (fl, q.copy(), v.copy(), out)
        return out

    def nodal_forces(self, q, v) -> np.ndarray:
        """Current fluid nodal forces (N, 2), with the linearisation applied."""
        fl = self.fluid
        if self.dense:
            return self._fluid_dense(q, v)[2].copy()
        if fl.blocks is not None:
            rows, cols, B = fl.blocks
            dv = self.surface_velocities(q, v) - fl.v_ref
            f = fl.f0.copy()
            np.add.at(f, rows, np.einsum("kab,kb->ka", B, dv[cols]))
            return f
        f = fl.f0.reshape(-1).copy()
        if fl.D is not None:
            f += fl.D @ (self.surface_velocities(q, v).reshape(-1) - fl.v_ref.reshape(-1))
        return f.reshape(-1, 2)

    def _node_jacobians(self, q, v=None) -> np.ndarray:
        """Dense (N, 2, n_q) d x_i / d q, or with ``v`` d v_i / d q (small systems)."""
        out = np.zeros((self.n_nodes, 2, self.n_q))
        for s in self.surfaces:
            sl = self._sl(s.body)
            J = (s.body.point_jacobian(q[sl], s.points) if v is None else
                 s.body.point_velocity_jacobian_q(q[sl], v[sl], s.points))
            out[s.node_offset:s.node_offset + s.n_nodes, :, sl] = J
        return out

    def fluid_generalized(self, q, v) -> np.ndarray:
        """Q_fsi = sum_i J_i^T f_i (virtual work of the nodal forces)."""
        if self.dense:
            Jn, _, f, _ = self._fluid_dense(q, v)
            return Jn.T @ f.reshape(-1)
        f = self.nodal_forces(q, v)
        Q = np.zeros(self.n_q)
        for s in self.surfaces:
            sl = self._sl(s.body)
            fs = f[s.node_offset:s.node_offset + s.n_nodes]
            if getattr(s.body, "sparse_kinematics", False):
                Q[sl] += s.body.point_jacobian_sparse(q[sl], s.points).T @ fs.reshape(-1)
                continue
            J = s.body.point_jacobian(q[sl], s.points)
            Q[sl] += np.einsum("nij,ni->j", J, fs)
        return Q

    def fluid_tangents(self, q, v):
        """K = -dQ_fsi/dq (geometric part, plus the linearisation's dv_nodes/dq part) and
        D = -dQ_fsi/dv = -J^T D_f J (the fluid's added damping)."""
        if self.dense:
            return self._fluid_tangents_dense(q, v)
        f = self.nodal_forces(q, v)
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            sl = self._sl(s.body)
            H = s.body.point_hessian(q[sl], s.points, f[s.node_offset:s.node_offset + s.n_nodes])
            _add_block(rows, cols, vals, s.body.offset, s.body.offset, -H)
        K = self._mat(rows, cols, vals, (self.n_q, self.n_q))
        fl = self.fluid
        if fl.blocks is not None and fl.D is None:  # a large system given blocks: sparse
            fl.D = _blocks_matrix(*fl.blocks, self.n_nodes)
        if fl.D is None:
            return K, self._mat([], [], [], (self.n_q, self.n_q))
        J = self.surface_jacobian(q)
        D = -(J.T @ (fl.D @ J))
        # dependence of the node velocities on q (rotation of the lever arms)
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            sl = self._sl(s.body)
            if getattr(s.body, "sparse_kinematics", False):
                Jvs = s.body.point_velocity_jacobian_q_sparse(q[sl], v[sl], s.points).tocoo()
                rows.append(2 * s.node_offset + Jvs.row.astype(np.int64))
                cols.append(s.body.offset + Jvs.col.astype(np.int64))
                vals.append(Jvs.data)
                continue
            Jv = s.body.point_velocity_jacobian_q(q[sl], v[sl], s.points)
            n, _, nd = Jv.shape
            r = (2 * (s.node_offset + np.arange(n)))[:, None, None] + np.arange(2)[None, :, None]
            c = s.body.offset + np.arange(nd)[None, None, :]
            rows.append(np.broadcast_to(r, Jv.shape).ravel())
            cols.append(np.broadcast_to(c, Jv.shape).ravel())
            vals.append(Jv.ravel())
        Jvq = self._mat(rows, cols, vals, (2 * self.n_nodes, self.n_q))
        K = K - J.T @ (fl.D @ Jvq)
        return (K, D) if self.dense else (K.tocsr(), D.tocsr())

    def _fluid_tangents_dense(self, q, v):
        Jn, _, f, Df = self._fluid_dense(q, v)
        K = np.zeros((self.n_q, self.n_q))
        for s in self.surfaces:
            sl = self._sl(s.body)
            K[sl, sl] -= s.body.point_hessian(q[sl], s.points,
                                              f[s.node_offset:s.node_offset + s.n_nodes])
        if Df is None:
            return K, np.zeros((self.n_q, self.n_q))
        JtD = Jn.T @ Df
        Jvn = self._node_jacobians(q, v).reshape(2 * self.n_nodes, self.n_q)
        return K - JtD @ Jvn, -(JtD @ Jn)

    def _mat(self, rows, cols, vals, shape):
        """Assemble triplet blocks (duplicates summed): dense or CSR, as the system is."""
        if not self.dense:
            return _coo(rows, cols, vals, shape)
        out = np.zeros(shape)
        if rows:
            np.add.at(out, (np.concatenate(rows), np.concatenate(cols)), np.concatenate(vals))
        return out


def _block_entries(rows, cols, blk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks d f_i / d v_j (K, 2, 2) as flat (row, column, value) entries of the 2N x 2N
    matrix (duplicates not yet summed)."""
    rows, cols, blk = np.asarray(rows), np.asarray(cols), np.asarray(blk, float)
    a = np.arange(2)
    r = np.broadcast_to(2 * rows[:, None, None] + a[None, :, None], blk.shape)
    c = np.broadcast_to(2 * cols[:, None, None] + a[None, None, :], blk.shape)
    return r.ravel().astype(np.int64), c.ravel().astype(np.int64), blk.ravel()


def _blocks_matrix(rows, cols, blk, n_nodes: int) -> sp.csr_matrix:
    """Blocks d f_i / d v_j (K, 2, 2) as a (2N x 2N) sparse matrix (duplicates summed)."""
    r, c, vals = _block_entries(rows, cols, blk)
    return sp.csr_matrix((vals, (r, c)), shape=(2 * n_nodes,) * 2)


def _add_block(rows, cols, vals, r0, c0, blk) -> None:
    if sp.issparse(blk):  # flexible bodies return sparse tangents
        b = blk.tocoo()
        if b.nnz:
            rows.append(r0 + b.row.astype(np.int64))
            cols.append(c0 + b.col.astype(np.int64))
            vals.append(b.data)
        return
    blk = np.asarray(blk)
    if blk.size == 0:
        return
    r, c = np.nonzero(blk)
    rows.append(r0 + r)
    cols.append(c0 + c)
    vals.append(blk[r, c])


def _coo(rows, cols, vals, shape) -> sp.csr_matrix:
    if not rows:
        return sp.csr_matrix(shape)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=shape)

