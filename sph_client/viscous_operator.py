"""The matrix of the implicit viscous update (:mod:`sph_client.viscous`): its assembly from
the step's neighbour pairs, and the dummy particles' share of it and their reactions.

The backward-Euler Morris update solves ``A v = b`` with ``A = M + dt L``, M the masses and L
the weighted graph Laplacian of the fluid pairs (weights ``m_i m_j w_ij``, ``w_ij = -2 mu
F_ij / (rho_i rho_j)``), plus, on the diagonal, the dummies' no-slip terms (Morris, Fox &
Zhu 1997, the dummy's velocity extrapolated through the wall with the factor beta of
:func:`_beta`). :func:`_pairs` stores each particle's fluid neighbours and weights (walking
the candidates with the traversal of :mod:`sph_client.neighbours`), :func:`_dummy_diag`
adds the dummies' diagonal and right-hand side, and :func:`_dummy_reactions`, after the
solve, the dummies' viscous reactions (forces, midpoint couples, ``dfdv``). The solver and
its equations are in :mod:`sph_client.viscous`.

Units: SI (m, s, kg/m^3, Pa s; masses per unit depth).
"""

from __future__ import annotations

import math

from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from .kernels import GRAD_2D
from .neighbours import MAX_ROW_RUNS, cell_of_point, n_row_runs, n_rows, row_at, row_run, x_runs

#: the cap of Morris's boundary factor beta = 1 + d_d / d_i (:func:`_beta`); 0 (default):
#: the mirror of v_i, beta = 2 (the caps measured: docs/sph.md, "Viscous step")
BETA_MAX = 0.0


@njit(cache=True, inline="always")
def _beta(di, dd, bmax):
    """v_i - v_d = beta (v_i - u_d): beta = 1 + d_d / d_i (Morris et al. 1997, the dummy's
    velocity extrapolated through the wall, d the distances to it), at most bmax; with
    bmax <= 0 the mirror of v_i, beta = 2."""
    if bmax <= 0.0:
        return 2.0
    if di <= dd / (bmax - 1.0):
        return bmax
    return 1.0 + dd / di


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _pairs(
    x, rho, m, mr, h, cv, dt, nbr, wgt, cnt, diag, cell_sorted, start, nx, ny, px, py, lx, ly, kc
):
    """Store each particle's fluid neighbours ``nbr[i, :cnt[i]]`` and the matrix weights
    ``wgt = dt m_i m_j w_ij`` (kg/s); ``diag`` = m_i + sum_j wgt. Returns the largest count
    (the rows are cut at the capacity, so a larger value means: grow and call again)."""
    cap = nbr.shape[1]
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
    r_cut2 = 4.0 * h2
    for i in prange(m.shape[0]):  # m_j / rho_j, once per particle (a division per pair less)
        mr[i] = m[i] / rho[i]
    for c in prange(nx * ny):
        s0 = start[c]
        s1 = start[c + 1]
        if s1 == s0:
            continue
        cx = c % nx
        cy = c // nx
        xr = x_runs(cx, nx, px, kc)
        for i in range(s0, s1):
            xi = x[0, i]
            yi = x[1, i]
            ci = -dt * cv * fac * mr[i]
            k = 0
            d = m[i]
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
                        if j == i:
                            continue
                        dx = ox - x[0, j]
                        dy = oy - x[1, j]
                        r2 = dx * dx + dy * dy
                        if r2 >= r_cut2:
                            continue
                        t = 1.0 - 0.5 * math.sqrt(r2) * hinv
                        wv = ci * mr[j] * t * t * t
                        d += wv
                        if k < cap:
                            nbr[i, k] = j
                            wgt[i, k] = wv
                        k += 1
            cnt[i] = k
            diag[i] = d
    # the largest count, after the loop (as a max-reduction of the parallel loop, numba's
    # parfor pass failed on it: "unexpected cycle in lookup()", numba 0.68.1)
    big = 0
    for i in range(cnt.shape[0]):
        big = max(big, cnt[i])
    return big


