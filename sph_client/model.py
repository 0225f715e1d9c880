"""Assembly: from a validated fluid map (and the server's surfaces) to a ready integrator.

This is the driver's one place that knows every piece: the fluid constants
(:mod:`~sph_client.fluid`), the initial particles (:mod:`~sph_client.setup`), the static walls
and moving surfaces with their force fields (:mod:`sph_client.boundaries`), the time step and
the integrator (:mod:`~sph_client.integrator`).
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from fsi_common import numba_setup
from protocol.errors import SetupError

from .boundaries.dummy_solids import DummySolids
from .boundaries.dummy_walls import DummyWalls
from .boundaries.force_fields import ForceField, default_force_field, wall_time_step
from .boundaries.group import SurfaceGroup
from .boundaries.surfaces import Surfaces
from .boundaries.traction import TractionCorrection
from .config import FluidConfig, confined, on_box_side
from .fluid import FluidParams, time_step
from .integrator import Integrator
from .packing import pack
from .setup import fill, hydrostatic_density, poiseuille

log = logging.getLogger("sph_client.model")

#: with ``initial.pack`` the fill keeps every lattice point farther than this (in dx) from a
#: surface: packing then spreads them (sph_client.packing)
PACK_GAP = 0.05


def inside_edges(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Even-odd rule over an unordered set of closed-curve edges a[k]-b[k] (M, 2)."""
    px, py = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), bool)
    for (x0, y0), (x1, y1) in zip(a, b, strict=True):
        crosses = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (px < xc)
    return inside


def wall_polylines(cfg: FluidConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes (n, 2), node velocities (n, 2) and segments (M, 2) of the case's static walls."""
    xs, vs, segs = [], [], []
    base = 0
    for w in cfg.walls:
        pts = np.asarray(w.points, float)
        n = len(pts)
        xs.append(pts)
        vs.append(np.tile(np.asarray(w.velocity, float), (n, 1)))
        i = np.arange(n - (0 if w.closed else 1))
        segs.append(np.stack([base + i, base + (i + 1) % n], axis=1))
        base += n
    if not xs:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2), np.int64)
    return np.concatenate(xs), np.concatenate(vs), np.concatenate(segs).astype(np.int64)


def closed_polygons(seg: np.ndarray) -> list[np.ndarray]:
    """The node chains (in order) of closed loops of segments (M, 2)."""
    nxt = {int(a): int(b) for a, b in seg}
    if len(nxt) != len(seg):
        raise ValueError("closed surfaces: a node starts two segments")
    polys, seen = [], set()
    for a0 in nxt:
        if a0 in seen:
            continue
        chain, a = [], a0
        while a not in seen:
            seen.add(a)
            chain.append(a)
            if a not in nxt:
                raise ValueError(f"closed surface is not a loop at node {a}")
            a = nxt[a]
        if a != a0:
            raise ValueError(f"closed surface is not a simple loop at node {a}")
        polys.append(np.array(chain, np.int64))
    return polys


