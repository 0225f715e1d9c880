"""The wall model: surface force fields on polylines (the paper's eq. 7-8) and their defaults.

Every wall and body surface is a polyline: nodes (positions x_a, velocities v_a) and
segments (a, b) between them. A point of a segment is r'(s) = (1 - s) x_a + s x_b and moves
with v'(s) = (1 - s) v_a + s v_b, s in [0, 1] (linear shape functions). A particle i at r_i
with velocity v_i feels, from each segment of length L (eq. 7),

    F_i = L int_0^1 [ f_rep(r_rel) + f_visc(r_rel, v_rel) ] ds,
    r_rel = r_i - r'(s),   v_rel = v_i - v'(s),

with the force densities of eq. 8 (Schoergenhumer, Seil, Pirker, Gerstmayr 2013; details in
Schoergenhumer, Gruber, Gerstmayr 2013, Multibody Syst. Dyn. 30),

    f_rep  = k (1 - |r_rel| / rc)^4 r_rel / rc            for |r_rel| < rc,
    f_visc = - t v_rel (1 - |r_rel| / rc_v)               for |r_rel| < rc_v,

both zero beyond their range; rc_v = rc unless the case separates them. In 2D all forces are
per unit depth: k in N/m^2, t in N s/m^3, F_i in N/m.

Quadrature (the paper's adaptive refinement): for each particle the segment is first clipped
to the chord inside the circle |r_rel| < rc (outside it the integrand vanishes, and at its edge
the viscous density has a kink), then the chord is halved recursively until every piece is
shorter than ``frac * rc`` (default 1/4), and each piece is integrated with an n-point
Gauss-Legendre rule (default 3). The refinement is local: only the part of a segment near a
particle is refined, for that particle.

Their counterforces on the nodes and the linearisation in the node velocities are in
:mod:`.surfaces` (:class:`~.surfaces.Surfaces`, a set of polylines against the particles).

Default parameters (:func:`default_force_field`), tied to the particle spacing dx, the speed of
sound c0 and the viscosity mu, are documented in docs/sph.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fsi_common.numba_setup import FASTMATH

#: subdivision: pieces shorter than FRAC * rc; GAUSS points per piece
FRAC = 0.25
GAUSS = 3


@dataclass(frozen=True)
class ForceField:
    """Parameters of the surface force fields (eq. 8), SI units per unit depth.

    Attributes
    ----------
    k : repulsion scale, N/m^2
    t : viscous scale, N s/m^3
    rc : interaction range of the repulsion (and of the viscous field unless rc_visc), m
    rc_visc : interaction range of the viscous field, m (None: rc)
    frac : pieces of the quadrature are shorter than frac * rc
    gauss : Gauss-Legendre points per piece
    """

    k: float
    t: float
    rc: float
    rc_visc: float | None = None
    frac: float = FRAC
    gauss: int = GAUSS

    @property
    def rcv(self) -> float:
        return self.rc if self.rc_visc is None else self.rc_visc

    @property
    def reach(self) -> float:
        return max(self.rc, self.rcv)


def gauss_legendre_01(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss-Legendre nodes and weights on [0, 1] (the weights sum to 1)."""
    xg, wg = np.polynomial.legendre.leggauss(int(n))
    return 0.5 * (xg + 1.0), 0.5 * wg


# -- integrals over one segment ----------------------------------------------------------------


@njit(cache=True, inline="always")
def _chord(wx, wy, ex, ey, l2, rc):
    """Parameter interval [s0, s1] of the segment inside |r_rel| < rc (s1 <= s0: none)."""
    we = wx * ex + wy * ey
    disc = we * we - l2 * (wx * wx + wy * wy - rc * rc)
    if disc <= 0.0 or l2 <= 0.0:
        return 0.0, 0.0
    sq = math.sqrt(disc)
    return max((we - sq) / l2, 0.0), min((we + sq) / l2, 1.0)


@njit(cache=True, inline="always")
def _pieces(length, lmax):
    n = 1
    while length >= lmax * n and n < 1 << 20:
        n *= 2
    return n


