"""Dummy particles (Adami, Hu & Adams 2012, J. Comput. Phys. 231): what bodies and walls share.

Dummy particles stand on the fluid's lattice inside a solid, to a depth of one kernel support,
and take part in the fluid's sums. This module holds their two passes over the fluid, for the
dummies of bodies (:mod:`.dummy_solids`) and of walls (:mod:`.dummy_walls`) alike:

* **Pressure** (Adami et al. 2012, eq. 27): the Shepard average of the fluid pressures around
  the dummy plus the hydrostatic-like term of the wall-normal momentum balance,

      p_d = [ sum_f p_f W_df + (g - a_d) . sum_f rho_f r_df W_df ] / sum_f W_df,

  with ``r_df = x_d - x_f`` and ``a_d`` the dummy's acceleration; its density from the inverse
  of Tait's law (:func:`_extrapolate`).
* **No-slip** (ibid., eq. 22-23): in the viscous term the dummy carries the velocity
  ``2 u_d - v~_d``, with ``v~_d = sum_f v_f W_df / sum_f W_df`` the fluid velocity there, so
  that the interpolated velocity vanishes relative to the body at its surface (or the
  mirror-point velocity of :mod:`.mirror`). The continuity equation uses the body velocity
  ``u_d``.
* **Pair terms** (:func:`_interact`): pressure and viscous forces between each dummy and its
  fluid neighbours, their reactions on the dummies, and the derivative of those with respect
  to the dummy's body velocity (the viscous reaction is linear in ``u_d`` through ``2 u_d``).

Dummies with no fluid in reach are inactive. The dummy volume is dx^2 and its mass rho_d dx^2.
Units: SI (m, m/s, kg/m^3, Pa; forces per unit depth, N/m).
"""

from __future__ import annotations

import math

