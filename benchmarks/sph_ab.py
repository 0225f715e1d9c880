"""Same-run A/B timing of the SPH step in two or more checkouts (before and after a change).

    .venv/bin/python benchmarks/sph_ab.py --a /tmp/before [--b .[,/tmp/other]] [--rounds 15]
                                          [--nres 100] [--threads 1,2]
                                          [--schemes accurate,plain]

All checkouts run in this one process: each checkout's ``sph_client`` is copied to a scratch
folder under its own package name (``sph_client_a``, ``sph_client_b1``, ...; its imports
inside the package are relative), so that the models share the process, the machine's load
and numba. For each scheme a model per checkout is built on the channel of
:mod:`benchmarks.sph_channel` (250 um x 50 um, periodic in x, ``nres`` particles per width,
h = 1.5 dx), warmed up (the first step compiles), and then, round after round, one block of
steps of each model is timed in turn, for each thread count (the order of the models
reversed every other round). Schemes: ``accurate`` (the default: dummy-particle walls, the
transport velocity) and ``plain`` (the plain fluid: scheme ``paper``, force-field walls, no
transport velocity). The tables give per case fluid particle-steps per second (median over
the rounds), B / A of the medians, and the median and spread of the per-round ratios B / A of
neighbouring blocks (min-max and the middle half): once by the wall clock, once by the CPU
time of the process per thread (what the step costs, nearly free of the time other
processes take from the cores; with 2 threads it includes the threads' spin at the
barriers). ``uptime``'s load is printed before and after. Other packages (``protocol``,
``fsi_common``) come from this checkout.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba

ROOT = Path(__file__).resolve().parents[1]


def channel_map(nres: int, scheme: str, threads: int) -> dict:
    b, length = 50e-6, 250e-6
    fm = {
        "model": "sph",
        "scheme": "paper" if scheme == "plain" else scheme,
        "dx": b / nres,
        "rho0": 1000.0,
        "mu": 1e-3,
        "c0": 3.0,
        "h_over_dx": 1.5,
        "gravity": [400.0, 0.0],
        "threads": threads,
        "domain": {"lo": [0.0, 0.0], "hi": [length, b], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [length, 0.0]]},
            {"name": "top", "points": [[0.0, b], [length, b]]},
        ],
    }
    if nres == 100:
        fm["dt"] = 5e-8
    return fm


def load(tree: str, name: str, scratch: Path):
    """The ``sph_client`` of checkout ``tree`` as package ``name`` (config, model)."""
    shutil.copytree(
        Path(tree) / "sph_client", scratch / name, ignore=shutil.ignore_patterns("__pycache__")
    )
    return (importlib.import_module(f"{name}.config"), importlib.import_module(f"{name}.model"))


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "?"


def quartiles(q: list[float]) -> tuple[float, float]:
    s = sorted(q)
    return s[len(s) // 4], s[(3 * len(s)) // 4]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--a", required=True, help="checkout A (before)")
    ap.add_argument("--b", default=str(ROOT), help="checkout B (after); several: comma-separated")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--nres", type=int, default=100)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--schemes", default="accurate,plain")
    ap.add_argument("--warm", type=int, default=10)
    ap.add_argument("--block", type=int, default=20)
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    schemes = args.schemes.split(",")
    trees = [args.a] + args.b.split(",")
    names = ["A"] + [f"B{k + 1}" if len(trees) > 2 else "B" for k in range(len(trees) - 1)]
    sys.path.insert(0, str(ROOT))
    scratch = Path(tempfile.mkdtemp(prefix="sph_ab_"))
    sys.path.insert(0, str(scratch))
    pkgs = [load(t, f"sph_client_{n.lower()}", scratch) for n, t in zip(names, trees, strict=True)]
    for n, t in zip(names, trees, strict=True):
        print(f"{n}: {t}")
    print(
        f"numba {numba.__version__}, layer {numba.config.THREADING_LAYER}, "
        f"NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}"
    )
    print("load before:", uptime(), flush=True)
    res, cpu = {}, {}
    for s in schemes:
        fm = channel_map(args.nres, s, max(threads))
        its = []
        for cfg_mod, model_mod in pkgs:
            it = model_mod.FluidModel(cfg_mod.parse(fm)).integrator
            for _ in range(args.warm + 1):
                it.step()
            its.append(it)
        n = its[0].n
        assert all(it.n == n for it in its)
        for t in threads:
            res[s, t] = [[] for _ in trees]
            cpu[s, t] = [[] for _ in trees]
        for r in range(args.rounds):
            for t in threads:
                numba.set_num_threads(t)
                order = list(range(len(trees)))
                if r % 2:
                    order.reverse()
                for k in order:
                    t1 = time.perf_counter()
                    c1 = time.process_time()
                    for _ in range(args.block):
                        its[k].step()
                    res[s, t][k].append(n * args.block / (time.perf_counter() - t1))
                    cpu[s, t][k].append(n * args.block * t / (time.process_time() - c1))
            print(
                f"round {r}: {s} "
                + "  ".join(
                    f"{t} thr "
                    + " ".join(
                        f"{names[k]}/A {res[s, t][k][-1] / res[s, t][0][-1]:.3f}"
                        for k in range(1, len(trees))
                    )
                    for t in threads
                ),
                flush=True,
            )
        print(f"{s}: {n} particles")
    print("load after:", uptime())
    for title, data in (("wall clock", res), ("CPU time of the process, per thread", cpu)):
        print()
        print(f"particle-steps/s by {title}:")
        print()
        print(
            "| scheme | threads | tree | particle-steps/s (median) | / A (medians) | "
            "/ A per round: median | min-max | middle half |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for (s, t), r in data.items():
            ma = statistics.median(r[0])
            print(f"| {s} | {t} | A | {ma:.3e} | | | | |")
            for k in range(1, len(trees)):
                mb = statistics.median(r[k])
                q = [b / a for a, b in zip(r[0], r[k], strict=True)]
                q1, q3 = quartiles(q)
                print(
                    f"| {s} | {t} | {names[k]} | {mb:.3e} | {mb / ma:.3f} | "
                    f"{statistics.median(q):.3f} | {min(q):.3f}-{max(q):.3f} | "
                    f"{q1:.3f}-{q3:.3f} |"
                )
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