@njit(cache=True, fastmath=FASTMATH)
def segment_integrals(wx, wy, ex, ey, k, rc, rcv, frac, glx, glw):
    """Integrals of eq. 7 over one segment for a particle at r_a + (wx, wy).

    Parameters
    ----------
    wx, wy : float
        Particle position relative to node a (m).
    ex, ey : float
        Segment vector x_b - x_a (m).
    k, rc, rcv : float
        Repulsion scale (N/m^2), its range and the viscous range (m).
    frac : float
        Pieces shorter than frac * rc (of the range being integrated).
    glx, glw : arrays
        Gauss-Legendre nodes and weights on [0, 1].

    Returns
    -------
    (Fx, Fy, Gx, Gy, P0, P1, P2)
        F: repulsive force on the particle (N/m); G: its first moment sum s_q f_q (node b's
        share, reversed); P_k = L sum_q w_q s_q^k (1 - r_q / rcv), in m (multiply by t).
    """
    l2 = ex * ex + ey * ey
    ln = math.sqrt(l2)
    fx = 0.0
    fy = 0.0
    gx = 0.0
    gy = 0.0
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    nq = glx.shape[0]
    same = rc == rcv
    for field in range(2):
        r_c = rc if field == 0 else rcv
        if field == 1 and same:
            break
        s0, s1 = _chord(wx, wy, ex, ey, l2, r_c)
        if s1 <= s0:
            continue
        npc = _pieces((s1 - s0) * ln, frac * r_c)
        ds = (s1 - s0) / npc
        inv = 1.0 / r_c
        for ip in range(npc):
            base = s0 + ds * ip
            for q in range(nq):
                s = base + ds * glx[q]
                wq = glw[q] * ds * ln
                rx = wx - s * ex
                ry = wy - s * ey
                r = math.sqrt(rx * rx + ry * ry)
                if field == 0:
                    u = max(1.0 - r * inv, 0.0)
                    u2 = u * u
                    g = k * u2 * u2 * inv * wq
                    fx += g * rx
                    fy += g * ry
                    gx += s * g * rx
                    gy += s * g * ry
                    if same:
                        p0 += u * wq
                        p1 += s * u * wq
                        p2 += s * s * u * wq
                else:
                    u = max(1.0 - r * inv, 0.0) * wq
                    p0 += u
                    p1 += s * u
                    p2 += s * s * u
    return fx, fy, gx, gy, p0, p1, p2


# -- defaults and limits ------------------------------------------------------------------------


def wall_force_profile(d_over_rc: float, n: int = 2001) -> tuple[float, float]:
    """For a particle at distance d from a straight, infinite wall: the normal repulsion per
    unit k rc and the viscous coefficient per unit t rc (both dimensionless)."""
    d = float(d_over_rc)
    if d >= 1.0:
        return 0.0, 0.0
    half = math.sqrt(1.0 - d * d)
    s = np.linspace(-half, half, n)
    r = np.hypot(d, s)
    u = np.clip(1.0 - r, 0.0, None)
    return float(np.trapezoid(u**4 * d, s)), float(np.trapezoid(u, s))


#: maximum of |d F_n / d d| per unit k for a straight wall (at d -> 0: int 2 (1-s)^4 ds = 2/5)
REPULSION_STIFFNESS = 0.4
#: safety factors of the wall limits: dt <= C_K sqrt(m / K), dt <= C_T m / (t rc_v)
CFL_WALL_K = 0.5
CFL_WALL_T = 0.5


def wall_time_step(ff: ForceField, mass: float) -> dict:
    """Time-step limits (s) of the force fields for particles of mass ``mass`` (kg/m).

    The repulsion of a straight wall is a spring of stiffness at most 0.4 k (N/m^2 per m of
    approach); the viscous field a damper of coefficient at most t rc_v (its value at d = 0).
    """
    lim = {}
    if ff.k > 0:
        lim["wall_repulsion"] = CFL_WALL_K * math.sqrt(mass / (REPULSION_STIFFNESS * ff.k))
    if ff.t > 0:
        lim["wall_viscous"] = CFL_WALL_T * mass / (ff.t * ff.rcv)
    return lim


#: the repulsion holds a wall pressure up to P_HOLD rho0 c0^2 at its peak (see default rule)
P_HOLD = 0.1
#: peak of the line-integrated repulsion per unit k rc, at d = 0.22 rc (wall_force_profile)
REPULSION_PEAK = 0.04666


