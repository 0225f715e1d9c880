"""The SPH continuity and momentum equations: the pair sums of the fluid (gather form).

:func:`fluid_rates` evaluates, in one pass over the neighbours (the traversal of
:mod:`sph_client.neighbours`), the density rate and acceleration of every particle, eq. 5-6
with the viscous term of :class:`~sph_client.fluid.FluidParams` (the equations and their
references are in :mod:`sph_client.fluid`), and with the transport velocity its shift sums;
:func:`shift_sums` is the shift sums' separate pass (the tests' reference).

Each pair term is written once per viscous form (``_pair_morris``, ``_pair_monaghan``); the
candidates of a run are summed by small inlined kernels (``_run_*``) for one particle or for
two particles of a cell at once (they share the candidates' loads), each with or without the
transport velocity's shift sums (numba compiles the form asked for).
"""

from __future__ import annotations

import math

from numba import njit, prange, uint64

from fsi_common.numba_setup import FASTMATH

from .kernels import GRAD_2D
from .neighbours import n_runs, run, x_runs

# -- the pair terms, once per viscous form --------------------------------------------------------
#
# r = (dx, dy) = r_ij, dv = v_ij, dt the velocity difference of the continuity sum (v_ij, or
# that of the transport velocity), pj the pressure term of the pair (p_i/rho_i^2 + p_j/rho_j^2,
# or p_j/rho_j^2 alone where the caller adds p_i/rho_i^2 S_i); grad_i W_ij = F r_ij. Each
# returns the pair's (acceleration x, y; density rate; m_j F), the last for S_i = sum_j m_j F r.


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _pair_morris(dx, dy, dvx, dvy, dtx, dty, mj, pj, ij, ci, hinv, fac):
    """One pair with the Morris et al. (1997) viscous term; ``ci`` = cv / rho_i, ``ij`` =
    1 / rho_j.

    With grad W = F r_ij, the term's r_ij . grad W / (r^2 + eta^2) is F r^2 / (r^2 + eta^2):
    F is finite at r = 0, so the regularisation is not needed and is dropped (it changes the
    term by eta^2 / r^2 < 1e-4 (h / r)^2, i.e. < 4e-4 for r > h / 2), which saves a
    division per pair.
    """
    t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
    mf = mj * fac * t * t * t
    c = mf * pj
    kv = ci * mf * ij
    return kv * dvx - c * dx, kv * dvy - c * dy, mf * (dtx * dx + dty * dy), mf


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _pair_monaghan(dx, dy, dvx, dvy, dtx, dty, mj, pj, rr, cv, eta2, hinv, fac):
    """One pair with eq. 6's viscous term inside the pressure bracket; ``rr`` = rho_i +
    rho_j."""
    r2 = dx * dx + dy * dy
    t = max(1.0 - 0.5 * math.sqrt(r2) * hinv, 0.0)
    mf = mj * fac * t * t * t
    vr = dvx * dx + dvy * dy
    c = mf * (pj - cv * vr / (rr * (r2 + eta2)))
    return -c * dx, -c * dy, mf * (dtx * dx + dty * dy), mf


