"""No slip at mirror points (``no_slip: mirror``) for dummy particles of bodies.

Instead of Adami's Shepard velocity at the dummy (:mod:`.dummy`), each dummy gets the fluid
velocity at its mirror point across the nearest surface, fitted by moving least squares, so
that the velocity varies linearly through the surface, where it is the body's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..kernels import SIGMA_2D
from ..neighbours import MAX_ROW_RUNS, cell_of_point, n_row_runs, n_rows, row_at, row_run, x_runs


@njit(cache=True, inline="always")
def _nearest_on_body(qx, qy, sx, sa, sb, s0, s1, lx, px):
    """The nearest point of the segments sa[k]-sb[k] (node positions sx (n, 2)), k in
    [s0, s1), to (qx, qy); periodic in x with length lx when ``px``. Returns the squared
    distance (m^2), the segment k, its parameter t in [0, 1] and the vector from the nearest
    point to (qx, qy) (m)."""
    best = np.inf
    bk = s0
    bt = 0.0
    bdx = 0.0
    bdy = 0.0
    for k in range(s0, s1):
        ax = sx[sa[k], 0]
        ay = sx[sa[k], 1]
        ex = sx[sb[k], 0] - ax
        ey = sx[sb[k], 1] - ay
        wx = qx - ax
        if px:
            wx -= lx * math.floor(wx / lx + 0.5 - (ex * 0.5) / lx)
        wy = qy - ay
        l2 = ex * ex + ey * ey
        t = 0.0
        if l2 > 0.0:
            t = min(max((wx * ex + wy * ey) / l2, 0.0), 1.0)
        dxs = wx - t * ex
        dys = wy - t * ey
        dd = dxs * dxs + dys * dys
        if dd < best:
            best = dd
            bk = k
            bt = t
            bdx = dxs
            bdy = dys
    return best, bk, bt, bdx, bdy


@njit(cache=True, parallel=True)
def mirror_velocity(
    xd,
    active,
    vvd,
    ws,
    x,
    v,
    rho,
    m,
    h,
    sx,
    sv,
    sa,
    sb,
    seg_start,
    body_of,
    ox,
    oy,
    csx,
    csy,
    start,
    nx,
    ny,
    px,
    py,
    lox,
    loy,
    lx,
    ly,
    kc,
):
    """No slip by the mirror point (``no_slip: mirror``; the fixed ghost points of Marrone et
    al. 2011, Comput. Methods Appl. Mech. Engrg. 200, with a dummy's own mirror point): for a
    dummy at depth delta below its nearest surface point x_s (outward normal n), the fluid
    velocity v_m at x_m = x_s + delta n, by a first-order moving least-squares fit over the
    fluid (Shepard's average where the fit is ill-conditioned), gives the dummy
    ``vvd = 2 u_s - v_m``: the velocity then varies linearly through the surface, where it is
    the body's, u_s (interpolated on the nearest segment). The surface weights of u_s go to
    ``ws`` (2, D): segment parameter t and segment index, for the linearisation."""
    hinv = 1.0 / h
    sig = SIGMA_2D / (h * h)
    r_cut2 = 4.0 * h * h
    for d in prange(xd.shape[1]):
        if not active[d]:
            continue
        qx = xd[0, d]
        qy = xd[1, d]
        b = body_of[d]
        _, bk, bt, bdx, bdy = _nearest_on_body(
            qx, qy, sx, sa, sb, seg_start[b], seg_start[b + 1], lx, px
        )
        ws[0, d] = bt
        ws[1, d] = bk
        # mirror point: x_m = x_d - 2 (x_d - x_s)
        mx = qx - 2.0 * bdx
        my = qy - 2.0 * bdy
        usx = (1.0 - bt) * sv[sa[bk], 0] + bt * sv[sb[bk], 0]
        usy = (1.0 - bt) * sv[sa[bk], 1] + bt * sv[sb[bk], 1]
        xw, yw, cx, cy = cell_of_point(mx, my, ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly)
        xr = x_runs(cx, nx, px, kc)
        # moments of the linear fit  [1, dx, dy] (weights V_j W)
        m00 = 0.0
        m01 = 0.0
        m02 = 0.0
        m11 = 0.0
        m12 = 0.0
        m22 = 0.0
        fu0 = 0.0
        fu1 = 0.0
        fu2 = 0.0
        fv0 = 0.0
        fv1 = 0.0
        fv2 = 0.0
        for ir in range(n_rows(kc)):
            ok, row0, shy = row_at(ir, cy, nx, ny, py, ly, kc)
            if not ok:
                continue
            for ip in range(MAX_ROW_RUNS):
                if ip == n_row_runs(xr):
                    break
                j0, j1, shx = row_run(ip, row0, xr, start, lx)
                oxw = xw - shx
                oyw = yw - shy
                for j in range(j0, j1):
                    rx = x[0, j] - oxw
                    ry = x[1, j] - oyw
                    r2 = rx * rx + ry * ry
                    if r2 >= r_cut2:
                        continue
                    q = math.sqrt(r2) * hinv
                    t = 1.0 - 0.5 * q
                    t2 = t * t
                    wk = sig * t2 * t2 * (1.0 + 2.0 * q) * m[j] / rho[j]
                    m00 += wk
                    m01 += wk * rx
                    m02 += wk * ry
                    m11 += wk * rx * rx
                    m12 += wk * rx * ry
                    m22 += wk * ry * ry
                    fu0 += wk * v[0, j]
                    fu1 += wk * v[0, j] * rx
                    fu2 += wk * v[0, j] * ry
                    fv0 += wk * v[1, j]
                    fv1 += wk * v[1, j] * rx
                    fv2 += wk * v[1, j] * ry
        if m00 <= 0.0:
            vvd[0, d] = usx
            vvd[1, d] = usy
            continue
        # value at the mirror point of the fit a + b . r: first row of the inverse moment
        # matrix (cofactors), applied to the right-hand sides
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        det = m00 * c00 + m01 * c01 + m02 * c02
        scale = m00 * m11 * m22
        if scale > 0.0 and det > 1e-3 * scale:
            vmx = (c00 * fu0 + c01 * fu1 + c02 * fu2) / det
            vmy = (c00 * fv0 + c01 * fv1 + c02 * fv2) / det
        else:
            vmx = fu0 / m00
            vmy = fv0 / m00
        vvd[0, d] = 2.0 * usx - vmx
        vvd[1, d] = 2.0 * usy - vmy
