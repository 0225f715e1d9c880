"""The lean path of small systems: compiled rigid-body fluid terms (mbs_server.rigid_fluid)
against the generic dense node-Jacobian path and finite differences, and the dense Newton
step (DenseNewtonMatrix, _step_dense) against the fixed-pattern sparse one."""

from __future__ import annotations

import numpy as np
import pytest

from mbs_server import system as model
from mbs_server.bodies import Marker, RigidBody2D
from mbs_server.constraints import PointConstraint
from mbs_server.dense_matrix import DenseNewtonMatrix
from mbs_server.integrator import ConvergenceError, GeneralizedAlpha, State
from mbs_server.loads import SpringDamper
from mbs_server.surfaces import FluidLoad, Surface, SurfaceCoupling, circle_points
from mbs_server.system import System


def two_cells(rng) -> System:
    s = System(gravity=(0.0, -9.81))
    a = s.add(RigidBody2D("a", 2.0, 0.3, q0=rng.normal(size=3)))
    b = s.add(RigidBody2D("b", 1.0, 0.1, q0=rng.normal(size=3)))
    s.add(Surface("sa", a, circle_points(0.3, 7)))
    s.add(Surface("sb", b, circle_points(0.2, 5), closed=False))
    s.add(SpringDamper(Marker(a, (0.1, 0.0)), Marker(b, (0.0, 0.1)), 30.0, 0.2))
    s.add(PointConstraint(Marker(a, (0.0, 0.3)), Marker(None, a.point(a.q0, (0.0, 0.3)))))
    s.assemble()
    return s


def random_load(s: System, rng, q, v) -> FluidLoad:
    n = s.n_nodes
    k = 40  # blocks across both bodies, with repeated (row, col) pairs
    rows, cols = rng.integers(0, n, k), rng.integers(0, n, k)
    return FluidLoad(
        rng.normal(size=(n, 2)),
        v_ref=s.surface_velocities(q, v) + 0.1 * rng.normal(size=(n, 2)),
        blocks=(rows, cols, rng.normal(size=(k, 2, 2))),
    )


def generic(s: System, q, v):
    """The generic dense path of SurfaceCoupling (node Jacobians, dense 2N x 2N D_f)."""
    s._fcache = None
    s.fluid.dense = None
    Q = SurfaceCoupling.fluid_generalized(s, q, v)
    K, D = SurfaceCoupling.fluid_tangents(s, q, v)
    return Q, K, D


def test_rigid_fluid_is_used_and_equals_the_generic_path():
    rng = np.random.default_rng(3)
    s = two_cells(rng)
    assert s._rigid_fluid is not None
    for _ in range(3):
        q, v = s.q0() + 0.3 * rng.normal(size=s.n_q), rng.normal(size=s.n_q)
        s.fluid = random_load(s, rng, q, v)
        assert s._fast_fluid() is not None
        Q, K, D = s.fluid_generalized(q, v), *s.fluid_tangents(q, v)
        Qg, Kg, Dg = generic(s, q, v)
        for x, y in ((Q, Qg), (K, Kg), (D, Dg)):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * np.max(np.abs(y)))
        s.fluid = FluidLoad(rng.normal(size=(s.n_nodes, 2)))  # forces only
        Q, K, D = s.fluid_generalized(q, v), *s.fluid_tangents(q, v)
        Qg, Kg, Dg = generic(s, q, v)
        np.testing.assert_allclose(Q, Qg, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(K, Kg, rtol=1e-12, atol=1e-14)
        assert not D.any() and not Dg.any()


def test_rigid_fluid_tangents_are_the_derivatives_of_the_forces():
    """K = -dQ/dq and D = -dQ/dv by central differences (independent of the generic path)."""
    rng = np.random.default_rng(5)
    s = two_cells(rng)
    q, v = s.q0() + 0.2 * rng.normal(size=s.n_q), rng.normal(size=s.n_q)
    s.fluid = random_load(s, rng, q, v)
    K, D = s.fluid_tangents(q, v)
    eps = 1e-6
    for j in range(s.n_q):
        e = np.zeros(s.n_q)
        e[j] = eps
        dq = (s.fluid_generalized(q + e, v) - s.fluid_generalized(q - e, v)) / (2 * eps)
        dv = (s.fluid_generalized(q, v + e) - s.fluid_generalized(q, v - e)) / (2 * eps)
        np.testing.assert_allclose(-dq, K[:, j], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(-dv, D[:, j], rtol=1e-6, atol=1e-7)


def run_cells(rng_seed: int, steps: int):
    rng = np.random.default_rng(rng_seed)
    s = two_cells(rng)
    it = GeneralizedAlpha(s, rho_inf=0.8)
    q, v = s.q0(), s.v0()
    s.fluid = random_load(s, rng, q, 0 * v)
    it.initialize()
    for _ in range(steps):
        s.fluid = FluidLoad(
            s.fluid.f0, v_ref=s.fluid.v_ref, blocks=tuple(np.copy(x) for x in s.fluid.blocks)
        )
        st = it.step(1e-3)
    return s, st, it.newton_iterations


def test_dense_step_equals_the_fixed_pattern_step(monkeypatch):
    """The same coupled two-cell run on the dense path (compiled fluid terms, dense matrix)
    and, with DENSE_LIMIT = 0, on the sparse fixed-pattern path: the same states."""
    s, st, iters = run_cells(11, 100)
    assert isinstance(s.newton_matrix(), DenseNewtonMatrix)
    monkeypatch.setattr(model, "DENSE_LIMIT", 0)
    s2, st2, iters2 = run_cells(11, 100)
    assert not s2.dense
    assert iters == iters2
    np.testing.assert_allclose(st.q, st2.q, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st.v, st2.v, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(st.lam, st2.lam, rtol=1e-8, atol=1e-10)


def test_dense_step_reports_a_singular_matrix():
    s = System()
    s.add(RigidBody2D("r", 1.0, 1.0, q0=(0.0, 0.0, 0.0)))
    s.add(PointConstraint(Marker(s.bodies[0], (0.0, 0.0)), Marker(None, (0.0, 0.0))))
    s.add(PointConstraint(Marker(s.bodies[0], (0.0, 0.0)), Marker(None, (0.0, 0.0)), "twice"))
    s.assemble()
    it = GeneralizedAlpha(s)
    z = np.zeros(3)  # no initialize(): its solve is singular too
    it.state = State(0.0, z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(4))
    with pytest.raises(ConvergenceError, match="singular"):
        it.step(1e-3)
