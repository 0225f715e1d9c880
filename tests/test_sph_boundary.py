"""Surface force fields (sph_client.boundaries.force_fields): quadrature, counterforces,
torque, dfdv."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sph_client.boundaries.force_fields import (
    ForceField,
    default_force_field,
    gauss_legendre_01,
    ghost_shear_forces,
    segment_integrals,
)
from sph_client.boundaries.surfaces import Surfaces
from sph_client.neighbours import CellList


def _reference(p, a, b, v_rel, ff):
    """Eq. 7 by adaptive scipy quadrature on the particle's chord (rep + visc, N/m)."""
    e = b - a
    L = float(np.hypot(*e))

    def r_of(s):
        return p - (a + s * e)

    def comp(s, k, kind):
        r = r_of(s)
        d = float(np.hypot(*r))
        if kind == "rep":
            return ff.k * max(1 - d / ff.rc, 0.0) ** 4 * r[k] / ff.rc * L if d < ff.rc else 0.0
        return -ff.t * v_rel[k] * max(1 - d / ff.rcv, 0.0) * L if d < ff.rcv else 0.0

    out = np.zeros(2)
    for k in range(2):
        for kind in ("rep", "visc"):
            out[k] += quad(
                comp, 0.0, 1.0, args=(k, kind), limit=400, epsabs=0, epsrel=1e-12, points=[0.5]
            )[0]
    return out


@pytest.mark.parametrize("d_over_rc", [0.15, 0.3, 0.5, 0.8, 0.97])
def test_quadrature_matches_adaptive_integration(d_over_rc):
    ff = ForceField(k=2.0, t=0.7, rc=1.0, rc_visc=1.6)
    glx, glw = gauss_legendre_01(ff.gauss)
    a, b = np.array([-0.3, 0.0]), np.array([1.7, 0.4])
    n = np.array([-0.4, 2.0]) / math.hypot(0.4, 2.0)
    p = a + 0.35 * (b - a) + d_over_rc * n
    v_rel = np.array([0.3, -0.2])  # node velocities zero: v_rel = particle velocity
    fx, fy, gx, gy, p0, p1, p2 = segment_integrals(
        p[0] - a[0], p[1] - a[1], *(b - a), ff.k, ff.rc, ff.rcv, ff.frac, glx, glw
    )
    got = np.array([fx, fy]) - ff.t * p0 * v_rel
    ref = _reference(p, a, b, v_rel, ff)
    assert np.allclose(got, ref, rtol=2e-4, atol=1e-6 * np.abs(ref).max())


def _random_setup(periodic=(False, False), seed=0, k=3.0, t=2.0):
    rng = np.random.default_rng(seed)
    ff = ForceField(k=k, t=t, rc=0.5, rc_visc=0.9)
    # a wavy closed polyline (a deformed body) and an open one (a fibre)
    phi = np.linspace(0, 2 * np.pi, 23, endpoint=False)
    body = np.stack(
        [5 + 2 * np.cos(phi) * (1 + 0.1 * np.sin(3 * phi)), 4 + 1.5 * np.sin(phi)], axis=1
    )
    fibre = np.stack([np.linspace(0.2, 9.8, 9), 7.5 + 0.3 * np.sin(np.arange(9))], axis=1)
    X = np.concatenate([body, fibre])
    V = rng.normal(size=X.shape)
    nb = len(body)
    seg = np.concatenate(
        [
            np.stack([np.arange(nb), (np.arange(nb) + 1) % nb], 1),
            nb + np.stack([np.arange(8), np.arange(1, 9)], 1),
        ]
    )
    surf = Surfaces(X, V, seg, ff)
    x = rng.uniform((0, 0), (10, 9), size=(3000, 2)).T.copy()
    v = rng.normal(size=x.shape)
    cells = CellList(1.2, (0, 0), (10, 9), periodic, x.shape[1])
    perm = cells.build(x)
    x, v = np.ascontiguousarray(x[:, perm]), np.ascontiguousarray(v[:, perm])
    return surf, x, v, cells


@pytest.mark.parametrize("periodic", [(False, False), (True, True)])
def test_nodal_forces_sum_to_minus_the_particle_forces(periodic):
    surf, x, v, cells = _random_setup(periodic)
    fp = np.zeros_like(x)
    surf.apply(x, v, cells, fp)
    total = fp.sum(axis=1)
    assert np.abs(fp).sum() > 10.0  # many particles interact
    scale = np.abs(fp).sum()
    assert np.abs(total + surf.f.sum(axis=1)).max() < 1e-14 * scale


def test_repulsive_field_conserves_angular_momentum():
    surf, x, v, cells = _random_setup(seed=1, t=0.0)
    fp = np.zeros_like(x)
    surf.apply(x, v, cells, fp)
    o = np.array([1.3, -2.0])  # any point
    tq_p = np.sum((x[0] - o[0]) * fp[1] - (x[1] - o[1]) * fp[0])
    X, f = surf.X, surf.f
    tq_n = np.sum((X[0] - o[0]) * f[1] - (X[1] - o[1]) * f[0])
    scale = np.sum(np.hypot(x[0] - o[0], x[1] - o[1]) * np.hypot(*fp))
    assert abs(tq_p + tq_n) < 1e-13 * scale


