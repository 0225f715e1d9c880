"""Standard figures of a results file: ``mbs-server plot results.h5`` writes PNGs beside it.

- ``<stem>_forces.png``: fluid force (N/m) and torque (N m/m) on every body over time
- ``<stem>_trajectory.png``: body positions over time and the path of each (rigid body: its
  centre; plane-stress body: its centre of mass; ANCF beam: the mean of its nodes)
- ``<stem>_snapshot.png``: velocity magnitude of the last fluid snapshot, when its file is
  on this host (the SPH worker's HDF5 with groups snapshots/NNNNN/{x, v}, the lattice
  Boltzmann worker's grid (x, y, ux, uy), an HDF5 file with datasets x and v, or the mock
  worker's .npz), with every body's surface drawn at the snapshot's time (rebuilt from the
  case stored in the results file): closed outlines (rigid bodies, fibres with their
  thickness) filled white, open ones as lines
- ``<stem>_orientation.png`` and ``.csv``: where the case has ANCF beams (fibres), their
  orientation tensor a_ij over time (:mod:`mbs_server.orientation`)
- ``<stem>_contacts.png``: where the case has a ``contact`` section, the number of active
  contacts and the smallest gap over time
- ``<stem>_fluid.gif`` with ``--animate``: every fluid snapshot with the bodies
- ``<stem>_reference.txt``: where the case has a ``reference`` section, the steady force and
  torque against it (:mod:`mbs_server.reference`), also printed by ``mbs-server plot``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .animate import read_frame, snapshot_frames
from .orientation import plot_orientation
from .output import open_results
from .scene import Scene, draw_bodies


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: more bodies than this: one colour per body, and its legend beside the axes
FEW_BODIES = 6


def _legend(fig, ax, names: list[str]) -> None:
    """A legend of the bodies: in the axes for a few, beside them (small, in columns) for many
    (a case of 20 fibres would otherwise cover its own curves)."""
    if len(names) <= FEW_BODIES:
        ax.legend()
        return
    lines = ax.get_lines()[: len(names)]
    ncol = 1 + (len(names) - 1) // 24
    fig.legend(lines, names, loc="center right", fontsize="x-small", ncol=ncol, frameon=False)
    fig.subplots_adjust(right=1.0 - 0.09 * ncol)


def _sci(ax) -> None:
    """Axis numbers in scientific notation with a shared exponent (micro-scale cases would
    otherwise print 0.000025 at every tick)."""
    ax.ticklabel_format(style="sci", axis="both", scilimits=(-2, 3), useMathText=True)


def plot_results(
    path: str | Path,
    outdir: str | Path | None = None,
    animation: bool = False,
    at: float | None = None,
) -> list[Path]:
    """Write the standard figures of a results file (module docstring); with ``animation``
    also ``<stem>_fluid.gif`` (:mod:`mbs_server.animate`); the fluid still is of the
    snapshot nearest to ``at`` (s), or of the last one. Returns the paths written."""
    path = Path(path)
    outdir = Path(outdir) if outdir else path.parent
    outdir.mkdir(parents=True, exist_ok=True)
    plt = _mpl()
    written = []
    with open_results(path) as f:
        t = f["time"][:]
        names = list(f["bodies"])
        many = len(names) > FEW_BODIES
        fig, ax = plt.subplots(3, 1, figsize=(8.5 if many else 7, 8), sharex=True)
        for n in names:
            F = f[f"bodies/{n}/fsi_force"][:]
            T = f[f"bodies/{n}/fsi_torque"][:]
            ax[0].plot(t, F[:, 0], label=n)
            ax[1].plot(t, F[:, 1], label=n)
            ax[2].plot(t, T, label=n)
        for a, lab in zip(ax, ("f_x (N/m)", "f_y (N/m)", "torque (N m/m)"), strict=True):
            a.set_ylabel(lab)
            a.grid(alpha=0.3)
            _sci(a)
        ax[-1].set_xlabel("t (s)")
        fig.suptitle(f"{f.attrs['case_name']}: fluid forces")
        fig.tight_layout()
        _legend(fig, ax[0], names)
        written.append(outdir / f"{path.stem}_forces.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)

        fig, ax = plt.subplots(1, 2, figsize=(12.5 if many else 11, 4.5))
        for n in names:
            c, what = _centres(f[f"bodies/{n}"])
            if many:  # one colour per body: x solid, y dashed
                (line,) = ax[0].plot(t, c[:, 0], lw=1.0)
                ax[0].plot(t, c[:, 1], lw=1.0, ls="--", color=line.get_color())
                ax[1].plot(c[:, 0], c[:, 1], lw=1.0, color=line.get_color(), label=n)
            else:
                ax[0].plot(t, c[:, 0], label=f"{n} x{what}")
                ax[0].plot(t, c[:, 1], label=f"{n} y{what}")
                ax[1].plot(c[:, 0], c[:, 1], label=n)
        ax[0].set_xlabel("t (s)")
        ax[0].set_ylabel("x solid, y dashed (m)" if many else "m")
        ax[1].set_xlabel("x (m)")
        ax[1].set_ylabel("y (m)")
        ax[1].set_aspect("equal", adjustable="datalim")
        for a in ax:
            a.grid(alpha=0.3)
            _sci(a)
        if not many:
            for a in ax:
                a.legend()
        fig.suptitle(f"{f.attrs['case_name']}: body trajectories")
        fig.tight_layout()
        if many:
            _legend(fig, ax[1], names)
        written.append(outdir / f"{path.stem}_trajectory.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)

    contacts = _plot_contacts(path, outdir / f"{path.stem}_contacts.png")
    if contacts is not None:
        written.append(contacts)
    scene = Scene.load(path)
    if scene is not None:
        orient = plot_orientation(scene, outdir / f"{path.stem}_orientation.png")
        if orient is not None:
            written += [orient, orient.with_suffix(".csv")]
    frames = snapshot_frames(path)
    if frames:
        # the last snapshot the results file lists, not the last one in the fluid's file: in a
        # run still going (or one that ended on a fault) the fluid's file can be ahead of the
        # records, and the bodies would be drawn at an older time than the fluid
        pick = -1 if at is None else int(np.argmin([abs(fr[0] - at) for fr in frames]))
        t_snap, snap, index = frames[pick]
        frame = read_frame(snap, index)
        if frame[0] == "grid" or len(frame[1]):
            if frame[0] == "grid":  # a lattice snapshot (the lattice Boltzmann worker)
                span = np.ptp(frame[1]), np.ptp(frame[2])
            else:
                span = np.ptp(frame[1][:, 0]), np.ptp(frame[1][:, 1])
            # the figure takes the fluid's shape (a long channel is not drawn in a square)
            aspect = min(max(span[1] / span[0], 0.15), 1.5) if span[0] > 0 else 0.4
            fig, ax = plt.subplots(figsize=(9, 1.4 + 7.2 * aspect))
            if frame[0] == "grid":
                im = ax.pcolormesh(*frame[1:], cmap="viridis", shading="auto", rasterized=True)
            else:
                im = ax.scatter(frame[1][:, 0], frame[1][:, 1], c=frame[2], s=2, cmap="viridis")
            fig.colorbar(im, ax=ax, label="|v| (m/s)", shrink=min(1.0, 0.4 + aspect))
            _sci(ax)
            if scene is not None:
                draw_bodies(ax, scene.outlines(scene.record(t_snap)))
            ax.set_aspect("equal")
            ax.set_title(f"fluid velocity magnitude: {snap.name}, t = {t_snap:.4g} s")
            fig.tight_layout()
            written.append(outdir / f"{path.stem}_snapshot.png")
            fig.savefig(written[-1], dpi=120)
            plt.close(fig)
    if animation:
        from .animate import animate

        gif = animate(path, outdir / f"{path.stem}_fluid.gif")
        if gif is not None:
            written.append(gif)
    from .reference import table

    text = table(path)
    if text:
        written.append(outdir / f"{path.stem}_reference.txt")
        written[-1].write_text(text + "\n")
    return written


def _plot_contacts(path: Path, out: Path) -> Path | None:
    """``<stem>_contacts.png``: the number of active contacts and the smallest gap over time,
    for a case with a ``contact`` section (None otherwise)."""
    with open_results(path) as f:
        if "contact" not in f or not len(f["contact"]):
            return None
        t = f["time"][:]
        series = {
            n: (f[f"contact/{n}/contacts"][:], f[f"contact/{n}/min_gap"][:]) for n in f["contact"]
        }
    plt = _mpl()
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for n, (c, g) in series.items():
        ax[0].plot(t, c, label=n)
        ax[1].plot(t, g, label=n)
    ax[0].set_ylabel("active contacts")
    ax[1].set_ylabel("smallest gap (m)")
    ax[1].axhline(0.0, color="k", lw=0.6)
    ax[1].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend()
    ax[0].set_title("mechanical contact (point-segment pairs within reach; gap < 0: overlap)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _outlines(path: Path, t: float | None) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(nodes (n, 2), segments (m, 2))] of the case's surfaces at the record nearest to
    ``t`` (the last record without it), rebuilt from the case stored in the results file;
    [] where it cannot be rebuilt here (e.g. a mesh file not on this host)."""
    scene = Scene.load(path)
    if scene is None or not scene.system.surfaces:
        return []
    s = scene.system
    return [(s.surface_nodes(scene.q[scene.record(t)]), s.surface_segments())]


