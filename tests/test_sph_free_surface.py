"""Free surfaces in the SPH worker: the density diffusion, the free-surface keys, no particle
lost, and coarse versions of the dam break (Martin & Moyce 1952) and the still tank
(benchmarks/dam_break.py and benchmarks/still_tank.py hold the fine runs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.errors import SetupError
from sph_client import config
from sph_client.kernels import GRAD_2D
from sph_client.model import FluidModel
from sph_client.rates import density_diffusion
from sph_client.standalone import FreeSurfaceTerms, escaped, run_case
from sph_client.validation import (
    MARTIN_MOYCE,
    channel_map,
    open_box_map,
    run_dam_break,
    run_still_tank,
)


def _tank(periodic_x=False, mu=0.0, **kw):
    fm = open_box_map(0.01, 0.2, 0.15, ((0.0, 0.0), (0.2, 0.1)), 9.81, 20.0, mu, **kw)
    if periodic_x:
        fm["domain"]["periodic"] = [True, False]
        fm["walls"] = [fm["walls"][1]]
    return config.parse(fm)


def _brute_diffusion(x, rho, m, h, dd, hx, hy, rho0, lx=None):
    """D_i of :func:`density_diffusion` summed over all pairs (x: (2, N))."""
    d = x[:, :, None] - x[:, None, :]
    if lx is not None:
        d[0] -= lx * np.round(d[0] / lx)
    r = np.hypot(d[0], d[1])
    t = np.clip(1.0 - 0.5 * r / h, 0.0, None)
    f = GRAD_2D / h**4 * t**3
    slope = 0.5 * ((rho0 / rho[:, None]) ** 5 + (rho0 / rho[None, :]) ** 5)
    core = (rho[:, None] - rho[None, :]) - slope * (hx * d[0] + hy * d[1])
    return dd * (m[None, :] * f / rho[None, :] * core).sum(axis=1)


@pytest.mark.parametrize("periodic_x", [False, True])
def test_density_diffusion_matches_the_pair_sum_and_moves_density_only(periodic_x):
    cfg = _tank(periodic_x)
    it = FluidModel(cfg).integrator
    rng = np.random.default_rng(1)
    rho = 1000.0 * (1.0 + 0.01 * rng.standard_normal(it.n))
    drho = np.zeros(it.n)
    h, dd, hx, hy = it.fluid.h, 0.3, 0.5, -9.81e-3
    density_diffusion(it.x, rho, it.m, h, dd, hx, hy, 1000.0, drho, *it.cells.args())
    ref = _brute_diffusion(it.x, rho, it.m, h, dd, hx, hy, 1000.0, 0.2 if periodic_x else None)
    assert np.allclose(drho, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    # antisymmetric once weighted by the volumes: sum_i V_i D_i = 0
    vol = it.m / rho
    assert abs(vol @ drho) < 1e-12 * (vol @ np.abs(drho))


def test_density_diffusion_vanishes_in_the_hydrostatic_state():
    """With the hydrostatic part taken out the term vanishes, up to third-order terms, for
    the density of water at rest under gravity, rho0 (1 + 6 g d / c0^2)^(1/6) at depth d
    (Tait's law with dp = rho g dd), also beside the free surface and the bottom, where the
    plain term of Molteni & Colagrossi is not zero."""
    cfg = _tank()
    it = FluidModel(cfg).integrator
    f = it.fluid
    dd = 2 * 0.1 * f.h * f.c0
    hy = f.rho0 * f.gravity[1] / f.c0**2
    depth = 0.1 - it.x[1]
    rho = f.rho0 * (1.0 + 6.0 * 9.81 * depth / f.c0**2) ** (1.0 / 6.0)
    plain = np.zeros(it.n)
    density_diffusion(it.x, rho, it.m, f.h, dd, 0.0, 0.0, f.rho0, plain, *it.cells.args())
    corrected = np.zeros(it.n)
    density_diffusion(it.x, rho, it.m, f.h, dd, 0.0, hy, f.rho0, corrected, *it.cells.args())
    assert np.abs(plain).max() > 0.0
    assert np.abs(corrected).max() < 1e-4 * np.abs(plain).max()


def test_delta_sph_key_preset_and_errors():
    assert _tank().delta_sph == pytest.approx(config.DELTA_FREE)  # free surface
    assert _tank(scheme="paper").delta_sph == 0.0
    assert _tank(delta_sph=0.05).delta_sph == 0.05
    # the confined channel of Table 1 keeps its scheme: no density diffusion
    assert config.parse(channel_map(10, scheme="accurate")).delta_sph == 0.0
    for bad in (-0.1, 2.0, "x"):
        with pytest.raises(SetupError, match="delta_sph"):
            _tank(delta_sph=bad)
    assert _tank().wall_slip == "no_slip"
    with pytest.raises(SetupError, match="wall_slip"):
        _tank(wall_slip="slip")


def test_free_slip_walls_take_no_part_in_the_viscous_term():
    cfg = _tank(wall_slip="free_slip", mu=0.01)
    model = FluidModel(cfg)
    assert model.wall_dummies._cv > 0.0
    FreeSurfaceTerms(model)
    assert model.wall_dummies._cv == 0.0


def test_hydrostatic_start_gives_volumes_of_one_lattice_cell():
    cfg = _tank()
    model = FluidModel(cfg)
    FreeSurfaceTerms(model)
    it = model.integrator
    assert np.allclose(it.m / it.rho, cfg.dx**2, rtol=1e-12)
    # a particle beside a side wall starts balanced: no push away from the wall
    a = it.completed_state()["a"]
    side = (it.x[0] < cfg.dx) | (it.x[0] > 0.2 - cfg.dx)
    deep = it.x[1] < 0.1 - 4 * cfg.h
    assert np.abs(a[0, side & deep]).max() < 0.01 * 9.81


def test_escaped_names_the_wall_and_ignores_the_open_top():
    cfg = _tank()
    x = np.array([[0.05, 0.05], [0.1, 0.3]])  # one in the fluid, one above the open top
    assert escaped(cfg, x, 0.0) is None
    why = escaped(cfg, np.array([[0.05, -0.001]]), 0.25)
    assert "'bottom'" in why and "t = 0.25 s" in why and "y = 0 m" in why
    assert "'right'" in escaped(cfg, np.array([[0.2001, 0.05]]), 0.0)
    assert "non-finite" in escaped(cfg, np.array([[np.nan, 0.05]]), 0.0)


def test_standalone_run_counts_the_particles(tmp_path):
    cfg = _tank()
    s = run_case(
        cfg,
        {"t_end": None, "steps": 20, "snapshot_every": 5, "log_every": 0},
        None,
        echo=lambda _: None,
    )
    n = s["info"]["particles"]
    assert s["particle_counts"] == [n] * 5


@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
def test_still_tank_is_hydrostatic_and_at_rest():
    """Coarse still tank (10 particles per depth, h = 2 dx, alpha = 0.02): after the
    transient (t >= 16 sqrt(H/g)) every row deeper than 3 h is within 1 % of the weight of
    the water above it (measured 0.40 %), and the fastest particle moves at less than 1e-3
    sqrt(g H) (measured 7.6e-4); no particle is lost."""
    r = run_still_tank(per_H=10, t_end=24.0, t_settle=16.0)
    assert r["p_err_late"] < 0.01
    assert r["v_max_late"] < 1e-3
    assert (r["counts"] == r["n"]).all()


def test_dam_break_front_follows_martin_and_moyce():
    """Coarse dam break (10 particles across a, h = 2 dx) to T = 3.4: the front within the bound
    measured at this resolution of the data of Martin & Moyce (1952); the fine benchmark
    (benchmarks/dam_break.py) carries the validation claim."""
    r = run_dam_break(per_a=10, T_end=3.4)
    assert len(r["data"]) == 5 and r["data"][-1, 0] == MARTIN_MOYCE[4, 0]
    assert np.abs(r["rel_err"]).max() < BOUND_COARSE_DAM_BREAK
    assert (r["counts"] == r["n"]).all()
    assert math.isclose(r["T"][-1], 3.4, rel_tol=0.01)


#: measured at 10 particles per a (docs/validation.md, "Free surface")
BOUND_COARSE_DAM_BREAK = 0.08  # measured: -0.9, +0.7, -1.6, -4.0, -7.8 %
