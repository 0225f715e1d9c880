"""The smoothing kernel: Wendland C2 in two dimensions.

    W(r, h) = sigma / h^2 * (1 - q/2)^4 * (1 + 2 q),   q = r / h,  0 <= q <= 2,
    W = 0 for q > 2,                                   sigma = 7 / (4 pi)

(Wendland 1995, "Piecewise polynomial, positive definite and compactly supported radial
functions of minimal degree", Adv. Comput. Math. 4; normalisation and the support 2h as in
Dehnen & Aly 2012, MNRAS 425, table 1). Its gradient with respect to r_i, for r_ij = r_i - r_j,
is a scalar times r_ij,

    grad_i W(r_ij) = F(r) r_ij,   F(r) = (1/r) dW/dr = -35 / (4 pi h^4) * (1 - q/2)^3,

which is finite at r = 0, so that no pair loop needs to divide by r or to skip the particle
itself (r_ij = 0 and v_ij = 0 make its terms vanish). Units: W in 1/m^2, F in 1/m^4.
"""

from __future__ import annotations

import math

from numba import njit

SUPPORT = 2.0  # support radius in units of h
SIGMA_2D = 7.0 / (4.0 * math.pi)
GRAD_2D = -35.0 / (4.0 * math.pi)


@njit(cache=True, inline="always")
def w(r: float, h: float) -> float:
    """Kernel value W(r, h) in 1/m^2 (r, h in m)."""
    q = r / h
    t = 1.0 - 0.5 * q
    if t <= 0.0:
        return 0.0
    t2 = t * t
    return SIGMA_2D / (h * h) * t2 * t2 * (1.0 + 2.0 * q)


@njit(cache=True, inline="always")
def grad_factor(r: float, h: float) -> float:
    """F(r) = (1/r) dW/dr in 1/m^4, so that grad_i W = F r_ij; 0 beyond the support."""
    t = 1.0 - 0.5 * r / h
    if t <= 0.0:
        return 0.0
    h2 = h * h
    return GRAD_2D / (h2 * h2) * t * t * t
