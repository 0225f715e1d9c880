"""How large the transport velocity's shift v~ - v is in Table 1's case 2 (docs/sph.md,
"Transport velocity"): the fixed cell in the channel, driven through the worker directly
(no server), with the fluid map of a validation variant.

    python benchmarks/transport_shift.py [--ppw 50] [--steps 3000] [--variant sph-dwc-tv]
    python benchmarks/transport_shift.py --cost [--ppw 50]

Prints, every 1000 steps, the largest and mean |v~ - v| and |v|, and at the end the
percentiles of |v~ - v| and its mean beside the walls, beside the cell and in the bulk.
``--cost``: the wall time per step with the variant's p_transport and with none, same
particles, blocks of 200 steps taken in turn (after 100 warm-up steps), median of 5 each.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from validate_table1 import VARIANTS  # noqa: E402

from mbs_server import table1  # noqa: E402
from sph_client.validation import step_message, surface_messages  # noqa: E402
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
    dt = w.setup(surface_messages(fluid, X, V, seg, closed=True))["dt"]
    return w, dt, X, V


def cost(ppw: int, variant: str) -> int:
    fluid = VARIANTS[variant]["fluid"]
    runs = {}
    for label, pt in (("p_transport 0", 0.0), (f"p_transport {fluid['p_transport']:g}",
                                                fluid["p_transport"])):
        d = table1.case_variant(2, ppw, dict(fluid, p_transport=pt), 2e-3)
        runs[label] = [*_worker(d["fluid"]), 0, []]
    for r in runs.values():
        w, dt, X, V, _, _ = r
        for k in range(1, 101):
            w.prepare_step()
            w.step(step_message(k, k * dt, dt, X, V))
        r[4] = 100
    for _ in range(5):
        for r in runs.values():
            w, dt, X, V, k0, times = r
            t0 = time.perf_counter()
            for k in range(k0 + 1, k0 + 201):
                w.prepare_step()
                w.step(step_message(k, k * dt, dt, X, V))
            times.append((time.perf_counter() - t0) / 200)
            r[4] = k0 + 200
    base = None
    print(f"{variant}, case 2, {ppw} per width: wall time per step (median of 5 blocks)")
    for label, r in runs.items():
        m = float(np.median(r[5]))
        base = base or m
        print(f"  {label}: {1e3 * m:.2f} ms ({m / base:.2f} x)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppw", type=int, default=50)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--variant", default="sph-dwc-tv")
    ap.add_argument("--cost", action="store_true", help="time steps with and without it")
    a = ap.parse_args(argv)
    if a.cost:
        return cost(a.ppw, a.variant)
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
            print(f"step {k}: |v~ - v| max {dv.max():.3g} mean {dv.mean():.3g} m/s; "
                  f"|v| max {vv.max():.3g} mean {vv.mean():.3g} m/s", flush=True)
    dv = np.hypot(*it.dvs)
    p = np.percentile(dv, [50, 90, 99, 99.9])
    print("|v~ - v| percentiles 50/90/99/99.9: " + " / ".join(f"{q:.3g}" for q in p) + " m/s")
    dx = d["fluid"]["dx"]
    y = it.x[1]
    r = np.hypot(it.x[0] - cx, it.x[1] - cy)
    for name, m in (("within 1.5 dx of a wall", (y < 1.5 * dx) | (y > b - 1.5 * dx)),
                    ("within 1.5 dx of the cell", r < R + 1.5 * dx),
                    ("bulk (3 dx from walls and cell)", (y > 3 * dx) & (y < b - 3 * dx)
                     & (r > R + 3 * dx))):
        print(f"{name}: mean {dv[m].mean():.3g}, 99th percentile "
              f"{np.percentile(dv[m], 99):.3g} m/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
