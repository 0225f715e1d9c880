"""Cost of one implicit generalized-alpha step of the flexible bodies (issue 6).

- ANCF cantilever under gravity (clamped, L = 1 m, a soft 10 mm strip: E = 5 MPa,
  rho = 1100 kg/m^3, like the fibres of the paper's case 5), 8 ... 256 elements;
- the plane-stress disc of cases/paper_case4_deformable_cell.yaml (Q9 O-grid, 4 ... 12
  divisions), with a linearised nodal load on its 8 n surface nodes standing in for the
  fluid (f = f0 + D (v - v0), D = -c I), at the coarse case-4 coupling step.

Per configuration: mean wall time per step over ``--steps`` steps after one warm-up step,
Newton iterations per step, and the share of the time in the sparse LU solve (SuperLU,
scipy's default COLAMD ordering, as mbs_server.integrator uses it). ``--ordering`` also
times the same steps with SuperLU's MMD_AT_PLUS_A ordering (a what-if for the integrator).

    .venv/bin/python benchmarks/flexible_step.py [--steps 40] [--ordering]
"""

from __future__ import annotations

import argparse
import copy
import os
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mbs_server import integrator as integ_mod
from mbs_server.ancf import ANCFBeam2D
from mbs_server.case import load_case
from mbs_server.case_build import build_system
from mbs_server.integrator import GeneralizedAlpha
from mbs_server.surfaces import FluidLoad
from mbs_server.system import System

ROOT = Path(__file__).resolve().parents[1]
CASE4 = ROOT / "cases" / "paper_case4_deformable_cell.yaml"

_orig_solve = integ_mod._solve
_solve_time = [0.0]
_spec = ["COLAMD"]


def _timed_solve(system, blocks, rhs):
    t0 = time.perf_counter()
    if system.dense or _spec[0] == "COLAMD":
        out = _orig_solve(system, blocks, rhs)
    else:
        out = spla.spsolve(sp.bmat(blocks, format="csc"), rhs, permc_spec=_spec[0])
    _solve_time[0] += time.perf_counter() - t0
    return out


integ_mod._solve = _timed_solve


def beam_system(n: int) -> System:
    s = System(gravity=(0.0, -9.81))
    h = 0.01
    b = s.add(ANCFBeam2D("beam", (0.0, 0.0), (1.0, 0.0), n, 5e6, h * h, h**4 / 12, 1100.0))
    s.add(b.clamp("start"))
    s.assemble()
    return s


def disc_system(divisions: int) -> System:
    case = copy.deepcopy(load_case(CASE4))
    case["bodies"][0]["mesh"]["divisions"] = divisions
    s = build_system(case)
    x = s.surface_nodes(s.q0())
    nn = s.n_nodes
    f0 = 1e-5 * np.stack([(x[:, 1] - 6e-6) / 4e-6, np.zeros(nn)], axis=1)  # a shear-like load
    D = -1e-3 * sp.identity(2 * nn, format="csr")
    s.fluid = FluidLoad(f0, D, s.surface_velocities(s.q0(), s.v0()))
    return s


def time_steps(s: System, h: float, steps: int, rtol: float) -> tuple[float, float, float]:
    it = GeneralizedAlpha(s, rho_inf=0.9, rtol=rtol)
    it.initialize()
    it.step(h)  # warm-up (numba caches, sparse patterns)
    k0 = it.newton_iterations
    _solve_time[0] = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        it.step(h)
    wall = (time.perf_counter() - t0) / steps
    return wall, (it.newton_iterations - k0) / steps, _solve_time[0] / steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument(
        "--ordering", action="store_true", help="also time SuperLU with the MMD_AT_PLUS_A ordering"
    )
    a = ap.parse_args()
    print(f"load average: {os.getloadavg()}")
    specs = ["COLAMD"] + (["MMD_AT_PLUS_A"] if a.ordering else [])
    print(
        "\nANCF cantilever under gravity, h = 1e-3 s, rtol 1e-8 (above the roundoff floor "
        "of the finest mesh, docs/flexible.md)"
    )
    print(
        "| elements | coordinates | "
        + " | ".join(f"ms/step ({sp_}) | solve share" for sp_ in specs)
        + " | Newton it/step |"
    )
    print("|---|---|" + "---|---|" * len(specs) + "---|")
    for n in (8, 16, 32, 64, 128, 256):
        cells, its = [], 0.0
        for spec in specs:
            _spec[0] = spec
            wall, its, solve = time_steps(beam_system(n), 1e-3, a.steps, 1e-8)
            cells.append(f"{1e3 * wall:.2f} | {100 * solve / wall:.0f} %")
        print(f"| {n} | {4 * (n + 1)} | " + " | ".join(cells) + f" | {its:.1f} |")
    print("\nPlane-stress disc of case 4 (Q9), h = 6.8e-8 s (coarse case-4 step), rtol 1e-8")
    print(
        "| divisions | elements | coordinates | surface nodes | "
        + " | ".join(f"ms/step ({sp_}) | solve share" for sp_ in specs)
        + " | Newton it/step |"
    )
    print("|---|---|---|---|" + "---|---|" * len(specs) + "---|")
    for n in (4, 6, 8, 12):
        cells, its = [], 0.0
        for spec in specs:
            _spec[0] = spec
            s = disc_system(n)
            wall, its, solve = time_steps(s, 6.8e-8, a.steps, 1e-8)
            cells.append(f"{1e3 * wall:.2f} | {100 * solve / wall:.0f} %")
        b = s.bodies[0]
        print(f"| {n} | {b.ne} | {b.ndof} | {s.n_nodes} | " + " | ".join(cells) + f" | {its:.1f} |")


if __name__ == "__main__":
    main()
