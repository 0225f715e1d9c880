"""HDF5 results of a coupled run, written incrementally and crash-safe.

Layout (all SI; 2D forces per unit depth)::

    /                      attrs: case (YAML text), case_name, fsi_cosim_version, created,
                                  complete (bool), and the run's metadata (worker, dt, ...)
    /time                  (n,) s
    /step                  (n,) coupling step index
    /bodies/<name>/q       (n, ndof) coordinates (rigid: x m, y m, theta rad)
    /bodies/<name>/v       (n, ndof) velocities (m/s, rad/s)
    /bodies/<name>/fsi_force   (n, 2) N/m, fluid force on the body
    /bodies/<name>/fsi_torque  (n,) N m/m, about the body's current centre of mass
                               (+z; for flexible bodies from the consistent mass)
    flexible bodies (docs/flexible.md) also carry, written once at the start:
    /bodies/<name>         attrs: kind (ancf_beam | plane_stress), material and element data
    /bodies/<name>/reference_nodes, elements   plane stress: reference mesh (m; node indices)
    /bodies/<name>/reference_q                 ANCF beam: reference coordinates
    (their q are the nodal coordinates: mbs_server.measures rebuilds the body from these
    and computes centre, rotation and shape measures)
    /constraints/<name>/reaction  (n, neq) Lagrange multipliers (N/m or N m/m)
    /timing/mbs_s, /timing/wait_s, /timing/worker_fluid_s, /timing/worker_fsi_s   (n,) s
    /coupling/iterations   (n,) sub-iterations of the recorded step (1: explicit coupling)
    /coupling/force_residual, displacement_residual   (n,) its last relative residuals
                           (docs/coupling.md; NaN: explicit); attrs iterations_total and
                           steps (their ratio: the run's mean iterations per step)
    /fluid/snapshot_index, snapshot_step, snapshot_time (s), snapshot_file (paths on the
                           worker's host, ';'-separated)
    /contact/<name>/contacts, min_gap (m)   a contact element's active point-segment pairs
                           (within reach; both sides of a pair count) and the smallest gap
                           among them (negative: overlap; NaN: none), at the step's end
    /checkpoints/index, step, time (s), file   coupled checkpoints: the server's file
                           (:mod:`mbs_server.restart`; it holds the worker's ``ref``)

The file is opened in SWMR mode (single writer, multiple readers): rows are appended in
chunks of ``flush_every`` records and flushed, so a reader can follow a running simulation
and, after a crash or ``kill -9`` of either process, the file opens and holds everything up
to the last flush. After a crash of the writer the file still carries HDF5's "open for write"
flag: :func:`open_results` (SWMR read) opens it anyway, and :func:`recover` (``mbs-server
recover FILE``) rewrites it as a clean file that every HDF5 tool opens.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import h5py
import numpy as np

from . import __version__


class _Series:
    """A growing dataset with an in-memory buffer of rows."""

    def __init__(self, group: h5py.Group, name: str, shape: tuple, dtype="f8", unit: str = ""):
        if name in group:  # a resumed run appends to the series it had
            self.ds = group[name]
            self.buf: list = []
            return
        self.ds = group.create_dataset(
            name,
            shape=(0, *shape),
            maxshape=(None, *shape),
            dtype=dtype,
            chunks=(max(1, 4096 // max(1, int(np.prod(shape) or 1))), *shape),
        )
        if unit:
            self.ds.attrs["unit"] = unit
        self.buf = []

    def append(self, row) -> None:
        self.buf.append(row)

    def flush(self) -> None:
        if not self.buf:
            return
        n0 = self.ds.shape[0]
        data = np.asarray(self.buf, dtype=self.ds.dtype)
        self.ds.resize(n0 + len(data), axis=0)
        self.ds[n0:] = data
        self.buf.clear()


class ResultsWriter:
    """Writes one run. Use as a context manager; :meth:`close` flushes and marks completion."""

    def __init__(
        self,
        path: str | Path,
        case: dict,
        system,
        flush_every: int = 100,
        meta: dict | None = None,
        resume_step: int | None = None,
        resume_checkpoint: int | None = None,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_every = flush_every
        self.sys = system
        self.series: dict[str, _Series] = {}
        #: attributes of /coupling written by :meth:`close` (iterations_total, steps)
        self.final_attrs: dict = {}
        if resume_step is not None:
            self._resume(resume_step, resume_checkpoint)
            return
        self.f = h5py.File(self.path, "w", libver="latest")
        a = self.f.attrs
        a["case"] = case.get("_text", "")
        a["case_name"] = case["name"]
        a["fsi_cosim_version"] = __version__
        a["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        a["complete"] = False
        for k, v in (meta or {}).items():
            a[k] = v
        self._layout(create=True)

    def _layout(self, create: bool) -> None:
        """The series of the file (module docstring): created, or opened to append."""
        system = self.sys
        self._add(self.f, "time", (), unit="s")
        self._add(self.f, "step", (), dtype="i8")
        bg = self.f.require_group("bodies")
        for b in system.bodies:
            g = bg.require_group(b.name)
            self._add(g, "q", (b.ndof,), unit="x, y: m; theta: rad")
            self._add(g, "v", (b.ndof,), unit="m/s; rad/s")
            self._add(g, "fsi_force", (2,), unit="N/m")
            self._add(g, "fsi_torque", (), unit="N m/m")
            if create and hasattr(b, "describe"):  # flexible bodies: what rebuilds them
                d = b.describe()
                for k, v in d["attrs"].items():
                    g.attrs[k] = v
                for k, v in d["arrays"].items():
                    g.create_dataset(k, data=np.asarray(v))
                unit = d["attrs"].get("coordinates")
                if unit:
                    self.series[f"bodies/{b.name}/q"].ds.attrs["unit"] = unit
                    self.series[f"bodies/{b.name}/v"].ds.attrs["unit"] = "d/dt of q"
        cg = self.f.require_group("constraints")
        for c in system.constraints:
            self._add(
                cg.require_group(c.name.replace("/", "_")),
                "reaction",
                (c.neq,),
                unit="N/m or N m/m",
            )
        for fe in self._contacts():
            g = self.f.require_group("contact").require_group(fe.name.replace("/", "_"))
            self._add(g, "contacts", (), dtype="i8")
            self._add(g, "min_gap", (), unit="m")
        tg = self.f.require_group("timing")
        for k in ("mbs_s", "wait_s", "worker_fluid_s", "worker_fsi_s"):
            self._add(tg, k, (), unit="s")
        cg = self.f.require_group("coupling")
        self._add(cg, "iterations", (), dtype="i8")
        self._add(cg, "force_residual", ())
        self._add(cg, "displacement_residual", ())
        fg = self.f.require_group("fluid")
        self._add(fg, "snapshot_index", (), dtype="i8")
        self._add(fg, "snapshot_step", (), dtype="i8")
        self._add(fg, "snapshot_time", (), unit="s")
        self._add(fg, "snapshot_file", (), dtype="S1024")
        kg = self.f.require_group("checkpoints")
        self._add(kg, "index", (), dtype="i8")
        self._add(kg, "step", (), dtype="i8")
        self._add(kg, "time", (), unit="s")
        self._add(kg, "file", (), dtype="S1024")
        self.f.swmr_mode = True
        self.records = 0

    def _resume(self, step: int, checkpoint: int | None) -> None:
        """Open the file of an interrupted run to continue after ``step`` (its checkpoint
        ``checkpoint``): rewritten clean first (:func:`recover`), then every series cut back
        to what the run had written up to that step, so that the continued run appends the
        same rows the uninterrupted one would have."""
        recover(self.path)
        self.f = h5py.File(self.path, "r+", libver="latest")
        f = self.f
        keep = int(np.count_nonzero(f["step"][:] <= step))
        snaps = int(np.count_nonzero(f["fluid/snapshot_step"][:] < step))
        cks = 0
        if "checkpoints/index" in f and checkpoint is not None:
            cks = int(np.count_nonzero(f["checkpoints/index"][:] <= checkpoint))
        f.attrs["complete"] = False
        f.attrs["resumed_from_step"] = int(step)

        def cut(name, ds):
            if not isinstance(ds, h5py.Dataset) or ds.maxshape[:1] != (None,):
                return
            if name.startswith("fluid/"):
                ds.resize(min(snaps, ds.shape[0]), axis=0)
            elif name.startswith("checkpoints/"):
                ds.resize(min(cks, ds.shape[0]), axis=0)
            else:
                ds.resize(min(keep, ds.shape[0]), axis=0)

        f.visititems(cut)
        self._layout(create=False)
        self.records = keep

    def checkpoint(self, index: int, step: int, t: float, file: str) -> None:
        """A coupled checkpoint (the server's file; the worker's ``ref`` is inside it),
        flushed with every record before it so that a restart finds the file complete up to
        this step."""
        s = self.series
        s["checkpoints/index"].append(index)
        s["checkpoints/step"].append(step)
        s["checkpoints/time"].append(t)
        s["checkpoints/file"].append(str(file).encode()[:1024])
        self.flush()

    def _contacts(self) -> list:
        """The system's contact elements (those that keep ``stats``)."""
        return [fe for fe in self.sys.force_elements if hasattr(fe, "stats")]

    def _add(self, g, name, shape, dtype="f8", unit=""):
        self.series[f"{g.name}/{name}".lstrip("/")] = _Series(g, name, shape, dtype, unit)

    def snapshot(self, index: int, step: int, t: float, files: list[str]) -> None:
        s = self.series
        s["fluid/snapshot_index"].append(index)
        s["fluid/snapshot_step"].append(step)
        s["fluid/snapshot_time"].append(t)
        s["fluid/snapshot_file"].append(";".join(files).encode()[:1024])

    def record(
        self, step: int, t: float, q, v, lam, fsi_forces, timing: dict, coupling=None
    ) -> None:
        """One row; ``coupling``: (iterations, force residual, displacement residual) of the
        step (None: one iteration, no residual)."""
        s = self.series
        s["time"].append(t)
        s["step"].append(step)
        for b in self.sys.bodies:
            sl = slice(b.offset, b.offset + b.ndof)
            s[f"bodies/{b.name}/q"].append(q[sl])
            s[f"bodies/{b.name}/v"].append(v[sl])
            F, T = fsi_forces.get(b.name, (np.zeros(2), 0.0))
            s[f"bodies/{b.name}/fsi_force"].append(F)
            s[f"bodies/{b.name}/fsi_torque"].append(T)
        for c in self.sys.constraints:
            s[f"constraints/{c.name.replace('/', '_')}/reaction"].append(lam[c.row : c.row + c.neq])
        for fe in self._contacts():  # of the last force evaluation: the step's converged state
            g = f"contact/{fe.name.replace('/', '_')}"
            s[f"{g}/contacts"].append(fe.stats["contacts"])
            gap = fe.stats["min_gap"]
            s[f"{g}/min_gap"].append(gap if np.isfinite(gap) else np.nan)
        for k in ("mbs_s", "wait_s", "worker_fluid_s", "worker_fsi_s"):
            s[f"timing/{k}"].append(timing.get(k, np.nan))
        it, rf, ru = coupling if coupling is not None else (1, np.nan, np.nan)
        s["coupling/iterations"].append(it)
        s["coupling/force_residual"].append(rf)
        s["coupling/displacement_residual"].append(ru)
        self.records += 1
        if self.records % self.flush_every == 0:
            self.flush()

    def flush(self) -> None:
        for ser in self.series.values():
            ser.flush()
        self.f.flush()

    def close(self, complete: bool) -> None:
        if not self.f.id.valid:
            return
        self.flush()
        self.f.close()
        if complete or self.final_attrs:  # attributes cannot change under SWMR: reopen
            with h5py.File(self.path, "r+", libver="latest") as f:
                if complete:
                    f.attrs["complete"] = True
                cg = f.require_group("coupling")
                for k, v in self.final_attrs.items():
                    cg.attrs[k] = v


def open_results(path: str | Path) -> h5py.File:
    """Open a results file for reading, also while it is written or after a crash."""
    return h5py.File(path, "r", libver="latest", swmr=True)


def recover(path: str | Path) -> int:
    """Rewrite a results file left by a crashed writer as a clean file; returns its records."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".recovering")
    with open_results(path) as src, h5py.File(tmp, "w", libver="latest") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        for name in src:
            src.copy(src[name], dst, name=name)
        n = int(src["time"].shape[0]) if "time" in src else 0
    tmp.replace(path)
    return n
