"""Dummy-particle solids (``solid_model: dummy``, Adami et al. 2012): geometry, resultants,
linearisation, and the flow they produce against analytic solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsi_common.messages import setup_message, step_message
from sph_client.boundaries.dummy_solids import dummy_points, mean_value_coordinates
from sph_client.model import closed_polygons
from sph_client.worker import SPHWorker

R = 4.0e-6


def circle(n, r=R, c=(0.0, 0.0), phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], axis=1)


def ring(n):
    return np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)


def test_mean_value_coordinates_reproduce_affine_maps():
    rng = np.random.default_rng(1)
    poly = np.array([[0, 0], [3, 0], [4, 2], [2, 1.5], [1, 3], [-1, 1.0]])  # not convex
    from sph_client.setup import inside_polygon

    p = rng.uniform(-1, 4, (400, 2))
    p = p[inside_polygon(p, poly)]
    lam = mean_value_coordinates(p, poly)
    np.testing.assert_allclose(lam.sum(axis=1), 1.0, atol=1e-12)
    A = np.array([[0.3, -1.2], [0.7, 2.0]])
    b = np.array([5.0, -3.0])
    np.testing.assert_allclose(lam @ (poly @ A.T + b), p @ A.T + b, atol=1e-11)


def test_dummy_points_fill_a_shell_of_the_given_depth():
    dx = 5e-7
    poly = circle(64, phase=0.1)
    p = dummy_points(poly, dx, (0.0, 0.0), 3.0 * dx)
    r = np.hypot(p[:, 0], p[:, 1])
    assert r.max() < R and r.min() > R - 3.0 * dx - 1e-12
    # lattice aligned with the fluid's (cell-centred from the origin)
    np.testing.assert_allclose((p / dx - 0.5) - np.round(p / dx - 0.5), 0.0, atol=1e-9)
    # every lattice point of the shell is there (area check within one lattice ring)
    area = math.pi * (R**2 - (R - 3 * dx) ** 2)
    assert abs(len(p) * dx * dx / area - 1.0) < 0.15


def test_closed_polygons_follow_the_segments_and_refuse_broken_loops():
    seg = np.vstack([ring(5), ring(4) + 5])
    polys = closed_polygons(seg)
    assert [list(p) for p in polys] == [[0, 1, 2, 3, 4], [5, 6, 7, 8]]
    with pytest.raises(ValueError, match="loop"):
        closed_polygons(np.array([[0, 1], [1, 2]]))


def _fluid(dx, **kw):
    L = 12.0 * dx + 2 * R
    # the dummy-particle model as it was before the presets (no mirror rule, no midpoint
    # torque, no transport velocity), so that each test below switches on what it tests
    fm = {
        "model": "sph",
        "dx": dx,
        "v_ref": 0.3,
        "scheme": "paper",
        "solid_model": "dummy",
        "traction_correction": True,
        "domain": {"lo": [-L, -L], "hi": [L, L], "periodic": [True, True]},
        "initial": {"velocity": {"type": "uniform", "value": [0.2, 0.05]}},
    }
    fm.update(kw)
    return fm


def _worker(fm, X, V):
    w = SPHWorker(None)
    ready = w.setup(setup_message(fm, X, V, ring(len(X)), closed=True))
    return w, ready["dt"]


def test_nodal_forces_carry_the_dummies_resultant_force_and_torque():
    dx = 1e-6
    X = circle(48, phase=0.05)
    V = np.zeros_like(X)
    w, dt = _worker(_fluid(dx), X, V)
    sol = w.model.solids
    assert w.model.surfaces is None and sol.n > 20
    for k in range(1, 6):
        w.prepare_step()
        out = w.step(step_message(k, k * dt, dt, X, V))
    f = out["f"] - w.model.guard.f.T  # the repulsion guard's share aside
    fd = sol.fd.T
    xd = sol.positions()
    np.testing.assert_allclose(f.sum(axis=0), fd.sum(axis=0), rtol=1e-12, atol=1e-20)
    c = np.array([1e-6, -2e-6])  # any point
    tq = lambda p, g: np.sum((p[:, 0] - c[0]) * g[:, 1] - (p[:, 1] - c[1]) * g[:, 0])  # noqa: E731
    assert abs(tq(X, f) - tq(xd, fd)) <= 1e-12 * np.abs(f).sum() * R
    assert np.abs(f).sum() > 0


def test_nodal_forces_of_the_default_scheme_carry_the_midpoint_couples():
    """The accurate scheme (mirror no slip, viscous reactions at the pair midpoints): the
    nodal forces keep the dummies' resultant and add the couples md to their torque."""
    dx = 1e-6
    X = circle(48, phase=0.05)
    V = np.zeros_like(X)
    fm = _fluid(dx)
    del fm["scheme"], fm["traction_correction"]
    w, dt = _worker(fm, X, V)
    sol = w.model.solids
    assert sol.mirror and sol.midpoint_torque
    for k in range(1, 6):
        w.prepare_step()
        out = w.step(step_message(k, k * dt, dt, X, V))
    f = out["f"] - w.model.guard.f.T - w.model.traction.forces(V)
    fd = sol.fd.T
    np.testing.assert_allclose(f.sum(axis=0), fd.sum(axis=0), rtol=1e-12, atol=1e-20)
    c = np.array([1e-6, -2e-6])
    tq = lambda p, g: np.sum((p[:, 0] - c[0]) * g[:, 1] - (p[:, 1] - c[1]) * g[:, 0])  # noqa: E731
    couple = sol.md.sum()
    # the couples matter for the torque about the body's centre (the origin)
    tq0 = np.sum(sol.positions()[:, 0] * fd[:, 1] - sol.positions()[:, 1] * fd[:, 0])
    assert abs(couple) > 1e-2 * abs(tq0), (couple, tq0)
    assert abs(tq(X, f) - tq(sol.positions(), fd) - couple) <= 1e-12 * np.abs(f).sum() * R