@njit(cache=True, fastmath=FASTMATH)
def _dummy_diag(
    xd,
    ud,
    active,
    nrm,
    dd,
    bmax,
    vol,
    x,
    rho,
    m,
    h,
    cv,
    dt,
    diag,
    rhs,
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
    """The dummies' share: ``diag_i += dt 2 m_i m_d w_id`` and ``rhs_i += the same u_d``
    (serial scatter; the dummies are few)."""
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
    r_cut2 = 4.0 * h2
    for d in range(xd.shape[1]):
        if not active[d]:
            continue
        xw, yw, cx, cy = cell_of_point(
            xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly
        )
        xr = x_runs(cx, nx, px, kc)
        cd = -dt * cv * vol  # dt m_d w_id rho_i / F = -dt cv m_d / rho_d
        nx_ = nrm[0, d]
        ny_ = nrm[1, d]
        ddd = dd[d]
        for ir in range(n_rows(kc)):
            ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
            if not ok:
                continue
            for ip in range(MAX_ROW_RUNS):
                if ip == n_row_runs(xr):
                    break
                j0, j1, sx = row_run(ip, row0, xr, start, lx)
                oxw = xw - sx
                oyw = yw - sy
                for i in range(j0, j1):
                    rx = x[0, i] - oxw
                    ry = x[1, i] - oyw
                    r2 = rx * rx + ry * ry
                    if r2 >= r_cut2:
                        continue
                    t = 1.0 - 0.5 * math.sqrt(r2) * hinv
                    beta = _beta(rx * nx_ + ry * ny_ - ddd, ddd, bmax)
                    wv = beta * cd * m[i] * fac * t * t * t / rho[i]
                    diag[i] += wv
                    rhs[0, i] += wv * ud[0, d]
                    rhs[1, i] += wv * ud[1, d]


@njit(cache=True, fastmath=FASTMATH)
def _dummy_reactions(
    xd,
    ud,
    active,
    nrm,
    dd,
    bmax,
    vol,
    x,
    v,
    rho,
    m,
    h,
    cv,
    fd,
    cdm,
    md,
    cmd,
    fv,
    mv,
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
    """Add to each dummy the viscous reaction of the solved velocities (as
    :func:`sph_client.boundaries.dummy._interact` with the dummy at ``2 u_d - v_i``): ``fd``
    (2, D) N/m, ``cdm`` (D, 2, 2) its derivative by u_d, ``md`` (D,) the midpoint couple and
    ``cmd`` (D, 2) its derivative; ``fv`` (2, D) and ``mv`` (D,) receive the viscous parts
    alone."""
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
    r_cut2 = 4.0 * h2
    for d in range(xd.shape[1]):
        fv[0, d] = 0.0
        fv[1, d] = 0.0
        mv[d] = 0.0
        if not active[d]:
            continue
        xw, yw, cx, cy = cell_of_point(
            xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly
        )
        xr = x_runs(cx, nx, px, kc)
        nx_ = nrm[0, d]
        ny_ = nrm[1, d]
        ddd = dd[d]
        for ir in range(n_rows(kc)):
            ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
            if not ok:
                continue
            for ip in range(MAX_ROW_RUNS):
                if ip == n_row_runs(xr):
                    break
                j0, j1, sx = row_run(ip, row0, xr, start, lx)
                oxw = xw - sx
                oyw = yw - sy
                for i in range(j0, j1):
                    rx = x[0, i] - oxw
                    ry = x[1, i] - oyw
                    r2 = rx * rx + ry * ry
                    if r2 >= r_cut2:
                        continue
                    t = 1.0 - 0.5 * math.sqrt(r2) * hinv
                    beta = _beta(rx * nx_ + ry * ny_ - ddd, ddd, bmax)
                    kv = cv * vol * fac * t * t * t / rho[i]  # cv m_d F / (rho_i rho_d) <= 0
                    mi = m[i]
                    dvx = beta * (v[0, i] - ud[0, d])  # v_i - v_d
                    dvy = beta * (v[1, i] - ud[1, d])
                    fv[0, d] -= mi * kv * dvx
                    fv[1, d] -= mi * kv * dvy
                    kk = beta * mi * kv
                    cdm[d, 0, 0] += kk
                    cdm[d, 1, 1] += kk
                    mv[d] -= 0.5 * mi * kv * (rx * dvy - ry * dvx)
                    cmd[d, 0] -= 0.5 * kk * ry
                    cmd[d, 1] += 0.5 * kk * rx
        fd[0, d] += fv[0, d]
        fd[1, d] += fv[1, d]
        md[d] += mv[d]
