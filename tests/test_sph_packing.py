"""Particle packing (``fluid.initial.pack``, sph_client/packing.py): the initial particles
spread evenly among the dummy particles, so that the transport velocity finds no gap to fill
and a confined fluid around a body off the lattice does not go into tension."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from protocol.errors import SetupError
from sph_client import config
from sph_client.model import FluidModel
from sph_client.packing import pack
from sph_client.setup import inside_polygon, lattice

DX = 1e-6


def _bar(pack_it: bool, **fluid):
    """A confined channel (periodic in x, dummy walls at y = 0 and 30 dx) at rest around a
    fixed closed bar of 16 x 3 dx at 27 degrees, off the lattice (as a fibre of
    cases/fibres_obstacle.yaml at 1 um)."""
    fm = {
        "model": "sph",
        "dx": DX,
        "mu": 1e-3,
        "v_ref": 0.2,
        "domain": {"lo": [0.0, 0.0], "hi": [40 * DX, 30 * DX], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [40 * DX, 0.0]]},
            {"name": "top", "points": [[0.0, 30 * DX], [40 * DX, 30 * DX]]},
        ],
        "initial": {"pack": pack_it},
        **fluid,
    }
    a = np.radians(27.0)
    t, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([20.3, 15.2]) * DX
    x = np.array(
        [c + s * 8 * DX * t + u * 1.5 * DX * n for s, u in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    )
    seg = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    return FluidModel(config.parse(fm), x, np.zeros_like(x), seg, np.ones(4, bool)), x


def test_packing_restores_an_even_lattice_from_a_jittered_one():
    """A periodic box of 20 x 20 particles, each moved at random by up to 0.2 dx: packing
    brings the largest kernel-gradient sum down by far and the particles back to a spacing
    near dx (the lattice is the even state: its sums vanish)."""
    rng = np.random.default_rng(3)
    lo, hi = (0.0, 0.0), (20 * DX, 20 * DX)
    x0 = lattice(lo, hi, DX) + rng.uniform(-0.2, 0.2, (400, 2)) * DX
    res = pack(x0, np.zeros((0, 2)), DX, 1.5 * DX, lo, hi, (True, True))
    assert res.converged
    assert res.residual_after < 0.05 * res.residual_before, res
    tree = cKDTree(np.mod(res.x, 20 * DX), boxsize=20 * DX)
    d, _ = tree.query(np.mod(res.x, 20 * DX), k=2)
    near = d[:, 1] / DX
    assert near.min() > 0.9 and near.max() < 1.1, (near.min(), near.max())
    before = cKDTree(np.mod(x0, 20 * DX), boxsize=20 * DX).query(np.mod(x0, 20 * DX), k=2)
    assert before[0][:, 1].min() / DX < 0.75  # the jitter made close pairs that packing undid


@pytest.mark.slow
def test_packing_keeps_a_confined_fluid_around_a_slanted_bar_out_of_tension():
    """Without packing the wall gap leaves out a strip along the slanted bar, the transport
    velocity moves the fluid into it and the mean pressure falls (measured: -13.7 Pa after
    400 steps and still falling, -20 Pa after 6400; rho0 c0^2 = 4000 Pa). Packed, the fluid
    has every lattice point outside the bar and starts evenly spread: the mean pressure
    stays within 0.1 % of rho0 c0^2 (measured +1.8 Pa after 400 steps; +3.0 Pa, and +2.9
    after 6400, before the 0.4 dx stand-off)."""
    plain, poly = _bar(False)
    packed, _ = _bar(True)
    assert plain.packing is None and packed.packing.converged
    lat = lattice((0.0, 0.0), (40 * DX, 30 * DX), DX)
    outside = lat[~inside_polygon(lat, poly)]
    assert packed.n_particles > plain.n_particles
    # every lattice point outside the bar but those within model.PACK_GAP dx of its surface
    assert packed.n_particles <= len(outside) < packed.n_particles + 10
    x = packed.integrator.ordered()["x"].T
    assert not inside_polygon(x, poly).any()
    means = []
    for m in (plain, packed):
        for _ in range(400):
            m.integrator.step()
        means.append(float(np.mean(m.integrator.ordered()["p"])))
    p_plain, p_packed = means
    assert p_plain < -10.0, means
    assert abs(p_packed) < 4.0, means


def test_packing_is_refused_where_it_cannot_work():
    with pytest.raises(SetupError, match=r"initial\.pack"):
        _bar(True, scheme="paper")  # force fields on the bar: no dummies to pack against
    with pytest.raises(SetupError, match=r"initial\.pack"):
        _bar(True, fill=[{"box": [[0.0, 0.0], [40 * DX, 20 * DX]]}])  # a free surface
    with pytest.raises(SetupError, match=r"initial\.pack"):
        config.parse(
            {
                "model": "sph",
                "dx": DX,
                "v_ref": 0.2,
                "domain": {"lo": [0, 0], "hi": [40 * DX, 30 * DX]},
                "initial": {"pack": "yes"},
            }
        )
