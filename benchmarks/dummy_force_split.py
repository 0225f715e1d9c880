"""Where the force and torque on a dummy-particle cell come from (docs/sph.md).

    .venv/bin/python benchmarks/dummy_force_split.py [--ppw 25 50] [--variant sph-dwrc-tv]
                                                     [--h-over-dx 1.2 1.5 2.0]

Table 1's case 2 (fixed cell off the centre line), fluid only: the SPH worker runs in this
process with the cell's surface held at rest (as the server holds it), for the case's 2e-3 s.
Over the second half it averages the nodal forces (what the server gets) and splits the
dummies' reaction into its pressure and viscous pair terms. What the two do not carry is the
repulsion guard's share (its torque about the centre is zero). Each part is given as a
fraction of the converged reference (docs/physics.md, section 2). In the continuum, the pressure
exerts no torque on a circle.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fsi_common.messages import setup_message, step_message  # noqa: E402
from mbs_server import table1  # noqa: E402
from sph_client.worker import SPHWorker  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_table1 import VARIANTS  # noqa: E402


def split(ppw: int, variant: str, h_over_dx: float | None = None) -> dict:
    fluid = dict(VARIANTS[variant]["fluid"])
    if h_over_dx is not None:
        fluid["h_over_dx"] = h_over_dx
    d = table1.case_variant(2, ppw, fluid)
    fm = d["fluid"]
    b = d["bodies"][0]
    c = np.array(b["position"], float)
    R, n = float(b["surface"]["radius"]), int(b["surface"]["nodes"])
    a = 2 * np.pi * np.arange(n) / n
    X = np.stack([c[0] + R * np.cos(a), c[1] + R * np.sin(a)], axis=1)
    V = np.zeros_like(X)
    ring = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    w = SPHWorker(None)
    dt = w.setup(setup_message(fm, X, V, ring, closed=True))["dt"]
    steps = int(round(d["time"]["end"] / dt))
    sol = w.model.solids
    rows = []
    for k in range(1, steps + 1):
        w.prepare_step()
        out = w.step(step_message(k, k * dt, dt, X, V))
        if k > steps // 2 and k % 5 == 0:
            r = sol.positions() - c
            fp, fv = sol.fdp.T, sol.fd.T - sol.fdp.T
            f, rn = out["f"], X - c
            tq = lambda rr, F: np.sum(rr[:, 0] * F[:, 1] - rr[:, 1] * F[:, 0])  # noqa: E731
            rows.append(
                [
                    f[:, 0].sum(),
                    fp[:, 0].sum(),
                    fv[:, 0].sum(),
                    f[:, 1].sum(),
                    fp[:, 1].sum(),
                    fv[:, 1].sum(),
                    tq(rn, f),
                    tq(r, fp),
                    tq(r, fv),
                ]
            )
    m = np.mean(rows, axis=0)
    ref = table1.REFERENCE[2]
    return {
        q: (m[3 * k] / ref[k], m[3 * k + 1] / ref[k], m[3 * k + 2] / ref[k])
        for k, q in enumerate(table1.QUANTITIES)
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppw", type=int, nargs="+", default=[25, 50])
    # the variants with a dummy-particle cell (sph-dwrc-tv: the accurate scheme); the tables
    # in docs/sph.md were made with the since pruned sph-dw-pb
    ap.add_argument(
        "--variant",
        default="sph-dwrc-tv",
        choices=[
            v
            for v in VARIANTS
            if not VARIANTS[v].get("pruned")
            and (
                VARIANTS[v]["fluid"].get("solid_model") == "dummy"
                or VARIANTS[v]["fluid"].get("scheme") == "accurate"
            )
        ],
    )
    ap.add_argument(
        "--h-over-dx",
        type=float,
        nargs="+",
        default=[None],
        help="kernel h / dx (default: the fluid map's, 1.5)",
    )
    a = ap.parse_args(argv)
    print(
        f"Case 2, `{a.variant}`, fractions of the reference (total = pressure + viscous + guard):\n"
    )
    print("| per width | h / dx | quantity | total | pressure | viscous | guard |")
    print("|---|---|---|---|---|---|---|")
    for n in a.ppw:
        for hd in a.h_over_dx:
            for q, (tot, p, v) in split(n, a.variant, hd).items():
                print(
                    f"| {n} | {hd or 1.5:g} | {q} | {tot:.3f} | {p:.3f} | {v:.3f} | "
                    f"{tot - p - v:.3f} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
