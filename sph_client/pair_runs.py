"""The hand-blocked pair kernels of the rates pass: the pair sums over one candidate run.

:func:`sph_client.rates.fluid_rates` walks the candidate runs of :mod:`sph_client.neighbours`
and hands each run to one of these small inlined kernels (``_run_*``): one per viscous term
(eq. 5-6 with the Monaghan term, or the Morris et al. 1997 term; the equations and their
references are in :mod:`sph_client.fluid`), for one particle or for two particles of a cell at
once (``_run2_*``: they share the candidates' loads), with (``_tv``) and without the transport
velocity's shift sums. They are inlined into the pass (``inline="always"``): numba's cache
checks only the pass's own file, so after editing them clear ``sph_client/__pycache__``'s
``rates.*.nbi`` / ``*.nbc`` files.
"""

from __future__ import annotations

import math

from numba import njit, uint64

from fsi_common.numba_setup import FASTMATH


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_monaghan(
    j0, j1, ox, oy, vxi, vyi, rhoi, irhoi, pri, x, v, rho, irho, pr2, m, hinv, fac, cv, eta2
):
    """Pair sums of particle i over candidates j0..j1-1 (eq. 5-6, Monaghan viscous term)."""
    ax = 0.0
    ay = 0.0
    dr = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)  # unsigned: no negative-index wrap-around, so the loads vectorise
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        f = fac * t * t * t  # grad_i W = f r_ij
        dvx = vxi - v[0, j]
        dvy = vyi - v[1, j]
        vr = dvx * dx + dvy * dy
        pi_visc = -cv * vr / ((rhoi + rho[j]) * (r2 + eta2))
        mf = m[j] * f
        c = mf * (pri + pr2[j] + pi_visc)
        ax -= c * dx
        ay -= c * dy
        dr += mf * (vr)
    return ax, ay, dr


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_morris(
    j0, j1, ox, oy, vxi, vyi, rhoi, irhoi, pri, x, v, rho, irho, pr2, m, hinv, fac, cv, eta2
):
    """Pair sums of particle i over candidates j0..j1-1 (Morris et al. 1997 viscous term).

    With grad W = F r_ij, the term's r_ij . grad W / (r^2 + eta^2) is F r^2 / (r^2 + eta^2):
    F is finite at r = 0, so the regularisation is not needed and is dropped (it changes the
    term by eta^2 / r^2 < 1e-4 (h / r)^2, i.e. < 4e-4 for r > h / 2), which saves a
    division per candidate; 1 / rho comes precomputed.
    """
    ax = 0.0
    ay = 0.0
    dr = 0.0
    ci = cv * irhoi
    for jj in range(j0, j1):
        j = uint64(jj)  # unsigned: no negative-index wrap-around, so the loads vectorise
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        f = fac * t * t * t
        dvx = vxi - v[0, j]
        dvy = vyi - v[1, j]
        vr = dvx * dx + dvy * dy
        mf = m[j] * f
        c = mf * (pri + pr2[j])
        kv = ci * mf * irho[j]
        ax += kv * dvx - c * dx
        ay += kv * dvy - c * dy
        dr += mf * (vr)
    return ax, ay, dr


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_morris(
    j0,
    j1,
    oxa,
    oya,
    vxa,
    vya,
    ia_,
    pa,
    oxb,
    oyb,
    vxb,
    vyb,
    ib_,
    pb,
    x,
    v,
    irho,
    pr2,
    m,
    hinv,
    fac,
    cv,
):
    """:func:`_run_morris` for two particles a, b at once (they share the candidates: half
    the loads and loop overhead per pair)."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    ca = cv * ia_
    cb = cv * ib_
    for jj in range(j0, j1):
        j = uint64(jj)
        xj = x[0, j]
        yj = x[1, j]
        vxj = v[0, j]
        vyj = v[1, j]
        mj = m[j]
        pj = pr2[j]
        ij = irho[j]
        dx = oxa - xj
        dy = oya - yj
        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
        mf = mj * fac * t * t * t
        dvx = vxa - vxj
        dvy = vya - vyj
        c = mf * (pa + pj)
        kv = ca * mf * ij
        axa += kv * dvx - c * dx
        aya += kv * dvy - c * dy
        dra += mf * (dvx * dx + dvy * dy)
        dx = oxb - xj
        dy = oyb - yj
        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
        mf = mj * fac * t * t * t
        dvx = vxb - vxj
        dvy = vyb - vyj
        c = mf * (pb + pj)
        kv = cb * mf * ij
        axb += kv * dvx - c * dx
        ayb += kv * dvy - c * dy
        drb += mf * (dvx * dx + dvy * dy)
    return axa, aya, dra, axb, ayb, drb


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_monaghan(
    j0,
    j1,
    oxa,
    oya,
    vxa,
    vya,
    ra,
    pa,
    oxb,
    oyb,
    vxb,
    vyb,
    rb,
    pb,
    x,
    v,
    rho,
    pr2,
    m,
    hinv,
    fac,
    cv,
    eta2,
):
    """:func:`_run_monaghan` for two particles a, b at once."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)
        xj = x[0, j]
        yj = x[1, j]
        vxj = v[0, j]
        vyj = v[1, j]
        mj = m[j]
        pj = pr2[j]
        rj = rho[j]
        dx = oxa - xj
        dy = oya - yj
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        mf = mj * fac * t * t * t
        vr = (vxa - vxj) * dx + (vya - vyj) * dy
        c = mf * (pa + pj - cv * vr / ((ra + rj) * (r2 + eta2)))
        axa -= c * dx
        aya -= c * dy
        dra += mf * (vr)
        dx = oxb - xj
        dy = oyb - yj
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        mf = mj * fac * t * t * t
        vr = (vxb - vxj) * dx + (vyb - vyj) * dy
        c = mf * (pb + pj - cv * vr / ((rb + rj) * (r2 + eta2)))
        axb -= c * dx
        ayb -= c * dy
        drb += mf * (vr)
    return axa, aya, dra, axb, ayb, drb


