"""How large the transport velocity's shift v~ - v is in Table 1's case 2 (docs/sph.md,
"Transport velocity"): the fixed cell in the channel, driven through the worker directly
(no server), with the fluid map of a validation variant.

    python benchmarks/transport_shift.py [--ppw 50] [--steps 3000] [--variant sph-dwc-tv]
    python benchmarks/transport_shift.py --cost [--ppw 50] [--blocks 5] [--against DIR]

Prints, every 1000 steps, the largest and mean |v~ - v| and |v|, and at the end the
percentiles of |v~ - v| and its mean beside the walls, beside the cell and in the bulk.
``--cost``: the wall time per step with the variant's p_transport and with none, same
particles, each in a process of its own (after 100 warm-up steps), blocks of 200 steps
taken in turn (the order rotated each round), median of ``--blocks`` each. ``--against DIR``
adds the same two runs with the code of another checkout (``git worktree add /tmp/old
<commit>``), interleaved with these: old and new timed in one run. Threads: numba's
default; ``NUMBA_NUM_THREADS=1`` for one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from validate_table1 import VARIANTS  # noqa: E402

from fsi_common.messages import setup_message, step_message  # noqa: E402
from mbs_server import table1  # noqa: E402
from sph_client.worker import SPHWorker  # noqa: E402


def _worker(fluid: dict):
    """A worker on case 2's fluid map with the fixed cell; returns it, dt, X, V."""
    R = 4.0e-6
    cx, cy = 75.0e-6, 12.5e-6
    n = 64
    ang = 2 * np.pi * np.arange(n) / n
    X = np.stack([cx + R * np.cos(ang), cy + R * np.sin(ang)], 1)
    V = np.zeros_like(X)
    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
    w = SPHWorker(None)
    dt = w.setup(setup_message(fluid, X, V, seg, closed=True))["dt"]
    return w, dt, X, V


# one configuration in a child process of its own (the code of the checkout ROOT): it warms
# up, then times a block of steps for every line on stdin and prints the seconds per step
CHILD = r"""
import sys, time
root, variant = sys.argv[1:3]
ppw, pt, block = int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
sys.path.insert(0, root)
sys.path.insert(0, root + "/benchmarks")
import numpy as np
from validate_table1 import VARIANTS
from mbs_server import table1
from fsi_common.messages import setup_message, step_message
from sph_client.worker import SPHWorker
fluid = dict(VARIANTS[variant]["fluid"], p_transport=pt)
d = table1.case_variant(2, ppw, fluid, 2e-3)
n = 64
ang = 2 * np.pi * np.arange(n) / n
X = np.stack([75.0e-6 + 4.0e-6 * np.cos(ang), 12.5e-6 + 4.0e-6 * np.sin(ang)], 1)
V = np.zeros_like(X)
seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
w = SPHWorker(None)
dt = w.setup(setup_message(d["fluid"], X, V, seg, closed=True))["dt"]
k = 0
def steps(nb):
    global k
    for _ in range(nb):
        k += 1
        w.prepare_step()
        w.step(step_message(k, k * dt, dt, X, V))
steps(100)
print("ready", w.model.integrator.n, flush=True)
for line in sys.stdin:
    if line.strip() != "go":
        break
    t0, c0 = time.perf_counter(), time.process_time()
    steps(block)
    print((time.perf_counter() - t0) / block, (time.process_time() - c0) / block, flush=True)
"""