@pytest.mark.slow
def test_segments_found_through_cells_equal_all_pairs():
    """The cell binning (with periodic images) loses no particle-segment pair."""
    surf, x, v, cells = _random_setup((True, True), seed=2)
    fp = np.zeros_like(x)
    surf.apply(x, v, cells, fp)
    ff = surf.ff
    glx, glw = gauss_legendre_01(ff.gauss)
    ref = np.zeros_like(x)
    L = cells.length
    for a, b in surf.seg:
        xa, xb = surf.X[:, a], surf.X[:, b]
        for i in range(x.shape[1]):
            w = x[:, i] - xa
            w -= L * np.round(w / L)  # nearest image of the particle (segments are short)
            fx, fy, gx, gy, p0, p1, p2 = segment_integrals(
                w[0], w[1], *(xb - xa), ff.k, ff.rc, ff.rcv, ff.frac, glx, glw
            )
            rv = v[:, i] - surf.V[:, a]
            dv = surf.V[:, b] - surf.V[:, a]
            ref[:, i] += np.array([fx, fy]) - ff.t * (p0 * rv - p1 * dv)
    assert np.allclose(fp, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())


def test_binning_is_reused_and_regrown_without_stale_entries():
    """The binning keeps its per-cell counters zero between calls: a surface moved, binned
    again (once with a too short entry buffer, which makes it grow) gives what a fresh
    Surfaces gives at the new place."""
    surf, x, v, cells = _random_setup(seed=4)
    surf.apply(x, v, cells, np.zeros_like(x))
    moved = surf.X.T + np.array([0.7, -0.4])
    surf.set_state(moved, surf.V.T)
    surf._eseg = np.zeros(1, np.int64)  # too short: the first pass asks for more
    surf._esx, surf._esy = np.zeros(1), np.zeros(1)
    fp = np.zeros_like(x)
    surf.apply(x, v, cells, fp)
    assert surf._eseg.size > 1
    assert not surf._cnt.any()
    fresh = Surfaces(moved, surf.V.T, surf.seg, surf.ff)
    fp_ref = np.zeros_like(x)
    fresh.apply(x, v, cells, fp_ref)
    assert np.abs(fp_ref).sum() > 10.0
    assert np.array_equal(fp, fp_ref)
    assert np.array_equal(surf.f, fresh.f)


def test_dfdv_is_the_exact_derivative_of_the_nodal_forces():
    surf, x, v, cells = _random_setup(seed=3)
    fp = np.zeros_like(x)
    surf.apply(x, v, cells, fp)
    rows, cols, blocks = surf.linearization()
    assert rows.dtype == np.int32 and cols.dtype == np.int32 and blocks.shape[1:] == (2, 2)
    nn = surf.n_nodes
    B = np.zeros((2 * nn, 2 * nn))
    for r, c, blk in zip(rows, cols, blocks, strict=True):
        B[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += blk
    V0 = surf.V.T.copy()
    X0 = surf.X.T.copy()
    eps = 1e-3
    fd = np.zeros_like(B)
    for j in range(nn):
        for c in range(2):
            cols_ = []
            for sgn in (1, -1):
                V = V0.copy()
                V[j, c] += sgn * eps
                surf.set_state(X0, V)
                surf.apply(x, v, cells, np.zeros_like(x))
                cols_.append(surf.f.T.ravel().copy())
            fd[:, 2 * j + c] = (cols_[0] - cols_[1]) / (2 * eps)
    assert np.abs(B).max() > 0
    assert np.allclose(B, fd, rtol=1e-9, atol=1e-9 * np.abs(B).max())
    # added damping: symmetric, negative semi-definite
    assert np.allclose(B, B.T, atol=1e-14 * np.abs(B).max())
    assert np.linalg.eigvalsh(B).max() < 1e-12 * np.abs(B).max()


def test_default_rule_matches_the_ghost_shear_forces():
    """A linear shear flow over a flat wall: the force field on the first two rows equals
    the viscous force of the missing fluid (the calibration of default_force_field)."""
    dx, h, mu = 1.0, 1.5, 1.0
    ff = default_force_field(dx, h, c0=1.0, mu=mu, rho0=1.0)
    assert ff.rc == pytest.approx(0.5 * dx)
    assert ff.rcv == pytest.approx(1.645, abs=5e-3)
    assert ff.t == pytest.approx(1.311, abs=5e-3)
    G = ghost_shear_forces(h, 0.5, "morris", layers=3)
    assert G[2] == pytest.approx(0.0, abs=1e-12)  # the third row is out of reach at h = 1.5
    assert G.sum() == pytest.approx(-0.9974, abs=1e-3)  # = the lattice viscosity (docs)
    glx, glw = gauss_legendre_01(ff.gauss)
    for k, d in enumerate((0.5, 1.5)):
        # a long wall, nodes at rest; particle at height d moving with the shear flow u = d
        res = segment_integrals(50.0, d, 100.0, 0.0, ff.k, ff.rc, ff.rcv, ff.frac, glx, glw)
        force = -ff.t * res[4] * d
        assert force == pytest.approx(G[k] * mu * dx, rel=2e-3)
