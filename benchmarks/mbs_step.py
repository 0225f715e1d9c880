"""Cost of one multibody step of a rigid cell with a linearised fluid load, in-process.

    python benchmarks/mbs_step.py [--steps 2000] [--repeat 5]

For each case below the server's part of a coupling step is timed: the generalized-alpha step
(``GeneralizedAlpha.step``) and the surface node positions and velocities that go into STEP.
The fluid load is that of a FORCES message of the force-field model: random nodal forces and 4
isotropic dfdv blocks per segment (what
``sph_client.boundaries.surfaces.Surfaces.linearization`` sends), so the iteration matrix
and the Newton iterations are those of a coupled run. A new FluidLoad is set every step, as the
driver does. Median over ``repeat`` batches of ``steps`` steps, after 100 warm-up steps.
Nothing fails on a slow machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbs_server.case import load_case  # noqa: E402
from mbs_server.case_build import build_system  # noqa: E402
from mbs_server.integrator import GeneralizedAlpha  # noqa: E402
from mbs_server.surfaces import FluidLoad  # noqa: E402

CASES = {
    "fixed cell (demo_cell_channel: x, y, theta locked)": "cases/demo_cell_channel.yaml",
    "free cell (paper_case3_free_cell)": "cases/paper_case3_free_cell.yaml",
}


def time_case(path: str, steps: int, repeat: int) -> tuple[float, float, int]:
    case = load_case(ROOT / path)
    s = build_system(case)
    sv = case["solver"]
    it = GeneralizedAlpha(
        s, rho_inf=sv["rho_inf"], rtol=sv["rtol"], ctol=sv["ctol"], formulation=sv["formulation"]
    )
    n = s.n_nodes
    rng = np.random.default_rng(0)
    f0 = rng.normal(size=(n, 2)) * 1e-6
    seg = s.surface_segments()
    a, b = seg[:, 0], seg[:, 1]
    rows = np.concatenate([a, a, b, b]).astype(np.int32)
    cols = np.concatenate([a, b, a, b]).astype(np.int32)
    scal = -np.abs(rng.normal(size=len(rows))) * 1e-3
    blocks = scal[:, None, None] * np.eye(2)[None]
    v_ref = s.surface_velocities(s.q0(), s.v0())
    s.fluid = FluidLoad(f0, v_ref=v_ref, blocks=(rows, cols, blocks))
    it.initialize(0.0)
    dt = 3e-8

    def run(k: int) -> None:
        for _ in range(k):
            s.fluid = FluidLoad(f0, v_ref=v_ref, blocks=(rows, cols, blocks))
            st = it.step(dt)
            s.surface_nodes(st.q)
            s.surface_velocities(st.q, st.v)

    run(100)
    times = []
    i0 = it.newton_iterations
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(steps)
        times.append((time.perf_counter() - t0) / steps)
    iters = (it.newton_iterations - i0) / (steps * repeat)
    return float(np.median(times)) * 1e6, iters, s.n_q + s.n_c


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    print(f"`python benchmarks/mbs_step.py --steps {a.steps} --repeat {a.repeat}`\n")
    print("| case | unknowns | Newton solves per step | us per step (median) |")
    print("|---|---|---|---|")
    for name, path in CASES.items():
        us, iters, nu = time_case(path, a.steps, a.repeat)
        print(f"| {name} | {nu} | {iters:.2f} | {us:.0f} |")


if __name__ == "__main__":
    main()
