"""Neighbour search: a cell-linked list built by a counting sort, with periodic images.

The plane is cut into square-ish cells no smaller than 1/k of the kernel support (k =
``split``, default 2), so that all neighbours of a particle lie in the (2k + 1) x (2k + 1)
block of cells around its own; k = 2 scans 6.25 supports^2 of candidates instead of the 9 of
k = 1, 30 % fewer. Each step
:meth:`CellList.build` bins the particles (one pass), counts them per cell, turns the counts
into offsets (prefix sum) and scatters the particle indices into cell order (a stable
counting sort, O(N + cells)). The caller then stores its particle arrays in that order, so
that the particles of a cell, and of a whole row of three cells, are contiguous in memory:
a pair loop visits, for each particle, one contiguous run of candidates per row of cells (two
where a periodic seam splits the row). Pair loops are written in gather form, parallel over the
particles with ``prange``: each particle accumulates only its own sums, so no two threads write
the same entry and no atomics are needed.

Fewer candidates are not always faster: the runs of k = 2 are short and its cells small. At
h = 1.3 dx a cell of k = 2 holds 1.7 particles, so 29 % of the particles sit alone in a cell
(the rates pass takes the particles of a cell two at a time, sharing the candidates' loads;
an odd one goes alone), and each of a particle's 5 runs holds about 8 candidates, so the
fixed cost of a run (set-up, the vector loop's remainder and reductions) is a large share;
k = 1 has 3 runs of about 20 and 6 % alone. A step at h = 1.3 dx with k = 1 costs about 0.7
of one with k = 2; at h = 1.5 dx (2.2 particles per cell of k = 2, 11 % alone) k = 2 is as
fast or a few per cent faster (one thread; docs/benchmarks.md, "Transport velocity fused
into the rates pass"). The solver picks k from h / dx (:func:`sph_client.integrator.cell_split`).

Periodic directions: the box length must be at least three supports (so that the 2k + 1
columns scanned are distinct images); a neighbour seen across the seam is shifted by the
box length. Non-periodic directions span the particles' bounding box, recomputed each step;
the number of cells is capped and indices are clamped, which keeps the search correct (a
clamped pair is still in adjacent cells) for particles far from the rest.

The arrays are allocated once and grown only when the grid needs more cells than ever before.

**The traversal.** Every pair loop of the solver (the rates pass, the shift sums, the density
diffusion, the dummy particles' passes, the mirror-point fit, the implicit viscous operator,
the neighbour lists below) visits the candidates of a point the same way, written once here,
in two levels: the rows of cells around the point's own (:func:`n_rows`, :func:`row_at`: the
row's first cell and its shift in y), then the one or two runs of a row (:func:`row_run`: a
slot range and its shift in x; :func:`n_row_runs` of them), the second run holding the
columns beyond a periodic seam in x, with :func:`x_runs` the columns' cut, once per point. A
pair loop reads

    xr = x_runs(cx, nx, px, kc)
    for ir in range(n_rows(kc)):
        ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
        if not ok:
            continue
        for ip in range(MAX_ROW_RUNS):
            if ip == n_row_runs(xr):
                break
            j0, j1, sx = row_run(ip, row0, xr, start, lx)
            for j in range(j0, j1):
                ... the pair (xi - sx - x[0, j], yi - sy - x[1, j]) ...

(:func:`cell_of_point` gives ``cx, cy`` of a point that is not a fluid particle). The helpers
are inlined by numba (``inline="always"``) into the kernel, which is compiled as if the loops
were written out in it. The two levels let a loop do its per-row work once per row (the y
shift of the point, or of the two points the rates pass takes at once), the inner loop's
fixed trip count ``MAX_ROW_RUNS`` (a compile-time constant) lets LLVM unroll it, the absent
second run of a row costing one comparison, and the flag ``ok`` is the row test itself. On
this shape the rates pass gives, to the last bit, the rates of the hand-written walk it
replaced (with ``range(n_row_runs(xr))`` instead, the fast-math flags' re-association
changed them in the last bit), and runs as fast, on average over runs within 3 % for each
of its compiled forms; a flat loop over all 4 kc + 2 runs made it 2-4 % slower
(docs/benchmarks.md, "One neighbour traversal"). numba's cache (``cache=True``) keys a
kernel on its own file only: after a change of an inlined helper here, delete the callers'
cache files (``__pycache__/*.nbi``, ``*.nbc``) or they keep the old helper.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fsi_common.numba_setup import FASTMATH


@njit(cache=True, inline="always")
def x_runs(cx: int, nx: int, periodic_x: bool, kc: int) -> tuple[int, int, int, int, float]:
    """Columns cx-kc..cx+kc as up to two contiguous runs of columns.

    Returns ``(a0, a1, b0, b1, sb)``: run ``a0..a1`` (no shift) and run ``b0..b1`` (empty when
    ``b1 < b0``), whose particles are seen shifted by ``sb`` box lengths in x.
    """
    if periodic_x:
        if cx < kc:
            return 0, cx + kc, nx + cx - kc, nx - 1, -1.0
        if cx + kc > nx - 1:
            return cx - kc, nx - 1, 0, cx + kc - nx, 1.0
        return cx - kc, cx + kc, 0, -1, 0.0
    return max(cx - kc, 0), min(cx + kc, nx - 1), 0, -1, 0.0


@njit(cache=True, inline="always")
def y_row(cy: int, dy: int, ny: int, periodic_y: bool) -> tuple[int, float]:
    """Row index of cy+dy and its shift in box lengths; row -1 when there is no such row."""
    jy = cy + dy
    if jy < 0:
        if periodic_y:
            return jy + ny, -1.0
        return -1, 0.0
    if jy >= ny:
        if periodic_y:
            return jy - ny, 1.0
        return -1, 0.0
    return jy, 0.0


#: the most candidate runs in a row of cells (:func:`row_run`): the columns, and those beyond
#: a periodic seam in x
MAX_ROW_RUNS = 2


@njit(cache=True, inline="always")
def n_rows(kc: int) -> int:
    """Number of rows of cells a point's candidates lie in: the 2 kc + 1 around its own."""
    return 2 * kc + 1


