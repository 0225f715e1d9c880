"""Flexible bodies through case files, the results file and coupled runs with the mock-drag
worker (f_i = c l_i (U - v_i) on each surface node, l_i its tributary length)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from mbs_server.case import load_case
from mbs_server.case_build import build_system
from mbs_server.fem import GeneralizedLoad
from mbs_server.measures import plane_stress_history
from mbs_server.schema import CaseError
from mbs_server.static import solve_static

ROOT = Path(__file__).resolve().parents[1]
CASE4 = ROOT / "cases" / "paper_case4_deformable_cell.yaml"

BEAM = {
    "name": "beam_in_stream",
    "time": {"end": 6.0, "dt": 5.0e-3},
    "bodies": [
        {
            "type": "ancf_beam",
            "name": "beam",
            "start": [0.0, 0.0],
            "end": [0.0, 1.0],
            "elements": 4,
            "E": 1.0e4,
            "A": 1.0e-2,
            "I": 1.0e-4,
            "density": 100.0,
            "boundary": {"start": "clamped"},
            "surface": {"type": "centreline", "per_element": 8},
        }
    ],
    "solver": {"rho_inf": 0.9, "coupling": "linearized"},
    "fluid": {"model": "mock-drag", "U": [0.016, 0.0], "c": 5.0, "dt": 5.0e-3},
    "output": {"every": 10},
}

DISC = {
    "name": "disc_in_stream",
    "time": {"end": 1.0, "dt": 1.0e-2},
    "bodies": [
        {
            "type": "plane_stress",
            "name": "disc",
            "element": "q9",
            "mesh": {"type": "disc", "centre": [0.0, 0.0], "radius": 0.01, "divisions": 2},
            "E": 1.0e5,
            "nu": 0.3,
            "density": 1000.0,
        }
    ],
    # rtol 1e-8: one ulp of a position (up to 0.4 m here) changes the elastic forces by
    # E t ulp(x) ~ 5e-12 N/m, ~5e-10 of a node's drag: Newton's floor (docs/flexible.md)
    "solver": {"rho_inf": 0.9, "coupling": "linearized", "rtol": 1.0e-8},
    "fluid": {"model": "mock-drag", "U": [0.5, 0.0], "c": 5.0, "dt": 1.0e-2},
}


def test_case4_builds_a_plane_stress_cell_like_the_rigid_one_of_case3():
    case = load_case(CASE4)
    s = build_system(case)
    (b,) = s.bodies
    assert b.kind == "plane_stress" and b.order == 2 and b.ndof == 914
    assert s.n_nodes == 48 and not s.dense
    r = 4e-6
    assert b.mass_matrix().sum() / 2 == pytest.approx(1000.0 * np.pi * r * r, rel=1e-5)
    x = s.surface_nodes(s.q0())
    np.testing.assert_allclose(np.linalg.norm(x - [42.5e-6, 6e-6], axis=1), r, rtol=1e-12)
    np.testing.assert_allclose(
        s.surface_velocities(s.q0(), s.v0()), np.tile([0.4224, 0.0], (48, 1))
    )
    # gravity (the body force) acts on the cell: total 3200 m/s^2 times its mass
    assert s.Q_gravity[0::2].sum() == pytest.approx(3200.0 * 1000.0 * np.pi * r * r, rel=1e-5)


@pytest.mark.parametrize(
    "edit, needles",
    [
        (lambda b: b.update(nu=0.5), ["bodies[0].nu", "0.5", "<= 0.4999"]),
        (lambda b: b.update(E=-1.0), ["bodies[0].E", "> 0", "Pa"]),
        (lambda b: b["mesh"].update(type="ellipse"), ["bodies[0].mesh.type", "disc, rectangle"]),
        (lambda b: b["mesh"].pop("radius"), ["bodies[0].mesh.radius", "missing", "m"]),
        (lambda b: b.update(element="q8"), ["bodies[0].element", "q4, q9"]),
        (lambda b: b.update(clamped=["left"]), ["bodies[0].clamped", "rectangle"]),
    ],
)
def test_plane_stress_errors_name_the_field(tmp_path, edit, needles, write_case):
    c = yaml.safe_load(yaml.safe_dump(DISC))
    edit(c["bodies"][0])
    with pytest.raises(CaseError) as ei:
        load_case(write_case(c))
    for n in needles:
        assert n in str(ei.value), (n, str(ei.value))


@pytest.mark.parametrize(
    "edit, needles",
    [
        (
            lambda c: c["bodies"][0]["boundary"].update(start="welded"),
            ["bodies[0].boundary.start", "'welded'", "clamped"],
        ),
        (lambda c: c["bodies"][0].update(end=[0.0, 0.0]), ["bodies[0].end", "length"]),
        (
            lambda c: c["bodies"][0].update(surface={"type": "faces"}),
            ["bodies[0].surface.thickness", "missing"],
        ),
        (lambda c: c["bodies"][0].update(I=0.0), ["bodies[0].I", "> 0", "m^4"]),
        (
            lambda c: c.update(constraints=[{"type": "lock", "body": "beam", "coordinate": "x"}]),
            ["constraints[0].type", "'lock'", "flexible", "fixed"],
        ),
    ],
)
def test_beam_errors_name_the_field(tmp_path, edit, needles, write_case):
    c = yaml.safe_load(yaml.safe_dump(BEAM))
    edit(c)
    with pytest.raises(CaseError) as ei:
        load_case(write_case(c))
    for n in needles:
        assert n in str(ei.value), (n, str(ei.value))


def test_case_loads_of_a_beam_match_euler_bernoulli(tmp_path, write_case):
    c = yaml.safe_load(yaml.safe_dump(BEAM))
    b = c["bodies"][0]
    b.update(surface=None, tip_load=[1e-4, 0.0], distributed_load=[2e-4, 0.0])
    s = build_system(load_case(write_case(c)))
    res = solve_static(s, steps=1)
    EI, L = 1.0e4 * 1.0e-4, 1.0
    ref = 1e-4 * L**3 / (3 * EI) + 2e-4 * L**4 / (8 * EI)
    assert s.bodies[0].point(res.q, (L, 0.0))[0] == pytest.approx(ref, rel=1e-6)


@pytest.mark.slow
@pytest.mark.e2e
def test_coupled_beam_in_a_drag_stream_settles_to_the_static_deflection(
    tmp_path, run_case, write_case
):
    """A clamped vertical beam in the mock stream: the run (dense path, 23 unknowns) must
    settle on the static solution under the same nodal drag forces (c U l_i), and that on
    Euler-Bernoulli's q L^4 / (8 EI) with q = c U."""
    case = write_case(BEAM)
    out = tmp_path / "beam.h5"
    r = run_case(case, out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] and f.attrs["coupling"] == "linearized"
        g = f["bodies/beam"]
        assert g.attrs["kind"] == "ancf_beam" and g.attrs["elements"] == 4
        q = g["q"][:]
        F = g["fsi_force"][:]
    s = build_system(load_case(case))
    (b,) = s.bodies
    tip = b.point(q[-1], (1.0, 0.0))[0]
    # static reference with the worker's lumped forces at rest
    x = s.surface_nodes(s.q0())
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    lengths = np.zeros(len(x))
    lengths[:-1] += seg / 2
    lengths[1:] += seg / 2
    f = 5.0 * 0.016 * lengths
    J = b.point_jacobian_sparse(s.q0(), s.surfaces[0].points)
    Qf = J.T @ np.stack([f, np.zeros_like(f)], axis=1).ravel()
    s.add(GeneralizedLoad(b, Qf))
    s.assemble()
    ref = b.point(solve_static(s, steps=1).q, (1.0, 0.0))[0]
    assert tip == pytest.approx(ref, rel=2e-3)  # the worker uses the deformed lengths
    assert tip == pytest.approx(5.0 * 0.016 / (8 * 1.0), rel=5e-3)  # Euler-Bernoulli
    assert F[-1, 0] == pytest.approx(5.0 * 0.016 * 1.0, rel=1e-3)  # c U L once at rest