def last_snapshot(path: str | Path) -> Path | None:
    """The last fluid snapshot file of a results file that exists on this host (or None)."""
    with open_results(path) as f:
        if "fluid/snapshot_file" not in f:
            return None
        files = [b.decode() for b in f["fluid/snapshot_file"][:]]
    return next(
        (Path(p) for s in reversed(files) for p in s.split(";") if p and Path(p).exists()), None
    )


def _centres(group) -> tuple[np.ndarray, str]:
    """(n, 2) positions to plot for a body: a rigid body's (x, y), a plane-stress body's
    centre of mass (rebuilt from the file), an ANCF beam's mean node position."""
    q = group["q"][:]
    kind = group.attrs.get("kind")
    if kind == "plane_stress":
        from .measures import body_from_results

        b = body_from_results(group)
        return np.array([b.centre_of_mass(qi) for qi in q]), " (centre of mass)"
    if kind == "ancf_beam":
        return np.stack(
            [q[:, 0::4].mean(axis=1), q[:, 1::4].mean(axis=1)], axis=1
        ), " (mean of the nodes)"
    return q[:, :2], ""


def _read_snapshot(p: Path):
    if p.suffix == ".npz":
        d = np.load(p)
        return d["x"], d["v"]
    import h5py

    with h5py.File(p, "r") as f:
        if "snapshots" in f and len(f["snapshots"]):  # the SPH worker: one group per snapshot
            last = f["snapshots"][sorted(f["snapshots"])[-1]]
            return last["x"][:], last["v"][:]
        for xk, vk in (("x", "v"), ("position", "velocity")):
            if xk in f and vk in f:
                return f[xk][:], f[vk][:]
    return None, None
