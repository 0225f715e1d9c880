"""Initial particles (sph_client.setup, sph_client.model): fill, exclusion, gap, mass."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.errors import SetupError
from sph_client import config
from sph_client.model import FluidModel
from sph_client.setup import distance_to_segments, inside_polygon, lattice

DX = 1e-3


def _model(**extra):
    fm = {
        "model": "sph",
        "dx": DX,
        "c0": 1.0,
        "domain": {"lo": [0.0, 0.0], "hi": [0.02, 0.01], "periodic": [True, False]},
    }
    fm.update(extra)
    return FluidModel(config.parse(fm))


def test_lattice_is_cell_centred():
    p = lattice((0, 0), (3 * DX, 2 * DX), DX)
    assert len(p) == 6
    assert np.allclose(np.sort(np.unique(p[:, 0])), [0.5e-3, 1.5e-3, 2.5e-3])


def test_box_fill_mass_and_density():
    m = _model()
    o = m.integrator.ordered()
    assert m.n_particles == 20 * 10
    assert np.allclose(o["m"], 1000.0 * DX * DX) and np.allclose(o["rho"], 1000.0)


def test_exclusion_by_circle_polygon_and_wall_gap():
    walls = [{"points": [[0.0, 0.004], [0.02, 0.004]]}]  # a wall through a lattice row gap
    m = _model(
        exclude=[{"circle": {"center": [0.01, 0.007], "radius": 0.002}}], walls=walls, wall_gap=0.6
    )
    x = m.integrator.ordered()["x"]
    assert np.all(np.hypot(x[:, 0] - 0.01, x[:, 1] - 0.007) > 0.002)
    assert np.all(np.abs(x[:, 1] - 0.004) >= 0.6 * DX * (1 - 1e-9))
    assert m.n_particles < 200


def test_polygon_fill_keeps_the_global_lattice():
    tri = [[0.001, 0.001], [0.019, 0.001], [0.001, 0.009]]
    x = _model(fill=[{"polygon": tri}]).integrator.ordered()["x"]
    assert np.all(inside_polygon(x, np.array(tri)))
    frac = x / DX - 0.5
    assert np.allclose(frac, np.round(frac))  # on the lattice of the box


def test_poiseuille_initial_velocity_and_hydrostatic_density():
    m = _model(
        gravity=[0.0, -9.81],
        initial={
            "velocity": {"type": "poiseuille", "umax": 0.1, "y0": 0.0, "y1": 0.01},
            "hydrostatic_level": 0.01,
        },
    )
    o = m.integrator.ordered()
    y = o["x"][:, 1]
    assert np.allclose(o["v"][:, 0], 0.4 * y * (0.01 - y) / 1e-4 * 1.0)
    assert np.allclose(o["p"], 1000.0 * 9.81 * (0.01 - y), rtol=1e-10)


def test_distance_to_segments():
    d = distance_to_segments(
        np.array([[0.5, 1.0], [2.0, 0.0]]), np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    )
    assert np.allclose(d, [1.0, 1.0])


@pytest.mark.parametrize(
    "bad",
    [
        {"fill": [{"box": [[0, 0]]}]},
        {"exclude": [{"circle": {}}]},
        {"walls": [{"points": [[0, 0]]}]},
        {"initial": {"velocity": {"type": "vortex"}}},
        {"force_field": {"rc": -1.0}},
        {"h_over_dx": 9.0},
    ],
)
def test_bad_regions_are_refused(bad):
    fm = {
        "model": "sph",
        "dx": DX,
        "c0": 1.0,
        "domain": {"lo": [0.0, 0.0], "hi": [0.02, 0.01], "periodic": [True, False]},
        **bad,
    }
    with pytest.raises(SetupError):
        config.parse(fm)
