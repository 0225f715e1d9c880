"""The lattice Boltzmann fluid as a protocol worker (a ``WorkerHandler``, protocol.worker_session).

SETUP builds the lattice from ``fluid`` (the ``lbm`` map of :mod:`lbm_worker.config`) and the
immersed solids from the closed surfaces (``x``, ``segments``, ``node_offsets``,
``surfaces``). Open surfaces are refused: on the lattice a wall is a side of the box.

Time steps. The largest LB step ``dt_max`` follows from ``tau`` (or ``fluid.dt``). Let k be
SETUP's ``substeps``, doubled when it is odd (``fluid.even_substeps``, the default: see
below). When SETUP's ``dt`` is > 0 the coupling step is the server's, split into n equal LB
steps (n a multiple of k, large enough that dt / n <= dt_max; tau is lowered to match the
shorter step); when it is 0 the worker chooses k LB steps of ``dt_max`` per coupling step
(READY ``dt`` = k dt_max).

Why even: in a fully covered cell Holdych's operator (B = 1) sends every population back
where it came from with the solid's equilibrium added, so the deviation of the virtual fluid
inside a body from the body's motion flips sign every LB step and is never damped. Its force
alternates from step to step; a body force averaged over an even number of LB steps does not
contain it (the average over two steps of the interior cells is exactly minus the change of
the virtual fluid's momentum, rho0 V dU). Coupled every LB step, a neutrally buoyant free cell
was unstable even with the linearisation below (the alternating mode is a memory of the
fluid that no d f / d v can express); coupled every second LB step it is stable.

Within a coupling step the surface nodes move linearly from the previous STEP's state to the
new one (SPEC 6.5), LB step k seeing the state at t_n + k dt / n.

Forces. Each LB step the solid operator's momentum exchange of every covered cell is the
force on the solid (eq. 14); the cell forces of a body are lumped onto its nodes by the
transpose of the affine velocity fit (:mod:`lbm_worker.geometry`), so that the nodal forces'
resultant and torque about any point equal eq. 14's (``fit_radius`` > 0: a local affine fit
at each cell, for bodies that bend). FORCES ``f`` is the mean over the
coupling step's LB steps (SPEC 6.5). The force of a cell is affine in the solid velocity,
d F_n / d u_s = -2 B_n rho0 dx^2 / dt (per unit depth), so the linearisation ``dfdv`` is
(1/n) sum_k (k/n) P_k^T D_k P_k (SPEC 6.5), P_k the affine fit of LB step k: each LB step's
derivative with the populations that step starts from (exact for n = 1; it leaves out how an
earlier sub-step's change of the populations changes a later one's force). This added damping
keeps a light or neutrally buoyant free body stable in the server's implicit step.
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

log = logging.getLogger("lbm_worker.worker")


def polygon_order(seg: np.ndarray, lo: int, hi: int, name: str) -> np.ndarray:
    """Global node indices of surface [lo, hi) in the order of its closed segment loop."""
    s = seg[(seg[:, 0] >= lo) & (seg[:, 0] < hi)]
    n = hi - lo
    nxt = {}
    for a, b in s:
        if not (lo <= b < hi) or a in nxt:
            raise SetupError(
                f"SETUP surface {name!r}: segments do not form one closed loop "
                f"over its nodes {lo}..{hi - 1}",
                field="segments",
            )
        nxt[int(a)] = int(b)
    if len(nxt) != n:
        raise SetupError(
            f"SETUP surface {name!r} is closed but has {len(nxt)} segments for "
            f"{n} nodes (a closed polygon has one per node)",
            field="segments",
        )
    order = [lo]
    while len(order) < n:
        order.append(nxt[order[-1]])
    if len(set(order)) != n or nxt[order[-1]] != lo:
        raise SetupError(
            f"SETUP surface {name!r}: segments do not form one closed loop", field="segments"
        )
    return np.array(order, np.int64)


class LBMWorker(WorkerHandler):
    """Immersed-boundary lattice Boltzmann (the ``lbm`` fluid model)."""

    name = "fsi-cosim lbm"
    impl_version = __version__
    capabilities = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")

    def __init__(self, outdir: str | None = None):
        self.outdir = outdir
        self.lat = None
        self.bodies = []
        self.n_sub = 1
        self.dt = 0.0
        self.step_done = 0
        self.X0 = self.V0 = None
        self.n_nodes = 0
        self._unchecked = 0
        self._merged = None
        #: FSIC 1.2 'rollback': the populations at the start of the step (allocated once),
        #: and the LB step count, surface state and step number then
        self._f_start = None
        self._start = None

    # -- SETUP --------------------------------------------------------------------------------
    def setup(self, msg: Msg) -> dict:
        from fsi_common.numba_setup import THREADING_LAYER

        from .lattice import Body, Lattice

        cfg = config.parse(msg["fluid"])
        x = np.array(msg["x"], float).reshape(-1, 2)
        v = np.array(msg["v"], float).reshape(-1, 2)
        seg = np.array(msg["segments"], np.int64).reshape(-1, 2)
        offs = np.asarray(msg["node_offsets"], np.int64)
        self.n_nodes = len(x)
        self.bodies = []
        for k, s in enumerate(msg["surfaces"]):
            name = str(s.get("name", k)) if isinstance(s, dict) else str(k)
            lo, hi = int(offs[k]), int(offs[k + 1])
            if hi == lo:
                continue
            if not (isinstance(s, dict) and s.get("closed")):
                raise SetupError(
                    f"SETUP surface {name!r} is open: the lbm model immerses "
                    "closed surfaces (solid bodies) only; walls are the sides of "
                    "the lattice box",
                    ErrorCode.UNSUPPORTED,
                    field="surfaces",
                )
            if hi - lo < 3:
                raise SetupError(
                    f"SETUP surface {name!r} has {hi - lo} nodes; a closed "
                    "polygon needs at least 3",
                    field="surfaces",
                )
            self.bodies.append(Body(name, polygon_order(seg, lo, hi, name), cfg.fit_radius))
        k_sub = int(msg["substeps"])
        if cfg.even_substeps and k_sub % 2:
            k_sub *= 2
        dt_c = float(msg["dt"])
        if dt_c > 0:
            per = max(1, math.ceil(dt_c / k_sub / cfg.dt_max * (1.0 - 1e-9)))
            self.n_sub = k_sub * per
            self.dt = dt_c
        else:
            self.n_sub = k_sub
            self.dt = k_sub * cfg.dt_max
        dt_lb = self.dt / self.n_sub
        tau = 0.5 + 3.0 * cfg.nu * dt_lb / cfg.dx**2
        if tau - 0.5 < 1e-3:
            raise SetupError(
                f"SETUP 'dt' {dt_c!r} s split into {self.n_sub} LB steps gives "
                f"tau = {tau:.6g}, too close to 1/2 for a stable BGK fluid; use a "
                f"coupling step near a multiple of {cfg.dt_max:.4g} s",
                field="dt",
            )
        config.check_mach(cfg, dt_lb)
        state = None
        if "restart" in msg.fields:
            state, x, v = self._read_checkpoint(msg["restart"], len(x), cfg)
        self.lat = Lattice(cfg, dt_lb, state=state)
        self.X0, self.V0 = x, v
        self._apply_solids(x, v)
        if state is None:
            self.lat.impose_solid_velocity(self._merged[5])
        info = {
            "model": "lbm",
            "nx": cfg.nx,
            "ny": cfg.ny,
            "tau": self.lat.tau,
            "lb_dt": dt_lb,
            "substeps": self.n_sub,
            "threads": self.lat.threads,
            "threading_layer": THREADING_LAYER,
            "psc_weighting": cfg.psc_weighting,
            "bodies": [b.name for b in self.bodies],
        }
        log.info(
            "lbm: %d x %d cells, tau %.4g, coupling dt %.3g s in %d LB steps",
            cfg.nx,
            cfg.ny,
            self.lat.tau,
            self.dt,
            self.n_sub,
        )
        return {
            "dt": self.dt,
            "dt_stable": cfg.dt_max,
            "n_particles": self.lat.n_cells,
            "step": self.step_done,
            "info": info,
        }

    # -- solids -------------------------------------------------------------------------------
    def _apply_solids(self, x: np.ndarray, v: np.ndarray) -> None:
        """Geometry (when it moved) and solid velocities of every body, into the lattice."""
        lat = self.lat
        moved = False
        for b in self.bodies:
            before = b.cells
            b.update(lat, x)
            moved |= b.cells is not before
        if moved or self._merged is None:
            self._merged = self._merge()
        cj, ci, B, owner, phis, eps = self._merged
        us = np.empty((len(cj), 2))
        for k, b in enumerate(self.bodies):
            A = b.map.velocity_coeffs(v[b.nodes])
            us[owner == k] = phis[k] @ A
        lat.set_solids(cj, ci, eps, B, us)

    def _merge(self):
        """One list of immersed cells over all bodies. A cell covered by two bodies (rare:
        bodies within a cell of each other) gets the summed fraction (at most 1) and belongs
        to the body covering more of it."""
        lat = self.lat
        if not self.bodies:
            z = np.zeros(0, np.int64)
            return z, z, np.zeros(0), z, [], np.zeros(0)
        if len(self.bodies) == 1:  # one body: its cells are distinct
            j, i, eps, centres = self.bodies[0].cells
            eps = np.minimum(eps, 1.0)
            return (
                j,
                i,
                lat.weighting(eps),
                np.zeros(len(j), np.int64),
                [self.bodies[0].map.phi_at(centres)],
                eps,
            )
        rows = np.concatenate([b.cells[0] for b in self.bodies])
        cols = np.concatenate([b.cells[1] for b in self.bodies])
        E = np.concatenate([b.cells[2] for b in self.bodies])
        X = np.concatenate([b.cells[3] for b in self.bodies])
        own = np.concatenate(
            [np.full(len(b.cells[0]), k, np.int64) for k, b in enumerate(self.bodies)]
        )
        cid = rows * lat.nx + cols
        order = np.lexsort((-E, cid))
        cid_s = cid[order]
        first = np.ones(len(order), bool)
        first[1:] = cid_s[1:] != cid_s[:-1]
        keep = order[first]
        eps = np.minimum(np.add.reduceat(E[order], np.flatnonzero(first)), 1.0) if len(order) else E
        B = lat.weighting(eps)
        owner = own[keep]
        centres = X[keep]
        phis = [b.map.phi_at(centres[owner == k]) for k, b in enumerate(self.bodies)]
        return rows[keep], cols[keep], B, owner, phis, eps

    def _body_loads(self, lin: bool):
        """Nodal forces (N, 2) of the last LB step and, with ``lin``, each body's (n, n)
        damping matrix."""
        f = np.zeros((self.n_nodes, 2))
        cj, ci, B, owner, phis, _ = self._merged
        F = self.lat.cell_forces()
        D = self.lat.cell_damping() if lin else None
        G = []
        for k, b in enumerate(self.bodies):
            sel = owner == k
            Q = phis[k].T @ F[sel]
            f[b.nodes] = b.map.nodal_loads(Q)
            if lin:
                K = (phis[k] * D[sel][:, None]).T @ phis[k]
                G.append(b.map.damping_blocks(K))
        return f, G

    # -- stepping -----------------------------------------------------------------------------
    def step(self, msg: Msg) -> dict:
        lat = self.lat
        X1 = np.asarray(msg["x"], float).reshape(-1, 2)
        V1 = np.asarray(msg["v"], float).reshape(-1, 2)
        lin = bool(msg.get("linearization"))
        n = self.n_sub
        f = np.zeros((self.n_nodes, 2))
        G = [np.zeros((len(b.nodes), len(b.nodes))) for b in self.bodies] if lin else None
        t_fluid = 0.0
        t0 = time.perf_counter()
        static = np.array_equal(X1, self.X0)
        for k in range(1, n + 1):
            w = k / n
            xk = X1 if (static or k == n) else self.X0 + w * (X1 - self.X0)
            vk = V1 if k == n else self.V0 + w * (V1 - self.V0)
            self._apply_solids(xk, vk)
            t1 = time.perf_counter()
            lat.step()
            t_fluid += time.perf_counter() - t1
            if self.bodies:
                fk, Gk = self._body_loads(lin)
                f += fk
                if lin:
                    for g, gk in zip(G, Gk, strict=True):
                        g += w * gk
        f /= n
        self._unchecked += n
        if not np.all(np.isfinite(f)) or (self._unchecked >= 16 and not lat.finite()):
            raise SolverFailure(
                f"the LB fluid blew up at step {msg['step']} (non-finite "
                f"populations; tau {lat.tau:.4g}, check the Mach number)"
            )
        if self._unchecked >= 16:
            self._unchecked = 0
        t_fsi = time.perf_counter() - t0 - t_fluid
        self.X0, self.V0 = X1.copy(), V1.copy()
        self.step_done = int(msg["step"])
        out = {"f": f, "fields": {"wall_fluid_s": t_fluid, "wall_fsi_s": max(t_fsi, 0.0)}}
        if lin:
            rows, cols, blocks = [], [], []
            for b, g in zip(self.bodies, G, strict=True):
                m = len(b.nodes)
                rows.append(np.repeat(b.nodes, m))
                cols.append(np.tile(b.nodes, m))
                blocks.append((g / n).ravel())
            if rows:
                r, c, s = np.concatenate(rows), np.concatenate(cols), np.concatenate(blocks)
            else:
                r, c, s = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
            d = np.zeros((len(s), 2, 2))
            d[:, 0, 0] = s
            d[:, 1, 1] = s
            out.update(dfdv_rows=r.astype(np.int32), dfdv_cols=c.astype(np.int32), dfdv=d)
        return out

    # -- rollback (FSIC 1.2, SPEC 21) ------------------------------------------------------
    def save_step_start(self, msg: Msg) -> None:
        """Keep the populations (copied into a buffer allocated at the first step) and what
        the step changes besides them; the bodies' geometry follows the node positions."""
        if self._f_start is None:
            self._f_start = np.empty_like(self.lat.f)
        self._f_start[...] = self.lat.f
        self._start = (self.lat.steps, self.X0, self.V0, self.step_done, self._unchecked)

    def restore_step_start(self, msg: Msg) -> None:
        self.lat.f[...] = self._f_start
        self.lat.steps, self.X0, self.V0, self.step_done, self._unchecked = self._start

    # -- outputs ------------------------------------------------------------------------------
    def snapshot(self, msg: Msg):
        lat = self.lat
        rho, ux, uy = lat.fields()
        p = lat.pressure(rho)
        files = []
        if self.outdir:
            import h5py

            os.makedirs(self.outdir, exist_ok=True)
            path = os.path.abspath(os.path.join(self.outdir, f"lbm_snapshot_{msg['index']:05d}.h5"))
            x, y = lat.cell_centres()
            eps = np.zeros((lat.ny, lat.nx))
            if len(lat.cj):
                np.maximum.at(eps, (lat.cj, lat.ci), lat.B)
            with h5py.File(path, "w") as h:
                h.attrs.update(
                    t=float(msg["t"]), step=int(msg["step"]), dx=lat.dx, lb_dt=lat.dt, tau=lat.tau
                )
                h["x"], h["y"] = x, y
                for k, a, unit in (
                    ("rho", rho, "kg/m^3"),
                    ("ux", ux, "m/s"),
                    ("uy", uy, "m/s"),
                    ("p", p, "Pa"),
                    ("B", eps, "-"),
                ):
                    h[k] = a
                    h[k].attrs["unit"] = unit
            files = [path]
        arrays = {}
        if msg.get("inline"):
            x, y = lat.cell_centres()
            X, Y = np.meshgrid(x, y)
            arrays = {
                "x": np.stack([X.ravel(), Y.ravel()], 1),
                "v": np.stack([ux.ravel(), uy.ravel()], 1),
                "rho": rho.ravel(),
                "p": p.ravel(),
            }
        return files, arrays

    def checkpoint(self, msg: Msg):
        d = self.outdir or "."
        os.makedirs(d, exist_ok=True)
        path = os.path.abspath(os.path.join(d, f"lbm_checkpoint_{msg['index']:05d}.npz"))
        meta = {
            "step": self.step_done,
            "t": float(msg["t"]),
            "lb_steps": self.lat.steps,
            "nx": self.lat.nx,
            "ny": self.lat.ny,
            "lb_dt": self.lat.dt,
        }
        np.savez(path, meta=json.dumps(meta), f=self.lat.f, X0=self.X0, V0=self.V0)
        return path, os.path.getsize(path)

    def _read_checkpoint(self, ref: str, n_nodes: int, cfg):
        try:
            with np.load(ref) as z:
                meta = json.loads(str(z["meta"]))
                f, X0, V0 = z["f"], z["X0"], z["V0"]
        except (OSError, ValueError, KeyError) as exc:
            raise SetupError(
                f"SETUP 'restart' {ref!r} cannot be read: {exc}", field="restart"
            ) from None
        if f.shape != (9, cfg.ny, cfg.nx):
            raise SetupError(
                f"SETUP 'restart' {ref!r} holds a {f.shape[2]} x {f.shape[1]} "
                f"lattice; this fluid map has {cfg.nx} x {cfg.ny}",
                field="restart",
            )
        if len(X0) != n_nodes:
            raise SetupError(
                f"SETUP 'restart' {ref!r} holds {len(X0)} surface nodes; this case has {n_nodes}",
                field="restart",
            )
        self.step_done = int(meta["step"])
        return f, X0, V0

    def close(self) -> None:
        self.lat = None


def warm_up() -> None:
    """Load (or compile) every compiled kernel on a tiny case, so that a later SETUP is quick
    (``lbm-worker`` does this before it connects: a SETUP slower than the heartbeat interval
    makes the worker's first reply a HEARTBEAT instead of READY)."""
    from fsi_common.messages import circle, setup_message, step_message

    w = LBMWorker(None)
    fm = {
        "model": "lbm",
        "dx": 1e-6,
        "gravity": [1.0, 0.0],
        "threads": 1,
        "domain": {"lo": [0.0, 0.0], "hi": [8e-6, 6e-6], "periodic": [True, False]},
    }
    x, v = circle((4e-6, 3e-6), 1.5e-6, 1.0, 0.0, nodes=8)
    dt = w.setup(setup_message(fm, x, v))["dt"]
    w.step(step_message(1, dt, dt, x, v, linearization=True))
    w.lat.fields()
    w.close()
