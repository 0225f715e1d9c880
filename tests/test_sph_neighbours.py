"""Cell-linked list against a brute-force oracle (sph_client.neighbours)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from sph_client.neighbours import (
    MAX_ROW_RUNS,
    CellList,
    brute_force_pairs,
    n_row_runs,
    n_rows,
    neighbour_lists,
    row_at,
    row_run,
    x_runs,
)


def _pairs(x, lo, hi, periodic, radius, split=2):
    cells = CellList(radius, lo, hi, periodic, x.shape[1], split=split)
    perm = cells.build(x)
    xs = np.ascontiguousarray(x[:, perm])
    off, nbr = neighbour_lists(xs, cells, radius)
    got = set()
    for i in range(x.shape[1]):
        for j in nbr[off[i] : off[i + 1]]:
            got.add((int(perm[i]), int(perm[j])))
    return got, cells


@pytest.mark.slow
@pytest.mark.parametrize("periodic", [(False, False), (True, False), (False, True), (True, True)])
@pytest.mark.parametrize("radius", [0.9, 1.0 / 3.0])
@pytest.mark.parametrize("split", [1, 2, 3])
def test_cell_list_finds_exactly_the_brute_force_pairs(periodic, radius, split):
    rng = np.random.default_rng(7)
    lo, hi = (0.0, -1.0), (10.0, 6.0)
    n = 1500
    x = rng.uniform(lo, hi, size=(n, 2)).T.copy()
    # particles on the edges and corners of the box, where periodic images matter
    x[:, :6] = np.array(
        [[0, -1], [10 - 1e-12, 6 - 1e-12], [0, 6 - 1e-9], [5, -1], [10 - 1e-9, 2.5], [0.0, 2.5]]
    ).T
    got, _ = _pairs(x, lo, hi, periodic, radius, split)
    assert got == brute_force_pairs(x, radius, lo, hi, periodic)


@pytest.mark.parametrize("split", [1, 2])
def test_smallest_periodic_box_of_three_supports(split):
    rng = np.random.default_rng(3)
    x = rng.uniform((0, 0), (3.0, 3.0), size=(300, 2)).T.copy()
    got, cells = _pairs(x, (0, 0), (3.0, 3.0), (True, True), 1.0, split)
    assert (cells.nx, cells.ny) == (3 * split, 3 * split)
    assert got == brute_force_pairs(x, 1.0, (0, 0), (3.0, 3.0), (True, True))


def test_too_short_periodic_box_is_refused():
    with pytest.raises(ValueError, match="three kernel supports"):
        CellList(1.0, (0, 0), (2.9, 10), (True, False), 10)


def test_runaway_particle_keeps_the_search_exact_and_the_grid_small():
    rng = np.random.default_rng(5)
    x = rng.uniform((0, 0), (4.0, 4.0), size=(400, 2)).T.copy()
    x[:, 0] = (1e6, -3e5)  # far away: the cell count is capped, indices clamp
    got, cells = _pairs(x, (0, 0), (4, 4), (False, False), 0.5)
    assert cells.nx * cells.ny <= cells.max_cells
    assert got == brute_force_pairs(x, 0.5, (0, 0), (4, 4), (False, False))


def test_counting_sort_is_a_stable_permutation_by_cell():
    rng = np.random.default_rng(11)
    x = rng.uniform((0, 0), (8.0, 8.0), size=(2000, 2)).T.copy()
    cells = CellList(1.0, (0, 0), (8, 8), (True, True), 2000)
    perm = cells.build(x)
    assert np.array_equal(np.sort(perm), np.arange(2000))
    c = cells.cell_sorted
    assert np.all(np.diff(c) >= 0)
    for k in range(cells.nx * cells.ny):
        seg = perm[cells.start[k] : cells.start[k + 1]]
        assert np.all(np.diff(seg) > 0)  # stable: original order within a cell
        assert np.all(c[cells.start[k] : cells.start[k + 1]] == k)


@njit(cache=False)
def _visits(cx, cy, nx, ny, px, py, lx, ly, kc):
    """(cell, sx, sy) of every cell the traversal visits from cell (cx, cy), with one slot
    per cell (start = 0, 1, 2, ...), so that slot ranges are cell ranges."""
    start = np.arange(nx * ny + 1)
    out = []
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
                out.append((j, sx, sy))
    return out


@pytest.mark.parametrize("periodic", [(False, False), (True, False), (False, True), (True, True)])
@pytest.mark.parametrize("kc", [1, 2])
def test_traversal_visits_each_cell_of_the_block_once_with_its_image_shift(periodic, kc):
    """The runs of neighbours' traversal cover the (2 kc + 1)^2 block of cells around every
    cell exactly once (clipped at the non-periodic edges), each with the box shift under
    which its particles are the nearest images: the cell seen at offset (dx, dy) is
    ((cx + dx) mod nx, (cy + dy) mod ny), shifted by -lx where cx + dx < 0 and by +lx where
    cx + dx >= nx (likewise in y)."""
    nx, ny, lx, ly = 3 * kc + 2, 3 * kc + 1, 7.0, 5.0
    px, py = periodic
    for cy in range(ny):
        for cx in range(nx):
            got = _visits(cx, cy, nx, ny, px, py, lx, ly, kc)
            want = []
            for dy in range(-kc, kc + 1):
                for dx in range(-kc, kc + 1):
                    ix, iy = cx + dx, cy + dy
                    if (not px and not 0 <= ix < nx) or (not py and not 0 <= iy < ny):
                        continue
                    sx = lx * ((ix >= nx) - (ix < 0))
                    sy = ly * ((iy >= ny) - (iy < 0))
                    want.append(((iy % ny) * nx + ix % nx, float(sx), float(sy)))
            assert sorted(got) == sorted(want), (cx, cy)
            assert len(got) == len(set(got))
