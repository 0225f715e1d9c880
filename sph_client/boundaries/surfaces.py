"""Surfaces: polylines with force fields against the particles, their bookkeeping and dfdv.

:class:`Surfaces` holds the nodes and segments of the walls and body surfaces, bins the
segments into the particle cells, evaluates the force fields of :mod:`.force_fields` (the
paper's eq. 7-8, :func:`~.force_fields.segment_integrals`) between the particles and their
candidate segments, and keeps the nodal counterforces and the viscous moments of each call,
from which :meth:`Surfaces.linearization` gives the exact dfdv blocks.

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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from .force_fields import ForceField, gauss_legendre_01, segment_integrals

# -- binning of segments into the particle cells --------------------------------------------


@njit(cache=True)
def _bin_segments(
    X,
    seg,
    reach,
    ox,
    oy,
    csx,
    csy,
    nx,
    ny,
    px,
    py,
    lox,
    loy,
    lx,
    ly,
    cnt,
    cstart,
    eseg,
    esx,
    esy,
    acells,
):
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
def _interact(
    x,
    v,
    X,
    V,
    seg,
    k,
    t,
    rc,
    rcv,
    frac,
    glx,
    glw,
    start,
    cstart,
    eseg,
    esx,
    esy,
    acells,
    na,
    nch,
    fp,
    node_acc,
    seg_acc,
):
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
                        xi - xa, yi - ya, ex, ey, k, rc, rcv, frac, glx, glw
                    )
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
        args = (
            self.X,
            self.seg,
            self.ff.reach,
            cells.origin[0],
            cells.origin[1],
            cells.cs[0],
            cells.cs[1],
            cells.nx,
            cells.ny,
            per[0],
            per[1],
            cells.lo[0],
            cells.lo[1],
            cells.length[0] if per[0] else 1.0,
            cells.length[1] if per[1] else 1.0,
            self._cnt,
            self._cstart,
        )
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
        _interact(
            x,
            v,
            self.X,
            self.V,
            self.seg,
            ff.k,
            ff.t,
            ff.rc,
            ff.rcv,
            ff.frac,
            self.glx,
            self.glw,
            cells.start,
            self._cstart,
            self._eseg,
            self._esx,
            self._esy,
            self._acells,
            na,
            self.nch,
            fp,
            self.node_acc,
            self.seg_acc,
        )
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
        return (
            np.concatenate([a, a, b, b]).astype(np.int32),
            np.concatenate([a, b, a, b]).astype(np.int32),
        )

    @staticmethod
    def linearization_scalars(mom) -> np.ndarray:
        """The blocks of :meth:`linearization` are these scalars times the identity, for the
        moments ``mom`` (3, segments) (:attr:`mom`, or a mean of them over sub-steps)."""
        p0, p1, p2 = mom
        d = p1 - p2
        return -np.concatenate([p0 - 2.0 * p1 + p2, d, d, p2])