# -- the candidate runs: one particle, or two particles of a cell at once ---------------------
#
# With the transport velocity (``vt`` not None) the runs also return S = sum_j m_j grad_i W_ij,
# their continuity sum is that of vt = v~, and their pressure sums leave out the particle's own
# p_i / rho_i^2, which the caller adds as a multiple of S (sum_j m_j (p_i/rho_i^2 +
# p_j/rho_j^2) grad W = p_i/rho_i^2 S + ...). With ``vt`` None numba compiles them without any
# of it (S comes back as zeros).


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_morris(j0, j1, ox, oy, vxi, vyi, irhoi, pi, txi, tyi, x, v, vt, irho, pr2, m, hinv,
                fac, cv):
    """Pair sums of particle i (seen at (ox, oy), velocity (vxi, vyi), 1 / rho_i, p_i /
    rho_i^2, transport velocity (txi, tyi)) over candidates j0..j1-1, Morris viscous term.
    Returns (ax, ay, drho, S_x, S_y)."""
    ax = 0.0
    ay = 0.0
    dr = 0.0
    gx = 0.0
    gy = 0.0
    ci = cv * irhoi
    for jj in range(j0, j1):
        j = uint64(jj)  # unsigned: no negative-index wrap-around, so the loads vectorise
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        dvx = vxi - v[0, j]
        dvy = vyi - v[1, j]
        if vt is None:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, dvx, dvy, m[j], pi + pr2[j],
                                         irho[j], ci, hinv, fac)
        else:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, txi - vt[0, j], tyi - vt[1, j],
                                         m[j], pr2[j], irho[j], ci, hinv, fac)
        ax += fx
        ay += fy
        dr += d
        if vt is not None:
            gx += mf * dx
            gy += mf * dy
    return ax, ay, dr, gx, gy


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run_monaghan(j0, j1, ox, oy, vxi, vyi, rhoi, pi, txi, tyi, x, v, vt, rho, pr2, m, hinv,
                  fac, cv, eta2):
    """:func:`_run_morris` with eq. 6's viscous term (``rhoi`` = rho_i)."""
    ax = 0.0
    ay = 0.0
    dr = 0.0
    gx = 0.0
    gy = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)
        dx = ox - x[0, j]
        dy = oy - x[1, j]
        dvx = vxi - v[0, j]
        dvy = vyi - v[1, j]
        if vt is None:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, dvx, dvy, m[j], pi + pr2[j],
                                           rhoi + rho[j], cv, eta2, hinv, fac)
        else:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, txi - vt[0, j], tyi - vt[1, j],
                                           m[j], pr2[j], rhoi + rho[j], cv, eta2, hinv, fac)
        ax += fx
        ay += fy
        dr += d
        if vt is not None:
            gx += mf * dx
            gy += mf * dy
    return ax, ay, dr, gx, gy


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_morris(j0, j1, oxa, oya, vxa, vya, ia_, pa, txa, tya, oxb, oyb, vxb, vyb, ib_, pb,
                 txb, tyb, x, v, vt, irho, pr2, m, hinv, fac, cv):
    """:func:`_run_morris` for two particles a, b at once (they share the candidates: half
    the loads and loop overhead per pair). Returns (ax, ay, drho of a, the same of b, S_x,
    S_y of a, of b)."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    gxa = 0.0
    gya = 0.0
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
        if vt is not None:
            txj = vt[0, j]
            tyj = vt[1, j]
        mj = m[j]
        pj = pr2[j]
        ij = irho[j]
        dx = oxa - xj
        dy = oya - yj
        dvx = vxa - vxj
        dvy = vya - vyj
        if vt is None:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, dvx, dvy, mj, pa + pj, ij, ca, hinv,
                                         fac)
        else:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, txa - txj, tya - tyj, mj, pj, ij, ca,
                                         hinv, fac)
        axa += fx
        aya += fy
        dra += d
        if vt is not None:
            gxa += mf * dx
            gya += mf * dy
        dx = oxb - xj
        dy = oyb - yj
        dvx = vxb - vxj
        dvy = vyb - vyj
        if vt is None:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, dvx, dvy, mj, pb + pj, ij, cb, hinv,
                                         fac)
        else:
            fx, fy, d, mf = _pair_morris(dx, dy, dvx, dvy, txb - txj, tyb - tyj, mj, pj, ij, cb,
                                         hinv, fac)
        axb += fx
        ayb += fy
        drb += d
        if vt is not None:
            gxb += mf * dx
            gyb += mf * dy
    return axa, aya, dra, axb, ayb, drb, gxa, gya, gxb, gyb


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _run2_monaghan(j0, j1, oxa, oya, vxa, vya, ra, pa, txa, tya, oxb, oyb, vxb, vyb, rb, pb,
                   txb, tyb, x, v, vt, rho, pr2, m, hinv, fac, cv, eta2):
    """:func:`_run2_morris` with eq. 6's viscous term (``ra``, ``rb`` = rho_a, rho_b)."""
    axa = 0.0
    aya = 0.0
    dra = 0.0
    axb = 0.0
    ayb = 0.0
    drb = 0.0
    gxa = 0.0
    gya = 0.0
    gxb = 0.0
    gyb = 0.0
    for jj in range(j0, j1):
        j = uint64(jj)
        xj = x[0, j]
        yj = x[1, j]
        vxj = v[0, j]
        vyj = v[1, j]
        if vt is not None:
            txj = vt[0, j]
            tyj = vt[1, j]
        mj = m[j]
        pj = pr2[j]
        rj = rho[j]
        dx = oxa - xj
        dy = oya - yj
        dvx = vxa - vxj
        dvy = vya - vyj
        if vt is None:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, dvx, dvy, mj, pa + pj, ra + rj, cv,
                                           eta2, hinv, fac)
        else:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, txa - txj, tya - tyj, mj, pj,
                                           ra + rj, cv, eta2, hinv, fac)
        axa += fx
        aya += fy
        dra += d
        if vt is not None:
            gxa += mf * dx
            gya += mf * dy
        dx = oxb - xj
        dy = oyb - yj
        dvx = vxb - vxj
        dvy = vyb - vyj
        if vt is None:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, dvx, dvy, mj, pb + pj, rb + rj, cv,
                                           eta2, hinv, fac)
        else:
            fx, fy, d, mf = _pair_monaghan(dx, dy, dvx, dvy, txb - txj, tyb - tyj, mj, pj,
                                           rb + rj, cv, eta2, hinv, fac)
        axb += fx
        ayb += fy
        drb += d
        if vt is not None:
            gxb += mf * dx
            gyb += mf * dy
    return axa, aya, dra, axb, ayb, drb, gxa, gya, gxb, gyb


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def fluid_rates(x, v, rho, irho, pr2, m, h, cv, eta2, morris, gx, gy, a, drho,
                cell_sorted, start, nx, ny, px, py, lx, ly, kc, vt=None, gs=None):
    """Density rate and acceleration of every particle (gather form, one pass), and with
    ``vt`` and ``gs`` the transport velocity's shift sums in the same pass.

    Parallel over the cells; the particles of a cell share their candidate runs and are
    taken two at a time (an odd one alone). Each particle writes only its own entries.

    Parameters
    ----------
    x, v : (2, N) float64
        Positions (m) and velocities (m/s), in cell order.
    rho, irho, pr2 : (N,) float64
        Densities (kg/m^3), their inverses and p / rho^2 (Pa m^6 / kg^2).
    m : (N,) float64
        Masses (kg per unit depth).
    h : float
        Smoothing length (m).
    cv : float
        Viscous coefficient: 16 mu / rho0 (Monaghan) or 2 mu (Morris), SI.
    eta2 : float
        eta^2 (m^2).
    morris : bool
        Use the Morris et al. (1997) viscous term instead of eq. 6.
    gx, gy : float
        Body-force acceleration (m/s^2).
    a, drho : outputs
        Acceleration (2, N) in m/s^2 and density rate (N,) in kg/(m^3 s).
    cell_sorted, start, nx, ny, px, py, lx, ly, kc
        The cell list (:meth:`CellList.args`).
    vt, gs : (2, N) float64 or None
        The transport velocity (``p_transport``; both or neither). ``vt`` = v + dvs, the
        velocity the particles carry their mass with, dvs = v~ - v the shift of the last
        drift (m/s): the continuity sum takes ``vt`` for ``v``, i.e. it adds
        ``sum_j m_j (dvs_i - dvs_j) . grad_i W_ij`` (what :func:`shift_sums` adds in a pass
        of its own). ``gs`` is an output, ``S_i = sum_j m_j grad_i W_ij`` over the fluid
        neighbours (kg/m^4); the pressure sum then comes as ``p_i / rho_i^2 S_i + sum_j m_j
        p_j / rho_j^2 grad_i W_ij`` (equal to round-off, and one operation per pair fewer).
        With None (the default) numba compiles a specialisation without any of it: the
        plain scheme pays nothing.
    """
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
    for c in prange(nx * ny):
        s0 = start[c]
        s1 = start[c + 1]
        if s1 == s0:
            continue
        cx = c % nx
        cy = c // nx
        xr = x_runs(cx, nx, px, kc)
        for ia in range(s0, s1 - 1, 2):
            ib = ia + 1
            xa = x[0, ia]
            ya = x[1, ia]
            xb = x[0, ib]
            yb = x[1, ib]
            vxa = v[0, ia]
            vya = v[1, ia]
            vxb = v[0, ib]
            vyb = v[1, ib]
            pa = pr2[ia]
            pb = pr2[ib]
            qa = irho[ia] if morris else rho[ia]
            qb = irho[ib] if morris else rho[ib]
            axa = 0.0
            aya = 0.0
            dra = 0.0
            axb = 0.0
            ayb = 0.0
            drb = 0.0
            gxa = 0.0
            gya = 0.0
            gxb = 0.0
            gyb = 0.0
            txa = tya = txb = tyb = 0.0
            if gs is not None:
                txa = vt[0, ia]
                tya = vt[1, ia]
                txb = vt[0, ib]
                tyb = vt[1, ib]
            for k in range(n_runs(kc)):
                j0, j1, sx, sy = run(k, cy, xr, start, nx, ny, py, lx, ly, kc)
                if j1 <= j0:
                    continue
                oya = ya - sy
                oyb = yb - sy
                if morris:
                    q = _run2_morris(j0, j1, xa - sx, oya, vxa, vya, qa, pa, txa, tya, xb - sx,
                                     oyb, vxb, vyb, qb, pb, txb, tyb, x, v, vt, irho, pr2, m,
                                     hinv, fac, cv)
                else:
                    q = _run2_monaghan(j0, j1, xa - sx, oya, vxa, vya, qa, pa, txa, tya,
                                       xb - sx, oyb, vxb, vyb, qb, pb, txb, tyb, x, v, vt, rho,
                                       pr2, m, hinv, fac, cv, eta2)
                if gs is not None:
                    gxa += q[6]
                    gya += q[7]
                    gxb += q[8]
                    gyb += q[9]
                axa += q[0]
                aya += q[1]
                dra += q[2]
                axb += q[3]
                ayb += q[4]
                drb += q[5]
            if gs is not None:  # the pressure sums' p_i / rho_i^2 S_i
                axa -= pa * gxa
                aya -= pa * gya
                axb -= pb * gxb
                ayb -= pb * gyb
            a[0, ia] = axa + gx
            a[1, ia] = aya + gy
            drho[ia] = dra
            a[0, ib] = axb + gx
            a[1, ib] = ayb + gy
            drho[ib] = drb
            if gs is not None:
                gs[0, ia] = gxa
                gs[1, ia] = gya
                gs[0, ib] = gxb
                gs[1, ib] = gyb
        if (s1 - s0) % 2 == 1:
            i = s1 - 1
            xi = x[0, i]
            yi = x[1, i]
            ax = 0.0
            ay = 0.0
            dr = 0.0
            sgx = 0.0
            sgy = 0.0
            txi = tyi = 0.0
            if gs is not None:
                txi = vt[0, i]
                tyi = vt[1, i]
            for k in range(n_runs(kc)):
                j0, j1, sx, sy = run(k, cy, xr, start, nx, ny, py, lx, ly, kc)
                if j1 <= j0:
                    continue
                oy = yi - sy
                if morris:
                    q1 = _run_morris(j0, j1, xi - sx, oy, v[0, i], v[1, i], irho[i], pr2[i], txi,
                                     tyi, x, v, vt, irho, pr2, m, hinv, fac, cv)
                else:
                    q1 = _run_monaghan(j0, j1, xi - sx, oy, v[0, i], v[1, i], rho[i], pr2[i],
                                       txi, tyi, x, v, vt, rho, pr2, m, hinv, fac, cv, eta2)
                if gs is not None:
                    sgx += q1[3]
                    sgy += q1[4]
                ax += q1[0]
                ay += q1[1]
                dr += q1[2]
            if gs is not None:
                ax -= pr2[i] * sgx
                ay -= pr2[i] * sgy
            a[0, i] = ax + gx
            a[1, i] = ay + gy
            drho[i] = dr
            if gs is not None:
                gs[0, i] = sgx
                gs[1, i] = sgy


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def shift_sums(x, m, h, dvs, gs, drho, cell_sorted, start, nx, ny, px, py, lx, ly, kc):
    """``gs[:, i] = sum_j m_j grad_i W_ij`` over the fluid neighbours (kg/m^3 / m; gather
    form, each particle writes its own entry), and the continuity equation's share of the
    shift: ``drho[i] += sum_j m_j (dvs_i - dvs_j) . grad_i W_ij``, with ``dvs`` (2, N) the shift
    velocity v~ - v the particles move with (m/s). The particles carry their mass with
    v~, so their density follows v~ (that of the summation density, which the transport
    velocity keeps even). The dummy particles add their shares (:mod:`sph_client.boundaries.dummy`).
    With ``grad_i W = F r_ij`` the particle itself adds nothing.

    The solver no longer calls it: :func:`fluid_rates` with ``vt`` and ``gs`` computes the
    same sums in the rates pass (equal to round-off; ``tests/test_sph_fluid.py``). Kept as
    the reference of the fused sums and for the benchmark of the separate pass."""
    hinv = 1.0 / h
    h2 = h * h
    fac = GRAD_2D / (h2 * h2)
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
            ui = dvs[0, i]
            wi = dvs[1, i]
            gx = 0.0
            gy = 0.0
            dr = 0.0
            for k in range(n_runs(kc)):
                j0, j1, sx, sy = run(k, cy, xr, start, nx, ny, py, lx, ly, kc)
                ox = xi - sx
                oy = yi - sy
                for jj in range(j0, j1):
                    j = uint64(jj)
                    dx = ox - x[0, j]
                    dy = oy - x[1, j]
                    t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
                    mf = m[j] * fac * t * t * t
                    gx += mf * dx
                    gy += mf * dy
                    dr += mf * ((ui - dvs[0, j]) * dx + (wi - dvs[1, j]) * dy)
            gs[0, i] = gx
            gs[1, i] = gy
            drho[i] += dr
