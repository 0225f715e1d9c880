"""Cell-linked list against a brute-force oracle (sph_client.neighbours)."""

from __future__ import annotations

import numpy as np
import pytest

from sph_client.neighbours import CellList, brute_force_pairs, neighbour_lists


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