def test_particle_and_body_momentum_balance():
    """Forces between dummies and fluid are equal and opposite: fluid momentum change + body
    impulse = body force impulse of the fluid (gravity free, periodic box)."""
    dx = 1e-6
    X = circle(48)
    V = np.zeros_like(X)
    w, dt = _worker(_fluid(dx), X, V)
    it = w.model.integrator
    p0 = it.momentum()
    # velocity Verlet: the force at step k acts dt/2 in step k and dt/2 in step k + 1; the
    # initial one (from SETUP) enters only the first step's first half
    J = 0.5 * dt * w.model.solids.f.sum(axis=1)
    for k in range(1, 41):
        w.prepare_step()
        out = w.step(step_message(k, k * dt, dt, X, V))
        J += out["f"].sum(axis=0) * dt
    J -= 0.5 * dt * out["f"].sum(axis=0)
    dp = it.momentum() - p0
    assert np.abs(J).max() > 1e-3 * np.abs(dp).max()  # the body takes part
    np.testing.assert_allclose(dp + J, 0.0, atol=1e-10 * np.abs(p0).max())


@pytest.mark.parametrize(
    "no_slip, midpoint", [("adami", False), ("mirror", False), ("adami", True), ("mirror", True)]
)
def test_linearization_matches_finite_differences(no_slip, midpoint):
    """dfdv of FORCES = d f / d V (node velocities) at fixed particle state; the pressure's
    acceleration term is not part of it, so the check uses the first step (no acceleration).
    Both no-slip rules: Adami's mirrored velocity and the mirror point's."""
    dx = 1e-6
    X = circle(16)
    V = np.zeros_like(X)
    # traction correction off: its (constant, skew) blocks are tested below
    fm = _fluid(dx, traction_correction=False, no_slip=no_slip, midpoint_torque=midpoint)
    w, dt = _worker(fm, X, V)
    w.prepare_step()
    st = w.model.integrator.completed_state()
    V1 = 0.1 * np.stack([-X[:, 1], X[:, 0]], axis=1) / R
    base = w.step(step_message(1, dt, dt, X, V1, linearization=True))
    n = len(X)
    D = np.zeros((2 * n, 2 * n))
    for r, c, b in zip(base["dfdv_rows"], base["dfdv_cols"], base["dfdv"], strict=True):
        D[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += b
    eps = 1e-4
    for j in (0, 5, 11):
        for comp in range(2):
            outs = []
            for sgn in (1, -1):
                w2, _ = _worker(fm, X, V)
                w2.model.integrator.load_state(st, 0.0, 0)
                w2.model.solids.ad[...] = 0.0
                w2.prepare_step()
                Vp = V1.copy()
                Vp[j, comp] += sgn * eps
                w2.model.solids._first = True  # no acceleration from the perturbation
                outs.append(w2.step(step_message(1, dt, dt, X, Vp))["f"].ravel())
            fd_col = (outs[0] - outs[1]) / (2 * eps)
            np.testing.assert_allclose(
                D[:, 2 * j + comp], fd_col, rtol=1e-6, atol=1e-9 * np.abs(D).max()
            )
    if no_slip == "mirror" or midpoint:
        return  # u_s and u_d, or the couple's arms, weigh the nodes differently
    # added damping: symmetric negative semi-definite
    np.testing.assert_allclose(D, D.T, atol=1e-12 * np.abs(D).max())
    assert np.linalg.eigvalsh(0.5 * (D + D.T)).max() <= 1e-12 * np.abs(D).max()


def test_bad_solid_model_is_refused():
    from protocol.errors import SetupError
    from sph_client import config

    with pytest.raises(SetupError, match="solid_model"):
        config.parse(_fluid(1e-6, solid_model="ghost"))


def test_traction_correction_has_no_net_force_and_the_missing_rigid_body_torque():
    from sph_client.boundaries.traction import TractionCorrection

    mu = 1e-3
    X = circle(64, phase=0.3)
    tc = TractionCorrection(X, [np.arange(64)], mu)
    rng = np.random.default_rng(3)
    f = tc.forces(rng.normal(size=X.shape))  # any motion: no net force
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-15)
    assert np.abs(tc.forces(np.tile([0.3, -0.2], (64, 1)))).max() < 1e-18  # translation
    w = 5e4
    f = tc.forces(w * np.stack([-X[:, 1], X[:, 0]], axis=1))  # rigid rotation
    area = 0.5 * 64 * R * R * math.sin(2 * math.pi / 64)
    torque = np.sum(X[:, 0] * f[:, 1] - X[:, 1] * f[:, 0])
    assert torque == pytest.approx(-2 * mu * w * area, rel=1e-12)
    # a clockwise polygon describes the same body: same forces
    rev = TractionCorrection(X, [np.arange(64)[::-1]], mu)
    V = rng.normal(size=X.shape)
    np.testing.assert_allclose(rev.forces(V), tc.forces(V), atol=1e-18)
    # the linearisation is exact (the forces are linear in V)
    rows, cols, blocks = tc.linearization()
    g = np.zeros_like(V)
    np.add.at(g, rows, np.einsum("kij,kj->ki", blocks, V[cols]))
    np.testing.assert_allclose(g, tc.forces(V), atol=1e-18)


