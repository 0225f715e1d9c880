"""Jeffery orbits: a rigid ellipse turning in simple shear (docs/validation.md, "Jeffery orbits").

    python benchmarks/jeffery.py [--models lbm sph] [--levels coarse fine gap length re]
        [--fibres 5e5] [--reuse] [--out FILE]
    python benchmarks/jeffery.py --write-cases     # regenerate cases/jeffery_{lbm,sph}.yaml
    python benchmarks/jeffery.py --snake [S ...] [--reuse]   # the soft fibre (jeffery_snake)

Levels (:data:`RUNS`): coarse (the case files as written), fine and finest (finer), gap
and length (the confinement: wall gap and periodic length), re (the Reynolds number),
traction (SPH without its traction correction).
Wall times on the 2-core machine under a load average of 10-15: LBM coarse 6 min, fine
(b / dx = 8) 21 min; SPH coarse (1.65 T) about 20 min, fine (b / dx = 5) about twice that.

A rigid ellipse (semi-axes a, b; aspect ratio r = a / b) with its centre held (a ``fixed``
constraint, free to turn) between two walls moving at +-U (periodic in x): simple shear of rate
G = 2 U / H. In unbounded Stokes flow it turns with Jeffery's (1922) angular velocity
dtheta/dt = -G (r^2 sin^2 theta + cos^2 theta) / (r^2 + 1) (the same for the elliptical cylinder
in 2D as for the spheroid in 3D; Bretherton 1962), starting along the flow (theta = 0):

    tan theta(t) = -(1 / r) tan(2 pi t / T),   T = 2 pi (r + 1/r) / G.

The period is measured from theta(t) of the HDF5 output (bodies/ellipse/q[:, 2]): the phase
phi = atan2(-r sin theta, cos theta) (unwrapped) equals 2 pi t / T exactly in Jeffery's orbit
and passes k pi / 2 when theta passes -k pi / 2; the time between two passes of the same
phase of the ellipse (theta and theta + pi are the same orientation: half a period) is the
measured T / 2. Passes before t_skip = 2 H^2 / (pi^2 nu) (the start-up of the shear flow) are
left out.

Every run goes through ``mbs-server run`` (the two-process path), from the case files with
the resolution (fluid.dx), the gap H, the periodic length and the Reynolds number changed by
:func:`variant`; results in results/jeffery/ (``--reuse`` analyses them again).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OUTDIR = ROOT / "results" / "jeffery"
CASES = {"lbm": ROOT / "cases" / "jeffery_lbm.yaml", "sph": ROOT / "cases" / "jeffery_sph.yaml"}


def ellipse_points(a: float, b: float, n: int) -> list[list[float]]:
    """n nodes counter-clockwise on the ellipse x = a cos t, y = b sin t (m), equal arc length
    (so that the node spacing is even for the SPH dummies and the LBM overlap alike)."""
    t = np.linspace(0.0, 2.0 * math.pi, 4001)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(a * np.cos(t)), np.diff(b * np.sin(t))))])
    tk = np.interp(np.arange(n) * s[-1] / n, s, t)
    return [[float(f"{a * math.cos(u):.9g}"), float(f"{b * math.sin(u):.9g}")] for u in tk]


def jeffery_period(r: float, shear: float) -> float:
    """Jeffery's (1922) period T = 2 pi (r + 1/r) / G (s)."""
    return 2.0 * math.pi * (r + 1.0 / r) / shear


def jeffery_theta(t, r: float, shear: float):
    """Jeffery's orientation theta(t) (rad, unwrapped, clockwise negative) from theta(0) = 0."""
    w = 2.0 * math.pi / jeffery_period(r, shear)
    return -np.unwrap(np.arctan2(np.sin(w * np.asarray(t)), r * np.cos(w * np.asarray(t))))


def phase(theta, r: float):
    """Jeffery's phase phi(theta) = atan2(-r sin theta, cos theta), unwrapped (rad)."""
    return np.unwrap(np.arctan2(-r * np.sin(theta), np.cos(theta)))


