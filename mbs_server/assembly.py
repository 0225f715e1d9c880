"""Triplet assembly: blocks of (row, column, value) entries summed into dense arrays or CSR
matrices, shared by the system, its fluid coupling and the static solver."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def block_entries(rows, cols, blk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks d f_i / d v_j (K, 2, 2) as flat (row, column, value) entries of the 2N x 2N
    matrix (duplicates not yet summed)."""
    rows, cols, blk = np.asarray(rows), np.asarray(cols), np.asarray(blk, float)
    a = np.arange(2)
    r = np.broadcast_to(2 * rows[:, None, None] + a[None, :, None], blk.shape)
    c = np.broadcast_to(2 * cols[:, None, None] + a[None, None, :], blk.shape)
    return r.ravel().astype(np.int64), c.ravel().astype(np.int64), blk.ravel()


def blocks_matrix(rows, cols, blk, n_nodes: int) -> sp.csr_matrix:
    """Blocks d f_i / d v_j (K, 2, 2) as a (2N x 2N) sparse matrix (duplicates summed)."""
    r, c, vals = block_entries(rows, cols, blk)
    return sp.csr_matrix((vals, (r, c)), shape=(2 * n_nodes,) * 2)


def add_block(rows, cols, vals, r0, c0, blk) -> None:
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


def coo(rows, cols, vals, shape) -> sp.csr_matrix:
    if not rows:
        return sp.csr_matrix(shape)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )
