"""Physics validation of the SPH fluid at CI resolution, against analytic or series solutions.

Full-resolution figures (50 and 100 particles per width): benchmarks/sph_validation.py, its
output in docs/sph.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsi_common.messages import setup_message, step_message
from sph_client import config
from sph_client.model import FluidModel
from sph_client.validation import (
    channel_map,
    run_couette,
    run_hydrostatic,
    run_poiseuille,
)
from sph_client.worker import SPHWorker


def test_poiseuille_startup_matches_the_series_solution():
    """Plane Poiseuille start-up from rest (Morris et al. 1997, eq. 21), 20 particles per
    width, walls as force fields: L2 error <= 1 % of the peak at four times up to steady
    state (t = 0.2, 0.5, 1 and 5 b^2 / (pi^2 nu))."""
    r = run_poiseuille(20)
    assert max(r["errors"]) <= 0.01, r["errors"]


def test_couette_startup_with_a_moving_wall():
    """Couette start-up (Morris et al. 1997, eq. 22): the wall y = b is a moving surface of
    the server (the moving-wall path of the force field); the force on it is the wall shear."""
    r = run_couette(20)
    assert max(r["errors"]) <= 0.01, r["errors"]
    fx, fy = r["force"]
    assert fx == pytest.approx(r["force_exact"][0], rel=0.01)
    assert abs(fy) < 0.01 * abs(fx)


def test_hydrostatic_pressure_in_a_closed_box():
    r = run_hydrostatic(nres=20, steps=3000)
    dx, w = r["dx"], r["width"]
    o = r["model"].integrator.ordered()
    x, y, p = o["x"][:, 0], o["x"][:, 1], o["p"]
    inner = (y > 3 * dx) & (y < 0.02 - 3 * dx) & (x > 3 * dx) & (x < w - 3 * dx)
    pe = 1000.0 * 9.81 * (0.02 - y)
    slope = np.polyfit(y[inner], p[inner], 1)[0]
    assert -slope / (1000.0 * 9.81) == pytest.approx(1.0, abs=0.05)
    rms = np.sqrt(np.mean((p[inner] - pe[inner]) ** 2)) / r["p_bottom"]
    assert rms < 0.04
    assert np.abs(p[inner] - pe[inner]).max() < 0.1 * r["p_bottom"]
    c0 = 10 * math.sqrt(9.81 * 0.02)
    assert r["v_max"] < 1e-3 * c0  # at rest
    assert r["y_min"] > 0 and r["x_min"] > 0 and r["x_max"] < w  # inside the box


@pytest.mark.slow
def test_no_particle_crosses_a_wall_in_a_long_channel_run():
    """10,000 steps of channel flow at Re = 50 (peak 1 m/s, b = 50 um, nu = 1e-6)."""
    b = 50e-6
    fm = channel_map(
        20,
        b=b,
        umax=1.0,
        initial={"velocity": {"type": "poiseuille", "umax": 1.0, "y0": 0.0, "y1": b}},
    )
    it = FluidModel(config.parse(fm)).integrator
    ylo, yhi = np.inf, -np.inf
    for _ in range(10_000):
        it.step()
        ylo = min(ylo, it.x[1].min())
        yhi = max(yhi, it.x[1].max())
    assert ylo > 0.0 and yhi < b, (ylo, yhi)
    o = it.ordered()
    u = o["v"][:, 0]
    y = o["x"][:, 1]
    exact = 4 * y * (b - y) / b**2
    assert np.sqrt(np.mean((u - exact) ** 2)) < 0.01  # still the Poiseuille profile


def test_momentum_of_particles_and_nodes_is_conserved():
    """A free blob with a moving, turning disc (no static walls, no gravity): the particles'
    momentum changes by exactly minus the impulse of the nodal forces (KDK: trapezoidal in
    the force samples), to round-off."""
    fm = {
        "model": "sph",
        "dx": 2.5e-4,
        "v_ref": 0.1,
        "scheme": "paper",  # force fields
        "domain": {"lo": [-3e-3, -3e-3], "hi": [3e-3, 3e-3], "periodic": [False, False]},
    }
    n = 24
    phi = 2 * np.pi * np.arange(n) / n
    R, V, om = 1e-3, np.array([0.05, -0.02]), 3.0

    def state(t):
        ph = phi + om * t
        r = R * np.stack([np.cos(ph), np.sin(ph)], 1)
        return V * t + r, V + om * np.stack([-r[:, 1], r[:, 0]], 1)

    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
    w = SPHWorker(None)
    x0, v0 = state(0.0)
    ready = w.setup(setup_message(fm, x0, v0, seg, closed=True))
    dt = ready["dt"]
    it = w.model.integrator
    f_prev = w.model.surfaces.f.T.copy()  # nodal forces of the initial evaluation
    p0 = it.momentum()
    impulse = np.zeros(2)
    scale = 0.0
    for k in range(1, 101):
        w.prepare_step()
        x, v = state(k * dt)
        f = w.step(step_message(k, k * dt, dt, x, v))["f"]
        impulse += 0.5 * dt * (f_prev.sum(axis=0) + f.sum(axis=0))
        scale += dt * np.abs(f).sum()
        f_prev = f
    assert scale > 0
    dp = it.momentum() - p0
    assert np.abs(dp + impulse).max() < 1e-12 * scale, (dp, impulse)


def test_sliding_static_wall_equals_the_moving_server_surface():
    """A wall of the fluid map with a material velocity (a sliding lid) and the same wall as
    a translating server surface give the same flow (to round-off, grown by the dynamics)."""
    b, n, U = 50e-6, 20, 0.3
    dx = b / n
    # force fields: the server's open surface has no dummy model to compare with
    fm = channel_map(n, b=b, umax=U, g=0.0, top_velocity=U, scheme="paper")
    it_a = FluidModel(config.parse(fm)).integrator
    fm_b = dict(fm, walls=fm["walls"][:1])
    length = 12 * dx
    xs = np.array([[0.0, b], [length, b]])
    vs = np.array([[U, 0.0], [U, 0.0]])
    w = SPHWorker(None)
    dt = w.setup(setup_message(fm_b, xs, vs, [[0, 1]]))["dt"]
    assert dt == it_a.dt
    for k in range(1, 301):
        it_a.step()
        w.prepare_step()
        w.step(step_message(k, k * dt, dt, xs + vs * k * dt, vs))
    va = it_a.ordered()["v"]
    vb = w.model.integrator.ordered()["v"]
    assert np.abs(va).max() > 0.1 * U
    assert np.allclose(va, vb, rtol=0, atol=1e-6 * U)  # round-off, grown over 300 steps
