"""The Table 1 report (docs/validation.md): its Markdown tables, from the runs' summary
(benchmarks/table1_runs.py), and :func:`report`, which writes the page with its figures
(benchmarks/table1_figures.py) and its prose (benchmarks/table1_text.py).
"""

from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path

import numpy as np
from table1_figures import (
    case4_figure,
    case4_snapshot_figure,
    convergence_figure,
    force_figures,
    snapshot_figure,
    trajectory_figure,
)
from table1_runs import completed
from table1_text import MD_ANALYSIS, MD_CASE4, MD_HEAD

from mbs_server import table1
from mbs_server.plot import _read_snapshot, last_snapshot


def _fmt(x, q):
    return f"{x / table1.SCALE[q]:.3f}"


def table1_markdown(summary, variants, ppws) -> str:
    """One table per case: a row per source (the paper's three, then each run)."""
    summary = completed(summary)
    refs = table1.REFERENCE
    out = []
    for case in (1, 2):
        lines = [
            f"**Case {case}** (reference: fx {_fmt(refs[case][0], 'fx')}, fy "
            f"{_fmt(refs[case][1], 'fy')}, m {_fmt(refs[case][2], 'm')})\n",
            "| source | per width | fx | fy | m |",
            "|---|---|---|---|---|",
        ]
        for src in ("Fluent", "IB-LB (paper)", "MBD-SPH (paper)"):
            cells = []
            for k, q in enumerate(table1.QUANTITIES):
                val = table1.PAPER[src][case][k]
                cells.append(f"{_fmt(val, q)} ({100 * (val / refs[case][k] - 1):+.1f} %)")
            lines.append(f"| {src} | 90-100 | " + " | ".join(cells) + " |")
        for v in variants:
            for n in ppws:
                e = summary.get(f"{v}_case{case}_{n}")
                if not e:
                    continue
                vals = table1.table_values(e["h5"])
                cells = []
                for k, q in enumerate(table1.QUANTITIES):
                    st = vals[q]
                    ref = refs[case][k]
                    err = 100 * st.rel(ref)
                    mark = "**" if n >= 90 and abs(err) <= 100 * table1.TARGET[q] else ""
                    cells.append(
                        f"{_fmt(st.mean, q)} ({mark}{err:+.1f}{mark} ± "
                        f"{100 * st.stderr / abs(ref):.1f} %)"
                    )
                lines.append(f"| {v} | {n} | " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out)


def runs_markdown(summary) -> str:
    lines = [
        "| run | per width | particles | coupling steps | dt (s) | wall (s) |",
        "|---|---|---|---|---|---|",
    ]
    failed = []
    for key, e in sorted(
        summary.items(), key=lambda kv: (kv[1]["variant"], kv[1]["case"], kv[1]["ppw"])
    ):
        if e.get("failed"):
            failed.append(f"| {key} | {e['failed']} |")
            continue
        wall = "-" if e.get("wall_s") is None else f"{e['wall_s']:.0f}"
        lines.append(
            f"| {key} | {e['ppw']} | {e['n_particles'] or '-'} | {e['steps']} | "
            f"{e['dt']:.3g} | {wall} |"
        )
    if failed:
        lines += ["", "Runs that stopped:", "", "| run | error |", "|---|---|", *failed]
    return "\n".join(lines)


def drift_markdown(summary, variants, ppws) -> str:
    summary = completed(summary)
    lines = ["| run | fx drift | fy drift | m drift |", "|---|---|---|---|"]
    for v in variants:
        for case in (1, 2):
            for n in ppws:
                e = summary.get(f"{v}_case{case}_{n}")
                if not e:
                    continue
                vals = table1.table_values(e["h5"])
                lines.append(
                    f"| {v} case {case}, {n} per width | "
                    + " | ".join(
                        f"{100 * vals[q].drift / abs(table1.REFERENCE[case][k]):+.1f} %"
                        for k, q in enumerate(table1.QUANTITIES)
                    )
                    + " |"
                )
    return "\n".join(lines)


def trajectory_comparison(summary, ppws) -> str:
    """Largest |y_run(t) - y_LB(t)| / b of each SPH case-3 run against the finest LB run."""
    summary = completed(summary)
    lb = [n for n in ppws if f"lbm_case3_{n}" in summary]
    if not lb:
        return ""
    ref = table1.forces(summary[f"lbm_case3_{max(lb)}"]["h5"])
    lines = [
        f"Against the IB-LB trajectory at {max(lb)} cells per width (target: within 3 % of "
        "b over the whole run):\n",
        "| run | max |y - y_LB| / b | at t (s) |",
        "|---|---|---|",
    ]
    for key, e in sorted(summary.items()):
        if e["case"] != 3 or key == f"lbm_case3_{max(lb)}":
            continue
        r = table1.forces(e["h5"])
        t = r["t"][r["t"] <= ref["t"][-1]]
        d = np.abs(r["q"][: len(t), 1] - np.interp(t, ref["t"], ref["q"][:, 1])) / table1.B
        k = int(np.argmax(d))
        lines.append(f"| {key} | {100 * d[k]:.2f} % | {t[k]:.3g} |")
    return "\n".join(lines) + "\n\n"


