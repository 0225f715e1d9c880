"""Plane-stress (SVK, total Lagrangian) Q4/Q9 bodies: tangents, patch tests (homogeneous
deformations exactly, also at large strain), objectivity, the disc mesh, and a cantilever
plate against Timoshenko beam theory."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from mbs_server import mesh
from mbs_server.fem import GeneralizedLoad, LinearConstraint, select_rows
from mbs_server.plane_stress import PlaneStress2D
from mbs_server.static import solve_static
from mbs_server.system import System

E, NU = 1.0e5, 0.3


def distorted_rectangle(element, nx=4, ny=3, seed=0):
    """Rectangle [0, 2] x [0, 1] with its interior nodes moved randomly (straight edges)."""
    m = mesh.rectangle((0.0, 0.0), (2.0, 1.0), nx, ny, element=element)
    edge = np.unique(np.concatenate(list(m.sets.values())))
    inner = np.setdiff1d(np.arange(len(m.nodes)), edge)
    rng = np.random.default_rng(seed)
    h = min(2.0 / nx, 1.0 / ny) / (2 if element == "q4" else 4)
    m.nodes[inner] += 0.3 * h * rng.uniform(-1, 1, (len(inner), 2))
    return m


@pytest.mark.parametrize("element", ["q4", "q9"])
def test_tangent_and_forces_are_derivatives(element):
    b = PlaneStress2D("p", distorted_rectangle(element), E, NU, density=1.0, thickness=0.1)
    rng = np.random.default_rng(2)
    q = b.q0 + 0.05 * rng.standard_normal(b.ndof)
    f = b.internal_forces(q, None)
    K = b.internal_tangents(q, None)[0].toarray()
    h = 1e-6
    for i in range(0, b.ndof, 3):
        dq = np.zeros(b.ndof)
        dq[i] = h
        col = -(b.internal_forces(q + dq, None) - b.internal_forces(q - dq, None)) / (2 * h)
        assert np.max(np.abs(col - K[:, i])) < 1e-7 * np.max(np.abs(K))
        g = (b.strain_energy(q + dq) - b.strain_energy(q - dq)) / (2 * h)
        assert abs(g + f[i]) < 1e-7 * np.max(np.abs(f))
    assert np.max(np.abs(K - K.T)) < 1e-10 * np.max(np.abs(K))


@pytest.mark.parametrize("element", ["q4", "q9"])
def test_patch_test_reproduces_a_large_homogeneous_deformation_exactly(element):
    """Boundary nodes moved by x = F X + c (20 % stretch, shear, rotation): the interior nodes
    must follow exactly, with the same Green strain at every Gauss point."""
    m = distorted_rectangle(element)
    b = PlaneStress2D("p", m, E, NU, density=1.0)
    F = np.array([[1.2, 0.3], [-0.1, 0.9]])
    c = np.array([0.5, -0.2])
    target = m.nodes @ F.T + c
    edge = np.unique(np.concatenate(list(m.sets.values())))
    idx = np.stack([2 * edge, 2 * edge + 1], axis=1).ravel()
    s = System()
    s.add(b)
    s.add(LinearConstraint(b, select_rows(b.ndof, idx), target.ravel()[idx], name="edge"))
    s.assemble()
    res = solve_static(s, steps=4)
    err = np.max(np.abs(res.q.reshape(-1, 2) - target))
    assert err < 1e-12
    Eg = 0.5 * (F.T @ F - np.eye(2))
    C = b.C
    ev = np.array([Eg[0, 0], Eg[1, 1], 2 * Eg[0, 1]])
    assert b.strain_energy(res.q) == pytest.approx(0.5 * ev @ C @ ev * b.area * b.t, rel=1e-12)


@pytest.mark.parametrize("element", ["q4", "q9"])
def test_patch_test_under_a_large_dead_traction_matches_uniaxial_svk(element):
    """Distorted mesh, left edge on rollers (x fixed, one node fixed in y), uniform dead
    traction t = 0.1 E on the right edge. Uniaxial plane-stress SVK: S11 = E E11, E22 =
    -nu E11, and the first Piola-Kirchhoff stress lam1 S11 = t gives lam1 (lam1^2 - 1) E/2 =
    t; lam2^2 = 1 - nu (lam1^2 - 1). The FE solution must be that homogeneous state."""
    m = distorted_rectangle(element, seed=4)
    b = PlaneStress2D("p", m, E, NU, density=1.0, thickness=0.5)
    left = m.sets["left"]
    anchor = left[np.argmin(m.nodes[left, 1])]
    s = System()
    s.add(b)
    s.add(
        LinearConstraint(
            b, select_rows(b.ndof, np.concatenate([2 * left, [2 * anchor + 1]])), name="rollers"
        )
    )
    tr = 0.1 * E
    s.add(GeneralizedLoad(b, b.edge_load(m.sets["right"], (tr, 0.0))))
    s.assemble()
    res = solve_static(s, steps=5)
    lam1 = brentq(lambda x: x * (x * x - 1) * E / 2 - tr, 1.0, 2.0, xtol=1e-15)
    lam2 = np.sqrt(1 - NU * (lam1**2 - 1))
    exact = m.nodes * np.array([lam1, lam2])
    exact[:, 1] += -lam2 * m.nodes[anchor, 1] + m.nodes[anchor, 1]
    assert lam1 > 1.08  # a large strain
    assert np.max(np.abs(res.q.reshape(-1, 2) - exact)) < 1e-11


@pytest.mark.parametrize("element", ["q4", "q9"])
def test_rigid_rotation_of_the_disc_has_zero_strain_energy(element):
    m = mesh.disc((1e-5, 2e-5), 4e-6, n=4, element=element)
    b = PlaneStress2D("cell", m, 33000.0, 0.45, density=1000.0)
    R90 = np.array([[0.0, -1.0], [1.0, 0.0]])
    c = np.array([1e-5, 2e-5])
    q = ((m.nodes - c) @ R90.T + c + [3e-6, -1e-6]).ravel()
    # the equivalent uniform strain sqrt(2 U / (E A t)) is at roundoff level (positions of
    # 2e-5 m on elements of 1e-6 m: strains carry ~1e-15 of noise)
    assert np.sqrt(2 * b.strain_energy(q) / (33000.0 * b.area * b.t)) < 1e-13
    f_scale = 33000.0 * 1e-2 * 4e-6  # forces of a 1 % strain on an element edge, N/m
    assert np.max(np.abs(b.internal_forces(q, None))) < 1e-10 * f_scale
    meas = b.measures(q)
    assert meas["theta"] == pytest.approx(np.pi / 2, abs=1e-14)
    assert abs(meas["shear"]) < 1e-13 and abs(meas["taylor"]) < 1e-13
    assert meas["x"] == pytest.approx(1e-5 + 3e-6, rel=1e-12)
    # objectivity: a deformed state and its rotation by 90 degrees store the same energy
    rng = np.random.default_rng(7)
    qd = b.q0 + 1e-7 * rng.standard_normal(b.ndof)
    qr = ((qd.reshape(-1, 2) - c) @ R90.T + c).ravel()
    assert b.strain_energy(qr) == pytest.approx(b.strain_energy(qd), rel=1e-9)
    fr = b.internal_forces(qr, None).reshape(-1, 2)
    np.testing.assert_allclose(
        fr, b.internal_forces(qd, None).reshape(-1, 2) @ R90.T, atol=1e-9 * np.max(np.abs(fr))
    )


def test_disc_mesh_converges_to_the_circle_and_measures_simple_shear():
    areas = []
    for n in (2, 4, 8):
        m = mesh.disc((0.0, 0.0), 1.0, n=n, element="q9")
        b = PlaneStress2D("d", m, E, NU, density=2.0)
        areas.append(b.area)
        loop = b.boundary_points()
        assert len(loop) == 8 * n
        np.testing.assert_allclose(np.linalg.norm(loop, axis=1), 1.0, rtol=1e-14)
        ang = np.unwrap(np.arctan2(loop[:, 1], loop[:, 0]))
        assert np.all(np.diff(ang) > 0)  # counter-clockwise
        assert b.mass_matrix().sum() / 2 == pytest.approx(2.0 * b.area, rel=1e-13)
    err = np.abs(np.array(areas) - np.pi)
    assert err[0] > err[1] > err[2] and err[2] < 1e-5  # Q9 edges: 4th-order area error
    # simple shear x = X + g Y about the centre: Taylor parameter and shear of the mean F
    g = 0.1
    q = (b.X @ np.array([[1.0, g], [0.0, 1.0]]).T).ravel()
    meas = b.measures(q)
    Fm = np.array([[1.0, g], [0.0, 1.0]])
    w, V = np.linalg.eigh(Fm.T @ Fm)
    lam = np.sqrt(w)
    assert meas["taylor"] == pytest.approx((lam[1] - lam[0]) / (lam[1] + lam[0]), rel=1e-10)
    assert meas["theta"] == pytest.approx(np.arctan2(-g, 2.0), rel=1e-12)


def test_cantilever_plate_matches_timoshenko_and_q4_locks():
    """L/H = 10, left edge clamped, uniform shear traction on the right edge. Timoshenko with
    Cowper's k = 10 (1 + nu)/(12 + 11 nu); Q9 converges to within 0.2 % of it (the clamped
    edge, which also stops the Poisson contraction, makes the plate slightly stiffer)."""
    L, H = 10.0, 1.0
    P = 1e-6 * E  # small load: linear regime
    I = H**3 / 12  # noqa: E741
    G, k = E / (2 * (1 + NU)), 10 * (1 + NU) / (12 + 11 * NU)
    ref = P * L**3 / (3 * E * I) + P * L / (k * G * H)

    def tip(element, nx, ny):
        m = mesh.rectangle((0.0, 0.0), (L, H), nx, ny, element=element)
        s = System()
        b = s.add(PlaneStress2D("p", m, E, NU, density=1.0))
        s.add(b.fix_nodes(m.sets["left"]))
        s.add(GeneralizedLoad(b, b.edge_load(m.sets["right"], (0.0, -P / H))))
        s.assemble()
        res = solve_static(s, steps=1)
        return (H / 2 - b.point(res.q, (L, H / 2))[1]) / ref - 1

    q9 = [tip("q9", 10 * k_, k_) for k_ in (1, 2, 4)]
    assert abs(q9[-1]) < 3e-3, q9
    assert abs(q9[0] - q9[1]) > abs(q9[1] - q9[2])  # converging
    q4 = tip("q4", 10, 1)
    assert q4 < -0.25  # shear locking: a third too stiff on one layer of Q4
    assert abs(tip("q4", 40, 4)) > abs(q9[0])  # Q9 10 x 1 beats Q4 40 x 4


@pytest.mark.parametrize("element", ["q4", "q9"])
def test_kelvin_voigt_tangents_are_derivatives_and_rigid_motion_dissipates_nothing(element):
    """S = C (E + beta dE/dt): d f / d q and d f / d v match central differences, and a rigid
    rotation velocity on a deformed, rotated body adds no force (objectivity)."""
    b = PlaneStress2D(
        "p", distorted_rectangle(element), E, NU, density=1.0, thickness=0.1, damping=0.05
    )
    rng = np.random.default_rng(3)
    q = b.q0 + 0.05 * rng.standard_normal(b.ndof)
    v = rng.standard_normal(b.ndof)
    K, D = (m.toarray() for m in b.internal_tangents(q, v))
    h = 1e-6
    for i in range(0, b.ndof, 3):
        dq = np.zeros(b.ndof)
        dq[i] = h
        col = -(b.internal_forces(q + dq, v) - b.internal_forces(q - dq, v)) / (2 * h)
        assert np.max(np.abs(col - K[:, i])) < 1e-7 * np.max(np.abs(K))
        col = -(b.internal_forces(q, v + dq) - b.internal_forces(q, v - dq)) / (2 * h)
        assert np.max(np.abs(col - D[:, i])) < 1e-7 * np.max(np.abs(D))
    assert np.max(np.abs(D - D.T)) < 1e-12 * np.max(np.abs(D))
    assert b.dissipation(q, v) > 0
    x = q.reshape(-1, 2)
    vr = (3.0 * np.column_stack([-(x[:, 1] - 0.4), x[:, 0] - 1.1]) + [0.2, -0.7]).ravel()
    elastic = PlaneStress2D(
        "e", distorted_rectangle(element), E, NU, density=1.0, thickness=0.1
    ).internal_forces(q, None)
    f = b.internal_forces(q, vr)
    assert np.max(np.abs(f - elastic)) < 1e-12 * np.max(np.abs(elastic))
    assert abs(b.dissipation(q, vr)) < 1e-12 * b.dissipation(q, v)


def _damped_cantilever(steps_per_period):
    """Q9 cantilever plate (L/H = 10) released from its static deflection, zeta_1 = 0.02:
    tip deflections, the energy balance E + integrated dissipation - E0 (relative to E0)
    and beta."""
    from mbs_server.integrator import GeneralizedAlpha

    L, H, P = 10.0, 1.0, 1e-6 * E
    m = mesh.rectangle((0.0, 0.0), (L, H), 10, 1, element="q9")
    omega1 = 1.875104**2 * np.sqrt(E * H**3 / 12 / (1.0 * H * L**4))
    beta = 2 * 0.02 / omega1
    s = System()
    b = s.add(PlaneStress2D("p", m, E, NU, density=1.0, damping=beta))
    s.add(b.fix_nodes(m.sets["left"]))
    load = s.add(GeneralizedLoad(b, b.edge_load(m.sets["right"], (0.0, -P / H))))
    s.assemble()
    q0 = solve_static(s, steps=1).q
    load.Q0 = np.zeros_like(load.Q0)  # released
    T = 2 * np.pi / omega1
    h = T / steps_per_period
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized", rtol=1e-9)
    st = it.initialize(q0=q0)
    M = b.mass_matrix()

    def energy(st):
        return b.strain_energy(st.q) + 0.5 * st.v @ (M @ st.v)

    E0, diss, p_old = energy(st), 0.0, 0.0
    t, y, bal = [0.0], [b.point(q0, (L, H / 2))[1] - H / 2], [0.0]
    for _ in range(int(4 * T / h)):
        st = it.step(h)
        p = b.dissipation(st.q, st.v)
        diss += 0.5 * h * (p + p_old)
        p_old = p
        bal.append((energy(st) + diss - E0) / E0)
        t.append(st.t)
        y.append(b.point(st.q, (L, H / 2))[1] - H / 2)
    return np.array(t), np.array(y), np.array(bal), beta


@pytest.mark.slow
def test_kelvin_voigt_cantilever_decays_at_zeta_beta_omega_over_2_and_balances_energy():
    """The first mode decays with the damping ratio beta omega_1 / 2 (stiffness-proportional
    damping in the linear limit); strain plus kinetic energy plus the integrated dissipation
    stays at the initial energy, to an error of second order in the step (rho_inf = 1)."""
    t, y, bal, beta = _damped_cantilever(200)
    k = [i for i in range(1, len(y) - 1) if y[i] < y[i - 1] and y[i] <= y[i + 1]]
    troughs = -y[k]
    assert len(troughs) >= 3
    omega_d = 2 * np.pi / np.mean(np.diff(t[k]))
    delta = np.mean(np.log(troughs[:-1] / troughs[1:]))  # logarithmic decrement
    zeta = delta / np.sqrt(4 * np.pi**2 + delta**2)
    assert zeta == pytest.approx(beta * omega_d / 2, rel=0.03)
    # the static shape also excites high modes, damped within a few steps, where the
    # trapezoidal rule for the dissipation is coarse; from a quarter period on, the balance
    # holds to the integrator's error, which halving the step cuts by about 4
    q = len(bal) // 16
    err200 = np.max(np.abs(bal[q:] - bal[q]))
    _, _, bal100, _ = _damped_cantilever(100)
    q = len(bal100) // 16
    err100 = np.max(np.abs(bal100[q:] - bal100[q]))
    assert err200 < 1e-3
    assert err100 / err200 > 3.0
