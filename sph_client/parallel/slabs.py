"""Slabs along x: which rank owns which particles, the halo each rank sends, and the recut.

Rank r owns the particles with ``cuts[r] <= x < cuts[r + 1]``; in a box that is not periodic
in x the first and last slabs reach to minus and plus infinity. Each step a rank sends to its
neighbours, as ghost (halo) particles, its particles within ``width`` (one kernel support) of
its slab's ends: the rates of an owned particle need every particle within one support, and
those lie in its own slab or the next one, as long as every slab is at least ``width`` wide
(:meth:`Slabs.check`). Across a periodic seam in x the ghosts travel shifted by the box
length, so that the receiving rank's cell list needs no periodic images in x.

The cuts start at the particle-count quantiles of x and are recut (:func:`balanced_cuts`,
from a histogram summed over the ranks, the same on every rank) when the busiest rank holds
more than ``1 + imbalance`` times the mean count.
"""

from __future__ import annotations

import numpy as np

#: histogram bins of the recut
BINS = 4096


class Slabs:
    """The slab cuts of ``size`` ranks in the box ``lo``..``hi`` (x only)."""

    def __init__(self, cuts, lo: float, hi: float, periodic: bool, width: float):
        self.cuts = np.asarray(cuts, float)
        self.size = len(self.cuts) - 1
        self.lo, self.hi = float(lo), float(hi)
        self.periodic = bool(periodic)
        self.length = self.hi - self.lo
        self.width = float(width)

    def check(self) -> str | None:
        """Why these cuts cannot serve (a slab narrower than the halo width), or None."""
        w = np.diff(self.cuts)
        if self.size > 1 and np.isfinite(w).any() and w[np.isfinite(w)].min() < self.width:
            k = int(np.argmin(np.where(np.isfinite(w), w, np.inf)))
            return (
                f"slab {k} of {self.size} is {w[k]:.4g} m wide, less than the halo width (one "
                f"kernel support, {self.width:.4g} m): use fewer ranks for this box"
            )
        return None

    def owner(self, x: np.ndarray) -> np.ndarray:
        """The rank owning each position x (m)."""
        return np.searchsorted(self.cuts[1:-1], x, side="right")

    def halo_sends(self, rank: int, x: np.ndarray) -> list[tuple[int, np.ndarray, float]]:
        """(destination rank, mask of the particles ``x`` it gets, shift in x (m)) for the
        ghosts rank ``rank`` sends: those within the halo width of its slab's two ends."""
        out = []
        n = self.size
        a, b = self.cuts[rank], self.cuts[rank + 1]
        if rank > 0 or self.periodic:
            dest, shift = (rank - 1, 0.0) if rank > 0 else (n - 1, self.length)
            out.append((dest, x < a + self.width, shift))
        if rank < n - 1 or self.periodic:
            dest, shift = (rank + 1, 0.0) if rank < n - 1 else (0, -self.length)
            out.append((dest, x >= b - self.width, shift))
        return out


def initial_cuts(x: np.ndarray, size: int, lo: float, hi: float, periodic: bool) -> np.ndarray:
    """Cuts at the count quantiles of all the positions ``x`` (known to every rank)."""
    xs = np.sort(x)
    inner = [0.5 * (xs[k * len(xs) // size - 1] + xs[k * len(xs) // size]) for k in range(1, size)]
    ends = (lo, hi) if periodic else (-np.inf, np.inf)
    return np.array([ends[0], *inner, ends[1]])


def balanced_cuts(comm, x_own: np.ndarray, slabs: Slabs) -> np.ndarray:
    """New cuts at the count quantiles of the particles of all ranks (``x_own`` this rank's),
    from a histogram of :data:`BINS` bins summed over the ranks: the same on every rank."""
    from mpi4py import MPI

    lo = comm.allreduce(float(x_own.min()) if len(x_own) else np.inf, op=MPI.MIN)
    hi = comm.allreduce(float(x_own.max()) if len(x_own) else -np.inf, op=MPI.MAX)
    if slabs.periodic:
        lo, hi = slabs.lo, slabs.hi
    hist, edges = np.histogram(x_own, bins=BINS, range=(lo, hi))
    total = np.zeros_like(hist)
    comm.Allreduce(hist, total, op=MPI.SUM)
    cum = np.cumsum(total)
    n = cum[-1]
    inner = [edges[int(np.searchsorted(cum, k * n / slabs.size)) + 1] for k in range(1, slabs.size)]
    cuts = slabs.cuts.copy()
    cuts[1:-1] = inner
    return cuts
