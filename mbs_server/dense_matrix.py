"""The Newton iteration matrix of a small (dense) system, filled in place in one preallocated
Fortran-ordered array and solved by LAPACK: the dense counterpart of
:class:`~mbs_server.assembly.NewtonMatrix`, with the same matrix,

    [ c_M M + c_K K_int + c_D D_int + c_Ke K_ext + c_De D_ext + c_Kc K_c    s C_q^T ]
    [ s C_q                                                                  0       ]

but without triplets, a sparsity pattern or its search: each part adds its dense block at
its offsets (element matrices of flexible bodies and triplets of force elements are summed
at precomputed flat positions). Small rigid systems spent most of their Newton iteration in
the pattern machinery (docs/benchmarks.md, "A lean server step").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from .assembly import element_triplets, scatter


def _add(A: np.ndarray, r0: int, c0: int, blk, coef: float) -> None:
    """A[r0:, c0:] += coef * blk for a dense or scipy-sparse block (None: nothing)."""
    if blk is None or not coef:
        return
    if sp.issparse(blk):
        blk = blk.toarray()
    blk = np.asarray(blk)
    if blk.size == 0:
        return
    h, w = blk.shape
    A[r0 : r0 + h, c0 : c0 + w] += coef * blk


class DenseNewtonMatrix:
    """The iteration matrix of a dense :class:`~mbs_server.system.System` (``system.dense``)
    in a preallocated (n, n) array; the interface of
    :class:`~mbs_server.assembly.NewtonMatrix` (``assemble``, ``solve``, ``matrix``)."""

    dense = True

    def __init__(self, system):
        s = self.sys = system
        self.M = s.M
        self.n_q, self.n_c = s.n_q, s.n_c
        n = self.n = s.n_q + s.n_c
        self.A = np.zeros((n, n), order="F")
        self.flat = self.A.reshape(-1, order="F")  # a view: A[r, c] at c * n + r
        self.Md = np.asarray(s.M.toarray() if sp.issparse(s.M) else s.M, float)
        self.fixed_bodies, self.other_bodies, self.fixed_index = [], [], []
        for b in s.bodies:
            if hasattr(b, "element_tangents"):
                dofs = (b.asm.dofs + b.offset).astype(np.int64)
                nd = dofs.shape[1]
                rows = np.repeat(dofs, nd, axis=1).ravel()
                cols = np.tile(dofs, (1, nd)).ravel()
                self.fixed_bodies.append(b)
                self.fixed_index.append(cols * n + rows)
            else:
                self.other_bodies.append(b)
        self.cq_const = None
        if s.n_c and all(c.constant_jacobian for c in s.constraints):
            Cq = s.constraint_jacobian(s.q0(), 0.0)
            self.cq_const = np.asarray(Cq.toarray() if sp.issparse(Cq) else Cq, float)
        # the sliced views once: offsets of bodies and constraints do not change
        self.body_sl = {id(b): slice(b.offset, b.offset + b.ndof) for b in s.bodies}
        self.solver = self  # ``nm.solver.kind`` as NewtonMatrix has it
        self.kind = "dense"

    def assemble(self, q, v, t, lam, Cq, cM, cK, cD, cKe, cDe, cKc, s) -> None:
        """Fill the matrix at (q, v, t) with multipliers ``lam`` and constraint Jacobian
        ``Cq`` (as :meth:`System.constraint_jacobian` gives it)."""
        sy, A, nq = self.sys, self.A, self.n_q
        A.fill(0.0)
        if cM:
            np.multiply(self.Md, cM, out=A[:nq, :nq])
        sl = self.body_sl
        for b in self.other_bodies:
            bs = sl[id(b)]
            tg = b.internal_tangents(q[bs], v[bs])
            if tg is not None:
                _add(A, b.offset, b.offset, tg[0], cK)
                _add(A, b.offset, b.offset, tg[1], cD)
        for b, index in zip(self.fixed_bodies, self.fixed_index, strict=True):
            bs = sl[id(b)]
            ke, de = b.element_tangents(q[bs], v[bs])
            scatter(self.flat, index, ke.reshape(-1), cK)
            if cD and de is not None:
                scatter(self.flat, index, de.reshape(-1), cD)
        if cKe or cDe:
            for fe in sy.force_elements:
                if fe.active:
                    self._force_element(fe, q, v, t, cKe, cDe)
            if sy.fluid is not None:
                Kf, Df = sy.fluid_tangents(q, v)
                _add(A, 0, 0, Kf, cKe)
                _add(A, 0, 0, Df, cDe)
        if self.n_c:
            if cKc:
                for c in sy.constraints:
                    if c.constant_jacobian:  # C_q does not depend on q: K_c = 0
                        continue
                    bodies = c.bodies()
                    for i, j, blk in c.hessian(
                        [q[sl[id(b)]] for b in bodies], t, lam[c.row : c.row + c.neq]
                    ):
                        _add(A, bodies[i].offset, bodies[j].offset, blk, cKc)
            Cd = self.cq_const
            if Cd is None:
                Cd = Cq.toarray() if sp.issparse(Cq) else Cq
            np.multiply(Cd, s, out=A[nq:, :nq])
            np.multiply(Cd.T, s, out=A[:nq, nq:])

    def _force_element(self, fe, q, v, t, cKe: float, cDe: float) -> None:
        A, sl = self.A, self.body_sl
        bodies = fe.bodies()
        qs = [q[sl[id(b)]] for b in bodies]
        vs = [v[sl[id(b)]] for b in bodies]
        if hasattr(fe, "tangent_triplets"):  # e.g. contact: no per-body-pair blocks
            r, c, kv, dv = element_triplets(fe, bodies, qs, vs, t)
            if len(r):
                index = c * self.n + r
                for coef, x in ((cKe, kv), (cDe, dv)):
                    if coef:
                        scatter(self.flat, index, np.ascontiguousarray(x, float), coef)
            return
        for i, j, K, D in fe.tangents(qs, vs, t):
            r0, c0 = bodies[i].offset, bodies[j].offset
            _add(A, r0, c0, K, cKe)
            _add(A, r0, c0, D, cDe)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x with A x = rhs (the matrix kept: LAPACK factorises a copy); LinAlgError when A
        is singular."""
        if self.n == 0:
            return np.zeros(0)
        _, _, x, info = lapack.dgesv(self.A, rhs, overwrite_a=0, overwrite_b=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular matrix (LAPACK dgesv info {info})")
        return x

    def matrix(self) -> np.ndarray:
        """The assembled matrix (a copy), for tests and diagnostics."""
        return self.A.copy()
