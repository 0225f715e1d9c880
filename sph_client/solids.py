"""Solid bodies as dummy particles: the generalized wall boundary of Adami, Hu & Adams (2012).

The paper's force fields (eq. 7-8, :mod:`sph_client.boundary`) are the default boundary of
every surface. For closed surfaces (the server's bodies) the fluid map may choose
``solid_model: dummy`` instead: the inside of each body, to a depth of one kernel support,
is filled with dummy particles on the fluid's lattice, which take part in the fluid's sums:

* **Position and motion** follow the surface nodes through mean value coordinates
  (Floater 2003, Comput. Aided Geom. Des. 20; Hormann & Floater 2006, ACM TOG 25) computed
  once in the reference configuration of SETUP: ``x_d = sum_k lambda_dk X_k``,
  ``u_d = sum_k lambda_dk V_k``. The weights reproduce affine maps exactly, so a rigid body's
  dummies move rigidly, and a deformable body's follow its boundary smoothly. The body
  acceleration ``a_d`` is the difference of ``u_d`` over the step.
* **Pressure** (Adami et al. 2012, J. Comput. Phys. 231, eq. 27): the Shepard average of the
  fluid pressures around the dummy plus the hydrostatic-like term of the wall-normal momentum
  balance,

      p_d = [ sum_f p_f W_df + (g - a_d) . sum_f rho_f r_df W_df ] / sum_f W_df,

  with ``r_df = x_d - x_f``; its density from the inverse of Tait's law.
* **No-slip** (ibid., eq. 22-23): in the viscous term the dummy carries the velocity
  ``2 u_d - v~_d``, with ``v~_d = sum_f v_f W_df / sum_f W_df`` the fluid velocity there, so
  that the interpolated velocity vanishes relative to the body at its surface. The continuity
  equation uses the body velocity ``u_d``.
* **Force on the body**: the reaction to the pair forces the dummies exert on the fluid
  (pressure and viscous), mapped to the surface nodes by virtual work, ``f_k = sum_d
  lambda_dk f_d``; because the weights reproduce affine maps, the nodal forces have exactly the
  dummies' resultant force and torque about any point.
* **Linearisation** (the protocol's ``dfdv``): the viscous reaction is linear in ``u_d``
  (through ``2 u_d``): ``d f_k / d V_l = sum_d lambda_dk C_d lambda_dl`` with ``C_d`` the 2x2
  derivative of ``f_d`` (negative semi-definite: added damping). The dependence through the
  pressure's acceleration term is left out.

Dummies with no fluid in reach are inactive. The dummy volume is dx^2 and its mass rho_d dx^2.
Units: SI (m, m/s, kg/m^3, Pa; forces per unit depth, N/m).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from fsi_common.numba_setup import FASTMATH

from .fluid import GAMMA, FluidParams, viscous_coefficient
from .kernels import GRAD_2D, SIGMA_2D
from .neighbours import x_runs, y_row

SOLID_MODELS = ("force_field", "dummy")


# -- geometry ----------------------------------------------------------------------------------


def mean_value_coordinates(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Mean value coordinates (P, V) of ``points`` (P, 2) inside the closed polygon (V, 2).

    ``w_k = (tan(a_{k-1} / 2) + tan(a_k / 2)) / |p_k - x|`` with ``a_k`` the signed angle at
    x between p_k and p_{k+1}, normalised to sum 1 (Floater 2003, eq. 3.1). Rows reproduce
    every affine function of the vertices exactly.
    """
    d = poly[None, :, :] - points[:, None, :]  # (P, V, 2)
    r = np.hypot(d[..., 0], d[..., 1])
    if np.any(r < 1e-12 * np.abs(poly).max()):
        raise ValueError("a dummy particle coincides with a surface node")
    dn = np.roll(d, -1, axis=1)
    rn = np.roll(r, -1, axis=1)
    cross = d[..., 0] * dn[..., 1] - d[..., 1] * dn[..., 0]
    dot = d[..., 0] * dn[..., 0] + d[..., 1] * dn[..., 1]
    # tan(a/2) = sin a / (1 + cos a) = cross / (r rn + dot)
    tan_half = cross / (r * rn + dot)
    w = (np.roll(tan_half, 1, axis=1) + tan_half) / r
    return w / w.sum(axis=1, keepdims=True)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (P,) of each point to the nearest of the segments a-b ((M, 2) each)."""
    e = b - a
    l2 = np.maximum((e * e).sum(axis=1), 1e-300)
    out = np.full(len(p), np.inf)
    for k in range(len(a)):
        w = p - a[k]
        s = np.clip(w @ e[k] / l2[k], 0.0, 1.0)
        out = np.minimum(out, np.hypot(w[:, 0] - s * e[k, 0], w[:, 1] - s * e[k, 1]))
    return out


def dummy_points(poly: np.ndarray, dx: float, origin, depth: float) -> np.ndarray:
    """Lattice points (spacing dx, cell-centred from ``origin``, as the fluid's) inside the
    closed polygon, no deeper than ``depth`` (m) below its boundary."""
    from .setup import inside_polygon, lattice

    origin = np.asarray(origin, float)
    lo = origin + np.floor((poly.min(axis=0) - origin) / dx) * dx
    p = lattice(lo, poly.max(axis=0) + dx, dx)
    p = p[inside_polygon(p, poly)]
    if len(p) == 0:
        return p
    dist = _segment_distance(p, poly, np.roll(poly, -1, axis=0))
    return p[(dist <= depth) & (dist > 1e-6 * dx)]


# -- the pair loops ------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _cell_of(xd, yd, ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly):
    if px:
        xd = lox + (xd - lox) % lx
    if py:
        yd = loy + (yd - loy) % ly
    cx = int(math.floor((xd - ox) / csx))
    cy = int(math.floor((yd - oy) / csy))
    cx = min(max(cx, 0), nx - 1)
    cy = min(max(cy, 0), ny - 1)
    return xd, yd, cx, cy


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _extrapolate(xd, ud, ad, active, pd, rhod, vvd, x, v, rho, pr2, h, gx, gy, rho0, B,
                 ox, oy, csx, csy, start, nx, ny, px, py, lox, loy, lx, ly, kc):
    """Adami's dummy pressure, density and no-slip velocity (gather over the fluid)."""
    hinv = 1.0 / h
    sig = SIGMA_2D / (h * h)
    r_cut2 = 4.0 * h * h
    for d in prange(xd.shape[1]):
        xw, yw, cx, cy = _cell_of(xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox,
                                  loy, lx, ly)
        a0, a1, b0, b1, sb = x_runs(cx, nx, px, kc)
        sw = 0.0
        sp = 0.0
        srx = 0.0
        sry = 0.0
        svx = 0.0
        svy = 0.0
        for dyc in range(-kc, kc + 1):
            jy, sy = y_row(cy, dyc, ny, py)
            if jy < 0:
                continue
            row = jy * nx
            oyw = yw - sy * ly
            for run in range(2):
                if run == 0:
                    j0 = start[row + a0]
                    j1 = start[row + a1 + 1]
                    sx = 0.0
                else:
                    if b1 < b0:
                        break
                    j0 = start[row + b0]
                    j1 = start[row + b1 + 1]
                    sx = sb * lx
                oxw = xw - sx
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
def _mirror_velocity(xd, active, vvd, ws, x, v, rho, m, h, sx, sv, sa, sb, seg_start, body_of,
                     ox, oy, csx, csy, start, nx, ny, px, py, lox, loy, lx, ly, kc):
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
        _, bk, bt, bdx, bdy = _nearest_on_body(qx, qy, sx, sa, sb, seg_start[b],
                                               seg_start[b + 1], lx, px)
        ws[0, d] = bt
        ws[1, d] = bk
        # mirror point: x_m = x_d - 2 (x_d - x_s)
        mx = qx - 2.0 * bdx
        my = qy - 2.0 * bdy
        usx = (1.0 - bt) * sv[sa[bk], 0] + bt * sv[sb[bk], 0]
        usy = (1.0 - bt) * sv[sa[bk], 1] + bt * sv[sb[bk], 1]
        xw, yw, cx, cy = _cell_of(mx, my, ox, oy, csx, csy, nx, ny, px, py, lox, loy, lx, ly)
        a0, a1, b0, b1, sbx = x_runs(cx, nx, px, kc)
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
        for dyc in range(-kc, kc + 1):
            jy, sy = y_row(cy, dyc, ny, py)
            if jy < 0:
                continue
            row = jy * nx
            oyw = yw - sy * ly
            for run in range(2):
                if run == 0:
                    j0 = start[row + a0]
                    j1 = start[row + a1 + 1]
                    sxx = 0.0
                else:
                    if b1 < b0:
                        break
                    j0 = start[row + b0]
                    j1 = start[row + b1 + 1]
                    sxx = sbx * lx
                oxw = xw - sxx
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


@njit(cache=True, fastmath=FASTMATH)
def _interact(xd, ud, active, pd, rhod, vvd, vol, x, v, rho, pr2, m, h, cv, eta2, morris,
              fw, drho, gs, dvs, fd, fdp, cd, md, cmd, ox, oy, csx, csy, start, nx, ny, px, py,
              lox, loy, lx, ly, kc):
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
    mirrored Shepard velocity, or the mirror-point one of :func:`_mirror_velocity`)."""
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
        xw, yw, cx, cy = _cell_of(xd[0, d], xd[1, d], ox, oy, csx, csy, nx, ny, px, py, lox,
                                  loy, lx, ly)
        a0, a1, b0, b1, sb = x_runs(cx, nx, px, kc)
        rw = rhod[d]
        irw = 1.0 / rw
        mw = rw * vol
        prw = pd[d] * irw * irw
        uwx = ud[0, d]
        uwy = ud[1, d]
        vwx = vvd[0, d]
        vwy = vvd[1, d]
        for dyc in range(-kc, kc + 1):
            jy, sy = y_row(cy, dyc, ny, py)
            if jy < 0:
                continue
            row = jy * nx
            oyw = yw - sy * ly
            for run in range(2):
                if run == 0:
                    j0 = start[row + a0]
                    j1 = start[row + a1 + 1]
                    sx = 0.0
                else:
                    if b1 < b0:
                        break
                    j0 = start[row + b0]
                    j1 = start[row + b1 + 1]
                    sx = sb * lx
                oxw = xw - sx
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
                    drho[i] += mf * ((v[0, i] + dvs[0, i] - uwx) * rx
                                     + (v[1, i] + dvs[1, i] - uwy) * ry)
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


def _apply_dummies(d, x, v, rho, pr2, m, cells, fw, drho, gs, dvs) -> None:
    """Adami's extrapolation and the dummy-fluid pair terms for the dummies of ``d`` (a
    :class:`DummySolids` or :class:`DummyWalls`)."""
    fl = d.fluid
    c = cells
    geo = (c.origin[0], c.origin[1], c.cs[0], c.cs[1], c.start, c.nx, c.ny, c.periodic[0],
           c.periodic[1], c.lo[0], c.lo[1], c.length[0] if c.periodic[0] else 1.0,
           c.length[1] if c.periodic[1] else 1.0, c.split)
    _extrapolate(d.xd, d.ud, d.ad, d.active, d.pd, d.rhod, d.vvd, x, v, rho, pr2, fl.h,
                 fl.gravity[0], fl.gravity[1], fl.rho0, fl.B, *geo)
    if d.mirror:
        _mirror_velocity(d.xd, d.active, d.vvd, d._ws, x, v, rho, m, fl.h, d._sx, d._sv, d._sa,
                         d._sb, d._sstart, d._body_of, *geo)
    _interact(d.xd, d.ud, d.active, d.pd, d.rhod, d.vvd, d.vol, x, v, rho, pr2, m, fl.h, d._cv,
              d._eta2, d._morris, fw, drho, gs, dvs, d.fd, d.fdp, d.cd, d.md, d.cmd, *geo)


class DummySolids:
    """The closed surfaces of SETUP as dummy-particle solids (see the module docstring).

    Parameters
    ----------
    X, V : (nodes, 2) arrays
        All surface nodes of SETUP (m, m/s): the reference configuration.
    polygons : list of int arrays
        For each solid, its node indices in polygon order.
    dx : float
        Lattice spacing (m); the dummies' volume is dx^2.
    fluid : FluidParams
    origin : (2,) lattice origin (the fluid's: the domain's lower corner).
    mirror : bool
        No slip by the velocity at each dummy's mirror point (:func:`_mirror_velocity`)
        instead of Adami's Shepard average at the dummy.
    midpoint_torque : bool
        Let the viscous reactions act at the midpoints of their dummy-fluid pairs instead of
        at the dummies (:func:`_interact`'s ``md``): a couple per body, spread over its nodes.
    """

    def __init__(self, X, V, polygons, dx: float, fluid: FluidParams, origin,
                 mirror: bool = False, midpoint_torque: bool = False):
        X = np.asarray(X, float)
        V = np.asarray(V, float)
        self.fluid = fluid
        self.n_nodes = len(X)
        self.vol = dx * dx
        depth = fluid.support + 0.5 * dx
        rows, cols, vals, pts = [], [], [], []
        n = 0
        self.body_of = []
        for b, nodes in enumerate(polygons):
            nodes = np.asarray(nodes, np.int64)
            poly = X[nodes]
            p = dummy_points(poly, dx, origin, depth)
            if len(p) == 0:
                raise ValueError(f"closed surface {b} holds no dummy particle (smaller than "
                                 f"dx = {dx:.3g} m?)")
            lam = mean_value_coordinates(p, poly)
            rows.append(np.repeat(np.arange(n, n + len(p)), len(nodes)))
            cols.append(np.tile(nodes, len(p)))
            vals.append(lam.ravel())
            pts.append(p)
            self.body_of.extend([b] * len(p))
            n += len(p)
        import scipy.sparse as sp

        self.n = n
        #: (dummies x nodes) mean value weights: x_d = L X
        self.L = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                               shape=(n, self.n_nodes))
        self.LT = self.L.T.tocsr()
        self._Ld = self.L.toarray()  # dense copy for the damping blocks (dummies x nodes)
        self.x0 = np.concatenate(pts)
        self.xd = np.ascontiguousarray((self.L @ X).T)
        self.ud = np.ascontiguousarray((self.L @ V).T)
        self.ad = np.zeros((2, n))
        self._u_prev = self.ud.copy()
        self.active = np.zeros(n, np.bool_)
        self.pd = np.zeros(n)
        self.rhod = np.full(n, fluid.rho0)
        self.vvd = np.zeros((2, n))
        self.fd = np.zeros((2, n))
        self.fdp = np.zeros((2, n))  #: the pressure part of fd (N/m)
        self.cd = np.zeros((n, 2, 2))
        self.f = np.zeros((2, self.n_nodes))  #: nodal forces of the last call (2, nodes)
        self._cv = viscous_coefficient(fluid)
        self._eta2 = (fluid.eta_over_h * fluid.h) ** 2
        self._morris = fluid.viscosity == "morris"
        self._first = True
        # the surfaces as segments, for the mirror-point no-slip rule
        self._sx = np.array(X, float)  # a copy: set_state writes into it
        self._sv = np.array(V, float)
        self.mirror = bool(mirror)
        self._ws = np.zeros((2, n))  # nearest segment parameter and index (mirror rule)
        self.md = np.zeros(n)
        self.cmd = np.zeros((n, 2))
        self.midpoint_torque = bool(midpoint_torque)
        self._polys = [np.asarray(p_, np.int64) for p_ in polygons]
        self._sa = np.concatenate([np.asarray(p_, np.int64) for p_ in polygons])
        self._sb = np.concatenate([np.roll(np.asarray(p_, np.int64), -1) for p_ in polygons])
        self._sstart = np.cumsum([0] + [len(p_) for p_ in polygons]).astype(np.int64)
        self._body_of = np.asarray(self.body_of, np.int64)

    def set_state(self, X, V, dt: float | None = None) -> None:
        """New node positions and velocities ((nodes, 2), m and m/s); ``dt`` (s) since the
        last state gives the dummies' acceleration (none on the first call)."""
        self.xd[...] = (self.L @ np.asarray(X, float)).T
        self._sx[...] = X
        self._sv[...] = V
        u = (self.L @ np.asarray(V, float)).T
        if dt is not None and dt > 0 and not self._first:
            self.ad[...] = (u - self._u_prev) / dt
        self._u_prev[...] = u
        self.ud[...] = u
        self._first = False

    def apply(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs) -> None:
        """Add the dummies' forces on the fluid to ``fw`` (2, N) and their density rates to
        ``drho``; store the nodal reactions in :attr:`f` (N/m). ``x, v, rho, pr2, m`` are the
        fluid's arrays in the cell order of ``cells``."""
        _apply_dummies(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs)
        self.f[0] = self.LT @ self.fd[0]
        self.f[1] = self.LT @ self.fd[1]
        if self.midpoint_torque:
            for b, e in self._couple_arms():
                M = self.md[self._body_of == b].sum()
                self.f[0, self._polys[b]] += M * e[:, 0]
                self.f[1, self._polys[b]] += M * e[:, 1]

    def _couple_arms(self):
        """For each body b: (b, e) with e (nodes of b, 2) the nodal forces of a unit couple,
        e_k = z x (X_k - X_c) / sum_k |X_k - X_c|^2 (no net force, torque 1 about any
        point), at the current node positions."""
        for b, nodes in enumerate(self._polys):
            r = self._sx[nodes] - self._sx[nodes].mean(axis=0)
            yield b, np.stack([-r[:, 1], r[:, 0]], axis=1) / np.sum(r * r)

    def node_damping(self) -> np.ndarray:
        """d f_nodes / d V_nodes of the last :meth:`apply` as a dense (2 nodes, 2 nodes)
        array (the viscous reaction; N s/m^2)."""
        L = self._Ld
        nn = self.n_nodes
        # the dummies' no-slip velocity follows u_d = L V (Adami), or with the mirror
        # rule the surface point's velocity u_s = S V
        S = L
        if self.mirror:
            S = np.zeros_like(L)
            t = self._ws[0]
            k = self._ws[1].astype(np.int64)
            rows = np.arange(self.n)
            np.add.at(S, (rows, self._sa[k]), 1.0 - t)
            np.add.at(S, (rows, self._sb[k]), t)
        out = np.zeros((2 * nn, 2 * nn))
        for a in range(2):
            for b in range(2):
                out[a::2, b::2] = L.T @ (self.cd[:, a, b][:, None] * S)
        if self.midpoint_torque:
            for b, e in self._couple_arms():
                sel = self._body_of == b
                G = self.cmd[sel].T @ S[sel]  # (2, nodes): d M_b / d V
                rows = self._polys[b]
                for a in range(2):
                    for c in range(2):
                        out[2 * rows[:, None] + a, np.arange(nn)[None, :] * 2 + c] += (
                            e[:, a][:, None] * G[c][None, :])
        return out

    def linearization(self, scale: float = 1.0):
        """dfdv blocks (rows, cols as int32, blocks (K, 2, 2)) of the last :meth:`apply`,
        multiplied by ``scale``: one block per pair of nodes of the same solid."""
        D = self.node_damping() * scale
        nn = self.n_nodes
        blk = D.reshape(nn, 2, nn, 2).transpose(0, 2, 1, 3)
        nz = np.abs(blk).sum(axis=(2, 3)) > 0
        r, c = np.nonzero(nz)
        return r.astype(np.int32), c.astype(np.int32), np.ascontiguousarray(blk[r, c])

    def positions(self) -> np.ndarray:
        """Dummy positions (D, 2), m."""
        return self.xd.T.copy()


# -- the traction the Laplacian viscous form does not transmit ----------------------------------


def wall_dummy_points(wx: np.ndarray, wseg: np.ndarray, dx: float, lo, hi, periodic,
                      depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Lattice points (cell-centred from ``lo``, as the fluid's) within ``depth`` of a wall
    segment and outside the fluid box [lo, hi] in a non-periodic direction: the wall's
    dummy layers. Returns the points (P, 2) and, for each, the index of its nearest segment."""
    from .setup import lattice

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
    dist = np.stack([_segment_distance(p, a[j:j + 1], b[j:j + 1]) for j in range(len(a))],
                    axis=1)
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
            raise ValueError("wall_model 'dummy': no wall lies on a non-periodic side of the "
                             "domain (the dummy layers go outside the box [lo, hi])")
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
        _apply_dummies(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs)
        self.force[0] = self.fd[0].sum()
        self.force[1] = self.fd[1].sum()

    def positions(self) -> np.ndarray:
        return self.xd.T.copy()


def polygon_orientation(X: np.ndarray, poly: np.ndarray) -> float:
    """+1 for a counter-clockwise polygon (node indices ``poly`` into X), -1 for clockwise."""
    p = X[poly]
    q = np.roll(p, -1, axis=0)
    area = 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])
    return 1.0 if area >= 0 else -1.0


@njit(cache=True)
def _traction_forces(V, a, b, coef, out):
    """Add F_ab = coef/2 e_z x (V_b - V_a) to both nodes of every segment a-b (into ``out``,
    (nodes, 2)): all first nodes, then all second nodes, as ``np.add.at`` twice would."""
    m = a.shape[0]
    for pas in range(2):
        for s in range(m):
            i = a[s]
            j = b[s]
            h = 0.5 * coef[s]
            k = i if pas == 0 else j
            out[k, 0] += h * -(V[j, 1] - V[i, 1])
            out[k, 1] += h * (V[j, 0] - V[i, 0])


@njit(cache=True)
def forces_and_dfdv(sf, mom, where, ta, tb, tcoef, V, f, blocks, lin, has_surf):
    """FORCES of one sub-step without dummy solids, in place: ``f`` (nodes, 2) the force
    fields' nodal forces ``sf`` (2, nodes) plus the traction correction's (segments ``ta`` -
    ``tb``, coefficients ``tcoef``, for the node velocities ``V``); with ``lin``, the force
    fields' dfdv scalars (``Surfaces.linearization_scalars`` of ``mom``) added into the
    merged ``blocks`` (holding the constant part) at ``where``. Every sum is taken in the
    order of ``SPHWorker.step``'s general path (and of ``np.bincount``)."""
    nn = f.shape[0]
    tr = np.zeros((nn, 2))
    _traction_forces(V, ta, tb, tcoef, tr)
    for i in range(nn):
        if has_surf:
            f[i, 0] = sf[0, i] + tr[i, 0]
            f[i, 1] = sf[1, i] + tr[i, 1]
        else:
            f[i, 0] = tr[i, 0]
            f[i, 1] = tr[i, 1]
    if lin and has_surf:
        ns = mom.shape[1]
        acc = np.zeros(blocks.shape[0])
        for part in range(4):  # -[p0 - 2 p1 + p2, p1 - p2, p1 - p2, p2]
            for s in range(ns):
                p0 = mom[0, s]
                p1 = mom[1, s]
                p2 = mom[2, s]
                if part == 0:
                    c = -(p0 - 2.0 * p1 + p2)
                elif part == 3:
                    c = -p2
                else:
                    c = -(p1 - p2)
                acc[where[part * ns + s]] += c
        for k in range(blocks.shape[0]):
            blocks[k, 0, 0] += acc[k]
            blocks[k, 1, 1] += acc[k]



class TractionCorrection:
    """The part of the viscous traction on closed surfaces that the Morris viscous term misses.

    Morris et al.'s (1997) term is the Laplacian ``mu lap v`` = ``div(mu grad v)``; its pair
    forces (and the force fields calibrated to it) pass to a surface the traction of the
    stress ``mu grad v``, while the Newtonian traction is that of ``mu (grad v + grad v^T)``.
    In the bulk the two give the same force (``div (grad v)^T = grad div v = 0``), at a
    surface they differ by ``t = mu (grad v)^T n``. On a no-slip surface moving with velocity
    u(s) (arc length s, unit tangent s^, outward normal n), incompressibility gives
    ``t = mu [(du/ds . n) s^ - (du/ds . s^) n]``, known from the surface motion alone. Over a
    straight segment a-b of a counter-clockwise polygon this integrates to

        F_ab = mu e_z x (u_b - u_a),      half on each node,

    independent of the segment's length. Its sum over a closed surface is zero (no net force,
    for any motion); its torque is -2 mu omega A for a rigid body turning at omega (area A):
    without it the torque on a cylinder turning in fluid at rest, 4 pi mu omega R^2, comes out
    half as large (measured here, and by the Taylor-Couette test). A fixed or translating body
    gets nothing. Open surfaces are not corrected.
    """

    def __init__(self, X, polygons, mu: float):
        X = np.asarray(X, float)
        a, b, sg = [], [], []
        for poly in polygons:
            poly = np.asarray(poly, np.int64)
            a.append(poly)
            b.append(np.roll(poly, -1))
            sg.append(np.full(len(poly), polygon_orientation(X, poly)))
        self.a = np.concatenate(a) if a else np.zeros(0, np.int64)
        self.b = np.concatenate(b) if b else np.zeros(0, np.int64)
        self.coef = mu * (np.concatenate(sg) if sg else np.zeros(0))
        self.n_nodes = len(X)

    def forces(self, V) -> np.ndarray:
        """Nodal forces (nodes, 2), N/m, for node velocities V (nodes, 2), m/s."""
        out = np.zeros((self.n_nodes, 2))
        _traction_forces(np.asarray(V, float), self.a, self.b, self.coef, out)
        return out

    def linearization(self):
        """dfdv blocks (rows, cols, (K, 2, 2)): d f / d V, constant (skew: no dissipation)."""
        J = np.array([[0.0, -1.0], [1.0, 0.0]])
        rows, cols, blocks = [], [], []
        for node in (self.a, self.b):
            for other, sgn in ((self.a, -1.0), (self.b, 1.0)):
                rows.append(node)
                cols.append(other)
                blocks.append(0.5 * sgn * self.coef[:, None, None] * J[None])
        return (np.concatenate(rows).astype(np.int32), np.concatenate(cols).astype(np.int32),
                np.concatenate(blocks))
