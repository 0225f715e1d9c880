"""The Python API as a user meets it: runs to a time with sensors, the system's energy, loads
switched off and on, and the beam's integration rules; each against an analytic solution."""

from __future__ import annotations

import numpy as np
import pytest

from mbs_server.ancf import INTEGRATION, ANCFBeam2D
from mbs_server.bodies import Marker, RigidBody2D
from mbs_server.constraints import CoordinateConstraint, PointConstraint
from mbs_server.fem import GeneralizedLoad
from mbs_server.loads import Load, SpringDamper
from mbs_server.sensors import BodySensor, EnergySensor, PointSensor
from mbs_server.static import solve_static
from mbs_server.system import System
from mbs_server.timefunction import TimeFunction

G = 9.81


def pendulum(theta0: float, length: float = 1.0, mass: float = 1.0) -> System:
    """A bar pinned at its upper end to the origin; theta from hanging down."""
    s = System(gravity=(0.0, -G))
    c = 0.5 * length * np.array([np.sin(theta0), -np.cos(theta0)])
    b = s.add(RigidBody2D("bar", mass, mass * length**2 / 12, q0=(c[0], c[1], theta0)))
    s.add(PointConstraint(Marker(b, (0.0, length / 2)), Marker(None, (0.0, 0.0)), name="pin"))
    s.assemble()
    return s


def oscillator(k: float = 50.0, m: float = 2.0, x0: float = 0.1) -> tuple[System, RigidBody2D]:
    """A mass on a spring to the ground along x (y and theta locked)."""
    s = System()
    b = s.add(RigidBody2D("mass", m, 1.0, q0=(x0, 0.0, 0.0)))
    s.add(CoordinateConstraint(b, 1))
    s.add(CoordinateConstraint(b, 2))
    s.add(
        SpringDamper(
            Marker(b, (0.0, 0.0)), Marker(None, (0.0, 0.0)), k, rest_length=0.0, name="spring"
        )
    )
    s.assemble()
    return s, b


# --------------------------------------------------------------------------------------------
# runs with sensors
# --------------------------------------------------------------------------------------------


def test_run_records_a_free_fall_exactly():
    """Constant acceleration: the generalized-alpha step is exact for y = -g t^2 / 2, and the
    energy (kinetic + gravity) stays zero."""
    s = System(gravity=(0.0, -G))
    b = s.add(RigidBody2D("ball", 0.5, 1e-3, q0=(0.0, 0.0, 0.0)))
    s.assemble()
    rec = s.run(1.0, 0.01, sensors=[BodySensor(b), BodySensor(b, "v"), EnergySensor()])
    t = rec["t"]
    assert len(t) == 101 and t[-1] == pytest.approx(1.0, abs=1e-12)
    assert rec["ball.q"].shape == (101, 3) and rec["energy"].shape == (101, 4)
    np.testing.assert_allclose(rec["ball.q"][:, 1], -0.5 * G * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec["ball.v"][:, 1], -G * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec["energy"][:, 0], 0.25 * G**2 * t**2, rtol=1e-12)
    np.testing.assert_allclose(rec["energy"][:, 2], -0.25 * G**2 * t**2, rtol=1e-12)
    assert np.max(np.abs(rec["energy"][:, 3])) < 1e-12


def test_run_samples_every_and_continues_from_the_integrator():
    s, b = oscillator()
    first = s.run(0.5, 0.01, sensors=[BodySensor(b)], every=10, rho_inf=1.0)
    assert len(first["t"]) == 6 and first["t"][-1] == pytest.approx(0.5)
    second = s.run(1.0, 0.01, sensors=[BodySensor(b)], integrator=first.integrator)
    whole = s.run(1.0, 0.01, sensors=[BodySensor(b)], rho_inf=1.0)
    assert second["t"][0] == first["t"][-1]
    np.testing.assert_array_equal(second["mass.q"][-1], whole["mass.q"][-1])
    with pytest.raises(ValueError, match="unique"):
        s.run(0.1, 0.01, sensors=[BodySensor(b), BodySensor(b)])


def test_point_sensor_follows_a_pendulum_tip_on_its_circle():
    s = pendulum(np.pi / 3)
    bar = s.body("bar")
    rec = s.run(
        1.0, 1e-3, sensors=[PointSensor(bar, (0.0, -0.5), name="tip"), BodySensor(bar, "com")]
    )
    r = np.linalg.norm(rec["tip"], axis=1)
    np.testing.assert_allclose(r, 1.0, atol=1e-10)  # the tip stays at the bar's length
    np.testing.assert_allclose(np.linalg.norm(rec["bar.com"], axis=1), 0.5, atol=1e-10)


# --------------------------------------------------------------------------------------------
# energy
# --------------------------------------------------------------------------------------------


