"""The weakly compressible fluid: its constants, equation of state, equations, time-step limits.

Each physics term lives in one place, with its equation:

* :func:`tait_pressure` -- Tait's equation of state (Monaghan 1994, J. Comput. Phys. 110;
  Batchelor 1967),

      p = B ((rho / rho0)^gamma - 1),    B = rho0 c0^2 / gamma,  gamma = 7.
* :func:`~sph_client.rates.fluid_rates` -- the SPH continuity and momentum equations of the
  paper's eq. 5-6 (Schoergenhumer et al. 2013, PARTICLES), in gather form over the cell list,

      D rho_i / Dt = sum_j m_j v_ij . grad_i W_ij
      D v_i / Dt   = - sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2 + Pi_ij) grad_i W_ij + g

  with the viscous term of eq. 6 read with the units and coefficient of Monaghan's
  (2005, Rep. Prog. Phys. 68, eq. 4.18-4.20) and Espanol & Revenga's (2003, Phys. Rev. E 67)
  form, 2 (d + 2) mu / (rho_i rho_j) ~ 8 mu / rho^2 in 2D (see docs/physics.md,
  section 1, "Reading the equations correctly"):

      Pi_ij = - 16 mu / (rho0 (rho_i + rho_j)) * (r_ij . v_ij) / (r_ij^2 + eta^2),

  eta = 0.01 h. The printed ``rho0 (rho_i rho_j)`` has the wrong units; this reading gives
  the viscosity mu, which the shear-wave and Poiseuille tests measure. For comparison the
  laminar form of Morris, Fox & Zhu (1997, J. Comput. Phys. 136, eq. 8) is available,

      D v_i / Dt |visc = sum_j m_j (mu_i + mu_j) / (rho_i rho_j)
                                   * (r_ij . grad_i W_ij) / (r_ij^2 + eta^2) v_ij.

* the transport velocity (Adami, Hu & Adams 2013, J. Comput. Phys. 241, eq. 13 with
  rho ~ rho0): the particles move with ``v~ = v + dt/2 a_b``, ``a_b = -(2 p_t / rho0^2) S_i``,
  ``S_i = sum_j m_j grad_i W_ij``, where ``p_t`` is the transport pressure (``p_transport``).
  What a uniform pressure p_t would add to the momentum equation on a disordered lattice,
  pushing particles towards uniform spacing, here moves only the particles: the momentum
  equation, and so the flow and the forces on bodies, never see p_t. (A background pressure
  in Tait's law acts the same way through the momentum equation, and slows Table 1's channel
  flow by 4-8 %: docs/sph.md.) Given ``vt`` and ``gs``, :func:`~sph_client.rates.fluid_rates`
  computes S in the same pass over the neighbours as the rates;
  :func:`~sph_client.rates.shift_sums` is a separate pass (the form before the fusion, kept
  as the tests' reference).
* :func:`time_step` -- the explicit step limits with their safety factors.

Units: SI throughout (m, s, kg/m^3 for 2D densities of mass per unit depth and area, Pa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .kernels import SUPPORT

GAMMA = 7.0

#: safety factors of the time-step limits (see :func:`time_step`)
CFL_ACOUSTIC = 0.25
CFL_VISCOUS = 0.125
CFL_FORCE = 0.25


@dataclass(frozen=True)
class FluidParams:
    """Material and discretisation constants of the fluid (SI units).

    Attributes
    ----------
    rho0 : reference density, kg/m^3
    mu : dynamic viscosity, Pa s
    c0 : artificial speed of sound, m/s
    h : smoothing length, m (support 2h)
    gravity : body-force acceleration (gx, gy), m/s^2
    viscosity : "morris" (Morris et al. 1997, the default) or "monaghan" (eq. 6 as read in
        docs/physics.md, section 1)
    eta_over_h : eta / h of the viscous term's regularisation (0.01)
    p_transport : transport pressure of the particle shift, Pa (0: none), see
        :func:`sph_client.rates.fluid_rates`
    """

    rho0: float
    mu: float
    c0: float
    h: float
    gravity: tuple[float, float] = (0.0, 0.0)
    viscosity: str = "morris"
    eta_over_h: float = 0.01
    p_transport: float = 0.0

    @property
    def k_shift(self) -> float:
        """a_b = k_shift S_i (:func:`~sph_client.rates.fluid_rates`): -2 p_t / rho0^2,
        m^4/(kg s^2) in 2D."""
        return -2.0 * self.p_transport / self.rho0**2

    @property
    def B(self) -> float:
        """Tait stiffness rho0 c0^2 / gamma, Pa."""
        return self.rho0 * self.c0**2 / GAMMA

    @property
    def support(self) -> float:
        return SUPPORT * self.h

    @property
    def nu(self) -> float:
        return self.mu / self.rho0


# -- equation of state -----------------------------------------------------------------------


@njit(cache=True, inline="always")
def tait_pressure(rho: float, rho0: float, B: float) -> float:
    """Tait's equation of state p = B ((rho / rho0)^7 - 1), in Pa."""
    s = rho / rho0
    s2 = s * s
    return B * (s2 * s2 * s2 * s - 1.0)


@njit(cache=True, parallel=True)
def pressures(rho, rho0, B, p):
    """Fill ``p`` with Tait's pressure of every particle."""
    for i in prange(rho.shape[0]):
        p[i] = tait_pressure(rho[i], rho0, B)


def viscous_coefficient(p: FluidParams) -> float:
    """The constant ``cv`` of :func:`~sph_client.rates.fluid_rates` for the chosen viscous term."""
    if p.viscosity == "monaghan":
        return 16.0 * p.mu / p.rho0
    if p.viscosity == "morris":
        return 2.0 * p.mu
    raise ValueError(f"viscosity {p.viscosity!r}: expected 'monaghan' or 'morris'")


# -- time step ---------------------------------------------------------------------------------


def time_step(
    p: FluidParams, v_max: float = 0.0, a_max: float | None = None, extra: dict | None = None
) -> tuple[float, dict]:
    """Largest stable explicit step (s) and the limits it is the minimum of.

    * acoustic (CFL): dt <= 0.25 h / (c0 + v_max)         (Monaghan 1994; Morris et al. 1997)
    * viscous:        dt <= 0.125 h^2 / nu                 (Morris et al. 1997, eq. 12), with
      nu replaced by 3 nu for the eq. 6 (Monaghan) term, whose continuum limit is
      nu (lap v + 2 grad div v): its longitudinal modes diffuse three times faster
    * force:          dt <= 0.25 sqrt(h / |a|_max)          (Monaghan 1994), |a| defaulting
      to the body force |g|
    * ``extra``: further limits by name (the wall force fields,
      :mod:`sph_client.boundaries.force_fields`).
    """
    limits = {
        "acoustic": CFL_ACOUSTIC * p.h / (p.c0 + v_max),
        "viscous": (
            CFL_VISCOUS * p.h * p.h / (p.nu * (3.0 if p.viscosity == "monaghan" else 1.0))
            if p.mu > 0
            else math.inf
        ),
    }
    amax = float(np.hypot(*p.gravity)) if a_max is None else a_max
    limits["force"] = CFL_FORCE * math.sqrt(p.h / amax) if amax > 0 else math.inf
    if extra:
        limits.update(extra)
    return min(limits.values()), limits
