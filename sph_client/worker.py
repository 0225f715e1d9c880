"""The SPH fluid as a protocol worker (:class:`protocol.worker_session.WorkerHandler`).

SETUP builds the fluid from ``fluid`` (the map of :mod:`sph_client.config`, ``model: sph``) and
the moving surfaces from the arrays ``x``, ``v``, ``segments``; closed surfaces are solids (no
particles inside). The coupling step is the server's ``dt`` when it is > 0, otherwise SETUP's
``substeps`` (k, default 1) times the fluid's stable step. A coupling step is split into n
equal fluid sub-steps, n the smallest multiple of k for which none is longer than the stable
step (SPEC 6.5, capability ``subcycling``): the surface nodes move linearly from their state
at t_n to that of the STEP at t_{n+1}, sub-step j seeing the state at t_n + j dt / n.

Each coupling step:

* :meth:`prepare_step` (right after FORCES, while the server integrates): the fluid-only first
  part of the first sub-step;
* :meth:`step`: the moving surfaces' force fields and the last kick of the first sub-step,
  then the remaining sub-steps whole. FORCES ``f`` is the mean of the nodal counterforces over
  the sub-steps (the impulse over the coupling step divided by dt), and ``dfdv`` its exact
  derivative with respect to the node velocities at t_{n+1} (sub-step k contributing k/n of
  its blocks, through the linear interpolation), particle velocities held fixed.

With ``rollback`` (implicit coupling, :mod:`sph_client.rollback`) a STEP with ``redo`` runs
only the second half of a one-sub-step coupling step again, from the state kept after the
first half; with n > 1 sub-steps it repeats the whole step from its start.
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
from protocol.schema import ErrorCode
from protocol.worker_session import WorkerHandler

from . import __version__, config
from .free_surface import FreeSurfaceTerms

# numba, h5py and the compiled kernels load on first use (in setup), so that choosing
# another fluid model, or only asking for --help, stays fast

log = logging.getLogger("sph_client.worker")


class SPHWorker(WorkerHandler):
    """Weakly compressible SPH with surface force fields (the ``sph`` fluid model)."""

    name = "fsi-cosim sph"
    impl_version = __version__
    capabilities = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")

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
        self.restarted = False  # SETUP had 'restart': snapshots append to the run's file
        self.t_fluid = 0.0
        self._lin = None  # the fixed dfdv pattern (see _fixed_pattern), per model
        self._dsol = None  # the dummy solids' dfdv blocks of a step (see _solid_blocks)
        #: one sub-step without dummy solids takes the compiled path (off: the general one)
        self.fused = True
        self._kernel = None  # boundaries.traction.forces_and_dfdv, loaded with the model
        self.containment = None  # snapshot.Containment: the leak check of each snapshot
        self._start = None  # rollback.StepStart ('rollback', SPEC 21), made when first used

    # -- SETUP --------------------------------------------------------------------------------
    def setup(self, msg: Msg) -> dict:
        from .boundaries.traction import forces_and_dfdv
        from .model import FluidModel

        self._kernel = forces_and_dfdv

        cfg = config.parse(msg["fluid"])
        self._lin = self._dsol = None  # belong to the model made below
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
        self.restarted = "restart" in msg.fields
        if self.restarted:
            state, x, v, xr, vr = self._read_checkpoint(msg["restart"], len(x))
        try:
            self.model = FluidModel(cfg, xr, vr, seg, closed, state=state)
        except ValueError as exc:
            raise SetupError(f"SETUP fluid cannot be built: {exc}") from None
        m = self.model
        # free-surface terms (delta_sph, wall_slip, hydrostatic masses; docs/sph.md)
        self.free = FreeSurfaceTerms(m)
        dt_c, k = float(msg["dt"]), int(msg["substeps"])
        if dt_c > 0:  # n sub-steps, a multiple of k, none longer than the stable step
            self.n_sub = k * max(1, math.ceil(dt_c / (k * m.dt) * (1.0 - 1e-9)))
            self.dt = dt_c
        else:  # k stable steps per coupling step
            self.n_sub = k
            self.dt = k * m.dt
        m.integrator.dt = self.dt / self.n_sub
        self.X0, self.V0 = x, v
        self.Xref, self.Vref = xr.copy(), vr.copy()
        from .snapshot import Containment

        names = np.array(["surface"] * len(seg), object)
        for k, s in enumerate(msg["surfaces"]):
            if isinstance(s, dict):
                lo, hi = offs[k], offs[k + 1]
                names[(seg[:, 0] >= lo) & (seg[:, 0] < hi)] = s.get("body", s.get("name", k))
        self.containment = Containment(cfg, m.integrator.ordered()["x"], seg, closed, names)
        if state is not None:
            self.step_done = state["step"]
            if m.solids is not None:
                # the dummies of the reference configuration, moved to the checkpoint's state
                # (also the velocity the next step's dummy acceleration starts from)
                m.solids.set_state(x, v)
        info = m.info()
        info.update(
            substeps=self.n_sub,
            fluid_dt=self.dt / self.n_sub,
            viscosity_solver=cfg.viscosity_solver,
        )
        log.info(
            "sph: %d particles, coupling dt %.3g s in %d sub-steps",
            m.n_particles,
            self.dt,
            self.n_sub,
        )
        return {
            "dt": self.dt,
            "dt_stable": m.dt_stable,
            "n_particles": m.n_particles,
            "step": self.step_done,
            "info": info,
        }

    # -- stepping -----------------------------------------------------------------------------
    def prepare_step(self) -> None:
        it = self.model.integrator if self.model is not None else None
        if it is None or it._half_done:
            return
        t0 = time.perf_counter()
        it.first_half()
        self.free.after_rates()
        self.t_fluid = time.perf_counter() - t0
        if self._start is not None:  # 'rollback': a redo starts from here (sph_client.rollback)
            self._start.after_first_half(self)

    def step(self, msg: Msg) -> dict:
        m = self.model
        it = m.integrator
        X1 = np.asarray(msg["x"], float)
        V1 = np.asarray(msg["v"], float)
        surf = m.surfaces
        sol = m.solids
        trc = m.traction
        lin = bool(msg.get("linearization"))
        n = self.n_sub
        if n == 1 and sol is None and self.fused:
            return self._step_fused(msg, X1, V1, lin)
        f = mom = dsol = None  # summed over the sub-steps: f (nodes, 2), surf.mom, dsol
        t_fluid = self.t_fluid
        t0 = time.perf_counter()
        try:
            for k in range(1, n + 1):
                if k > 1:
                    t1 = time.perf_counter()
                    it.first_half()
                    self.free.after_rates()
                    t_fluid += time.perf_counter() - t1
                if k < n:
                    w = k / n
                    Xk = self.X0 + w * (X1 - self.X0)
                    Vk = self.V0 + w * (V1 - self.V0)
                else:  # the last sub-step sees the server's state itself
                    w, Xk, Vk = 1.0, X1, V1
                if surf is not None:
                    surf.set_state(Xk, Vk)
                if sol is not None:
                    sol.set_state(Xk, Vk, self.dt / n)
                    m.guard.set_state(Xk, Vk)
                it.second_half()
                if surf is not None:
                    f = _accumulate(f, surf.f.T)
                    if lin:
                        mom = surf.mom if n == 1 else _accumulate(mom, w * surf.mom)
                if trc is not None:
                    f = _accumulate(f, trc.forces(Vk))
                if sol is not None:
                    f = _accumulate(f, (sol.f + m.guard.f).T)
                    if lin:
                        dsol = self._solid_blocks()
                        sol.damping_into(dsol, w, add=k > 1)
        except FloatingPointError as exc:
            raise SolverFailure(f"the SPH fluid blew up at step {msg['step']}: {exc}") from None
        t_fsi = time.perf_counter() - t0 - (t_fluid - self.t_fluid)
        self.t_fluid = 0.0
        if f is None:
            f = np.zeros((len(X1), 2))
        elif n > 1:
            f /= n
        # message arrays are read-only views that stay valid while referenced: no copies
        self.X0, self.V0 = X1, V1
        self.step_done = int(msg["step"])
        out = {"f": f, "fields": {"wall_fluid_s": t_fluid, "wall_fsi_s": max(t_fsi, 0.0)}}
        if lin:
            out.update(self._linearization(len(X1), mom, dsol))
        return out

    def _step_fused(self, msg: Msg, X1, V1, lin: bool) -> dict:
        """:meth:`step` for one sub-step without dummy solids (the common case): the nodal
        forces and the dfdv come from one compiled call, the same numbers in the same order
        of additions as the general path (tested bit for bit)."""
        m = self.model
        surf, trc = m.surfaces, m.traction
        t0 = time.perf_counter()
        if surf is not None:
            surf.set_state(X1, V1)
        try:
            m.integrator.second_half()
        except FloatingPointError as exc:
            raise SolverFailure(f"the SPH fluid blew up at step {msg['step']}: {exc}") from None
        nn = len(X1)
        if self._lin is None:
            self._lin = self._fixed_pattern(nn)
        rows, cols, where, base = self._lin
        f = np.empty((nn, 2))
        blocks = base.copy() if lin else base[:0]
        self._kernel(
            surf.f if surf is not None else _EMPTY2,
            surf.mom if surf is not None else _EMPTY2,
            where if where is not None else _EMPTYI,
            trc.a if trc is not None else _EMPTYI,
            trc.b if trc is not None else _EMPTYI,
            trc.coef if trc is not None else _EMPTY,
            V1,
            f,
            blocks,
            lin,
            surf is not None,
        )
        t_fsi = time.perf_counter() - t0
        t_fluid, self.t_fluid = self.t_fluid, 0.0
        self.X0, self.V0 = X1, V1
        self.step_done = int(msg["step"])
        out = {"f": f, "fields": {"wall_fluid_s": t_fluid, "wall_fsi_s": t_fsi}}
        if lin:
            out.update(dfdv_rows=rows, dfdv_cols=cols, dfdv=blocks)
        return out

    def _linearization(self, nn: int, mom, dsol) -> dict:
        """FORCES dfdv: the force fields' blocks (``mom``, the surface moments summed over the
        sub-steps), the traction correction's (constant) and the dummy solids' (``dsol``,
        their blocks of :meth:`_solid_blocks`, summed), each divided by the number of
        sub-steps; blocks of the same node pair added. The pattern is fixed: it is merged
        once, and each step only adds the values into it."""
        n = self.n_sub
        if mom is not None and n > 1:
            mom = mom / n
        if self._lin is None:
            self._lin = self._fixed_pattern(nn, solids=dsol is not None)
        rows, cols, where, base = self._lin[:4]
        blocks = base.copy()
        if where is not None:
            s = np.bincount(
                where, self.model.surfaces.linearization_scalars(mom), minlength=len(rows)
            )
            blocks[:, 0, 0] += s
            blocks[:, 1, 1] += s
        if dsol is not None:  # the solids' pattern has no repeated pair: a plain indexed add
            blocks[self._lin[4]] += dsol / n
        return {"dfdv_rows": rows, "dfdv_cols": cols, "dfdv": blocks}

    def _solid_blocks(self) -> np.ndarray:
        """The dummy solids' dfdv blocks of this step, summed over its sub-steps (a buffer
        allocated at the first step)."""
        if self._dsol is None:
            self._dsol = np.empty((len(self.model.solids.damping_pattern()[0]), 2, 2))
        return self._dsol

    def _traction_blocks(self):
        """The traction correction's dfdv blocks, weighted for the sub-steps: sub-step k sees
        V0 + (k/n) (V1 - V0), so the mean weight is (n + 1) / 2n."""
        r, c, b = self.model.traction.linearization()
        return r, c, b * ((self.n_sub + 1) / (2.0 * self.n_sub))

    def _fixed_pattern(self, nn: int, solids: bool = False):
        """(rows, cols, where, base) of the FORCES dfdv: the merged pattern, the merged index
        of each force-field block (None without moving surfaces) and the constant part (the
        traction correction's blocks), merged; with ``solids`` also the merged index of
        each dummy-solid block (:meth:`DummySolids.damping_pattern`), fifth. The pattern is
        fixed for the run: it is merged once, and each step only adds values into it."""
        surf, trc = self.model.surfaces, self.model.traction
        rs, cs = [], []
        if surf is not None:
            r, c = surf.linearization_pattern()
            rs.append(r)
            cs.append(c)
        if trc is not None:
            rt, ct, bt = self._traction_blocks()
            rs.append(rt)
            cs.append(ct)
        if solids:
            r, c = self.model.solids.damping_pattern()
            rs.append(r)
            cs.append(c)
        rows, cols, where = _merge_pattern(rs, cs, nn)
        base = np.zeros((len(rows), 2, 2))
        if trc is not None:
            _scatter_blocks(base, where[1 if surf is not None else 0], bt)
        out = (rows, cols, (where[0] if surf is not None else None), base)
        return out + (where[-1],) if solids else out

    # -- rollback (FSIC 1.2, sph_client.rollback) ------------------------------------------
    def save_step_start(self, msg: Msg) -> None:
        if self._start is None:
            from .rollback import StepStart

            self._start = StepStart()
        self._start.save(self)

    def restore_step_start(self, msg: Msg) -> None:
        if self._start is None:
            raise RuntimeError("rollback without a saved step start")
        self._start.restore(self)

    # -- outputs ------------------------------------------------------------------------------
    def snapshot(self, msg: Msg):
        from .snapshot import LeakError

        o = self.model.integrator.ordered()
        try:  # no particle lost or leaked through a wall (docs/sph.md, "Injection")
            self.containment.check(o["x"], float(msg["t"]), self.X0)
        except LeakError as exc:
            raise SolverFailure(f"SPH particles leaked: {exc}") from None
        files = []
        if self.outdir:
            if self.writer is None:
                from .snapshot import SnapshotWriter

                self.writer = SnapshotWriter(self.outdir, resume=self.restarted)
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
        meta = {
            "step": self.step_done,
            "t": float(msg["t"]),
            "fluid_steps": it.steps,
            "n": it.n,
            "dt": self.dt,
            "n_sub": self.n_sub,
        }
        np.savez(
            path,
            meta=json.dumps(meta),
            X0=self.X0,
            V0=self.V0,
            Xref=self.Xref,
            Vref=self.Vref,
            **st,
        )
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
            raise SetupError(
                f"SETUP 'restart' {ref!r} cannot be read: {exc}", field="restart"
            ) from None
        if len(X0) != n_nodes:
            raise SetupError(
                f"SETUP 'restart' {ref!r} holds {len(X0)} surface nodes; this case has {n_nodes}",
                ErrorCode.BAD_SETUP,
                field="restart",
            )
        st.update(t=meta["t"], steps=meta["fluid_steps"], step=int(meta["step"]))
        return st, X0, V0, Xr, Vr

    def close(self) -> None:
        self.model = None


_EMPTY = np.zeros(0)
_EMPTY2 = np.zeros((0, 0))
_EMPTYI = np.zeros(0, np.int64)


def _accumulate(acc, x):
    """``acc + x``, in place after the first term (a C-contiguous copy of ``x``)."""
    if acc is None:
        return np.array(x, order="C")
    acc += x
    return acc


def _scatter_blocks(acc, idx, blocks) -> None:
    """acc[idx[k]] += blocks[k] for the (K, 2, 2) ``blocks`` (repeated indices summed)."""
    a4, b4 = acc.reshape(-1, 4), blocks.reshape(-1, 4)
    for j in range(4):
        a4[:, j] += np.bincount(idx, b4[:, j], minlength=len(a4))


def _merge_pattern(rows: list, cols: list, nn: int):
    """Merge block patterns: the unique (row, col) pairs (int32, sorted by row, then column)
    and, for each input pattern, the index of each of its blocks among them."""
    if not rows:
        return np.zeros(0, np.int32), np.zeros(0, np.int32), []
    key = np.concatenate(
        [np.asarray(r, np.int64) * nn + c for r, c in zip(rows, cols, strict=True)]
    )
    uk, inv = np.unique(key, return_inverse=True)
    bounds = np.cumsum([0] + [len(r) for r in rows])
    where = [inv[bounds[i] : bounds[i + 1]] for i in range(len(rows))]
    return (uk // nn).astype(np.int32), (uk % nn).astype(np.int32), where