def case4_markdown(rows) -> str:
    head = (
        "| run | y at the end | change over the last 0.25 ms | y of the rigid cell "
        "(case 3) | rotation rate (rigid) | Taylor D (max) | major axis |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    body = []
    for r in rows:
        yr = "-" if r["y_rigid"] is None else f"{r['y_rigid'] * 1e6:.3f} um"
        wr = "" if r["omega_rigid"] is None else f" ({r['omega_rigid']:.0f})"
        body.append(
            f"| {r['run']} | {r['y'] * 1e6:.3f} um | {r['dy'] * 1e6:+.3f} um | {yr} | "
            f"{r['omega']:.0f}{wr} rad/s | {r['D']:.4f} ({r['Dmax']:.4f}) | "
            f"{r['incl']:.0f} deg |"
        )
    return head + "\n".join(body) + "\n"


def flow_markdown(summary) -> str:
    """Mean fluid velocity (the mean of the particles' vx, i.e. the flow rate per width; the
    cell takes 0.4 % of the channel) at the last fluid snapshot of each case-1/2 SPH run,
    against the reference's."""
    lines = ["| run | mean velocity (m/s) | against the reference |", "|---|---|---|"]
    for key, e in sorted(completed(summary).items()):
        if e["case"] in (3, 4) or not e["variant"].startswith("sph"):
            continue
        snap = last_snapshot(e["h5"])
        if snap is None:
            continue
        _, v = _read_snapshot(snap)
        u = float(np.mean(v[:, 0]))
        ref = table1.MEAN_VELOCITY[e["case"]]
        lines.append(f"| {key} | {u:.4f} | {100 * (u / ref - 1):+.1f} % |")
    return "\n".join(lines)


def void_markdown(summary) -> str:
    """Empty area in the channel at the last fluid snapshot of each case-1/2 SPH run."""
    lines = ["| run | empty area / cell area |", "|---|---|"]
    for key, e in sorted(completed(summary).items()):
        if e["case"] in (3, 4) or not e["variant"].startswith("sph"):
            continue
        q = table1.forces(e["h5"])["q"][-1]
        snap = last_snapshot(e["h5"])
        if snap is None:
            continue
        x, _ = _read_snapshot(snap)
        a = table1.void_area(x, table1.B / e["ppw"], q[:2], 4.0e-6)
        lines.append(f"| {key} | {a / (np.pi * 16e-12):.2f} |")
    return "\n".join(lines)


def report(summary, variants, ppws, out: Path, figdir: Path, command: str) -> None:
    figdir.mkdir(parents=True, exist_ok=True)
    rel = lambda p: os.path.relpath(p, out.parent)  # noqa: E731
    figs = force_figures(summary, variants, ppws, figdir)
    conv = convergence_figure(summary, variants, ppws, figdir)
    traj, trows = trajectory_figure(summary, variants, ppws, figdir)
    snap = snapshot_figure(summary, variants, ppws, figdir)
    text = [
        MD_HEAD.format(
            command=command,
            date=datetime.date.today().isoformat(),
            machine=f"{platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}",
        )
    ]
    text.append(
        "## Table 1\n\nValues in the paper's units (fx 1e-3 N/m, fy 1e-4 N/m, "
        "m 1e-9 N m/m); in brackets the error against the converged reference, "
        "± the standard error of the time average; in bold where a run at ~100 per "
        "width meets its target.\n\n"
    )
    text.append(table1_markdown(summary, variants, ppws))
    text.append(
        "\n\nTargets at ~100 per width (docs/physics.md, section 3): |error| <= 3 % "
        "for fx and m, <= 5 % for fy.\n"
    )
    if conv:
        text.append(f"\n![convergence]({rel(conv)})\n")
    text.append(
        "\n### Steady state\n\nDrift of each average: the mean of the last quarter "
        "of the run minus that of the quarter before, relative to the reference.\n\n"
    )
    text.append(drift_markdown(summary, variants, ppws))
    for p in figs:
        text.append(f"\n\n![force histories]({rel(p)})")
    text.append("\n\n## Case 3: free rigid cell (Fig. 3)\n")
    comp = trajectory_comparison(summary, ppws)
    if traj:
        head = (
            "| run | y at the end (mean of the last 0.25 ms) | change over those 0.25 ms "
            "| y min | y max |\n|---|---|---|---|---|\n"
        )
        body = "\n".join(
            f"| {a} | {b * 1e6:.3f} um | {c * 1e6:+.3f} um | {d * 1e6:.3f} um | {e * 1e6:.3f} um |"
            for a, b, c, d, e in trows
        )
        text.append(f"\n![trajectory]({rel(traj)})\n\n" + comp + head + body + "\n")
    else:
        text.append("\nNot run yet.\n")
    if snap:
        text.append(f"\n## Velocity field (cf. Fig. 2 right)\n\n![velocity]({rel(snap)})\n")
    c4, c4rows = case4_figure(summary, variants, ppws, figdir)
    text.append("\n## Case 4: deformable cell (Fig. 3)\n")
    if c4:
        c4snap = case4_snapshot_figure(summary, variants, ppws, figdir)
        text.append(MD_CASE4 + f"\n![case 4]({rel(c4)})\n\n" + case4_markdown(c4rows))
        if c4snap:
            text.append(f"\n![case 4 fields]({rel(c4snap)})\n")
    else:
        text.append("\nNot run yet.\n")
    text.append(MD_ANALYSIS)
    mv = table1.MEAN_VELOCITY
    text.append(
        f"\nMean fluid velocity at the end of each run (reference: {mv[1]:.4f} m/s in "
        f"case 1, {mv[2]:.4f} m/s in case 2; docs/physics.md, section 2):\n\n"
        + flow_markdown(summary)
        + "\n"
    )
    text.append(
        "\nEmpty area at the end of each run (grid points dx/2 apart with no particle "
        "within 0.9 dx, outside the cell and 1 dx from the walls; "
        "`mbs_server.table1.void_area`):\n\n" + void_markdown(summary) + "\n"
    )
    text.append("\n## Runs\n\n" + runs_markdown(summary) + "\n")
    out.write_text("".join(text))
    print(f"wrote {out}")