from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from ..fluid import GAMMA
from ..kernels import GRAD_2D, SIGMA_2D
from ..neighbours import MAX_ROW_RUNS, cell_of_point, n_row_runs, n_rows, row_at, row_run, x_runs
from .mirror import mirror_velocity


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _extrapolate(
    xd,
    ud,
    ad,
    active,
    pd,
    rhod,
    vvd,
    x,
    v,
    rho,
    pr2,
    h,
    gx,
    gy,
    rho0,
    B,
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
    """Adami's dummy pressure, density and no-slip velocity (gather over the fluid)."""
    hinv = 1.0 / h
    sig = SIGMA_2D / (h * h)
    r_cut2 = 4.0 * h * h
    for d in prange(xd.shape[1]):
        xw, yw, cx, cy = cell_of_point(
            xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly
        )
        xr = x_runs(cx, nx, px, kc)
        sw = 0.0
        sp = 0.0
        srx = 0.0
        sry = 0.0
        svx = 0.0
        svy = 0.0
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
                for j in range(j0, j1):
                    rx = oxw - x[0, j]
                    ry = oyw - x[1, j]
                    r2 = rx * rx + ry * ry
                    if r2 >= r_cut2:
                        continue
                    q = math.sqrt(r2) * hinv
                    t = 1.0 - 0.5 * q
                    t2 = t * t
                    wk = sig * t2 * t2 * (1.0 + 2.0 * q)
                    rj = rho[j]
                    sw += wk
                    sp += pr2[j] * rj * rj * wk
                    srx += rj * rx * wk
                    sry += rj * ry * wk
                    svx += v[0, j] * wk
                    svy += v[1, j] * wk
        if sw <= 0.0:
            active[d] = False
            pd[d] = 0.0
            rhod[d] = rho0
            vvd[0, d] = ud[0, d]
            vvd[1, d] = ud[1, d]
            continue
        active[d] = True
        p = (sp + (gx - ad[0, d]) * srx + (gy - ad[1, d]) * sry) / sw
        pd[d] = p
        base = max(p / B + 1.0, 0.5)  # Tait's law inverted (floored at 0.9 rho0)
        rhod[d] = rho0 * base ** (1.0 / GAMMA)
        vvd[0, d] = 2.0 * ud[0, d] - svx / sw
        vvd[1, d] = 2.0 * ud[1, d] - svy / sw


@njit(cache=True, fastmath=FASTMATH)
def _interact(
    xd,
    ud,
    active,
    pd,
    rhod,
    vvd,
    vol,
    x,
    v,
    rho,
    pr2,
    m,
    h,
    cv,
    eta2,
    morris,
    fw,
    drho,
    gs,
    dvs,
    fd,
    fdp,
    cd,
    md,
    cmd,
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
    """Pair terms between each dummy and its fluid neighbours (serial: the dummies are few, and
    the fluid entries are scattered without races).

    Adds to the fluid: ``fw`` (2, N) forces (N/m), ``drho`` (N,) density rates and ``gs``
    (2, N) the dummies' share of the transport velocity's shift sums (and, in ``drho``, that
    of the shift velocity ``dvs`` (2, N) to the continuity equation); writes for
    each dummy ``fd`` (2, D) the reaction on the body (N/m), ``fdp`` its pressure part, and
    ``cd`` (D, 2, 2) its derivative with respect to the dummy's body velocity (N s/m^2).

    Morris's viscous pair force is not central (it is along v_ij, not r_ij), so where it acts
    matters for the torque: at the dummy, as ``fd`` has it, its lever arm is that of a point
    up to a kernel support inside the body. ``md`` (D,) is the couple (N m/m) that moves each
    dummy's viscous reactions to the midpoints of their pairs, near the surface they cross,
    and ``cmd`` (D, 2) its derivative with respect to the dummy's body velocity.

    No slip: the viscous term sees the dummy at its no-slip velocity ``vvd`` (Adami's
    mirrored Shepard velocity, or the mirror-point one of :func:`mirror_velocity`)."""
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
    r_cut2 = 4.0 * h * h
    for d in range(xd.shape[1]):
        fd[0, d] = 0.0
        fd[1, d] = 0.0
        fdp[0, d] = 0.0
        fdp[1, d] = 0.0
        for a in range(2):
            for b in range(2):
                cd[d, a, b] = 0.0
        md[d] = 0.0
        cmd[d, 0] = 0.0
        cmd[d, 1] = 0.0
        if not active[d]:
            continue
        xw, yw, cx, cy = cell_of_point(
            xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly
        )
        xr = x_runs(cx, nx, px, kc)
        rw = rhod[d]
        irw = 1.0 / rw
        mw = rw * vol
        prw = pd[d] * irw * irw
        uwx = ud[0, d]
        uwy = ud[1, d]
        vwx = vvd[0, d]
        vwy = vvd[1, d]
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
                    # r_iw = x_i - x_w: grad_i W = F r_iw
                    rx = x[0, i] - oxw
                    ry = x[1, i] - oyw
                    r2 = rx * rx + ry * ry
                    if r2 >= r_cut2:
                        continue
                    t = 1.0 - 0.5 * math.sqrt(r2) * hinv
                    f = fac * t * t * t
                    mf = mw * f
                    mi = m[i]
                    gs[0, i] += mf * rx
                    gs[1, i] += mf * ry
                    # continuity with the body velocity
                    drho[i] += mf * (
                        (v[0, i] + dvs[0, i] - uwx) * rx + (v[1, i] + dvs[1, i] - uwy) * ry
                    )
                    # pressure
                    c = mf * (pr2[i] + prw)
                    fx = -c * rx
                    fy = -c * ry
                    fdp[0, d] -= mi * fx
                    fdp[1, d] -= mi * fy
                    dvx = v[0, i] - vwx
                    dvy = v[1, i] - vwy
                    if morris:
                        kv = cv * mf / (rho[i] * rw)
                        fx += kv * dvx
                        fy += kv * dvy
                        # f_body = -m_i kv (v_i - 2 u_w + v~): d f_body / d u_w = 2 m_i kv
                        kk = 2.0 * mi * kv
                        cd[d, 0, 0] += kk
                        cd[d, 1, 1] += kk
                        # the reaction -m_i kv dv moved from x_d to x_d + r_iw / 2
                        md[d] -= 0.5 * mi * kv * (rx * dvy - ry * dvx)
                        cmd[d, 0] -= 0.5 * kk * ry
                        cmd[d, 1] += 0.5 * kk * rx
                    else:
                        kp = cv * mf / ((rho[i] + rw) * (r2 + eta2))
                        vr = dvx * rx + dvy * ry
                        fx += kp * vr * rx
                        fy += kp * vr * ry
                        kk = 2.0 * mi * kp
                        cd[d, 0, 0] += kk * rx * rx
                        cd[d, 0, 1] += kk * rx * ry
                        cd[d, 1, 0] += kk * ry * rx
                        cd[d, 1, 1] += kk * ry * ry
                    fx *= mi
                    fy *= mi
                    fw[0, i] += fx
                    fw[1, i] += fy
                    fd[0, d] -= fx
                    fd[1, d] -= fy


def apply_dummies(d, x, v, rho, pr2, m, cells, fw, drho, gs, dvs) -> None:
    """Adami's extrapolation and the dummy-fluid pair terms for the dummies of ``d`` (a
    :class:`DummySolids` or :class:`DummyWalls`)."""
    fl = d.fluid
    c = cells
    geo = (
        c.origin[0],
        c.origin[1],
        c.cs[0],
        c.cs[1],
        c.start,
        c.nx,
        c.ny,
        c.periodic[0],
        c.periodic[1],
        c.lo[0],
        c.lo[1],
        c.length[0] if c.periodic[0] else 1.0,
        c.length[1] if c.periodic[1] else 1.0,
        c.split,
    )
    _extrapolate(
        d.xd,
        d.ud,
        d.ad,
        d.active,
        d.pd,
        d.rhod,
        d.vvd,
        x,
        v,
        rho,
        pr2,
        fl.h,
        fl.gravity[0],
        fl.gravity[1],
        fl.rho0,
        fl.B,
        *geo,
    )
    if d.mirror:
        mirror_velocity(
            d.xd,
            d.active,
            d.vvd,
            d._ws,
            x,
            v,
            rho,
            m,
            fl.h,
            d._sx,
            d._sv,
            d._sa,
            d._sb,
            d._sstart,
            d._body_of,
            *geo,
        )
    _interact(
        d.xd,
        d.ud,
        d.active,
        d.pd,
        d.rhod,
        d.vvd,
        d.vol,
        x,
        v,
        rho,
        pr2,
        m,
        fl.h,
        d._cv,
        d._eta2,
        d._morris,
        fw,
        drho,
        gs,
        dvs,
        d.fd,
        d.fdp,
        d.cd,
        d.md,
        d.cmd,
        *geo,
    )
