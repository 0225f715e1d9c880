"""mbs_server.coupling on small algebraic fixed-point problems with known solutions."""

from __future__ import annotations

import numpy as np
import pytest

from mbs_server.coupling import (
    IQNILS,
    Aitken,
    ConstantRelaxation,
    Residual,
    fixed_point,
    make_acceleration,
    qr_filtered,
)


def linear_map(n: int, seed: int = 1, spectral: float = 3.0):
    """H(x) = A x + b with eigenvalues of A up to ``spectral`` in modulus (a plain fixed-point
    iteration diverges, as the added-mass problem does), and its fixed point."""
    rng = np.random.default_rng(seed)
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = -np.linspace(0.2, spectral, n)  # negative: the added mass's sign
    A = Qm @ np.diag(lam) @ Qm.T
    b = rng.standard_normal(n)
    x_star = np.linalg.solve(np.eye(n) - A, b)
    return (lambda x: A @ x + b), x_star, A, b


def test_iqn_ils_solves_a_linear_map_in_n_plus_1_evaluations():
    n = 6
    H, x_star, _, _ = linear_map(n)
    acc = IQNILS(omega0=0.1, reuse=0, filter=1e-12)
    acc.start_step()
    x = np.zeros(n)
    for _ in range(n + 1):
        x = acc.next(x, H(x))
    # after n + 1 evaluations the proposed iterate is the fixed point (to round-off)
    assert np.linalg.norm(x - x_star) < 1e-9 * np.linalg.norm(x_star)
    # and not before: with n evaluations it is not yet (the test can fail)
    acc.start_step()
    x = np.zeros(n)
    for _ in range(n):
        x = acc.next(x, H(x))
    assert np.linalg.norm(x - x_star) > 1e-6 * np.linalg.norm(x_star)


def test_iqn_ils_reuse_makes_the_next_step_converge_at_once():
    """With the columns of a past step kept, a new right-hand side (the next coupling step)
    of the same linear map is solved by the first quasi-Newton update."""
    n = 5
    _, _, A, _ = linear_map(n, seed=3)
    acc = IQNILS(omega0=0.1, reuse=2, filter=1e-10)
    b1 = np.ones(n)
    y, k1, _ = fixed_point(lambda x: A @ x + b1, np.zeros(n), acc, 1e-12, 50)
    assert k1 <= n + 2
    b2 = np.arange(n, dtype=float)
    x2 = np.linalg.solve(np.eye(n) - A, b2)
    y2, k2, res = fixed_point(lambda x: A @ x + b2, y, acc, 1e-10, 50)
    assert k2 <= 2 and res < 1e-10
    assert np.allclose(y2, x2, rtol=1e-8, atol=1e-10)
    # without reuse the same step takes the full count again
    acc0 = IQNILS(omega0=0.1, reuse=0, filter=1e-10)
    fixed_point(lambda x: A @ x + b1, np.zeros(n), acc0, 1e-12, 50)
    _, k2b, _ = fixed_point(lambda x: A @ x + b2, y, acc0, 1e-10, 50)
    assert k2b > n


def test_constant_relaxation_diverges_or_converges_as_theory_says():
    """x = a x + b with a = -3: omega = 1 (plain iteration) diverges; a relaxation
    omega < 2 / (1 - a) = 0.5 converges, at rate |1 - omega (1 - a)|."""
    a, b = -3.0, 1.0
    x_star = b / (1 - a)

    def H(x):
        return a * x + b

    _, k, res = fixed_point(H, np.zeros(1), ConstantRelaxation(1.0), 1e-10, 30)
    assert k == 30 and res > 1
    y, k, res = fixed_point(H, np.zeros(1), ConstantRelaxation(0.2), 1e-10, 100)
    assert res < 1e-10 and abs(y[0] - x_star) < 1e-9
    # rate 1 - 0.2 * 4 = 0.2: about log(1e-10) / log(0.2) = 14 iterations
    assert 10 <= k <= 18