@pytest.mark.slow
@pytest.mark.e2e
def test_coupled_stiff_disc_is_dragged_like_a_rigid_one(tmp_path, run_case, write_case):
    """A stiffish plane-stress disc (sparse path, 130 coordinates) released at rest in the mock
    stream: m x'' = c P (U - x'), x = U (t - tau (1 - exp(-t/tau))), tau = m / (c P), with P
    the perimeter of the surface polygon and m the mesh's mass. The results file gives back
    the centre and shape through mbs_server.measures."""
    case = write_case(DISC)
    out = tmp_path / "disc.h5"
    r = run_case(case, out)
    assert r.returncode == 0, r.stderr
    h = plane_stress_history(out)
    s = build_system(load_case(case))
    (b,) = s.bodies
    x = s.surface_nodes(s.q0())
    P = np.sum(np.linalg.norm(np.roll(x, -1, axis=0) - x, axis=1))
    m = b.mass_matrix().sum() / 2
    tau = m / (5.0 * P)
    t = h["t"]
    ref = 0.5 * (t - tau * (1 - np.exp(-t / tau)))
    # generalized-alpha's second-order error at dt = tau / 31: ~1e-4 of the travel
    assert np.max(np.abs(h["x"] - ref)) < 3e-4 * ref[-1]
    assert np.max(np.abs(h["y"])) < 1e-12 and np.max(np.abs(h["theta"])) < 1e-9
    # inertia against drag strains it by ~m a / (E t R) = 1.6e-4
    assert 0 < np.max(np.abs(h["taylor"])) < 1e-3
    # mbs-server plot draws the disc's centre of mass, not a node
    from mbs_server.output import open_results
    from mbs_server.plot import _centres, plot_results

    with open_results(out) as f:
        c, what = _centres(f["bodies/disc"])
    np.testing.assert_allclose(c[:, 0], h["x"], rtol=0, atol=1e-15)
    assert "centre of mass" in what
    assert {p.name for p in plot_results(out)} >= {"disc_forces.png", "disc_trajectory.png"}


