"""Does the worker's fluid-only part really run while the server integrates?

    python benchmarks/coupling_overlap.py [--steps 400] [--work-ms 3] [--out docs/benchmarks.md]

Runs the demo case (``mbs-server run``, a local ``sph-worker`` with the mock fluid) with the
mock's fluid-only part set to ``work_ms`` of busy CPU work, once as the protocol runs it
(fluid part overlapping the server's step) and once with the overlap removed (the worker
does the same work inside its FSI part, after STEP arrived). From the per-step timings in the
results file it reports the server's MBS time, its wait for FORCES, the worker's parts, and
the wall time per step of both runs. Overlap is real when the overlapped run's wall time per
step is close to max(MBS, fluid) + FSI + latency rather than their sum.
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def run(work_s: float, overlap: bool, steps: int, tmp: Path) -> dict:
    c = yaml.safe_load((ROOT / "cases/demo_spring_disc.yaml").read_text())
    c["time"]["end"] = steps * c["time"]["dt"]
    c["output"] = {"file": str(tmp / f"o{overlap}.h5")}
    # the same CPU work either in the fluid-only part (overlapping the server's step) or in
    # the FSI part (after STEP arrived: serial)
    c["fluid"]["work_s" if overlap else "fsi_work_s"] = work_s
    case = tmp / f"c{overlap}.yaml"
    case.write_text(yaml.safe_dump(c))
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(case), "-q"], capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    if r.returncode:
        raise SystemExit(r.stderr)
    with h5py.File(c["output"]["file"], "r") as f:
        tm = {k: f["timing"][k][2:] for k in f["timing"]}
        n = len(f["time"]) - 1
    return {
        "wall_per_step_ms": wall / n * 1e3,
        **{k: float(np.nanmedian(v)) * 1e3 for k, v in tm.items()},
        "loop_per_step_ms": float(np.nanmedian(tm["mbs_s"] + tm["wait_s"])) * 1e3,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--work-ms", type=float, default=3.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        res = {ov: run(a.work_ms / 1e3, ov, a.steps, Path(d)) for ov in (True, False)}
    lines = [
        f"### Overlap of the worker's fluid part with the server's step ({datetime.date.today()})",
        "",
        f"`python benchmarks/coupling_overlap.py --steps {a.steps} --work-ms {a.work_ms}`"
        " (medians per coupling step, ms)",
        "",
        "| run | server MBS | server wait | worker fluid part | worker FSI part | loop per step |",
        "|---|---|---|---|---|---|",
    ]
    for ov, r in res.items():
        lines.append(
            f"| {'overlapped (protocol)' if ov else 'serial (same work after STEP)'} "
            f"| {r['mbs_s']:.2f} | {r['wait_s']:.2f} | {r['worker_fluid_s']:.2f} | "
            f"{r['worker_fsi_s']:.2f} | {r['loop_per_step_ms']:.2f} |"
        )
    o, s = res[True], res[False]
    saved = s["loop_per_step_ms"] - o["loop_per_step_ms"]
    lines += [
        "",
        f"The overlap saves {saved:.2f} ms per step of the possible "
        f"{min(o['mbs_s'], o['worker_fluid_s']):.2f} ms (min of MBS and fluid part).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        p = Path(a.out)
        p.write_text((p.read_text() + "\n" if p.exists() else "") + text)


if __name__ == "__main__":
    main()
