"""Time integration: kick-drift-kick, split where the coupling needs it (paper, section 2.4).

One step of length dt from t_n to t_{n+1}, with a_n and Drho_n the rates of the last
evaluation (fluid, body force, walls and FSI):

first part, fluid only (:meth:`Integrator.first_half`, runs while the server integrates):

    v_{n+1/2}   = v_n + dt/2 a_n,           rho_{n+1/2} = rho_n + dt/2 Drho_n     (kick)
    r_{n+1}     = r_n + dt (v_{n+1/2} + dt/2 a_b,n)                               (drift)
    cell list and cell order of r_{n+1}
    v*          = v_{n+1/2} + dt/2 a_n,     rho* = rho_{n+1/2} + dt/2 Drho_n      (predictor)
    a_fluid, Drho_{n+1} from (r_{n+1}, v*, rho*): eq. 5-6 and body force
    static walls: their force fields on the particles

second part, with the surface state of the STEP (:meth:`Integrator.second_half`):

    moving surfaces: force fields at t_{n+1}, nodal counterforces, dfdv
    a_{n+1}     = a_fluid + (F_walls + F_surfaces) / m
    v_{n+1}     = v_{n+1/2} + dt/2 a_{n+1},   rho_{n+1} = rho_{n+1/2} + dt/2 Drho_{n+1}

``a_b,n = k_shift S_n`` is the transport velocity's shift (``p_transport``; zero unless the
fluid map asks for it; Adami, Hu & Adams 2013, whose integrator this is), from the same
evaluation as a_n; it moves the particles and nothing else. The rates pass computes the sums
itself (:func:`fluid_rates` with ``vt`` and ``gs``): at r_{n+1} it gives S_{n+1} for the
next drift, and the continuity equation's share of the shift dt/2 a_b,n just drifted with.
The velocity and density in the rates are the predictor values, so that the viscous and
continuity terms are evaluated at t_{n+1} to second order; positions are exactly those of
velocity Verlet. The particle arrays are kept in cell order: after each drift they are
permuted (one parallel gather that also forms the predictor and the pressures). Every array is
allocated once; the step allocates nothing.

With ``viscosity_solver: implicit`` (:meth:`Integrator.set_viscous_solver`,
:mod:`sph_client.viscous`) the rates leave out the viscous term and, after the last kick,
the velocities v_{n+1} are replaced by the backward-Euler viscous update at r_{n+1}.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from .boundaries.surfaces import Surfaces
from .fluid import FluidParams, tait_pressure, viscous_coefficient
from .neighbours import CellList
from .rates import fluid_rates


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _kick_drift(x, v, rho, a, drho, gs, ks, dt, px, py, lox, loy, lx, ly, dv):
    """Kick (dt/2) and drift (dt) with the transport velocity v + dt/2 ks gs, plus half the
    last implicit viscous change dv (zero without it), wrapping into the periodic box;
    returns the bounding box (xmin, xmax, ymin, ymax) of the new positions for the cell
    list."""
    hdt = 0.5 * dt
    hks = hdt * ks
    hix = lox + lx
    hiy = loy + ly
    x0 = np.inf
    x1 = -np.inf
    y0 = np.inf
    y1 = -np.inf
    for i in prange(x.shape[1]):
        vx = v[0, i] + hdt * a[0, i]
        vy = v[1, i] + hdt * a[1, i]
        v[0, i] = vx
        v[1, i] = vy
        rho[i] += hdt * drho[i]
        xn = x[0, i] + dt * (vx + hks * gs[0, i] + 0.5 * dv[0, i])
        yn = x[1, i] + dt * (vy + hks * gs[1, i] + 0.5 * dv[1, i])
        if px:
            if xn < lox:
                xn += lx
            elif xn >= hix:
                xn -= lx
        if py:
            if yn < loy:
                yn += ly
            elif yn >= hiy:
                yn -= ly
        x[0, i] = xn
        x[1, i] = yn
        x0 = min(x0, xn)
        x1 = max(x1, xn)
        y0 = min(y0, yn)
        y1 = max(y1, yn)
    return x0, x1, y0, y1


@njit(cache=True, parallel=True)
def _permute_predict(
    perm,
    x,
    v,
    rho,
    m,
    ids,
    a,
    drho,
    gs,
    hdt,
    rho0,
    B,
    x2,
    v2,
    rho2,
    m2,
    ids2,
    vp,
    rhop,
    irhop,
    pr2,
    gsp,
    dv,
):
    """Gather the particle arrays into the cell order ``perm`` and form the predictor
    v* = v + dt/2 a + dv (dv: the last implicit viscous change, zero without it), rho* and
    the pressures."""
    for k in prange(perm.shape[0]):
        j = perm[k]
        gsp[0, k] = gs[0, j]
        gsp[1, k] = gs[1, j]
        x2[0, k] = x[0, j]
        x2[1, k] = x[1, j]
        vx = v[0, j]
        vy = v[1, j]
        v2[0, k] = vx
        v2[1, k] = vy
        r = rho[j]
        rho2[k] = r
        m2[k] = m[j]
        ids2[k] = ids[j]
        vp[0, k] = vx + hdt * a[0, j] + dv[0, j]
        vp[1, k] = vy + hdt * a[1, j] + dv[1, j]
        rp = r + hdt * drho[j]
        rhop[k] = rp
        ir = 1.0 / rp
        irhop[k] = ir
        pr2[k] = tait_pressure(rp, rho0, B) * ir * ir


@njit(cache=True, parallel=True)
def _shift_velocity(gs, v, s, dvs, vt):
    """dvs = s gs (the shift velocity v~ - v, s = dt/2 k_shift) and vt = v + dvs."""
    for i in prange(gs.shape[1]):
        ux = s * gs[0, i]
        uy = s * gs[1, i]
        dvs[0, i] = ux
        dvs[1, i] = uy
        vt[0, i] = v[0, i] + ux
        vt[1, i] = v[1, i] + uy


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _final_kick(v, rho, a, drho, fw, m, dt):
    """a += F_wall / m; v += dt/2 a; rho += dt/2 Drho; returns max |v|^2 (NaN if any is not
    finite)."""
    hdt = 0.5 * dt
    v2max = 0.0
    bad = 0
    for i in prange(v.shape[1]):
        im = 1.0 / m[i]
        ax = a[0, i] + fw[0, i] * im
        ay = a[1, i] + fw[1, i] * im
        a[0, i] = ax
        a[1, i] = ay
        vx = v[0, i] + hdt * ax
        vy = v[1, i] + hdt * ay
        v[0, i] = vx
        v[1, i] = vy
        rho[i] += hdt * drho[i]
        s = vx * vx + vy * vy + rho[i] * 0.0
        v2max = max(v2max, s)
        bad += 0 if s == s else 1
    return v2max if bad == 0 else np.nan


@njit(cache=True, parallel=True)
def _add_wall_accel(a, fw, m):
    for i in prange(a.shape[1]):
        a[0, i] += fw[0, i] / m[i]
        a[1, i] += fw[1, i] / m[i]


#: a particle faster than this many sound speeds means the fluid has blown up
V_BLOWUP = 10.0

#: cells per kernel support of the solver's cell list: None picks it by :func:`cell_split`;
#: 1 or 2 forces it (benchmarks/sph_channel.py --cells)
CELL_SPLIT: int | None = None


def cell_split(h: float, dx: float) -> int:
    """Cells per support of the cell list (:class:`~sph_client.neighbours.CellList`'s
    ``split``) for smoothing length h and particle spacing dx: 2 where a cell of half a
    support holds two particles or more ((h / dx)^2 >= 2, the default h = 1.5 dx), else 1
    (h = 1.3 dx: 1.7 particles per cell; with one cell per support a step costs about 0.7 of
    one with two, see :mod:`sph_client.neighbours`)."""
    if CELL_SPLIT is not None:
        return int(CELL_SPLIT)
    return 2 if h * h >= 2.0 * dx * dx else 1


class Integrator:
    """The particle state and its time step.

    Parameters
    ----------
    fluid : FluidParams
    x, v : (N, 2) arrays
        Initial positions (m) and velocities (m/s).
    rho, m : (N,) arrays
        Initial densities (kg/m^3) and masses (kg per unit depth).
    lo, hi, periodic :
        The box (m) and its periodicity (see :class:`~sph_client.neighbours.CellList`).
    dt : float
        Time step (s).
    walls : Surfaces or None
        Static walls (from the case), evaluated in the first part.
    surfaces : Surfaces or None
        Moving surfaces (from the server), evaluated in the second part.
    """

    def __init__(
        self,
        fluid: FluidParams,
        x,
        v,
        rho,
        m,
        lo,
        hi,
        periodic,
        dt: float,
        walls: Surfaces | None = None,
        surfaces: Surfaces | None = None,
        solids=None,
        guard: Surfaces | None = None,
        wall_dummies=None,
    ):
        self.fluid = fluid
        self.solids = solids  # DummySolids (sph_client.boundaries.dummy_solids) or None
        self.guard = guard  # the dummy solids' surfaces: repulsion only (no penetration)
        self.wall_dummies = wall_dummies  # DummyWalls (static walls as dummies) or None
        n = len(x)
        self.n = n
        self.dt = float(dt)
        self.walls = walls
        self.surfaces = surfaces
        self.x = np.ascontiguousarray(np.asarray(x, float).T)
        self.v = np.ascontiguousarray(np.asarray(v, float).T)
        self.rho = np.array(rho, float)
        self.m = np.array(m, float)
        # the particle spacing from the particles' volumes m / rho (dx^2 on the lattice)
        dx = math.sqrt(float(np.median(self.m / self.rho))) if n else fluid.h
        self.cells = CellList(fluid.support, lo, hi, periodic, n, split=cell_split(fluid.h, dx))
        self.ids = np.arange(n, dtype=np.int64)
        self.a = np.zeros((2, n))
        self.drho = np.zeros(n)
        self._x2 = np.empty_like(self.x)
        self._v2 = np.empty_like(self.v)
        self._rho2 = np.empty_like(self.rho)
        self._m2 = np.empty_like(self.m)
        self._ids2 = np.empty_like(self.ids)
        self.vp = np.empty_like(self.v)
        self.rhop = np.empty_like(self.rho)
        self.irhop = np.empty_like(self.rho)
        self.pr2 = np.empty_like(self.rho)
        self.fw = np.zeros((2, n))
        #: transport-velocity shift sums S (rates.fluid_rates) of the last evaluation, and
        #: those of the one before, in the current order (for completed_state)
        self.gs = np.zeros((2, n))
        self.gsp = np.zeros((2, n))
        #: the shift velocity v~ - v = dt/2 k_shift S of the last drift (m/s), current order,
        #: and the velocity the continuity equation sees, vt = v* + dvs
        self.dvs = np.zeros((2, n))
        self.vt = np.zeros((2, n))
        self._cv = viscous_coefficient(fluid)
        self._eta2 = (fluid.eta_over_h * fluid.h) ** 2
        self._morris = fluid.viscosity == "morris"
        self.t = 0.0
        self.steps = 0
        self.v2max = 0.0
        self.wall_fluid_s = 0.0
        self.wall_fsi_s = 0.0
        self._half_done = False
        #: the implicit viscous update (sph_client.viscous.ImplicitViscosity) or None
        self.viscous = None
        self._dv0 = np.zeros((2, n))

    def set_viscous_solver(self, solver) -> None:
        """Integrate the fluid's viscosity with ``solver`` (its ``solve`` replaces the
        velocities after each step's last kick) instead of in the explicit rates."""
        self.viscous = solver
        self._cv = 0.0

    def _dv(self) -> np.ndarray:
        """The last implicit viscous velocity change (2, N), in the order before this
        step's sort (zero without the implicit update): it enters the drift (half) and the
        predictor (whole), where the explicit scheme has the viscous acceleration in a_n,
        so that a particle held by stiff viscous coupling is not drifted and predicted with
        the explicit forces alone."""
        return self.viscous.dv if self.viscous is not None else self._dv0

    # -- the pieces --------------------------------------------------------------------------
    def _sort_and_predict(self, hdt: float, bbox=None) -> None:
        c = self.cells
        perm = c.build(self.x, bbox)
        f = self.fluid
        _permute_predict(
            perm,
            self.x,
            self.v,
            self.rho,
            self.m,
            self.ids,
            self.a,
            self.drho,
            self.gs,
            hdt,
            f.rho0,
            f.B,
            self._x2,
            self._v2,
            self._rho2,
            self._m2,
            self._ids2,
            self.vp,
            self.rhop,
            self.irhop,
            self.pr2,
            self.gsp,
            self._dv(),
        )
        self.x, self._x2 = self._x2, self.x
        self.v, self._v2 = self._v2, self.v
        self.rho, self._rho2 = self._rho2, self.rho
        self.m, self._m2 = self._m2, self.m
        self.ids, self._ids2 = self._ids2, self.ids

    def _fluid_and_walls(self) -> None:
        f = self.fluid
        if f.p_transport > 0.0:
            # the shift of the drift just made, then S at the new positions, fused into the
            # rates pass (rates.fluid_rates with vt and gs)
            _shift_velocity(self.gsp, self.vp, 0.5 * self.dt * f.k_shift, self.dvs, self.vt)
            fluid_rates(
                self.x,
                self.vp,
                self.rhop,
                self.irhop,
                self.pr2,
                self.m,
                f.h,
                self._cv,
                self._eta2,
                self._morris,
                f.gravity[0],
                f.gravity[1],
                self.a,
                self.drho,
                *self.cells.args(),
                self.vt,
                self.gs,
            )
        else:
            fluid_rates(
                self.x,
                self.vp,
                self.rhop,
                self.irhop,
                self.pr2,
                self.m,
                f.h,
                self._cv,
                self._eta2,
                self._morris,
                f.gravity[0],
                f.gravity[1],
                self.a,
                self.drho,
                *self.cells.args(),
            )
            self.gs[...] = 0.0
        self.fw[...] = 0.0
        if self.walls is not None:
            self.walls.apply(self.x, self.vp, self.cells, self.fw)
        if self.wall_dummies is not None:
            self.wall_dummies.apply(
                self.x,
                self.vp,
                self.rhop,
                self.pr2,
                self.m,
                self.cells,
                self.fw,
                self.drho,
                self.gs,
                self.dvs,
            )

    def initialise(self) -> None:
        """Rates at the initial state (no motion): call once before the first step."""
        self._sort_and_predict(0.0)
        self._fluid_and_walls()
        if self.surfaces is not None:
            self.surfaces.apply(self.x, self.vp, self.cells, self.fw)
        self._apply_solids()
        _add_wall_accel(self.a, self.fw, self.m)

    def _apply_solids(self) -> None:
        if self.guard is not None:
            self.guard.apply(self.x, self.vp, self.cells, self.fw)
        if self.solids is not None:
            self.solids.apply(
                self.x,
                self.vp,
                self.rhop,
                self.pr2,
                self.m,
                self.cells,
                self.fw,
                self.drho,
                self.gs,
                self.dvs,
            )

    def first_half(self) -> None:
        """Fluid-only first part of the next step (kick, drift, sort, fluid rates, walls)."""
        t0 = time.perf_counter()
        c = self.cells
        bbox = _kick_drift(
            self.x,
            self.v,
            self.rho,
            self.a,
            self.drho,
            self.gs,
            self.fluid.k_shift,
            self.dt,
            c.periodic[0],
            c.periodic[1],
            c.lo[0],
            c.lo[1],
            c.length[0],
            c.length[1],
            self._dv(),
        )
        self._sort_and_predict(0.5 * self.dt, bbox)
        self._fluid_and_walls()
        self._half_done = True
        self.wall_fluid_s = time.perf_counter() - t0

    def second_half(self) -> None:
        """Finish the step: moving surfaces (in their state at t_{n+1}) and the last kick."""
        if not self._half_done:
            raise RuntimeError("second_half() without first_half()")
        t0 = time.perf_counter()
        if self.surfaces is not None:
            self.surfaces.apply(self.x, self.vp, self.cells, self.fw)
        self._apply_solids()
        self.v2max = _final_kick(self.v, self.rho, self.a, self.drho, self.fw, self.m, self.dt)
        if self.viscous is not None and math.isfinite(self.v2max):
            self.viscous.solve(self.x, self.v, self.rho, self.m, self.cells, self.dt)
        self._half_done = False
        self.t += self.dt
        self.steps += 1
        self.wall_fsi_s = time.perf_counter() - t0
        self._check_speeds()

    def _check_speeds(self) -> None:
        """After a step: refuse non-finite velocities and a fluid that has broken down (a
        particle faster than V_BLOWUP c0), naming the time."""
        if not math.isfinite(self.v2max):
            raise FloatingPointError(f"particle velocities are not finite at t = {self.t:.6g} s")
        if self.v2max > (V_BLOWUP * self.fluid.c0) ** 2:
            raise FloatingPointError(
                f"a particle moves at {math.sqrt(self.v2max):.3g} m/s at t = {self.t:.6g} s, "
                f"more than {V_BLOWUP:g} times the speed of sound (c0 = {self.fluid.c0:g} m/s): "
                "the weakly compressible fluid has broken down"
            )

    def step(self) -> None:
        """One whole step (both parts)."""
        self.first_half()
        self.second_half()

    # -- state at the end of the last completed step ---------------------------------------
    def completed_state(self) -> dict[str, np.ndarray]:
        """x, v, a, gs (2, N), rho, drho, m (N,), ids: the state at the end of the last
        completed step, in the current slot order (copies); gs: the shift sums of the
        transport velocity (zero without ``p_transport``).

        After :meth:`first_half` the arrays hold t_{n+1} positions and half-step velocities;
        the step-end state is recovered exactly (to round-off) from the predictor, which was
        formed from it: a_n = 2 (v* - v_{n+1/2}) / dt, v_n = 2 v_{n+1/2} - v*,
        rho_n = 2 rho_{n+1/2} - rho*, r_n = r_{n+1} - dt (v_{n+1/2} + dt/2 a_b,n) (wrapped into
        the box).
        """
        if not self._half_done:
            return {
                "x": self.x.copy(),
                "v": self.v.copy(),
                "a": self.a.copy(),
                "rho": self.rho.copy(),
                "drho": self.drho.copy(),
                "m": self.m.copy(),
                "ids": self.ids.copy(),
                "gs": self.gs.copy(),
            }
        dt = self.dt
        # the last implicit viscous change, in this order (its solve has not run yet)
        dv = self._dv()[:, self.cells.perm] if self.viscous is not None else self._dv0
        x = self.x - dt * (self.v + (0.5 * dt * self.fluid.k_shift) * self.gsp + 0.5 * dv)
        c = self.cells
        for d in range(2):
            if c.periodic[d]:
                x[d] = c.lo[d] + np.mod(x[d] - c.lo[d], c.length[d])
        return {
            "x": x,
            "v": 2.0 * self.v - self.vp + dv,
            "a": 2.0 * (self.vp - self.v - dv) / dt,
            "rho": 2.0 * self.rho - self.rhop,
            "drho": 2.0 * (self.rhop - self.rho) / dt,
            "m": self.m.copy(),
            "ids": self.ids.copy(),
            "gs": self.gsp.copy(),
        }

    def load_state(self, st: dict, t: float, steps: int) -> None:
        """Replace the state by ``st`` (as from :meth:`completed_state`) at time t."""
        if st["x"].shape != self.x.shape:
            raise ValueError(f"state has {st['x'].shape[1]} particles, the model {self.n}")
        for k in ("x", "v", "a", "rho", "drho", "m", "ids"):
            getattr(self, k)[...] = st[k]
        # checkpoints written before the transport velocity have no gs: no shift to resume
        self.gs[...] = st["gs"] if "gs" in st else 0.0
        self.t = float(t)
        self.steps = int(steps)
        self._half_done = False

    # -- views in the original particle order ---------------------------------------------
    def ordered(self) -> dict[str, np.ndarray]:
        """x, v (N, 2), rho, p (N,) and m at the end of the last completed step, in the
        original particle order (copies)."""
        st = self.completed_state()
        inv = np.empty(self.n, np.int64)
        inv[st["ids"]] = np.arange(self.n)
        f = self.fluid
        rho = st["rho"][inv]
        s = rho / f.rho0
        return {
            "x": st["x"][:, inv].T.copy(),
            "v": st["v"][:, inv].T.copy(),
            "rho": rho,
            "p": f.B * (s**7 - 1.0),
            "m": st["m"][inv],
        }

    def momentum(self) -> np.ndarray:
        """Total particle momentum (kg m/s per unit depth)."""
        return (self.v * self.m).sum(axis=1)
