"""Full-resolution validation of the SPH fluid (the figures and tables of docs/sph.md).

    .venv/bin/python benchmarks/sph_validation.py [--quick] [--figures DIR] [--out FILE]

* plane Poiseuille start-up against the series solution (Morris et al. 1997) at 25, 50 and
  100 particles per width, four times up to steady state; the viscous term of eq. 6
  ("monaghan") and h = 1.3 dx for comparison at 50 per width, with the default scheme
  (``accurate``: dummy walls and the transport velocity), the paper's force-field walls
  (``scheme: paper``) and dummy walls without the transport velocity;
* Couette start-up with the moving wall a server surface (through the worker), 50 per width,
  and the shear force on the moving wall;
* hydrostatic pressure in a closed box, 40 particles per depth;
* no wall crossing: 10,000 steps of channel flow at Re = 50, 50 particles per width.

Markdown goes to stdout (or --out); profile plots (PNG) to --figures when matplotlib is there.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sph_client import config  # noqa: E402
from sph_client.model import FluidModel  # noqa: E402
from sph_client.validation import (  # noqa: E402
    channel_map,
    poiseuille_series,
    run_couette,
    run_hydrostatic,
    run_poiseuille,
)

TIMES = (0.2, 0.5, 1.0, 5.0)


def poiseuille_table(res, quick, figdir):
    rows = []
    paper = {"scheme": "paper"}  # force-field walls
    runs = [(n, {}) for n in res]  # the default scheme (accurate: dummy walls, transport)
    runs += [(n, paper) for n in res]
    if not quick:
        runs += [(50, {**paper, "viscosity": "monaghan"}), (50, {**paper, "h_over_dx": 1.3})]
        runs += [(n, {**paper, "wall_model": "dummy"}) for n in res]
    for n, kw in runs:
        t0 = time.perf_counter()
        r = run_poiseuille(n, times=TIMES, **kw)
        wall = time.perf_counter() - t0
        label = ", ".join(f"{k} = {v}" for k, v in kw.items()) or "defaults"
        rows.append(
            f"| {n} | {label} | {r['particles']} | {r['steps']} | "
            + " | ".join(f"{100 * e:.3f}" for e in r["errors"])
            + f" | {wall:.1f} |"
        )
        if figdir and not kw:
            _profile_figure(r, n, figdir)
    head = (
        "| per width | settings | particles | steps | "
        + " | ".join(f"t = {t:g}" for t in TIMES)
        + " | wall (s) |\n"
        + "|---" * (5 + len(TIMES))
        + "|"
    )
    return head + "\n" + "\n".join(rows)


def _profile_figure(r, n, figdir):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    b, nu, g = r["b"], r["nu"], r["g"]
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    yy = np.linspace(0, b, 200)
    for k, (t, y, u) in enumerate(r["profiles"]):
        ax.plot(
            poiseuille_series(yy, t, g, nu, b),
            yy * 1e6,
            "k-",
            lw=1,
            label="series" if k == 0 else None,
        )
        ax.plot(u, y * 1e6, ".", ms=2.5, label=f"SPH, t = {TIMES[k]:g}")
    ax.set_xlabel("u (m/s)")
    ax.set_ylabel("y (um)")
    ax.set_title(f"Poiseuille start-up, {n} particles per width")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(figdir).mkdir(parents=True, exist_ok=True)
    fig.savefig(Path(figdir) / f"sph_poiseuille_{n}.png", dpi=120)
    plt.close(fig)


def couette_table(res):
    rows = []
    for n in res:
        r = run_couette(n, times=TIMES)
        fx = r["force"][0]
        fe = r["force_exact"][0]
        rows.append(
            f"| {n} | {r['particles']} | {r['steps']} | "
            + " | ".join(f"{100 * e:.3f}" for e in r["errors"])
            + f" | {fx:.5e} | {fe:.5e} | {100 * (fx / fe - 1):+.2f} |"
        )
    head = (
        "| per width | particles | steps | "
        + " | ".join(f"t = {t:g}" for t in TIMES)
        + " | wall force fx (N/m) | series (N/m) | diff (%) |\n"
        + "|---" * (6 + len(TIMES))
        + "|"
    )
    return head + "\n" + "\n".join(rows)


def hydrostatic_table(res):
    rows = []
    for n in res:
        r = run_hydrostatic(nres=n, steps=150 * n)
        dx, w = r["dx"], r["width"]
        o = r["model"].integrator.ordered()
        x, y, p = o["x"][:, 0], o["x"][:, 1], o["p"]
        inner = (y > 3 * dx) & (y < 0.02 - 3 * dx) & (x > 3 * dx) & (x < w - 3 * dx)
        pe = 1000.0 * 9.81 * (0.02 - y)
        slope = -np.polyfit(y[inner], p[inner], 1)[0] / (1000.0 * 9.81)
        rms = np.sqrt(np.mean((p[inner] - pe[inner]) ** 2)) / r["p_bottom"]
        mx = np.abs(p[inner] - pe[inner]).max() / r["p_bottom"]
        first = np.abs(p[y < dx] - pe[y < dx]).mean() / r["p_bottom"]
        rows.append(
            f"| {n} | {len(p)} | {150 * n} | {slope:.4f} | {100 * rms:.2f} | "
            f"{100 * mx:.2f} | {100 * first:.1f} | {r['v_max']:.2e} |"
        )
    head = (
        "| per depth | particles | steps | dp/dy / (-rho0 g) | rms error (% p_bottom) | "
        "max error (%) | first row mean error (%) | max speed (m/s) |\n" + "|---" * 8 + "|"
    )
    return head + "\n" + "\n".join(rows)


def crossing_table(n, steps):
    b = 50e-6
    fm = channel_map(
        n,
        b=b,
        umax=1.0,
        length_dx=50,
        initial={"velocity": {"type": "poiseuille", "umax": 1.0, "y0": 0.0, "y1": b}},
    )
    it = FluidModel(config.parse(fm)).integrator
    ylo, yhi = np.inf, -np.inf
    t0 = time.perf_counter()
    for _ in range(steps):
        it.step()
        ylo = min(ylo, it.x[1].min())
        yhi = max(yhi, it.x[1].max())
    wall = time.perf_counter() - t0
    o = it.ordered()
    y = o["x"][:, 1]
    err = np.sqrt(np.mean((o["v"][:, 0] - 4 * y * (b - y) / b**2) ** 2))
    return (
        "| per width | particles | steps | Re (peak) | closest to y = 0 (dx) | "
        "closest to y = b (dx) | L2 error vs steady profile (% peak) | wall (s) |\n"
        + "|---" * 8
        + "|\n"
        + f"| {n} | {it.n} | {steps} | 50 | {ylo / (b / n):.3f} | {(b - yhi) / (b / n):.3f}"
        f" | {100 * err:.3f} | {wall:.1f} |"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="lower resolutions (a smoke run)")
    ap.add_argument("--figures", default=None, help="folder for PNG figures")
    ap.add_argument("--out", default=None, help="write the markdown here")
    a = ap.parse_args(argv)
    res = (20, 40) if a.quick else (25, 50, 100)
    t0 = time.perf_counter()
    parts = [
        "## Validation at full resolution\n",
        f"Made by `.venv/bin/python benchmarks/sph_validation.py` on {time.strftime('%Y-%m-%d')}"
        f" ({platform.machine()}, Python {platform.python_version()}). Errors are L2 (root "
        "mean square over all particles) relative to the peak (Poiseuille: u_max = 0.3 m/s; "
        "Couette: U = 0.3 m/s), in %, at t in units of b^2 / (pi^2 nu) (t = 5: steady state). "
        "Channel b = 50 um, nu = 1e-6 m^2/s, c0 = 3 m/s, periodic length 12 dx.\n",
        "### Plane Poiseuille start-up (series solution, Morris et al. 1997, eq. 21)\n",
        poiseuille_table(res, a.quick, a.figures),
        "",
        "### Couette start-up, moving wall from the server (Morris et al. 1997, eq. 22)\n",
        couette_table(res[1:2] if not a.quick else res[:1]),
        "",
        "### Hydrostatic pressure in a closed box (depth 20 mm, g = 9.81, mu = 1 Pa s)\n",
        "Interior: particles more than 3 dx from every wall and from the free surface.\n",
        hydrostatic_table((20, 40) if not a.quick else (20,)),
        "",
        "### No wall crossing at Re = 50\n",
        crossing_table(50 if not a.quick else 20, 10_000),
        "",
        f"Total wall time {time.perf_counter() - t0:.0f} s.",
    ]
    text = "\n".join(parts) + "\n"
    if a.out:
        Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