@pytest.mark.slow
@pytest.mark.parametrize("model, dx, bound", [("dummy", 5e-7, 0.10), ("force_field", 1e-6, 0.30)])
def test_taylor_couette_torque(model, dx, bound):
    """Inner cylinder (R1 = 4 um) turning in a fixed outer one (R2 = 3 R1): the steady torque
    against 4 pi mu omega R1^2 R2^2 / (R2^2 - R1^2). Seen: benchmarks/taylor_couette.py,
    table in docs/sph.md (dummy particles at R1 = 8 dx 0.96, force fields at 4 dx 0.82; about
    half without the traction correction). The outer wall is a force-field wall in both."""
    from sph_client.validation import run_taylor_couette

    ratio = run_taylor_couette(model, dx)
    assert abs(ratio - 1.0) < bound, ratio


def test_wall_dummy_layers_lie_beyond_the_channel_walls_on_the_fluid_lattice():
    from sph_client.boundaries.dummy_walls import wall_dummy_points

    dx, b, L = 1.0, 10.0, 6.0
    wx = np.array([[0.0, 0.0], [L, 0.0], [0.0, b], [L, b]])
    seg = np.array([[0, 1], [2, 3]])
    p, near = wall_dummy_points(wx, seg, dx, (0.0, 0.0), (L, b), (True, False), depth=3.5)
    # 4 layers (0.5 ... 3.5 dx deep) under y = 0 and over y = b, one point per column
    for side, ys in ((0, -np.arange(4) - 0.5), (1, b + np.arange(4) + 0.5)):
        q = p[near == side]
        np.testing.assert_allclose(np.unique(q[:, 1]), np.sort(ys))
        assert len(q) == 4 * 6
        np.testing.assert_allclose(np.unique(q[:, 0]), np.arange(6) + 0.5)
    assert not np.any((p[:, 1] > 0) & (p[:, 1] < b))