def cost(
    ppw: int, variant: str, blocks: int = 5, against: str | None = None, block: int = 200
) -> int:
    pt = VARIANTS[variant]["fluid"]["p_transport"]
    trees = [("this checkout", str(ROOT))]
    if against:
        trees.insert(0, (f"{against}", str(Path(against).resolve())))
    runs = {}
    for name, root in trees:
        for p in (0.0, pt):
            runs[(name, p)] = subprocess.Popen(
                [sys.executable, "-c", CHILD, root, variant, str(ppw), repr(p), str(block)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                cwd=root,
            )
    n = {}
    for key, proc in runs.items():
        word, count = proc.stdout.readline().split()
        assert word == "ready", word
        n[key] = int(count)
    times = {key: [] for key in runs}
    cpu = {key: [] for key in runs}
    keys = list(runs)
    for b in range(blocks):
        for key in keys[b % len(keys) :] + keys[: b % len(keys)]:
            runs[key].stdin.write("go\n")
            runs[key].stdin.flush()
            wall, proc_s = map(float, runs[key].stdout.readline().split())
            times[key].append(wall)
            cpu[key].append(proc_s)
    for proc in runs.values():
        proc.stdin.close()
        proc.wait()
    print(
        f"{variant}, case 2, {ppw} per width: time per step, median of {blocks} blocks of "
        f"{block} steps (interleaved); wall time, and the process's CPU time (less "
        "sensitive to other processes on a shared machine)"
    )
    for what, tt in (("wall", times), ("CPU", cpu)):
        for name, _ in trees:
            base = float(np.median(tt[(name, 0.0)]))
            for p in (0.0, pt):
                t = tt[(name, p)]
                m = float(np.median(t))
                print(
                    f"  {what}: {name}, p_transport {p:g}: {1e3 * m:.3f} ms, "
                    f"{1e9 * m / n[(name, p)]:.0f} ns per particle-step ({m / base:.3f} x; "
                    f"blocks {min(t) * 1e3:.3f}-{max(t) * 1e3:.3f} ms)"
                )
            # the ratio block by block (neighbouring blocks share the machine's load)
            r = np.array(tt[(name, pt)]) / np.array(tt[(name, 0.0)])
            print(
                f"  {what}: {name}: p_transport {pt:g} / 0 per round: median "
                f"{np.median(r):.3f} (range {r.min():.3f}-{r.max():.3f}); of the fastest "
                f"blocks {min(tt[(name, pt)]) / min(tt[(name, 0.0)]):.3f}"
            )
        if against:
            for p in (0.0, pt):
                r = np.array(tt[(trees[1][0], p)]) / np.array(tt[(trees[0][0], p)])
                print(
                    f"  {what}: p_transport {p:g}: this checkout / {against} per round: "
                    f"median {np.median(r):.3f} (range {r.min():.3f}-{r.max():.3f})"
                )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppw", type=int, default=50)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--variant", default="sph-dwc-tv")
    ap.add_argument("--cost", action="store_true", help="time steps with and without it")
    ap.add_argument("--blocks", type=int, default=5, help="--cost: timed blocks per run")
    ap.add_argument(
        "--against", default=None, help="--cost: also time the checkout in this folder, interleaved"
    )
    a = ap.parse_args(argv)
    if a.cost:
        return cost(a.ppw, a.variant, a.blocks, a.against)
    d = table1.case_variant(2, a.ppw, VARIANTS[a.variant]["fluid"], 2e-3)
    b, R = table1.B, 4.0e-6
    cx, cy = d["bodies"][0]["position"]
    w, dt, X, V = _worker(d["fluid"])
    it = w.model.integrator
    print(f"{a.variant}, case 2, {a.ppw} per width, dt {dt:.3g} s")
    for k in range(1, a.steps + 1):
        w.prepare_step()
        w.step(step_message(k, k * dt, dt, X, V))
        if k % 1000 == 0 or k == a.steps:
            dv, vv = np.hypot(*it.dvs), np.hypot(*it.v)
            print(
                f"step {k}: |v~ - v| max {dv.max():.3g} mean {dv.mean():.3g} m/s; "
                f"|v| max {vv.max():.3g} mean {vv.mean():.3g} m/s",
                flush=True,
            )
    dv = np.hypot(*it.dvs)
    p = np.percentile(dv, [50, 90, 99, 99.9])
    print("|v~ - v| percentiles 50/90/99/99.9: " + " / ".join(f"{q:.3g}" for q in p) + " m/s")
    dx = d["fluid"]["dx"]
    y = it.x[1]
    r = np.hypot(it.x[0] - cx, it.x[1] - cy)
    for name, m in (
        ("within 1.5 dx of a wall", (y < 1.5 * dx) | (y > b - 1.5 * dx)),
        ("within 1.5 dx of the cell", r < R + 1.5 * dx),
        ("bulk (3 dx from walls and cell)", (y > 3 * dx) & (y < b - 3 * dx) & (r > R + 3 * dx)),
    ):
        print(
            f"{name}: mean {dv[m].mean():.3g}, 99th percentile {np.percentile(dv[m], 99):.3g} m/s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
