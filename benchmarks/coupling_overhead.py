"""Coupling overhead: a coupled run with a fixed body over the fluid-only run of the same
particles and steps, same machine, same run (issue 4 target: <= 1.05).

    python benchmarks/coupling_overhead.py [--ppw 100] [--steps 300] [--repeat 2] [--threads N]
        [--no-overlap] [--pin] [--substeps K] [--out FILE]

The coupled run is ``mbs-server run`` on the demo case (Table 1 case 2, a fixed cell) at
``ppw`` particles per channel width; the fluid-only run is ``sph-worker run`` on the same
fluid map with the cell's 64-node surface as a closed static force-field wall, so both
compute the same particles, walls and steps. Loop times exclude start-up and compilation:
the coupled one is the server's step loop (RunSummary.wall_s), the fluid-only one
run.json's loop_s. ``--substeps K`` couples every K fluid steps (the case's ``time.substeps``;
the worker sub-cycles), so the coupled run makes steps / K exchanges for the same fluid steps.
Runs alternate, the best of ``repeat`` is kept; "all pairs" is the range
of coupled / fluid-only over every pair of runs (best coupled over worst fluid-only to worst
over best). The median ratio compares the median wall time per fluid step of the two runs
(best of ``repeat``): the same quantity without the steps that a busy machine (or an
output) made slow, which a shared VM needs. ``--pin`` is ``mbs-server run --layout split``:
the worker (and the fluid-only run) on all but the last core, the server and the ZeroMQ I/O
threads of both processes on the last one (``--io-core worker``: the worker's I/O thread on
the worker's cores, as before 2026-12-15).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def cases(
    ppw: int, steps: int, tmp: Path, threads: int | None, substeps: int = 1
) -> tuple[Path, Path]:
    c = yaml.safe_load((ROOT / "cases/demo_cell_channel.yaml").read_text())
    c["time"]["substeps"] = substeps
    c["fluid"]["dx"] = 50e-6 / ppw
    if threads:
        c["fluid"]["threads"] = threads
    # the coupled run takes 'steps' fluid steps; READY's dt is 'substeps' stable steps
    from sph_client import config
    from sph_client.model import FluidModel

    dt = FluidModel(config.parse(c["fluid"])).integrator.dt
    c["time"]["end"] = steps * dt
    c["output"] = {"every": 100, "flush_every": 100}
    coupled = tmp / "coupled.yaml"
    coupled.write_text(yaml.safe_dump(c))
    b = c["bodies"][0]
    r, n = b["surface"]["radius"], b["surface"]["nodes"]
    phi = 2 * np.pi * np.arange(n) / n
    pts = [[b["position"][0] + r * math.cos(p), b["position"][1] + r * math.sin(p)] for p in phi]
    fluid = dict(c["fluid"])
    fluid["walls"] = list(fluid["walls"]) + [{"name": "cell", "points": pts, "closed": True}]
    fluid["run"] = {"steps": steps}
    alone = tmp / "alone.yaml"
    alone.write_text(yaml.safe_dump(fluid))
    return coupled, alone


def layout_args(pin: bool, io_core: str = "server") -> tuple[list[str], list[str]]:
    """Extra arguments of ``mbs-server run`` and of its worker command. With ``pin``, the
    server's ``--layout split``: the worker on every core but the last (``--cpus``), the
    server on the last one, and the worker's ZeroMQ I/O thread there too (``io_core``
    "server") or on the worker's cores ("worker"). Without, ``--layout shared``."""
    if not pin:
        return ["--layout", "shared"], []
    if len(os.sched_getaffinity(0)) < 2:
        raise SystemExit("--pin needs at least two cores")
    return (
        ["--layout", "split"],
        ["--cpus", "{cpus}"] + (["--io-cpus", "{io_cpus}"] if io_core == "server" else []),
    )


def alone_args(pin: bool) -> list[str]:
    """``sph-worker`` options of the fluid-only run: with ``pin``, the worker's cores."""
    cpus = sorted(os.sched_getaffinity(0))
    return ["--cpus", ",".join(map(str, cpus[:-1]))] if pin else []