def test_bad_wall_model_is_refused():
    from protocol.errors import SetupError
    from sph_client import config
    from sph_client.validation import channel_map

    with pytest.raises(SetupError, match="wall_model.*'force_field' or 'dummy' or 'auto'"):
        config.parse(channel_map(10, wall_model="ghost"))


def test_dummy_walls_need_every_wall_on_a_non_periodic_side():
    from protocol.errors import SetupError
    from sph_client import config
    from sph_client.validation import channel_map

    fm = channel_map(10, wall_model="dummy")
    fm["walls"].append({"name": "mid", "points": [[0.0, 25e-6], [60e-6, 25e-6]]})
    with pytest.raises(SetupError, match="wall 'mid' does not lie on a non-periodic side"):
        config.parse(fm)


def test_auto_walls_are_dummies_on_the_box_and_force_fields_inside():
    """wall_model 'auto' (the accurate scheme's): the channel's two walls on the box sides get
    dummy layers, a plate inside the channel keeps its force field with friction."""
    from sph_client import config
    from sph_client.boundaries.group import SurfaceGroup
    from sph_client.model import FluidModel
    from sph_client.validation import channel_map

    fm = channel_map(10)
    fm["walls"].append({"name": "plate", "points": [[2e-6, 25e-6], [40e-6, 25e-6]]})
    model = FluidModel(config.parse(fm))
    assert model.cfg.wall_model == "auto"
    assert model.wall_dummies is not None
    assert isinstance(model.walls, SurfaceGroup)
    guard, plate = model.walls.members
    assert guard.ff.t == 0.0 and len(guard.seg) == 2
    assert plate.ff.t > 0.0 and len(plate.seg) == 1
    assert "wall_viscous" in model.dt_limits  # the plate's friction limits the step
    # the dummies lie beyond the box's two sides only
    y = model.wall_dummies.xd[1]
    assert np.all((y < 0.0) | (y > 50e-6))


def test_poiseuille_startup_with_the_default_scheme():
    """Plane Poiseuille start-up (Morris et al. 1997, eq. 21) with the default scheme
    ('accurate': dummy-particle walls, Adami et al. 2012, and the transport velocity), 20 per
    width: L2 error <= 1 % of the peak at t = 0.2, 0.5, 1 and 5 b^2 / (pi^2 nu)."""
    from sph_client.validation import run_poiseuille

    r = run_poiseuille(20)
    model = r["model"]
    assert model.cfg.scheme == "accurate" and model.cfg.p_transport > 0
    assert model.wall_dummies is not None and "wall_viscous" not in model.dt_limits
    assert max(r["errors"]) <= 0.01, r["errors"]