@njit(cache=True, inline="always")
def row_at(
    r: int, cy: int, nx: int, ny: int, py: bool, ly: float, kc: int
) -> tuple[bool, int, float]:
    """The r-th row (0 <= r < :func:`n_rows`) around cell row ``cy``: whether there is such a
    row (not beyond a wall-bounded edge of the grid), its first cell (row index times ``nx``)
    and the shift in y (m) its particles are seen with."""
    jy, syc = y_row(cy, r - kc, ny, py)
    return jy >= 0, jy * nx, syc * ly


@njit(cache=True, inline="always")
def n_row_runs(xr) -> int:
    """Number of candidate runs in each row of a point whose column runs are ``xr``
    (:func:`x_runs`): 2 (:data:`MAX_ROW_RUNS`) where a periodic seam in x cuts the columns,
    else 1."""
    if xr[3] < xr[2]:
        return 1
    return 2


@njit(cache=True, inline="always")
def row_run(p: int, row0: int, xr, start, lx: float) -> tuple[int, int, float]:
    """The p-th candidate run (0 <= p < :func:`n_row_runs`) of the row whose first cell is
    ``row0`` (:func:`row_at`): the (cell-ordered) slots j0..j1-1 (none when j1 <= j0) and the
    shift in x (m) they are seen with."""
    a0, a1, b0, b1, sb = xr
    if p == 0:
        return start[row0 + a0], start[row0 + a1 + 1], 0.0
    return start[row0 + b0], start[row0 + b1 + 1], sb * lx


@njit(cache=True, inline="always")
def cell_of_point(xd, yd, ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly):
    """The point (xd, yd) (m) wrapped into the periodic box, and its cell (cx, cy) of the grid
    with origin (ox, oy) and cell size (csx, csy), clamped to the grid."""
    if px:
        xd = lox + (xd - lox) % lx
    if py:
        yd = loy + (yd - loy) % ly
    cx = int(math.floor((xd - ox) / csx))
    cy = int(math.floor((yd - oy) / csy))
    cx = min(max(cx, 0), nx - 1)
    cy = min(max(cy, 0), ny - 1)
    return xd, yd, cx, cy


@njit(cache=True)
def _bbox(x: np.ndarray) -> tuple[float, float, float, float]:
    n = x.shape[1]
    x0 = x1 = x[0, 0]
    y0 = y1 = x[1, 0]
    for i in range(1, n):
        xi = x[0, i]
        yi = x[1, i]
        x0 = min(x0, xi)
        x1 = max(x1, xi)
        y0 = min(y0, yi)
        y1 = max(y1, yi)
    return x0, x1, y0, y1


