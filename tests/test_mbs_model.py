"""Multibody model and generalized-alpha integrator against analytic and ODE references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mbs_server.assembly import blocks_matrix as _blocks_matrix
from mbs_server.bodies import Marker, RigidBody2D
from mbs_server.constraints import CoordinateConstraint, PointConstraint, PrismaticJoint
from mbs_server.integrator import AlphaParameters, ConvergenceError, GeneralizedAlpha
from mbs_server.loads import Load, SpringDamper
from mbs_server.surfaces import FluidLoad, Surface, circle_points
from mbs_server.system import System
from mbs_server.timefunction import TimeFunction

G, L, M = 9.81, 1.0, 1.0
J = M * L**2 / 12  # slender bar about its centre


def pendulum(theta0: float) -> System:
    """A bar pinned at its upper end to the origin; theta measured from hanging down."""
    s = System(gravity=(0.0, -G))
    c = 0.5 * L * np.array([np.sin(theta0), -np.cos(theta0)])
    b = s.add(RigidBody2D("bar", M, J, q0=(c[0], c[1], theta0)))
    s.add(PointConstraint(Marker(b, (0.0, L / 2)), Marker(None, (0.0, 0.0)), name="pin"))
    s.assemble()
    return s


def pendulum_reference(theta0: float, T: float):
    JO = J + M * (L / 2) ** 2
    return solve_ivp(
        lambda t, y: [y[1], -M * G * (L / 2) / JO * np.sin(y[0])],
        (0, T),
        [theta0, 0.0],
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )


def test_alpha_parameters_from_rho():
    p = AlphaParameters.from_rho(1.0)
    assert (p.alpha_m, p.alpha_f, p.gamma, p.beta) == pytest.approx((0.5, 0.5, 0.5, 0.25))
    p = AlphaParameters.from_rho(0.0)
    assert p.gamma == pytest.approx(0.5 + p.alpha_f - p.alpha_m)
    with pytest.raises(ValueError, match="rho_inf"):
        AlphaParameters.from_rho(1.5)


@pytest.mark.parametrize("formulation", ["index3", "index2-stabilized"])
def test_pendulum_converges_at_second_order_and_holds_the_pin(formulation):
    T, theta0 = 1.0, np.pi / 2
    ref = pendulum_reference(theta0, T).sol(T)[0]
    errors = []
    for n in (100, 200, 400):
        s = pendulum(theta0)
        it = GeneralizedAlpha(s, rho_inf=0.9, formulation=formulation)
        it.initialize()
        worst = 0.0
        for _ in range(n):
            st = it.step(T / n)
            worst = max(worst, float(np.max(np.abs(s.constraint_residual(st.q, st.t)))))
        assert worst <= 1e-12, f"pin drifted by {worst:.2e} m"
        errors.append(abs(st.q[2] - ref))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.9), f"errors {errors}, observed orders {orders}"
    assert errors[-1] < 2e-5


def test_index3_trapezoidal_is_unstable_and_the_stabilized_form_is_not():
    """rho_inf = 1 on index 3 (Newmark trapezoidal) lets the multipliers oscillate with
    growing amplitude (Cardona & Géradin 1989); the stabilized index-2 form stays bounded."""
    h, n = 0.0193, 400  # ~ T/100 for the pendulum released horizontally
    s = pendulum(np.pi / 2)
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index3")
    it.initialize()
    with pytest.raises(ConvergenceError, match="did not converge"):
        for _ in range(n):
            it.step(h)
    s = pendulum(np.pi / 2)
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized")
    it.initialize()
    lam_max = 0.0
    for _ in range(n):
        lam_max = max(lam_max, float(np.max(np.abs(it.step(h).lam))))
    assert lam_max < 4 * M * G  # the physical pin force stays below 2.5 m g here


def _energy(st):
    x, y, th = st.q
    vx, vy, om = st.v
    return 0.5 * M * (vx**2 + vy**2) + 0.5 * J * om**2 + M * G * y


def _period(th0):
    import scipy.special as ss

    JO = J + M * (L / 2) ** 2
    return 4 / np.sqrt(M * G * L / 2 / JO) * ss.ellipk(np.sin(th0 / 2) ** 2)


def turning_point_energies(it, h, n_steps):
    """Energies at the turning points on the release side (omega changes sign from + to -),
    linearly interpolated between the two steps around each: the same phase of the numerical
    orbit every period, so their change is the drift without the in-period oscillation."""
    prev, out = it.state, []
    for _ in range(n_steps):
        st = it.step(h)
        if prev.v[2] > 0 >= st.v[2] and st.q[2] > 0:
            f = prev.v[2] / (prev.v[2] - st.v[2])
            out.append((1 - f) * _energy(prev) + f * _energy(st))
        prev = st
    return np.array(out)


@pytest.mark.slow
def test_energy_with_rho_one_does_not_drift_over_100_periods():
    """Issue 4's target: drift <= 1e-6 of m g L / 2 over 100 periods at rho_inf = 1."""
    th0 = np.pi / 2
    n_per = 100
    it = GeneralizedAlpha(pendulum(th0), rho_inf=1.0, formulation="index2-stabilized")
    E0 = _energy(it.initialize())
    Et = turning_point_energies(it, _period(th0) / n_per, 100 * n_per)
    assert len(Et) >= 99
    drift = np.abs(Et - E0) / (M * G * L / 2)
    # a correction along C_q(q_{n+1}) alone drained 2.8e-5 per period here (2.8e-3 in all)
    assert drift.max() <= 1e-6, drift.max()


