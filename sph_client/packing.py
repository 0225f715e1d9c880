"""Particle packing: the initial fluid particles spread evenly around bodies off the lattice.

The fluid starts on a square lattice of spacing dx (:mod:`sph_client.setup`). Beside a wall
or body that lies on the lattice, the first row sits dx/2 from the surface and every
particle has the kernel sum of the lattice. Beside a surface that does not (a slanted fibre,
a circle), the wall gap leaves out the points closer than ``wall_gap dx``, a strip as wide as
the gap along the surface, and the nearest dummy particles inside the body sit anywhere
between 0 and dx behind it. The transport velocity (``p_transport``) then moves the fluid
into those strips: a confined fluid expands by their share of its volume (1.6 % for the 20
fibres of cases/fibres_obstacle.yaml, 1.9 % around a 16 x 3 dx bar in a 40 x 30 dx box) and
goes into tension, slowly (-13.7 Pa after 400 steps, -30 Pa after 12,800, with
rho0 c0^2 = 4000 Pa), until it cavitates behind a body.

Packing keeps every lattice point outside the solids (the right number of particles for the
fluid's area) and moves them, before the first step, down the gradient of their kernel sum
with the dummy particles (walls and bodies) held fixed, as the particle shifting of Lind et
al. (2012, J. Comput. Phys. 231, 1499, eq. 9) and the packing of Colagrossi et al. (2012,
Comput. Phys. Commun. 183, 1641) do::

    dx_i = -beta h^2 sum_j V_j grad_i W_ij,   V_j = dx^2 (fluid and dummy particles),

limited to ``max_move dx`` per iteration, until the largest move is below ``tol dx``; no
move crosses a surface or comes nearer than ``standoff dx`` to one. That
sum is the transport velocity's (:mod:`sph_client.rates`, ``gs`` with m_j / rho0 = V_j): a
packed fluid gives it nothing to fill. The fluid then starts at rho0 with its full volume.

Each iteration bins the particles into cells of one support (a counting sort) and gathers
each fluid particle's sum over the 3 x 3 cells around it (numba, parallel): O(N) work per
iteration, done once before the run.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .kernels import GRAD_2D, SUPPORT

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PackingResult:
    """The packed positions (N, 2) and how the packing went."""

    x: np.ndarray
    iterations: int
    #: the largest move of the last iteration, in dx
    last_move: float
    #: the largest |h sum_j V_j grad_i W_ij| before and after (dimensionless)
    residual_before: float
    residual_after: float
    converged: bool


@njit(cache=True, nogil=True)
def _cells(x, origin, cs, nc, periodic, box):
    """Counting sort of the particles (fluid and fixed) into square cells of side >= the
    support: (order, start) with the particles of cell c at order[start[c]:start[c+1]]."""
    n = len(x)
    cid = np.empty(n, np.int64)
    for p in range(n):
        c = np.empty(2, np.int64)
        for d in range(2):
            u = x[p, d] - origin[d]
            if periodic[d]:
                u -= box[d] * np.floor(u / box[d])
            k = int(u // cs[d])
            c[d] = min(max(k, 0), nc[d] - 1)
        cid[p] = c[1] * nc[0] + c[0]
    start = np.zeros(nc[0] * nc[1] + 1, np.int64)
    for p in range(n):
        start[cid[p] + 1] += 1
    for c in range(nc[0] * nc[1]):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for p in range(n):
        order[fill[cid[p]]] = p
        fill[cid[p]] += 1
    return order, start, cid


@njit(cache=True, parallel=True, nogil=True)
def _gradient_sums(x, order, start, cid, nc, periodic, box, h, vol, n):
    """sum_j V_j grad_i W_ij (n, 2) of the first n particles (the fluid) over every particle
    within the support, in 1/m (gather form: each particle writes its own entry)."""
    g = np.zeros((n, 2))
    fac = vol * GRAD_2D / (h * h * h * h)
    for a in prange(n):
        cx = cid[a] % nc[0]
        cy = cid[a] // nc[0]
        gx = 0.0
        gy = 0.0
        for oy in range(-1, 2):
            ky = cy + oy
            if periodic[1]:
                ky %= nc[1]
            elif ky < 0 or ky >= nc[1]:
                continue
            for ox in range(-1, 2):
                kx = cx + ox
                if periodic[0]:
                    kx %= nc[0]
                elif kx < 0 or kx >= nc[0]:
                    continue
                c = ky * nc[0] + kx
                for q in range(start[c], start[c + 1]):
                    b = order[q]
                    dx = x[a, 0] - x[b, 0]
                    dy = x[a, 1] - x[b, 1]
                    if periodic[0]:
                        dx -= box[0] * np.round(dx / box[0])
                    if periodic[1]:
                        dy -= box[1] * np.round(dy / box[1])
                    t = 1.0 - 0.5 * np.sqrt(dx * dx + dy * dy) / h
                    if t > 0.0:
                        f = fac * t * t * t  # F(r) V; grad_i W_ij = F r_ij
                        gx += f * dx
                        gy += f * dy
        g[a, 0] = gx
        g[a, 1] = gy
    return g


@njit(cache=True, nogil=True)
def _segment_cells(a, b, origin, cs, nc, periodic, box, pad):
    """CSR lists (start, items) of the segments whose bounding box, widened by ``pad``,
    meets each cell (periodic sides wrapped)."""
    ncell = nc[0] * nc[1]
    count = np.zeros(ncell + 1, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(ncell):
                count[c + 1] += count[c]
            items = np.empty(count[ncell], np.int64)
            fill = count[:-1].copy()
        for s in range(len(a)):
            k0 = np.empty(2, np.int64)
            k1 = np.empty(2, np.int64)
            for d in range(2):
                lo_ = min(a[s, d], b[s, d]) - pad - origin[d]
                hi_ = max(a[s, d], b[s, d]) + pad - origin[d]
                k0[d] = int(np.floor(lo_ / cs[d]))
                k1[d] = int(np.floor(hi_ / cs[d]))
                if not periodic[d]:
                    k0[d] = max(k0[d], 0)
                    k1[d] = min(k1[d], nc[d] - 1)
                elif k1[d] - k0[d] >= nc[d]:
                    k0[d] = 0
                    k1[d] = nc[d] - 1
            for ky in range(k0[1], k1[1] + 1):
                for kx in range(k0[0], k1[0] + 1):
                    c = (ky % nc[1]) * nc[0] + (kx % nc[0])
                    if pass_ == 0:
                        count[c + 1] += 1
                    else:
                        items[fill[c]] = s
                        fill[c] += 1
    return count, items


@njit(cache=True, nogil=True)
def _crosses(p, q, a, b):
    """Whether the move p -> q crosses the segment a-b (proper or touching)."""
    d1x = q[0] - p[0]
    d1y = q[1] - p[1]
    d2x = b[0] - a[0]
    d2y = b[1] - a[1]
    den = d1x * d2y - d1y * d2x
    if den == 0.0:
        return False
    ex = a[0] - p[0]
    ey = a[1] - p[1]
    t = (ex * d2y - ey * d2x) / den
    u = (ex * d1y - ey * d1x) / den
    return 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0


@njit(cache=True, nogil=True)
def _distance(p, a, b):
    """Distance of point p from the segment a-b."""
    ex = b[0] - a[0]
    ey = b[1] - a[1]
    ll = ex * ex + ey * ey
    t = 0.0 if ll == 0.0 else ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / ll
    t = min(max(t, 0.0), 1.0)
    dx = p[0] - a[0] - t * ex
    dy = p[1] - a[1] - t * ey
    return np.sqrt(dx * dx + dy * dy)


@njit(cache=True, parallel=True, nogil=True)
def _hold_crossings(x, step, n, sa, sb, sstart, sitems, origin, cs, nc, periodic, box, standoff):
    """Zero the step of every fluid particle whose move would cross a surface segment (into a
    body, or through a thin one), or bring it nearer than ``standoff`` to one; returns how
    many were held."""
    held = np.zeros(n, np.int64)
    for i in prange(n):
        if step[i, 0] == 0.0 and step[i, 1] == 0.0:
            continue
        k = np.empty(2, np.int64)
        for d in range(2):
            u = x[i, d] - origin[d]
            if periodic[d]:
                u -= box[d] * np.floor(u / box[d])
            k[d] = min(max(int(u // cs[d]), 0), nc[d] - 1)
        c = k[1] * nc[0] + k[0]
        p = x[i]
        q = x[i] + step[i]
        for r in range(sstart[c], sstart[c + 1]):
            s = sitems[r]
            a = sa[s].copy()
            b = sb[s].copy()
            for d in range(2):  # the segment's image nearest the particle
                if periodic[d]:
                    sh = box[d] * np.round((p[d] - 0.5 * (a[d] + b[d])) / box[d])
                    a[d] += sh
                    b[d] += sh
            if _crosses(p, q, a, b) or (
                _distance(q, a, b) < standoff and _distance(q, a, b) < _distance(p, a, b)
            ):
                step[i, 0] = 0.0
                step[i, 1] = 0.0
                held[i] = 1
                break
    return held.sum()


def _grid(x, lo, hi, periodic, reach):
    """Cells of side >= ``reach`` over the periodic box sides and the particles' span on the
    others: (origin, cell sides, counts, periodic flags, box lengths)."""
    origin = np.empty(2)
    cs = np.empty(2)
    nc = np.empty(2, np.int64)
    box = np.asarray(hi, float) - np.asarray(lo, float)
    for d in range(2):
        if periodic[d]:
            origin[d] = lo[d]
            nc[d] = int(box[d] // reach)
            if nc[d] < 3:
                raise ValueError(
                    f"packing: the periodic box side {d} ({box[d]:.3g} m) is shorter than "
                    "three kernel supports"
                )
            cs[d] = box[d] / nc[d]
        else:
            origin[d] = float(x[:, d].min())
            nc[d] = max(1, int((float(x[:, d].max()) - origin[d]) // reach) + 1)
            cs[d] = reach
    return origin, cs, nc, np.asarray(periodic, np.bool_), box


def pack(
    fluid: np.ndarray,
    fixed: np.ndarray,
    dx: float,
    h: float,
    lo,
    hi,
    periodic,
    *,
    beta: float = 0.5,
    max_move: float = 0.05,
    tol: float = 3e-3,
    max_iter: int = 2000,
    pinned: np.ndarray | None = None,
    segments: tuple[np.ndarray, np.ndarray] | None = None,
    standoff: float = 0.4,
) -> PackingResult:
    """Pack the fluid particles ``fluid`` (N, 2) among the fixed dummy particles ``fixed``
    (D, 2); lengths in m, the tolerances in dx (see the module docstring). ``pinned`` (N,)
    marks fluid particles that keep their place (their sums still count for the others).
    ``segments`` (ends a, b, each (M, 2)): surfaces no particle may cross; a move that would
    is not made (the particle waits for its neighbours to move), nor one that brings a particle
    nearer than ``standoff dx`` to a surface (on the lattice the first row sits at dx/2; a
    particle packed closer was seen to be pushed into a fibre's end in the first steps)."""
    fluid = np.asarray(fluid, float)
    fixed = np.asarray(fixed, float).reshape(-1, 2)
    n = len(fluid)
    if n == 0:
        raise ValueError("no fluid particles to pack")
    vol = dx * dx
    x = np.concatenate([fluid, fixed])
    reach = SUPPORT * h
    origin, cs, nc, per, box = _grid(x, lo, hi, periodic, reach)
    if segments is not None and len(segments[0]):
        sa = np.ascontiguousarray(segments[0], float)
        sb = np.ascontiguousarray(segments[1], float)
        pad = (standoff + 2.0 * max_move) * dx
        sstart, sitems = _segment_cells(sa, sb, origin, cs, nc, per, box, pad)
    else:
        sa = None
    res0 = None
    move = np.inf
    it = 0
    while it < max_iter:
        it += 1
        order, start, cid = _cells(x, origin, cs, nc, per, box)
        g = _gradient_sums(x, order, start, cid, nc, per, box, h, vol, n)
        if res0 is None:
            res0 = float(np.hypot(g[:, 0], g[:, 1]).max() * h)
        step = -beta * h * h * g
        if pinned is not None:
            step[pinned] = 0.0
        s = np.hypot(step[:, 0], step[:, 1])
        over = s > max_move * dx
        step[over] *= (max_move * dx / s[over])[:, None]
        if sa is not None:
            _hold_crossings(
                x, step, n, sa, sb, sstart, sitems, origin, cs, nc, per, box, standoff * dx
            )
        x[:n] += step
        for k in range(2):
            if periodic[k]:
                x[:n, k] = lo[k] + np.mod(x[:n, k] - lo[k], box[k])
        # the moves made (those held at a surface do not count: they wait)
        move = float(np.hypot(step[:, 0], step[:, 1]).max() / dx)
        if move < tol:
            break
    order, start, cid = _cells(x, origin, cs, nc, per, box)
    g = _gradient_sums(x, order, start, cid, nc, per, box, h, vol, n)
    free = np.ones(n, bool) if pinned is None else ~pinned
    res1 = float(np.hypot(g[free, 0], g[free, 1]).max() * h)
    result = PackingResult(x[:n].copy(), it, move, res0 or 0.0, res1, move < tol)
    log.info(
        "packing: %d particles, %d iterations, residual %.3g -> %.3g, last move %.2g dx",
        n,
        it,
        result.residual_before,
        result.residual_after,
        move,
    )
    return result
