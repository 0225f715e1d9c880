"""Validation cases with their analytic or series solutions (used by tests and benchmarks).

* :func:`poiseuille_series` -- plane Poiseuille start-up from rest between walls at y = 0 and
  y = b, driven by a body force g (Morris, Fox & Zhu 1997, eq. 21).
* :func:`couette_series` -- Couette start-up: the wall at y = b starts moving at U at t = 0
  (Morris, Fox & Zhu 1997, eq. 22).
* :func:`channel_map` -- the fluid map of the periodic channel with force-field walls.
* :func:`run_poiseuille`, :func:`run_couette`, :func:`run_hydrostatic` -- run a case and
  return its errors against the solution.

Times are given as fractions of the viscous time b^2 / (pi^2 nu) of the slowest mode; t = 5
leaves exp(-5) = 0.7 % of it: steady state.
"""

from __future__ import annotations

import math

import numpy as np

from fsi_common.messages import setup_message, step_message

from . import config
from .model import FluidModel


def poiseuille_series(y, t: float, g: float, nu: float, b: float, terms: int = 400):
    """u(y, t) (m/s) of plane Poiseuille start-up from rest (Morris et al. 1997, eq. 21)."""
    y = np.asarray(y, float)
    u = g / (2.0 * nu) * y * (b - y)
    for n in range(terms):
        k = 2 * n + 1
        u = u - (
            4.0
            * g
            * b
            * b
            / (nu * math.pi**3 * k**3)
            * np.sin(k * math.pi * y / b)
            * math.exp(-k * k * math.pi**2 * nu * t / (b * b))
        )
    return u


def couette_series(y, t: float, U: float, nu: float, b: float, terms: int = 400):
    """u(y, t) (m/s) of Couette start-up, wall y = b moving at U (Morris et al. 1997, eq. 22)."""
    y = np.asarray(y, float)
    u = U * y / b
    for n in range(1, terms + 1):
        u = u + (
            2.0
            * U
            / (n * math.pi)
            * (-1) ** n
            * np.sin(n * math.pi * y / b)
            * math.exp(-nu * n * n * math.pi**2 * t / (b * b))
        )
    return u


def channel_map(
    nres: int,
    b: float = 50e-6,
    length_dx: int = 12,
    umax: float = 0.3,
    mu: float = 1e-3,
    rho0: float = 1000.0,
    g: float | None = None,
    top_velocity: float = 0.0,
    initial: dict | None = None,
    **extra,
) -> dict:
    """Fluid map of a channel of width b, periodic in x (length length_dx * dx), walls at
    y = 0 and y = b as force fields. g defaults to the body force of peak speed umax,
    g = 8 nu umax / b^2 (eq. 15 with v_mean = 2 umax / 3); c0 = 10 umax."""
    dx = b / nres
    length = length_dx * dx
    nu = mu / rho0
    if g is None:
        g = 8.0 * nu * umax / (b * b)
    fm = {
        "model": "sph",
        "dx": dx,
        "rho0": rho0,
        "mu": mu,
        "v_ref": umax,
        "gravity": [g, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [length, b], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [length, 0.0]]},
            {"name": "top", "points": [[0.0, b], [length, b]], "velocity": [top_velocity, 0.0]},
        ],
    }
    if initial:
        fm["initial"] = initial
    fm.update(extra)
    return fm


def profile_error(y, u, u_exact, scale: float) -> float:
    """L2 (root mean square over the particles) velocity error relative to ``scale``."""
    return float(np.sqrt(np.mean((np.asarray(u) - np.asarray(u_exact)) ** 2)) / scale)


def run_poiseuille(
    nres: int, times=(0.2, 0.5, 1.0, 5.0), umax: float = 0.3, b: float = 50e-6, **kw
) -> dict:
    """Poiseuille start-up; L2 error (fraction of u_max) at each time (units b^2/(pi^2 nu))."""
    fm = channel_map(nres, b=b, umax=umax, **kw)
    model = FluidModel(config.parse(fm))
    it = model.integrator
    nu = fm["mu"] / fm["rho0"]
    g = fm["gravity"][0]
    tv = b * b / (math.pi**2 * nu)
    errs, profiles = [], []
    for tt in times:
        n = int(round(tt * tv / it.dt))
        while it.steps < n:
            it.step()
        o = it.ordered()
        y = o["x"][:, 1]
        errs.append(profile_error(y, o["v"][:, 0], poiseuille_series(y, it.t, g, nu, b), umax))
        profiles.append((it.t, y, o["v"][:, 0]))
    return {
        "times": list(times),
        "errors": errs,
        "steps": it.steps,
        "particles": it.n,
        "dt": it.dt,
        "model": model,
        "profiles": profiles,
        "g": g,
        "nu": nu,
        "b": b,
    }


