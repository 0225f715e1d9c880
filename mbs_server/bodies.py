"""Bodies and markers: a **body** owns generalized coordinates; a **marker** is a point on a
body (or on the ground) where constraints, springs and loads attach (Exudyn's vocabulary).

:class:`Body` is the interface every body implements (the rigid :class:`RigidBody2D` here,
the flexible ANCF beam and plane-stress bodies in :mod:`mbs_server.ancf` and
:mod:`mbs_server.plane_stress`). Units: SI; in 2D every mass, force and inertia is per unit
depth (kg/m, N/m, kg m^2/m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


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

    def strain_energy(self, q: np.ndarray) -> float:
        """Elastic energy stored in the body at ``q`` (J, per depth J/m; 0 for a rigid body)."""
        return 0.0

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

    def __init__(
        self,
        name: str,
        mass: float,
        inertia: float,
        q0: Sequence[float],
        v0: Sequence[float] = (0.0, 0.0, 0.0),
    ):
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
        c, s = math.cos(theta), math.sin(theta)
        return np.array([[c, -s], [s, c]])

    @staticmethod
    def _arm(q, s) -> np.ndarray:
        """A(theta) s for one point (2,) or n points (n, 2): a single point without numpy's
        matrix product (the joints' markers, every Newton iteration)."""
        s = np.asarray(s)
        c, sn = math.cos(q[2]), math.sin(q[2])
        if s.ndim == 1:
            return np.array([c * s[0] - sn * s[1], sn * s[0] + c * s[1]])
        return s @ np.array([[c, sn], [-sn, c]])

    def point(self, q, s):
        return q[:2] + self._arm(q, s)

    def point_velocity(self, q, v, s):
        r = self._arm(q, s)
        if r.ndim == 1:
            return np.array([v[0] - v[2] * r[1], v[1] + v[2] * r[0]])
        out = np.empty(r.shape)
        out[..., 0] = v[0] - v[2] * r[..., 1]
        out[..., 1] = v[1] + v[2] * r[..., 0]
        return out

    def point_jacobian(self, q, s):
        r = self._arm(q, s)  # dA/dtheta s = e_z x (A s)
        if r.ndim == 1:
            return np.array([[1.0, 0.0, -r[1]], [0.0, 1.0, r[0]]])
        J = np.zeros(r.shape[:-1] + (2, 3))
        J[..., 0, 0] = 1.0
        J[..., 1, 1] = 1.0
        J[..., 0, 2] = -r[..., 1]
        J[..., 1, 2] = r[..., 0]
        return J

    def point_hessian(self, q, s, w):
        r = self._arm(q, s)  # d2(A s)/dtheta2 = -A s
        H = np.zeros((3, 3))
        H[2, 2] = -np.sum(np.asarray(w) * r)
        return H

    def point_velocity_jacobian_q(self, q, v, s):
        r = self._arm(q, s)
        J = np.zeros(r.shape[:-1] + (2, 3))
        J[..., :, 2] = -v[2] * r  # d/dtheta (omega e_z x A s) = -omega A s
        return J


@dataclass
class Marker:
    """A point: on ``body`` at material coordinates ``local``, or on the ground (body None)
    at world coordinates ``local``."""

    body: Body | None
    local: np.ndarray

    def __post_init__(self):
        self.local = np.asarray(self.local, dtype=float)
