"""The SPH continuity and momentum equations: the passes over the fluid (gather form).

:func:`fluid_rates` evaluates, in one pass over the neighbours (the candidate runs of
:mod:`sph_client.neighbours`, the traversal every pair loop shares), the density rate and
acceleration of every particle, eq. 5-6 with the viscous term of
:class:`~sph_client.fluid.FluidParams` (the equations and their references are in
:mod:`sph_client.fluid`), and with the transport velocity its shift sums; :func:`shift_sums`
is the shift sums' separate pass (the tests' reference), :func:`density_diffusion` the
density diffusion's.

The candidates of a run are summed by the hand-blocked kernels of :mod:`sph_client.pair_runs`
(inlined into the pass).
"""

from __future__ import annotations

import math

from numba import njit, prange, uint64

from fsi_common.numba_setup import FASTMATH

from .kernels import GRAD_2D
from .neighbours import MAX_ROW_RUNS, n_row_runs, n_rows, row_at, row_run, x_runs
from .pair_runs import (
    _run2_monaghan,
    _run2_monaghan_tv,
    _run2_morris,
    _run2_morris_tv,
    _run_monaghan,
    _run_monaghan_tv,
    _run_morris,
    _run_morris_tv,
)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def fluid_rates(
    x,
    v,
    rho,
    irho,
    pr2,
    m,
    h,
    cv,
    eta2,
    morris,
    gx,
    gy,
    a,
    drho,
    cell_sorted,
    start,
    nx,
    ny,
    px,
    py,
    lx,
    ly,
    kc,
    vt=None,
    gs=None,
):
    """Density rate and acceleration of every particle (gather form, one pass), and with
    ``vt`` and ``gs`` the transport velocity's shift sums in the same pass.

    Parallel over the cells; the particles of a cell share their candidate runs (the
    traversal of :mod:`sph_client.neighbours`) and are taken two at a time (an odd one
    alone). Each particle writes only its own entries.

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
            if gs is not None:
                txa = vt[0, ia]
                tya = vt[1, ia]
                txb = vt[0, ib]
                tyb = vt[1, ib]
            for ir in range(n_rows(kc)):
                ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
                if not ok:
                    continue
                oya = ya - sy
                oyb = yb - sy
                for ip in range(MAX_ROW_RUNS):
                    if ip == n_row_runs(xr):
                        break
                    j0, j1, sx = row_run(ip, row0, xr, start, lx)
                    if gs is None:
                        if morris:
                            q = _run2_morris(
                                j0,
                                j1,
                                xa - sx,
                                oya,
                                vxa,
                                vya,
                                qa,
                                pa,
                                xb - sx,
                                oyb,
                                vxb,
                                vyb,
                                qb,
                                pb,
                                x,
                                v,
                                irho,
                                pr2,
                                m,
                                hinv,
                                fac,
                                cv,
                            )
                        else:
                            q = _run2_monaghan(
                                j0,
                                j1,
                                xa - sx,
                                oya,
                                vxa,
                                vya,
                                qa,
                                pa,
                                xb - sx,
                                oyb,
                                vxb,
                                vyb,
                                qb,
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
                            )
                    else:
                        if morris:
                            qt = _run2_morris_tv(
                                j0,
                                j1,
                                xa - sx,
                                oya,
                                vxa,
                                vya,
                                qa,
                                txa,
                                tya,
                                xb - sx,
                                oyb,
                                vxb,
                                vyb,
                                qb,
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
                            )
                        else:
                            qt = _run2_monaghan_tv(
                                j0,
                                j1,
                                xa - sx,
                                oya,
                                vxa,
                                vya,
                                qa,
                                txa,
                                tya,
                                xb - sx,
                                oyb,
                                vxb,
                                vyb,
                                qb,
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
                            )
                        q = qt[:6]
                        gxa += qt[6]
                        gya += qt[7]
                        gxb += qt[8]
                        gyb += qt[9]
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
            if gs is not None:
                txi = vt[0, i]
                tyi = vt[1, i]
            for ir in range(n_rows(kc)):
                ok, row0, sy = row_at(ir, cy, nx, ny, py, ly, kc)
                if not ok:
                    continue
                oy = yi - sy
                for ip in range(MAX_ROW_RUNS):
                    if ip == n_row_runs(xr):
                        break
                    j0, j1, sx = row_run(ip, row0, xr, start, lx)
                    if gs is None:
                        if morris:
                            q1 = _run_morris(
                                j0,
                                j1,
                                xi - sx,
                                oy,
                                v[0, i],
                                v[1, i],
                                rho[i],
                                irho[i],
                                pr2[i],
                                x,
                                v,
                                rho,
                                irho,
                                pr2,
                                m,
                                hinv,
                                fac,
                                cv,
                                eta2,
                            )
                        else:
                            q1 = _run_monaghan(
                                j0,
                                j1,
                                xi - sx,
                                oy,
                                v[0, i],
                                v[1, i],
                                rho[i],
                                irho[i],
                                pr2[i],
                                x,
                                v,
                                rho,
                                irho,
                                pr2,
                                m,
                                hinv,
                                fac,
                                cv,
                                eta2,
                            )
                    else:
                        if morris:
                            qt1 = _run_morris_tv(
                                j0,
                                j1,
                                xi - sx,
                                oy,
                                v[0, i],
                                v[1, i],
                                irho[i],
                                txi,
                                tyi,
                                x,
                                v,
                                vt,
                                irho,
                                pr2,
                                m,
                                hinv,
                                fac,
                                cv,
                            )
                        else:
                            qt1 = _run_monaghan_tv(
                                j0,
                                j1,
                                xi - sx,
                                oy,
                                v[0, i],
                                v[1, i],
                                rho[i],
                                txi,
                                tyi,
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
                            )
                        q1 = qt1[:3]
                        sgx += qt1[3]
                        sgy += qt1[4]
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


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def density_diffusion(
    x, rho, m, h, dd, hx, hy, rho0, drho, cell_sorted, start, nx, ny, px, py, lx, ly, kc
):
    """Add the density diffusion of Molteni & Colagrossi (2009, Comput. Phys. Commun. 180,
    eq. 7) to ``drho`` (kg/(m^3 s)), with the hydrostatic part taken out as Fourtakas et al.
    (2019, Comput. Fluids 190, eq. 12) do:

        D_i = delta h c0 sum_j psi_ij . grad_i W_ij m_j / rho_j,
        psi_ij = 2 [(rho_j - rho_i) - (rho_j^H - rho_i^H)] r_ji / r_ij^2,

    with the hydrostatic density difference of the pair from the slope of Tait's law at
    rest, d rho / dx = (rho0 / c0^2) g (rho0 / rho)^5 (dp = rho g . dx, d rho / dp =
    rho / (rho0 c0^2 (rho / rho0)^7)), taken at the mean of the pair's two slopes:

        rho_j^H - rho_i^H = (rho0 / c0^2) g . (x_j - x_i) [(rho0 / rho_i)^5 + (rho0 / rho_j)^5] / 2,

    exact to second order in |x_ij| (the trapezoid rule), so that the term vanishes in a
    fluid at rest under gravity up to third-order terms, also beside a free surface or a
    wall, where the plain term would change the density of the particles whose neighbours
    all lie on one side. With ``grad_i W = F r_ij``, ``D_i = dd sum_j m_j F_ij / rho_j
    [(rho_i - rho_j) - s_ij (hx, hy) . r_ij]``, ``dd = 2 delta h c0`` (m^2/s), ``(hx, hy) =
    rho0 g / c0^2`` (kg/m^4), ``s_ij`` the mean slope factor. The term moves density between
    neighbours (antisymmetric once weighted by the volumes V = m / rho). Fluid pairs only
    (gather form over the cell list, each particle writes its own entry)."""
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
            ri = rho[i]
            qi = rho0 / ri
            si = qi * qi * qi * qi * qi
            dr = 0.0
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
                    for jj in range(j0, j1):
                        j = uint64(jj)
                        dx = ox - x[0, j]
                        dy = oy - x[1, j]
                        t = max(1.0 - 0.5 * math.sqrt(dx * dx + dy * dy) * hinv, 0.0)
                        rj = rho[j]
                        qj = rho0 / rj
                        sij = 0.5 * (si + qj * qj * qj * qj * qj)
                        dr += m[j] * fac * t * t * t / rj * ((ri - rj) - sij * (hx * dx + hy * dy))
            drho[i] += dd * dr
