"""Solid fraction of lattice cells covered by a closed polygon, and the affine surface
motion and load distribution of a closed surface.

Solid fraction: the exact area of polygon ∩ cell (Sutherland-Hodgman clipping of the polygon
against the cell square) for the cells that a polygon edge touches; the other cells of the
polygon's bounding box are wholly inside or outside (crossing parity of the cell centre on its
row's scan line).
Optionally ``n x n`` sub-sample points per cell instead (``solid_subsamples``).

Surface motion: the worker receives the velocities of the surface nodes only. The velocity
of the solid at a covered cell is the affine field u_s(x) = a + G (x - x_c) fitted to the node
velocities by least squares, weighted by the nodes' tributary lengths (x_c: the polygon's
centroid). A rigid motion is affine, so for rigid bodies the field is exact. The nodal loads
are the transpose of that map, f_j = l_j phi_j^T M^-1 sum_n phi_n F_n (phi = [1, x - x_c,
y - y_c], M = sum_j l_j phi_j phi_j^T, F_n the cell forces of eq. 14): the power of the nodal
loads equals the power of the cell forces for every affine motion, so their resultant and
their torque about any point are those of eq. 14 exactly.

Local fit (``fit_radius`` R > 0, :class:`LocalAffineMap`): one affine field fitted at each
covered cell x_n, the nodes weighted by l_j exp(-|x_j - x_n|^2 / R^2) (moving least squares),
its value at x_n the cell's velocity. An affine node motion is still reproduced exactly, so
a rigid body moves as with the global fit and the transpose keeps eq. 14's resultant and
torque; a bending body's motion, outside the one affine field, reaches the fluid (and its
loads the nodes) over the length R.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _clip(px, py, n, ax, sgn, c, qx, qy):
    """Clip polygon (px, py)[:n] to the half plane sgn * (coord_ax - c) <= 0 into (qx, qy)."""
    m = 0
    for k in range(n):
        x0, y0 = px[k], py[k]
        x1, y1 = px[(k + 1) % n], py[(k + 1) % n]
        d0 = sgn * ((x0 if ax == 0 else y0) - c)
        d1 = sgn * ((x1 if ax == 0 else y1) - c)
        if d0 <= 0.0:
            qx[m] = x0
            qy[m] = y0
            m += 1
        if (d0 < 0.0 < d1) or (d1 < 0.0 < d0):
            t = d0 / (d0 - d1)
            qx[m] = x0 + t * (x1 - x0)
            qy[m] = y0 + t * (y1 - y0)
            m += 1
    return m


@njit(cache=True)
def _area(px, py, n):
    a = 0.0
    for k in range(n):
        k1 = (k + 1) % n
        a += px[k] * py[k1] - px[k1] * py[k]
    return 0.5 * a


@njit(cache=True)
def _inside(px, py, x, y):
    """Crossing-number test of (x, y) against the closed polygon (px, py)."""
    n = px.shape[0]
    c = False
    for k in range(n):
        x0, y0 = px[k], py[k]
        x1, y1 = px[(k + 1) % n], py[(k + 1) % n]
        if (y0 > y) != (y1 > y):
            xi = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if x < xi:
                c = not c
    return c


@njit(cache=True)
def polygon_cells(px, py, lo_x, lo_y, dx, subsamples):
    """Cells (unwrapped indices, may lie outside the lattice) overlapped by the polygon and
    their solid fraction in (0, 1]. Returns (j, i, eps)."""
    n = px.shape[0]
    xmin, xmax, ymin, ymax = px.min(), px.max(), py.min(), py.max()
    i0 = int(np.floor((xmin - lo_x) / dx))
    i1 = int(np.floor((xmax - lo_x) / dx))
    j0 = int(np.floor((ymin - lo_y) / dx))
    j1 = int(np.floor((ymax - lo_y) / dx))
    ni, nj = i1 - i0 + 1, j1 - j0 + 1
    eps = np.zeros((nj, ni))
    if subsamples > 0:
        s = subsamples
        for jj in range(nj):
            for ii in range(ni):
                cnt = 0
                for a in range(s):
                    for b in range(s):
                        x = lo_x + (i0 + ii + (b + 0.5) / s) * dx
                        y = lo_y + (j0 + jj + (a + 0.5) / s) * dx
                        if _inside(px, py, x, y):
                            cnt += 1
                eps[jj, ii] = cnt / (s * s)
    else:
        edge = np.zeros((nj, ni), np.bool_)
        for k in range(n):
            x0, y0 = px[k], py[k]
            x1, y1 = px[(k + 1) % n], py[(k + 1) % n]
            a0 = int(np.floor((min(x0, x1) - lo_x) / dx)) - i0
            a1 = int(np.floor((max(x0, x1) - lo_x) / dx)) - i0
            b0 = int(np.floor((min(y0, y1) - lo_y) / dx)) - j0
            b1 = int(np.floor((max(y0, y1) - lo_y) / dx)) - j0
            for jj in range(max(b0, 0), min(b1, nj - 1) + 1):
                for ii in range(max(a0, 0), min(a1, ni - 1) + 1):
                    edge[jj, ii] = True
        cap = 2 * n + 8
        sx = np.empty(cap)  # the polygon clipped to the row's strip y0 <= y <= y0 + dx
        sy = np.empty(cap)
        ax_ = np.empty(cap)
        ay_ = np.empty(cap)
        bx_ = np.empty(cap)
        by_ = np.empty(cap)
        area_cell = dx * dx
        xs = np.empty(n)  # crossings of the row's centre line with the polygon
        for jj in range(nj):
            y0 = lo_y + (j0 + jj) * dx
            yc = y0 + 0.5 * dx
            nc = 0
            for k in range(n):
                ya, yb = py[k], py[(k + 1) % n]
                if (ya > yc) != (yb > yc):
                    xa, xb = px[k], px[(k + 1) % n]
                    xs[nc] = xa + (yc - ya) * (xb - xa) / (yb - ya)
                    nc += 1
            cr = np.sort(xs[:nc])
            ms = -1
            for ii in range(ni):
                x0 = lo_x + (i0 + ii) * dx
                if edge[jj, ii]:
                    if ms < 0:  # clip to the strip once per row, then each cell to x0, x1
                        m = _clip(px, py, n, 1, -1.0, y0, ax_, ay_)
                        ms = _clip(ax_, ay_, m, 1, 1.0, y0 + dx, sx, sy)
                    m = _clip(sx, sy, ms, 0, -1.0, x0, ax_, ay_)
                    m = _clip(ax_, ay_, m, 0, 1.0, x0 + dx, bx_, by_)
                    e = abs(_area(bx_, by_, m)) / area_cell if m >= 3 else 0.0
                    eps[jj, ii] = min(e, 1.0)
                else:  # wholly inside or outside: the centre's crossing parity decides
                    xc = x0 + 0.5 * dx
                    c = 0
                    while c < nc and cr[c] < xc:
                        c += 1
                    if c % 2 == 1:
                        eps[jj, ii] = 1.0
    cnt = 0
    for jj in range(nj):
        for ii in range(ni):
            if eps[jj, ii] > 1e-12:
                cnt += 1
    oj = np.empty(cnt, np.int64)
    oi = np.empty(cnt, np.int64)
    oe = np.empty(cnt)
    c = 0
    for jj in range(nj):
        for ii in range(ni):
            if eps[jj, ii] > 1e-12:
                oj[c] = j0 + jj
                oi[c] = i0 + ii
                oe[c] = eps[jj, ii]
                c += 1
    return oj, oi, oe


def polygon_area_centroid(p: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed area (m^2) and centroid of the closed polygon p (n, 2)."""
    x, y = p[:, 0], p[:, 1]
    nxt = np.arange(1, len(p) + 1) % len(p)
    x1, y1 = x[nxt], y[nxt]
    cr = x * y1 - x1 * y
    a = 0.5 * cr.sum()
    if abs(a) < 1e-300:
        return 0.0, p.mean(axis=0)
    cx = ((x + x1) * cr).sum() / (6 * a)
    cy = ((y + y1) * cr).sum() / (6 * a)
    return float(a), np.array([cx, cy])