def test_bad_no_slip_rule_is_refused():
    from protocol.errors import SetupError
    from sph_client import config

    with pytest.raises(SetupError, match="no_slip.*'adami' or 'mirror'"):
        config.parse(_fluid(1e-6, no_slip="free"))


def test_mirror_rule_reflects_a_linear_flow_through_the_surface():
    """no_slip 'mirror': each dummy carries 2 u_s - v(x_m), with x_m its mirror point across
    the nearest surface point and v(x_m) a linear least-squares fit, which is exact for a
    linear velocity field. Fixed disc: u_s = 0."""
    dx = 1e-6
    X = circle(48)
    w, _ = _worker(_fluid(dx, no_slip="mirror"), X, np.zeros_like(X))
    it, sol = w.model.integrator, w.model.solids
    A = np.array([[300.0, -1200.0], [800.0, -300.0]])  # 1/s: shear, rotation, strain
    c = np.array([0.02, -0.01])
    v = (A @ it.x) + c[:, None]
    z = np.zeros_like(it.x)
    sol.apply(
        it.x, v, it.rhop, it.pr2, it.m, it.cells, z.copy(), np.zeros(it.n), z.copy(), z.copy()
    )
    xd = sol.xd.T
    # mirror points, independently: nearest point of the polygon
    a, b = X, np.roll(X, -1, axis=0)
    e = b - a
    t = np.clip(((xd[:, None, :] - a) * e).sum(-1) / (e * e).sum(-1), 0, 1)
    p = a + t[..., None] * e
    d2 = ((xd[:, None, :] - p) ** 2).sum(-1)
    k = np.argmin(d2, axis=1)
    xs = p[np.arange(len(xd)), k]
    xm = 2 * xs - xd
    expect = -((A @ xm.T) + c[:, None])
    # dummies within two rows of the surface (their mirror points have fluid all around),
    # except those equally near two segments (either mirror point is right)
    d2s = np.sort(d2, axis=1)
    tie = d2s[:, 1] - d2s[:, 0] < 1e-9 * d2s[:, 0]
    near = sol.active & (np.hypot(xd[:, 0], xd[:, 1]) > R - 2 * dx) & ~tie
    assert near.sum() > 30
    np.testing.assert_allclose(
        sol.vvd[:, near], expect[:, near], rtol=0, atol=1e-9 * np.abs(v).max()
    )


def test_midpoint_torque_moves_the_viscous_reactions_to_the_pair_midpoints():
    """With midpoint_torque the nodal forces keep the dummies' resultant force, and their
    torque is the dummies' plus the couples md: the viscous reactions at the pairs'
    midpoints."""
    dx = 1e-6
    X = circle(48, phase=0.05)
    V = 0.2 * np.stack([-X[:, 1], X[:, 0]], axis=1) / R  # turning
    w, dt = _worker(_fluid(dx, midpoint_torque=True, traction_correction=False), X, V)
    sol = w.model.solids
    for k in range(1, 4):
        w.prepare_step()
        out = w.step(step_message(k, k * dt, dt, X, V))
    f = out["f"] - w.model.guard.f.T
    fd, xd = sol.fd.T, sol.positions()
    np.testing.assert_allclose(f.sum(axis=0), fd.sum(axis=0), rtol=1e-12, atol=1e-20)
    c = np.array([1e-6, -2e-6])
    tq = lambda p, g: np.sum((p[:, 0] - c[0]) * g[:, 1] - (p[:, 1] - c[1]) * g[:, 0])  # noqa: E731
    M = sol.md.sum()
    assert abs(M) > 0.05 * abs(tq(xd, fd))  # the couple matters
    assert abs(tq(X, f) - (tq(xd, fd) + M)) <= 1e-12 * np.abs(f).sum() * R