def run_coupled(
    case: Path, tmp: Path, overlap: bool, pin: bool, io_core: str = "server"
) -> tuple[float, float]:
    """(loop wall time, median wall time of a coupling step), s."""
    srv, wrk = layout_args(pin, io_core)
    worker = " ".join(
        [
            sys.executable,
            "-m",
            "sph_client",
            "--connect",
            "{endpoint}",
            "--outdir",
            f"{tmp}/w",
            "--overlap" if overlap else "--no-overlap",
        ]
        + wrk
    )
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mbs_server",
            "run",
            str(case),
            "-o",
            str(tmp / "c.h5"),
            "--worker-cmd",
            worker,
        ]
        + srv,
        capture_output=True,
        text=True,
    )
    if r.returncode:
        raise SystemExit(r.stderr)
    m = re.search(r"in ([0-9.]+) s \(.*median step ([0-9.]+) ms\)", r.stderr)
    return float(m.group(1)), float(m.group(2)) * 1e-3


def run_alone(case: Path, tmp: Path, pin: bool) -> tuple[float, float]:
    """(loop time, median time of a step), s."""
    out = tmp / "alone"
    r = subprocess.run(
        [sys.executable, "-m", "sph_client"] + alone_args(pin) + ["run", str(case), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    if r.returncode:
        raise SystemExit(r.stderr)
    s = json.loads((out / "run.json").read_text())
    return s["loop_s"], s["step_median_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ppw", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="numba threads of the worker in both runs (default: all)",
    )
    ap.add_argument(
        "--no-overlap",
        action="store_true",
        help="the worker runs its fluid part after STEP instead of meanwhile",
    )
    ap.add_argument(
        "--pin",
        action="store_true",
        help="mbs-server's --layout split: the worker on all cores but the last, "
        "the server and the messages on the last one (the fluid-only run "
        "on the worker's cores)",
    )
    ap.add_argument(
        "--io-core",
        choices=["server", "worker"],
        default="server",
        help="with --pin: where the worker's ZeroMQ I/O thread runs",
    )
    ap.add_argument(
        "--substeps",
        type=int,
        default=1,
        help="fluid steps per coupling step (time.substeps; default 1: every step)",
    )
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    threads = a.threads
    if a.pin and threads is None:
        threads = len(os.sched_getaffinity(0)) - 1
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if a.steps % a.substeps:
            raise SystemExit("--steps must be a multiple of --substeps")
        coupled, alone = cases(a.ppw, a.steps, tmp, threads, a.substeps)
        tc, ta, mc, ma = [], [], [], []
        for _ in range(a.repeat):
            t, m = run_coupled(coupled, tmp, not a.no_overlap, a.pin, a.io_core)
            tc.append(t)
            mc.append(m / a.substeps)
            t, m = run_alone(alone, tmp, a.pin)
            ta.append(t)
            ma.append(m)
    ratio = min(tc) / min(ta)
    spread = f"{min(tc) / max(ta):.3f}-{max(tc) / min(ta):.3f}" if a.repeat > 1 else ""
    mratio = min(mc) / min(ma)
    text = (
        f"### Coupling overhead ({datetime.date.today()})\n\n"
        f"`python benchmarks/coupling_overhead.py --ppw {a.ppw} --steps {a.steps} "
        f"--repeat {a.repeat}"
        + (f" --threads {a.threads}" if a.threads else "")
        + (" --no-overlap" if a.no_overlap else "")
        + (" --pin" if a.pin else "")
        + (" --io-core worker" if a.pin and a.io_core == "worker" else "")
        + (f" --substeps {a.substeps}" if a.substeps > 1 else "")
        + "`\n\n"
        f"| particles per width | worker threads | overlap | pinned (I/O thread) | steps | "
        f"fluid steps per exchange | "
        f"fluid-only loop (s) | coupled loop (s) | coupled / fluid-only | all pairs | "
        f"median fluid step, fluid-only / coupled (ms) | median ratio |\n"
        f"|---|---|---|---|---|---|---|---|---|---|---|---|\n"
        f"| {a.ppw} | {threads or 'all'} | {'no' if a.no_overlap else 'yes'} | "
        f"{f'yes ({a.io_core} core)' if a.pin else 'no'} | {a.steps} | {a.substeps} "
        f"| {min(ta):.3f} | {min(tc):.3f} | {ratio:.3f} | {spread} "
        f"| {min(ma) * 1e3:.3f} / {min(mc) * 1e3:.3f} | {mratio:.3f} |\n"
    )
    print(text)
    if a.out:
        p = Path(a.out)
        p.write_text((p.read_text() + "\n" if p.exists() else "") + text)


if __name__ == "__main__":
    main()
