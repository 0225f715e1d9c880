"""The integrator of one rank: its slab's particles plus their ghosts, stepped by the serial
kernels (domain decomposition along x; docs/mpi.md).

:func:`distribute` turns a built :class:`~sph_client.model.FluidModel` (the same on every
rank: the lattice fill is deterministic) into its rank's share: the model's integrator is
replaced by a :class:`SlabIntegrator` holding the particles of the rank's slab. Each step:

1. the kick and drift of :mod:`sph_client.integrator`, then **migration**: particles that left
   the slab go to their new owner (one all-to-all); the counts are compared and, past the
   imbalance threshold, the slabs are **recut** by particle count (:mod:`.slabs`);
2. the **halo**: every rank sends the particles within one support of its slab's ends to its
   neighbours, shifted by the box length across a periodic seam; owned and ghost particles
   together are sorted into cells by the serial cell list and gathered into the step's
   arrays with the predictor (:func:`_permute_predict_from`: the serial gather, reading the
   staying particles in place and the others from the messages), and the serial rates
   pass, static walls and density diffusion run over them all. Only the owned particles'
   rates are kept: a ghost lacks the neighbours beyond the halo. The cell list is not
   periodic in x (the ghosts are the images); the walls and surfaces are binned with the
   box's periodicity, so that a segment's periodic image reaches the owned particles beside
   the seam;
3. the moving surfaces see the owned particles only (the ghosts are moved out of reach for
   that call), so that each rank's nodal forces and moments are its own particles' share;
   the shares are gathered and summed in rank order, the same sum on every rank (a fixed
   order: a run is reproducible bit for bit on the same number of ranks).

The rank's arrays are resized each step to its new particle count, as views of buffers
kept from step to step (two sets, used in turn: a step reads the last one's state).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
from numba import njit, prange

from ..fluid import tait_pressure
from ..integrator import Integrator, _final_kick, _kick_drift
from ..neighbours import CellList
from .slabs import Slabs, balanced_cuts, initial_cuts

#: the load-balance threshold from the environment, over the fluid map's ``mpi_imbalance``
#: (recut when the busiest rank holds more than 1 + it times the mean particle count)
IMBALANCE_ENV = "FSIC_MPI_IMBALANCE"

#: the rows of a packed particle: x, v (2 each), rho, m, a (2), drho, gs (2), id
_ROWS = 12

#: a ghost's position while the moving surfaces are evaluated: beyond any force field
_FAR = 1.0e30


@njit(cache=True)
def _gather(idx, x, v, rho, m, a, drho, gs, ids, buf):
    """Pack the particles ``idx`` into the rows of ``buf`` (:data:`_ROWS`, len(idx))."""
    for k in range(idx.shape[0]):
        j = idx[k]
        buf[0, k] = x[0, j]
        buf[1, k] = x[1, j]
        buf[2, k] = v[0, j]
        buf[3, k] = v[1, j]
        buf[4, k] = rho[j]
        buf[5, k] = m[j]
        buf[6, k] = a[0, j]
        buf[7, k] = a[1, j]
        buf[8, k] = drho[j]
        buf[9, k] = gs[0, j]
        buf[10, k] = gs[1, j]
        buf[11, k] = ids[j]


@njit(cache=True)
def _gather_x(idx, x, out):
    """out[:, k] = x[:, idx[k]] for the first len(idx) columns of ``out``."""
    for k in range(idx.shape[0]):
        out[0, k] = x[0, idx[k]]
        out[1, k] = x[1, idx[k]]


@njit(cache=True, parallel=True)
def _permute_predict_from(
    perm, nk, keep, x, v, rho, m, ids, a, drho, gs, tail, hdt, rho0, B,
    x2, v2, rho2, m2, ids2, vp, rhop, irhop, pr2, gsp,
):  # fmt: skip
    """:func:`sph_client.integrator._permute_predict` (no implicit viscous change) reading
    from two sources: slot j < nk of the combined order is the staying particle keep[j] of
    the last step's arrays, slot j >= nk column j - nk of ``tail`` (packed arrivals and
    ghosts): the slab's particles are read in place, not packed first."""
    for k in prange(perm.shape[0]):
        j = perm[k]
        if j < nk:
            i = keep[j]
            x0, x1, vx, vy = x[0, i], x[1, i], v[0, i], v[1, i]
            r, mm, idv = rho[i], m[i], ids[i]
            ax, ay, dr, g0, g1 = a[0, i], a[1, i], drho[i], gs[0, i], gs[1, i]
        else:
            t = j - nk
            x0, x1, vx, vy = tail[0, t], tail[1, t], tail[2, t], tail[3, t]
            r, mm, idv = tail[4, t], tail[5, t], np.int64(tail[11, t])
            ax, ay, dr, g0, g1 = tail[6, t], tail[7, t], tail[8, t], tail[9, t], tail[10, t]
        gsp[0, k] = g0
        gsp[1, k] = g1
        x2[0, k] = x0
        x2[1, k] = x1
        v2[0, k] = vx
        v2[1, k] = vy
        rho2[k] = r
        m2[k] = mm
        ids2[k] = idv
        vp[0, k] = vx + hdt * ax
        vp[1, k] = vy + hdt * ay
        rp = r + hdt * dr
        rhop[k] = rp
        ir = 1.0 / rp
        irhop[k] = ir
        pr2[k] = tait_pressure(rp, rho0, B) * ir * ir


