"""The Newton iteration matrix assembled into a fixed pattern (mbs_server.assembly.NewtonMatrix)
equals the triplet assembly of the same blocks (System.force_tangents, constraint_hessian,
constraint_jacobian put together with scipy.sparse.bmat), on random systems of rigid bodies,
ANCF beams and plane-stress bodies, with a force element whose pattern changes every call;
and its solvers (dense, banded, SuperLU) solve it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from mbs_server import assembly
from mbs_server import system as model
from mbs_server.ancf import ANCFBeam2D
from mbs_server.bodies import Marker, RigidBody2D
from mbs_server.constraints import PointConstraint
from mbs_server.loads import ForceElement, SpringDamper
from mbs_server.mesh import rectangle
from mbs_server.plane_stress import PlaneStress2D
from mbs_server.surfaces import FluidLoad, Surface
from mbs_server.system import System


class RandomCoupling(ForceElement):
    """Random tangents between random coordinates of two bodies, a new pattern at every call
    (as contact between fibres), as dense or as scipy sparse blocks."""

    def __init__(self, a, b, seed: int, sparse: bool):
        self.a, self.b, self.sparse, self.name = a, b, sparse, "random coupling"
        self.rng = np.random.default_rng(seed)

    def bodies(self):
        return [self.a, self.b]

    def forces(self, qs, vs, t):
        return [np.zeros(len(q)) for q in qs]

    def tangents(self, qs, vs, t):
        out = []
        for i, j in ((0, 1), (1, 0), (1, 1)):
            ni, nj = len(qs[i]), len(qs[j])
            k = int(self.rng.integers(1, 6))
            r, c = self.rng.integers(0, ni, k), self.rng.integers(0, nj, k)
            K = sp.coo_matrix((self.rng.normal(size=k), (r, c)), shape=(ni, nj))
            D = sp.coo_matrix((self.rng.normal(size=k), (r, c)), shape=(ni, nj))
            out.append((i, j, K, D) if self.sparse else (i, j, K.toarray(), D.toarray()))
        return out


def random_system(seed: int, sparse_blocks: bool) -> System:
    rng = np.random.default_rng(seed)
    s = System(gravity=(0.0, -9.81))
    r1 = s.add(RigidBody2D("r1", 2.0, 0.1, q0=rng.normal(size=3)))
    r2 = s.add(RigidBody2D("r2", 1.0, 0.05, q0=rng.normal(size=3)))
    b1 = s.add(ANCFBeam2D("b1", (0.0, 0.0), (1.0, 0.2), 6, 1e6, 1e-3, 1e-7, 500.0))
    b2 = s.add(ANCFBeam2D("b2", (0.0, 1.0), (1.0, 1.0), 4, 2e6, 1e-3, 1e-7, 800.0))
    p = s.add(
        PlaneStress2D("p", rectangle((2.0, 0.0), (1.0, 0.5), 2, 1), 1e5, 0.3, 1e3, damping=1e-3)
    )
    s.add(b1.clamp("start"))
    s.add(p.fix_nodes([0, 1]))
    # non-constant Jacobians: a pin between the beam's end and a rigid body, one on a face
    s.add(PointConstraint(Marker(b2, (1.0, 0.0)), Marker(r2, (0.1, 0.0))))
    s.add(PointConstraint(Marker(b1, (0.5, 0.0)), Marker(None, (0.5, 0.1))))
    s.add(SpringDamper(Marker(r1, (0.1, 0.0)), Marker(b1, (1.0, 0.0)), 50.0, 0.3))
    s.add(RandomCoupling(b1, b2, seed, sparse_blocks))
    s.add(RandomCoupling(p, r1, seed + 1, sparse_blocks))
    s.add(Surface("faces", b2, b2.outline_points(0.02, 2)))
    s.assemble()
    return s


def reference(s: System, q, v, t, lam, cM, cK, cD, cKe, cDe, cKc, sc, fe_state):
    """The old assembly: force_tangents (internal and external split by the bodies'
    internal_tangents), constraint_hessian, constraint_jacobian and sp.bmat."""
    for fe, st in zip(s.force_elements, fe_state, strict=True):
        if isinstance(fe, RandomCoupling):
            fe.rng.bit_generator.state = st
    K, D = s.force_tangents(q, v, t)
    K, D = sp.csr_matrix(K), sp.csr_matrix(D)
    rows, cols, vk, vd = [], [], [], []
    rk, ck = [], []
    for b in s.bodies:
        tg = b.internal_tangents(q[s._sl(b)], v[s._sl(b)])
        if tg is not None:
            assembly.add_block(rows, cols, vk, b.offset, b.offset, tg[0])
            assembly.add_block(rk, ck, vd, b.offset, b.offset, tg[1])
    Ki = assembly.coo(rows, cols, vk, K.shape)
    Di = assembly.coo(rk, ck, vd, K.shape)
    Kc = sp.csr_matrix(s.constraint_hessian(q, t, lam))
    Cq = sp.csr_matrix(s.constraint_jacobian(q, t))
    S = cM * sp.csr_matrix(s.M) + cK * Ki + cD * Di + cKe * (K - Ki) + cDe * (D - Di) + cKc * Kc
    return sp.bmat([[S, sc * Cq.T], [sc * Cq, None]]).toarray()


DYNAMIC = (1.0, 0.3, 0.02, 0.3, 0.02, 0.3, 5.0)
STATIC = (0.0, 1.0, 0.0, 0.4, 0.0, 1.0, 1.0)


@pytest.mark.parametrize("dense", [False, True])
@pytest.mark.parametrize("sparse_blocks", [False, True])
def test_fixed_pattern_equals_triplet_assembly(dense, sparse_blocks, monkeypatch):
    s = random_system(3, sparse_blocks)
    s.dense = dense
    if dense:
        s.M = s.M.toarray()
    rng = np.random.default_rng(7)
    nm = s.newton_matrix()
    grew = 0
    for k in range(6):
        q = s.q0() + 1e-2 * rng.normal(size=s.n_q)
        v = rng.normal(size=s.n_q)
        lam = rng.normal(size=s.n_c)
        nn = s.n_nodes
        s.fluid = FluidLoad(
            rng.normal(size=(nn, 2)),
            -0.1 * sp.identity(2 * nn, format="csr"),
            s.surface_velocities(q, v),
        )
        if dense:  # the dense path takes the linearisation as blocks
            s.fluid = FluidLoad(
                s.fluid.f0,
                v_ref=s.fluid.v_ref,
                blocks=(np.arange(nn), np.arange(nn), np.tile(-0.1 * np.eye(2), (nn, 1, 1))),
            )
        s._fcache = None
        # (c_M, c_K, c_D, c_Ke, c_De, c_Kc, s): a dynamic step, a static one
        coefs = DYNAMIC if k % 2 else STATIC
        state = [
            fe.rng.bit_generator.state if isinstance(fe, RandomCoupling) else None
            for fe in s.force_elements
        ]
        nnz0 = None if dense else nm.pattern.nnz
        nm.assemble(q, v, 0.1, lam, s.constraint_jacobian(q, 0.1), *coefs)
        grew += not dense and nm.pattern.nnz != nnz0
        A = nm.matrix()
        A = A if dense else A.toarray()
        ref = reference(s, q, v, 0.1, lam, *coefs, state)
        np.testing.assert_allclose(A, ref, rtol=1e-13, atol=1e-12 * np.max(np.abs(ref)))
        if coefs[0]:  # with the mass (free rigid bodies have no stiffness)
            rhs = rng.normal(size=s.n_q + s.n_c)
            x = nm.solve(rhs)
            np.testing.assert_allclose(x, np.linalg.solve(ref, rhs), rtol=1e-8, atol=1e-10)
    # the random coupling's new entries extended the pattern (a dense matrix has none)
    assert dense or grew >= 2


@pytest.mark.parametrize("limit", [assembly.BAND_LIMIT, 0])
def test_beam_solvers_banded_and_superlu_agree_with_dense(limit, monkeypatch):
    """A clamped beam's iteration matrix: banded LAPACK (narrow band after reverse
    Cuthill-McKee) or SuperLU with its column ordering reused give the dense solution."""
    monkeypatch.setattr(assembly, "BAND_LIMIT", limit)
    monkeypatch.setattr(assembly, "BAND_WORK", assembly.BAND_WORK if limit else 0)
    monkeypatch.setattr(model, "DENSE_LIMIT", 0)
    s = System(gravity=(0.0, -9.81))
    b = s.add(ANCFBeam2D("b", (0.0, 0.0), (1.0, 0.0), 24, 5e6, 1e-4, 1e-8 / 12, 1100.0))
    s.add(b.clamp("start"))
    s.assemble()
    nm = s.newton_matrix()
    assert nm.solver.kind == ("banded" if limit else "sparse")
    rng = np.random.default_rng(1)
    for _ in range(3):  # the second and third factorisations reuse SuperLU's ordering
        q = s.q0() + 1e-3 * rng.normal(size=s.n_q)
        v = np.zeros(s.n_q)
        coefs = (1.0, 1e-6, 1e-3, 1e-6, 1e-3, 1e-6, 1e-3)
        nm.assemble(q, v, 0.0, np.zeros(s.n_c), s.constraint_jacobian(q, 0.0), *coefs)
        A = nm.matrix().toarray()
        rhs = rng.normal(size=len(A))
        np.testing.assert_allclose(
            nm.solve(rhs),
            np.linalg.solve(A, rhs),
            rtol=1e-9,
            atol=1e-9 * np.max(np.abs(np.linalg.solve(A, rhs))),
        )


def test_singular_matrix_raises():
    s = System()
    s.add(RigidBody2D("r", 1.0, 1.0, q0=(0.0, 0.0, 0.0)))
    s.assemble()
    nm = s.newton_matrix()
    nm.assemble(s.q0(), s.v0(), 0.0, np.zeros(0), None, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0)
    with pytest.raises(np.linalg.LinAlgError):
        nm.solve(np.ones(3))


def test_uncoupled_bodies_are_solved_block_by_block():
    """Three free beams: three independent blocks, each with its own band; the banded solve
    equals the dense one, also after a force element couples two of them."""
    s = System(gravity=(0.0, -9.81))
    beams = [
        s.add(ANCFBeam2D(f"b{k}", (0.0, k), (1.0, k), 4 + 2 * k, 5e6, 1e-4, 1e-8 / 12, 1100.0))
        for k in range(3)
    ]
    s.add(RandomCoupling(beams[0], beams[1], 2, True))
    s.force_elements[0].active = False
    s.assemble()
    nm = s.newton_matrix()
    rng = np.random.default_rng(4)
    for coupled in (False, True):
        s.force_elements[0].active = coupled
        q = s.q0() + 1e-3 * rng.normal(size=s.n_q)
        nm.assemble(q, s.v0(), 0.0, np.zeros(0), None, *DYNAMIC)
        assert nm.solver.kind == "banded"
        assert len(nm.solver.kls) == (2 if coupled else 3)
        A = nm.matrix().toarray()
        rhs = rng.normal(size=s.n_q)
        x = np.linalg.solve(A, rhs)
        np.testing.assert_allclose(nm.solve(rhs), x, rtol=1e-9, atol=1e-9 * np.max(np.abs(x)))