@njit(cache=True, parallel=True)
def _counting_sort(x, lo0, lo1, inv0, inv1, nx, ny, cell, counts, start, perm, cell_sorted):
    """Stable counting sort of the particles by cell (row-major, c = cy * nx + cx).

    Parallel in T chunks of particles: each chunk counts its particles per cell (a row of
    ``counts``, (T, cells)); an exclusive prefix sum over (cell, chunk) gives every chunk its
    first slot in each cell; the chunks then scatter in parallel, each into its own slots.
    """
    n = x.shape[1]
    nc = nx * ny
    nt = counts.shape[0]
    for t in prange(nt):
        i0 = t * n // nt
        i1 = (t + 1) * n // nt
        ct = counts[t]
        ct[:nc] = 0
        for i in range(i0, i1):
            cx = int((x[0, i] - lo0) * inv0)
            cy = int((x[1, i] - lo1) * inv1)
            cx = min(max(cx, 0), nx - 1)
            cy = min(max(cy, 0), ny - 1)
            c = cy * nx + cx
            cell[i] = c
            ct[c] += 1
    total = 0
    for c in range(nc):
        start[c] = total
        for t in range(nt):
            k = counts[t, c]
            counts[t, c] = total
            total += k
    start[nc] = total
    for t in prange(nt):
        i0 = t * n // nt
        i1 = (t + 1) * n // nt
        ct = counts[t]
        for i in range(i0, i1):
            c = cell[i]
            k = ct[c]
            perm[k] = i
            cell_sorted[k] = c
            ct[c] = k + 1