def test_aitken_is_the_exact_secant_on_a_scalar_linear_map():
    """On a scalar linear map Aitken's factor after two iterations is the exact 1 / (1 - a)."""
    a, b = -30.0, 2.0  # a heavy added-mass ratio: the plain iteration diverges fast
    acc = Aitken(omega0=0.01)
    y, k, res = fixed_point(lambda x: a * x + b, np.zeros(1), acc, 1e-12, 20)
    assert res < 1e-12 and abs(y[0] - b / (1 - a)) < 1e-12
    assert k <= 4
    assert acc.omega == pytest.approx(1.0 / (1.0 - a), rel=1e-9)


def test_aitken_converges_on_a_vector_map_where_the_plain_iteration_does_not():
    n = 8
    H, x_star, _, _ = linear_map(n, seed=5, spectral=4.0)
    _, k, res = fixed_point(H, np.zeros(n), ConstantRelaxation(1.0), 1e-8, 200)
    assert res > 1
    y, k_a, res_a = fixed_point(H, np.zeros(n), Aitken(0.1), 1e-8, 200)
    assert res_a < 1e-8 and np.allclose(y, x_star, rtol=1e-6)
    y, k_q, res_q = fixed_point(H, np.zeros(n), IQNILS(0.1, reuse=0, filter=1e-10), 1e-8, 200)
    assert res_q < 1e-8 and k_q <= n + 2 < k_a
    # the default filter (1e-2) may drop a nearly dependent column: a little later
    _, k_f, res_f = fixed_point(H, np.zeros(n), IQNILS(0.1, reuse=0), 1e-8, 200)
    assert res_f < 1e-8 and k_f < k_a


def test_qr_filter_drops_dependent_columns_newest_kept():
    rng = np.random.default_rng(0)
    v1, v2 = rng.standard_normal(10), rng.standard_normal(10)
    V = np.column_stack([v1, v2, v1 + 1e-9 * rng.standard_normal(10), 2 * v2 - v1])
    Q, R, keep = qr_filtered(V, 1e-6)
    assert keep == [0, 1]
    assert np.allclose(Q @ R, V[:, keep])
    assert np.allclose(Q.T @ Q, np.eye(2), atol=1e-13)
    _, _, keep_all = qr_filtered(V, 0.0)
    assert len(keep_all) >= 3


def test_iqn_ils_survives_a_repeated_residual():
    """Two equal iterates give a zero difference column: filtered, no singular solve."""
    acc = IQNILS(omega0=0.5, reuse=4, filter=1e-2)
    acc.start_step()
    x = np.zeros(3)
    y = np.array([1.0, 2.0, 3.0])
    x1 = acc.next(x, y)
    x2 = acc.next(x, y)  # the same evaluation again
    assert np.all(np.isfinite(x2)) and np.allclose(x1, x2)
    assert acc.filtered == 1


def test_residual_measures_forces_and_displacements():
    r = Residual(1e-3, f_floor=1e-12, u_floor=1e-15)
    r.start_step()
    f = np.ones((4, 2))
    u = np.full((4, 2), 1e-6)
    # first iteration: forces agree, but no displacement change known yet
    assert not r.update(f, f, u)
    assert r.force == 0.0 and r.displacement == np.inf
    assert r.update(f, f * (1 + 1e-4), u * (1 + 1e-4))
    assert r.force == pytest.approx(1e-4 / (1 + 1e-4))
    assert r.displacement == pytest.approx(1e-4 / (1 + 1e-4))
    assert not r.update(f, 1.1 * f, u)  # force residual 0.09
    # zero forces and displacements: floors keep the measure finite
    r.start_step()
    z = np.zeros((4, 2))
    r.update(z, z, z)
    assert r.update(z, z, z)


def test_make_acceleration_names_the_key():
    base = {"relaxation": 0.5, "reuse": 3, "filter": 1e-2}
    assert isinstance(make_acceleration(dict(base, acceleration="aitken")), Aitken)
    assert isinstance(make_acceleration(dict(base, acceleration="iqn-ils")), IQNILS)
    with pytest.raises(ValueError, match="solver.implicit.acceleration"):
        make_acceleration(dict(base, acceleration="broyden"))