def test_energy_of_a_linear_oscillator_is_conserved_at_rho_inf_1():
    """At rho_inf = 1 the scheme is the trapezoidal rule: a linear oscillator keeps its
    energy 1/2 k x0^2 to round-off."""
    s, _ = oscillator(k=50.0, x0=0.1)
    rec = s.run(5.0, 0.01, sensors=[EnergySensor()], rho_inf=1.0)
    e = rec["energy"]
    assert e[0] == pytest.approx([0.0, 0.25, 0.0, 0.25])
    assert np.max(np.abs(e[:, 3] - 0.25)) < 1e-12
    assert np.max(e[:, 0]) == pytest.approx(0.25, rel=1e-3)  # all of it kinetic at x = 0


@pytest.mark.parametrize("rho_inf", [1.0, 0.9])
def test_pendulum_energy_error_is_second_order(rho_inf):
    """The large-amplitude pendulum (nonlinear): its energy error shrinks as h^2."""
    errs = []
    for h in (0.01, 0.005, 0.0025):
        rec = pendulum(np.pi / 2).run(2.0, h, sensors=[EnergySensor()], rho_inf=rho_inf)
        e = rec["energy"]
        assert e[0, 0] == 0.0 and e[0, 2] == pytest.approx(0.0, abs=1e-15)  # at y = 0
        errs.append(np.max(np.abs(e[:, 3] - e[0, 3])) / (G * 0.5))
    rates = np.log2(np.array(errs[:-1]) / errs[1:])
    assert errs[-1] < 1e-4 and np.all(np.abs(rates - 2.0) < 0.1), (errs, rates)


def test_gravity_potential_is_m_g_y():
    s = System(gravity=(0.0, -G))
    s.add(RigidBody2D("a", 2.0, 1.0, q0=(3.0, 1.5, 0.7)))
    s.assemble()
    e = s.energy(s.q0(), np.array([1.0, 2.0, 3.0]))
    assert e.gravity == pytest.approx(2.0 * G * 1.5)
    assert e.kinetic == pytest.approx(0.5 * 2.0 * 5.0 + 0.5 * 1.0 * 9.0)
    assert e.strain == 0.0 and e.total == pytest.approx(e.kinetic + e.gravity)


BL, BE, RHO, BH = 2.0, 2.1e11, 7850.0, 0.02
BA, BI = BH * BH, BH**4 / 12


def cantilever(n: int, tip, integration: str = "full"):
    s = System()
    b = s.add(
        ANCFBeam2D("beam", (0.0, 0.0), (BL, 0.0), n, BE, BA, BI, RHO, integration=integration)
    )
    s.add(b.clamp("start"))
    s.add(GeneralizedLoad(b, b.tip_load(tip), name="tip"))
    s.assemble()
    return s, b


@pytest.mark.parametrize("integration", list(INTEGRATION))
def test_cantilever_strain_energy_is_half_the_load_times_the_deflection(integration):
    """Clapeyron: a linear-elastic cantilever under a tip load P stores U = P delta / 2, and
    delta = P L^3 / (3 EI) (Euler-Bernoulli; Hermite elements are nodally exact)."""
    EI = BE * BI
    P = 1e-5 * 3 * EI / BL**3  # delta = 1e-5 m: linear regime
    s, b = cantilever(4, (0.0, -P), integration)
    res = solve_static(s, steps=1)
    delta = -b.point(res.q, (BL, 0.0))[1]
    assert delta == pytest.approx(P * BL**3 / (3 * EI), rel=1e-7)
    e = s.energy(res.q, np.zeros(s.n_q))
    assert e.kinetic == 0.0 and e.gravity == 0.0
    assert e.strain == pytest.approx(0.5 * P * delta, rel=1e-8)


# --------------------------------------------------------------------------------------------
# loads switched off and on
# --------------------------------------------------------------------------------------------


def _pushed(force: float = 3.0, m: float = 1.5):
    s = System()
    b = s.add(RigidBody2D("block", m, 0.1, q0=(0.0, 0.0, 0.0)))
    s.add(Load(Marker(b, (0.0, 0.0)), (TimeFunction(force), TimeFunction(0.0)), name="push"))
    s.assemble()
    return s, b


def test_a_switched_off_load_leaves_the_body_at_rest():
    s, b = _pushed()
    s.switch("push", on=False)
    rec = s.run(1.0, 0.01, sensors=[BodySensor(b), BodySensor(b, "v")])
    assert np.all(rec["block.q"] == 0.0) and np.all(rec["block.v"] == 0.0)


def test_a_load_switched_on_again_acts_as_before():
    """Off, then on (same system, nothing rebuilt): x = F t^2 / (2 m), exact for a constant
    force; a fresh integrator starts from rest."""
    F, m = 3.0, 1.5
    s, b = _pushed(F, m)
    load = s.force_element("push")
    load.switch_off()
    assert s.forces(s.q0(), s.v0(), 0.0)[0] == 0.0
    load.switch_on()
    assert load.active
    rec = s.run(1.0, 0.01, sensors=[BodySensor(b)])
    np.testing.assert_allclose(rec["block.q"][:, 0], F * rec["t"] ** 2 / (2 * m), atol=1e-12)


