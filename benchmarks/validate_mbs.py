"""Validation of the multibody integrator; writes docs/validation-mbs.md.

    python benchmarks/validate_mbs.py [--out docs/validation-mbs.md]

1. Rigid pendulum (bar pinned at one end, released horizontally) against a tight-tolerance
   ODE solution in the joint angle (scipy solve_ivp, rtol = atol = 1e-12): error at t = 1 s
   for three step sizes, observed order, largest pin violation.
2. Energy with rho_inf = 1 over 100 periods: the drift (energy after 100 periods minus the
   initial energy, relative to m g L / 2) for a sequence of step sizes, with the stabilized
   index-2 formulation (the index-3 trapezoidal rule is unstable in the multipliers).
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy.special as ss

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_mbs_model import G, J, L, M, _energy, pendulum, pendulum_reference  # noqa: E402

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
    JO = J + M * (L / 2) ** 2
    th0 = np.pi / 2
    Tp = 4 / np.sqrt(M * G * L / 2 / JO) * ss.ellipk(np.sin(th0 / 2) ** 2)
    rows, prev = [], None
    for n_per in (100, 200, 400, 800, 1600):
        s = pendulum(th0)
        it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized")
        E0 = _energy(it.initialize())
        t0 = time.perf_counter()
        dev = 0.0
        for k in range(100 * n_per):
            st = it.step(Tp / n_per)
            if (k + 1) % n_per == 0:
                dev = max(dev, abs(_energy(st) - E0))
        drift = (_energy(st) - E0) / (M * G * L / 2)
        order = "" if prev is None else f"{np.log2(abs(prev / drift)):.2f}"
        rows.append(f"| T/{n_per} | {drift:+.3e} | {dev / (M * G * L / 2):.3e} | {order} | "
                    f"{(time.perf_counter() - t0) / (100 * n_per) * 1e6:.0f} |")
        prev = drift
    s = pendulum(th0)
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index3")
    it.initialize()
    try:
        for _ in range(100 * 100):
            it.step(Tp / 100)
        rows.append("| index 3, T/100 | stable | | | |")
    except ConvergenceError as exc:
        rows.append(f"| index 3, T/100 | diverged: {str(exc).split(':')[0]} | | | |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/validation-mbs.md")
    args = ap.parse_args()
    lines = [
        "# Multibody integrator validation", "",
        f"Made by `python benchmarks/validate_mbs.py` on {datetime.date.today()} "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()}).",
        "", "## Pendulum: generalized-alpha (rho_inf = 0.9) against the ODE solution", "",
        "Bar of length 1 m and mass 1 kg/m pinned at one end, released horizontally under "
        "g = 9.81 m/s^2; error of the angle at t = 1 s.", "",
        "| formulation | h (s) | angle error (rad) | order | max pin violation (m) |",
        "|---|---|---|---|---|",
    ]
    lines += convergence("index3") + convergence("index2-stabilized")
    lines += ["", "## Energy with rho_inf = 1 over 100 periods", "",
              "Drift: energy after 100 periods minus the initial energy, relative to m g L/2; "
              "max deviation: largest difference at the ends of the 100 periods. Stabilized "
              "index-2 formulation; the last row is the index-3 scheme, whose multipliers "
              "oscillate with growing amplitude at rho_inf = 1 (Cardona & Géradin 1989).", "",
              "| h | drift | max deviation | order | us/step |", "|---|---|---|---|---|"]
    lines += energy()
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
