"""The figures of the Table 1 report (docs/figures/validation_*.png): force histories,
convergence, the case-3 trajectory, the velocity field and the deformable cell of case 4.

Each function takes the runs' summary (benchmarks/table1_runs.py), the variants and
resolutions to show and the figure folder, and returns the path it wrote (None when it had
no run to show).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from table1_runs import completed

from mbs_server import table1
from mbs_server.output import open_results
from mbs_server.plot import _read_snapshot, last_snapshot


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def force_figures(summary, variants, ppws, figdir: Path) -> list[Path]:
    summary = completed(summary)
    plt = pyplot()
    out = []
    for case in (1, 2):
        fig, ax = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
        any_ = False
        for v in variants:
            for n in ppws:
                e = summary.get(f"{v}_case{case}_{n}")
                if not e:
                    continue
                any_ = True
                r = table1.forces(e["h5"])
                for a, q in zip(ax, table1.QUANTITIES, strict=True):
                    a.plot(r["t"] * 1e3, r[q] / table1.SCALE[q], lw=0.7, label=f"{v} {n}")
        if not any_:
            plt.close(fig)
            continue
        for k, (a, q) in enumerate(zip(ax, table1.QUANTITIES, strict=True)):
            a.axhline(
                table1.REFERENCE[case][k] / table1.SCALE[q],
                color="k",
                ls="--",
                lw=1,
                label="reference",
            )
            a.set_ylabel(f"{q} / {table1.SCALE[q]:g}")
            a.grid(alpha=0.3)
        ax[0].legend(fontsize=7, ncol=3)
        ax[-1].set_xlabel("t (ms)")
        fig.suptitle(f"Table 1 case {case}: force histories (N/m, N m/m per unit depth)")
        p = save_figure(fig, figdir / f"validation_case{case}_forces.png", 110)
        out.append(p)
    return out


def convergence_figure(summary, variants, ppws, figdir: Path) -> Path | None:
    """|error| against resolution: one row per quantity, a column per case, a colour per
    fluid variant (those run at two resolutions or more), the target as a dashed line."""
    summary = completed(summary)
    plt = pyplot()
    shown = [
        v
        for v in variants
        if max(sum(f"{v}_case{c}_{n}" in summary for n in ppws) for c in (1, 2)) >= 2
    ]
    if not shown:
        return None
    fig, ax = plt.subplots(3, 2, figsize=(10, 9.5), sharex=True)
    for ci, case in enumerate((1, 2)):
        for vi, v in enumerate(shown):
            for k, q in enumerate(table1.QUANTITIES):
                ns, errs = [], []
                for n in ppws:
                    e = summary.get(f"{v}_case{case}_{n}")
                    if e:
                        ns.append(n)
                        errs.append(
                            abs(table1.table_values(e["h5"])[q].rel(table1.REFERENCE[case][k]))
                            * 100
                        )
                if ns:
                    ax[k, ci].loglog(
                        ns, errs, "o-", color=f"C{vi}", label=v if k == 0 and ci == 0 else None
                    )
        for k, q in enumerate(table1.QUANTITIES):
            a = ax[k, ci]
            a.axhline(100 * table1.TARGET[q], color="k", ls="--", lw=1)
            a.set_title(f"case {case}: {q}", fontsize=10)
            a.grid(alpha=0.3, which="both")
            if ci == 0:
                a.set_ylabel("|error| (%)")
        ax[-1, ci].set_xlabel("particles (cells) per width")
    fig.legend(loc="lower center", ncol=min(len(shown), 4), fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    p = figdir / "validation_convergence.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def trajectory_figure(summary, variants, ppws, figdir: Path):
    summary = completed(summary)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    rows = []
    for v in variants:
        for n in ppws:
            e = summary.get(f"{v}_case3_{n}")
            if not e:
                continue
            r = table1.forces(e["h5"])
            y = r["q"][:, 1]
            ax.plot(r["t"], y, label=f"{v} {n}")
            yeq, dy = table1.equilibrium(r["t"], y, 0.25e-3)
            rows.append((f"{v}, {n} per width", yeq, dy, float(y.min()), float(y.max())))
    if not rows:
        plt.close(fig)
        return None, rows
    ax.set_xlabel("t (s)")
    ax.set_ylabel("y (m)")
    ax.set_ylim(5e-6, 1.5e-5)
    ax.set_xlim(0, 1.5e-3)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Case 3: lateral position of the free rigid cell (cf. the paper's Fig. 3)")
    p = save_figure(fig, figdir / "validation_case3_trajectory.png", 110)
    return p, rows


def snapshot_figure(summary, variants, ppws, figdir: Path) -> Path | None:
    """|v| of the last fluid snapshot of the finest case-2 run (cf. the paper's Fig. 2 right)."""
    summary = completed(summary)
    for n in sorted(ppws, reverse=True):
        for v in sorted(
            (v for v in variants if v.startswith("sph")), key=lambda v: v != "sph-dummy"
        ):
            e = summary.get(f"{v}_case2_{n}")
            if not e:
                continue
            q = table1.forces(e["h5"])["q"][-1]
            snap = last_snapshot(e["h5"])
            if snap is None:
                continue
            x, vel = _read_snapshot(snap)
            if x is None:
                continue
            plt = pyplot()
            fig, ax = plt.subplots(figsize=(10, 2.6))
            sc = ax.scatter(
                x[:, 0] * 1e6,
                x[:, 1] * 1e6,
                c=np.hypot(vel[:, 0], vel[:, 1]),
                s=0.4 if len(x) > 20000 else 2,
                cmap="jet",
                vmin=0,
                rasterized=True,
            )
            circ = plt.Circle((q[0] * 1e6, q[1] * 1e6), 4.0, color="r", fill=False, lw=1)
            ax.add_patch(circ)
            fig.colorbar(sc, ax=ax, label="|v| (m/s)", pad=0.01)
            ax.set_aspect("equal")
            ax.set_xlabel("x (um)")
            ax.set_ylabel("y (um)")
            ax.set_title(f"Case 2, {v}, {n} per width: velocity magnitude at the end")
            p = save_figure(fig, figdir / "validation_case2_velocity.png", 130)
            return p
    return None


def _case4_runs(summary, variants, ppws):
    return [
        (v, n, e) for v in variants for n in ppws if (e := completed(summary).get(f"{v}_case4_{n}"))
    ]


def _rigid_of(summary, v, n):
    """The case-3 run (rigid cell) beside a case-4 run: same fluid variant and resolution."""
    return completed(summary).get(f"{'lbm' if v.startswith('lbm') else v}_case3_{n}")


def case4_figure(summary, variants, ppws, figdir: Path):
    """y(t), rotation and Taylor deformation of the deformable cell (case 4), with the rigid
    cell of case 3 in the same fluid at the same resolution (dashed); and a table."""
    runs = _case4_runs(summary, variants, ppws)
    if not runs:
        return None, []
    from mbs_server.measures import plane_stress_history

    plt = pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    rows = []
    for k, (v, n, e) in enumerate(runs):
        h = plane_stress_history(e["h5"])
        col = f"C{k}"
        ax[0].plot(h["t"] * 1e3, h["y"] * 1e6, color=col, label=f"{v} {n}, deformable")
        ax[1].plot(h["t"] * 1e3, h["theta"], color=col)
        ax[2].plot(h["t"] * 1e3, h["taylor"], color=col)
        w = h["t"] >= h["t"][-1] - 0.25e-3
        row = {
            "run": f"{v}, {n} per width",
            "y": float(h["y"][w].mean()),
            "dy": float(h["y"][w][-1] - h["y"][w][0]),
            "omega": float(np.polyfit(h["t"][w], h["theta"][w], 1)[0]),
            "D": float(h["taylor"][w].mean()),
            "Dmax": float(h["taylor"].max()),
            "incl": float(np.degrees(h["inclination"][w].mean())),
            "y_rigid": None,
            "omega_rigid": None,
        }
        rig = _rigid_of(summary, v, n)
        if rig:
            r = table1.forces(rig["h5"])
            ax[0].plot(
                r["t"] * 1e3,
                r["q"][:, 1] * 1e6,
                color=col,
                ls="--",
                lw=1,
                label=f"{rig['variant']} {n}, rigid (case 3)",
            )
            ax[1].plot(r["t"] * 1e3, r["q"][:, 2], color=col, ls="--", lw=1)
            wr = r["t"] >= r["t"][-1] - 0.25e-3
            row["y_rigid"] = float(r["q"][wr, 1].mean())
            row["omega_rigid"] = float(np.polyfit(r["t"][wr], r["q"][wr, 2], 1)[0])
        rows.append(row)
    ax[0].set_ylabel("y of the centroid (um)")
    ax[0].set_ylim(5, 15)
    ax[0].legend(fontsize=7)
    ax[1].set_ylabel("rotation theta (rad)")
    ax[2].set_ylabel("Taylor deformation D")
    ax[2].set_xlabel("t (ms)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("Case 4: deformable cell (E = 33 kPa) beside the rigid cell of case 3")
    p = save_figure(fig, figdir / "validation_case4.png", 110)
    return p, rows


def _fields(path: Path):
    """(kind, x, y, |v|, p) of a fluid snapshot: 'grid' (lattice Boltzmann; x, y 1-D, fields
    2-D) or 'particles' (SPH; x, y, |v|, p per particle). The last snapshot in the file."""
    import h5py

    with h5py.File(path, "r") as f:
        if "snapshots" in f and len(f["snapshots"]):
            g = f["snapshots"][sorted(f["snapshots"])[-1]]
            x, v = g["x"][:], g["v"][:]
            return "particles", x[:, 0], x[:, 1], np.hypot(v[:, 0], v[:, 1]), g["p"][:]
        if "ux" in f:
            return (
                "grid",
                f["x"][:],
                f["y"][:],
                np.hypot(f["ux"][:], f["uy"][:]),
                np.where(f["B"][:] < 0.5, f["p"][:], np.nan),
            )
    return None


def case4_snapshot_figure(summary, variants, ppws, figdir: Path) -> Path | None:
    """Velocity magnitude and pressure with the deformed cell at the last fluid snapshot of
    the finest case-4 run (cf. the paper's Fig. 3 right)."""
    from mbs_server.measures import body_from_results

    runs = sorted(_case4_runs(summary, variants, ppws), key=lambda r: (-r[1], r[0] != "lbm"))
    for v, n, e in runs:
        snap = last_snapshot(e["h5"])
        fld = _fields(snap) if snap else None
        if fld is None:
            continue
        kind, x, y, vel, pres = fld
        with open_results(e["h5"]) as f:
            t = f["time"][:]
            i = int(np.argmin(np.abs(t - float(f["fluid/snapshot_time"][-1]))))
            g = f["bodies/cell"]
            body = body_from_results(g)
            q = g["q"][i].reshape(-1, 2)
        loop = np.append(body.mesh.boundary_loop(), body.mesh.boundary_loop()[:1])
        xc = float(body.centre_of_mass(q.ravel())[0])
        # x relative to the cell, wrapped into the periodic channel: a window of +-50 um
        length = 250e-6
        rel_x = (x - xc + length / 2) % length - length / 2
        order = np.argsort(rel_x) if kind == "grid" else slice(None)
        plt = pyplot()
        fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
        for a, data, lab, cmap in (
            (ax[0], vel, "|v| (m/s)", "jet"),
            (ax[1], pres, "p (Pa)", "coolwarm"),
        ):
            if kind == "grid":
                im = a.pcolormesh(
                    rel_x[order] * 1e6,
                    y * 1e6,
                    data[:, order],
                    cmap=cmap,
                    shading="auto",
                    rasterized=True,
                )
            else:
                im = a.scatter(rel_x * 1e6, y * 1e6, c=data, s=3, cmap=cmap, rasterized=True)
            a.plot((q[loop, 0] - xc) * 1e6, q[loop, 1] * 1e6, "k-", lw=1)
            a.set_xlim(-50, 50)
            a.set_ylim(0, 50)
            a.set_aspect("equal")
            a.set_ylabel("y (um)")
            fig.colorbar(im, ax=a, label=lab, pad=0.01)
        ax[1].set_xlabel(f"x - x_cell (um), x_cell = {xc * 1e6 % 250:.1f} um (periodic)")
        ax[0].set_title(
            f"Case 4, {v}, {n} per width, t = {t[i] * 1e3:.2f} ms: velocity and "
            "pressure, deformed cell (black)"
        )
        p = save_figure(fig, figdir / "validation_case4_fields.png", 130)
        return p
    return None
