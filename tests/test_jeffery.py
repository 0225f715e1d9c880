"""Simple shear between walls moving in opposite directions, and Jeffery orbits in it
(docs/validation.md, "Jeffery orbits"; the fine runs: benchmarks/jeffery.py).

Couette start-up between walls at y = 0 (moving at -U) and y = H (at +U), from rest: by
linearity the sum of two one-wall start-ups (Morris, Fox & Zhu 1997, eq. 22),
u(y, t) = c(y, t) - c(H - y, t) with c the series of one wall at y = H moving at U; steady,
u = U (2 y / H - 1).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from sph_client.validation import couette_series

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

H = 50e-6  # m
U = 0.1  # m/s
MU = 1e-2  # Pa s (nu = 1e-5 m^2/s: U H / nu = 0.5)
NU = MU / 1000.0
T_VISC = H * H / (math.pi**2 * NU)  # the slowest mode's time, s


def couette_two_walls(y, t):
    """u(y, t) (m/s) of the start-up with the bottom wall at -U and the top wall at +U."""
    return couette_series(y, t, U, NU, H) - couette_series(H - y, t, U, NU, H)


def _walls(length):
    return [
        {"name": "bottom", "points": [[0.0, 0.0], [length, 0.0]], "velocity": [-U, 0.0]},
        {"name": "top", "points": [[0.0, H], [length, H]], "velocity": [U, 0.0]},
    ]


def test_lbm_moving_walls_drive_couette_flow():
    """LBM, 20 cells across, both walls moving (Ladd's moving bounce-back, lbm_worker.kernels):
    at t = 0.5 H^2 / (pi^2 nu) the profile is the series' within 0.2 % of U (max over the
    cells; measured 0.035 %); steady (6 of those times), the line U (2 y / H - 1) within
    1e-9 U (bounce-back is exact for the linear profile: 1e-13 seen)."""
    from lbm_worker import config
    from lbm_worker.lattice import Lattice

    n = 20
    dx = H / n
    fm = {
        "model": "lbm",
        "dx": dx,
        "mu": MU,
        "domain": {"lo": [0.0, 0.0], "hi": [4 * dx, H], "periodic": [True, False]},
        "walls": _walls(4 * dx),
    }
    cfg = config.parse(fm)
    lat = Lattice(cfg, cfg.dt_max)
    _, y = lat.cell_centres()
    errs = []
    for tt in (0.5, 6.0):
        while lat.steps * lat.dt < tt * T_VISC - 0.5 * lat.dt:
            lat.step()
        _, ux, uy = lat.fields()
        errs.append(np.abs(ux[:, 0] - couette_two_walls(y, lat.steps * lat.dt)).max() / U)
        assert np.abs(uy).max() < 1e-9 * U
    assert errs[0] < 2e-3, errs
    assert np.abs(ux[:, 0] - U * (2 * y / H - 1)).max() / U < 1e-9


def test_sph_dummy_walls_drive_couette_flow():
    """SPH, 20 particles across, the walls as dummy layers moving with the walls' velocity
    (sph_client.boundaries.dummy_walls, the 'accurate' scheme's walls on the box sides): the
    L2 error against the series at 0.5 H^2 / (pi^2 nu) below 1 % of U (measured 0.29 %), at
    5 of those times (steady) below 0.2 % (0.04 %), and the steady profile's slope 2 U / H
    within 0.5 % (0.05 %)."""
    from sph_client import config
    from sph_client.model import FluidModel
    from sph_client.validation import profile_error

    n = 20
    dx = H / n
    length = 12 * dx
    fm = {
        "model": "sph",
        "dx": dx,
        "mu": MU,
        "v_ref": U,
        "domain": {"lo": [0.0, 0.0], "hi": [length, H], "periodic": [True, False]},
        "walls": _walls(length),
    }
    model = FluidModel(config.parse(fm))
    it = model.integrator
    assert model.wall_dummies is not None and model.wall_dummies.n > 0  # the walls are dummies
    assert np.allclose(np.sort(np.unique(model.wall_dummies.ud[0])), [-U, U])
    errs = []
    for tt in (0.5, 5.0):
        while it.t < tt * T_VISC - 0.5 * it.dt:
            it.step()
        o = it.ordered()
        y = o["x"][:, 1]
        errs.append(profile_error(y, o["v"][:, 0], couette_two_walls(y, it.t), U))
    slope = np.polyfit(y, o["v"][:, 0], 1)[0]
    assert errs[0] < 1e-2 and errs[1] < 2e-3, errs
    assert abs(slope / (2 * U / H) - 1) < 5e-3, slope


# -- the ellipse's period at a coarse resolution ---------------------------------------------
def _case(model: str, b_cells: float, gap: float, length: float, re: float, periods: float):
    """The case file cases/jeffery_<model>.yaml at another resolution b / dx, gap H / L,
    periodic length / L and Re = G a^2 / nu (shear rate G kept), through
    benchmarks/jeffery.variant's rules (restated here: tests do not import benchmarks)."""
    import yaml

    with open(os.path.join(ROOT, "cases", f"jeffery_{model}.yaml")) as fh:
        c = yaml.safe_load(fh)
    f = c["fluid"]
    pts = np.array(c["bodies"][0]["surface"]["points"])
    a, b = float(pts[:, 0].max()), float(pts[:, 1].max())
    H0 = f["domain"]["hi"][1]
    G = 2 * f["walls"][1]["velocity"][0] / H0
    dx = f["dx"] = float(f"{b / b_cells:.9g}")
    H, Lx = round(gap * 2 * a / dx) * dx, round(length * 2 * a / dx) * dx
    f["domain"] = {"lo": [0.0, 0.0], "hi": [Lx, H], "periodic": [True, False]}
    f["walls"] = _shear_walls(Lx, H, 0.5 * G * H)
    if "v_ref" in f:
        f["v_ref"] = 0.5 * G * H
    f["mu"] = f["rho0"] * G * a * a / re
    c["bodies"][0]["position"] = [0.5 * Lx, 0.5 * H]
    T = 2 * math.pi * (a / b + b / a) / G
    c["time"]["end"] = float(periods * T)
    c["output"] = {"every": 5}
    return c, a / b, G, H * H * f["rho0"] / (math.pi**2 * f["mu"]), T


def _shear_walls(Lx, H, Uw):
    return [
        {"name": "bottom", "points": [[0.0, 0.0], [Lx, 0.0]], "velocity": [-Uw, 0.0]},
        {"name": "top", "points": [[0.0, H], [Lx, H]], "velocity": [Uw, 0.0]},
    ]


def _period(tmp_path, model, **kw):
    """Run the case variant through ``mbs-server run``; the measured periods (s) from the
    half-period passes of Jeffery's phase after the shear's start-up, and Jeffery's T."""
    import yaml

    from mbs_server.output import open_results

    c, r, G, t_skip, T = _case(model, **kw)
    path = tmp_path / f"{model}.yaml"
    path.write_text(yaml.safe_dump(c))
    out = tmp_path / f"{model}.h5"
    p = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    with open_results(out) as h:
        t = h["time"][:]
        theta = h["bodies/ellipse/q"][:, 2]
    # Jeffery's phase: tan(2 pi t / T) = -r tan theta, = k pi / 2 when theta = -k pi / 2
    phi = np.unwrap(np.arctan2(-r * np.sin(theta), np.cos(theta)))
    passes = {}
    for k in range(1, int(phi[-1] // (math.pi / 2)) + 1):
        i = int(np.searchsorted(phi, k * math.pi / 2))
        s = (k * math.pi / 2 - phi[i - 1]) / (phi[i] - phi[i - 1])
        passes[k] = t[i - 1] + s * (t[i] - t[i - 1])
    periods = [
        2 * (passes[k + 2] - passes[k]) for k in passes if k + 2 in passes and passes[k] >= t_skip
    ]
    return periods, T


@pytest.mark.e2e
@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
def test_lbm_ellipse_turns_with_jefferys_period(tmp_path):
    """The LBM case at a very coarse resolution (b / dx = 3, a gap of 3 L, periodic length
    2 L, Re = 1, 1.1 T): the period from the half-period passes after the shear's start-up
    within 6 % of Jeffery's T (measured +4.8 %: coarse and confined; a wrong sense of
    rotation, a wall that does not drive the fluid or a torque off by a factor gives no
    pass or a period far off). The fine benchmark (docs/validation.md) carries the 3 %
    claim."""
    periods, T = _period(tmp_path, "lbm", b_cells=3, gap=3.0, length=2.0, re=1.0, periods=1.1)
    assert len(periods) >= 1, periods
    err = np.array(periods) / T - 1
    assert np.all(np.abs(err) < 0.06), err


@pytest.mark.slow
@pytest.mark.e2e
def test_sph_ellipse_period_at_a_very_coarse_resolution(tmp_path):
    """The SPH case at a very coarse resolution (b / dx = 3, a gap of 2 L, periodic length
    2 L, Re = 1, 1.1 T; 576 particles, about 4100 steps; 118-293 s under load averages of
    6-12 on the 2-core machine): the period from the half-period
    passes after the start-up within 25 % of Jeffery's T (measured +18.8 %: at a periodic
    length of 2 L the images alone lengthen the LBM period by 10 %, docs/validation.md,
    "Jeffery orbits"; a wall that does not drive the fluid or a wrong sense of rotation
    gives no pass). This holds the coarse number; the benchmark carries the comparison."""
    periods, T = _period(tmp_path, "sph", b_cells=3, gap=2.0, length=2.0, re=1.0, periods=1.1)
    assert len(periods) >= 1, periods
    err = np.array(periods) / T - 1
    assert np.all(np.abs(err) < 0.25), err


def _snake_ratio(tmp_path, S: float) -> float:
    """The smallest end-to-end distance over the arc length of the L / h = 10 ANCF fibre
    (benchmarks/jeffery.py, ``snake_case``) at h / dx = 2 and 10 LB steps per coupling step,
    to t = 4 ms (theta from -0.15 to about -0.65 rad: into the compressional quadrant)."""
    import yaml

    from benchmarks.jeffery_snake import snake_case, snake_measure

    c = snake_case(S, end=0.004, dx=3e-6, substeps=10)
    c["output"] = {"every": 20}
    path = tmp_path / f"snake_{S:g}.yaml"
    path.write_text(yaml.safe_dump(c))
    out = path.with_suffix(".h5")
    p = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return snake_measure(out, S)["ratio_min"]


@pytest.mark.e2e
@pytest.mark.slow
def test_lbm_soft_fibre_bends_in_shear_and_a_stiff_one_does_not(tmp_path):
    """The snake turn at a coarse resolution (docs/validation.md, "A soft fibre"): in the
    compressional quadrant a soft fibre (S = E I / (mu G L^3) = 0.01) bends, a stiff one
    (S = 10) stays straight; 0.99 is the docs' onset bound. Measured: 0.962 and 1 - 2e-9
    (24 s for the two runs at a load average of 4, 135 s beside two sweep runs). The fine
    lattice (h / dx = 3) at the same time: 0.9945 at S = 0.01 and 1 - 2e-7 at S = 1, over
    the whole turn 0.980 and 1.000; the coarse lattice bends the soft fibre more, so this
    holds the qualitative result and the fine runs carry the onset."""
    soft = _snake_ratio(tmp_path, 0.01)
    stiff = _snake_ratio(tmp_path, 10.0)
    assert soft < 0.99, soft
    assert stiff > 0.999, stiff
