"""Torque on a cylinder turning inside a fixed one (Taylor-Couette), SPH through the worker:
the table of docs/sph.md ("The traction the Morris term does not pass on").

    .venv/bin/python benchmarks/taylor_couette.py
    .venv/bin/python benchmarks/taylor_couette.py --midpoint

``--midpoint``: dummy-particle cylinder with the traction correction, the viscous reactions
at the dummies against at the pair midpoints (``midpoint_torque``; docs/sph.md, "Where the
viscous reaction acts").
R1 = 4 um turning at 62800 rad/s, R2 = 12 um (a force-field wall); torque over the exact
4 pi mu omega R1^2 R2^2 / (R2^2 - R1^2), averaged over 1-4e-4 s.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.errors import SolverFailure  # noqa: E402
from sph_client.validation import run_taylor_couette  # noqa: E402


def midpoint() -> int:
    print("| R1 / dx | at the dummies | at the pair midpoints |")
    print("|---|---|---|")
    for dx in (1e-6, 5e-7):
        r = [run_taylor_couette("dummy", dx, midpoint_torque=mt) for mt in (False, True)]
        print(f"| {4e-6 / dx:.0f} | {r[0]:.3f} | {r[1]:.3f} |", flush=True)
    return 0


def main() -> int:
    if "--midpoint" in sys.argv[1:]:
        return midpoint()
    print("| inner cylinder | R1 / dx | without correction | with correction |")
    print("|---|---|---|---|")
    for model, label in (
        ("force_field", "force fields (the paper's)"),
        ("dummy", "dummy particles"),
    ):
        for dx in (1e-6, 5e-7):
            cells = []
            for tc in (False, True):
                try:
                    cells.append(f"{run_taylor_couette(model, dx, tc):.3f}")
                except SolverFailure as exc:
                    cells.append(f"stopped ({str(exc).split(': ', 2)[-1][:60]}...)")
            print(f"| {label} | {4e-6 / dx:.0f} | {cells[0]} | {cells[1]} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