def measure_period(t, theta, r: float, t_skip: float) -> dict:
    """Half-period passes of the phase: times t_k where phi = k pi / 2 (linear interpolation),
    and T_k = 2 (t_{k+2} - t_k) for the passes after t_skip (same orientation, half a
    period apart). Returns the passes, the estimates and the last (the latest, most developed
    flow; nan if none)."""
    phi = phase(np.asarray(theta), r)
    t = np.asarray(t)
    passes = []
    for k in range(1, int(phi[-1] // (math.pi / 2)) + 1):
        target = k * math.pi / 2
        i = int(np.searchsorted(phi, target))
        if 0 < i < len(phi):
            s = (target - phi[i - 1]) / (phi[i] - phi[i - 1])
            passes.append((k, float(t[i - 1] + s * (t[i] - t[i - 1]))))
    tk = {k: tt for k, tt in passes}
    est = [2.0 * (tk[k + 2] - tk[k]) for k in tk if k + 2 in tk and tk[k] >= t_skip]
    return {
        "passes": passes,
        "periods": est,
        "T": float(est[-1]) if est else float("nan"),
    }


def params(case: dict) -> dict:
    """The shear problem of a case: a, b, r, H, U, G, nu, Re = G a^2 / nu, T_Jeffery."""
    f = case["fluid"]
    pts = np.array(case["bodies"][0]["surface"]["points"])
    a, b = float(pts[:, 0].max()), float(pts[:, 1].max())
    H = f["domain"]["hi"][1] - f["domain"]["lo"][1]
    U = f["walls"][1]["velocity"][0]
    G = 2.0 * U / H
    nu = f["mu"] / f["rho0"]
    return {
        "a": a,
        "b": b,
        "r": a / b,
        "H": H,
        "Lx": f["domain"]["hi"][0] - f["domain"]["lo"][0],
        "U": U,
        "G": G,
        "nu": nu,
        "Re": G * a * a / nu,
        "T_J": jeffery_period(a / b, G),
        "dx": f["dx"],
    }


def variant(
    case: dict,
    b_cells: float | None = None,
    gap: float | None = None,
    length: float | None = None,
    re: float | None = None,
    periods: float | None = None,
    **fluid,
) -> dict:
    """A copy of ``case`` with b / dx = b_cells, the gap H = gap * L and the periodic length
    = length * L (L = 2 a, the ellipse's length; the ellipse stays in the middle), the shear
    rate G kept and the viscosity set for Re = G a^2 / nu, time.end = periods * T, and the
    further keyword arguments set as fluid keys."""
    c = yaml.safe_load(yaml.safe_dump(case))
    p = params(c)
    f = c["fluid"]
    L = 2.0 * p["a"]
    if b_cells is not None:
        f["dx"] = p["b"] / b_cells
    H = gap * L if gap is not None else p["H"]
    Lx = length * L if length is not None else p["Lx"]
    dx = f["dx"]
    H, Lx = round(H / dx) * dx, round(Lx / dx) * dx
    U = 0.5 * p["G"] * H
    f["domain"] = {"lo": [0.0, 0.0], "hi": [Lx, H], "periodic": [True, False]}
    f["walls"] = [
        {"name": "bottom", "points": [[0.0, 0.0], [Lx, 0.0]], "velocity": [-U, 0.0]},
        {"name": "top", "points": [[0.0, H], [Lx, H]], "velocity": [U, 0.0]},
    ]
    if "v_ref" in f:
        f["v_ref"] = U
    if re is not None:
        f["mu"] = f["rho0"] * p["G"] * p["a"] ** 2 / re
    c["bodies"][0]["position"] = [0.5 * Lx, 0.5 * H]
    f.update(fluid)  # further fluid keys, as given
    if periods is not None:
        c["time"]["end"] = float(f"{periods * p['T_J']:.6g}")
    return c


# -- the case files -------------------------------------------------------------------------
A, R, SHEAR, RHO = 20e-6, 2.0, 1000.0, 1000.0  # semi-major axis (m), a / b, G (1/s), kg/m^3
NODES = 96

HEADER = """\
# Jeffery orbit of a rigid ellipse in simple shear ({model} worker); written by
#   python benchmarks/jeffery.py --write-cases
# docs/validation.md, "Jeffery orbits". A neutrally buoyant rigid ellipse, semi-axes
# a = {a:g} m, b = {b:g} m (aspect ratio r = a / b = {r:g}, length L = 2a = {L:g} m), its
# centre held by a `fixed` constraint (free to turn), between walls at y = 0 and y = H moving
# at -U and +U: simple shear of rate G = 2 U / H = {G:g} 1/s, periodic in x.
# Jeffery (1922): T = 2 pi (r + 1/r) / G = {T:.6g} s in unbounded Stokes flow; starting along
# the flow, tan theta = -(1/r) tan(2 pi t / T) (clockwise).
# Reynolds number Re = G a^2 / nu = {Re:g} (mu = {mu:g} Pa s); the particle's inertia is the
# fluid's (density ratio 1). Confinement: gap H = {gap:g} L = {H:g} m, periodic length
# {length:g} L = {Lx:g} m (Jeffery's flow is unbounded: docs/validation.md measures the
# period at two gaps). Resolution: b / dx = {bc:g} (coarse; the benchmark also runs finer).
# The start-up of the shear from rest: its slowest mode decays as exp(-4 pi^2 nu t / H^2); by
# t = 2 H^2 / (pi^2 nu) = {tv:.3g} s to exp(-8). The run lasts
# {periods:g} T, the period is measured from the half-period passes after it.
"""


def base_case(
    model: str, gap: float, length: float, re: float, b_cells: float, periods: float, substeps: int
) -> dict:
    """The case dict of the documented case files (SI units)."""
    b = A / R
    L = 2 * A
    dx = float(f"{b / b_cells:.9g}")
    H, Lx = gap * L, length * L
    U = 0.5 * SHEAR * H
    mu = RHO * SHEAR * A * A / re
    mass = RHO * math.pi * A * b
    fluid = {"model": model, "dx": dx, "rho0": RHO, "mu": float(f"{mu:.6g}")}
    if model == "lbm":
        fluid["tau"] = 1.0
    else:
        fluid["v_ref"] = U
    fluid["domain"] = {"lo": [0.0, 0.0], "hi": [Lx, H], "periodic": [True, False]}
    fluid["walls"] = [
        {"name": "bottom", "points": [[0.0, 0.0], [Lx, 0.0]], "velocity": [-U, 0.0]},
        {"name": "top", "points": [[0.0, H], [Lx, H]], "velocity": [U, 0.0]},
    ]
    return {
        "name": f"jeffery_{model}",
        "description": f"rigid ellipse r = {R:g} in simple shear, Re = {re:g}, H = {gap:g} L",
        "time": {
            "end": float(f"{periods * jeffery_period(R, SHEAR):.6g}"),
            "dt": "auto",
            "substeps": substeps,
        },
        "bodies": [
            {
                "type": "rigid",
                "name": "ellipse",
                "mass": float(f"{mass:.9g}"),
                # uniform ellipse: I = m (a^2 + b^2) / 4
                "inertia": float(f"{mass * (A * A + b * b) / 4:.9g}"),
                "position": [0.5 * Lx, 0.5 * H],
                "angle": 0.0,
                "surface": {"type": "polyline", "points": ellipse_points(A, b, NODES)},
            }
        ],
        "constraints": [{"type": "fixed", "body": "ellipse"}],
        "solver": {"coupling": "linearized"},
        "fluid": fluid,
        "output": {"every": 10},
    }


CASE_ARGS = {
    "lbm": {"gap": 4.0, "length": 4.0, "re": 0.25, "b_cells": 5, "periods": 1.3, "substeps": 10},
    "sph": {"gap": 4.0, "length": 4.0, "re": 0.25, "b_cells": 4, "periods": 1.65, "substeps": 1},
}


def write_cases() -> None:
    for model, kw in CASE_ARGS.items():
        c = base_case(model, **kw)
        p = params(c)
        head = HEADER.format(
            model=model.upper(),
            a=A,
            b=p["b"],
            r=R,
            L=2 * A,
            G=SHEAR,
            T=p["T_J"],
            Re=p["Re"],
            mu=c["fluid"]["mu"],
            gap=kw["gap"],
            H=p["H"],
            length=kw["length"],
            Lx=p["Lx"],
            bc=kw["b_cells"],
            tv=2 * p["H"] ** 2 / (math.pi**2 * p["nu"]),
            periods=kw["periods"],
        )
        text = yaml.safe_dump(c, sort_keys=False, default_flow_style=None, width=100)
        CASES[model].write_text(head + text)


# -- runs -------------------------------------------------------------------------------------
def run(case: dict, tag: str) -> dict:
    """Run ``case`` through ``mbs-server run``; theta(t) and the measured period."""
    OUTDIR.mkdir(parents=True, exist_ok=True)
    case = dict(case, name=f"jeffery_{tag}")
    path = OUTDIR / f"{tag}.yaml"
    path.write_text(yaml.safe_dump(case, sort_keys=False))
    out = OUTDIR / f"{tag}.h5"
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{tag}: mbs-server run failed:\n{r.stderr[-3000:]}")
    out.with_suffix(".wall").write_text(f"{wall:.1f}\n")
    return analyse(out, case, wall)


def analyse(h5: Path, case: dict, wall: float = float("nan")) -> dict:
    from mbs_server.output import open_results

    p = params(case)
    with open_results(h5) as h:
        t = h["time"][:]
        theta = h["bodies/ellipse/q"][:, 2]
        steps = int(h["step"][-1])
    if math.isnan(wall) and h5.with_suffix(".wall").exists():
        wall = float(h5.with_suffix(".wall").read_text())
    # the start-up of the antisymmetric shear has only the even modes of the one-wall series
    # (tests/test_jeffery.py): its slowest, n = 2, has decayed to exp(-8) at t_skip
    t_skip = 2.0 * p["H"] ** 2 / (math.pi**2 * p["nu"])
    m = measure_period(t, theta, p["r"], t_skip)
    return {**p, **m, "t": t, "theta": theta, "wall": wall, "steps": steps, "t_skip": t_skip}


# -- a fibre in the same flow --------------------------------------------------------------
FIBRE_H = 10e-6  # m, thickness of the 4:1 fibre of length L = 2 A


def fibre_cases(case: dict, E: float = 5e5) -> dict:
    """From the LBM ellipse case: a rigid rectangle L x h (h = FIBRE_H; its outline as the
    beam's faces surface draws it) and an 8-element ANCF beam of that outline, free,
    neutrally buoyant, Young's modulus E (Pa). Returns {"rect": case, "ancf": case}."""
    L, h = 2 * A, FIBRE_H
    x0, y0 = case["bodies"][0]["position"]
    n = 16
    pts = (
        [[-L / 2 + L * k / n, -h / 2] for k in range(n)]
        + [[L / 2, -h / 2 + h * k / 2] for k in range(2)]
        + [[L / 2 - L * k / n, h / 2] for k in range(n)]
        + [[-L / 2, h / 2 - h * k / 2] for k in range(2)]
    )
    rect = yaml.safe_load(yaml.safe_dump(case))
    m = RHO * L * h
    rect["bodies"][0].update(mass=m, inertia=m * (L * L + h * h) / 12)
    rect["bodies"][0]["surface"] = {"type": "polyline", "points": pts}
    beam = yaml.safe_load(yaml.safe_dump(case))
    beam["bodies"] = [
        {
            "type": "ancf_beam",
            "name": "ellipse",
            "start": [x0 - L / 2, y0],
            "end": [x0 + L / 2, y0],
            "elements": 8,
            "E": E,
            "A": h,
            "I": h**3 / 12,
            "density": RHO,
            "surface": {"type": "faces", "thickness": h, "per_element": 2},
        }
    ]
    beam["constraints"] = []
    beam["solver"]["rtol"] = 1e-6
    return {"rect": rect, "ancf": beam}


def stiffness_ratio(case: dict, E: float) -> float:
    """S = E I / (mu G L^3) of the fibre (I = h^3 / 12 per unit depth; the 2D form of the
    elasto-viscous ratio E I / (mu G L^4) of a 3D filament)."""
    p = params(case)
    return E * FIBRE_H**3 / 12 / (case["fluid"]["mu"] * p["G"] * (2 * A) ** 3)


def fibre_theta(h5: Path) -> tuple[np.ndarray, np.ndarray]:
    """t and the orientation of a body: theta for a rigid body, the end-to-end angle of an
    ANCF beam (nodes 0 and n: coordinates 0-1 and -4..-3)."""
    from mbs_server.output import open_results

    with open_results(h5) as h:
        t = h["time"][:]
        q = h["bodies/ellipse/q"][:]
    if q.shape[1] == 3:
        return t, q[:, 2]
    d = q[:, -4:-2] - q[:, 0:2]
    return t, np.unwrap(np.arctan2(d[:, 1], d[:, 0]))


def equivalent_ratio(T: float, shear: float) -> float:
    """The aspect ratio r_e >= 1 of the ellipse with Jeffery's period T: r + 1/r = G T / 2 pi."""
    x = shear * T / (2.0 * math.pi)
    return 0.5 * (x + math.sqrt(max(x * x - 4.0, 0.0)))


def run_fibres(E_values=(5e5,)) -> str:
    """The rigid rectangle and the ANCF fibres (one per E) in the LBM case's flow; a table."""
    base = yaml.safe_load(CASES["lbm"].read_text())
    p = params(base)
    rows = []
    for E in E_values:
        fc = fibre_cases(base, E)
        for kind in (["rect"] if not rows else []) + ["ancf"]:
            tag = f"fibre_{kind}" + (f"_E{E:g}" if kind == "ancf" else "")
            h5 = OUTDIR / f"{tag}.h5"
            if not h5.exists():
                c = dict(fc[kind], name=tag)
                path = OUTDIR / f"{tag}.yaml"
                path.write_text(yaml.safe_dump(c, sort_keys=False))
                subprocess.run(
                    [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(h5), "-q"],
                    check=True,
                )
            t, th = fibre_theta(h5)
            m = measure_period(t, th, 1.0, 2.0 * p["H"] ** 2 / (math.pi**2 * p["nu"]))
            rows.append((kind, E if kind == "ancf" else float("inf"), m["T"]))
    out = "| body | E (Pa) | S = E I / (mu G L^3) | T (s) | r_e of Jeffery's T |\n"
    out += "|---|---|---|---|---|\n"
    for kind, E, T in rows:
        S = stiffness_ratio(base, E) if math.isfinite(E) else float("inf")
        out += f"| {kind} | {E:g} | {S:.3g} | {T:.5g} | {equivalent_ratio(T, p['G']):.3f} |\n"
    return out


# -- the study --------------------------------------------------------------------------------
#: (label, model, variant keys): the coarse case files as written, a finer resolution, a
#: second gap (confinement) and a second Reynolds number, each a change of one parameter
RUNS = {
    "coarse": [("lbm", {}), ("sph", {})],
    "fine": [("lbm", {"b_cells": 8}), ("sph", {"b_cells": 5})],
    # the finest LBM at Re = 0.5 (half the steps of 0.25; the Re effect is 0.15 %)
    "finest": [("lbm", {"b_cells": 10, "re": 0.5})],
    "gap": [
        ("lbm", {"gap": 8.0, "periods": 1.8}),
        ("lbm", {"gap": 8.0, "length": 8.0, "periods": 1.8}),
    ],
    "length": [("lbm", {"length": 2.0}), ("sph", {"length": 2.0})],
    "re": [("lbm", {"re": 0.5}), ("lbm", {"re": 0.1})],
    # the SPH accurate scheme without its viscous traction correction on the body
    "traction": [("sph", {"periods": 1.3, "traction_correction": False})],
}


def tag_of(model: str, kw: dict) -> str:
    return model + "".join(
        f"_{k}{v if isinstance(v, bool) else format(v, 'g')}"
        for k, v in sorted(kw.items())
        if k != "periods"
    )


def table(rows: list[dict]) -> str:
    head = (
        "| worker | b / dx | H / L | periodic length / L | Re = G a^2 / nu "
        "| T measured (s), the last estimate "
        "| T / T_Jeffery - 1 | each estimate | coupling steps | wall time (s) | fluid keys |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        L = 2 * r["a"]
        each = ", ".join(f"{100 * (x / r['T_J'] - 1):+.2f}" for x in r["periods"])
        lines.append(
            f"| {r['model']} | {r['b'] / r['dx']:.3g} | {r['H'] / L:.3g} | {r['Lx'] / L:.3g} "
            f"| {r['Re']:.3g} | {r['T']:.5g} | {100 * (r['T'] / r['T_J'] - 1):+.2f} % "
            f"| {each} % "
            f"| {r['steps']} | {r['wall']:.0f} | {r.get('extra', '')} |"
        )
    return head + "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    """theta(t) of the runs against Jeffery's orbit, his curve shifted in time to pass
    through the first run's first half-period pass after the start-up (the shear starts
    from rest, so the runs lag from t = 0 on; the period is what is compared)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    r0 = rows[0]
    k0, t0 = next((k, tt) for k, tt in r0["passes"] if tt >= r0["t_skip"])
    t = np.linspace(0.0, max(r["t"][-1] for r in rows), 1000)
    ph = 2.0 * math.pi / r0["T_J"] * (t - t0) + k0 * math.pi / 2
    ax.plot(
        t / r0["T_J"],
        -np.unwrap(np.arctan2(np.sin(ph), r0["r"] * np.cos(ph))),
        "k-",
        lw=3,
        alpha=0.3,
        label=f"Jeffery (1922), through pass {k0} of the first run",
    )
    for r in rows:
        L = 2 * r["a"]
        ax.plot(
            r["t"] / r["T_J"],
            r["theta"],
            lw=1.1,
            label=f"{r['model']}: b/dx = {r['b'] / r['dx']:.3g}, H = {r['H'] / L:.3g} L, "
            f"Lx = {r['Lx'] / L:.3g} L, Re = {r['Re']:.3g}: T/T_J - 1 = "
            f"{100 * (r['T'] / r['T_J'] - 1):+.1f} %",
        )
    ax.set_xlabel("t / T_Jeffery")
    ax.set_ylabel("theta (rad)")
    ax.legend(fontsize=6.5)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", default=["lbm", "sph"])
    ap.add_argument("--levels", nargs="+", default=list(RUNS), choices=list(RUNS))
    ap.add_argument("--out", help="also write the section to this markdown file's end")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "jeffery_theta.png"))
    ap.add_argument(
        "--reuse",
        action="store_true",
        help="analyse results/jeffery/*.h5 again (skip the runs not made)",
    )
    ap.add_argument("--write-cases", action="store_true")
    ap.add_argument(
        "--fibres",
        nargs="*",
        type=float,
        metavar="E",
        help="also the rigid 4:1 rectangle and ANCF fibres of these E (Pa)",
    )
    ap.add_argument(
        "--snake",
        nargs="*",
        type=float,
        metavar="S",
        help="only the soft-fibre sweep of these S = E I / (mu G L^3) (none given: "
        "SNAKE_S); with --reuse the existing runs; the figure jeffery_snake_turn.png",
    )
    a = ap.parse_args(argv)
    if a.write_cases:
        write_cases()
        return
    if a.snake is not None:
        from benchmarks.jeffery_snake import SNAKE_S, run_snake

        fig = ROOT / "docs" / "figures" / "jeffery_snake_turn.png"
        print(run_snake(a.snake or SNAKE_S, a.reuse, fig))
        return
    rows = []
    for level in a.levels:
        for model, kw in RUNS[level]:
            if model not in a.models:
                continue
            case = variant(yaml.safe_load(CASES[model].read_text()), **kw)
            tag = tag_of(model, kw)
            h5 = OUTDIR / f"{tag}.h5"
            if a.reuse and not h5.exists():
                print(f"{tag}: not run (no {h5.name}); skipped", file=sys.stderr)
                continue
            r = analyse(h5, case) if a.reuse else run(case, tag)
            own = ("b_cells", "gap", "length", "re", "periods")
            extra = ", ".join(f"{k}: {v}" for k, v in kw.items() if k not in own)
            rows.append(dict(r, model=model, level=level, extra=extra))
            print(
                f"{tag}: T = {r['T']:.6g} s, T/T_J - 1 = {r['T'] / r['T_J'] - 1:+.4f}",
                file=sys.stderr,
                flush=True,
            )
    shown = [r for r in rows if r["level"] in ("coarse", "fine")] or rows
    figure(shown, Path(a.figure))
    cmd = "python benchmarks/jeffery.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = (
        f"Made by `{cmd.strip()}` ({time.strftime('%Y-%m-%d')}); Jeffery's "
        f"T = 2 pi (r + 1/r) / G = {rows[0]['T_J']:.6g} s (r = {rows[0]['r']:g}, "
        f"G = {rows[0]['G']:g} 1/s). Figure: {Path(a.figure).name}.\n\n" + table(rows)
    )
    if a.fibres:
        text += "\nFibre (L = 40 um, h = 10 um) in the LBM case's flow:\n\n" + run_fibres(a.fibres)
    print(text)
    if a.out:
        with open(a.out, "a") as fh:
            fh.write("\n" + text)


if __name__ == "__main__":
    main()
