"""LB physics against analytic solutions and the Table 1 reference (docs/physics.md, section 2)."""

import math

import numpy as np
import pytest

from lbm_worker import config
from lbm_worker.lattice import Lattice
from lbm_worker.validation import B_CHANNEL, NU, channel_fluid, poiseuille, table1


@pytest.mark.slow
@pytest.mark.parametrize("tau", [0.8, 1.0])
def test_poiseuille_profile(tau):
    """Body-force plane Poiseuille between half-way bounce-back walls, 25 cells per width,
    from rest to 6 b^2/nu: within 0.5 % of the peak of u = g y (b - y) / (2 nu)."""
    r = poiseuille(25, tau=tau)
    assert r["error"] <= 5e-3, r["error"]
    assert r["uy_max"] < 1e-9 * r["u_exact"].max()


def test_couette_moving_wall():
    """Steady Couette flow: the top wall moving at U (Ladd's moving bounce-back) gives the
    linear profile u = U y / b exactly, and the wall shear stress mu U / b."""
    U = 0.05
    fm = channel_fluid(
        20,
        vbar=0.0,
        length=4 * B_CHANNEL / 20,
        walls=[
            {"name": "top", "points": [[0.0, B_CHANNEL], [1e-5, B_CHANNEL]], "velocity": [U, 0.0]}
        ],
    )
    cfg = config.parse(fm)
    lat = Lattice(cfg, cfg.dt_max)
    for _ in range(int(round(3 * B_CHANNEL**2 / NU / lat.dt))):
        lat.step()
    _, ux, _ = lat.fields()
    _, y = lat.cell_centres()
    err = np.abs(ux[:, 0] - U * y / B_CHANNEL).max() / U
    assert err < 1e-4, err


def _errors(r):
    fx, fy, m = r["history"][-1, 1:]
    return np.array([fx, fy, m]) / np.array(r["reference"]) - 1.0


def _drift(r):
    """Relative change of each force over the last 10 % of the run."""
    h = r["history"]
    k = int(0.9 * len(h))
    return np.abs(h[-1, 1:] / h[k, 1:] - 1.0)


@pytest.mark.slow
def test_table1_case2_converges():
    """Case 2 (fixed cell off the centre line): at 25 and 50 cells per width. The errors
    against the converged reference shrink by more than 3x from 25 to 50 (second order: 4x)
    and at 50 are within 1 % (fx) and 3 % (fy, m); steady to 0.05 %."""
    e25 = _errors(table1(2, 25))
    r50 = table1(2, 50)
    e50 = _errors(r50)
    assert np.all(np.abs(e50) < [0.01, 0.03, 0.03]), e50
    assert np.all(np.abs(e50) * 3 < np.abs(e25)), (e25, e50)
    assert np.all(_drift(r50) < 5e-4), _drift(r50)


@pytest.mark.slow
def test_table1_case1_rotating():
    """Case 1 (cell turning counter-clockwise at 62800 rad/s on the centre line) at 50 cells
    per width: within 1.5 % (fx) and 3 % (fy, m). A wrong sense of rotation, solid velocity or
    torque lumping changes the lift and torque by far more."""
    r = table1(1, 50)
    e = _errors(r)
    assert np.all(np.abs(e) < [0.015, 0.03, 0.03]), e
    assert np.all(_drift(r) < 5e-4), _drift(r)


@pytest.mark.parametrize("weighting, tol", [("linear", 1e-5), ("nt", 0.03)])
def test_archimedes_and_no_body_force_share(weighting, tol):
    """Fluid at rest under gravity -y between walls: the hydrostatic pressure gives a fixed
    cell the buoyancy rho0 g A (Archimedes) and nothing else. The body force acts only on
    the fluid share (1 - eps) of each cell: had the covered cells' share rho g A been part of
    the force, as with the body force applied everywhere, it would cancel the buoyancy.
    Exact with B = eps; with the NT weighting (B < eps in partial cells) 2.6 % low at 25
    cells per width (0.36 % at 50, 0.09 % at 100)."""
    from fsi_common.messages import circle, setup_message, step_message
    from lbm_worker.worker import LBMWorker

    g = 100.0  # m/s^2: hydrostatic density change g b / c_s^2 of 2e-4 in lattice units
    fm = channel_fluid(25, vbar=0.0, length=50e-6, psc_weighting=weighting)
    fm["gravity"] = [0.0, -g]
    w = LBMWorker(None)
    x, v = circle((25e-6, 25e-6), 4e-6, 0.0, 0.0)
    dt = w.setup(setup_message(fm, x, v))["dt"]
    n = int(round(2 * B_CHANNEL**2 / NU / dt))
    f = None
    for k in range(1, n + 1):
        f = w.step(step_message(k, k * dt, dt, x, v))["f"]
    area = 0.5 * 64 * 16e-12 * math.sin(2 * math.pi / 64)  # the 64-gon's area
    fy = f[:, 1].sum()
    assert fy == pytest.approx(1000.0 * g * area, rel=tol), fy / (1000.0 * g * area)
    assert abs(f[:, 0].sum()) < 1e-3 * fy
