"""The dummy solids' added damping (FORCES dfdv) for several bodies at once: block-diagonal
by body, each body's block equal to the finite-difference derivative of its nodal forces,
and the dense and sparse routes to the wire's blocks the same."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fsi_common.messages import setup_message, step_message
from sph_client.boundaries.dummy_solids import damping_blocks
from sph_client.worker import SPHWorker

R = 3.0e-6
DX = 1.0e-6


def _circle(n, c):
    a = 2 * np.pi * np.arange(n) / n
    return np.stack([c[0] + R * np.cos(a), c[1] + R * np.sin(a)], axis=1)


def _fluid(**kw):
    L = 14.0 * DX + 2 * R
    fm = {
        "model": "sph",
        "dx": DX,
        "v_ref": 0.3,
        "scheme": "paper",
        "solid_model": "dummy",
        "domain": {"lo": [-L, -L], "hi": [L, L], "periodic": [True, True]},
        "initial": {"velocity": {"type": "uniform", "value": [0.2, 0.05]}},
    }
    fm.update(kw)
    return fm


def _two_bodies():
    X = np.vstack([_circle(12, (-5.0e-6, 0.0)), _circle(12, (5.0e-6, 1.0e-6))])
    ring = np.stack([np.arange(12), (np.arange(12) + 1) % 12], axis=1)
    return X, np.vstack([ring, ring + 12]).astype(np.int32)


def _worker(fm, X, seg):
    w = SPHWorker(None)
    ready = w.setup(setup_message(fm, X, np.zeros_like(X), seg, closed=True))
    return w, ready["dt"]


@pytest.mark.parametrize("no_slip, midpoint", [("adami", False), ("mirror", True)])
def test_two_bodies_damping_is_block_diagonal_and_matches_finite_differences(no_slip, midpoint):
    X, seg = _two_bodies()
    fm = _fluid(no_slip=no_slip, midpoint_torque=midpoint)
    w, dt = _worker(fm, X, seg)
    w.prepare_step()
    st = w.model.integrator.completed_state()
    V1 = np.zeros_like(X)
    V1[:12] = [0.05, -0.02]
    V1[12:] = 0.1 * np.stack([-(X[12:, 1] - 1.0e-6), X[12:, 0] - 5.0e-6], axis=1) / R
    base = w.step(step_message(1, dt, dt, X, V1, linearization=True))
    rows, cols = np.asarray(base["dfdv_rows"]), np.asarray(base["dfdv_cols"])
    assert not np.any((rows < 12) != (cols < 12))  # no block couples the two bodies
    n = len(X)
    D = np.zeros((2 * n, 2 * n))
    for r, c, b in zip(rows, cols, base["dfdv"], strict=True):
        D[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += b
    eps = 1e-4
    for j in (2, 17):
        for comp in range(2):
            outs = []
            for sgn in (1, -1):
                w2, _ = _worker(fm, X, seg)
                w2.model.integrator.load_state(st, 0.0, 0)
                w2.model.solids.ad[...] = 0.0
                w2.prepare_step()
                Vp = V1.copy()
                Vp[j, comp] += sgn * eps
                w2.model.solids._first = True  # no acceleration from the perturbation
                outs.append(w2.step(step_message(1, dt, dt, X, Vp))["f"].ravel())
            fd_col = (outs[0] - outs[1]) / (2 * eps)
            np.testing.assert_allclose(
                D[:, 2 * j + comp], fd_col, rtol=1e-6, atol=1e-9 * np.abs(D).max()
            )


def test_dense_and_sparse_damping_give_the_same_blocks():
    rng = np.random.default_rng(1)
    nn = 30
    D = np.zeros((2 * nn, 2 * nn))
    for nodes in (np.arange(0, 12), np.arange(12, 30)):
        g = (2 * nodes[:, None] + np.arange(2)).ravel()
        D[np.ix_(g, g)] = rng.normal(size=(len(g), len(g)))
    D[4:6, 6:8] = 0.0  # the block of nodes (2, 3) is zero: not sent
    r1, c1, b1 = damping_blocks(D, nn)
    r2, c2, b2 = damping_blocks(sp.csr_matrix(D), nn)
    assert np.array_equal(r1, r2) and np.array_equal(c1, c2) and np.array_equal(b1, b2)
    assert len(r1) == 12 * 12 + 18 * 18 - 1 and not np.any((r1 == 2) & (c1 == 3))
    full = np.zeros_like(D)
    for r, c, b in zip(r1, c1, b1, strict=True):
        full[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] = b
    assert np.array_equal(full, D)


@pytest.mark.parametrize("no_slip, midpoint", [("adami", False), ("mirror", True)])
def test_time_loop_blocks_equal_the_dense_products(no_slip, midpoint):
    """:meth:`DummySolids.damping_into` (the time loop's form: the mirror rule's S as two
    entries per row in a compiled loop, a fixed pattern) against sum_d L^T C_d S built as
    dense matrices, and against :func:`damping_blocks` of :meth:`node_damping`."""
    X, seg = _two_bodies()
    w, dt = _worker(_fluid(no_slip=no_slip, midpoint_torque=midpoint), X, seg)
    w.prepare_step()
    V1 = np.full_like(X, 0.03)
    w.step(step_message(1, dt, dt, X, V1, linearization=True))
    sol = w.model.solids
    rows, cols = sol.damping_pattern()
    blk = np.empty((len(rows), 2, 2))
    sol.damping_into(blk, 0.5)
    n = len(X)
    got = np.zeros((2 * n, 2 * n))
    for r, c, b in zip(rows, cols, blk, strict=True):
        got[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += b
    want = np.zeros_like(got)
    for b, nodes in enumerate(sol._polys):
        d0, d1 = sol._dstart[b], sol._dstart[b + 1]
        L = sol._Lb[b]
        S = L
        if sol.mirror:
            S = np.zeros_like(L)
            t, k = sol._ws[0, d0:d1], sol._ws[1, d0:d1].astype(np.int64)
            rr = np.arange(d1 - d0)
            np.add.at(S, (rr, sol._local[sol._sa[k]]), 1.0 - t)
            np.add.at(S, (rr, sol._local[sol._sb[k]]), t)
        g = (2 * nodes[:, None] + np.arange(2)).ravel()
        Db = np.zeros((len(g), len(g)))
        for a in range(2):
            for c in range(2):
                Db[a::2, c::2] = L.T @ (sol.cd[d0:d1, a, c][:, None] * S)
        if sol.midpoint_torque:
            r = sol._sx[nodes] - sol._sx[nodes].mean(axis=0)
            e = np.stack([-r[:, 1], r[:, 0]], axis=1) / np.sum(r * r)
            G = sol.cmd[d0:d1].T @ S
            for a in range(2):
                for c in range(2):
                    Db[a::2, c::2] += e[:, a][:, None] * G[c][None, :]
        want[np.ix_(g, g)] = 0.5 * Db
    assert np.abs(want).max() > 0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    r2, c2, b2 = damping_blocks(sol.node_damping() * 0.5, n)
    ref = np.zeros_like(got)
    for r, c, b in zip(r2, c2, b2, strict=True):
        ref[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] = b
    np.testing.assert_array_equal(got, ref)
