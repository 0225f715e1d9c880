"""Wendland C2 kernel: normalisation, gradient, compact support (sph_client.kernels)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sph_client.kernels import SUPPORT, grad_factor, w


@pytest.mark.parametrize("h", [1e-6, 1.3, 2.0])
def test_kernel_integrates_to_one(h):
    val, _ = quad(lambda r: 2.0 * math.pi * r * w(r, h), 0.0, SUPPORT * h)
    assert val == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("r", [0.05, 0.5, 1.0, 1.7, 2.4])
def test_grad_factor_is_derivative_over_r(r):
    h = 1.3
    e = 1e-6
    dwdr = (w(r + e, h) - w(r - e, h)) / (2 * e)
    assert grad_factor(r, h) == pytest.approx(dwdr / r, rel=1e-7)


def test_compact_support_and_value_at_zero():
    h = 0.7
    assert w(2 * h, h) == 0.0 and w(2 * h * 1.0001, h) == 0.0
    assert grad_factor(2 * h, h) == 0.0
    assert w(0.0, h) == pytest.approx(7.0 / (4.0 * math.pi * h * h))
    # finite gradient factor at r = 0: pair loops need not skip the particle itself
    assert np.isfinite(grad_factor(0.0, h)) and grad_factor(0.0, h) < 0
