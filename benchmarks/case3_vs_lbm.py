"""Table 1 case 3 (the free cell) of an SPH run against the lattice Boltzmann worker's run at
100 cells per width (results/lbm_validation/case3_100.csv, made by benchmarks/lbm_validation.py
--case3 100): the lateral position y(t) at every snapshot time, the largest deviation over the
whole run, and the cell's speed and rotation rate at the end (docs/validation.md).

    .venv/bin/python benchmarks/validate_table1.py --variants sph-dwrc-tv --cases 3 --ppw 50 \\
        --results results/validation_acc3 --out /tmp/case3.md --figures /tmp/case3
    .venv/bin/python benchmarks/case3_vs_lbm.py results/validation_acc3/sph-dwrc-tv_case3_50.h5

Targets (issue 16): |y - y_LB| <= 1 % of the channel width b at every output time up to 1.5 ms;
speed and rotation rate at 1.5 ms within 2 %. The rates at the end are given both as the last
record and as the mean over the last 0.1 ms (the SPH rates carry step-to-step noise).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
B = 50e-6  # m, channel width


def compare(h5: Path, csv: Path, every: float = 2.5e-4, window: float = 1e-4) -> str:
    with h5py.File(h5, "r") as f:
        t = f["time"][:]
        q = f["bodies/cell/q"][:]
        v = f["bodies/cell/v"][:]
    lb = np.loadtxt(csv, delimiter=",", skiprows=1)
    tl, yl, vxl, vyl, oml = lb[:, 0], lb[:, 2], lb[:, 4], lb[:, 5], lb[:, 6]
    out = [
        f"`{h5.name}` against `{csv.name}` (b = {B * 1e6:.0f} um):",
        "",
        "| t (ms) | y (um) | y_LB (um) | (y - y_LB) / b |",
        "|---|---|---|---|",
    ]
    for tt in np.arange(every, t[-1] + 1e-12, every):
        i = int(np.argmin(np.abs(t - tt)))
        y_lb = float(np.interp(t[i], tl, yl))
        out.append(
            f"| {t[i] * 1e3:.2f} | {q[i, 1] * 1e6:.3f} | {y_lb * 1e6:.3f} | "
            f"{100 * (q[i, 1] - y_lb) / B:+.2f} % |"
        )
    d = np.abs(q[:, 1] - np.interp(t, tl, yl)) / B
    out += [
        "",
        f"Largest |y - y_LB| / b over every record: {100 * d.max():.2f} % at "
        f"t = {t[d.argmax()] * 1e3:.3f} ms.",
        "",
    ]
    w, wl = t > t[-1] - window, tl > tl[-1] - window
    sp = np.hypot(v[:, 0], v[:, 1])
    sl = np.hypot(vxl, vyl)
    rows = [
        ("speed (m/s)", sp[-1], np.interp(t[-1], tl, sl), sp[w].mean(), sl[wl].mean()),
        (
            "rotation rate (rad/s)",
            v[-1, 2],
            np.interp(t[-1], tl, oml),
            v[w, 2].mean(),
            oml[wl].mean(),
        ),
    ]
    out += [
        f"| at t = {t[-1] * 1e3:.2f} ms | SPH | LB | error | SPH, mean of the last "
        f"{window * 1e3:.1f} ms | LB, same | error |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, a, b, am, bm in rows:
        out.append(
            f"| {name} | {a:.5g} | {b:.5g} | {100 * (a / b - 1):+.1f} % | {am:.5g} | "
            f"{bm:.5g} | {100 * (am / bm - 1):+.1f} % |"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("h5", type=Path, help="results file of an SPH case-3 run")
    ap.add_argument(
        "--lbm", type=Path, default=ROOT / "results" / "lbm_validation" / "case3_100.csv"
    )
    a = ap.parse_args(argv)
    print(compare(a.h5, a.lbm))
    return 0


if __name__ == "__main__":
    sys.exit(main())
