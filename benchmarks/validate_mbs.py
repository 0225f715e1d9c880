"""Validation of the multibody integrator; writes docs/validation-mbs.md.

    python benchmarks/validate_mbs.py [--out docs/validation-mbs.md]

1. Rigid pendulum (bar pinned at one end, released horizontally) against a tight-tolerance
   ODE solution in the joint angle (scipy solve_ivp, rtol = atol = 1e-12): error at t = 1 s
   for three step sizes, observed order, largest pin violation.
2. Energy with rho_inf = 1 over 100 periods, stabilized index-2 formulation (the index-3
   trapezoidal rule is unstable in the multipliers): the drift at the same phase every period
   (turning points), the energy at t = 100 T and the largest in-period oscillation, relative to
   m g L / 2, for a sequence of step sizes.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_mbs_model import (  # noqa: E402
    G,
    L,
    M,
    _energy,
    _period,
    pendulum,
    pendulum_reference,
)

from mbs_server.integrator import ConvergenceError, GeneralizedAlpha  # noqa: E402


def convergence(formulation: str) -> list[str]:
    T, th0 = 1.0, np.pi / 2
    ref = pendulum_reference(th0, T).sol(T)[0]
    rows, prev = [], None
    for n in (100, 200, 400, 800):
        s = pendulum(th0)
        it = GeneralizedAlpha(s, rho_inf=0.9, formulation=formulation)
        it.initialize()
        worst = 0.0
        for _ in range(n):
            st = it.step(T / n)
            worst = max(worst, float(np.max(np.abs(s.constraint_residual(st.q, st.t)))))
        err = abs(st.q[2] - ref)
        order = "" if prev is None else f"{np.log2(prev / err):.2f}"
        rows.append(f"| {formulation} | {T / n:.5f} | {err:.3e} | {order} | {worst:.1e} |")
        prev = err
    return rows


def energy() -> list[str]:
    th0 = np.pi / 2
    Tp = _period(th0)
    rows = []
    for n_per in (50, 100, 200, 400):
        it = GeneralizedAlpha(pendulum(th0), rho_inf=1.0, formulation="index2-stabilized")
        st = it.initialize()
        E0 = _energy(st)
        t0 = time.perf_counter()
        prev, osc, Et = st, 0.0, []
        for _ in range(100 * n_per):
            st = it.step(Tp / n_per)
            osc = max(osc, abs(_energy(st) - E0))
            if prev.v[2] > 0 >= st.v[2] and st.q[2] > 0:  # turning point, release side
                f = prev.v[2] / (prev.v[2] - st.v[2])
                Et.append((1 - f) * _energy(prev) + f * _energy(st))
            prev = st
        us = (time.perf_counter() - t0) / (100 * n_per) * 1e6
        ref = M * G * L / 2
        drift = (Et[-1] - E0) / ref
        worst = float(np.max(np.abs(np.array(Et) - E0))) / ref
        rows.append(
            f"| T/{n_per} | {len(Et)} | {drift:+.2e} | {worst:.2e} | "
            f"{(_energy(st) - E0) / ref:+.2e} | {osc / ref:.2e} | {us:.0f} |"
        )
    it = GeneralizedAlpha(pendulum(th0), rho_inf=1.0, formulation="index3")
    it.initialize()
    try:
        for _ in range(100 * 100):
            it.step(Tp / 100)
        rows.append("| index 3, T/100 | stable | | | | | |")
    except ConvergenceError as exc:
        rows.append(f"| index 3, T/100 | diverged: {str(exc).split(':')[0]} | | | | | |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/validation-mbs.md")
    args = ap.parse_args()
    lines = [
        "# Multibody integrator validation",
        "",
        f"Made by `python benchmarks/validate_mbs.py` on {datetime.date.today()} "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()}).",
        "",
        "## Pendulum: generalized-alpha (rho_inf = 0.9) against the ODE solution",
        "",
        "Bar of length 1 m and mass 1 kg/m pinned at one end, released horizontally under "
        "g = 9.81 m/s^2; error of the angle at t = 1 s.",
        "",
        "| formulation | h (s) | angle error (rad) | order | max pin violation (m) |",
        "|---|---|---|---|---|",
    ]
    lines += convergence("index3") + convergence("index2-stabilized")
    lines += [
        "",
        "## Energy with rho_inf = 1 over 100 periods",
        "",
        "The same pendulum, stabilized index-2 formulation, 100 periods T of the exact "
        "solution. Energies relative to m g L/2. The trapezoidal rule's energy "
        "oscillates within each period and its period is slightly off, so the energy "
        "at t = 100 T depends on where in its swing the numerical pendulum is then. "
        "The drift is therefore read at the same phase every period: at the turning "
        "points on the release side (omega changes sign from + to -, energy "
        "interpolated linearly between the two steps around it).",
        "",
        "- turning points: how many there were in 100 T;",
        "- drift: energy at the last turning point minus the initial energy;",
        "- worst drift: largest such difference over all turning points;",
        "- at t = 100 T: energy at the end minus the initial energy (drift plus the "
        "oscillation at that phase);",
        "- oscillation: largest difference at any step (bounded, O(h^2)).",
        "",
        "The last row is the index-3 scheme, whose multipliers oscillate with growing "
        "amplitude at rho_inf = 1 (Cardona & Géradin 1989). Before the symmetric "
        "correction (mbs_server/integrator.py docstring) the stabilized formulation "
        "lost 2.8e-3 over the 100 periods at T/100, steadily, third order in h.",
        "",
        "| h | turning points | drift | worst drift | at t = 100 T | oscillation | us/step |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += energy()
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