def run_hydrostatic(
    nres: int = 20, depth: float = 0.02, g: float = 9.81, mu: float = 1.0, steps: int = 3000
) -> dict:
    """Fluid at rest in a closed box under gravity; returns the mean pressures per layer and
    the hydrostatic ones, and the largest particle speed at the end."""
    dx = depth / nres
    width = depth
    height = 1.25 * depth
    c0 = 10.0 * math.sqrt(g * depth)
    fm = {
        "model": "sph",
        "dx": dx,
        "rho0": 1000.0,
        "mu": mu,
        "c0": c0,
        "gravity": [0.0, -g],
        "domain": {"lo": [0.0, 0.0], "hi": [width, height], "periodic": [False, False]},
        "fill": [{"box": [[0.0, 0.0], [width, depth]]}],
        "walls": [
            {
                "name": "box",
                "points": [[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]],
                "closed": True,
            }
        ],
        "initial": {"hydrostatic_level": depth},
    }
    model = FluidModel(config.parse(fm))
    it = model.integrator
    for _ in range(steps):
        it.step()
    o = it.ordered()
    y = o["x"][:, 1]
    layer = np.floor(y / dx).astype(int)
    ks = np.unique(layer)
    p_mean = np.array([o["p"][layer == k].mean() for k in ks])
    y_mean = np.array([y[layer == k].mean() for k in ks])
    return {
        "y": y_mean,
        "p": p_mean,
        "p_exact": 1000.0 * g * (depth - y_mean),
        "p_bottom": 1000.0 * g * depth,
        "v_max": float(np.abs(o["v"]).max()),
        "y_min": float(y.min()),
        "x_min": float(o["x"][:, 0].min()),
        "x_max": float(o["x"][:, 0].max()),
        "width": width,
        "dx": dx,
        "model": model,
    }


def run_couette(
    nres: int, U: float = 0.3, b: float = 50e-6, times=(0.2, 0.5, 1.0, 5.0), length_dx: int = 12
) -> dict:
    """Couette start-up through the worker: the wall y = b is a moving surface (from SETUP
    and each STEP, velocity U in x), the wall y = 0 a static wall of the fluid map.

    Returns the L2 errors (fraction of U) at the times (units b^2/(pi^2 nu)) and the total
    nodal force on the moving wall at the end against the series' wall shear force."""
    from .worker import SPHWorker

    dx = b / nres
    length = length_dx * dx
    fm = channel_map(nres, b=b, length_dx=length_dx, umax=U, g=0.0)
    fm["walls"] = fm["walls"][:1]  # the top wall is the server's moving surface
    xs = np.array([[0.0, b], [length, b]])
    vs = np.array([[U, 0.0], [U, 0.0]])
    w = SPHWorker(None)
    ready = w.setup(setup_message(fm, xs, vs, [[0, 1]]))
    dt = ready["dt"]
    nu = fm["mu"] / fm["rho0"]
    tv = b * b / (math.pi**2 * nu)
    it = w.model.integrator
    errs, step, f = [], 0, None
    for tt in times:
        n = int(round(tt * tv / dt))
        while step < n:
            step += 1
            w.prepare_step()
            out = w.step(step_message(step, step * dt, dt, xs + vs * step * dt, vs))
            f = out["f"]
        o = it.ordered()
        y = o["x"][:, 1]
        errs.append(profile_error(y, o["v"][:, 0], couette_series(y, it.t, U, nu, b), U))
    # wall shear stress of the series at t: mu U / b (1 + 2 sum_n exp(-n^2 pi^2 nu t / b^2))
    decay = sum(math.exp(-n * n * math.pi**2 * nu * it.t / (b * b)) for n in range(1, 400))
    tau = fm["mu"] * U / b * (1.0 + 2.0 * decay)
    return {
        "times": list(times),
        "errors": errs,
        "steps": step,
        "particles": it.n,
        "force": f.sum(axis=0),
        "force_exact": np.array([-tau * length, 0.0]),
        "worker": w,
    }


def run_taylor_couette(
    solid_model: str,
    dx: float,
    traction_correction: bool = True,
    t_end: float = 4.0e-4,
    t_avg: float = 1.0e-4,
    **fluid,
) -> float:
    """Inner cylinder R1 = 4 um (a server surface, 64 nodes) turning at 62800 rad/s inside a
    fixed force-field wall R2 = 12 um, through the worker. Returns the steady torque on the
    inner cylinder (mean over t > t_avg) divided by the exact 4 pi mu omega R1^2 R2^2 /
    (R2^2 - R1^2) (negative torque: the ratio is positive). ``fluid``: further keys of the
    fluid map."""
    from .worker import SPHWorker

    R1, R2, w, mu = 4e-6, 12e-6, 62800.0, 1e-3
    exact = 4 * math.pi * mu * w * R1**2 * R2**2 / (R2**2 - R1**2)
    a2 = 2 * np.pi * np.arange(256) / 256
    outer = (R2 * np.stack([np.cos(a2), np.sin(a2)], 1)).tolist()
    L = R2 + 4 * dx
    fm = {
        "model": "sph",
        "dx": dx,
        "v_ref": 0.3,
        "solid_model": solid_model,
        "traction_correction": traction_correction,
        "domain": {"lo": [-L, -L], "hi": [L, L], "periodic": [False, False]},
        "fill": [{"polygon": outer}],
        "walls": [{"name": "outer", "points": outer, "closed": True}],
    }
    fm.update(fluid)
    nn = 64
    ang = 2 * np.pi * np.arange(nn) / nn

    def state(t):
        a = ang + w * t
        return (
            R1 * np.stack([np.cos(a), np.sin(a)], 1),
            w * R1 * np.stack([-np.sin(a), np.cos(a)], 1),
        )

    seg = np.stack([np.arange(nn), (np.arange(nn) + 1) % nn], 1)
    wk = SPHWorker(None)
    x0, v0 = state(0.0)
    dt = wk.setup(setup_message(fm, x0, v0, seg, closed=True))["dt"]
    T = []
    for k in range(1, int(t_end / dt) + 1):
        wk.prepare_step()
        x, v = state(k * dt)
        f = wk.step(step_message(k, k * dt, dt, x, v))["f"]
        if k * dt > t_avg:
            T.append(np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]))
    return float(-np.mean(T) / exact)
