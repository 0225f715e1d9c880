"""Cost of one multibody step of a rigid cell with a linearised fluid load, in-process.

    python benchmarks/mbs_step.py [--steps 2000] [--repeat 5] [--ab OTHER_TREE --rounds 5]

For each case below the server's part of a coupling step is timed: the generalized-alpha step
(``GeneralizedAlpha.step``) and the surface node positions and velocities that go into STEP.
The fluid load is that of a FORCES message of the force-field model: random nodal forces and 4
isotropic dfdv blocks per segment (what
``sph_client.boundaries.surfaces.Surfaces.linearization`` sends), so the iteration matrix
and the Newton iterations are those of a coupled run. A new FluidLoad is set every step, as the
driver does. Median over ``repeat`` batches of ``steps`` steps, after 100 warm-up steps.
A third case is the rigid pendulum of tests/test_mbs_model.py (a bar pinned at one end,
released horizontally, no fluid), the system the issue compares with Exudyn.

``--ab OTHER_TREE`` is a same-run A/B: each round runs this script once on OTHER_TREE (a
checkout of an older commit, e.g. ``git archive <commit> | tar -x -C /tmp/before``) and once
on this tree, in turn, each in a fresh process; the table gives the median over the rounds
of each tree's median, and the ratio. Nothing fails on a slow machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

if "--root" in sys.argv:  # the tree to time (--ab runs this script with it)
    sys.path.insert(0, sys.argv[sys.argv.index("--root") + 1])

from mbs_server.bodies import Marker, RigidBody2D  # noqa: E402
from mbs_server.case import load_case  # noqa: E402
from mbs_server.case_build import build_system  # noqa: E402
from mbs_server.constraints import PointConstraint  # noqa: E402
from mbs_server.integrator import GeneralizedAlpha  # noqa: E402
from mbs_server.surfaces import FluidLoad  # noqa: E402
from mbs_server.system import System  # noqa: E402

CASES = {
    "fixed cell (demo_cell_channel: x, y, theta locked)": "cases/demo_cell_channel.yaml",
    "free cell (paper_case3_free_cell)": "cases/paper_case3_free_cell.yaml",
    "rigid pendulum (pin to ground, gravity, no fluid)": "pendulum",
}


def time_pendulum(steps: int, repeat: int) -> tuple[float, float, int]:
    """The pendulum of tests/test_mbs_model.py: a 1 m bar pinned at its end, released
    horizontally, h = 1 ms, rho_inf 0.9, index 3."""
    s = System(gravity=(0.0, -9.81))
    th = np.pi / 2
    c = 0.5 * np.array([np.sin(th), -np.cos(th)])
    b = s.add(RigidBody2D("bar", 1.0, 1.0 / 12, q0=(c[0], c[1], th)))
    s.add(PointConstraint(Marker(b, (0.0, 0.5)), Marker(None, (0.0, 0.0)), name="pin"))
    s.assemble()
    it = GeneralizedAlpha(s, rho_inf=0.9)
    it.initialize()
    for _ in range(100):
        it.step(1e-3)
    times, i0 = [], it.newton_iterations
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            it.step(1e-3)
        times.append((time.perf_counter() - t0) / steps)
    iters = (it.newton_iterations - i0) / (steps * repeat)
    return float(np.median(times)) * 1e6, iters, s.n_q + s.n_c


def time_case(path: str, steps: int, repeat: int) -> tuple[float, float, int]:
    if path == "pendulum":
        return time_pendulum(steps, repeat)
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
    ap.add_argument("--ab", default=None, help="an older tree to compare with, same run")
    ap.add_argument("--rounds", type=int, default=5, help="--ab: rounds per tree")
    ap.add_argument("--root", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.ab:
        return ab(a)
    rows = {name: time_case(path, a.steps, a.repeat) for name, path in CASES.items()}
    if a.json:
        print(json.dumps(rows))
        return
    print(f"`python benchmarks/mbs_step.py --steps {a.steps} --repeat {a.repeat}`\n")
    print("| case | unknowns | Newton solves per step | us per step (median) |")
    print("|---|---|---|---|")
    for name, (us, iters, nu) in rows.items():
        print(f"| {name} | {nu} | {iters:.2f} | {us:.0f} |")


def ab(a) -> None:
    """Rounds of (other tree, this tree), each a fresh process of this script."""
    trees = {"before": str(Path(a.ab).resolve()), "after": str(ROOT)}
    out = {k: [] for k in trees}
    load0 = os.getloadavg()[0]
    for _ in range(a.rounds):
        for k, root in trees.items():
            cmd = [sys.executable, __file__, "--root", root, "--json"]
            cmd += ["--steps", str(a.steps), "--repeat", str(a.repeat)]
            env = dict(os.environ, PYTHONPATH=root)
            r = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            out[k].append(json.loads(r.stdout.strip().splitlines()[-1]))
    load1 = os.getloadavg()[0]
    print(
        f"`python benchmarks/mbs_step.py --steps {a.steps} --repeat {a.repeat} --ab "
        f"{a.ab} --rounds {a.rounds}`\n\nload average (1 min) {load0:.1f} before, "
        f"{load1:.1f} after\n"
    )
    print("| case | before (us) | after (us) | after / before | Newton solves (before, after) |")
    print("|---|---|---|---|---|")
    for name in CASES:
        b = [r[name][0] for r in out["before"]]
        f = [r[name][0] for r in out["after"]]
        ib, ia = out["before"][0][name][1], out["after"][0][name][1]
        mb, mf = float(np.median(b)), float(np.median(f))
        print(f"| {name} | {mb:.0f} | {mf:.0f} | {mf / mb:.2f} | {ib:.2f}, {ia:.2f} |")


if __name__ == "__main__":
    main()
