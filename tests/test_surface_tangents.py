"""The fluid's damping tangents of a large system surface by surface
(mbs_server/surface_tangents.py) against the sparse triple products of the whole system:
the 20 ANCF fibres and the rigid bar of cases/fibres_obstacle.yaml, bent and moving, under a
random linearisation whose blocks stay within each surface, and the fall-back when a block
couples two surfaces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mbs_server.assembly import blocks_matrix
from mbs_server.case import load_case
from mbs_server.case_build import build_system
from mbs_server.surfaces import FluidLoad

CASE = Path(__file__).resolve().parents[1] / "cases" / "fibres_obstacle.yaml"


def _system_and_load(cross: bool):
    s = build_system(load_case(CASE))
    rng = np.random.default_rng(5)
    q = s.q0() + 1e-7 * rng.standard_normal(s.n_q)  # bent fibres (1e-7 m against 3e-6)
    v = 1e-2 * rng.standard_normal(s.n_q)
    offs = s.node_offsets()
    rows, cols = [], []
    for a, b in zip(offs[:-1], offs[1:], strict=True):
        nodes = np.arange(a, b)
        rows.append(np.repeat(nodes, len(nodes)))
        cols.append(np.tile(nodes, len(nodes)))
    if cross:  # one block between the first and the second surface
        rows.append(np.array([offs[0]]))
        cols.append(np.array([offs[1]]))
    r, c = np.concatenate(rows), np.concatenate(cols)
    blocks = -rng.random((len(r), 2, 2)) * 1e-3
    f = 1e-4 * rng.standard_normal((s.n_nodes, 2))
    load = FluidLoad(f, blocks_matrix(r, c, blocks, s.n_nodes), np.zeros((s.n_nodes, 2)))
    return s, q, v, load


def _tangents(s, q, v, load, split: bool):
    s.fluid = load
    s._dsplit = None if split else (load, None)  # None: the sparse products
    K, D = s.fluid_tangents(q, v)
    return sp.csr_matrix(K).toarray(), sp.csr_matrix(D).toarray()


def test_per_surface_products_equal_the_sparse_ones():
    s, q, v, load = _system_and_load(cross=False)
    assert not s.dense and len(s.surfaces) == 21
    K1, D1 = _tangents(s, q, v, load, split=True)
    assert s._dsplit[1] is not None  # the per-surface path was taken
    K0, D0 = _tangents(s, q, v, load, split=False)
    assert np.abs(D0).max() > 0 and np.abs(K0).max() > 0
    np.testing.assert_allclose(D1, D0, rtol=0, atol=1e-12 * np.abs(D0).max())
    np.testing.assert_allclose(K1, K0, rtol=0, atol=1e-12 * np.abs(K0).max())


def test_a_block_between_two_surfaces_keeps_the_sparse_products():
    s, q, v, load = _system_and_load(cross=True)
    K1, D1 = _tangents(s, q, v, load, split=True)
    assert s._dsplit[1] is None
    K0, D0 = _tangents(s, q, v, load, split=False)
    np.testing.assert_array_equal(D1, D0)
    np.testing.assert_array_equal(K1, K0)
