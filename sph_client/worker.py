"""The SPH fluid as a protocol worker (:class:`protocol.roles.WorkerHandler`).

SETUP builds the fluid from ``fluid`` (the map of :mod:`sph_client.config`, ``model: sph``) and
the moving surfaces from the arrays ``x``, ``v``, ``segments``; closed surfaces are solids (no
particles inside). The coupling step is the server's ``dt`` when it is > 0, otherwise the
fluid's stable step; a coupling step longer than the stable step is split into n equal fluid
sub-steps (the protocol leaves the motion within a step to the worker): the surface nodes
move linearly from their state at t_n to that of the STEP at t_{n+1}, sub-step k seeing the
state at t_n + k dt / n.

Each coupling step:

* :meth:`prepare_step` (right after FORCES, while the server integrates): the fluid-only first
  part of the first sub-step;
* :meth:`step`: the moving surfaces' force fields and the last kick of the first sub-step,
  then the remaining sub-steps whole. FORCES ``f`` is the mean of the nodal counterforces over
  the sub-steps (the impulse over the coupling step divided by dt), and ``dfdv`` its exact
  derivative with respect to the node velocities at t_{n+1} (sub-step k contributing k/n of
  its blocks, through the linear interpolation), particle velocities held fixed.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time

import numpy as np

from protocol.codec import Msg
from protocol.errors import SetupError, SolverFailure
from protocol.roles import WorkerHandler
from protocol.schema import ErrorCode

from . import __version__, config

# numba, h5py and the compiled kernels load on first use (in setup), so that choosing
# another fluid model, or only asking for --help, stays fast

log = logging.getLogger("sph_client.worker")


class SPHWorker(WorkerHandler):
    """Weakly compressible SPH with surface force fields (the ``sph`` fluid model)."""

    name = "fsi-cosim sph"
    impl_version = __version__
    capabilities = ("linearization", "snapshot", "checkpoint")

    def __init__(self, outdir: str | None = None):
        self.outdir = outdir
        self.model = None  # FluidModel
        self.n_sub = 1
        self.dt = 0.0
        self.step_done = 0
        self.X0 = self.V0 = None
        #: the surfaces of the first SETUP (m, m/s): the reference configuration in which the
        #: dummy particles of closed surfaces were placed (a restart places them the same way)
        self.Xref = self.Vref = None
        self.writer = None  # SnapshotWriter
        self.t_fluid = 0.0
        self._trc_lin = None  # the traction correction's dfdv blocks (constant)
        self._merge = None  # (keys, unique keys, inverse) of the last dfdv merge

    # -- SETUP --------------------------------------------------------------------------------
    def setup(self, msg: Msg) -> dict:
        from .model import FluidModel

        cfg = config.parse(msg["fluid"])
        self._trc_lin = self._merge = None  # belong to the model made below
        x = np.array(msg["x"], float)
        v = np.array(msg["v"], float)
        seg = np.array(msg["segments"], np.int64).reshape(-1, 2)
        offs = np.asarray(msg["node_offsets"], np.int64)
        closed = np.zeros(len(seg), bool)
        for k, s in enumerate(msg["surfaces"]):
            if isinstance(s, dict) and s.get("closed"):
                lo, hi = offs[k], offs[k + 1]
                closed |= (seg[:, 0] >= lo) & (seg[:, 0] < hi)
        state = None
        xr, vr = x, v
        if "restart" in msg.fields:
            state, x, v, xr, vr = self._read_checkpoint(msg["restart"], len(x))
        try:
            self.model = FluidModel(cfg, xr, vr, seg, closed, state=state)
        except ValueError as exc:
            raise SetupError(f"SETUP fluid cannot be built: {exc}") from None
        m = self.model
        dt_c = float(msg["dt"])
        if dt_c > 0:
            self.n_sub = max(1, math.ceil(dt_c / m.dt * (1.0 - 1e-9)))
            self.dt = dt_c
        else:
            self.n_sub = 1
            self.dt = m.dt
        m.integrator.dt = self.dt / self.n_sub
        self.X0, self.V0 = x, v
        self.Xref, self.Vref = xr.copy(), vr.copy()
        if state is not None:
            self.step_done = state["step"]
            if m.solids is not None:
                # the dummies of the reference configuration, moved to the checkpoint's state
                # (also the velocity the next step's dummy acceleration starts from)
                m.solids.set_state(x, v)
        info = m.info()
        info.update(substeps=self.n_sub, fluid_dt=self.dt / self.n_sub)
        log.info("sph: %d particles, coupling dt %.3g s in %d sub-steps", m.n_particles,
                 self.dt, self.n_sub)
        return {"dt": self.dt, "dt_stable": m.dt_stable, "n_particles": m.n_particles,
                "step": self.step_done, "info": info}

    # -- stepping -----------------------------------------------------------------------------
    def prepare_step(self) -> None:
        it = self.model.integrator if self.model is not None else None
        if it is None or it._half_done:
            return
        t0 = time.perf_counter()
        it.first_half()
        self.t_fluid = time.perf_counter() - t0

    def step(self, msg: Msg) -> dict:
        m = self.model
        it = m.integrator
        X1 = np.asarray(msg["x"], float)
        V1 = np.asarray(msg["v"], float)
        surf = m.surfaces
        sol = m.solids
        trc = m.traction
        lin = bool(msg.get("linearization"))
        f = np.zeros((2, len(X1)))
        mom = np.zeros((3, surf.seg.shape[0])) if surf is not None else None
        dsol = None
        t_fluid = self.t_fluid
        t0 = time.perf_counter()
        dts = self.dt / self.n_sub
        try:
            for k in range(1, self.n_sub + 1):
                if k > 1:
                    t1 = time.perf_counter()
                    it.first_half()
                    t_fluid += time.perf_counter() - t1
                w = k / self.n_sub
                Xk = self.X0 + w * (X1 - self.X0)
                Vk = self.V0 + w * (V1 - self.V0)
                if surf is not None:
                    surf.set_state(Xk, Vk)
                if sol is not None:
                    sol.set_state(Xk, Vk, dts)
                    m.guard.set_state(Xk, Vk)
                it.second_half()
                if surf is not None:
                    f += surf.f
                    mom += w * surf.mom
                if trc is not None:
                    f += trc.forces(Vk).T
                if sol is not None:
                    f += sol.f + m.guard.f
                    if lin:
                        d = sol.node_damping() * w
                        dsol = d if dsol is None else dsol + d
        except FloatingPointError as exc:
            raise SolverFailure(f"the SPH fluid blew up at step {msg['step']}: {exc}") from None
        t_fsi = time.perf_counter() - t0 - (t_fluid - self.t_fluid)
        self.t_fluid = 0.0
        f /= self.n_sub
        self.X0, self.V0 = X1.copy(), V1.copy()
        self.step_done = int(msg["step"])
        out = {"f": np.ascontiguousarray(f.T),
               "fields": {"wall_fluid_s": t_fluid, "wall_fsi_s": max(t_fsi, 0.0)}}
        if lin:
            out.update(self._linearization(len(X1), mom, dsol))
        return out

    def _linearization(self, nn: int, mom, dsol) -> dict:
        """FORCES dfdv: the force fields' blocks (moments ``mom`` summed over the sub-steps)
        and the dummy solids' (``dsol``, dense (2 nn, 2 nn), summed), each divided by the
        number of sub-steps; blocks of the same node pair added."""
        surf = self.model.surfaces
        parts = []
        if surf is not None:
            surf.mom[...] = mom / self.n_sub
            parts.append(surf.linearization())
        trc = self.model.traction
        if trc is not None:  # sub-step k sees V0 + (k/n) (V1 - V0): mean weight (n + 1) / 2n
            if self._trc_lin is None:
                self._trc_lin = trc.linearization()
            r, c, b = self._trc_lin
            parts.append((r, c, b * (self.n_sub + 1) / (2.0 * self.n_sub)))
        if dsol is not None:
            blk = (dsol / self.n_sub).reshape(nn, 2, nn, 2).transpose(0, 2, 1, 3)
            r, c = np.nonzero(np.abs(blk).sum(axis=(2, 3)) > 0)
            parts.append((r.astype(np.int32), c.astype(np.int32), blk[r, c]))
        if not parts:
            return {"dfdv_rows": np.zeros(0, np.int32), "dfdv_cols": np.zeros(0, np.int32),
                    "dfdv": np.zeros((0, 2, 2))}
        rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
        cols = np.concatenate([p[1] for p in parts]).astype(np.int64)
        blocks = np.concatenate([p[2] for p in parts])
        if len(parts) > 1:  # one block per node pair
            key = rows * nn + cols
            mg = self._merge  # the pattern rarely changes: merge it once
            if mg is None or mg[0].shape != key.shape or not np.array_equal(mg[0], key):
                uk, inv = np.unique(key, return_inverse=True)
                self._merge = mg = (key, uk, inv)
            _, uk, inv = mg
            b4 = blocks.reshape(-1, 4)
            acc = np.empty((len(uk), 4))
            for j in range(4):
                acc[:, j] = np.bincount(inv, weights=b4[:, j], minlength=len(uk))
            rows, cols, blocks = uk // nn, uk % nn, acc.reshape(-1, 2, 2)
        return {"dfdv_rows": rows.astype(np.int32), "dfdv_cols": cols.astype(np.int32),
                "dfdv": np.ascontiguousarray(blocks)}

    # -- outputs ------------------------------------------------------------------------------
    def snapshot(self, msg: Msg):
        o = self.model.integrator.ordered()
        files = []
        if self.outdir:
            if self.writer is None:
                from .snapshot import SnapshotWriter

                self.writer = SnapshotWriter(self.outdir)
            files = self.writer.write(msg["index"], msg["step"], msg["t"], o)
        arrays = {}
        if msg.get("inline"):
            arrays = {k: o[k] for k in ("x", "v", "rho", "p")}
        return files, arrays

    def checkpoint(self, msg: Msg):
        it = self.model.integrator
        st = it.completed_state()
        d = self.outdir or "."
        os.makedirs(d, exist_ok=True)
        path = os.path.abspath(os.path.join(d, f"sph_checkpoint_{msg['index']:05d}.npz"))
        meta = {"step": self.step_done, "t": float(msg["t"]), "fluid_steps": it.steps,
                "n": it.n, "dt": self.dt, "n_sub": self.n_sub}
        np.savez(path, meta=json.dumps(meta), X0=self.X0, V0=self.V0, Xref=self.Xref,
                 Vref=self.Vref, **st)
        return path, os.path.getsize(path)

    def _read_checkpoint(self, ref: str, n_nodes: int):
        """The particle state, the surface state (X0, V0) and the reference surfaces (Xref,
        Vref) saved by :meth:`checkpoint`."""
        try:
            with np.load(ref) as z:
                meta = json.loads(str(z["meta"]))
                st = {k: z[k] for k in ("x", "v", "a", "rho", "drho", "m", "ids")}
                if "gs" in z:
                    st["gs"] = z["gs"]
                X0, V0 = z["X0"], z["V0"]
                # checkpoints before the reference was saved: the dummies are placed anew
                Xr, Vr = (z["Xref"], z["Vref"]) if "Xref" in z else (X0, V0)
        except (OSError, ValueError, KeyError) as exc:
            raise SetupError(f"SETUP 'restart' {ref!r} cannot be read: {exc}",
                             field="restart") from None
        if len(X0) != n_nodes:
            raise SetupError(f"SETUP 'restart' {ref!r} holds {len(X0)} surface nodes; this "
                             f"case has {n_nodes}", ErrorCode.BAD_SETUP, field="restart")
        st.update(t=meta["t"], steps=meta["fluid_steps"], step=int(meta["step"]))
        return st, X0, V0, Xr, Vr

    def close(self) -> None:
        self.model = None
