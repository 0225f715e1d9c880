"""The fibre measures and figures: the orientation tensor against closed forms, and the
still, orientation plot and animation of a short coupled run of two fibres (mock drag)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mbs_server.orientation import tensor_end_to_end, tensor_of_lines
from mbs_server.plot import plot_results


def _dyad(phi):
    p = np.array([np.cos(phi), np.sin(phi)])
    return np.outer(p, p)


@pytest.mark.parametrize("phi", [0.0, 0.3, np.pi / 2, 2.5])
def test_straight_fibre_gives_the_dyad_of_its_direction(phi):
    s = np.linspace(0.0, 2.0, 9)[:, None]
    line = np.array([1.0, -3.0]) + s * np.array([np.cos(phi), np.sin(phi)])
    assert tensor_of_lines([line]) == pytest.approx(_dyad(phi), abs=1e-14)
    assert tensor_end_to_end([line]) == pytest.approx(_dyad(phi), abs=1e-14)


def test_fibres_evenly_spread_in_angle_are_isotropic():
    lines = [np.array([[0.0, 0.0], [np.cos(a), np.sin(a)]]) for a in np.arange(12) * np.pi / 12]
    assert tensor_of_lines(lines) == pytest.approx(0.5 * np.eye(2), abs=1e-14)


def test_a_semicircle_weights_its_tangents_by_length():
    """Tangent angle uniform over [0, pi): a = I/2 (to the polygon's error); its end-to-end
    vector lies along x: a = diag(1, 0). Longer fibres count more (length weighting)."""
    phi = np.linspace(-np.pi / 2, np.pi / 2, 2001)
    arc = np.stack([np.sin(phi), -np.cos(phi)], axis=1)  # from (-1, 0) over the bottom
    assert tensor_of_lines([arc]) == pytest.approx(0.5 * np.eye(2), abs=1e-6)
    assert tensor_end_to_end([arc]) == pytest.approx(np.diag([1.0, 0.0]), abs=1e-12)
    short = np.array([[0.0, 0.0], [0.0, 1.0]])  # length 1 along y
    long = np.array([[0.0, 0.0], [3.0, 0.0]])  # length 3 along x
    assert tensor_of_lines([short, long]) == pytest.approx(np.diag([0.75, 0.25]))
    assert tensor_end_to_end([short, long]) == pytest.approx(np.diag([0.5, 0.5]))


def test_orientation_of_nothing_is_an_error():
    with pytest.raises(ValueError, match="no fibre"):
        tensor_of_lines([np.zeros((3, 2))])
    with pytest.raises(ValueError, match="ends coincide"):
        tensor_end_to_end([np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])])


def _fibre(name, y, angle):
    c, s = float(np.cos(angle)), float(np.sin(angle))
    return {
        "type": "ancf_beam",
        "name": name,
        "start": [0.0, y],
        "end": [0.01 * c, y + 0.01 * s],
        "elements": 4,
        "E": 1.0e6,
        "A": 2.0e-4,
        "I": 6.7e-10,
        "density": 1000.0,
        "surface": {"type": "faces", "thickness": 2.0e-4, "per_element": 2},
    }


@pytest.mark.e2e
@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
def test_figures_of_a_two_fibre_run(tmp_path, run_case, write_case):
    case = {
        "name": "two_fibres",
        "time": {"end": 0.02, "dt": 1.0e-3},
        "bodies": [_fibre("f1", 0.0, 0.0), _fibre("f2", 0.005, float(np.pi / 2))],
        "solver": {"rho_inf": 0.9, "coupling": "linearized"},
        "fluid": {"model": "mock-drag", "U": [0.05, 0.0], "c": 1.0, "dt": 1.0e-3},
        "output": {"snapshot_interval": 5.0e-3},
    }
    out = tmp_path / "fibres.h5"
    r = run_case(write_case(case), out)
    assert r.returncode == 0, r.stderr
    written = {p.name for p in plot_results(out, tmp_path, animation=True)}
    assert {
        "fibres_snapshot.png",
        "fibres_orientation.png",
        "fibres_orientation.csv",
        "fibres_fluid.gif",
    } <= written
    a = np.loadtxt(tmp_path / "fibres_orientation.csv", delimiter=",", skiprows=1)
    with h5py.File(out, "r") as f:
        assert len(a) == len(f["time"])
    # at t = 0 one fibre along x, one along y, equal lengths: a = I/2, a12 = 0
    assert a[0, 1:4] == pytest.approx([0.5, 0.5, 0.0], abs=1e-12)
    assert np.allclose(a[:, 1] + a[:, 2], 1.0)  # trace 1 at every record
    from PIL import Image

    with Image.open(tmp_path / "fibres_fluid.gif") as im:
        assert im.n_frames == 5  # snapshots at 0.005 ... 0.02 s (and t = 0 if taken)