class _Arena:
    """Named buffers reused from step to step (grown by a fifth when short): fresh arrays of
    a million particles each step cost more in the kernel's zeroing of new pages than the
    copies themselves (+67 % on a step at 1M particles on one rank, measured)."""

    def __init__(self):
        self.bufs: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """A C-contiguous array of ``shape`` (its contents undefined)."""
        size = int(np.prod(shape))
        b = self.bufs.get(name)
        if b is None or b.size < size or b.dtype != dtype:
            b = self.bufs[name] = np.empty(size + size // 5 + 16, dtype)
        return b[:size].reshape(shape)


class HaloCells(CellList):
    """A :class:`CellList` over owned and ghost particles: its grid (and the pair loops'
    :meth:`args`) are not periodic in x, the ghosts being the images; :attr:`periodic`
    still names the box's periodicity, which the walls' and surfaces' binning reads."""

    def __init__(self, support, lo, hi, periodic, n, split):
        super().__init__(support, lo, hi, periodic, n, split)
        self.box_periodic = self.periodic
        self.grid_periodic = (False, self.periodic[1])
        self._arena = _Arena()

    def build(self, x, bbox=None):
        n = x.shape[1]
        if n != self.n:
            self.n = n
            for k in ("cell", "cell_sorted", "perm"):
                setattr(self, k, self._arena.get(k, (n,), np.int64))
            self.max_cells = max(4 * n, 4096)
        self.periodic = self.grid_periodic
        try:
            return super().build(x, bbox)
        finally:
            self.periodic = self.box_periodic

    def args(self) -> tuple:
        a = super().args()
        return a[:4] + (False,) + a[5:]


class _OwnedSurfaces:
    """The moving surfaces as the integrator sees them: evaluated against the owned
    particles only, their nodal forces and moments then summed over the ranks."""

    def __init__(self, surf, integ):
        self.surf = surf
        self.integ = integ

    def apply(self, x, v, cells, fp) -> None:
        xs = self.integ._arenas[self.integ._gen].get("xs", x.shape)
        xs[...] = x
        xs[:, ~self.integ.own] = _FAR
        self.surf.apply(xs, v, cells, fp)
        comm = self.integ.comm
        for name in ("f", "mom"):
            parts = comm.allgather(getattr(self.surf, name))
            acc = parts[0].copy()
            for p in parts[1:]:
                acc += p
            getattr(self.surf, name)[...] = acc


class SlabIntegrator(Integrator):
    """One rank's :class:`Integrator` (made by :func:`distribute`, not directly)."""

    # -- packing -------------------------------------------------------------------------------
    def _pack(self, idx, buf=None) -> np.ndarray:
        """The particles ``idx`` packed (:data:`_ROWS` rows), into the first columns of
        ``buf`` when given."""
        if buf is None:
            buf = np.empty((_ROWS, len(idx)))
        _gather(idx, self.x, self.v, self.rho, self.m, self.a, self.drho, self.gs, self.ids, buf)
        return buf

    def _sort_from(self, keep: np.ndarray, tail: np.ndarray, hdt: float) -> None:
        """The serial :meth:`Integrator._sort_and_predict` over the staying particles
        ``keep`` (slots of the last step's arrays) and ``tail`` (packed arrivals and
        ghosts): the cell sort of their positions, then one gather from both into this
        step's arrays with the predictor."""
        t0 = time.perf_counter()
        arena = self._flip()
        nk = len(keep)
        n = nk + tail.shape[1]
        xc = arena.get("xc", (2, n))
        _gather_x(keep, self.x, xc)
        xc[:, nk:] = tail[0:2]
        perm = self.cells.build(xc)
        out = {k: arena.get(k, (2, n)) for k in ("x", "v", "vp", "gsp", "a", "gs", "vt", "dvs")}
        out.update({k: arena.get(k, (n,)) for k in ("rho", "m", "rhop", "irhop", "pr2", "drho")})
        out["ids"] = arena.get("ids", (n,), np.int64)
        f = self.fluid
        _permute_predict_from(
            perm, nk, keep, self.x, self.v, self.rho, self.m, self.ids, self.a, self.drho,
            self.gs, tail, hdt, f.rho0, f.B,
            out["x"], out["v"], out["rho"], out["m"], out["ids"], out["vp"], out["rhop"],
            out["irhop"], out["pr2"], out["gsp"],
        )  # fmt: skip
        for k, arr in out.items():
            setattr(self, k, arr)
        self.fw = arena.get("fw", (2, n))  # zeroed by each evaluation (_fluid_and_walls)
        self.dvs[...] = 0.0
        if self._zeros.size < 2 * n:  # the implicit viscous change: none (read only)
            self._zeros = np.zeros(2 * n + n // 2 + 16)
        self._dv0 = self._zeros[: 2 * n].reshape(2, n)
        own = np.zeros(n, bool)
        own[: self.n_own] = True
        self.own = own[perm]
        self.n_local = n
        self.t_sort = time.perf_counter() - t0

    def _flip(self) -> _Arena:
        """The buffers of the next step (the other of two: the state being read from is in
        the current one)."""
        self._gen ^= 1
        return self._arenas[self._gen]

    def _load(self, buf: np.ndarray, n_own: int, arena: _Arena) -> None:
        """Make ``buf`` (packed, owned first) the rank's particles, every array resized
        (from ``arena``)."""
        n = buf.shape[1]
        # views of the rows of buf (C-contiguous, as the kernels take them)
        self.x, self.v, self.a, self.gs = buf[0:2], buf[2:4], buf[6:8], buf[9:11]
        self.rho, self.m, self.drho = buf[4], buf[5], buf[8]
        self.ids = arena.get("ids", (n,), np.int64)
        self.ids[:] = buf[11]
        for k in ("_x2", "_v2", "vp", "gsp", "vt", "dvs", "fw"):  # fw: zeroed by each pass
            setattr(self, k, arena.get(k, (2, n)))
        for k in ("_rho2", "_m2", "rhop", "irhop", "pr2"):
            setattr(self, k, arena.get(k, (n,)))
        self._ids2 = arena.get("_ids2", (n,), np.int64)
        self.dvs[...] = 0.0
        if self._zeros.size < 2 * n:  # the implicit viscous change: none (read only)
            self._zeros = np.zeros(2 * n + n // 2 + 16)
        self._dv0 = self._zeros[: 2 * n].reshape(2, n)
        self.own = np.zeros(n, bool)
        self.own[:n_own] = True
        self.n_local = n

    def _exchange(self, parts: list[list[np.ndarray]]) -> np.ndarray:
        got = self.comm.alltoall([np.concatenate(p, axis=1) if p else _empty() for p in parts])
        return np.concatenate(got, axis=1)

    # -- the step ------------------------------------------------------------------------------
    def first_half(self) -> None:
        t0 = time.perf_counter()
        c = self.cells
        px, py = c.box_periodic
        _kick_drift(
            self.x,
            self.v,
            self.rho,
            self.a,
            self.drho,
            self.gs,
            self.fluid.k_shift,
            self.dt,
            px,
            py,
            c.lo[0],
            c.lo[1],
            c.length[0],
            c.length[1],
            self._dv0,
        )
        t1 = time.perf_counter()
        me = self.comm.rank
        # migration: the owned particles that stay keep their slots (gathered once, below,
        # with the others); those leaving go to their new owners (``extra``: the arrivals)
        keep = np.flatnonzero(self.own)
        dest = self.slabs.owner(self.x[0, keep])
        extra = _empty()
        if self.comm.allreduce(int((dest != me).any())):
            out = dest != me
            extra = self._exchange(_by_rank(self._pack(keep[out]), dest[out], self.comm.size))
            keep = keep[~out]
        counts = self.comm.allgather(len(keep) + extra.shape[1])
        self.imbalance_now = max(counts) / (sum(counts) / len(counts)) - 1.0
        if self.imbalance_now > self.imbalance:
            mine = np.concatenate([self._pack(keep), extra], axis=1)
            cuts = balanced_cuts(self.comm, mine[0], self.slabs)
            new = Slabs(cuts, self.slabs.lo, self.slabs.hi, self.slabs.periodic, self.slabs.width)
            if new.check() is None:
                self.slabs = new
                self.recuts += 1
                dest = new.owner(mine[0])
                out = dest != me
                got = self._exchange(_by_rank(mine[:, out], dest[out], self.comm.size))
                extra = np.concatenate([mine[:, ~out], got], axis=1)
                keep = keep[:0]
        # the halo: ghosts of the particles within one support of the slab's ends
        sends = [[] for _ in range(self.comm.size)]
        for dest_r, mask, shift in self.slabs.halo_sends(me, self.x[0, keep]):
            part = self._pack(keep[mask])
            part[0] += shift
            sends[dest_r].append(part)
        for dest_r, mask, shift in self.slabs.halo_sends(me, extra[0]):
            part = extra[:, mask]
            part[0] += shift
            sends[dest_r].append(part)
        halo = self._exchange(sends)
        nk, ne, nh = len(keep), extra.shape[1], halo.shape[1]
        self.n_own, self.n_halo = nk + ne, nh
        self._sort_from(keep, np.concatenate([extra, halo], axis=1), 0.5 * self.dt)
        self.t_comm = time.perf_counter() - t1 - self.t_sort
        self._fluid_and_walls()
        self._half_done = True
        self.wall_fluid_s = time.perf_counter() - t0

    def second_half(self) -> None:
        if not self._half_done:
            raise RuntimeError("second_half() without first_half()")
        from mpi4py import MPI

        t0 = time.perf_counter()
        if self.surfaces is not None:
            self.surfaces.apply(self.x, self.vp, self.cells, self.fw)
        # the largest speed of the owned and ghost particles (a ghost's is its owner's after
        # the first kick, and its rates change it by dt/2 a): a blow-up check, the same on
        # every rank
        v2 = _final_kick(self.v, self.rho, self.a, self.drho, self.fw, self.m, self.dt)
        v2 = v2 if math.isfinite(v2) else math.inf
        self.v2max = self.comm.allreduce(v2, op=MPI.MAX)
        self._half_done = False
        self.t += self.dt
        self.steps += 1
        self.wall_fsi_s = time.perf_counter() - t0
        self._check_speeds()

    def initialise(self) -> None:
        raise RuntimeError("a distributed fluid is initialised before distribute()")

    def load_state(self, st, t, steps) -> None:
        raise RuntimeError("a distributed fluid loads its state before distribute()")

    # -- the whole fluid -----------------------------------------------------------------------
    def completed_state(self) -> dict[str, np.ndarray]:
        """:meth:`Integrator.completed_state` of all ranks' owned particles, in the order of
        their ids (the same on every rank; a collective call)."""
        st = super().completed_state()
        mine = {k: v[..., self.own] for k, v in st.items()}
        parts = self.comm.allgather(mine)
        out = {k: np.concatenate([p[k] for p in parts], axis=-1) for k in mine}
        order = np.argsort(out["ids"], kind="stable")
        return {k: np.ascontiguousarray(v[..., order]) for k, v in out.items()}

    def momentum(self) -> np.ndarray:
        p = (self.v[:, self.own] * self.m[self.own]).sum(axis=1)
        return np.sum(self.comm.allgather(p), axis=0)


def _empty() -> np.ndarray:
    return np.zeros((_ROWS, 0))


def _by_rank(buf: np.ndarray, dest: np.ndarray, size: int) -> list[list[np.ndarray]]:
    """The columns of ``buf`` sorted out by destination rank."""
    parts = [[] for _ in range(size)]
    for r in np.unique(dest):
        parts[int(r)].append(buf[:, dest == r])
    return parts


#: features a distributed fluid refuses (key, the value that is refused, why)
def unsupported(cfg) -> str | None:
    """Why the fluid map ``cfg`` cannot run distributed (one line), or None."""
    if cfg.wall_model != "force_field":
        return (
            f"wall_model {cfg.wall_model!r}: dummy-particle walls are not distributed yet; "
            "use wall_model: force_field (or scheme: paper) on MPI ranks"
        )
    if cfg.solid_model != "force_field":
        return (
            f"solid_model {cfg.solid_model!r}: dummy solids are not distributed yet; "
            "use solid_model: force_field (or scheme: paper) on MPI ranks"
        )
    if cfg.viscosity_solver != "explicit":
        return "viscosity_solver 'implicit' is not distributed yet; use 'explicit' on MPI ranks"
    return None


def distribute(model, comm, imbalance: float | None = None) -> SlabIntegrator:
    """Replace ``model.integrator`` (built and initialised, the same on every rank) by this
    rank's :class:`SlabIntegrator`; returns it. ``imbalance``: the recut threshold (default:
    :data:`IMBALANCE_ENV` from the environment, else the fluid map's ``mpi_imbalance``)."""
    if imbalance is None:
        env = os.environ.get(IMBALANCE_ENV)
        imbalance = float(env) if env else model.cfg.mpi_imbalance
    it = model.integrator
    if it._half_done:
        raise RuntimeError("distribute() between steps only")
    why = unsupported(model.cfg)
    if why is not None:
        raise ValueError(why)
    if model.solids is not None or model.guard is not None or it.viscous is not None:
        raise ValueError("dummy solids and the implicit viscous step are not distributed")
    d = SlabIntegrator.__new__(SlabIntegrator)
    d.__dict__.update(it.__dict__)
    d.comm = comm
    d.imbalance = float(imbalance)
    d.recuts = 0
    d.imbalance_now = 0.0
    d.t_comm = 0.0
    c = it.cells
    d.cells = HaloCells(c.support, c.lo, c.hi, c.periodic, 0, c.split)
    px = c.periodic[0]
    x = it.x[0]
    cuts = initial_cuts(x, comm.size, c.lo[0], c.hi[0], px)
    d.slabs = Slabs(cuts, c.lo[0], c.hi[0], px, c.support)
    why = d.slabs.check()
    if why is not None:
        raise ValueError(why)
    d.own = np.ones(it.n, bool)
    d._arenas, d._gen, d._zeros = (_Arena(), _Arena()), 0, np.zeros(0)
    mine = np.flatnonzero(d.slabs.owner(x) == comm.rank)
    buf = d._pack(mine)
    d._load(buf, buf.shape[1], d._flip())
    d.n_own, d.n_halo = buf.shape[1], 0
    if model.surfaces is not None:
        d.surfaces = _OwnedSurfaces(model.surfaces, d)
    model.integrator = d
    return d
