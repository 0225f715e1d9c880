"""Boundaries as surface force fields (the paper's eq. 7-8) on polylines.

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

Counterforces: every quadrature sample f_q at s_q acts, reversed, on the two nodes with the
linear shape functions, -(1 - s_q) f_q on node a and -s_q f_q on node b. The nodal forces of a
segment therefore sum to minus the force on the particle, sample by sample (to round-off), and,
the shape functions reproducing r'(s) exactly on a straight segment, their moment about any
point equals that of the reversed samples at r'(s_q): for the central repulsive field, minus
the particle's moment.

Linearisation: f_visc is linear in the node velocities, so with the moments
Phi_k = t L sum_q w_q s_q^k (1 - |r_rel,q| / rc_v) (k = 0, 1, 2) the nodal force derivatives are
exact and isotropic (a scalar times the 2 x 2 identity):

    d f_a / d v_a = -(Phi_0 - 2 Phi_1 + Phi_2),  d f_a / d v_b = d f_b / d v_a = -(Phi_1 - Phi_2),
    d f_b / d v_b = -Phi_2                       (particle velocities held fixed).

Default parameters (:func:`default_force_field`), tied to the particle spacing dx, the speed of
sound c0 and the viscosity mu, are documented in docs/sph.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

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


# -- binning of segments into the particle cells --------------------------------------------


@njit(cache=True)
def _bin_segments(X, seg, reach, ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly,
                  cnt, cstart, eseg, esx, esy, acells):
    """Enter each segment image into every cell within ``reach`` of it.

    The result is CSR over the active cells (those with an entry): ``acells[:na]`` the cells
    in ascending order, ``cstart[q]:cstart[q + 1]`` the entries of ``acells[q]``. The work is
    O(entries), not O(cells): ``cnt`` (one per cell) must be all zero on entry and is all zero
    again on return. Returns (number of entries, na), or (-entries, 0) when ``eseg`` is too
    short (the caller grows it and calls again).
    """
    m = seg.shape[0]
    hd = 0.5 * math.sqrt(csx * csx + csy * csy)
    total = 0
    na = 0
    for pas in range(2):
        for s in range(m):
            a = seg[s, 0]
            b = seg[s, 1]
            ax0 = X[0, a]
            ay0 = X[1, a]
            ex = X[0, b] - ax0
            ey = X[1, b] - ay0
            l2 = ex * ex + ey * ey
            bsx = -math.floor((ax0 - lox) / lx) * lx if px else 0.0
            bsy = -math.floor((ay0 - loy) / ly) * ly if py else 0.0
            for kx in range(-1, 2):
                if not px and kx != 0:
                    continue
                sx = bsx + kx * lx
                for ky in range(-1, 2):
                    if not py and ky != 0:
                        continue
                    sy = bsy + ky * ly
                    xa = ax0 + sx
                    ya = ay0 + sy
                    xmin = min(xa, xa + ex) - reach
                    xmax = max(xa, xa + ex) + reach
                    ymin = min(ya, ya + ey) - reach
                    ymax = max(ya, ya + ey) + reach
                    c0 = max(int(math.floor((xmin - ox) / csx)), 0)
                    c1 = min(int(math.floor((xmax - ox) / csx)), nx - 1)
                    r0 = max(int(math.floor((ymin - oy) / csy)), 0)
                    r1 = min(int(math.floor((ymax - oy) / csy)), ny - 1)
                    for cy in range(r0, r1 + 1):
                        yc = oy + (cy + 0.5) * csy
                        for cx in range(c0, c1 + 1):
                            xc = ox + (cx + 0.5) * csx
                            # distance from the cell centre to the segment
                            wx = xc - xa
                            wy = yc - ya
                            sp = (wx * ex + wy * ey) / l2 if l2 > 0.0 else 0.0
                            sp = min(max(sp, 0.0), 1.0)
                            dx = wx - sp * ex
                            dy = wy - sp * ey
                            lim = reach + hd
                            if dx * dx + dy * dy >= lim * lim:
                                continue
                            c = cy * nx + cx
                            if pas == 0:
                                if cnt[c] == 0:
                                    acells[na] = c
                                    na += 1
                                cnt[c] += 1
                            else:
                                e = cnt[c]
                                eseg[e] = s
                                esx[e] = sx
                                esy[e] = sy
                                cnt[c] = e + 1
        if pas == 0:
            acells[:na].sort()
            total = 0
            for q in range(na):
                c = acells[q]
                cstart[q] = total
                total += cnt[c]
                cnt[c] = cstart[q]  # from here on: the next free entry of cell c
            cstart[na] = total
            if total > eseg.shape[0]:
                for q in range(na):
                    cnt[acells[q]] = 0
                return -total, 0
    for q in range(na):
        cnt[acells[q]] = 0
    return total, na


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _interact(x, v, X, V, seg, k, t, rc, rcv, frac, glx, glw, start, cstart, eseg, esx, esy,
              acells, na, nch, fp, node_acc, seg_acc):
    """Force fields between the particles of the active cells and their candidate segments.

    ``fp`` (2, N) receives the particle forces (added); ``node_acc[ch]`` (2, nodes) and
    ``seg_acc[ch]`` (3, segments) the nodal counterforces and the moments t P_k, per chunk
    ``ch`` of active cells (summed by the caller), so that each thread writes only its own.
    """
    for ch in prange(nch):
        na_ = node_acc[ch]
        sa_ = seg_acc[ch]
        na_[:, :] = 0.0
        sa_[:, :] = 0.0
        q0 = ch * na // nch
        q1 = (ch + 1) * na // nch
        for qi in range(q0, q1):
            c = acells[qi]
            for i in range(start[c], start[c + 1]):
                xi = x[0, i]
                yi = x[1, i]
                vxi = v[0, i]
                vyi = v[1, i]
                sfx = 0.0
                sfy = 0.0
                for e in range(cstart[qi], cstart[qi + 1]):
                    s = eseg[e]
                    a = seg[s, 0]
                    b = seg[s, 1]
                    xa = X[0, a] + esx[e]
                    ya = X[1, a] + esy[e]
                    ex = X[0, b] + esx[e] - xa
                    ey = X[1, b] + esy[e] - ya
                    fx, fy, gx, gy, p0, p1, p2 = segment_integrals(
                        xi - xa, yi - ya, ex, ey, k, rc, rcv, frac, glx, glw)
                    if p0 == 0.0 and fx == 0.0 and fy == 0.0:
                        continue
                    # viscous field: -t [P0 (v_i - v_a) - P1 (v_b - v_a)] and its moment
                    rvx = vxi - V[0, a]
                    rvy = vyi - V[1, a]
                    dvx = V[0, b] - V[0, a]
                    dvy = V[1, b] - V[1, a]
                    fx -= t * (p0 * rvx - p1 * dvx)
                    fy -= t * (p0 * rvy - p1 * dvy)
                    gx -= t * (p1 * rvx - p2 * dvx)
                    gy -= t * (p1 * rvy - p2 * dvy)
                    sfx += fx
                    sfy += fy
                    na_[0, a] -= fx - gx
                    na_[1, a] -= fy - gy
                    na_[0, b] -= gx
                    na_[1, b] -= gy
                    sa_[0, s] += t * p0
                    sa_[1, s] += t * p1
                    sa_[2, s] += t * p2
                fp[0, i] += sfx
                fp[1, i] += sfy


@njit(cache=True)
def _reduce(node_acc, seg_acc, nch, f, mom):
    f[:, :] = 0.0
    mom[:, :] = 0.0
    for ch in range(nch):
        f += node_acc[ch]
        mom += seg_acc[ch]


class Surfaces:
    """A set of polylines with their force fields against the particles.

    Parameters
    ----------
    X, V : (nodes, 2) arrays
        Node positions (m) and velocities (m/s).
    segments : (M, 2) int array
        Node index pairs.
    ff : ForceField
        The force-field parameters.
    chunks : int
        Chunks of work per call (each with its own nodal accumulator).
    """

    def __init__(self, X, V, segments, ff: ForceField, chunks: int = 16):
        self.X = np.ascontiguousarray(np.asarray(X, float).T)
        self.V = np.ascontiguousarray(np.asarray(V, float).T)
        self.seg = np.ascontiguousarray(np.asarray(segments, np.int64).reshape(-1, 2))
        self.ff = ff
        nn, m = self.X.shape[1], self.seg.shape[0]
        self.glx, self.glw = gauss_legendre_01(ff.gauss)
        self.nch = max(1, int(chunks))
        self.node_acc = np.zeros((self.nch, 2, nn))
        self.seg_acc = np.zeros((self.nch, 3, m))
        self.f = np.zeros((2, nn))  #: nodal forces of the last call (2, nodes), N/m
        self.mom = np.zeros((3, m))  #: t P_0, t P_1, t P_2 per segment of the last call
        self._cnt = np.zeros(0, np.int64)
        self._cstart = np.zeros(1, np.int64)
        self._acells = np.zeros(0, np.int64)
        self._eseg = np.zeros(max(64, 8 * m), np.int64)
        self._esx = np.zeros(self._eseg.size)
        self._esy = np.zeros(self._eseg.size)
        if m and np.any(self.seg.max() >= nn):
            raise ValueError("segment node index out of range")

    @property
    def n_nodes(self) -> int:
        return self.X.shape[1]

    def set_state(self, X, V) -> None:
        """New node positions and velocities ((nodes, 2) arrays, m and m/s)."""
        self.X[...] = np.asarray(X).T
        self.V[...] = np.asarray(V).T

    def _bin(self, cells) -> int:
        nc = cells.nx * cells.ny
        if self._cnt.size < nc:
            self._cnt = np.zeros(nc, np.int64)
            self._cstart = np.zeros(nc + 1, np.int64)
            self._acells = np.zeros(nc, np.int64)
        per = cells.periodic
        args = (self.X, self.seg, self.ff.reach, cells.origin[0], cells.origin[1], cells.cs[0],
                cells.cs[1], cells.nx, cells.ny, per[0], per[1], cells.lo[0], cells.lo[1],
                cells.length[0] if per[0] else 1.0, cells.length[1] if per[1] else 1.0,
                self._cnt, self._cstart)
        total, na = _bin_segments(*args, self._eseg, self._esx, self._esy, self._acells)
        if total < 0:
            size = int(-total * 1.5) + 64
            self._eseg = np.zeros(size, np.int64)
            self._esx = np.zeros(size)
            self._esy = np.zeros(size)
            total, na = _bin_segments(*args, self._eseg, self._esx, self._esy, self._acells)
        return na

    def apply(self, x, v, cells, fp) -> None:
        """Add the force-field forces on the particles to ``fp`` (2, N), in N/m, and store
        the nodal counterforces in :attr:`f` and the viscous moments in :attr:`mom`.

        ``x``, ``v`` (2, N) are the particle positions and velocities in the cell order of
        ``cells`` (a built :class:`~sph_client.neighbours.CellList`)."""
        if self.seg.shape[0] == 0:
            self.f[...] = 0.0
            return
        na = self._bin(cells)
        ff = self.ff
        _interact(x, v, self.X, self.V, self.seg, ff.k, ff.t, ff.rc, ff.rcv, ff.frac,
                  self.glx, self.glw, cells.start, self._cstart, self._eseg, self._esx,
                  self._esy, self._acells, na, self.nch, fp, self.node_acc, self.seg_acc)
        _reduce(self.node_acc, self.seg_acc, self.nch, self.f, self.mom)

    def linearization(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """dfdv blocks (rows, cols as int32, blocks (K, 2, 2)) of the last :meth:`apply`.

        Four isotropic blocks per segment: (a, a), (a, b), (b, a), (b, b), in N s/m^2.
        """
        rows, cols = self.linearization_pattern()
        scal = self.linearization_scalars(self.mom)
        blocks = scal[:, None, None] * np.eye(2)[None, :, :]
        return rows, cols, blocks

    def linearization_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns (int32) of :meth:`linearization`'s blocks: fixed by the segments."""
        a, b = self.seg[:, 0], self.seg[:, 1]
        return (np.concatenate([a, a, b, b]).astype(np.int32),
                np.concatenate([a, b, a, b]).astype(np.int32))

    @staticmethod
    def linearization_scalars(mom) -> np.ndarray:
        """The blocks of :meth:`linearization` are these scalars times the identity, for the
        moments ``mom`` (3, segments) (:attr:`mom`, or a mean of them over sub-steps)."""
        p0, p1, p2 = mom
        d = p1 - p2
        return -np.concatenate([p0 - 2.0 * p1 + p2, d, d, p2])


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
    return float(np.trapezoid(u ** 4 * d, s)), float(np.trapezoid(u, s))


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


def ghost_shear_forces(h_over_dx: float, gap_over_dx: float = 0.5, viscosity: str = "morris",
                       eta_over_h: float = 0.01, layers: int = 3) -> np.ndarray:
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


def default_force_field(dx: float, h: float, c0: float, mu: float, rho0: float,
                        gap: float | None = None, viscosity: str = "morris",
                        eta_over_h: float = 0.01) -> ForceField:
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
