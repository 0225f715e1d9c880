"""Lattice Boltzmann throughput (docs/lbm.md, "Performance").

    .venv/bin/python benchmarks/lbm_mlups.py [--nx 2000 --ny 400] [--steps 200]

On a 2000 x 400 periodic channel (walls at y = 0 and y = b, body force), double precision:

* ``lattice``: the worker's LB step (fused stream + BGK/Guo collision kernel, then the
  partially saturated cells of a disc of radius ny / 10, 256 nodes, turning) at 1 and 2
  numba threads;
* ``worker``: the whole LB step of the worker with that disc turning: solid fraction from the
  polygon (exact overlap), solid velocities, PSC cells, force lumping onto the nodes;
* a plain vectorised numpy D2Q9 (np.roll streaming, same BGK + Guo collision) for scale;
* the memory-bandwidth roofline measured in the same run: a compiled copy and triad over
  arrays larger than the caches, 1 and 2 threads; D2Q9 moves 144 bytes per cell update
  (9 populations read and written, 8 bytes each), so roofline MLUPS = bandwidth / 144 B.

MLUPS = million lattice-cell updates per second (all cells, fluid and solid).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numba  # noqa: E402
from numba import njit, prange  # noqa: E402

from fsi_common.messages import circle, setup_message, step_message  # noqa: E402
from fsi_common.numba_setup import THREADING_LAYER, set_threads  # noqa: E402
from lbm_worker import config  # noqa: E402
from lbm_worker.worker import LBMWorker  # noqa: E402


def fluid_map(nx, ny, threads):
    dx = 50e-6 / ny
    return {
        "model": "lbm",
        "dx": dx,
        "tau": 0.8,
        "gravity": [960.0 * 100 / ny, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [nx * dx, ny * dx], "periodic": [True, False]},
        "threads": threads,
    }


def best_of(fn, steps, repeats=3):
    fn(5)  # warm-up (compiles on first use)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return best


def bench_worker(nx, ny, threads, steps):
    fm = fluid_map(nx, ny, threads)
    dx = fm["dx"]
    c = (0.3 * nx * dx, 0.5 * ny * dx)
    r = 0.1 * ny * dx
    w = LBMWorker(None)
    fm["even_substeps"] = False
    x, v = circle(c, r, 0.0, 0.0, nodes=256)
    dt = w.setup(setup_message(fm, x, v))["dt"]
    om = 0.01 / (r / dx) / dt  # the rim moves 0.01 lattice units per step
    k = [0]

    def worker_steps(n):
        for _ in range(n):
            k[0] += 1
            xk, vk = circle(c, r, om, k[0] * dt, nodes=256)
            w.step(step_message(k[0], k[0] * dt, dt, xk, vk))

    def lattice_steps(n):
        for _ in range(n):
            w.lat.step()

    t_w = best_of(worker_steps, steps)
    t_l = best_of(lattice_steps, steps)
    return nx * ny * steps / t_l / 1e6, nx * ny * steps / t_w / 1e6, len(w.lat.cj)


def numpy_d2q9(nx, ny, steps):
    cx = np.array([0, 1, 0, -1, 0, 1, -1, -1, 1])
    cy = np.array([0, 0, 1, 0, -1, 1, 1, -1, -1])
    opp = np.array([0, 3, 4, 1, 2, 7, 8, 5, 6])
    w = np.array([4 / 9] + [1 / 9] * 4 + [1 / 36] * 4)
    omega, g = 1 / 0.8, 1e-6
    f = np.ones((9, ny, nx)) * w[:, None, None]

    def step(f):
        # pull streaming with half-way bounce-back at y = 0 and y = ny - 1
        fs = np.empty_like(f)
        for q in range(9):
            fs[q] = np.roll(np.roll(f[q], cy[q], axis=0), cx[q], axis=1)
            if cy[q] == 1:
                fs[q, 0] = f[opp[q], 0]
            elif cy[q] == -1:
                fs[q, -1] = f[opp[q], -1]
        rho = fs.sum(axis=0)
        ux = np.tensordot(cx, fs, 1) / rho + 0.5 * g
        uy = np.tensordot(cy, fs, 1) / rho
        usq = 1.5 * (ux * ux + uy * uy)
        for q in range(9):
            cu = cx[q] * ux + cy[q] * uy
            feq = w[q] * rho * (1 + 3 * cu + 4.5 * cu * cu - usq)
            s = (1 - 0.5 * omega) * w[q] * (3 * (cx[q] - ux) + 9 * cu * cx[q]) * rho * g
            fs[q] += omega * (feq - fs[q]) + s
        return fs

    f = step(f)
    t0 = time.perf_counter()
    for _ in range(steps):
        f = step(f)
    return nx * ny * steps / (time.perf_counter() - t0) / 1e6


@njit(parallel=True, cache=True)
def _copy(a, b):  # pragma: no cover - compiled
    for i in prange(a.shape[0]):
        b[i] = a[i]


@njit(parallel=True, cache=True)
def _triad(a, b, c, s):  # pragma: no cover - compiled
    for i in prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def bandwidth(threads, n=9 * 2000 * 400, reps=10):
    """Copy and triad bandwidth (GB/s, bytes read + written, no write-allocate)."""
    set_threads(threads)
    a, b, c = np.ones(n), np.ones(n), np.ones(n)
    _copy(a, b)
    _triad(a, b, c, 0.5)
    t_copy = t_triad = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        _copy(a, b)
        t_copy = min(t_copy, time.perf_counter() - t0)
        t0 = time.perf_counter()
        _triad(a, b, c, 0.5)
        t_triad = min(t_triad, time.perf_counter() - t0)
    return 16 * n / t_copy / 1e9, 24 * n / t_triad / 1e9


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=2000)
    ap.add_argument("--ny", type=int, default=400)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--numpy-steps", type=int, default=10)
    a = ap.parse_args()
    config.parse(fluid_map(a.nx, a.ny, 1))  # validate
    load0 = os.getloadavg()[0]
    rows = []
    for th in (1, 2):
        if th > numba.config.NUMBA_NUM_THREADS:
            continue
        bw_c, bw_t = bandwidth(th)
        ml_l, ml_w, n_solid = bench_worker(a.nx, a.ny, th, a.steps)
        rows.append((th, ml_l, ml_w, bw_c, bw_t))
    np_ml = numpy_d2q9(a.nx, a.ny, a.numpy_steps)
    load1 = os.getloadavg()[0]
    print(
        f"Command: `.venv/bin/python benchmarks/lbm_mlups.py {' '.join(sys.argv[1:])}`; "
        f"{a.nx} x {a.ny} cells, {n_solid} PSC cells; numba {numba.__version__}, threading "
        f"layer {THREADING_LAYER}; load average {load0:.2f} before, {load1:.2f} after "
        f"(2 cores)\n"
    )
    print("| implementation | threads | MLUPS (double) | % of copy roofline |")
    print("|---|---|---|---|")
    for th, ml_l, ml_w, bw_c, bw_t in rows:
        roof = bw_c * 1e9 / 144 / 1e6
        print(
            f"| lbm_worker lattice step (fused kernel + PSC cells) | {th} | {ml_l:.0f} | "
            f"{100 * ml_l / roof:.0f} |"
        )
        print(
            f"| lbm_worker full worker step (turning disc: geometry, PSC, lumping) | {th} | "
            f"{ml_w:.0f} | {100 * ml_w / roof:.0f} |"
        )
        print(
            f"| roofline: copy {bw_c:.1f} GB/s, triad {bw_t:.1f} GB/s, / 144 B | {th} | "
            f"{roof:.0f} (copy), {bw_t * 1e9 / 144 / 1e6:.0f} (triad) | 100 |"
        )
    print(f"| plain numpy D2Q9 (np.roll streaming) | 1 | {np_ml:.1f} | |")


if __name__ == "__main__":
    main()