class FluidModel:
    """The SPH fluid of one case.

    Parameters
    ----------
    cfg : FluidConfig
        The validated fluid map.
    surf_x, surf_v : (N, 2) arrays, optional
        Moving surface nodes from SETUP (m, m/s).
    segments : (M, 2) int array, optional
        Their segments (global node indices).
    closed_segments : bool array (M,), optional
        Which segments belong to closed surfaces (solids: the lattice inside is left out).
    state : dict, optional
        A saved particle state (:meth:`Integrator.completed_state`, with ``t`` and ``steps``)
        to start from instead of the lattice (a restart).
    """

    def __init__(
        self,
        cfg: FluidConfig,
        surf_x=None,
        surf_v=None,
        segments=None,
        closed_segments=None,
        state: dict | None = None,
    ):
        self.cfg = cfg
        self.threads = numba_setup.set_threads(cfg.threads)
        dx = cfg.dx
        self.params = FluidParams(
            rho0=cfg.rho0,
            mu=cfg.mu,
            c0=cfg.c0,
            h=cfg.h,
            gravity=cfg.gravity,
            viscosity=cfg.viscosity,
            eta_over_h=cfg.eta_over_h,
            p_transport=cfg.p_transport,
        )
        ff = default_force_field(
            dx, cfg.h, cfg.c0, cfg.mu, cfg.rho0, cfg.wall_gap * dx, cfg.viscosity, cfg.eta_over_h
        )
        self.force_field: ForceField = dataclasses.replace(ff, **cfg.force_field)
        wx, wv, wseg = wall_polylines(cfg)
        sx = np.zeros((0, 2)) if surf_x is None else np.asarray(surf_x, float)
        sv = np.zeros_like(sx) if surf_v is None else np.asarray(surf_v, float)
        sseg = (
            np.zeros((0, 2), np.int64)
            if segments is None
            else np.asarray(segments, np.int64).reshape(-1, 2)
        )
        # -- particles
        seg_a = np.concatenate([wx[wseg[:, 0]], sx[sseg[:, 0]]])
        seg_b = np.concatenate([wx[wseg[:, 1]], sx[sseg[:, 1]]])
        if state is not None:
            pts = state["x"].T.copy()
        else:
            pts = fill(
                dx,
                cfg.boxes,
                cfg.polygons,
                cfg.exclude,
                seg_a,
                seg_b,
                (PACK_GAP if cfg.pack else cfg.wall_gap) * dx,
                cfg.lo,
                cfg.hi,
                cfg.periodic,
            )
        if state is None and closed_segments is not None and np.any(closed_segments):
            cs = np.asarray(closed_segments, bool)
            pts = pts[~inside_edges(pts, sx[sseg[cs, 0]], sx[sseg[cs, 1]])]
        if len(pts) == 0:
            raise ValueError("the fluid region holds no particles (check fill, exclude, walls)")
        # -- boundaries
        self.wall_dummies = None
        box = np.zeros(len(wseg), bool)
        if cfg.wall_model in ("dummy", "auto"):
            base = 0
            for w in cfg.walls:
                n_seg = len(w.points) - (0 if w.closed else 1)
                box[base : base + n_seg] = on_box_side(w, cfg)
                base += n_seg
        ff_walls = []
        if box.any():
            self.wall_dummies = DummyWalls(
                wx, wv, wseg[box], dx, self.params, cfg.lo, cfg.hi, cfg.periodic
            )
            # repulsion only, as the guard of the dummy solids below
            ff_walls.append(
                Surfaces(wx, wv, wseg[box], dataclasses.replace(self.force_field, t=0.0))
            )
        if (~box).any():
            ff_walls.append(Surfaces(wx, wv, wseg[~box], self.force_field))
        self.walls = (
            None if not ff_walls else ff_walls[0] if len(ff_walls) == 1 else SurfaceGroup(ff_walls)
        )
        self.solids = None
        self.packing = None
        self.guard = None
        self.traction = None
        ff_seg = sseg
        if closed_segments is not None and np.any(closed_segments):
            cs = np.asarray(closed_segments, bool)
            polys = closed_polygons(sseg[cs])
            if cfg.solid_model == "dummy":
                self.solids = DummySolids(
                    sx,
                    sv,
                    polys,
                    dx,
                    self.params,
                    cfg.lo,
                    mirror=cfg.no_slip == "mirror",
                    midpoint_torque=cfg.midpoint_torque,
                )
                ff_seg = sseg[~cs]
                # the force fields' repulsion (no friction) keeps particles out of the
                # dummies: without it a particle can be drawn into a body where the dummy
                # pressure is negative, and the fluid blew up at 100 per width (case 1)
                self.guard = Surfaces(
                    sx, sv, sseg[cs], dataclasses.replace(self.force_field, t=0.0)
                )
            if cfg.traction_correction and cfg.viscosity == "morris":
                self.traction = TractionCorrection(sx, polys, cfg.mu)
        # the moving surfaces with force fields (all, or the open ones beside dummy solids)
        self.surfaces = Surfaces(sx, sv, ff_seg, self.force_field) if len(ff_seg) else None
        if state is None and cfg.pack:
            pts = self._pack(pts, dx, cfg, seg_a, seg_b, sx, sseg, closed_segments, box)
        n = len(pts)
        vel = np.zeros((n, 2))
        vk = cfg.velocity
        if vk["type"] == "uniform":
            vel[:] = vk["value"]
        elif vk["type"] == "poiseuille":
            inside = (pts[:, 1] > vk["y0"]) & (pts[:, 1] < vk["y1"])
            vel[inside, 0] = poiseuille(pts[inside, 1], vk["y0"], vk["y1"], vk["umax"])
        rho = np.full(n, cfg.rho0)
        if cfg.hydrostatic_level is not None:
            g = float(np.hypot(*cfg.gravity))
            if g > 0 and abs(cfg.gravity[0]) < 1e-12 * g:
                rho = hydrostatic_density(
                    pts[:, 1] * np.sign(-cfg.gravity[1]),
                    cfg.hydrostatic_level * np.sign(-cfg.gravity[1]),
                    cfg.rho0,
                    self.params.B,
                    g,
                )
        mass = np.full(n, cfg.rho0 * dx * dx)
        # -- time step
        v_ref = cfg.c0 / 10.0
        friction = bool((~box).any()) or self.surfaces is not None
        extra = wall_time_step(
            self.force_field if friction else dataclasses.replace(self.force_field, t=0.0),
            cfg.rho0 * dx * dx,
        )
        _, lim = time_step(self.params, v_ref, extra=extra)
        if "wall_viscous" in lim and math.isfinite(lim["viscous"]):
            # a particle beside a wall feels the fluid's viscosity and the wall's friction at
            # once: their damping rates add. Taken one by one, both limits grow as dx^2 and
            # meet the acoustic one near 100 per width, where case 1 of Table 1 blew up at
            # step 1599 with the smallest of them; with the combined limit it runs through.
            extra["viscous+wall_viscous"] = 1.0 / (1.0 / lim["viscous"] + 1.0 / lim["wall_viscous"])
        self.dt_stable, self.dt_limits = time_step(self.params, v_ref, extra=extra)
        self.dt = cfg.dt if cfg.dt is not None else self.dt_stable
        lo = list(cfg.lo)
        hi = list(cfg.hi)
        self.integrator = Integrator(
            self.params,
            pts,
            vel,
            rho,
            mass,
            lo,
            hi,
            cfg.periodic,
            self.dt,
            walls=self.walls,
            surfaces=self.surfaces,
            solids=self.solids,
            guard=self.guard,
            wall_dummies=self.wall_dummies,
        )
        if state is None:
            self.integrator.initialise()
        else:
            self.integrator.load_state(state, state["t"], state["steps"])
        from .viscous import configure

        configure(self)  # viscosity_solver: implicit (docs/sph.md, "Viscous step")
        self.integrator.dt = self.dt  # the implicit solver lifts the viscous limits
        if self.dt > self.dt_stable * (1 + 1e-9):
            log.warning(
                "fluid dt %.4g s exceeds the stable step %.4g s (limits: %s)",
                self.dt,
                self.dt_stable,
                self.dt_limits,
            )

    def _pack(self, pts, dx, cfg, seg_a, seg_b, sx, sseg, closed_segments, box) -> np.ndarray:
        """``initial.pack``: the lattice points spread evenly among the dummy particles of the
        walls and bodies (sph_client.packing). Needs a confined fluid whose every boundary
        is made of dummy particles: the packing's sums see the dummies, not force fields."""
        why = None
        if not confined(cfg):
            why = "the fluid has a free surface (packing would spread it outwards)"
        elif (~box).any():
            why = "a wall is not on the box's sides with wall_model dummy or auto"
        elif self.surfaces is not None:
            why = "a body's surface is open or has force fields (solid_model: dummy needed)"
        if why is not None:
            raise SetupError(
                f"fluid.initial.pack: true needs dummy particles on every boundary of a "
                f"confined fluid: {why}"
            )
        fixed = [np.zeros((0, 2))]
        if self.wall_dummies is not None:
            fixed.append(self.wall_dummies.positions())
        if self.solids is not None:
            fixed.append(self.solids.positions())
        fixed = np.concatenate(fixed)
        closed = closed_segments is not None and np.any(closed_segments)
        cs = np.asarray(closed_segments, bool) if closed else None
        pinned = np.zeros(len(pts), bool)
        for _ in range(4):
            res = pack(
                pts,
                fixed,
                dx,
                cfg.h,
                cfg.lo,
                cfg.hi,
                cfg.periodic,
                pinned=pinned,
                segments=(seg_a, seg_b),
            )
            x = res.x
            bad = np.zeros(len(x), bool)
            if closed:
                bad |= inside_edges(x, sx[sseg[cs, 0]], sx[sseg[cs, 1]])
            for k in range(2):
                if not cfg.periodic[k]:
                    bad |= (x[:, k] < cfg.lo[k]) | (x[:, k] > cfg.hi[k])
            if not bad.any():
                break
            # a particle drawn into a gap of a thin body's dummies (a fibre 3 dx thick off
            # the lattice): back to its lattice point, outside, and held there
            pinned |= bad
            log.info("packing: %d particles held at their lattice points", int(bad.sum()))
        if bad.any():
            raise SetupError(
                f"fluid.initial.pack: {int(bad.sum())} particles ended inside a solid or "
                "beyond a wall; set pack: false or refine dx"
            )
        if not res.converged:
            log.warning(
                "packing: not converged in %d iterations (last move %.2g dx)",
                res.iterations,
                res.last_move,
            )
        self.packing = res
        return x

    @property
    def n_particles(self) -> int:
        return self.integrator.n

    def info(self) -> dict:
        """A summary for logs and READY.info (SI units)."""
        ff = self.force_field
        return {
            "model": "sph",
            "particles": self.n_particles,
            "dx": self.cfg.dx,
            "h": self.cfg.h,
            "c0": self.cfg.c0,
            "viscosity": self.cfg.viscosity,
            "scheme": self.cfg.scheme,
            "solid_model": self.cfg.solid_model,
            "wall_model": self.cfg.wall_model,
            "no_slip": self.cfg.no_slip,
            "p_transport": self.cfg.p_transport,
            "dt": self.dt,
            "dt_limits": {k: float(v) for k, v in self.dt_limits.items() if math.isfinite(v)},
            "force_field": {
                "k": ff.k,
                "t": float(ff.t),
                "rc": ff.rc,
                "rc_visc": ff.rcv,
                "frac": ff.frac,
                "gauss": ff.gauss,
            },
            "threads": self.threads,
            "threading_layer": numba_setup.THREADING_LAYER,
        }
