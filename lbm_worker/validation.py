"""Validation drivers that run the worker class directly (no server, no sockets).

* :func:`poiseuille`: body-force plane Poiseuille flow between half-way bounce-back walls.
* :func:`table1`: the paper's Table 1 cases 1-2 (docs/physics.md, section 2), the cell's motion
  prescribed as the server would send it (centre fixed, 64-node circle turning at omega).
"""

from __future__ import annotations

import math

import numpy as np

from fsi_common.messages import circle, setup_message, step_message
from fsi_common.table1_reference import REFERENCE

B_CHANNEL = 50e-6  # m
L_CHANNEL = 250e-6  # m
NU = 1e-6  # m^2/s
CASES = {
    1: {"centre": (75e-6, 25e-6), "omega": 62800.0},
    2: {"centre": (75e-6, 12.5e-6), "omega": 0.0},
}


def channel_fluid(
    cells: int, vbar: float = 0.2, tau: float = 1.0, length: float = L_CHANNEL, **extra
) -> dict:
    """The lbm fluid map of the paper's channel at ``cells`` lattice cells per width."""
    g = 12.0 * NU * vbar / B_CHANNEL**2
    fm = {
        "model": "lbm",
        "dx": B_CHANNEL / cells,
        "rho0": 1000.0,
        "mu": 1e-3,
        "tau": tau,
        "gravity": [g, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [length, B_CHANNEL], "periodic": [True, False]},
    }
    fm.update(extra)
    return fm


def resultant(x, f, c) -> tuple[float, float, float]:
    r = x - np.asarray(c)
    return (
        float(f[:, 0].sum()),
        float(f[:, 1].sum()),
        float(np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0])),
    )


def table1(
    case: int,
    cells: int,
    t_end: float = 2.0e-3,
    substeps: int = 1,
    record_every: float = 2.5e-5,
    **fluid_extra,
) -> dict:
    """Run Table 1 case 1 or 2 at ``cells`` per width to ``t_end``; return the force history
    (fx, fy, m about the centre; N/m, N m/m) and the worker."""
    from .worker import LBMWorker

    c = CASES[case]
    w = LBMWorker(None)
    x0, v0 = circle(c["centre"], 4e-6, c["omega"], 0.0)
    ready = w.setup(setup_message(channel_fluid(cells, **fluid_extra), x0, v0, substeps=substeps))
    dt = ready["dt"]
    n = max(1, math.ceil(t_end / dt - 1e-9))
    every = max(1, round(record_every / dt))
    hist = []
    for k in range(1, n + 1):
        x, v = circle(c["centre"], 4e-6, c["omega"], k * dt)
        out = w.step(step_message(k, k * dt, dt, x, v))
        if k % every == 0 or k == n:
            hist.append((k * dt, *resultant(x, out["f"], c["centre"])))
    return {
        "history": np.array(hist),
        "dt": dt,
        "steps": n,
        "worker": w,
        "reference": REFERENCE[case],
    }


def poiseuille(cells: int, tau: float = 1.0, vbar: float = 0.2, t_end_viscous: float = 6.0) -> dict:
    """Plane Poiseuille flow from rest to ``t_end_viscous`` b^2/nu: the final profile against
    u(y) = g y (b - y) / (2 nu) (max error, fraction of the peak)."""
    from .config import parse
    from .lattice import Lattice

    fm = channel_fluid(cells, vbar=vbar, tau=tau, length=4 * B_CHANNEL / cells)
    cfg = parse(fm)
    lat = Lattice(cfg, cfg.dt_max)
    n = int(round(t_end_viscous * B_CHANNEL**2 / NU / lat.dt))
    for _ in range(n):
        lat.step()
    rho, ux, uy = lat.fields()
    _, y = lat.cell_centres()
    g = fm["gravity"][0]
    ua = g / (2 * NU) * y * (B_CHANNEL - y)
    return {
        "y": y,
        "u": ux[:, 0],
        "u_exact": ua,
        "error": float(np.abs(ux - ua[:, None]).max() / ua.max()),
        "uy_max": float(np.abs(uy).max()),
        "steps": n,
    }