def test_step_is_symmetric_at_rho_one():
    """At rho_inf = 1 a step with -h from the new state returns the old state."""
    it = GeneralizedAlpha(pendulum(np.pi / 2), rho_inf=1.0, formulation="index2-stabilized")
    it.initialize()
    for _ in range(7):
        it.step(0.02)
    old = it.state
    it.step(0.02)
    back = it.step(-0.02)
    assert back.t == pytest.approx(old.t, abs=1e-15)
    assert np.max(np.abs(back.q - old.q)) < 1e-12
    assert np.max(np.abs(back.v - old.v)) < 1e-9  # Newton's tolerance on the residual
    assert np.max(np.abs(back.lam - old.lam)) < 1e-7 * M * G


def test_prismatic_joint_slide_under_gravity():
    alpha = np.deg2rad(30)
    s = System(gravity=(0.0, -G))
    b = s.add(RigidBody2D("block", 2.0, 0.1, q0=(0.0, 0.0, 0.0)))
    s.add(
        PrismaticJoint(
            Marker(None, (0.0, 0.0)), Marker(b, (0.0, 0.0)), axis=(np.cos(alpha), -np.sin(alpha))
        )
    )
    s.assemble()
    it = GeneralizedAlpha(s)
    it.initialize()
    for _ in range(100):
        st = it.step(0.01)
    d = 0.5 * G * np.sin(alpha) * st.t**2
    assert st.q[0] == pytest.approx(d * np.cos(alpha), rel=1e-9)
    assert st.q[1] == pytest.approx(-d * np.sin(alpha), rel=1e-9)
    assert abs(st.q[2]) < 1e-13
    # normal reaction: m g cos(alpha) along the axis normal
    assert abs(st.lam[0]) == pytest.approx(2.0 * G * np.cos(alpha), rel=1e-9)


def test_prescribed_rotation_and_spring_oscillator():
    k, m, x0 = 50.0, 0.5, 0.1
    s = System()
    b = s.add(RigidBody2D("mass", m, 0.01, q0=(x0, 0.0, 0.0)))
    s.add(CoordinateConstraint(b, 1))
    s.add(CoordinateConstraint(b, 2, TimeFunction(rate=7.0)))
    s.add(SpringDamper(Marker(b, (0.0, 0.0)), Marker(None, (-1.0, 0.0)), k, 0.0, rest_length=1.0))
    s.assemble()
    it = GeneralizedAlpha(s, rho_inf=0.9)
    it.initialize()
    for _ in range(1000):
        st = it.step(1e-3)
    w = np.sqrt(k / m)
    assert st.q[0] == pytest.approx(x0 * np.cos(w * st.t), abs=2e-5)
    assert st.q[2] == pytest.approx(7.0 * st.t, abs=1e-12)


