"""The paper's Table 1 and Fig. 3 (section 3.1): case variants and the analysis of their runs.

Used by ``benchmarks/validate_table1.py`` (the full-resolution report, docs/validation.md)
and by the CI-size tests. Units: forces per unit depth, N/m; torques N m/m; SI otherwise.

The reference values, the paper's columns, the targets and their provenance are in
:mod:`fsi_common.table1_reference` (docs/physics.md, section 2): the converged body-fitted
finite element solution of the periodic channel driven by the body force of eq. 15, cell
centre fixed, case 1 turning counter-clockwise, no buoyancy term in the cell force.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from fsi_common.table1_reference import (  # noqa: F401 (this module's analysis vocabulary)
    MEAN_VELOCITY,
    PAPER,
    QUANTITIES,
    REFERENCE,
    SCALE,
    TARGET,
)

from .output import open_results

ROOT = Path(__file__).resolve().parents[1]
B = 50.0e-6  # m, channel width

CASE_FILES = {
    1: "paper_case1_rotating_cell.yaml",
    2: "paper_case2_fixed_cell.yaml",
    3: "paper_case3_free_cell.yaml",
    4: "paper_case4_deformable_cell.yaml",
}


def case_variant(
    case: int,
    ppw: float,
    fluid: dict | None = None,
    end: float | None = None,
    case_dir: Path | None = None,
    filename: str | None = None,
) -> dict:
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
    return Steady(
        float(ys.mean()),
        float(bm.std(ddof=1) / np.sqrt(blocks)),
        float(ys[half:].mean() - ys[:half].mean()),
    )


def forces(path: str | Path, body: str = "cell") -> dict:
    """Time series of a results file: t, fx, fy, m, q (n, 3) and the run's attributes."""
    with open_results(path) as f:
        out = {"t": f["time"][:], "q": f[f"bodies/{body}/q"][:]}
        F = f[f"bodies/{body}/fsi_force"][:]
        out.update(fx=F[:, 0], fy=F[:, 1], m=f[f"bodies/{body}/fsi_torque"][:])
        out["attrs"] = {
            k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items() if k != "case"
        }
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


def void_area(
    x: np.ndarray, dx: float, centre, radius: float, b: float = B, length: float = 250e-6
) -> float:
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