class AffineMap:
    """The affine velocity fit of a closed surface and its transpose (module docstring)."""

    def __init__(self, p: np.ndarray):
        n = len(p)
        nxt = np.arange(1, n + 1) % n
        d = p[nxt] - p
        seg = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        self.w = 0.5 * (seg + seg[np.arange(-1, n - 1)])  # tributary lengths (m)
        self.area, self.xc = polygon_area_centroid(p)
        r = p - self.xc
        self.L = float(np.sqrt(np.max(r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]))) or 1.0
        self.phi = np.empty((n, 3))
        self.phi[:, 0] = 1.0
        self.phi[:, 1:] = r / self.L  # scaled by L: a well-conditioned M
        self.wphi = self.phi * self.w[:, None]
        M = self.wphi.T @ self.phi
        try:
            self.Minv = np.linalg.inv(M)
        except np.linalg.LinAlgError:  # degenerate polygon (all nodes on a line)
            self.Minv = np.linalg.pinv(M)

    def phi_at(self, x: np.ndarray) -> np.ndarray:
        out = np.empty((len(x), 3))
        out[:, 0] = 1.0
        out[:, 1:] = (x - self.xc) / self.L
        return out

    def velocity_coeffs(self, v: np.ndarray) -> np.ndarray:
        """A (3, 2): u_s(x) = phi(x)^T A."""
        return self.Minv @ (self.wphi.T @ v)

    def nodal_loads(self, Q: np.ndarray) -> np.ndarray:
        """f (n, 2) from the cell-force moments Q = sum_n phi_n F_n^T (3, 2)."""
        return self.wphi @ (self.Minv @ Q)

    def damping_blocks(self, K: np.ndarray) -> np.ndarray:
        """(n, n) scalar d f_i / d v_j (times the 2x2 identity) from K = sum_n D_n phi_n
        phi_n^T, D_n the cells' d F_n / d u_s."""
        return self.wphi @ (self.Minv @ K @ self.Minv) @ self.wphi.T


