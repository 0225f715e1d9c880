"""The lattice Boltzmann fluid: lattice, unit conversion, immersed solids, forces."""

from __future__ import annotations

import numpy as np

from . import kernels
from .config import LBMConfig
from .geometry import AffineMap, LocalAffineMap, polygon_cells

#: numba threads when the fluid map does not say: one. A D2Q9 update is memory bound and one
#: core nearly saturates this machine's memory bandwidth; a second thread added little on a
#: quiet machine and cost up to 10x on a loaded one (docs/lbm.md, "Threads")
DEFAULT_THREADS = 1


class Lattice:
    """D2Q9 lattice of ``cfg`` stepped with the LB step ``dt`` (s), which may be shorter than
    ``cfg.dt_max`` (then tau is lowered: tau = 1/2 + 3 nu dt / dx^2).

    Conversions (lattice -> SI): length dx, time dt, density rho0, velocity dx/dt, force per
    unit depth rho0 dx^3 / dt^2 (momentum per cell and LB step / dt).
    """

    def __init__(self, cfg: LBMConfig, dt: float, state: np.ndarray | None = None):
        from fsi_common.numba_setup import set_threads

        self.cfg = cfg
        self.threads = set_threads(cfg.threads or DEFAULT_THREADS)
        self.dt = float(dt)
        self.dx = cfg.dx
        self.nx, self.ny = cfg.nx, cfg.ny
        self.tau = 0.5 + 3.0 * cfg.nu * self.dt / (self.dx * self.dx)
        self.omega = 1.0 / self.tau
        self.u_scale = self.dx / self.dt  # m/s per lattice velocity
        self.f_scale = cfg.rho0 * self.dx**3 / self.dt**2  # N/m per lattice force
        self.g = (cfg.gravity[0] * self.dt**2 / self.dx, cfg.gravity[1] * self.dt**2 / self.dx)
        self.perx, self.pery = bool(cfg.periodic[0]), bool(cfg.periodic[1])
        uw = np.zeros((4, 2))
        for k, side in enumerate(("bottom", "top", "left", "right")):
            uw[k] = np.asarray(cfg.wall_velocity(side)) / self.u_scale
        self.uw = uw
        self.f = np.empty((9, self.ny, self.nx))
        self.f2 = np.empty_like(self.f)
        if state is not None:
            self.f[...] = state
        else:
            self._initial()
        self.steps = 0
        # immersed cells (set by set_solids)
        self.cj = np.zeros(0, np.int64)
        self.ci = np.zeros(0, np.int64)
        self.B = np.zeros(0)
        self.eps = np.zeros(0)
        self.us = np.zeros((0, 2))
        self.force = np.zeros((0, 2))
        self._scratch = np.empty(9)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        x = self.cfg.lo[0] + (np.arange(self.nx) + 0.5) * self.dx
        y = self.cfg.lo[1] + (np.arange(self.ny) + 0.5) * self.dx
        return x, y

    def _initial(self) -> None:
        x, y = self.cell_centres()
        ux = np.zeros((self.ny, self.nx))
        uy = np.zeros_like(ux)
        vel = self.cfg.velocity
        if vel["type"] == "uniform":
            ux[:] = vel["value"][0]
            uy[:] = vel["value"][1]
        elif vel["type"] == "poiseuille":
            y0, y1, um = vel["y0"], vel["y1"], vel["umax"]
            s = np.clip((y - y0) / (y1 - y0), 0.0, 1.0)
            ux[:] = (4.0 * um * s * (1.0 - s))[:, None]
        kernels.equilibrium(self.f, np.ones_like(ux), ux / self.u_scale, uy / self.u_scale)

    # -- solids -------------------------------------------------------------------------------
    def solid_cells(self, poly: np.ndarray):
        """Cells covered by the closed polygon ``poly`` (n, 2) (m): wrapped (j, i), fraction
        eps, and the unwrapped cell centres (m)."""
        c = self.cfg
        j, i, eps = polygon_cells(
            np.ascontiguousarray(poly[:, 0]),
            np.ascontiguousarray(poly[:, 1]),
            c.lo[0],
            c.lo[1],
            self.dx,
            c.solid_subsamples,
        )
        xc = c.lo[0] + (i + 0.5) * self.dx
        yc = c.lo[1] + (j + 0.5) * self.dx
        if self.perx:
            i = np.mod(i, self.nx)
        if self.pery:
            j = np.mod(j, self.ny)
        keep = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        return j[keep], i[keep], eps[keep], np.stack([xc[keep], yc[keep]], axis=1)

    def weighting(self, eps: np.ndarray) -> np.ndarray:
        if self.cfg.psc_weighting == "linear":
            return eps.copy()
        t = self.tau - 0.5
        return eps * t / ((1.0 - eps) + t)

    def set_solids(self, cj, ci, eps, B, us) -> None:
        """The partially saturated cells: rows, columns, solid fraction, weighting B, solid
        velocity (m/s)."""
        self.eps = np.ascontiguousarray(eps, np.float64)
        self.cj = np.ascontiguousarray(cj, np.int64)
        self.ci = np.ascontiguousarray(ci, np.int64)
        self.B = np.ascontiguousarray(B, np.float64)
        self.us = np.ascontiguousarray(us / self.u_scale, np.float64)
        if self.force.shape[0] != len(self.cj):
            self.force = np.zeros((len(self.cj), 2))

    def impose_solid_velocity(self, eps: np.ndarray) -> None:
        """Start the virtual fluid under the solids moving with them: f = f^eq(rho, u) with
        u = (1 - eps) u_fluid + eps u_s at the immersed cells. A fully covered cell under
        Holdych's operator reverses its population's deviation from the solid's equilibrium
        every step and never damps it: a virtual fluid started at rest inside a turning body
        would make the body force alternate by 2 (m - rho0 u_s) per cell from step to step."""
        if not len(self.cj):
            return
        cj, ci = self.cj, self.ci
        f = self.f[:, cj, ci]
        rho = f.sum(axis=0)
        m = np.stack([kernels.CX.astype(float) @ f, kernels.CY.astype(float) @ f], 1)
        u = (1.0 - eps)[:, None] * m / rho[:, None] + eps[:, None] * self.us
        cu = u @ np.stack([kernels.CX, kernels.CY]).astype(float)
        usq = 1.5 * (u * u).sum(axis=1)
        self.f[:, cj, ci] = (
            kernels.W[None, :] * rho[:, None] * (1.0 + 3.0 * cu + 4.5 * cu * cu - usq[:, None])
        ).T

    # -- stepping -----------------------------------------------------------------------------
    def step(self) -> None:
        kernels.stream_collide(
            self.f, self.f2, self.omega, self.g[0], self.g[1], self.perx, self.pery, self.uw
        )
        if len(self.cj):
            kernels.solid_cells(
                self.f,
                self.f2,
                self.omega,
                self.g[0],
                self.g[1],
                self.perx,
                self.pery,
                self.uw,
                self.cj,
                self.ci,
                self.eps,
                self.B,
                self.us,
                self.force,
                self._scratch,
            )
        self.f, self.f2 = self.f2, self.f
        self.steps += 1

    def cell_forces(self) -> np.ndarray:
        """Force on the solid from each immersed cell in the last step (N/m), eq. 14."""
        return self.force * self.f_scale

    def cell_damping(self) -> np.ndarray:
        """d F_n / d u_s,n of each immersed cell (N s/m^2, times the 2x2 identity)."""
        return -2.0 * self.B * self.f_scale / self.u_scale

    # -- fields -------------------------------------------------------------------------------
    def fields(self):
        """rho (kg/m^3), ux, uy (m/s) as (ny, nx) arrays."""
        Bf = np.zeros((self.ny, self.nx))
        if len(self.cj):
            np.maximum.at(Bf, (self.cj, self.ci), self.B)
        rho = np.empty((self.ny, self.nx))
        ux = np.empty_like(rho)
        uy = np.empty_like(rho)
        kernels.moments(self.f, self.g[0], self.g[1], Bf, rho, ux, uy)
        return rho * self.cfg.rho0, ux * self.u_scale, uy * self.u_scale

    def pressure(self, rho: np.ndarray) -> np.ndarray:
        """p - p0 = c_s^2 (rho - rho0) (Pa)."""
        return (rho - self.cfg.rho0) * self.u_scale**2 / 3.0

    def finite(self) -> bool:
        return bool(np.isfinite(self.f[0].sum()))


class Body:
    """One closed surface: its node order along the polygon and its affine map."""

    def __init__(self, name: str, nodes: np.ndarray, fit_radius: float = 0.0):
        self.name = name
        self.fit_radius = fit_radius  # m; 0: one affine fit (lbm_worker.geometry)
        self.nodes = nodes  # global node indices in polygon order
        self.map: AffineMap | LocalAffineMap | None = None
        self.cells = None  # (j, i, eps, centres) of the last geometry
        self.x_last = None

    def update(self, lat: Lattice, x: np.ndarray) -> None:
        p = x[self.nodes]
        if self.x_last is not None and np.array_equal(p, self.x_last):
            return
        self.x_last = p.copy()
        self.map = AffineMap(p) if self.fit_radius <= 0 else LocalAffineMap(p, self.fit_radius)
        self.cells = lat.solid_cells(p)
