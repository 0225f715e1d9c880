"""Force elements and loads: generalized forces Q(q, v, t) that act through markers (a
spring-damper between two markers, a force or torque at a marker).

Every force element can be switched off and on again without rebuilding the system
(:attr:`ForceElement.active`, :meth:`~mbs_server.system.System.switch`).
Units: N (per depth N/m), N m (per depth N), springs N/m (per depth N/m^2).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from .bodies import Body, Marker
from .timefunction import TimeFunction


class ForceElement:
    """Generalized forces Q on a few bodies; tangents by central differences unless given.

    ``active`` False switches the element off: the system then leaves out its forces, its
    tangents and its stored energy, until it is switched on again (nothing is rebuilt)."""

    name: str = ""
    active: bool = True

    def switch_off(self) -> None:
        self.active = False

    def switch_on(self) -> None:
        self.active = True

    def potential(self, qs) -> float:
        """Elastic energy stored in the element (J, per depth J/m); 0 for one that stores
        none (a load: its work is not a stored energy)."""
        return 0.0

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
                out.append(
                    (
                        i,
                        j,
                        np.stack([c[i] for c in Kc], axis=1),
                        np.stack([c[i] for c in Dc], axis=1),
                    )
                )
        return out


class SpringDamper(ForceElement):
    """Linear spring-damper between two markers, acting along the line joining them:
    tension = k (L - L0) + c dL/dt; k in N/m and c in N s/m (per unit depth in 2D: N/m^2,
    N s/m^2). ``rest_length`` defaults to the initial distance."""

    def __init__(
        self,
        a: Marker,
        b: Marker,
        stiffness: float,
        damping: float = 0.0,
        rest_length: float | None = None,
        name: str = "spring",
    ):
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

    def potential(self, qs):
        """1/2 k (L - L0)^2 (J, per depth J/m)."""
        it = iter(qs)
        pa, pb = (
            m.body.point(next(it), m.local) if m.body is not None else m.local
            for m in (self.a, self.b)
        )
        return 0.5 * self.k * (float(np.linalg.norm(pb - pa)) - self.L0) ** 2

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

    def __init__(
        self,
        marker: Marker,
        force: Sequence[TimeFunction] = (),
        torque: TimeFunction | None = None,
        name: str = "load",
    ):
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