# the same pair sums with the transport velocity's shift sums fused in (rates.fluid_rates): they
# also return S = sum_j m_j grad_i W_ij, their continuity sum is that of the transport velocity
# vt = v~, and their pressure sums leave out the particle's own p_i / rho_i^2, which the caller
# adds as a multiple of S (sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W = p_i/rho_i^2 S + ...)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_monaghan_tv(
    j0, j1, ox, oy, vxi, vyi, rhoi, txi, tyi, x, v, vt, rho, pr2, m, hinv, fac, cv, eta2
):
    """:func:`_run_monaghan` with the shift sums: returns ax (without p_i / rho_i^2), ay,
    drho (of v~), S_x, S_y."""
    ax = 0.0
    ay = 0.0
    dr = 0.0
    gx = 0.0
    gy = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        mf = m[j] * fac * t * t * t
        vr = (vxi - v[0, j]) * dx + (vyi - v[1, j]) * dy
        c = mf * (pr2[j] - cv * vr / ((rhoi + rho[j]) * (r2 + eta2)))
        ax -= c * dx
        ay -= c * dy
        dr += mf * ((txi - vt[0, j]) * dx + (tyi - vt[1, j]) * dy)
        gx += mf * dx
        gy += mf * dy
    return ax, ay, dr, gx, gy


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_morris_tv(
    j0, j1, ox, oy, vxi, vyi, irhoi, txi, tyi, x, v, vt, irho, pr2, m, hinv, fac, cv
):
    """:func:`_run_morris` with the shift sums: returns ax (without p_i / rho_i^2), ay,
    drho (of v~), S_x, S_y."""
    ax = 0.0
    ay = 0.0
    dr = 0.0
    gx = 0.0
    gy = 0.0
    ci = cv * irhoi
    for jj in range(j0, j1):
        j = uint64(jj)
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
        mf = m[j] * fac * t * t * t
        ij = irho[j]
        c = mf * pr2[j]
        kv = ci * mf * ij
        ax += kv * (vxi - v[0, j]) - c * dx
        ay += kv * (vyi - v[1, j]) - c * dy
        dr += mf * ((txi - vt[0, j]) * dx + (tyi - vt[1, j]) * dy)
        gx += mf * dx
        gy += mf * dy
    return ax, ay, dr, gx, gy


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_morris_tv(
    j0,
    j1,
    oxa,
    oya,
    vxa,
    vya,
    ia_,
    txa,
    tya,
    oxb,
    oyb,
    vxb,
    vyb,
    ib_,
    txb,
    tyb,
    x,
    v,
    vt,
    irho,
    pr2,
    m,
    hinv,
    fac,
    cv,
):
    """:func:`_run_morris_tv` for two particles a, b at once."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    gxa = 0.0
    gya = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    gxb = 0.0
    gyb = 0.0
    ca = cv * ia_
    cb = cv * ib_
    for jj in range(j0, j1):
        j = uint64(jj)
        xj = x[0, j]
        yj = x[1, j]
        vxj = v[0, j]
        vyj = v[1, j]
        txj = vt[0, j]
        tyj = vt[1, j]
        mj = m[j]
        pj = pr2[j]
        ij = irho[j]
        dx = oxa - xj
        dy = oya - yj
        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
        mf = mj * fac * t * t * t
        c = mf * pj
        kv = ca * mf * ij
        axa += kv * (vxa - vxj) - c * dx
        aya += kv * (vya - vyj) - c * dy
        dra += mf * ((txa - txj) * dx + (tya - tyj) * dy)
        gxa += mf * dx
        gya += mf * dy
        dx = oxb - xj
        dy = oyb - yj
        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
        mf = mj * fac * t * t * t
        c = mf * pj
        kv = cb * mf * ij
        axb += kv * (vxb - vxj) - c * dx
        ayb += kv * (vyb - vyj) - c * dy
        drb += mf * ((txb - txj) * dx + (tyb - tyj) * dy)
        gxb += mf * dx
        gyb += mf * dy
    return axa, aya, dra, axb, ayb, drb, gxa, gya, gxb, gyb


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_monaghan_tv(
    j0,
    j1,
    oxa,
    oya,
    vxa,
    vya,
    ra,
    txa,
    tya,
    oxb,
    oyb,
    vxb,
    vyb,
    rb,
    txb,
    tyb,
    x,
    v,
    vt,
    rho,
    pr2,
    m,
    hinv,
    fac,
    cv,
    eta2,
):
    """:func:`_run_monaghan_tv` for two particles a, b at once."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    gxa = 0.0
    gya = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    gxb = 0.0
    gyb = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)
        xj = x[0, j]
        yj = x[1, j]
        vxj = v[0, j]
        vyj = v[1, j]
        txj = vt[0, j]
        tyj = vt[1, j]
        mj = m[j]
        pj = pr2[j]
        rj = rho[j]
        dx = oxa - xj
        dy = oya - yj
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        mf = mj * fac * t * t * t
        vr = (vxa - vxj) * dx + (vya - vyj) * dy
        c = mf * (pj - cv * vr / ((ra + rj) * (r2 + eta2)))
        axa -= c * dx
        aya -= c * dy
        dra += mf * ((txa - txj) * dx + (tya - tyj) * dy)
        gxa += mf * dx
        gya += mf * dy
        dx = oxb - xj
        dy = oyb - yj
        r2 = dx * dx + dy * dy
        t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
        mf = mj * fac * t * t * t
        vr = (vxb - vxj) * dx + (vyb - vyj) * dy
        c = mf * (pj - cv * vr / ((rb + rj) * (r2 + eta2)))
        axb -= c * dx
        ayb -= c * dy
        drb += mf * ((txb - txj) * dx + (tyb - tyj) * dy)
        gxb += mf * dx
        gyb += mf * dy
    return axa, aya, dra, axb, ayb, drb, gxa, gya, gxb, gyb