class CellList:
    """Cell-linked list over the particles (positions as a (2, N) array, SI units).

    Parameters
    ----------
    support : float
        Interaction radius (m): the kernel support 2h.
    lo, hi : sequence of 2 floats
        Box corners (m). In a periodic direction the box is the period; otherwise they are
        only a first guess (the grid follows the particles' bounding box).
    periodic : sequence of 2 bools
        Periodicity in x and y.
    n : int
        Number of particles (the arrays are sized for it).
    split : int
        Cells per support (cell size >= support / split).
    """

    def __init__(self, support: float, lo, hi, periodic, n: int, split: int = 2):
        self.support = float(support)
        self.split = int(split)
        self.cell_min = self.support / self.split
        self.lo = np.asarray(lo, float).copy()
        self.hi = np.asarray(hi, float).copy()
        self.periodic = tuple(bool(p) for p in periodic)
        self.length = self.hi - self.lo
        for d in range(2):
            if self.periodic[d] and self.length[d] < 3 * self.support:
                raise ValueError(
                    f"periodic box length {self.length[d]:.6g} m in {'xy'[d]} is shorter than "
                    f"three kernel supports (3 x {self.support:.6g} m)"
                )
        self.n = int(n)
        self.cell = np.zeros(self.n, np.int64)
        self.cell_sorted = np.zeros(self.n, np.int64)
        self.perm = np.zeros(self.n, np.int64)
        self.max_cells = max(4 * self.n, 4096)
        self._cap = 0
        self.chunks = 4
        self.count = np.zeros((self.chunks, 0), np.int64)
        self.start = np.zeros(1, np.int64)
        self.nx = self.ny = 1
        self.cs = np.array([self.cell_min, self.cell_min])
        self.origin = self.lo.copy()

    def _geometry(self, x: np.ndarray, bbox=None) -> None:
        nn = [1, 1]
        if bbox is None:
            bbox = _bbox(x) if x.shape[1] else (0.0, 0.0, 0.0, 0.0)
        bb = bbox
        for d in range(2):
            if self.periodic[d]:
                nn[d] = int(math.floor(self.length[d] / self.cell_min))
                self.cs[d] = self.length[d] / nn[d]
                self.origin[d] = self.lo[d]
            else:
                a, b = bb[2 * d], bb[2 * d + 1]
                self.cs[d] = self.cell_min
                nn[d] = int(math.floor((b - a) / self.cell_min)) + 1
                self.origin[d] = a
        # cap the number of cells (a runaway particle must not make the grid huge)
        while nn[0] * nn[1] > self.max_cells:
            d = 1 if self.periodic[0] or (not self.periodic[1] and nn[1] >= nn[0]) else 0
            if self.periodic[d]:
                d = 1 - d
            self.cs[d] *= 2.0
            nn[d] = max(1, (nn[d] + 1) // 2)
        self.nx, self.ny = nn
        nc = self.nx * self.ny
        if nc > self._cap:
            self._cap = max(nc, int(1.5 * self._cap))
            self.count = np.zeros((self.chunks, self._cap), np.int64)
            self.start = np.zeros(self._cap + 1, np.int64)

    def build(self, x: np.ndarray, bbox=None) -> np.ndarray:
        """Bin the positions ``x`` (2, N) and return ``perm``: sorted slot k holds particle
        ``perm[k]``. After the caller has permuted its arrays, :attr:`cell_sorted` is the cell
        of each slot and :attr:`start` the first slot of each cell (CSR offsets).
        ``bbox`` (xmin, xmax, ymin, ymax) saves a pass when the caller knows it."""
        self._geometry(x, bbox)
        _counting_sort(
            x,
            self.origin[0],
            self.origin[1],
            1.0 / self.cs[0],
            1.0 / self.cs[1],
            self.nx,
            self.ny,
            self.cell,
            self.count,
            self.start,
            self.perm,
            self.cell_sorted,
        )
        return self.perm

    def args(self) -> tuple:
        """The arguments every pair loop takes, in this order."""
        return (
            self.cell_sorted,
            self.start,
            self.nx,
            self.ny,
            self.periodic[0],
            self.periodic[1],
            self.length[0],
            self.length[1],
            self.split,
        )


# -- oracle-testable neighbour lists ---------------------------------------------------------


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def count_neighbours(x, radius, cell_sorted, start, nx, ny, px, py, lx, ly, kc):
    """Number of particles within ``radius`` of each (sorted) particle, itself included."""
    n = x.shape[1]
    out = np.zeros(n, np.int64)
    r2max = radius * radius
    for i in prange(n):
        c = cell_sorted[i]
        cx = c % nx
        cy = c // nx
        xi = x[0, i]
        yi = x[1, i]
        xr = x_runs(cx, nx, px, kc)
        k = 0
        for ir in range(n_rows(kc)):
            ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
            if not ok:
                continue
            for ip in range(MAX_ROW_RUNS):
                if ip == n_row_runs(xr):
                    break
                j0, j1, sx = row_run(ip, row0, xr, start, lx)
                ox = xi - sx
                oy = yi - sy
                for j in range(j0, j1):
                    ddx = ox - x[0, j]
                    ddy = oy - x[1, j]
                    if ddx * ddx + ddy * ddy < r2max:
                        k += 1
        out[i] = k
    return out


@njit(cache=True, parallel=True)
def fill_neighbours(x, radius, offsets, nbr, cell_sorted, start, nx, ny, px, py, lx, ly, kc):
    """Write the neighbour indices of each particle into ``nbr[offsets[i]:offsets[i+1]]``."""
    n = x.shape[1]
    r2max = radius * radius
    for i in prange(n):
        c = cell_sorted[i]
        cx = c % nx
        cy = c // nx
        xi = x[0, i]
        yi = x[1, i]
        xr = x_runs(cx, nx, px, kc)
        k = offsets[i]
        for ir in range(n_rows(kc)):
            ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
            if not ok:
                continue
            for ip in range(MAX_ROW_RUNS):
                if ip == n_row_runs(xr):
                    break
                j0, j1, sx = row_run(ip, row0, xr, start, lx)
                ox = xi - sx
                oy = yi - sy
                for j in range(j0, j1):
                    ddx = ox - x[0, j]
                    ddy = oy - x[1, j]
                    if ddx * ddx + ddy * ddy < r2max:
                        nbr[k] = j
                        k += 1


def neighbour_lists(x: np.ndarray, cells: CellList, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR neighbour lists (offsets, indices) of the sorted positions ``x`` (2, N).

    For tests and diagnostics; the solver's pair loops do not store lists.
    """
    counts = count_neighbours(x, radius, *cells.args())
    offsets = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    nbr = np.empty(offsets[-1], np.int64)
    fill_neighbours(x, radius, offsets, nbr, *cells.args())
    return offsets, nbr


def brute_force_pairs(x: np.ndarray, radius: float, lo, hi, periodic) -> set[tuple[int, int]]:
    """All ordered pairs (i, j) with minimum-image distance < radius (O(N^2) oracle)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    d = x[:, :, None] - x[:, None, :]
    for k in range(2):
        if periodic[k]:
            length = hi[k] - lo[k]
            d[k] -= length * np.round(d[k] / length)
    r2 = d[0] ** 2 + d[1] ** 2
    i, j = np.nonzero(r2 < radius * radius)
    return set(zip(i.tolist(), j.tolist(), strict=True))