def test_switching_mid_run_stops_the_push():
    """Pushed for 0.5 s, then released: the body coasts at the speed it had, F t1 / m, to
    within the impulse of one step F h / m (the scheme spreads the switch over the step
    after it: here half a step's impulse more, and a transient of the acceleration
    variable that rho_inf < 1 damps out)."""
    F, m, t1 = 3.0, 1.5, 0.5
    s, b = _pushed(F, m)
    first = s.run(t1, 0.01, sensors=[BodySensor(b, "v")])
    assert first["block.v"][-1, 0] == pytest.approx(F * t1 / m, rel=1e-12)
    s.switch("push", on=False)
    rest = s.run(1.0, 0.01, sensors=[BodySensor(b, "v")], integrator=first.integrator)
    v = rest["block.v"][:, 0]
    assert abs(v[-1] - F * t1 / m) <= F * 0.01 / m
    dv = np.abs(np.diff(v[-20:]))  # no force left: the scheme's transient dies out
    assert np.all(dv[1:] < dv[:-1]) and dv[-1] < 1e-10, dv
    with pytest.raises(KeyError):
        s.switch("no such load", on=False)


def test_a_switched_off_spring_stores_no_energy():
    s, _ = oscillator()
    s.switch("spring", on=False)
    assert s.energy(s.q0(), s.v0()).strain == 0.0
    s.switch("spring", on=True)
    assert s.energy(s.q0(), s.v0()).strain == pytest.approx(0.25)


# --------------------------------------------------------------------------------------------
# integration rules of the ANCF beam
# --------------------------------------------------------------------------------------------


def test_integration_rules_have_the_points_their_names_say():
    assert INTEGRATION == {"full": (5, 3), "reduced-4-2": (4, 2), "reduced-3-2": (3, 2)}
    for name, (na, nb) in INTEGRATION.items():
        b = ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.0), 2, 1e7, 1e-2, 2e-6, 100.0, integration=name)
        assert (len(b._xa), len(b._xb)) == (na, nb)
    with pytest.raises(ValueError, match="ambiguous.*reduced-3-2.*reduced-4-2"):
        ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.0), 2, 1e7, 1e-2, 2e-6, 100.0, integration="reduced")


def test_the_rules_agree_in_the_linear_regime_and_4_2_is_nearer_full_when_deformed():
    """Small deformation: every integrand is within each rule's exact degree, so all three
    give one stiffness. Large deformation: the axial term is no polynomial of low degree and
    4 axial points come closer to the 5 of 'full' than 3 do."""
    rng = np.random.default_rng(1)
    beams = {
        k: ANCFBeam2D("b", (0.3, -0.1), (1.5, 0.8), 3, 1e7, 1e-2, 2e-6, 100.0, integration=k)
        for k in INTEGRATION
    }
    q0 = beams["full"].q0
    dq = 1e-6 * rng.standard_normal(len(q0))
    K = {k: b.internal_tangents(q0, None)[0].toarray() for k, b in beams.items()}
    scale = np.max(np.abs(K["full"]))
    for k in ("reduced-4-2", "reduced-3-2"):
        assert np.max(np.abs(K[k] - K["full"])) < 1e-10 * scale
    for _ in range(5):
        q = q0 + 0.05 * rng.standard_normal(len(q0))
        U = {k: b.strain_energy(q) for k, b in beams.items()}
        d42, d32 = abs(U["reduced-4-2"] - U["full"]), abs(U["reduced-3-2"] - U["full"])
        assert 0 < d42 < d32, (d42, d32)
    assert all(b.strain_energy(q0 + dq) >= 0 for b in beams.values())


def test_case_integration_names(tmp_path):
    import yaml

    from mbs_server.case import load_case
    from mbs_server.schema import CaseError

    case = {
        "name": "beam",
        "time": {"end": 0.01, "dt": 1e-3},
        "bodies": [
            {
                "type": "ancf_beam",
                "name": "b",
                "start": [0.0, 0.0],
                "end": [1.0, 0.0],
                "elements": 2,
                "E": 1e7,
                "A": 1e-2,
                "I": 2e-6,
                "density": 100.0,
                "integration": "reduced-4-2",
            }
        ],
        "fluid": {"model": "mock-drag"},
    }
    p = tmp_path / "beam.yaml"
    p.write_text(yaml.safe_dump(case))
    assert load_case(p, check_fluid_section=False)["bodies"][0]["integration"] == "reduced-4-2"
    case["bodies"][0]["integration"] = "reduced"
    p.write_text(yaml.safe_dump(case))
    with pytest.raises(
        CaseError,
        match="integration: 'reduced' is not allowed: one of full, reduced-4-2, reduced-3-2",
    ):
        load_case(p, check_fluid_section=False)


@pytest.mark.slow
def test_the_example_in_docs_mbs_runs(capsys):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "mbs.md").read_text()
    code = text.split("## Python API", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    ns: dict = {}
    exec(compile(code, "docs/mbs.md", "exec"), ns)  # noqa: S102
    out = capsys.readouterr().out
    assert "energy error 4.3e-05 J/m" in out, out
    np.testing.assert_array_equal(ns["still"]["tip"][-1], [1.0, 0.0])
    assert ns["bent"]["tip"][-1, 1] < -0.1 and ns["bent"]["energy"][-1, 1] > 0
