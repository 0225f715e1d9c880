"""ANCF beam element against finite differences, Euler-Bernoulli, the extensible elastica
(solved here with scipy's solve_bvp), the Euler-Bernoulli cantilever frequency, and the
energy balance of a flexible pendulum."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_bvp, solve_ivp
from scipy.optimize import brentq

from mbs_server import system as model
from mbs_server.ancf import ANCFBeam2D
from mbs_server.fem import GeneralizedLoad
from mbs_server.integrator import GeneralizedAlpha
from mbs_server.static import linear_modes, solve_static
from mbs_server.surfaces import FluidLoad, Surface
from mbs_server.system import System

L, E, RHO = 2.0, 2.1e11, 7850.0
H = 0.02  # square cross-section h x h: L/h = 100
A, I = H * H, H**4 / 12  # noqa: E741
EI, EA = E * I, E * A


def cantilever(n, load=None, dist=None, integration="full"):
    s = System()
    b = s.add(ANCFBeam2D("beam", (0.0, 0.0), (L, 0.0), n, E, A, I, RHO, integration=integration))
    s.add(b.clamp("start"))
    if load is not None:
        s.add(GeneralizedLoad(b, b.tip_load(load)))
    if dist is not None:
        s.add(GeneralizedLoad(b, b.distributed_load(dist)))
    s.assemble()
    return s, b


def elastica_tip(F, L=L, EI=EI, EA=EA):
    """Tip position of a clamped, extensible, shear-rigid (Reissner) elastica under a dead tip
    force F: x' = (1 + e) cos th, y' = (1 + e) sin th, th' = M/EI, M' = -(1 + e)(F_y cos th -
    F_x sin th), e = F.(cos th, sin th)/EA; x = y = th = 0 at X = 0, M(L) = 0. Solved by
    shooting on M(0) (solve_ivp at rtol 1e-13, brentq), checked against solve_bvp."""
    Fx, Fy = F

    def rhs(X, y):
        th, M = y[2], y[3]
        e = (Fx * np.cos(th) + Fy * np.sin(th)) / EA
        return np.array(
            [
                (1 + e) * np.cos(th),
                (1 + e) * np.sin(th),
                M / EI,
                -(1 + e) * (Fy * np.cos(th) - Fx * np.sin(th)),
            ]
        )

    def shoot(M0):
        sol = solve_ivp(
            rhs,
            (0, L),
            [0.0, 0.0, 0.0, M0],
            method="DOP853",
            rtol=1e-13,
            atol=1e-15 * max(1.0, abs(M0)),
        )
        return sol.y[:, -1]

    P = np.hypot(Fx, Fy)
    M0 = brentq(lambda m: shoot(m)[3], -1.01 * P * L, 1.01 * P * L, xtol=1e-15 * P * L, rtol=1e-15)
    tip = shoot(M0)[:2]
    # independent check of the shooting solution with the collocation BVP solver
    X = np.linspace(0, L, 401)
    bvp = solve_bvp(
        rhs,
        lambda ya, yb: np.array([ya[0], ya[1], ya[2], yb[3]]),
        X,
        np.vstack([X, 0 * X, 0 * X, Fy * (L - X)]),
        tol=1e-8,
        max_nodes=100000,
    )
    assert bvp.success and np.linalg.norm(bvp.sol(L)[:2] - tip) < 1e-7 * L
    return tip


@pytest.mark.parametrize("integration", ["full", "reduced-4-2", "reduced-3-2"])
def test_tangent_is_the_derivative_of_the_forces_and_forces_of_the_energy(integration):
    b = ANCFBeam2D("b", (0.3, -0.1), (1.5, 0.8), 3, 1e7, 1e-2, 2e-6, 100.0, integration=integration)
    rng = np.random.default_rng(1)
    q = b.q0 + 0.05 * rng.standard_normal(b.ndof)  # a strongly deformed state
    f = b.internal_forces(q, None)
    K = b.internal_tangents(q, None)[0].toarray()
    h = 1e-6
    Kfd, g = np.zeros_like(K), np.zeros(b.ndof)
    for i in range(b.ndof):
        dq = np.zeros(b.ndof)
        dq[i] = h
        Kfd[:, i] = -(b.internal_forces(q + dq, None) - b.internal_forces(q - dq, None)) / (2 * h)
        g[i] = (b.strain_energy(q + dq) - b.strain_energy(q - dq)) / (2 * h)
    assert np.max(np.abs(K - Kfd)) < 1e-7 * np.max(np.abs(K))
    assert np.max(np.abs(K - K.T)) < 1e-10 * np.max(np.abs(K))
    assert np.max(np.abs(f + g)) < 1e-7 * np.max(np.abs(f))


def test_reference_configuration_is_stress_free_and_rigid_motion_is_too():
    b = ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.0), 4, 1e7, 1e-2, 2e-6, 100.0)
    scale = 1e7 * 1e-2  # EA, N
    assert np.max(np.abs(b.internal_forces(b.q0, None))) < 1e-15 * scale
    th = 1.1
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    q = (b.q0.reshape(-1, 2) @ R.T).ravel()  # rotate positions and slopes
    q[0::4] += 3.0
    assert b.strain_energy(q) < 1e-28 * scale
    assert np.max(np.abs(b.internal_forces(q, None))) < 1e-14 * scale


@pytest.mark.parametrize("n", [1, 2, 4])
def test_small_tip_load_gives_the_euler_bernoulli_deflection(n):
    P = 1e-5 * 3 * EI / L**3  # tip deflection 1e-5 m: linear regime
    s, b = cantilever(n, load=(0.0, -P))
    res = solve_static(s, steps=1)
    tip = b.point(res.q, (L, 0.0))
    ref = P * L**3 / (3 * EI)
    assert tip[1] == pytest.approx(-ref, rel=1e-7)
    # end slope P L^2 / (2 EI) (slope dofs are nodal: exact too)
    assert res.q[b.node_dofs(-1)[3]] == pytest.approx(-P * L**2 / (2 * EI), rel=1e-7)


@pytest.mark.parametrize("n", [2, 4])
def test_small_distributed_load_gives_the_euler_bernoulli_deflection(n):
    qy = 1e-5 * 8 * EI / L**4
    s, b = cantilever(n, dist=(0.0, -qy))
    res = solve_static(s, steps=1)
    # consistent loads: Hermite elements are nodally exact for Euler-Bernoulli beams
    assert b.point(res.q, (L, 0.0))[1] == pytest.approx(-qy * L**4 / (8 * EI), rel=1e-7)
    mid = b.point(res.q, (L / 2, 0.0))[1]
    x = L / 2
    assert mid == pytest.approx(
        -qy * x**2 * (6 * L**2 - 4 * L * x + x**2) / (24 * EI), rel=1e-7 if n % 2 == 0 else 1e-3
    )


def test_elastica_reference_reproduces_the_classical_inextensible_value():
    # Bisshopp & Drucker (1945): P L^2/EI = 1 gives a vertical tip deflection 0.30172 L
    tip = elastica_tip((0.0, -EI / L**2), EA=1e20)
    assert -tip[1] / L == pytest.approx(0.30172, abs=2e-5)
    assert (L - tip[0]) / L == pytest.approx(0.05643, abs=2e-5)


@pytest.mark.parametrize("integration", ["full", "reduced-4-2", "reduced-3-2"])
def test_large_tip_load_converges_to_the_extensible_elastica(integration):
    F = (0.0, -5.0 * EI / L**2)  # P L^2 / EI = 5: tip rotates by about 70 degrees
    ref = elastica_tip(F)
    errors = []
    for n in (4, 8, 16, 32):
        s, b = cantilever(n, load=F, integration=integration)
        res = solve_static(s, steps=5)
        errors.append(np.linalg.norm(b.point(res.q, (L, 0.0)) - ref) / L)
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    # measured (docs/flexible.md): 32 elements 4.4e-7 L (full), 6.7e-7 L (reduced-3-2)
    assert errors[-1] < 1.5e-6, errors
    rates = np.log2(errors[:-1] / errors[1:])
    assert np.all(rates > 1.8), rates  # at least second order in the element length


def test_first_bending_frequency_matches_euler_bernoulli():
    ref = 1.875104**2 * np.sqrt(EI / (RHO * A * L**4)) / (2 * np.pi)
    errs = []
    for n in (2, 4, 8):
        s, _ = cantilever(n)
        f, _ = linear_modes(s, n=2)
        errs.append(abs(f[0] - ref) / ref)
    assert errs[-1] < 1e-5 and errs[0] > errs[1] > errs[2], errs
    # second mode: 4.694091^2 (Euler-Bernoulli)
    f2 = 4.694091**2 * np.sqrt(EI / (RHO * A * L**4)) / (2 * np.pi)
    assert f[1] == pytest.approx(f2, rel=1e-4)


@pytest.mark.slow
def test_first_bending_frequency_from_a_dynamic_run():
    n = 4
    s, b = cantilever(n)
    ref = 1.875104**2 * np.sqrt(EI / (RHO * A * L**4)) / (2 * np.pi)
    # start from the first mode of the discrete model (tip deflection 1e-2 m = L/200),
    # release, time the zero crossings of the tip
    _, modes = linear_modes(s, n=1)
    mode = modes[:, 0] / modes[b.node_dofs(-1)[1], 0]
    q0 = s.q0() + 1e-2 * mode
    T = 1 / ref
    h = T / 200
    # rtol 1e-7: the elastic forces carry a roundoff floor of about EA * 1e-16 (the axial
    # strain |r'| - 1 is a difference of numbers near 1); amplified by the axial stiffness in
    # the iteration matrix it leaves residuals of ~2e-8 of the bending forces here, above the
    # default 1e-10. The displacement error this admits is ~1e-7 relative.
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized", rtol=1e-7)
    it.initialize(q0=q0)
    t, y = [0.0], [b.point(q0, (L, 0.0))[1]]
    for _ in range(int(3.2 * T / h)):
        st = it.step(h)
        t.append(st.t)
        y.append(b.point(st.q, (L, 0.0))[1])
    t, y = np.array(t), np.array(y)
    k = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]
    tz = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])  # upward and downward crossings
    period = 2 * np.mean(np.diff(tz))
    # trapezoidal rule: period error (omega h)^2 / 12 = 8e-5 here, plus the 4-element
    # discretisation error (1e-5) and the amplitude's geometric stiffening (~(1/200)^2)
    assert 1 / period == pytest.approx(ref, rel=2e-4)


def pendulum(n=4):
    """Flexible bar pinned at the origin, released horizontally under gravity."""
    s = System(gravity=(0.0, -9.81))
    b = s.add(ANCFBeam2D("bar", (0.0, 0.0), (1.0, 0.0), n, E=1e7, A=1e-3, I=1e-6, density=1000.0))
    s.add(b.pin("start"))
    s.assemble()
    return s, b


def _energy(s, b, q, v):
    M = s.M
    return 0.5 * v @ (M @ v) + b.strain_energy(q) - s.Q_gravity @ q


def _swing(h, t_end=0.5):
    s, b = pendulum()
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized")
    st = it.initialize()
    E0 = _energy(s, b, st.q, st.v)
    drift = 0.0
    while st.t < t_end - 1e-12:
        st = it.step(h)
        drift = max(drift, abs(_energy(s, b, st.q, st.v) - E0))
    return b.point(st.q, (1.0, 0.0)), drift, b


@pytest.mark.slow
def test_flexible_pendulum_conserves_energy_and_converges_in_time():
    mgl = 1000.0 * 1e-3 * 1.0 * 9.81 * 0.5  # m g L/2: the energy the swing exchanges
    tips, drifts = [], []
    for h in (4e-3, 2e-3, 1e-3, 5e-4):
        tip, drift, _ = _swing(h)
        tips.append(tip)
        drifts.append(drift / mgl)
    tips = np.array(tips)
    # it swings: the tip has fallen most of the way after 0.5 s, and bent
    assert tips[-1][1] < -0.5
    d = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    rates = np.log2(d[:-1] / d[1:])
    assert np.all(rates > 1.7), (d, rates)  # second order
    assert drifts[-1] < 1e-3 and drifts[0] > drifts[-1], drifts


def test_face_points_kinematics_match_finite_differences():
    b = ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.5), 3, 1e7, 1e-2, 2e-6, 100.0)
    rng = np.random.default_rng(3)
    q = b.q0 + 0.05 * rng.standard_normal(b.ndof)
    v = rng.standard_normal(b.ndof)
    s = b.outline_points(0.04, per_element=2)
    w = rng.standard_normal((len(s), 2))
    J = b.point_jacobian(q, s)
    np.testing.assert_allclose(
        b.point_jacobian_sparse(q, s).toarray(), J.reshape(2 * len(s), -1), atol=1e-15
    )
    h = 1e-6
    Jfd = np.zeros_like(J)
    Hfd = np.zeros((b.ndof, b.ndof))
    Jvfd = np.zeros_like(J)
    for i in range(b.ndof):
        dq = np.zeros(b.ndof)
        dq[i] = h
        Jfd[:, :, i] = (b.point(q + dq, s) - b.point(q - dq, s)) / (2 * h)
        Hfd[:, i] = (
            np.einsum("nij,ni->j", b.point_jacobian(q + dq, s), w)
            - np.einsum("nij,ni->j", b.point_jacobian(q - dq, s), w)
        ) / (2 * h)
        Jvfd[:, :, i] = (b.point_velocity(q + dq, v, s) - b.point_velocity(q - dq, v, s)) / (2 * h)
    assert np.max(np.abs(J - Jfd)) < 1e-8
    np.testing.assert_allclose(b.point_velocity(q, v, s), np.einsum("nij,j->ni", J, v), atol=1e-13)
    Hs = b.point_hessian(q, s, w)
    assert sp.issparse(Hs) and np.max(np.abs(Hs.toarray() - Hfd)) < 1e-7
    assert np.max(np.abs(b.point_velocity_jacobian_q(q, v, s) - Jvfd)) < 1e-7


def test_dense_and_sparse_paths_agree_with_fluid_forces(monkeypatch):
    """The same beam with a face surface and a linearised nodal load, once through the dense
    (<= 64 unknowns) path and once forced sparse: identical steps."""
    results = []
    for limit in (model.DENSE_LIMIT, 0):
        monkeypatch.setattr(model, "DENSE_LIMIT", limit)
        s = System(gravity=(0.0, -9.81))
        b = s.add(ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.0), 3, 1e6, 1e-2, 1e-6, 100.0))
        s.add(b.clamp("start"))
        srf = s.add(Surface("faces", b, b.outline_points(0.02, 2)))
        s.assemble()
        assert s.dense == (limit > 0)
        nn = srf.n_nodes
        rng = np.random.default_rng(5)
        f0 = 1e-2 * rng.standard_normal((nn, 2))
        Dm = -0.3 * sp.identity(2 * nn, format="csr")
        v_ref = s.surface_velocities(s.q0(), s.v0())
        if s.dense:
            blocks = (
                np.arange(nn),
                np.arange(nn),
                np.broadcast_to(-0.3 * np.eye(2), (nn, 2, 2)).copy(),
            )
            s.fluid = FluidLoad(f0, v_ref=v_ref, blocks=blocks)
        else:
            s.fluid = FluidLoad(f0, Dm, v_ref)
        it = GeneralizedAlpha(s, rho_inf=0.8)
        it.initialize()
        for _ in range(20):
            st = it.step(1e-3)
        results.append(st.q)
    np.testing.assert_allclose(results[0], results[1], rtol=0, atol=1e-12)
