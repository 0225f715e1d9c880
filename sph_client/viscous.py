"""The implicit viscous update (``viscosity_solver: implicit``): Morris's viscous term integrated
by backward Euler, so that the explicit viscous limit dt <= 0.125 h^2 / nu no longer binds.

For the paper's "highly viscous" fluid the explicit step of the Morris term (Morris, Fox &
Zhu 1997, J. Comput. Phys. 136, eq. 12: dt <= 0.125 h^2 / nu) is far below the acoustic one
(0.25 h / c0) once nu > h c0 / 2. Here the viscous term leaves the explicit rates and is
applied once per step, after the step's last kick, as a velocity update at the step's end
positions and densities (operator splitting, first order in dt for the viscous part):

    m_i v_i + dt sum_j m_i m_j w_ij (v_i - v_j) + dt sum_d 2 m_i m_d w_id (v_i - u_d)
        = m_i v~_i,                   w_ij = -2 mu F_ij / (rho_i rho_j) >= 0,

with v~ the explicitly updated velocity, grad_i W_ij = F_ij r_ij (:mod:`sph_client.kernels`)
and the sums over the fluid neighbours j and the dummy particles d (walls and bodies, Adami,
Hu & Adams 2012). The matrix is the mass matrix plus dt times a weighted graph Laplacian:
symmetric positive definite, so it is solved by conjugate gradients with a Jacobi
preconditioner, matrix-free over the step's neighbour pairs (stored once per step), the two
velocity components together (the matrix is the same for both). This is the approach of
Weiler, Koschier, Brand & Bender (2018, "A physically consistent implicit viscosity solver for
SPH fluids", Comput. Graph. Forum 37), there with their own operator and here with Morris's,
the one the explicit scheme uses. Backward Euler damps every mode: no step limit comes from
the viscosity, only the acoustic, force and wall-friction limits remain.

No slip at dummy particles: in the implicit solve a dummy carries ``2 u_d - v_i`` (the mirror
of the fluid particle it meets across the wall, Morris et al. 1997's extrapolated boundary
velocity with equal distances) instead of Adami's Shepard-averaged ``2 u_d - v~_d``; the
term is then diagonal in the unknowns and the matrix stays symmetric. The viscous reactions
on the dummies (their nodal forces, midpoint couples and ``dfdv``) follow from the solved
velocities. Force-field walls and surfaces keep their explicit friction (and its step limit).

The matrix's assembly (the stored pairs and weights, the dummies' terms and reactions) is in
:mod:`sph_client.viscous_operator`; this module has the solver (conjugate gradients) and its
driver, :class:`ImplicitViscosity`.

Units: SI (m, s, kg/m^3, Pa s; masses per unit depth).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from .viscous_operator import BETA_MAX, _beta, _dummy_diag, _dummy_reactions, _pairs

__all__ = [
    "BETA_MAX",
    "DEFAULT_MAX_ITER",
    "DEFAULT_TOL",
    "SOLVERS",
    "ImplicitViscosity",
    "_beta",
    "configure",
    "neighbour_capacity",
]

#: the solver keys of the fluid map (sph_client.config) and their defaults
SOLVERS = ("explicit", "implicit")
DEFAULT_TOL = 1.0e-6
DEFAULT_MAX_ITER = 500


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _cg(nbr, wgt, cnt, diag, v, b, r, z, p, ap, tol2, max_iter):
    """Jacobi-preconditioned conjugate gradients for A v = b, the two components (rows of the
    (2, N) arrays) as two independent solves in lockstep, A_ii = diag_i, A_ij = -wgt[i, k]
    for j = nbr[i, k]; ``v`` holds the first guess and receives the solution. Stops when
    |r|^2 (both components) <= tol2 or after max_iter iterations; returns (iterations,
    |r|^2). One compiled call: no Python between the iterations."""
    n = v.shape[1]
    rzx = 0.0
    rzy = 0.0
    rr = 0.0
    for i in prange(n):
        sx = diag[i] * v[0, i]
        sy = diag[i] * v[1, i]
        for k in range(cnt[i]):
            j = nbr[i, k]
            w = wgt[i, k]
            sx -= w * v[0, j]
            sy -= w * v[1, j]
        rx = b[0, i] - sx
        ry = b[1, i] - sy
        r[0, i] = rx
        r[1, i] = ry
        id_ = 1.0 / diag[i]
        p[0, i] = rx * id_
        p[1, i] = ry * id_
        rzx += rx * rx * id_
        rzy += ry * ry * id_
        rr += rx * rx + ry * ry
    it = 0
    while rr > tol2 and it < max_iter:
        pax = 0.0
        pay = 0.0
        for i in prange(n):
            sx = diag[i] * p[0, i]
            sy = diag[i] * p[1, i]
            for k in range(cnt[i]):
                j = nbr[i, k]
                w = wgt[i, k]
                sx -= w * p[0, j]
                sy -= w * p[1, j]
            ap[0, i] = sx
            ap[1, i] = sy
            pax += p[0, i] * sx
            pay += p[1, i] * sy
        ax = rzx / pax if pax > 0.0 else 0.0
        ay = rzy / pay if pay > 0.0 else 0.0
        zx = 0.0
        zy = 0.0
        rr2 = 0.0
        for i in prange(n):
            v[0, i] += ax * p[0, i]
            v[1, i] += ay * p[1, i]
            rx = r[0, i] - ax * ap[0, i]
            ry = r[1, i] - ay * ap[1, i]
            r[0, i] = rx
            r[1, i] = ry
            id_ = 1.0 / diag[i]
            z[0, i] = rx * id_
            z[1, i] = ry * id_
            zx += rx * rx * id_
            zy += ry * ry * id_
            rr2 += rx * rx + ry * ry
        bx = zx / rzx if rzx > 0.0 else 0.0
        by = zy / rzy if rzy > 0.0 else 0.0
        rzx = zx
        rzy = zy
        rr = rr2
        for i in prange(n):
            p[0, i] = z[0, i] + bx * p[0, i]
            p[1, i] = z[1, i] + by * p[1, i]
        it += 1
    return it, rr


@njit(cache=True, parallel=True)
def _momenta(m, v, b):
    for i in prange(v.shape[1]):
        b[0, i] = m[i] * v[0, i]
        b[1, i] = m[i] * v[1, i]


@njit(cache=True, parallel=True)
def _guess(v, v0, dv, perm):
    """v0 = v (the explicit velocities); v += dv[:, perm] (the last step's viscous change,
    moved to this step's cell order: slot k holds the particle of the last slot perm[k])."""
    for k in prange(v.shape[1]):
        j = perm[k]
        v0[0, k] = v[0, k]
        v0[1, k] = v[1, k]
        v[0, k] += dv[0, j]
        v[1, k] += dv[1, j]


@njit(cache=True, parallel=True)
def _change(v, v0, dv):
    for k in prange(v.shape[1]):
        dv[0, k] = v[0, k] - v0[0, k]
        dv[1, k] = v[1, k] - v0[1, k]


def neighbour_capacity(h: float, dx: float) -> int:
    """Row length of the stored pairs: the lattice points within a support 2h, plus a margin
    for compression (the rows grow when a step needs more)."""
    return int(math.pi * (2.0 * h / dx + 1.0) ** 2) + 8


class ImplicitViscosity:
    """Backward-Euler Morris viscosity for an :class:`~sph_client.integrator.Integrator`
    (module docstring). ``dummies``: the dummy-particle sets (walls, solids) whose viscous
    terms it takes over; ``tol`` the CG tolerance on the residual's 2-norm relative to that
    of the right-hand side; ``max_iter`` the iteration cap (a solve that does not reach the
    tolerance raises FloatingPointError)."""

    def __init__(
        self,
        mu: float,
        h: float,
        dx: float,
        n: int,
        dummies=(),
        tol=DEFAULT_TOL,
        max_iter=DEFAULT_MAX_ITER,
        box=None,
        beta_max=BETA_MAX,
    ):
        self.cv = 2.0 * mu  # Morris: (mu_i + mu_j) = 2 mu
        #: the fluid box (lo, hi) beyond whose sides the wall dummies stand
        self.box = None if box is None else (np.asarray(box[0], float), np.asarray(box[1], float))
        self.bmax = float(beta_max)
        self._near = {}  # per dummy set: each dummy's wall (solids: nearest segment)
        self.h = float(h)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.dummies = list(dummies)
        cap = neighbour_capacity(h, dx)
        self.nbr = np.zeros((n, cap), np.int64)
        self.wgt = np.zeros((n, cap))
        self.cnt = np.zeros(n, np.int64)
        self.diag = np.zeros(n)
        self.mr = np.zeros(n)
        self.b = np.zeros((2, n))
        self.r = np.zeros((2, n))
        self.z = np.zeros((2, n))
        self.p = np.zeros((2, n))
        self.ap = np.zeros((2, n))
        #: iterations and relative residual of the last solve; iterations summed
        self.iterations = 0
        self.residual = 0.0
        self.total_iterations = 0
        self.solves = 0
        #: the last solve's viscous velocity change (2, N), in its cell order: the first
        #: guess of the next solve (it changes slowly from step to step)
        self.dv = np.zeros((2, n))
        self.v0 = np.zeros((2, n))
        self._tmp = {}  # per dummy set: its viscous reactions (2, D) and couples (D,)

    def _walls_of(self, d):
        """(nrm (2, D), dd (D,)): each dummy's unit normal towards its wall and its distance
        to it; the wall of a box dummy is the nearest point of the box, that of a body's
        dummy the nearest point of its nearest surface segment (found once, in the
        reference configuration; the segment then moves with the nodes)."""
        key = id(d)
        if self.bmax <= 0.0:  # the mirror rule needs no wall geometry
            if key not in self._near:
                self._near[key] = (np.zeros((2, d.n)), np.zeros(d.n))
            return self._near[key]
        if hasattr(d, "LT"):  # DummySolids: the nodes move
            X = d._sx
            if key not in self._near:
                from .boundaries.common import segment_distance

                xd = d.xd.T
                dist = np.stack(
                    [
                        segment_distance(xd, X[d._sa[k] : d._sa[k] + 1], X[d._sb[k] : d._sb[k] + 1])
                        for k in range(len(d._sa))
                    ],
                    axis=1,
                )
                self._near[key] = dist.argmin(axis=1)
            k = self._near[key]
            a = X[d._sa[k]]
            e = X[d._sb[k]] - a
            xd = d.xd.T
            s_ = np.clip(np.sum((xd - a) * e, axis=1) / np.maximum(np.sum(e * e, 1), 1e-300), 0, 1)
            pw = a + s_[:, None] * e
        else:
            if key in self._near:
                return self._near[key]
            if self.box is None:
                raise ValueError("ImplicitViscosity: wall dummies need the fluid box")
            xd = d.xd.T
            pw = np.clip(xd, self.box[0], self.box[1])
        g = pw - xd
        dd = np.hypot(g[:, 0], g[:, 1])
        nrm = np.ascontiguousarray((g / np.maximum(dd, 1e-300)[:, None]).T)
        out = (nrm, np.ascontiguousarray(dd))
        if not hasattr(d, "LT"):
            self._near[key] = out
        return out

    def _geo(self, c):
        return (
            c.origin[0],
            c.origin[1],
            c.cs[0],
            c.cs[1],
            c.start,
            c.nx,
            c.ny,
            c.periodic[0],
            c.periodic[1],
            c.lo[0],
            c.lo[1],
            c.length[0] if c.periodic[0] else 1.0,
            c.length[1] if c.periodic[1] else 1.0,
            c.split,
        )

    def solve(self, x, v, rho, m, cells, dt: float) -> None:
        """Replace ``v`` (2, N, cell order of ``cells``) by the backward-Euler viscous update
        over ``dt`` at positions ``x`` and densities ``rho``; add the reactions to the
        dummies."""
        while True:
            big = _pairs(
                x,
                rho,
                m,
                self.mr,
                self.h,
                self.cv,
                dt,
                self.nbr,
                self.wgt,
                self.cnt,
                self.diag,
                *cells.args(),
            )
            if big <= self.nbr.shape[1]:
                break
            n = len(m)
            self.nbr = np.zeros((n, big + 8), np.int64)
            self.wgt = np.zeros((n, big + 8))
        _momenta(m, v, self.b)
        geo = self._geo(cells)
        for d in self.dummies:
            nrm, dd = self._walls_of(d)
            _dummy_diag(
                d.xd,
                d.ud,
                d.active,
                nrm,
                dd,
                self.bmax,
                d.vol,
                x,
                rho,
                m,
                self.h,
                self.cv,
                dt,
                self.diag,
                self.b,
                *geo,
            )
        nb = max(float(np.vdot(self.b, self.b)), 1e-300)
        _guess(v, self.v0, self.dv, cells.perm)
        it, rr = _cg(
            self.nbr,
            self.wgt,
            self.cnt,
            self.diag,
            v,
            self.b,
            self.r,
            self.z,
            self.p,
            self.ap,
            self.tol * self.tol * nb,
            self.max_iter,
        )
        if rr > self.tol * self.tol * nb or not math.isfinite(rr):
            raise FloatingPointError(
                f"the implicit viscous solve did not converge in {self.max_iter} "
                f"iterations (relative residual {math.sqrt(rr / nb):.3g}, "
                f"tolerance {self.tol:g}): fluid key viscous_max_iter"
            )
        _change(v, self.v0, self.dv)
        self.iterations = it
        self.residual = math.sqrt(rr / nb)
        self.total_iterations += it
        self.solves += 1
        for d in self.dummies:
            self._reactions(d, x, v, rho, m, geo)

    def _reactions(self, d, x, v, rho, m, geo) -> None:
        fv, mv = self._tmp.get(id(d), (None, None))
        if fv is None:
            fv, mv = np.zeros((2, d.n)), np.zeros(d.n)
            self._tmp[id(d)] = (fv, mv)
        nrm, dd = self._walls_of(d)
        _dummy_reactions(
            d.xd,
            d.ud,
            d.active,
            nrm,
            dd,
            self.bmax,
            d.vol,
            x,
            v,
            rho,
            m,
            self.h,
            self.cv,
            d.fd,
            d.cd,
            d.md,
            d.cmd,
            fv,
            mv,
            *geo,
        )
        if hasattr(d, "LT"):  # DummySolids: their nodal forces (as DummySolids.apply)
            d.f[0] += d.LT @ fv[0]
            d.f[1] += d.LT @ fv[1]
            if d.midpoint_torque:
                M = np.bincount(d._body_of, mv, minlength=len(d._polys))
                for b, e in d._couple_arms():
                    d.f[0, d._polys[b]] += M[b] * e[:, 0]
                    d.f[1, d._polys[b]] += M[b] * e[:, 1]
        else:  # DummyWalls: the total force
            d.force[0] += fv[0].sum()
            d.force[1] += fv[1].sum()


def configure(model) -> None:
    """Switch a :class:`~sph_client.model.FluidModel` to the implicit viscous update when its
    fluid map asks for it (``viscosity_solver: implicit``): the explicit viscous terms (fluid
    and dummies) are turned off, the solver installed in the integrator, and the viscous
    limits dropped from the stable step (``model.dt_limits`` keeps them, renamed
    ``viscous (implicit)``). A no-op for ``explicit``."""
    cfg = model.cfg
    if getattr(cfg, "viscosity_solver", "explicit") != "implicit":
        return
    it = model.integrator
    dummies = [d for d in (model.wall_dummies, model.solids) if d is not None]
    for d in dummies:
        d._cv = 0.0
    solver = ImplicitViscosity(
        cfg.mu,
        cfg.h,
        cfg.dx,
        it.n,
        dummies,
        cfg.viscous_tolerance,
        cfg.viscous_max_iter,
        box=(cfg.lo, cfg.hi),
    )
    it.set_viscous_solver(solver)
    lim = dict(model.dt_limits)
    for k in ("viscous", "viscous+wall_viscous"):
        if k in lim:
            lim[f"{k} (implicit)"] = lim.pop(k)
    model.dt_limits = lim
    model.dt_stable = min(v for k, v in lim.items() if not k.endswith("(implicit)"))
    model.dt = cfg.dt if cfg.dt is not None else model.dt_stable
    it.dt = model.dt
    if it.steps == 0 and not it._half_done:
        it.initialise()  # the initial rates without the explicit viscous terms