class LocalAffineMap:
    """The local (moving least squares) affine fit of a closed surface (module docstring).
    Same interface as :class:`AffineMap`, with the per-cell map P (cells x nodes) in place
    of the cells' affine coordinates: u_s = P v, nodal loads P^T F, damping P^T D P."""

    def __init__(self, p: np.ndarray, radius: float):
        n = len(p)
        nxt = np.arange(1, n + 1) % n
        d = p[nxt] - p
        seg = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        self.w = 0.5 * (seg + seg[np.arange(-1, n - 1)])
        self.p = p
        self.R = float(radius)

    def phi_at(self, x: np.ndarray) -> np.ndarray:
        """P (len(x), n): row k the fitted affine field's value at x[k] per node velocity."""
        r = (self.p[None, :, :] - x[:, None, :]) / self.R  # (cells, nodes, 2)
        wt = self.w[None, :] * np.exp(-(r[..., 0] ** 2 + r[..., 1] ** 2))
        phi = np.concatenate([np.ones(r.shape[:2] + (1,)), r], axis=2)  # (cells, nodes, 3)
        wphi = phi * wt[..., None]
        M = np.einsum("cja,cjb->cab", wphi, phi)
        e1 = np.zeros((len(x), 3, 1))
        e1[:, 0, 0] = 1.0
        c = np.linalg.solve(M, e1)[..., 0]  # M symmetric: row e1^T M^-1
        return np.einsum("ca,cja->cj", c, wphi)

    def velocity_coeffs(self, v: np.ndarray) -> np.ndarray:
        return v

    def nodal_loads(self, Q: np.ndarray) -> np.ndarray:
        return Q

    def damping_blocks(self, K: np.ndarray) -> np.ndarray:
        return K
