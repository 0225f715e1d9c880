"""Full-resolution validation of the lattice Boltzmann worker (docs/lbm.md, "Validation").

    .venv/bin/python benchmarks/lbm_validation.py [--cells 25 50 100 200] [--case3 100]
        [--substeps-fine 8] [--out docs/lbm.md]

Runs every case through ``mbs-server run`` (the real two-process path: the server's local
worker dispatches on ``fluid.model: lbm``), from the case files cases/lbm_case{1,2,3}_*.yaml
with only ``fluid.dx`` (= b / cells per width) changed. Up to 100 cells per width the cases
run as written (``time.dt: auto``: the worker chooses two LB steps per coupling step). Above
100 per width ``time.substeps`` is set to --substeps-fine (the worker then takes 2 x that many
LB steps per coupling step) only to save the server's per-step cost: the cell's motion is
prescribed, so the coupling step does not change the fluid problem (the nodes of the turning
cell move on chords within a coupling step: radius error 1 - cos(omega dt / 2) < 1e-4).

* plane Poiseuille flow (body force, half-way bounce-back walls) at 25 and 50 cells per
  width and several tau, from rest to 6 b^2/nu (directly on the lattice, no server): the
  largest error against u = g y (b - y) / (2 nu), in % of the peak;
* Table 1 cases 1-2 at each resolution: the steady fx, fy, m (the recorded body force and
  torque about the centre at t = 2e-3 s = 0.8 b^2/nu) against the converged reference of
  docs/physics.md, section 2, and the drift, the relative change over the last 2.5e-4 s;
* case 3 (free cell, vbar = 2/3) at --case3 cells per width, the server's Newton tolerance
  set to --case3-rtol (see its help): y(t) to
  results/lbm_validation/case3_<cells>.csv, the final y and vy.

The tables are printed and written between the markers ``<!-- BEGIN lbm_validation -->`` and
``<!-- END lbm_validation -->`` of --out.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fsi_common.table1_reference import REFERENCE  # noqa: E402
from lbm_worker.validation import poiseuille  # noqa: E402
from mbs_server.output import open_results  # noqa: E402

B = 50e-6
CASE_FILES = {
    1: "lbm_case1_rotating_cell.yaml",
    2: "lbm_case2_fixed_cell.yaml",
    3: "lbm_case3_free_cell.yaml",
}
OUTDIR = ROOT / "results" / "lbm_validation"


def run_case(
    case: int, cells: int, substeps: int = 1, rtol: float | None = None
) -> tuple[Path, float]:
    with open(ROOT / "cases" / CASE_FILES[case]) as fh:
        c = yaml.safe_load(fh)
    c["fluid"]["dx"] = B / cells
    if rtol is not None:
        c["solver"]["rtol"] = rtol
    if substeps > 1:
        c["time"]["substeps"] = substeps
    c["output"] = {"every": 10, "flush_every": 100}
    c["name"] = f"lbm_case{case}_{cells}"
    OUTDIR.mkdir(parents=True, exist_ok=True)
    path = OUTDIR / f"case{case}_{cells}.yaml"
    path.write_text(yaml.safe_dump(c, sort_keys=False))
    out = OUTDIR / f"case{case}_{cells}.h5"
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"case {case} at {cells} per width failed:\n{r.stderr}")
    return out, wall


def steady(out: Path) -> tuple[np.ndarray, np.ndarray]:
    """(fx, fy, m) at the end, and their relative change over the last 2.5e-4 s."""
    with open_results(out) as h:
        t = h["time"][:]
        F = h["bodies/cell/fsi_force"][:]
        M = h["bodies/cell/fsi_torque"][:]
    vals = np.column_stack([F, M])
    k = int(np.searchsorted(t, t[-1] - 2.5e-4))
    return vals[-1], np.abs(vals[-1] / vals[k] - 1.0)


def table1(cells_list, substeps_fine):
    rows = []
    for case in (1, 2):
        ref = np.array(REFERENCE[case])
        for cells in cells_list:
            out, wall = run_case(case, cells, substeps_fine if cells > 100 else 1)
            v, drift = steady(out)
            err = 100 * (v / ref - 1.0)
            rows.append(
                f"| {case} | {cells} | {1e3 * v[0]:.4f} | {err[0]:+.2f} | "
                f"{1e4 * v[1]:.4f} | {err[1]:+.2f} | {1e9 * v[2]:.4f} | {err[2]:+.2f} | "
                f"{100 * drift.max():.3f} | {wall:.0f} |"
            )
            print(rows[-1], flush=True)
    head = (
        "| case | cells per width | fx (1e-3 N/m) | err % | fy (1e-4 N/m) | err % | "
        "m (1e-9 N m/m) | err % | drift % | wall (s) |\n|---" + "|---" * 9 + "|"
    )
    refs = "\n".join(
        f"| {c} | reference | {1e3 * r[0]:.4f} | | {1e4 * r[1]:.4f} | | {1e9 * r[2]:.4f} | | | |"
        for c, r in REFERENCE.items()
    )
    return head + "\n" + refs + "\n" + "\n".join(rows)


def poiseuille_table(cells_list=(25, 50), taus=(0.6, 0.8, 1.0, 1.5)):
    rows = []
    for cells in cells_list:
        errs = [100 * poiseuille(cells, tau=t)["error"] for t in taus]
        rows.append(f"| {cells} | " + " | ".join(f"{e:.3f}" for e in errs) + " |")
        print(rows[-1], flush=True)
    head = (
        "| cells per width | "
        + " | ".join(f"tau = {t:g}" for t in taus)
        + " |\n|---"
        + "|---" * len(taus)
        + "|"
    )
    return (
        "Plane Poiseuille, max error in % of the peak velocity:\n\n" + head + "\n" + "\n".join(rows)
    )


def case3(cells, rtol):
    out, wall = run_case(3, cells, rtol=rtol)
    with open_results(out) as h:
        t = h["time"][:]
        q = h["bodies/cell/q"][:]
        v = h["bodies/cell/v"][:]
    csv = OUTDIR / f"case3_{cells}.csv"
    np.savetxt(
        csv,
        np.column_stack([t, q, v]),
        delimiter=",",
        header="t_s,x_m,y_m,theta_rad,vx_m_s,vy_m_s,omega_rad_s",
        comments="",
    )
    k = int(np.searchsorted(t, t[-1] - 1e-4))
    line = (
        f"| {cells} | {1e6 * q[-1, 1]:.3f} | {q[-1, 1] / B:.4f} | "
        f"{1e6 * (q[-1, 1] - q[k, 1]):+.3f} | {v[-1, 1]:+.2e} | {v[-1, 0]:.4f} | "
        f"{v[-1, 2]:.0f} | {wall:.0f} |"
    )
    print(line, flush=True)
    for tt in (2.5e-4, 5e-4, 7.5e-4, 1e-3, 1.25e-3, 1.5e-3):
        j = min(int(np.searchsorted(t, tt - 1e-12)), len(t) - 1)
        print(f"  t = {t[j]:.3e} s: y = {1e6 * q[j, 1]:.3f} um", flush=True)
    head = (
        "| cells per width | y(1.5e-3 s) (um) | y / b | y change over the last 1e-4 s "
        "(um) | vy (m/s) | vx (m/s) | omega (rad/s) | wall (s) |\n|---" + "|---" * 7 + "|"
    )
    return head + "\n" + line, csv


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, nargs="*", default=[25, 50, 100, 200])
    ap.add_argument("--case3", type=int, nargs="*", default=[100])
    ap.add_argument("--substeps-fine", type=int, default=8)
    ap.add_argument(
        "--case3-rtol",
        type=float,
        default=1e-8,
        help="server Newton tolerance for case 3: with the case file's 1e-10 the "
        "server's Newton stalled at 100 per width (relative residual 1.13e-10 "
        "after 25 iterations in step 12184; with 1e-9: 1.54e-9 in step 17835), "
        "see docs/lbm.md",
    )
    ap.add_argument("--no-poiseuille", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "docs" / "lbm.md"))
    a = ap.parse_args()
    load = os.getloadavg()
    parts = [
        f"Command: `.venv/bin/python benchmarks/lbm_validation.py {' '.join(sys.argv[1:])}`"
        f"; load average at the start {load[0]:.2f} (2 cores).\n"
    ]
    if not a.no_poiseuille:
        parts.append(poiseuille_table())
    if a.cells:
        parts.append(
            "Table 1 (steady values at t = 2e-3 s):\n\n" + table1(a.cells, a.substeps_fine)
        )
    for cells in a.case3:
        tab, csv = case3(cells, a.case3_rtol)
        parts.append("Case 3 (free cell), y(t) in `" + str(csv.relative_to(ROOT)) + "`:\n\n" + tab)
    block = "\n\n".join(parts)
    print(block)
    out = Path(a.out)
    if out.exists():
        text = out.read_text()
        b, e = "<!-- BEGIN lbm_validation -->", "<!-- END lbm_validation -->"
        if b in text and e in text:
            text = text[: text.index(b) + len(b)] + "\n" + block + "\n" + text[text.index(e) :]
            out.write_text(text)


if __name__ == "__main__":
    main()
