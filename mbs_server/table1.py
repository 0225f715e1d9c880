"""The paper's Table 1 and Fig. 3 (section 3.1): reference values, case variants, analysis.

Used by ``benchmarks/validate_table1.py`` (the full-resolution report, docs/validation.md)
and by the CI-size tests. Units: forces per unit depth, N/m; torques N m/m; SI otherwise.

Reference: the converged body-fitted finite element solution of ../shared/PHYSICS.md,
section 2 (periodic channel driven by the body force of eq. 15, cell centre fixed, case 1
turning counter-clockwise, no buoyancy term in the cell force), which Fluent matches.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .output import open_results

ROOT = Path(__file__).resolve().parents[1]
B = 50.0e-6  # m, channel width

#: converged reference (PHYSICS.md section 2): (fx N/m, fy N/m, m N m/m)
REFERENCE = {1: (2.6068e-3, -7.6378e-4, -12.950e-9), 2: (2.1053e-3, 4.6014e-4, -1.4831e-9)}
#: the paper's Table 1 (Schoergenhumer et al. 2013), same units
PAPER = {
    "Fluent": {1: (2.60e-3, -7.62e-4, -12.92e-9), 2: (2.11e-3, 4.60e-4, -1.48e-9)},
    "IB-LB (paper)": {1: (2.64e-3, -7.96e-4, -13.57e-9), 2: (2.13e-3, 4.68e-4, -1.54e-9)},
    "MBD-SPH (paper)": {1: (2.70e-3, -5.40e-4, -12.55e-9), 2: (2.22e-3, 4.32e-4, -1.43e-9)},
}
#: the mean fluid velocity (m/s) of the converged reference (PHYSICS.md section 2): the
#: cell slows the body-force-driven flow below vbar = 0.2 m/s
MEAN_VELOCITY = {1: 0.1344, 2: 0.1590}
QUANTITIES = ("fx", "fy", "m")
#: display scale of each quantity in Table 1 (fx in 1e-3 N, fy in 1e-4 N, m in 1e-9 N m)
SCALE = {"fx": 1e-3, "fy": 1e-4, "m": 1e-9}
#: targets of PHYSICS.md section 3 at ~100 per width (|relative error|)
TARGET = {"fx": 0.03, "fy": 0.05, "m": 0.03}

CASE_FILES = {1: "paper_case1_rotating_cell.yaml", 2: "paper_case2_fixed_cell.yaml",
              3: "paper_case3_free_cell.yaml", 4: "paper_case4_deformable_cell.yaml"}


def case_variant(case: int, ppw: float, fluid: dict | None = None, end: float | None = None,
                 case_dir: Path | None = None, filename: str | None = None) -> dict:
    """The case dictionary of paper case 1, 2, 3 or 4 at ``ppw`` particles (or cells) per
    channel width (the resolution knob: ``fluid.dx = b / ppw``), with ``fluid`` keys replaced
    (e.g. ``{"solid_model": "dummy"}``) and optionally another end time (s); ``filename``
    reads another file of the same case (e.g. the lattice Boltzmann one)."""
    path = (case_dir or ROOT / "cases") / (filename or CASE_FILES[case])
    d = yaml.safe_load(path.read_text())
    d["fluid"]["dx"] = B / float(ppw)
    if fluid:
        d["fluid"].update(fluid)
    if end is not None:
        d["time"]["end"] = float(end)
    d.setdefault("output", {}).pop("file", None)
    return d


@dataclass
class Steady:
    """Time average of a force history over a window, with its uncertainty."""

    mean: float
    stderr: float  # standard error from 8 block means
    drift: float  # mean of the window's last half minus its first half

    def rel(self, ref: float) -> float:
        return self.mean / ref - 1.0


def steady(t: np.ndarray, y: np.ndarray, t0: float, blocks: int = 8) -> Steady:
    """Mean of y over t >= t0, the standard error of 8 block means and the drift."""
    s = t >= t0
    ys = y[s]
    if len(ys) < 2 * blocks:
        raise ValueError(f"too few samples after t = {t0:g} s ({len(ys)})")
    bm = np.array([b.mean() for b in np.array_split(ys, blocks)])
    half = len(ys) // 2
    return Steady(float(ys.mean()), float(bm.std(ddof=1) / np.sqrt(blocks)),
                  float(ys[half:].mean() - ys[:half].mean()))


def forces(path: str | Path, body: str = "cell") -> dict:
    """Time series of a results file: t, fx, fy, m, q (n, 3) and the run's attributes."""
    with open_results(path) as f:
        out = {"t": f["time"][:], "q": f[f"bodies/{body}/q"][:]}
        F = f[f"bodies/{body}/fsi_force"][:]
        out.update(fx=F[:, 0], fy=F[:, 1], m=f[f"bodies/{body}/fsi_torque"][:])
        out["attrs"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()
                        if k != "case"}
    return out


def table_values(path: str | Path, t0_fraction: float = 0.5) -> dict:
    """Steady fx, fy, m of a case-1/2 run: averages over the last (1 - t0_fraction) of it."""
    r = forces(path)
    t0 = t0_fraction * r["t"][-1]
    return {k: steady(r["t"], r[k], t0) for k in QUANTITIES}


def equilibrium(t: np.ndarray, y: np.ndarray, window: float) -> tuple[float, float]:
    """Lateral position at the end of a case-3 run: the mean of y over the last ``window``
    seconds and its change over that window (m)."""
    s = t >= t[-1] - window
    return float(y[s].mean()), float(y[s][-1] - y[s][0])


def void_area(x: np.ndarray, dx: float, centre, radius: float, b: float = B,
              length: float = 250e-6) -> float:
    """Area (m^2) of the channel that holds no fluid particle (no particle within 0.9 dx of
    a dx/2 grid point), outside the cell and away from the walls: where the fluid has torn
    apart. ``x`` (n, 2) particle positions, m."""
    from scipy.spatial import cKDTree

    h = 0.5 * dx
    gx, gy = np.meshgrid(np.arange(0.0, length, h), np.arange(dx, b - dx, h))
    q = np.column_stack([gx.ravel(), gy.ravel()])
    d, _ = cKDTree(x, boxsize=None).query(q)
    r = np.hypot(q[:, 0] - centre[0], q[:, 1] - centre[1])
    return float(np.count_nonzero((d > 0.9 * dx) & (r > radius + 0.5 * dx)) * h * h)
