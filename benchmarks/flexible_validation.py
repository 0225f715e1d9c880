"""Validation numbers of the flexible bodies for docs/flexible.md (issue 6).

Uses the references of tests/test_ancf.py and tests/test_plane_stress.py (Euler-Bernoulli,
the extensible elastica by shooting, Euler-Bernoulli frequencies, Timoshenko) and prints
each result with its error.

    .venv/bin/python benchmarks/flexible_validation.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_ancf as ta  # noqa: E402

from mbs_server import mesh  # noqa: E402
from mbs_server.fem import GeneralizedLoad  # noqa: E402
from mbs_server.integrator import GeneralizedAlpha  # noqa: E402
from mbs_server.plane_stress import PlaneStress2D  # noqa: E402
from mbs_server.static import linear_modes, solve_static  # noqa: E402
from mbs_server.system import System  # noqa: E402


def ancf() -> None:
    L, EI = ta.L, ta.EI
    print("## ANCF beam (L = 2 m, 20 mm square steel section, L/h = 100)\n")
    P = 1e-5 * 3 * EI / L**3
    print("| check | elements | result | reference | relative error |\n|---|---|---|---|---|")
    for n in (1, 4):
        s, b = ta.cantilever(n, load=(0.0, -P))
        tip = -ta.solve_static(s, steps=1).q[b.node_dofs(-1)[1]]
        ref = P * L**3 / (3 * EI)
        print(
            f"| tip load, P L^3/(3 EI) | {n} | {tip:.9e} m | {ref:.9e} m | "
            f"{abs(tip / ref - 1):.1e} |"
        )
    qy = 1e-5 * 8 * EI / L**4
    s, b = ta.cantilever(4, dist=(0.0, -qy))
    tip = -solve_static(s, steps=1).q[b.node_dofs(-1)[1]]
    ref = qy * L**4 / (8 * EI)
    print(
        f"| distributed, q L^4/(8 EI) | 4 | {tip:.9e} m | {ref:.9e} m | {abs(tip / ref - 1):.1e} |"
    )
    print("\nLarge deflection, P L^2/EI = 5, vs the extensible elastica (shooting):")
    F = (0.0, -5.0 * EI / L**2)
    ref = ta.elastica_tip(F)
    print(f"reference tip (x, y) = ({ref[0]:.10f}, {ref[1]:.10f}) m\n")
    print("| elements | full: tip error / L | rate | reduced-3-2: tip error / L | rate |")
    print("|---|---|---|---|---|")
    prev = {}
    for n in (2, 4, 8, 16, 32, 64):
        row = [str(n)]
        for integ in ("full", "reduced-3-2"):
            s, b = ta.cantilever(n, load=F, integration=integ)
            e = np.linalg.norm(b.point(solve_static(s, steps=5).q, (L, 0.0)) - ref) / L
            rate = f"{np.log2(prev[integ] / e):.2f}" if integ in prev else "-"
            prev[integ] = e
            row += [f"{e:.2e}", rate]
        print("| " + " | ".join(row) + " |")
    f1 = 1.875104**2 * np.sqrt(EI / (ta.RHO * ta.A * L**4)) / (2 * np.pi)
    f2 = 4.694091**2 * np.sqrt(EI / (ta.RHO * ta.A * L**4)) / (2 * np.pi)
    print(f"\nCantilever frequencies (Euler-Bernoulli: f1 = {f1:.6f} Hz, f2 = {f2:.6f} Hz)\n")
    print("| elements | f1 (Hz) | error | f2 (Hz) | error |\n|---|---|---|---|---|")
    for n in (2, 4, 8, 16):
        s, _ = ta.cantilever(n)
        f, _ = linear_modes(s, n=2)
        print(
            f"| {n} | {f[0]:.6f} | {abs(f[0] / f1 - 1):.1e} | {f[1]:.6f} | "
            f"{abs(f[1] / f2 - 1):.1e} |"
        )


def dynamic_frequency() -> None:
    s, b = ta.cantilever(4)
    ref = 1.875104**2 * np.sqrt(ta.EI / (ta.RHO * ta.A * ta.L**4)) / (2 * np.pi)
    _, modes = linear_modes(s, n=1)
    q0 = s.q0() + 1e-2 * modes[:, 0] / modes[b.node_dofs(-1)[1], 0]
    T = 1 / ref
    h = T / 200
    it = GeneralizedAlpha(s, rho_inf=1.0, formulation="index2-stabilized", rtol=1e-7)
    it.initialize(q0=q0)
    t, y = [0.0], [b.point(q0, (ta.L, 0.0))[1]]
    for _ in range(int(3.2 * T / h)):
        st = it.step(h)
        t.append(st.t)
        y.append(b.point(st.q, (ta.L, 0.0))[1])
    t, y = np.array(t), np.array(y)
    k = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]
    tz = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    f = 1 / (2 * np.mean(np.diff(tz)))
    print(
        f"\nDynamic run (4 elements, h = T/200, rho_inf = 1): f1 = {f:.6f} Hz, error "
        f"{abs(f / ref - 1):.1e}"
    )


def pendulum() -> None:
    mgl = 1000.0 * 1e-3 * 9.81 * 0.5
    print(
        "\nFlexible pendulum released horizontally (4 elements, rho_inf = 1, "
        "index2-stabilized), t = 0.5 s\n"
    )
    print("| h (s) | tip (x, y) (m) | change vs h/2... | max energy error / (m g L/2) |")
    print("|---|---|---|---|")
    rows = [(h, *ta._swing(h)[:2]) for h in (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)]
    for i, (h, tip, drift) in enumerate(rows):
        d = np.linalg.norm(tip - rows[i + 1][1]) if i + 1 < len(rows) else float("nan")
        print(f"| {h:g} | ({tip[0]:.6f}, {tip[1]:.6f}) | {d:.2e} | {drift / mgl:.2e} |")


def plane_stress() -> None:
    print("\n## Plane stress\n")
    L, H, E, NU = 10.0, 1.0, 1e5, 0.3
    P = 1e-6 * E
    I = H**3 / 12  # noqa: E741
    G, k = E / (2 * (1 + NU)), 10 * (1 + NU) / (12 + 11 * NU)
    ref = P * L**3 / (3 * E * I) + P * L / (k * G * H)
    print(f"Cantilever plate L/H = 10, nu = 0.3: Timoshenko (Cowper k) tip {ref:.6e} m\n")
    print("| element | mesh | coordinates | tip / Timoshenko - 1 |\n|---|---|---|---|")
    for el in ("q4", "q9"):
        for nx, ny in ((10, 1), (20, 2), (40, 4), (80, 8)):
            m = mesh.rectangle((0.0, 0.0), (L, H), nx, ny, element=el)
            s = System()
            b = s.add(PlaneStress2D("p", m, E, NU, density=1.0))
            s.add(b.fix_nodes(m.sets["left"]))
            s.add(GeneralizedLoad(b, b.edge_load(m.sets["right"], (0.0, -P / H))))
            s.assemble()
            tip = H / 2 - b.point(solve_static(s, steps=1).q, (L, H / 2))[1]
            print(f"| {el} | {nx} x {ny} | {b.ndof} | {tip / ref - 1:+.4f} |")
    print(
        "\nCase-4 disc (Q9): area error and first elastic frequencies of the free disc "
        "(E = 33 kPa, nu = 0.45, rho = 1000, R = 4e-6 m)\n"
    )
    print("| divisions | coordinates | area / (pi R^2) - 1 | f4 (MHz) | f5 | f6 |")
    print("|---|---|---|---|---|---|")
    for n in (2, 4, 6, 8):
        m = mesh.disc((0.0, 0.0), 4e-6, n=n, element="q9")
        s = System()
        b = s.add(PlaneStress2D("d", m, 33000.0, 0.45, density=1000.0))
        s.assemble()
        f, _ = linear_modes(s, n=6)
        print(
            f"| {n} | {b.ndof} | {b.area / (np.pi * 16e-12) - 1:.1e} | "
            + " | ".join(f"{x / 1e6:.5f}" for x in f[3:6])
            + " |"
        )


if __name__ == "__main__":
    ancf()
    dynamic_frequency()
    pendulum()
    plane_stress()
