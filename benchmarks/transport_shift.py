"""How large the transport velocity's shift v~ - v is in Table 1's case 2 (docs/sph.md,
"Transport velocity"): the fixed cell in the channel, driven through the worker directly
(no server), with the fluid map of a validation variant.

    python benchmarks/transport_shift.py [--ppw 50] [--steps 3000] [--variant sph-dwc-tv]

Prints, every 1000 steps, the largest and mean |v~ - v| and |v|, and at the end the
percentiles of |v~ - v| and its mean beside the walls, beside the cell and in the bulk.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from validate_table1 import VARIANTS  # noqa: E402

from mbs_server import table1  # noqa: E402
from sph_client.validation import step_message, surface_messages  # noqa: E402
from sph_client.worker import SPHWorker  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppw", type=int, default=50)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--variant", default="sph-dwc-tv")
    a = ap.parse_args(argv)
    d = table1.case_variant(2, a.ppw, VARIANTS[a.variant]["fluid"], 2e-3)
    b, R = table1.B, 4.0e-6
    cx, cy = d["bodies"][0]["position"]
    n = 64
    ang = 2 * np.pi * np.arange(n) / n
    X = np.stack([cx + R * np.cos(ang), cy + R * np.sin(ang)], 1)
    V = np.zeros_like(X)
    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
    w = SPHWorker(None)
    dt = w.setup(surface_messages(d["fluid"], X, V, seg, closed=True))["dt"]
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
