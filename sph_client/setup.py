"""Initial particle set: lattice fill of the fluid region, initial velocity and density.

* Positions: a square lattice of spacing dx, r = lo + (i + 1/2, j + 1/2) dx over the fill
  regions (boxes and polygons, their union), so that a particle represents the square of
  side dx around it and a box edge lies dx/2 from the first row.
* Exclusion: lattice points inside a solid (a closed surface from SETUP, or an ``exclude``
  polygon of the case; even-odd point-in-polygon) are removed, and so are points closer than
  the wall gap ``g dx`` (default g = 1/2) to any wall or surface segment: the first layer of
  fluid then sits where the lattice puts it next to a straight wall, half a spacing away.
* Mass m = rho0 dx^2 (kg per unit depth), density rho0, or, with a hydrostatic level y_s,
  the density whose Tait pressure balances gravity below it,
  rho = rho0 (1 + (rho0 |g| (y_s - y) - p_b) / B)^(1/7)   (for p_b = 0).
* Velocity: zero, uniform, or the plane Poiseuille profile u = 4 u_max (y - y0)(y1 - y) /
  (y1 - y0)^2 along x.
"""

from __future__ import annotations

import numpy as np


def lattice(lo, hi, dx: float) -> np.ndarray:
    """Cell-centred square lattice points in the box [lo, hi] (P, 2), spacing dx (m)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    n = np.floor((hi - lo) / dx + 1e-9).astype(int)
    xs = lo[0] + (np.arange(n[0]) + 0.5) * dx
    ys = lo[1] + (np.arange(n[1]) + 0.5) * dx
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def inside_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of ``points`` (P, 2) lie inside the closed polygon (V, 2)."""
    px, py = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), bool)
    xv, yv = poly[:, 0], poly[:, 1]
    xw, yw = np.roll(xv, -1), np.roll(yv, -1)
    for x0, y0, x1, y1 in zip(xv, yv, xw, yw, strict=True):
        crosses = (y0 > py) != (y1 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (px < xc)
    return inside


def distance_to_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest distance (m) from each point (P, 2) to the segments a[k]-b[k] (M, 2)."""
    d = np.full(len(points), np.inf)
    for ak, bk in zip(a, b, strict=True):
        e = bk - ak
        l2 = float(e @ e)
        w = points - ak
        s = np.clip(w @ e / l2, 0.0, 1.0) if l2 > 0 else np.zeros(len(points))
        r = w - s[:, None] * e
        np.minimum(d, np.hypot(r[:, 0], r[:, 1]), out=d)
    return d


def periodic_distance_to_segments(points, a, b, lo, hi, periodic) -> np.ndarray:
    """As :func:`distance_to_segments`, with the periodic images of the segments."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    shifts = [np.zeros(2)]
    for k in range(2):
        if periodic[k]:
            e = np.zeros(2)
            e[k] = hi[k] - lo[k]
            shifts = [s + m * e for s in shifts for m in (-1.0, 0.0, 1.0)]
    d = np.full(len(points), np.inf)
    for s in shifts:
        np.minimum(d, distance_to_segments(points, a + s, b + s), out=d)
    return d


def fill(
    dx: float,
    boxes,
    polygons,
    exclude_polygons,
    segments_a,
    segments_b,
    gap: float,
    lo,
    hi,
    periodic,
) -> np.ndarray:
    """Lattice points of the fluid region (P, 2), see the module docstring.

    Parameters
    ----------
    dx : lattice spacing (m)
    boxes : list of (lo, hi) corner pairs to fill
    polygons : list of (V, 2) arrays to fill
    exclude_polygons : list of (V, 2) arrays of solids
    segments_a, segments_b : (M, 2) ends of every wall and surface segment
    gap : points closer than ``gap`` (m) to a segment are left out
    lo, hi, periodic : the box and its periodicity (for the segments' images)
    """
    pts = []
    for blo, bhi in boxes:
        pts.append(lattice(blo, bhi, dx))
    for poly in polygons:
        poly = np.asarray(poly, float)
        # the lattice of the whole box, restricted to the polygon's bounding box
        origin = np.asarray(lo, float)
        start = origin + np.floor((poly.min(axis=0) - origin) / dx) * dx
        p = lattice(start, poly.max(axis=0) + dx, dx)
        pts.append(p[inside_polygon(p, poly)])
    if not pts:
        return np.zeros((0, 2))
    p = np.concatenate(pts)
    _, first = np.unique(np.round(p / (1e-3 * dx)).astype(np.int64), axis=0, return_index=True)
    p = p[np.sort(first)]  # the union: points of overlapping regions once
    keep = np.ones(len(p), bool)
    for poly in exclude_polygons:
        keep &= ~inside_polygon(p, np.asarray(poly, float))
    if len(segments_a):
        d = periodic_distance_to_segments(
            p, np.asarray(segments_a, float), np.asarray(segments_b, float), lo, hi, periodic
        )
        keep &= d >= gap * (1.0 - 1e-9)
    return p[keep]


def poiseuille(y: np.ndarray, y0: float, y1: float, umax: float) -> np.ndarray:
    """Plane Poiseuille profile u(y) = 4 u_max (y - y0)(y1 - y) / (y1 - y0)^2 (m/s)."""
    b = y1 - y0
    return 4.0 * umax * (y - y0) * (y1 - y) / (b * b)


def hydrostatic_density(y: np.ndarray, level: float, rho0: float, B: float, g: float) -> np.ndarray:
    """Density whose Tait pressure is rho0 g (level - y) below ``level`` (kg/m^3)."""
    p = rho0 * g * np.clip(level - y, 0.0, None)
    return rho0 * (p / B + 1.0) ** (1.0 / 7.0)