def test_centre_of_mass_and_fluid_torque_of_flexible_bodies(tmp_path, write_case):
    """Body.centre_of_mass from the consistent mass matrix: the disc's area centroid and the
    beam's mid-point, also after a rigid motion; the fluid torque of a flexible body about it
    equals sum r x f computed by hand (it was NaN before)."""
    from mbs_server.driver import body_resultants

    s = build_system(load_case(write_case(DISC)))
    (b,) = s.bodies
    q = s.q0()
    np.testing.assert_allclose(b.centre_of_mass(q), b.cvec @ q.reshape(-1, 2), atol=1e-18)
    np.testing.assert_allclose(b.centre_of_mass(q), [0.0, 0.0], atol=1e-15)
    # rotate by 0.7 rad about (0.003, -0.002) and move: the centre follows exactly
    th, p = 0.7, np.array([0.003, -0.002])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    qr = ((q.reshape(-1, 2) - p) @ R.T + p + [0.05, 0.01]).ravel()
    c = R @ (-p) + p + [0.05, 0.01]
    np.testing.assert_allclose(b.centre_of_mass(qr), c, rtol=0, atol=1e-15)
    # torque of tangential nodal forces about the centre
    x = s.surface_nodes(qr)
    r = x - c
    f = np.column_stack([-r[:, 1], r[:, 0]]) * 3.0
    F, T = body_resultants(s, qr, f)["disc"]
    assert np.isfinite(T)
    assert T == pytest.approx(3.0 * np.sum(r[:, 0] ** 2 + r[:, 1] ** 2), rel=1e-12)
    np.testing.assert_allclose(F, f.sum(axis=0), atol=1e-15)

    beam = build_system(load_case(write_case(BEAM, "beam.yaml"))).bodies[0]
    np.testing.assert_allclose(beam.centre_of_mass(beam.q0), [0.0, 0.5], atol=1e-14)
