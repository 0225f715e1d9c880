"""The snake turn: a soft ANCF fibre bending as it flips in simple shear (docs/validation.md,
"Jeffery orbits", "A soft fibre"; run by ``python benchmarks/jeffery.py --snake``).

A free, neutrally buoyant ANCF fibre of length L and thickness h (L / h = 10) starts at
theta0 = -0.15 rad (in the compressional quadrant of the shear) between walls at +-U; the
LBM worker with its local velocity fit (``fit_radius``: the fluid sees the bending) and
implicit coupling. Swept: the 2D elasto-viscous ratio S = E I / (mu G L^3) (I = h^3 / 12 per
unit depth). Measured per run (:func:`snake_measure`): the flip time, the smallest end-to-end
distance over the arc length, the largest curvature; the figure shows the outlines through
the turn.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.jeffery import OUTDIR, RHO, SHEAR  # noqa: E402

#: the slender fibre (m): length, thickness (L / h = 10), lattice step (h / dx = 3)
SNAKE_L, SNAKE_H, SNAKE_DX = 60e-6, 6e-6, 2e-6
#: its start angle (rad, in the compressional quadrant), elements, the stiffness ratios swept
SNAKE_THETA0, SNAKE_ELEMENTS = -0.15, 10
SNAKE_S = (1.0, 0.1, 0.03, 0.02, 0.01, 6e-5)
#: the axial stiffness raised by this factor (A x k, density / k: the same mass per length)
#: so that the fibre is nearly inextensible like Becker & Shelley's filament
SNAKE_AXIAL = 100.0
#: bending has set in where the smallest end-to-end distance over the arc length is below
ONSET = 0.99


def snake_case(
    S: float, end: float = 0.012, dx: float = SNAKE_DX, fit: float = SNAKE_H, substeps: int = 2
) -> dict:
    """A free, neutrally buoyant ANCF fibre (L = SNAKE_L, h = SNAKE_H) in simple shear
    G = SHEAR (walls at +-U, H = Lx = 2 L, mu = 1.6e-3 Pa s: Re = G (L/2)^2 / nu = 0.56),
    from theta0 = SNAKE_THETA0, of stiffness ratio S = E I / (mu G L^3) (I = h^3 / 12 per unit
    depth: the 2D form of Becker & Shelley's E I / (mu G L^4));
    implicit coupling, the LBM worker's local velocity fit of radius ``fit`` (m), ``substeps``
    LB steps per coupling step."""
    L, h = SNAKE_L, SNAKE_H
    H = Lx = round(2 * L / dx) * dx
    U, mu = 0.5 * SHEAR * H, 1.6e-3
    inertia = h**3 / 12
    E = S * mu * SHEAR * L**3 / inertia
    c, s = math.cos(SNAKE_THETA0), math.sin(SNAKE_THETA0)
    x0, y0 = 0.5 * Lx, 0.5 * H
    return {
        "name": f"snake_S{S:g}",
        "description": f"ANCF fibre L/h = {L / h:g} in simple shear, S = {S:g}",
        "time": {"end": end, "dt": "auto", "substeps": substeps},
        "bodies": [
            {
                "type": "ancf_beam",
                "name": "fibre",
                "start": [x0 - 0.5 * L * c, y0 - 0.5 * L * s],
                "end": [x0 + 0.5 * L * c, y0 + 0.5 * L * s],
                "elements": SNAKE_ELEMENTS,
                "E": float(f"{E:.6g}"),
                "A": h * SNAKE_AXIAL,
                "I": inertia,
                "density": RHO / SNAKE_AXIAL,
                "surface": {"type": "faces", "thickness": h, "per_element": 2},
            }
        ],
        "solver": {
            "coupling": "implicit",
            "rtol": 1e-6,
            "implicit": {"max_iterations": 50, "force_floor": 1e-10},
        },
        "fluid": {
            "model": "lbm",
            "dx": dx,
            "rho0": RHO,
            "mu": mu,
            "tau": 1.0,
            "fit_radius": fit,
            "domain": {"lo": [0.0, 0.0], "hi": [Lx, H], "periodic": [True, False]},
            "walls": [
                {"name": "bottom", "points": [[0.0, 0.0], [Lx, 0.0]], "velocity": [-U, 0.0]},
                {"name": "top", "points": [[0.0, H], [Lx, H]], "velocity": [U, 0.0]},
            ],
        },
        "output": {"every": 10},
    }


def centreline(q: np.ndarray, ne: int, length: float, m: int = 8) -> tuple:
    """Points (..., P, 2), unit normals (..., P, 2) and curvature (..., P) along ANCF
    centrelines q (..., 4 (ne + 1)): each element's cubic Hermite r(xi) of its end positions
    and slopes (reference element length ``length`` / ne), m + 1 points per element."""
    r = q.reshape(q.shape[:-1] + (ne + 1, 4))
    le = length / ne
    xi = np.linspace(0.0, 1.0, m + 1)
    N = np.stack([1 - 3 * xi**2 + 2 * xi**3, le * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3])
    N = np.concatenate([N, [le * (xi**3 - xi**2)]])
    dN = np.stack([6 * xi**2 - 6 * xi, le * (1 - 4 * xi + 3 * xi**2), 6 * xi - 6 * xi**2])
    dN = np.concatenate([dN, [le * (3 * xi**2 - 2 * xi)]]) / le
    ddN = np.stack([12 * xi - 6, le * (6 * xi - 4), 6 - 12 * xi, le * (6 * xi - 2)]) / le**2
    dofs = np.stack([r[..., :-1, 0:2], r[..., :-1, 2:4], r[..., 1:, 0:2], r[..., 1:, 2:4]], -2)
    pts, d1, d2 = (np.einsum("km,...ekd->...emd", B, dofs) for B in (N, dN, ddN))
    sh = pts.shape[:-3] + (-1,)
    pts, d1, d2 = pts.reshape(sh + (2,)), d1.reshape(sh + (2,)), d2.reshape(sh + (2,))
    speed = np.hypot(d1[..., 0], d1[..., 1])
    kap = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / speed**3
    normal = np.stack([-d1[..., 1], d1[..., 0]], -1) / speed[..., None]
    return pts, normal, kap


def _crossing(t, y, level: float) -> float:
    """The first time the decreasing y(t) reaches ``level`` (linear interpolation; nan if
    never)."""
    below = np.flatnonzero(y <= level)
    if len(below) == 0 or below[0] == 0:
        return float("nan")
    i = below[0]
    return float(t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1]))


def snake_measure(h5: Path, S: float) -> dict:
    """From a snake run: the end-to-end angle theta(t), the flip time (theta from -pi/4 to
    -3 pi/4, across the normal to the flow; nan when it does not get there), the smallest
    end-to-end distance over the arc length after the shear's start-up and the largest
    curvature times L."""
    from mbs_server.output import open_results

    with open_results(h5) as f:
        t = f["time"][:]
        q = f["bodies/fibre/q"][:]
    pts, _, kap = centreline(q, SNAKE_ELEMENTS, SNAKE_L)
    arc = np.sum(np.hypot(*np.diff(pts, axis=-2).transpose(2, 0, 1)), axis=-1)
    d = pts[:, -1] - pts[:, 0]
    ratio = np.hypot(d[:, 0], d[:, 1]) / arc
    theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    t_flip = _crossing(t, theta, -0.75 * math.pi) - _crossing(t, theta, -0.25 * math.pi)
    k = int(np.argmin(ratio))
    return {
        "S": S,
        "t": t,
        "q": q,
        "theta": theta,
        "ratio": ratio,
        "t_flip": t_flip,
        "ratio_min": float(ratio.min()),
        "t_ratio_min": float(t[k]),
        "theta_ratio_min": float(theta[k]),
        "kappa_max": float(kap.max() * SNAKE_L),
        "stretch": float(np.abs(arc / SNAKE_L - 1).max()),
        "t_end": float(t[-1]),
    }


def flip_ratio(t_flip: float, shear: float = SHEAR) -> float:
    """The aspect ratio r of the Jeffery ellipse that turns from -pi/4 to -3 pi/4 in t_flip:
    (pi - 2 atan r) (r + 1/r) / G = t_flip (decreasing in r; bisection; nan if none)."""
    if not math.isfinite(t_flip):
        return float("nan")
    lo, hi = 1.0, 1e3
    for _ in range(100):
        r = math.sqrt(lo * hi)
        if (math.pi - 2 * math.atan(r)) * (r + 1 / r) / shear > t_flip:
            lo = r
        else:
            hi = r
    return math.sqrt(lo * hi)


def snake_figure(runs: list[dict], every: list[dict], path: Path) -> None:
    """The fibre's outlines (thickness h) through the flip, one panel per stiffness of
    ``runs``; last panel: the end-to-end ratio against theta of all runs ``every``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(runs) + 1
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, r in zip(axes[0], runs, strict=False):
        pts, nrm, _ = centreline(r["q"], SNAKE_ELEMENTS, SNAKE_L)
        c = pts.mean(axis=1)
        # snapshots every pi / 8 of the end-to-end angle through the flip
        marks = SNAKE_THETA0 - np.arange(0, 9) * math.pi / 8
        for j, th in enumerate(marks):
            if th < r["theta"][-1]:
                break
            k = int(np.argmax(r["theta"] <= th))
            side = 0.5 * SNAKE_H * nrm[k]
            top, bot = pts[k] + side - c[k], pts[k] - side - c[k]
            ring = np.concatenate([top, bot[::-1], top[:1]]) / SNAKE_L
            ax.fill(ring[:, 0], ring[:, 1], color=cmap(j / 8), alpha=0.55, lw=0.6)
            ax.plot(ring[:, 0], ring[:, 1], color=cmap(j / 8), lw=0.6)
        ax.set_aspect("equal")
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.6, 0.6)
        ax.set_title(f"S = {r['S']:g}: min end-to-end {r['ratio_min']:.3f}", fontsize=8)
        ax.set_xlabel("x / L (about the centroid)", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0][0].set_ylabel("y / L", fontsize=7)
    ax = axes[0][-1]
    for r in every:
        ax.plot(-r["theta"], r["ratio"], lw=1, label=f"S = {r['S']:g}")
    ax.axhline(ONSET, color="k", lw=0.6, ls=":")
    ax.set_xlabel("-theta (rad), end-to-end angle", fontsize=7)
    ax.set_ylabel("end-to-end distance / arc length", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=5.5)
    ax.grid(alpha=0.3)
    fig.suptitle(
        f"ANCF fibre L/h = {SNAKE_L / SNAKE_H:g} in simple shear (LBM, h/dx = "
        f"{SNAKE_H / SNAKE_DX:g}): outlines every pi/8 of its turn from theta = "
        f"{SNAKE_THETA0:g} rad (dark to light)",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def run_snake(S_values=SNAKE_S, reuse: bool = False, figure_path: Path | None = None) -> str:
    """The snake-turn sweep: one run per S (``--reuse``: the existing results only); a
    table, and the figure of the stiffest and the softest runs with a third between."""
    OUTDIR.mkdir(parents=True, exist_ok=True)
    runs = []
    for S in S_values:
        tag = f"snake_S{S:g}"
        h5 = OUTDIR / f"{tag}.h5"
        if not h5.exists():
            if reuse:
                print(f"{tag}: not run (no {h5.name}); skipped", file=sys.stderr)
                continue
            path = OUTDIR / f"{tag}.yaml"
            path.write_text(yaml.safe_dump(snake_case(S), sort_keys=False))
            cmd = [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(h5), "-q"]
            subprocess.run(cmd, check=True)
        runs.append(snake_measure(h5, S))
    out = (
        "| S = E I / (mu G L^3) | E (Pa) | flip time (s), theta -pi/4 to -3 pi/4 | r_e of it "
        "| smallest end-to-end / arc length | at theta (rad) | largest curvature x L "
        "| largest stretch | simulated to (s) |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    for r in runs:
        E = snake_case(r["S"])["bodies"][0]["E"]
        out += (
            f"| {r['S']:g} | {E:.3g} | {r['t_flip']:.4g} | {flip_ratio(r['t_flip']):.2f} "
            f"| {r['ratio_min']:.6f} "
            f"| {r['theta_ratio_min']:.2f} | {r['kappa_max']:.3g} | {r['stretch']:.1e} "
            f"| {r['t_end']:.3g} |\n"
        )
    if figure_path is not None and runs:
        runs.sort(key=lambda r: -r["S"])
        onset = next((r for r in runs if r["ratio_min"] < ONSET), runs[-1])
        shown = [runs[0]] + ([onset] if onset is not runs[-1] else []) + [runs[-1]]
        snake_figure(shown, runs, figure_path)
    return out
