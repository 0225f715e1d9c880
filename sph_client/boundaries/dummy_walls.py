"""Walls as dummy particles (``wall_model: dummy``, or ``auto`` for the walls on the box's sides).

Lattice layers beyond each static wall, outside the fluid box, to one kernel support plus
dx/2, moving with the wall's velocity; pressure, density and no-slip velocity as in
:mod:`.dummy`.
"""

from __future__ import annotations

import numpy as np

from ..fluid import FluidParams, viscous_coefficient
from .common import segment_distance
from .dummy import apply_dummies


def wall_dummy_points(
    wx: np.ndarray, wseg: np.ndarray, dx: float, lo, hi, periodic, depth: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lattice points (cell-centred from ``lo``, as the fluid's) within ``depth`` of a wall
    segment and outside the fluid box [lo, hi] in a non-periodic direction: the wall's
    dummy layers. Returns the points (P, 2) and, for each, the index of its nearest segment."""
    from ..setup import lattice

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    per = np.asarray(periodic, bool)
    a, b = wx[wseg[:, 0]], wx[wseg[:, 1]]
    blo = np.minimum(a.min(axis=0), b.min(axis=0)) - depth
    bhi = np.maximum(a.max(axis=0), b.max(axis=0)) + depth
    start = lo + np.floor((blo - lo) / dx) * dx
    for k in range(2):
        if per[k]:  # no layers beyond a periodic side: its images are fluid
            start[k], bhi[k] = lo[k], hi[k]
    p = lattice(start, bhi + dx, dx)
    out = np.zeros(len(p), bool)
    for k in range(2):
        if not per[k]:
            out |= (p[:, k] < lo[k]) | (p[:, k] > hi[k])
    for k in range(2):
        if per[k]:
            out &= (p[:, k] >= lo[k]) & (p[:, k] < hi[k])
    p = p[out]
    dist = np.stack(
        [segment_distance(p, a[j : j + 1], b[j : j + 1]) for j in range(len(a))], axis=1
    )
    near = dist.argmin(axis=1)
    keep = dist[np.arange(len(p)), near] <= depth
    return p[keep], near[keep]


class DummyWalls:
    """The case's static walls as dummy particles (Adami, Hu & Adams 2012), instead of force
    fields (``wall_model: dummy``): lattice layers beyond each wall, outside the fluid box, to
    one kernel support plus dx/2, moving with the wall's velocity. Pressure, density and the
    no-slip velocity follow from the fluid as for :class:`DummySolids` (module docstring); the
    walls are static, so no nodal forces are kept, but :attr:`force` holds the fluid's total
    force on the walls (N/m) after each :meth:`apply`.

    Parameters
    ----------
    wx, wv : (n, 2) wall nodes (m) and their velocities (m/s); wseg : (M, 2) segments
    dx : lattice spacing (m); fluid : FluidParams; lo, hi, periodic : the fluid box
    """

    def __init__(self, wx, wv, wseg, dx: float, fluid: FluidParams, lo, hi, periodic):
        wx, wv = np.asarray(wx, float), np.asarray(wv, float)
        wseg = np.asarray(wseg, np.int64)
        self.fluid = fluid
        self.vol = dx * dx
        p, near = wall_dummy_points(wx, wseg, dx, lo, hi, periodic, fluid.support + 0.5 * dx)
        if len(p) == 0:
            raise ValueError(
                "wall_model 'dummy': no wall lies on a non-periodic side of the "
                "domain (the dummy layers go outside the box [lo, hi])"
            )
        n = self.n = len(p)
        self.xd = np.ascontiguousarray(p.T)
        # each layer point moves with the mean velocity of its nearest segment's two nodes
        self.ud = np.ascontiguousarray((0.5 * (wv[wseg[near, 0]] + wv[wseg[near, 1]])).T)
        self.ad = np.zeros((2, n))
        self.active = np.zeros(n, np.bool_)
        self.pd = np.zeros(n)
        self.rhod = np.full(n, fluid.rho0)
        self.vvd = np.zeros((2, n))
        self.fd = np.zeros((2, n))
        self.fdp = np.zeros((2, n))
        self.cd = np.zeros((n, 2, 2))
        self.force = np.zeros(2)
        self._cv = viscous_coefficient(fluid)
        self._eta2 = (fluid.eta_over_h * fluid.h) ** 2
        self._morris = fluid.viscosity == "morris"
        self.mirror = False
        self.md = np.zeros(n)
        self.cmd = np.zeros((n, 2))

    def apply(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs) -> None:
        """Add the wall dummies' forces on the fluid to ``fw`` (2, N) and their density rates
        to ``drho`` (fluid arrays in the cell order of ``cells``)."""
        apply_dummies(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs)
        self.force[0] = self.fd[0].sum()
        self.force[1] = self.fd[1].sum()

    def positions(self) -> np.ndarray:
        return self.xd.T.copy()
