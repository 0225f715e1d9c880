"""Implicit (strong) coupling on case 4 and the light disc (issue 19; docs/coupling.md and
docs/validation.md, "Case 4 without damping").

Runs the shipped case files through ``mbs-server run`` with overrides (fluid resolution, end
time, the cell's Kelvin-Voigt damping, the coupling scheme and acceleration) and prints one
Markdown row per run: whether it finished, the mean sub-iterations per step, the wall time,
and the largest difference of the cell's centroid path (m) and rotation (rad) from the first
run of the same group (the damped, linearized reference)::

    .venv/bin/python benchmarks/implicit_coupling.py case4 --fluid sph --per-width 25 --end 5e-5
    .venv/bin/python benchmarks/implicit_coupling.py case4 --fluid lbm --per-width 25 --end 5e-5
    .venv/bin/python benchmarks/implicit_coupling.py disc --ratio 0.1
    .venv/bin/python benchmarks/implicit_coupling.py figure docs/figures/implicit_case4.png \
        RUN.h5:LABEL ...     # rotation and Taylor deformation of the cell against time
    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/implicit_coupling.py cost cell \
        --per-width 100 --before e1a8d59   # an implicit step's cost against a weak one's

``cost`` runs the same case and steps weak (``linearized``) and implicit, with this tree and
with the tree of ``--before`` (a git ref, exported once under /tmp), interleaved and
repeated, and prints the median wall time of a coupling step and its parts (docs/coupling.md,
"Cost of a sub-iteration"). ``cell``: the held rigid cell of cases/demo_cell_channel.yaml
with the paper's force fields (``--scheme``) and exactly 3 sub-iterations a step (constant
relaxation, a tolerance no step meets, ``on_max_iterations: warn``); ``case4``: the damped,
linearized case 4 against the undamped implicit one, with IQN-ILS's own sub-iterations.

Fine runs (SPH at 100 per width over the paper's 1.5e-3 s) take hours on two loaded cores:
run them with nohup and a log.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
CASE4 = {
    "sph": ROOT / "cases" / "paper_case4_deformable_cell.yaml",
    "lbm": ROOT / "cases" / "lbm_case4_deformable_cell.yaml",
}
DISC = ROOT / "cases" / "light_disc_channel.yaml"
CASE4_IMPLICIT = "paper_case4_deformable_cell_implicit.yaml"

#: (label, coupling, acceleration, damping (s) or None for the case's)
CASE4_RUNS = (
    ("damped, linearized (reference)", "linearized", None, None),
    ("undamped, linearized", "linearized", None, 0.0),
    ("undamped, implicit IQN-ILS", "implicit", "iqn-ils", 0.0),
    ("undamped, implicit Aitken", "implicit", "aitken", 0.0),
)


def run(case: dict, folder: Path, name: str) -> tuple[Path, int, float, str]:
    path = folder / f"{name}.yaml"
    case = dict(case, output={"every": 1})
    path.write_text(yaml.safe_dump(case))
    out = folder / f"{name}.h5"
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    last = (r.stderr.strip().splitlines() or [""])[-1]
    return out, r.returncode, time.monotonic() - t0, last


def centroid_path(out: Path, body: str):
    """(t, centroid (n, 2), rotation (n,)) from the results (mbs_server.measures)."""
    from mbs_server.measures import plane_stress_history

    m = plane_stress_history(out, body)
    return m["t"], np.column_stack([m["x"], m["y"]]), m["theta"]


def mean_iterations(out: Path) -> float:
    with h5py.File(out, "r") as f:
        a = f["coupling"].attrs
        return a["iterations_total"] / max(a["steps"], 1)


def case4(args) -> None:
    base = yaml.safe_load(CASE4[args.fluid].read_text())
    base["fluid"]["dx"] = 50e-6 / args.per_width
    base["time"]["end"] = args.end
    base["output"] = {}
    base["fluid"].pop("threads", None)
    print(
        f"## case 4, {args.fluid}, {args.per_width} per width, to t = {args.end:g} s\n\n"
        "| run | finished | it/step | wall (s) | max |centroid - ref| (m) | "
        "max |theta - ref| (rad) |\n|---|---|---|---|---|---|"
    )
    ref = None
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, coupling, acc, damping) in enumerate(CASE4_RUNS):
            c = yaml.safe_load(yaml.safe_dump(base))
            c["solver"]["coupling"] = coupling
            if acc:
                c["solver"]["implicit"] = {"acceleration": acc, "tol": args.tol}
            if damping is not None:
                c["bodies"][0]["damping"] = damping
            out, rc, wall, last = run(c, Path(tmp), f"run{k}")
            done = "yes" if rc == 0 else f"no: {last[:80]}"
            dx = dth = float("nan")
            if out.exists():
                try:
                    t, xc, th = centroid_path(out, "cell")
                except Exception:  # a run that diverged at once has too few rows
                    t = None
                if t is not None:
                    if ref is None:
                        ref = (t, xc, th)
                    n = min(len(t), len(ref[0]))
                    dx = float(np.max(np.linalg.norm(xc[:n] - ref[1][:n], axis=1)))
                    dth = float(np.max(np.abs(th[:n] - ref[2][:n])))
            it = mean_iterations(out) if out.exists() and rc == 0 else float("nan")
            print(f"| {label} | {done} | {it:.2f} | {wall:.0f} | {dx:.2e} | {dth:.2e} |")


def disc(args) -> None:
    base = yaml.safe_load(DISC.read_text())
    base["bodies"][0]["density"] = 1000.0 * args.ratio
    base["time"]["end"] = args.end
    print(
        f"## light disc, rho_s/rho_f = {args.ratio:g}, to t = {args.end:g} s\n\n"
        "| scheme | finished | it/step | final velocity (m/s) |\n|---|---|---|---|"
    )
    with tempfile.TemporaryDirectory() as tmp:
        schemes = (
            ("explicit", None),
            ("linearized", None),
            ("implicit", "iqn-ils"),
            ("implicit", "aitken"),
        )
        for k, (coupling, acc) in enumerate(schemes):
            c = yaml.safe_load(yaml.safe_dump(base))
            c["solver"]["coupling"] = coupling
            if acc:
                c["solver"]["implicit"] = {"acceleration": acc, "tol": args.tol}
            out, rc, _, last = run(c, Path(tmp), f"d{k}")
            v = float("nan")
            if out.exists():
                with h5py.File(out, "r") as f:
                    v = float(f["bodies/disc/v"][-1, 0])
            it = mean_iterations(out) if rc == 0 else float("nan")
            label = coupling + (f" {acc}" if acc else "")
            print(f"| {label} | {'yes' if rc == 0 else 'no'} | {it:.2f} | {v:.5g} |")


def _export(ref: str) -> Path:
    """The tree of git ref ``ref``, exported once into /tmp (its numba cache stays there);
    ``ref`` may also be the folder of a tree already there."""
    if Path(ref).is_dir():
        return Path(ref).resolve()
    sha = subprocess.run(
        ["git", "rev-parse", "--short", ref], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    tree = Path(tempfile.gettempdir()) / f"fsi-cosim-{sha}"
    if not (tree / "mbs_server").is_dir():
        tree.mkdir(parents=True, exist_ok=True)
        arc = subprocess.run(["git", "archive", sha], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(tree)], input=arc.stdout, check=True)
    return tree


def _cost_cases(args) -> list[tuple[str, dict]]:
    """(label, case) of the weak and the implicit run of ``cost``."""
    if args.case == "cell":
        base = yaml.safe_load((ROOT / "cases" / "demo_cell_channel.yaml").read_text())
        base["fluid"]["scheme"] = args.scheme
        base.pop("reference", None)
        implicit = yaml.safe_load(yaml.safe_dump(base))
        implicit["solver"] = {
            "coupling": "implicit",
            "implicit": {
                "acceleration": "constant",
                "relaxation": 0.5,
                "tol": 1e-300,  # never met: every step takes max_iterations
                "max_iterations": args.iterations,
                "on_max_iterations": "warn",
            },
        }
        weak = base
    else:
        weak = yaml.safe_load(CASE4["sph"].read_text())
        implicit = yaml.safe_load((ROOT / "cases" / CASE4_IMPLICIT).read_text())
    out = []
    for label, c in (("weak (linearized)", weak), ("implicit", implicit)):
        c["fluid"]["dx"] = 50e-6 / args.per_width
        c["fluid"].pop("threads", None)
        c["time"]["end"] = args.end
        c["output"] = {}
        out.append((label, c))
    return out


def _step_parts(out: Path) -> dict:
    """Per coupling step (medians over the steps): the MBS time and the wait for FORCES
    summed over the sub-iterations, the worker's fluid-only and FSI parts of the last
    sub-iteration, and the sub-iterations."""
    with h5py.File(out, "r") as f:
        tg = f["timing"]
        parts = {k: float(np.nanmedian(tg[k][1:])) for k in ("mbs_s", "wait_s")}  # (recorded)
        parts["fluid_s"] = float(np.nanmedian(tg["worker_fluid_s"][1:]))
        parts["fsi_s"] = float(np.nanmedian(tg["worker_fsi_s"][1:]))
        parts["it"] = float(f["coupling"].attrs["iterations_total"]) / max(
            int(f["coupling"].attrs["steps"]), 1
        )
    return parts


_MEDIAN = re.compile(r"median step ([0-9.]+) ms")


def cost(args) -> None:
    trees = [("this tree", None)]
    if args.before:
        trees.insert(0, (f"before ({args.before})", _export(args.before)))
    cases = _cost_cases(args)
    runs = [(tl, t, cl, c) for tl, t in trees for cl, c in cases if cl != cases[0][0] or t is None]
    got: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):  # interleaved: a change of load hits every run alike
            for j, (tl, tree, cl, c) in enumerate(runs):
                folder = Path(tmp)
                out = folder / f"r{j}.h5"
                code = str(tree or ROOT)  # python -m imports from the working folder first
                path = folder / f"r{j}.yaml"
                path.write_text(yaml.safe_dump(dict(c, output={"every": 10})))
                r = subprocess.run(
                    [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out)],
                    capture_output=True,
                    text=True,
                    cwd=code,
                    env=dict(os.environ, PYTHONPATH=code),
                )
                m = _MEDIAN.search(r.stderr + r.stdout)
                if r.returncode != 0 or m is None:
                    last = (r.stderr.strip().splitlines() or [""])[-1]
                    raise SystemExit(f"{tl}, {cl}: mbs-server failed: {last}")
                got.setdefault((tl, cl), []).append((float(m.group(1)) * 1e-3, _step_parts(out)))
                print(f"# repeat {rep + 1}: {tl}, {cl}: {m.group(1)} ms", file=sys.stderr)
    weak = float(np.median([s for s, _ in got["this tree", cases[0][0]]]))
    scheme = f", scheme {args.scheme}" if args.case == "cell" else ""
    print(
        f"## {args.case}{scheme}, SPH {args.per_width} per width, to t = {args.end:g} s, "
        f"{args.repeat} repeats (medians)\n\n"
        "| code | coupling | it/step | step (ms) | / weak | per sub-iteration / weak | "
        "MBS (ms) | wait for FORCES (ms) | worker fluid-only, last (ms) | "
        "worker FSI, last (ms) |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    for (tl, cl), rows in got.items():
        step = float(np.median([s for s, _ in rows]))
        p = {k: float(np.median([q[k] for _, q in rows])) for k in rows[0][1]}
        print(
            f"| {tl} | {cl} | {p['it']:.2f} | {step * 1e3:.2f} | {step / weak:.2f} | "
            f"{step / weak / p['it']:.2f} | {p['mbs_s'] * 1e3:.2f} | {p['wait_s'] * 1e3:.2f} | "
            f"{p['fluid_s'] * 1e3:.2f} | {p['fsi_s'] * 1e3:.2f} |"
        )


def figure(args) -> None:
    """Rotation and Taylor deformation of the cell against time, one line per results file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mbs_server.measures import plane_stress_history

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for spec in args.runs:
        path, _, label = spec.partition(":")
        m = plane_stress_history(path)
        style = "-" if "implicit" in label else "--"
        a1.plot(m["t"] * 1e6, m["theta"], style, label=label or path)
        a2.plot(m["t"] * 1e6, m["taylor"], style, label=label or path)
    a1.set(xlabel="t (us)", ylabel="rotation theta (rad)")
    a2.set(xlabel="t (us)", ylabel="Taylor deformation D")
    a1.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    a = sub.add_parser("case4")
    a.add_argument("--fluid", choices=("sph", "lbm"), default="sph")
    a.add_argument("--per-width", type=int, default=25)
    a.add_argument("--end", type=float, default=5e-5)
    a.add_argument("--tol", type=float, default=1e-4)
    d = sub.add_parser("disc")
    d.add_argument("--ratio", type=float, default=0.1)
    d.add_argument("--end", type=float, default=1e-4)
    d.add_argument("--tol", type=float, default=1e-5)
    c = sub.add_parser("cost", help="an implicit step's cost against a weak one's")
    c.add_argument("case", choices=("cell", "case4"))
    c.add_argument("--per-width", type=int, default=100)
    c.add_argument("--end", type=float, default=5e-6)
    c.add_argument("--iterations", type=int, default=3, help="cell: sub-iterations a step")
    c.add_argument("--scheme", default="paper", help="cell: the SPH scheme (paper, accurate)")
    c.add_argument("--repeat", type=int, default=3)
    c.add_argument("--before", default=None, help="git ref (or folder) of the code to compare")
    g = sub.add_parser("figure")
    g.add_argument("out")
    g.add_argument("runs", nargs="+", help="RESULTS.h5:LABEL")
    args = p.parse_args()
    {"case4": case4, "disc": disc, "cost": cost, "figure": figure}[args.what](args)


if __name__ == "__main__":
    main()
