"""The fluid's generalized forces and tangents for surfaces on rigid bodies, in one compiled
loop over the nodes and the linearisation's blocks (small, dense systems).

A node i of a rigid body at material point s_i has the arm r_i = A(theta) s_i, the Jacobian
J_i = [[1, 0, -r_iy], [0, 1, r_ix]] and the velocity v_i = J_i q'. With the FORCES blocks
(rows, cols, B_k = df_row / dv_col) and the node velocities v_ref they were taken at,

    f_i = f0_i + sum_{k: row_k = i} B_k (v_{col_k} - v_ref,col_k),    Q = sum_i J_i^T f_i,
    K = -dQ/dq = diag_theta(sum_i f_i . r_i) - sum_k J_row^T B_k dv_col/dq,
    D = -dQ/dq' = -sum_k J_row^T B_k J_col,

with dv_j/dtheta = -omega A s_j. The same quantities as
:meth:`~mbs_server.surfaces.SurfaceCoupling.fluid_generalized` and ``fluid_tangents`` give
through the dense (2N x 2N) linearisation and node Jacobians, to round-off, without building
them (docs/benchmarks.md, "A lean server step").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .bodies import RigidBody2D


@njit(cache=True)
def _arms(q, v, pts, off, f0, vref, rows, cols, B, r, vn, f):
    """Arms r, node velocities vn and forces f (all (N, 2)) at (q, v)."""
    for i in range(len(pts)):
        o = off[i]
        c, s = math.cos(q[o + 2]), math.sin(q[o + 2])
        rx = c * pts[i, 0] - s * pts[i, 1]
        ry = s * pts[i, 0] + c * pts[i, 1]
        r[i, 0], r[i, 1] = rx, ry
        vn[i, 0] = v[o] - v[o + 2] * ry
        vn[i, 1] = v[o + 1] + v[o + 2] * rx
        f[i, 0], f[i, 1] = f0[i, 0], f0[i, 1]
    for k in range(len(rows)):
        i, j = rows[k], cols[k]
        d0, d1 = vn[j, 0] - vref[j, 0], vn[j, 1] - vref[j, 1]
        f[i, 0] += B[k, 0, 0] * d0 + B[k, 0, 1] * d1
        f[i, 1] += B[k, 1, 0] * d0 + B[k, 1, 1] * d1


@njit(cache=True)
def _generalized(q, v, pts, off, f0, vref, rows, cols, B, n_q):
    n = len(pts)
    r, vn, f = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    _arms(q, v, pts, off, f0, vref, rows, cols, B, r, vn, f)
    Q = np.zeros(n_q)
    for i in range(n):
        o = off[i]
        Q[o] += f[i, 0]
        Q[o + 1] += f[i, 1]
        Q[o + 2] += -r[i, 1] * f[i, 0] + r[i, 0] * f[i, 1]
    return Q


@njit(cache=True)
def _tangents(q, v, pts, off, f0, vref, rows, cols, B, n_q):
    n = len(pts)
    r, vn, f = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    _arms(q, v, pts, off, f0, vref, rows, cols, B, r, vn, f)
    K, D = np.zeros((n_q, n_q)), np.zeros((n_q, n_q))
    for i in range(n):  # the geometric part: d2 (A s_i)/dtheta2 = -A s_i
        o = off[i] + 2
        K[o, o] += f[i, 0] * r[i, 0] + f[i, 1] * r[i, 1]
    for k in range(len(rows)):
        i, j = rows[k], cols[k]
        oi, oj = off[i], off[j]
        # W = B_k J_j (2 x 3); D -= J_i^T W; K[:, theta_j] -= J_i^T B_k dv_j/dtheta
        W = np.empty((2, 3))
        for a in range(2):
            W[a, 0] = B[k, a, 0]
            W[a, 1] = B[k, a, 1]
            W[a, 2] = -B[k, a, 0] * r[j, 1] + B[k, a, 1] * r[j, 0]
        om = v[oj + 2]
        u0 = -om * (B[k, 0, 0] * r[j, 0] + B[k, 0, 1] * r[j, 1])
        u1 = -om * (B[k, 1, 0] * r[j, 0] + B[k, 1, 1] * r[j, 1])
        for b in range(3):
            D[oi, oj + b] -= W[0, b]
            D[oi + 1, oj + b] -= W[1, b]
            D[oi + 2, oj + b] -= -r[i, 1] * W[0, b] + r[i, 0] * W[1, b]
        K[oi, oj + 2] -= u0
        K[oi + 1, oj + 2] -= u1
        K[oi + 2, oj + 2] -= -r[i, 1] * u0 + r[i, 0] * u1
    return K, D


_NO_BLOCKS = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2, 2)))


class RigidFluid:
    """The fluid terms of a system whose surfaces all lie on rigid bodies; ``applies(load)``
    says whether a fluid load is one it takes (nodal forces, with or without blocks)."""

    def __init__(self, system):
        self.n_q = system.n_q
        n = system.n_nodes
        self.pts = np.zeros((n, 2))
        self.off = np.zeros(n, np.int64)
        for s in system.surfaces:
            sl = slice(s.node_offset, s.node_offset + s.n_nodes)
            self.pts[sl] = s.points
            self.off[sl] = s.body.offset
        self._load = self._args = None

    @staticmethod
    def eligible(system) -> bool:
        return bool(system.surfaces) and all(type(s.body) is RigidBody2D for s in system.surfaces)

    @staticmethod
    def applies(load) -> bool:
        return load.D is None and (load.blocks is None or load.v_ref is not None)

    def _load_args(self, load):
        if load is not self._load:  # converted once per load (a new load each step)
            f0 = np.ascontiguousarray(load.f0, float).reshape(-1, 2)
            if load.blocks is None:
                rows, cols, B = _NO_BLOCKS
                vref = f0
            else:
                rows, cols, B = load.blocks
                rows = np.ascontiguousarray(rows, np.int64)
                cols = np.ascontiguousarray(cols, np.int64)
                B = np.ascontiguousarray(B, float)
                vref = np.ascontiguousarray(load.v_ref, float).reshape(-1, 2)
            self._load, self._args = load, (f0, vref, rows, cols, B)
        return self._args

    def generalized(self, load, q, v) -> np.ndarray:
        """Q_fsi = sum_i J_i^T f_i (n_q,)."""
        return _generalized(q, v, self.pts, self.off, *self._load_args(load), self.n_q)

    def tangents(self, load, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(K, D) = (-dQ_fsi/dq, -dQ_fsi/dq'), dense (n_q, n_q)."""
        return _tangents(q, v, self.pts, self.off, *self._load_args(load), self.n_q)