def test_load_and_initial_inconsistency_are_reported():
    s = System()
    b = s.add(RigidBody2D("b", 1.0, 1.0, q0=(0.0, 0.0, 0.0)))
    s.add(Load(Marker(b, (0.0, 0.0)), (TimeFunction(2.0), TimeFunction(0.0)), TimeFunction(0.5)))
    s.add(PointConstraint(Marker(b, (1.0, 0.0)), Marker(None, (0.5, 0.0)), name="bad pin"))
    s.assemble()
    with pytest.raises(ValueError, match="violates constraint 'bad pin'"):
        GeneralizedAlpha(s).initialize()


def test_dense_and_sparse_linear_algebra_agree():
    """Small systems take the dense path; large ones (flexible bodies) the sparse one."""
    out = []
    for dense in (True, False):
        s = pendulum(1.0)
        if not dense:
            s.dense = False
            s.M = __import__("scipy.sparse").sparse.csr_matrix(s.M)
        it = GeneralizedAlpha(s, formulation="index2-stabilized")
        it.initialize()
        for _ in range(50):
            st = it.step(0.01)
        out.append(np.concatenate([st.q, st.v, st.lam]))
    np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("as_blocks", [True, False])
def test_fluid_load_dense_path_matches_sparse_and_finite_differences(as_blocks):
    """Small systems evaluate the linearised fluid load with dense matrices: the same Q, K, D
    as the sparse path, and K, D equal to -dQ/dq, -dQ/dv by central differences."""
    rng = np.random.default_rng(3)
    n = 12
    systems = []
    for _ in range(2):
        s = System()
        b = s.add(RigidBody2D("disc", 2.0, 0.3, q0=(0.1, -0.2, 0.4)))
        s.add(RigidBody2D("other", 1.0, 0.1, q0=(1.0, 0.0, 0.0)))
        s.add(Surface("disc", b, circle_points(0.5, n)))
        s.assemble()
        systems.append(s)
    f0 = rng.normal(size=(n, 2))
    rows = rng.integers(0, n, 30).astype(np.int32)
    cols = rng.integers(0, n, 30).astype(np.int32)
    blk = rng.normal(size=(30, 2, 2))
    vref = rng.normal(size=(n, 2))
    q = np.array([0.1, -0.2, 0.4, 1.0, 0.0, 0.0]) + rng.normal(size=6) * 0.1
    v = rng.normal(size=6)
    dense, sparse = systems
    sparse.dense = False
    out = []
    for s in systems:
        D = None if as_blocks else _blocks_matrix(rows, cols, blk, n)
        s.fluid = FluidLoad(f0, D=D, v_ref=vref, blocks=(rows, cols, blk) if as_blocks else None)
        K, Dm = s.fluid_tangents(q, v)
        out.append(
            (
                s.fluid_generalized(q, v),
                np.asarray(K.todense() if hasattr(K, "todense") else K),
                np.asarray(Dm.todense() if hasattr(Dm, "todense") else Dm),
            )
        )
    for a, b in zip(out[0], out[1], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    Q, K, Dm = out[0]
    eps = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = eps
        dq = (dense.fluid_generalized(q + e, v) - dense.fluid_generalized(q - e, v)) / (2 * eps)
        dv = (dense.fluid_generalized(q, v + e) - dense.fluid_generalized(q, v - e)) / (2 * eps)
        np.testing.assert_allclose(K[:, j], -dq, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(Dm[:, j], -dv, rtol=1e-6, atol=1e-8)
