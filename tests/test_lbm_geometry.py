"""Solid fraction from the surface polygon and the affine motion fit."""

import numpy as np
import pytest

from fsi_common.messages import circle
from lbm_worker import config
from lbm_worker.geometry import AffineMap, LocalAffineMap, polygon_area_centroid, polygon_cells
from lbm_worker.lattice import Lattice
from lbm_worker.validation import channel_fluid


@pytest.mark.parametrize("centre", [(75.3e-6, 21.7e-6), (0.4e-6, 25e-6)])
def test_exact_overlap_sums_to_the_polygon_area(centre):
    """The cells' solid fractions add up to the polygon's area to round-off, also for a
    polygon across the periodic boundary; every fraction is in (0, 1]."""
    lat = Lattice(config.parse(channel_fluid(25)), 1e-7)
    x, _ = circle(centre, 4e-6, 0.0, 0.3, nodes=64)
    j, i, eps, xc = lat.solid_cells(x)
    area, _ = polygon_area_centroid(x)
    assert np.sum(eps) * lat.dx**2 == pytest.approx(area, rel=1e-12)
    assert np.all((eps > 0) & (eps <= 1)) and np.all((i >= 0) & (i < lat.nx))
    assert len(set(zip(j.tolist(), i.tolist(), strict=True))) == len(j)


def test_overlap_of_a_cell_aligned_square_and_a_triangle():
    sq = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 1.5], [0.5, 1.5]])
    j, i, e = polygon_cells(sq[:, 0].copy(), sq[:, 1].copy(), 0.0, 0.0, 1.0, 0)
    got = {(a, b): c for a, b, c in zip(j.tolist(), i.tolist(), e.tolist(), strict=True)}
    assert got[(0, 0)] == pytest.approx(0.25) and got[(0, 1)] == pytest.approx(0.5)
    assert got[(1, 2)] == pytest.approx(0.25) and len(got) == 6
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # half of cell (0, 0)
    j, i, e = polygon_cells(tri[:, 0].copy(), tri[:, 1].copy(), 0.0, 0.0, 1.0, 0)
    assert e.sum() == pytest.approx(0.5) and e.max() == pytest.approx(0.5)


def test_subsampling_approaches_the_exact_fraction():
    x, _ = circle((3.3, 2.1), 1.7, 0.0, 0.0, nodes=128)
    _, _, ex = polygon_cells(x[:, 0].copy(), x[:, 1].copy(), 0.0, 0.0, 1.0, 0)
    _, _, es = polygon_cells(x[:, 0].copy(), x[:, 1].copy(), 0.0, 0.0, 1.0, 16)
    assert abs(es.sum() - ex.sum()) < 0.02 * ex.sum()


def test_affine_fit_is_exact_for_rigid_motion():
    x, v = circle((1e-5, 2e-5), 4e-6, 5e4, 0.1, nodes=40, vel=(0.3, -0.1))
    m = AffineMap(x)
    A = m.velocity_coeffs(v)
    p = np.array([[1.1e-5, 2.05e-5], [0.9e-5, 1.8e-5]])
    r = p - np.array([1e-5, 2e-5])
    exact = np.array([0.3, -0.1]) + 5e4 * np.stack([-r[:, 1], r[:, 0]], 1)
    assert np.allclose(m.phi_at(p) @ A, exact, rtol=1e-12, atol=1e-14)


def _strip(n=40, half_length=20e-6, half_thickness=3e-6):
    """The outline of a thin strip (nodes counter-clockwise) and cell centres inside it."""
    s = np.linspace(-half_length, half_length, n // 2)
    p = np.concatenate([np.c_[s, -half_thickness + 0 * s], np.c_[s[::-1], half_thickness + 0 * s]])
    rng = np.random.default_rng(1)
    cells = rng.uniform(-1, 1, (60, 2)) * [0.9 * half_length, 0.9 * half_thickness]
    return p, cells


def test_local_fit_reproduces_affine_motion_and_keeps_the_power():
    """The local fit (fit_radius > 0) gives every affine node motion exactly (so a rigid
    body moves as with the global fit), and its transpose loads do the cell forces' power."""
    p, cells = _strip()
    P = LocalAffineMap(p, 6e-6).phi_at(cells)
    A = np.array([[0.1, -0.2], [3e3, -1e3], [2e3, 5e2]])  # u = a + G x
    v = A[0] + p @ A[1:]
    assert np.allclose(P @ v, A[0] + cells @ A[1:], rtol=0, atol=1e-13)
    F = np.random.default_rng(2).normal(size=(len(cells), 2))
    w = np.random.default_rng(3).normal(size=(len(p), 2))  # any node velocities
    assert np.sum((P.T @ F) * w) == pytest.approx(np.sum(F * (P @ w)), rel=1e-12)


def test_local_fit_sees_a_bending_motion_that_the_affine_fit_does_not():
    """Node velocities v_y = (x / l)^2 (a bending mode): the local fit follows it inside the
    strip to within the fit's smoothing, the global affine fit gives one value."""
    p, cells = _strip()
    vb = np.c_[0 * p[:, 0], (p[:, 0] / 20e-6) ** 2]
    exact = (cells[:, 0] / 20e-6) ** 2
    local = LocalAffineMap(p, 6e-6).phi_at(cells) @ vb
    m = AffineMap(p)
    glob = m.phi_at(cells) @ m.velocity_coeffs(vb)
    assert np.abs(local[:, 1] - exact).max() < 0.1
    assert np.abs(glob[:, 1] - exact).max() > 0.3