def ghost_shear_forces(
    h_over_dx: float,
    gap_over_dx: float = 0.5,
    viscosity: str = "morris",
    eta_over_h: float = 0.01,
    layers: int = 3,
) -> np.ndarray:
    """Viscous force that the missing half-space beyond a flat wall would exert on each of the
    first ``layers`` lattice rows in a linear shear flow u = gamma y (no slip at y = 0).

    In units of mu gamma dx per particle (negative: a drag). The fluid fills the square
    lattice y_k = gap + (k - 1) dx; the missing region is its mirror continuation, moving
    with the linear profile u = gamma y < 0, as the SPH sums of :mod:`sph_client.fluid`
    would see it (Morris or eq.-6 form). On a full lattice the sum over all rows equals the
    discrete viscosity of the lattice times the wall shear stress.
    """
    from ..kernels import grad_factor

    h = float(h_over_dx)
    eta2 = (eta_over_h * h) ** 2
    reach = int(math.ceil(2.0 * h)) + 2
    out = np.zeros(layers)
    for k in range(layers):
        yk = gap_over_dx + k
        s = 0.0
        for jy in range(1, reach + 2):
            yj = gap_over_dx - jy  # ghost rows: mirror continuation of the lattice
            ry = yk - yj
            for ix in range(-reach, reach + 1):
                rx = float(ix)
                r2 = rx * rx + ry * ry
                f = grad_factor(math.sqrt(r2), h)
                if viscosity == "morris":
                    s += 2.0 * f * ry * r2 / (r2 + eta2)
                else:  # eq. 6: -m Pi F r_x with Pi = -8 mu (v.r) / (rho^2 (r^2 + eta^2))
                    s += 8.0 * f * ry * rx * rx / (r2 + eta2)
        out[k] = s
    return out


def default_force_field(
    dx: float,
    h: float,
    c0: float,
    mu: float,
    rho0: float,
    gap: float | None = None,
    viscosity: str = "morris",
    eta_over_h: float = 0.01,
) -> ForceField:
    """The default force-field parameters for particle spacing ``dx`` (documented rule).

    * Repulsion range rc = wall gap (dx / 2): a particle of the initial lattice next to a
      flat wall feels no repulsion, so the fluid at rest is not compressed by its walls.
    * k: the peak of the line-integrated repulsion (0.0467 k rc at d = 0.22 rc) holds a wall
      pressure P_HOLD rho0 c0^2 = 0.1 rho0 c0^2 over a particle's share dx of the wall,
      k = P_HOLD rho0 c0^2 dx / (0.0467 rc). Tait pressures of a weakly compressible run stay
      near 0.01 rho0 c0^2 (1 % density variation at Mach 0.1), so this is a tenfold margin.
    * Viscous range rc_v and scale t: chosen so that in a linear shear flow over a flat wall
      the force field on the first two lattice rows equals exactly the viscous force that the
      missing fluid beyond the wall would exert (:func:`ghost_shear_forces`); the flow then
      has no slip at the wall line. rc_v follows from the ratio of the two rows' forces, t
      from the first row: t = -G_1 mu dx / (d_1 rc_v P(d_1 / rc_v)), P the dimensionless
      viscous profile of :func:`wall_force_profile`. For h = 1.5 dx (Morris term):
      rc_v = 1.65 dx, t = 1.45 mu / dx.
    """
    gap = 0.5 * dx if gap is None else float(gap)
    g = gap / dx
    rc = gap
    k = P_HOLD * rho0 * c0 * c0 * dx / (REPULSION_PEAK * rc)
    G = ghost_shear_forces(h / dx, g, viscosity, eta_over_h, layers=2)
    d1, d2 = g, g + 1.0
    want = G[1] / G[0]

    def ratio(rcv: float) -> float:
        p1 = wall_force_profile(d1 / rcv)[1]
        p2 = wall_force_profile(d2 / rcv)[1]
        return (d2 * p2) / (d1 * p1)

    lo_, hi_ = d2, max(4.0 * h / dx, d2 + 1.0)
    if want <= 0.0:
        rcv = d2
    else:
        for _ in range(60):
            mid = 0.5 * (lo_ + hi_)
            if ratio(mid) < want:
                lo_ = mid
            else:
                hi_ = mid
        rcv = 0.5 * (lo_ + hi_)
    p1 = wall_force_profile(d1 / rcv)[1]
    t = -float(G[0]) * mu / (d1 * rcv * p1)  # units of dx: t dx = -G1 mu / (d1 rcv P)
    return ForceField(k=k, t=t / dx, rc=rc, rc_visc=rcv * dx)
