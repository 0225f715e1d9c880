"""Where the worker's time goes in a coupled run: per-step medians of its pieces.

    python benchmarks/coupling_profile.py [--ppw 100] [--steps 400] [--pin]
        [--io-core server|worker] [--substeps K] [--repeat R]

Runs the case of ``coupling_overhead.py`` (the demo's fixed cell) coupled, with the SPH
worker's pieces wrapped in timers (the fluid parts, the force fields, the dfdv, receiving,
decoding, checking and sending messages), and the fluid-only run the same way. Prints, for
each piece, its median per call and its total per coupling step (us). The timers cost about
a microsecond a call; the loop times are therefore a little longer than
``coupling_overhead.py``'s. Nothing here is used by the code: it monkeypatches a worker
process started with ``--as-worker`` (or ``--as-fluid-only``) for this measurement only.
``--pin`` and ``--io-core`` as in ``coupling_overhead.py``. The last lines give the worker's
work besides the fluid per exchange (each coupled run's median cycle less the medians of its
fluid parts), the ratio of the median cycle to the fluid-only run's median step, and the
worker's CPU time per exchange by thread (Linux schedstat, between the 10th and the last
50th FORCES): the main thread, ZeroMQ's I/O thread, the others.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent

# (label, module, attribute path): the pieces timed in the worker
PIECES = [
    ("cycle: FORCES to FORCES", None, None),
    ("fluid-only part (first_half)", "sph_client.integrator", "Integrator.first_half"),
    ("FSI part (second_half)", "sph_client.integrator", "Integrator.second_half"),
    ("  force fields (Surfaces.apply)", "sph_client.boundaries.surfaces", "Surfaces.apply"),
    ("    binning (Surfaces._bin)", "sph_client.boundaries.surfaces", "Surfaces._bin"),
    ("whole fluid step (fluid-only run)", "sph_client.integrator", "Integrator.step"),
    ("handler step (SPHWorker.step)", "sph_client.worker", "SPHWorker.step"),
    ("  traction correction forces", "sph_client.boundaries.traction", "TractionCorrection.forces"),
    ("  dfdv (SPHWorker._linearization)", "sph_client.worker", "SPHWorker._linearization"),
    ("receive STEP (Channel.recv_frames)", "protocol.channel", "Channel.recv_frames"),
    ("decode (codec.decode)", "protocol.channel", "decode"),
    (
        "check STEP (WorkerSession._check_step)",
        "protocol.worker_session",
        "WorkerSession._check_step",
    ),
    ("send FORCES (WorkerSession._send)", "protocol.worker_session", "WorkerSession._send"),
    ("  encode (codec.encode)", "protocol.channel", "encode"),
    ("  zmq sends (Channel._send_parts)", "protocol.channel", "Channel._send_parts"),
]


def _thread_cpu() -> dict[str, float]:
    """CPU time (s) of this process's threads so far, by kind: the main thread, ZeroMQ's
    I/O thread(s), the rest (Linux /proc/<pid>/task/<tid>/schedstat, nanoseconds)."""
    cpu = {"main": 0.0, "zmq I/O": 0.0, "other": 0.0}
    pid = os.getpid()
    for t in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{t}/schedstat") as fh:
                ns = int(fh.read().split()[0])
            with open(f"/proc/{pid}/task/{t}/comm") as fh:
                comm = fh.read()
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended meanwhile
        kind = "main" if int(t) == pid else "zmq I/O" if comm.startswith("ZMQbg/IO") else "other"
        cpu[kind] += ns * 1e-9
    return cpu


def _instrument(out: str) -> None:
    """Wrap PIECES in timers in this process; write {label: [calls, total s, median s]}."""
    import importlib

    times: dict[str, list[float]] = {}

    def wrap(label, owner, name):
        fn = getattr(owner, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                times.setdefault(label, []).append(time.perf_counter() - t0)

        setattr(owner, name, timed)

    for label, mod, path in PIECES:
        if mod is None:
            continue
        owner = importlib.import_module(mod)
        *outer, name = path.split(".")
        for o in outer:
            owner = getattr(owner, o)
        wrap(label, owner, name)
    from protocol import worker_session as roles

    send = roles.WorkerSession._send
    last = [None]
    n_forces = [0]
    cpu = {}  # (FORCES count, wall time, thread CPU times) after the 10th and the latest 50th

    def cycle(self, mtype, *a, **k):
        r = send(self, mtype, *a, **k)
        if mtype == "FORCES":
            t = time.perf_counter()
            if last[0] is not None:
                times.setdefault(PIECES[0][0], []).append(t - last[0])
            last[0] = t
            n_forces[0] += 1
            if n_forces[0] == 10 or (n_forces[0] > 10 and n_forces[0] % 50 == 0):
                cpu["first" if n_forces[0] == 10 else "last"] = (n_forces[0], t, _thread_cpu())
        return r

    roles.WorkerSession._send = cycle

    def dump():
        res = {k: [len(v), float(np.sum(v)), float(np.median(v))] for k, v in times.items()}
        if "last" in cpu:  # CPU per exchange by thread, and the wall time per exchange
            (n0, t0, c0), (n1, t1, c1) = cpu["first"], cpu["last"]
            res["threads"] = {k: (c1[k] - c0[k]) / (n1 - n0) for k in c0}
            res["threads"]["wall"] = (t1 - t0) / (n1 - n0)
        with open(out, "w") as fh:
            json.dump(res, fh)

    atexit.register(dump)


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] in ("--as-worker", "--as-fluid-only"):
        sys.path.insert(0, str(ROOT.parent))  # this checkout's packages, not an installed one
        _instrument(sys.argv[2])
        from sph_client.cli import main as worker_main

        sys.argv = [sys.argv[0]] + sys.argv[3:]
        worker_main()
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--ppw", type=int, default=100)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--pin", action="store_true")
    ap.add_argument("--substeps", type=int, default=1)
    ap.add_argument(
        "--io-core",
        choices=["server", "worker"],
        default="server",
        help="with --pin: where the worker's ZeroMQ I/O thread runs",
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="pairs of runs (coupled, then fluid-only); each median is the "
        "smallest of its runs' (the least disturbed on a shared machine)",
    )
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import coupling_overhead as co

    srv, wrk = co.layout_args(a.pin, a.io_core)
    threads = len(os.sched_getaffinity(0)) - 1 if a.pin else None
    me = [sys.executable, str(Path(__file__).resolve())]
    runs = []  # (coupled, fluid-only) {label: [calls, total s, median s]} per pair
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        coupled, alone = co.cases(a.ppw, a.steps, tmp, threads, a.substeps)
        for _ in range(a.repeat):
            worker = " ".join(
                me
                + [
                    "--as-worker",
                    str(tmp / "w.json"),
                    "--connect",
                    "{endpoint}",
                    "--outdir",
                    str(tmp / "w"),
                ]
                + wrk
            )
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "mbs_server",
                    "run",
                    str(coupled),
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
            r = subprocess.run(
                me
                + ["--as-fluid-only", str(tmp / "a.json")]
                + co.alone_args(a.pin)
                + ["run", str(alone), "-o", str(tmp / "alone")],
                capture_output=True,
                text=True,
            )
            if r.returncode:
                raise SystemExit(r.stderr)
            runs.append(
                (json.loads((tmp / "w.json").read_text()), json.loads((tmp / "a.json").read_text()))
            )
    n = a.steps // a.substeps
    print(
        f"`python benchmarks/coupling_profile.py --ppw {a.ppw} --steps {a.steps}"
        + (" --pin" if a.pin else "")
        + (f" --substeps {a.substeps}" if a.substeps > 1 else "")
        + (" --io-core worker" if a.pin and a.io_core == "worker" else "")
        + (f" --repeat {a.repeat}" if a.repeat > 1 else "")
        + "`\n"
    )
    print("| piece | run | calls | median per call (us) | per coupling step (us) |")
    print("|---|---|---:|---:|---:|")
    best = {}
    for label, _, _ in PIECES:
        for i, (run, per) in enumerate((("coupled", n), ("fluid-only", a.steps))):
            got = [pair[i][label] for pair in runs if label in pair[i]]
            if not got:
                continue
            calls, total, med = min(got, key=lambda g: g[2])
            best[run, label] = med
            print(
                f"| {label.strip()} | {run} | {calls} | {med * 1e6:,.1f} | "
                f"{total / per * 1e6 * (a.substeps if run == 'fluid-only' else 1):,.1f}"
                " |"
            )
    # the worker's work besides the fluid, per exchange, in each coupled run
    parts = ("cycle: FORCES to FORCES", "fluid-only part (first_half)", "FSI part (second_half)")
    extra = [c[parts[0]][2] - a.substeps * (c[parts[1]][2] + c[parts[2]][2]) for c, _ in runs]
    whole = best.get(("fluid-only", "whole fluid step (fluid-only run)"))
    cycle = best.get(("coupled", parts[0]))
    print(
        f"\nthe worker's work besides the fluid per exchange (median cycle - "
        f"{a.substeps} x the medians of its fluid parts): "
        + ", ".join(f"{e * 1e6:,.0f}" for e in extra)
        + " us"
    )
    if whole and cycle:
        print(
            f"median cycle / (substeps x median whole fluid step of the fluid-only run): "
            f"{cycle / (a.substeps * whole):.3f}"
        )
    for c, _ in runs:  # where the worker's CPU time goes, per exchange
        th = c.get("threads")
        if th:
            print(
                f"worker CPU per exchange (us): main thread {th['main'] * 1e6:,.0f}, "
                f"ZeroMQ I/O thread {th['zmq I/O'] * 1e6:,.0f}, other threads "
                f"{th['other'] * 1e6:,.0f}; wall time per exchange {th['wall'] * 1e6:,.0f}"
            )


if __name__ == "__main__":
    main()
