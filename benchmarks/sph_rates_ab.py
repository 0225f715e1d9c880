"""Same-run A/B timing of the SPH rates pass alone (``fluid_rates``) in two or more checkouts.

    .venv/bin/python benchmarks/sph_rates_ab.py --a /tmp/before [--b .[,/tmp/other]]
                                                [--nres 25,200] [--reps 60] [--threads 1,2]

A narrower, less noisy companion of :mod:`benchmarks.sph_ab` (which times whole steps): each
checkout's ``sph_client`` is loaded in this process under its own package name (as there),
one fluid state is made per resolution (the channel of :mod:`benchmarks.sph_ab`, scheme
``accurate``, a few steps of checkout A), and then, repetition after repetition, the rates
pass of each checkout is timed in turn on that same state (the order reversed every other
repetition), in its four compiled forms: viscous term Morris or Monaghan, with (``tv``) or
without the transport velocity's sums. A block is as many calls as make about 50 ms. The
outputs of the checkouts are compared bit for bit first. Reported: the median time per
call of each checkout, and the median and spread of the per-repetition ratios B / A of
neighbouring blocks (the figure to read: neighbouring blocks share the machine's load),
by the CPU time of this thread with 1 thread (nearly free of the time other processes take
from the core) and by the wall clock with more.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sph_ab import ROOT, channel_map, load, quartiles, uptime  # noqa: E402

VARIANTS = [("morris", True, False), ("morris tv", True, True)]
VARIANTS += [("monaghan", False, False), ("monaghan tv", False, True)]


def state(cfg_mod, model_mod, nres: int) -> dict:
    """The arrays of a fluid state a few steps into the channel run (checkout A's model)."""
    it = model_mod.FluidModel(cfg_mod.parse(channel_map(nres, "accurate", 1))).integrator
    for _ in range(3):
        it.step()
    rng = np.random.default_rng(1)
    return {
        "x": it.x,
        "v": it.vp,
        "rho": it.rhop,
        "irho": it.irhop,
        "pr2": it.pr2,
        "m": it.m,
        "h": it.fluid.h,
        "cv": it._cv,
        "eta2": 1e-4 * it.fluid.h**2,
        "cells": it.cells.args(),
        "vt": it.vp + 1e-3 * float(np.abs(it.vp).max()) * rng.standard_normal(it.vp.shape),
        "n": it.n,
    }


def call(rates, s: dict, morris: bool, tv: bool, out) -> None:
    a, drho, gs = out
    args = (s["x"], s["v"], s["rho"], s["irho"], s["pr2"], s["m"], s["h"], s["cv"], s["eta2"])
    args += (morris, 400.0, 0.0, a, drho, *s["cells"])
    if tv:
        rates.fluid_rates(*args, s["vt"], gs)
    else:
        rates.fluid_rates(*args)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--a", required=True, help="checkout A (before)")
    ap.add_argument("--b", default=str(ROOT), help="checkout B (after); several: comma-separated")
    ap.add_argument("--nres", default="25,200", help="particles per channel width")
    ap.add_argument("--reps", type=int, default=60)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--block-s", type=float, default=0.05)
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    trees = [args.a] + args.b.split(",")
    names = ["A"] + [f"B{k + 1}" if len(trees) > 2 else "B" for k in range(len(trees) - 1)]
    sys.path.insert(0, str(ROOT))
    scratch = Path(tempfile.mkdtemp(prefix="sph_rates_ab_"))
    sys.path.insert(0, str(scratch))
    pkgs = [load(t, f"sph_client_{n.lower()}", scratch) for n, t in zip(names, trees, strict=True)]
    rates = [importlib.import_module(f"sph_client_{n.lower()}.rates") for n in names]
    for n, t in zip(names, trees, strict=True):
        print(f"{n}: {t}")
    print(
        f"numba {numba.__version__}, layer {numba.config.THREADING_LAYER}, "
        f"NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}"
    )
    print("load before:", uptime(), flush=True)
    rows = []
    for nres in (int(r) for r in args.nres.split(",")):
        s = state(*pkgs[0], nres)
        n = s["n"]
        outs = [(np.zeros((2, n)), np.zeros(n), np.zeros((2, n))) for _ in trees]
        calls = {}
        for vname, morris, tv in VARIANTS:
            numba.set_num_threads(1)
            for r, o in zip(rates, outs, strict=True):
                call(r, s, morris, tv, o)  # compiles
            same = all(
                all(
                    np.array_equal(p.view(np.uint64), q.view(np.uint64))
                    for p, q in zip(o, outs[0], strict=True)
                )
                for o in outs[1:]
            )
            t1 = time.perf_counter()
            call(rates[0], s, morris, tv, outs[0])
            calls[vname] = max(1, int(args.block_s / (time.perf_counter() - t1)))
            print(f"nres {nres} ({n} particles) {vname}: outputs bit-identical: {same}", flush=True)
        for t in threads:
            numba.set_num_threads(t)
            clock = time.thread_time if t == 1 else time.perf_counter
            for vname, morris, tv in VARIANTS:
                k_calls = calls[vname]
                tm = [[] for _ in trees]
                for rep in range(args.reps):
                    order = list(range(len(trees)))
                    if rep % 2:
                        order.reverse()
                    for k in order:
                        c1 = clock()
                        for _ in range(k_calls):
                            call(rates[k], s, morris, tv, outs[k])
                        tm[k].append((clock() - c1) / k_calls)
                rows.append((nres, n, t, vname, tm))
                q = [
                    statistics.median(a / b for a, b in zip(tm[0], tm[k], strict=True))
                    for k in range(1, len(trees))
                ]
                print(
                    f"nres {nres} {t} thr {vname}: A {statistics.median(tm[0]) * 1e3:.3f} ms, "
                    + " ".join(f"speed {names[k + 1]}/A {v:.4f}" for k, v in enumerate(q)),
                    flush=True,
                )
    print("load after:", uptime())
    print()
    print(
        "time per call: by the thread's CPU time with 1 thread, by the wall clock with more; "
        "ratio = time of A / time of B (> 1: B faster), i.e. the ratio of particle-steps/s"
    )
    print()
    print(
        "| particles | threads | rates pass | A: ms per call (median) | tree "
        "| ms per call (median) | speed / A per rep: median | min-max | middle half |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for _nres, n, t, vname, tm in rows:
        ma = statistics.median(tm[0]) * 1e3
        for k in range(1, len(trees)):
            mb = statistics.median(tm[k]) * 1e3
            q = [a / b for a, b in zip(tm[0], tm[k], strict=True)]
            q1, q3 = quartiles(q)
            print(
                f"| {n} | {t} | {vname} | {ma:.3f} | {names[k]} | {mb:.3f} | "
                f"{statistics.median(q):.3f} | {min(q):.3f}-{max(q):.3f} | {q1:.3f}-{q3:.3f} |"
            )


if __name__ == "__main__":
    main()
