"""Particle packing: the initial fluid particles spread evenly around bodies off the lattice.

The fluid starts on a square lattice of spacing dx (:mod:`sph_client.setup`). Beside a wall
or body that lies on the lattice, the first row sits dx/2 from the surface and every
particle has the kernel sum of the lattice. Beside a surface that does not (a slanted fibre,
a circle), the wall gap leaves out the points closer than ``wall_gap dx``, a strip about half
the gap wide along the surface, and the nearest dummy particles inside the body sit anywhere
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

limited to ``max_move dx`` per iteration, until the largest move is below ``tol dx``. That
sum is the transport velocity's (:mod:`sph_client.rates`, ``gs`` with m_j / rho0 = V_j): a
packed fluid gives it nothing to fill. The fluid then starts at rho0 with its full volume.

Pairs come from a k-d tree (scipy) with a skin of ``skin dx``, rebuilt when a particle has
moved half the skin: set-up work, done once.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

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


def _tree_coordinates(x, lo, hi, periodic, reach):
    """Coordinates shifted into a k-d tree's box, and its box sizes: the periodic sides
    wrap, the others are padded so that no pair reaches across them."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    box = np.empty(2)
    y = np.empty_like(x)
    for d in range(2):
        if periodic[d]:
            box[d] = hi[d] - lo[d]
            y[:, d] = np.mod(x[:, d] - lo[d], box[d])
            # np.mod may return box[d] itself for tiny negative values
            y[y[:, d] >= box[d], d] = 0.0
        else:
            mn = float(x[:, d].min())
            y[:, d] = x[:, d] - mn
            box[d] = float(x[:, d].max()) - mn + 4.0 * reach
    return y, box


def _pairs(x, lo, hi, periodic, radius):
    y, box = _tree_coordinates(x, lo, hi, periodic, radius)
    tree = cKDTree(y, boxsize=box)
    p = tree.query_pairs(radius, output_type="ndarray")
    return p[:, 0].astype(np.int64), p[:, 1].astype(np.int64)


def _gradient_sums(x, i, j, lo, hi, periodic, h, vol):
    """sum_j V_j grad_i W_ij (N, 2) over the pairs (i, j), in 1/m."""
    d = x[i] - x[j]
    for k in range(2):
        if periodic[k]:
            length = hi[k] - lo[k]
            d[:, k] -= length * np.round(d[:, k] / length)
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    t = np.clip(1.0 - 0.5 * r / h, 0.0, None)
    f = vol * GRAD_2D / h**4 * t**3  # F(r) V; grad_i W_ij = F r_ij
    g = np.zeros_like(x)
    for k in range(2):
        c = f * d[:, k]
        g[:, k] = np.bincount(i, c, len(x)) - np.bincount(j, c, len(x))
    return g


def pack(
    fluid: np.ndarray,
    fixed: np.ndarray,
    dx: float,
    h: float,
    lo,
    hi,
    periodic,
    *,
    beta: float = 0.25,
    max_move: float = 0.05,
    tol: float = 1e-3,
    max_iter: int = 2000,
    skin: float = 0.5,
) -> PackingResult:
    """Pack the fluid particles ``fluid`` (N, 2) among the fixed dummy particles ``fixed``
    (D, 2); lengths in m, the tolerances in dx (see the module docstring)."""
    fluid = np.asarray(fluid, float)
    fixed = np.asarray(fixed, float).reshape(-1, 2)
    n = len(fluid)
    if n == 0:
        raise ValueError("no fluid particles to pack")
    vol = dx * dx
    x = np.concatenate([fluid, fixed])
    reach = SUPPORT * h
    radius = reach + skin * dx
    i, j = _pairs(x, lo, hi, periodic, radius)
    moved = np.zeros(n)
    res0 = None
    move = np.inf
    it = 0
    while it < max_iter:
        it += 1
        g = _gradient_sums(x, i, j, lo, hi, periodic, h, vol)[:n]
        gn = np.hypot(g[:, 0], g[:, 1])
        if res0 is None:
            res0 = float(gn.max() * h)
        step = -beta * h * h * g
        s = np.hypot(step[:, 0], step[:, 1])
        over = s > max_move * dx
        step[over] *= (max_move * dx / s[over])[:, None]
        s = np.minimum(s, max_move * dx)
        x[:n] += step
        for k in range(2):
            if periodic[k]:
                length = hi[k] - lo[k]
                x[:n, k] = lo[k] + np.mod(x[:n, k] - lo[k], length)
        moved += s
        move = float(s.max() / dx)
        if move < tol:
            break
        if moved.max() > 0.5 * skin * dx:
            i, j = _pairs(x, lo, hi, periodic, radius)
            moved[:] = 0.0
    g = _gradient_sums(x, i, j, lo, hi, periodic, h, vol)[:n]
    res1 = float(np.hypot(g[:, 0], g[:, 1]).max() * h)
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
