"""Same-run A/B timing of the SPH step in two checkouts (before and after a change).

    .venv/bin/python benchmarks/sph_ab.py --a /tmp/before [--b .[,/tmp/other]] [--repeats 5]
                                          [--nres 100] [--threads 1,2]
                                          [--schemes accurate,plain]

Each measurement is a fresh child process importing ``sph_client`` from one checkout
(``PYTHONPATH``), building the channel of :mod:`benchmarks.sph_channel` (250 um x 50 um,
periodic in x, ``nres`` particles per width, h = 1.5 dx), warming up (the first step loads or
compiles the kernels) and timing blocks of steps; it reports the median block's fluid
particle-steps per second. Schemes: ``accurate`` (the default: dummy-particle walls, the
transport velocity) and ``plain`` (the plain fluid: scheme ``paper``, force-field walls, no
transport velocity). The checkouts are taken in turn, A B then B A (A B1 B2, then B2 B1 A
with several), for every repeat, scheme and thread count, so that all see the same load; the
table gives per case the median over the repeats of each, B / A of the medians, and the
spread (min-max) of the per-repeat ratios B / A of neighbouring runs. ``uptime``'s load is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
from sph_client import config
from sph_client.model import FluidModel
fm = json.loads(sys.argv[1]); warm, block, blocks = map(int, sys.argv[2:5])
m = FluidModel(config.parse(fm)); it = m.integrator
for _ in range(warm + 1): it.step()
ts = []
for _ in range(blocks):
    t1 = time.perf_counter()
    for _ in range(block): it.step()
    ts.append((time.perf_counter() - t1) / block)
print(json.dumps({"n": it.n, "threads": m.threads, "step_s": sorted(ts)[len(ts) // 2]}))
"""


def channel_map(nres: int, scheme: str, threads: int) -> dict:
    b, length = 50e-6, 250e-6
    fm = {"model": "sph", "scheme": "paper" if scheme == "plain" else scheme, "dx": b / nres,
          "rho0": 1000.0, "mu": 1e-3, "c0": 3.0, "h_over_dx": 1.5, "gravity": [400.0, 0.0],
          "threads": threads,
          "domain": {"lo": [0.0, 0.0], "hi": [length, b], "periodic": [True, False]},
          "walls": [{"name": "bottom", "points": [[0.0, 0.0], [length, 0.0]]},
                    {"name": "top", "points": [[0.0, b], [length, b]]}]}
    if nres == 100:
        fm["dt"] = 5e-8
    return fm


def measure(tree: str, fm: dict, threads: int, warm: int, block: int, blocks: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()),
               NUMBA_NUM_THREADS=str(max(threads, 1)))
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(fm), str(warm), str(block),
                          str(blocks)], env=env, capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["threads"] == threads, r
    return r["n"] / r["step_s"]


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--a", required=True, help="checkout A (before)")
    ap.add_argument("--b", default=str(ROOT), help="checkout B (after); several: comma-separated")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--nres", type=int, default=100)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--schemes", default="accurate,plain")
    ap.add_argument("--warm", type=int, default=10)
    ap.add_argument("--block", type=int, default=20)
    ap.add_argument("--blocks", type=int, default=5)
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    schemes = args.schemes.split(",")
    trees = [args.a] + args.b.split(",")
    names = ["A"] + [f"B{k + 1}" if len(trees) > 2 else "B" for k in range(len(trees) - 1)]
    for n, t in zip(names, trees, strict=True):
        print(f"{n}: {t}")
    print("load before:", uptime(), flush=True)
    res = {(s, t): [[] for _ in trees] for s in schemes for t in threads}
    for rep in range(args.repeats):
        for s in schemes:
            for t in threads:
                fm = channel_map(args.nres, s, t)
                order = list(range(len(trees)))
                if rep % 2:
                    order.reverse()
                for k in order:
                    res[s, t][k].append(measure(trees[k], fm, t, args.warm, args.block,
                                                args.blocks))
                r = res[s, t]
                line = "  ".join(f"{n} {r[k][-1]:.4g}" for k, n in enumerate(names))
                ratios = "  ".join(f"{names[k]}/A {r[k][-1] / r[0][-1]:.4f}"
                                   for k in range(1, len(trees)))
                print(f"repeat {rep}: {s:8s} {t} thr  {line}  {ratios}", flush=True)
    print("load after:", uptime())
    print()
    print("| scheme | threads | tree | particle-steps/s (median) | / A (medians) | "
          "/ A per repeat (min-max) |")
    print("|---|---|---|---|---|---|")
    for (s, t), r in res.items():
        ma = statistics.median(r[0])
        print(f"| {s} | {t} | A | {ma:.3e} | | |")
        for k in range(1, len(trees)):
            mb = statistics.median(r[k])
            q = [b / a for a, b in zip(r[0], r[k], strict=True)]
            print(f"| {s} | {t} | {names[k]} | {mb:.3e} | {mb / ma:.3f} | "
                  f"{min(q):.3f}-{max(q):.3f} |")


if __name__ == "__main__":
    main()
