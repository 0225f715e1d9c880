"""The fluid's damping tangents of large systems, surface by surface: when every block of the
fluid's linearisation D_f couples two nodes of one surface (the dummy solids' dfdv, and the
force fields' of separate bodies), the generalized damping -J^T D_f J and the lever-arm term
-J^T D_f J_v (J_v = d v_nodes / d q) are sums over the surfaces of small dense products, each
on its own body's coordinates. That replaces two sparse triple products of the whole system
(scipy, about three quarters of a coupled step of the 20 fibres of cases/fibres_obstacle.yaml)
by per-surface BLAS calls.

:func:`surface_blocks` splits D_f once per fluid load (None when a block couples two
surfaces: the caller keeps the sparse products); :func:`surface_tangents` forms the two
products at each Newton iterate.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def surface_blocks(system, D: sp.spmatrix) -> list[np.ndarray] | None:
    """D_f (2N x 2N, sparse) as one dense (2 N_s, 2 N_s) block per surface, or None when
    an entry couples nodes of two different surfaces."""
    offs = system.node_offsets()  # node ranges of the surfaces, and the total
    C = D.tocoo()
    s_row = np.searchsorted(offs, C.row // 2, side="right") - 1
    s_col = np.searchsorted(offs, C.col // 2, side="right") - 1
    if np.any(s_row != s_col):
        return None
    sizes = 2 * np.diff(offs)
    starts = np.concatenate([[0], np.cumsum(sizes * sizes)])
    r0 = 2 * offs[s_row]
    flat = starts[s_row] + (C.row - r0) * sizes[s_row] + (C.col - r0)
    buf = np.bincount(flat, weights=C.data, minlength=int(starts[-1]))
    return [buf[starts[k] : starts[k + 1]].reshape(sizes[k], sizes[k]) for k in range(len(sizes))]


def _dense_rows(system, s, r, c, x) -> np.ndarray:
    """Triplets of one surface's rows (global node rows, global coordinates) as a dense
    (2 N_s, ndof of its body) array."""
    out = np.zeros((2 * s.n_nodes, s.body.ndof))
    np.add.at(out, (r - 2 * s.node_offset, c - s.body.offset), x)
    return out


def _jacobians(system, s, q, v) -> tuple[np.ndarray, np.ndarray]:
    """J_s = d x / d q and J_v,s = d v / d q of surface s's nodes, dense (2 N_s, ndof)."""
    sl = system._sl(s.body)
    if hasattr(s.body, "_face"):  # ANCF beams: element terms
        J = _dense_rows(system, s, *system._face_entries(s, q, "J"))
        Jv = _dense_rows(system, s, *system._face_entries(s, q, "V", v=v))
        return J, Jv
    if getattr(s.body, "sparse_kinematics", False):
        J = s.body.point_jacobian_sparse(q[sl], s.points).toarray()
        Jv = s.body.point_velocity_jacobian_q_sparse(q[sl], v[sl], s.points).toarray()
        return J, Jv
    n, nd = s.n_nodes, s.body.ndof
    J = s.body.point_jacobian(q[sl], s.points).reshape(2 * n, nd)
    Jv = s.body.point_velocity_jacobian_q(q[sl], v[sl], s.points).reshape(2 * n, nd)
    return J, Jv


def surface_tangents(system, q, v, blocks: list[np.ndarray]):
    """(K_v, D) = (-sum_s J_s^T D_s J_v,s, -sum_s J_s^T D_s J_s) as sparse (n_q x n_q)
    matrices, from the per-surface blocks of :func:`surface_blocks`."""
    rows, cols, kv, dv = [], [], [], []
    for s, Ds in zip(system.surfaces, blocks, strict=True):
        if not Ds.any():
            continue
        J, Jv = _jacobians(system, s, q, v)
        JtD = J.T @ Ds
        d = np.arange(s.body.offset, s.body.offset + s.body.ndof)
        rows.append(np.repeat(d, len(d)))
        cols.append(np.tile(d, len(d)))
        dv.append(-(JtD @ J).ravel())
        kv.append(-(JtD @ Jv).ravel())
    shape = (system.n_q, system.n_q)
    if not rows:
        return sp.csr_matrix(shape), sp.csr_matrix(shape)
    r, c = np.concatenate(rows), np.concatenate(cols)
    K = sp.csr_matrix((np.concatenate(kv), (r, c)), shape=shape)
    D = sp.csr_matrix((np.concatenate(dv), (r, c)), shape=shape)
    return K, D
