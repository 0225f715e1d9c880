"""Assembly of the system's matrices: blocks of (row, column, value) triplets summed into dense
arrays or CSR matrices, and the fixed sparsity pattern of the Newton iteration matrix with its
linear solver (dense LAPACK, a banded LU in numba, or SuperLU, chosen once per pattern).

A :class:`Pattern` is computed from the (row, column) entries that parts of the matrix give
up front (the mass matrix, element tangents, constraint Jacobians); each Newton iteration only
scatters values into its data array (:func:`scatter`). Entries known only at run time (force
elements such as contact, whose pattern changes from step to step) are located in the pattern
by :func:`locate`; entries outside it extend it (:meth:`Pattern.extend`), and the solver is
rebuilt for the new pattern.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit
from scipy.linalg import lapack
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee


def block_entries(rows, cols, blk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks d f_i / d v_j (K, 2, 2) as flat (row, column, value) entries of the 2N x 2N
    matrix (duplicates not yet summed)."""
    rows, cols, blk = np.asarray(rows), np.asarray(cols), np.asarray(blk, float)
    a = np.arange(2)
    r = np.broadcast_to(2 * rows[:, None, None] + a[None, :, None], blk.shape)
    c = np.broadcast_to(2 * cols[:, None, None] + a[None, None, :], blk.shape)
    return r.ravel().astype(np.int64), c.ravel().astype(np.int64), blk.ravel()


def blocks_matrix(rows, cols, blk, n_nodes: int) -> sp.csr_matrix:
    """Blocks d f_i / d v_j (K, 2, 2) as a (2N x 2N) sparse matrix (duplicates summed)."""
    r, c, vals = block_entries(rows, cols, blk)
    return sp.csr_matrix((vals, (r, c)), shape=(2 * n_nodes,) * 2)


def add_block(rows, cols, vals, r0, c0, blk, scale: float = 1.0) -> None:
    """Append the nonzero entries of ``blk`` (dense, scipy sparse, or None: nothing), times
    ``scale``, at offset (r0, c0)."""
    if blk is None:
        return
    if sp.issparse(blk):  # flexible bodies and force elements return sparse blocks
        fmt = blk.format
        if fmt == "csr":
            ip = blk.indptr
            if ip[-1] == 0:
                return
            r = np.repeat(np.arange(blk.shape[0], dtype=np.int64), np.diff(ip))
            c, d = blk.indices[: ip[-1]], blk.data[: ip[-1]]
        else:
            b = blk if fmt == "coo" else blk.tocoo()
            if len(b.data) == 0:
                return
            r, c, d = b.row, b.col, b.data
        rows.append(r0 + r.astype(np.int64))
        cols.append(c0 + c.astype(np.int64))
        vals.append(d if scale == 1.0 else scale * d)
        return
    blk = np.asarray(blk)
    if blk.size == 0:
        return
    r, c = np.nonzero(blk)
    rows.append(r0 + r)
    cols.append(c0 + c)
    vals.append(blk[r, c] if scale == 1.0 else scale * blk[r, c])


def element_triplets(fe, bodies, qs, vs, t):
    """A force element's tangents K, D as triplets in the system's coordinates: (rows, cols,
    K values, D values), from its ``tangent_triplets`` in the stacked coordinates of its
    bodies (``stacked_offsets``)."""
    r, c, kv, dv = fe.tangent_triplets(qs, vs, t)
    r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
    if not len(r):
        return r, c, np.asarray(kv, float), np.asarray(dv, float)
    so = np.asarray(fe.stacked_offsets, np.int64)
    shift = np.array([b.offset for b in bodies], np.int64) - so[:-1]
    kr = np.searchsorted(so, r, side="right") - 1
    kc = np.searchsorted(so, c, side="right") - 1
    return r + shift[kr], c + shift[kc], np.asarray(kv, float), np.asarray(dv, float)


def coo(rows, cols, vals, shape) -> sp.csr_matrix:
    if not rows:
        return sp.csr_matrix(shape)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )


# -- fixed patterns ---------------------------------------------------------------------------
@njit(cache=True)
def scatter(data, pos, vals, coef):
    """data[pos[k]] += coef * vals[k] (duplicates summed)."""
    for k in range(len(pos)):
        data[pos[k]] += coef * vals[k]


@njit(cache=True)
def locate(indptr, indices, rows, cols, pos):
    """Positions in a CSC pattern (row indices sorted per column) of entries (rows, cols):
    pos[k] = -1 where an entry is not in the pattern. Returns the number of those."""
    missing = 0
    for k in range(len(rows)):
        r = rows[k]
        lo = indptr[cols[k]]
        hi = indptr[cols[k] + 1]
        while lo < hi:
            mid = (lo + hi) // 2
            if indices[mid] < r:
                lo = mid + 1
            else:
                hi = mid
        if lo < indptr[cols[k] + 1] and indices[lo] == r:
            pos[k] = lo
        else:
            pos[k] = -1
            missing += 1
    return missing


@njit(cache=True)
def _csr_matvec(indptr, indices, data, x, out):
    for i in range(len(indptr) - 1):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += data[k] * x[indices[k]]
        out[i] = acc


@njit(cache=True)
def _csr_rmatvec(indptr, indices, data, y, out):
    out[:] = 0.0
    for i in range(len(indptr) - 1):
        yi = y[i]
        for k in range(indptr[i], indptr[i + 1]):
            out[indices[k]] += data[k] * yi


@njit(cache=True)
def _maxabs(x):
    m = 0.0
    for i in range(len(x)):
        a = abs(x[i])
        if a > m:
            m = a
        elif a != a:
            return a
    return m


def maxabs(x: np.ndarray) -> float:
    """max |x_i| (0 for an empty array, NaN if any is NaN), without numpy's per-call cost."""
    return float(_maxabs(np.ascontiguousarray(x, dtype=float)))


def matvec(A, x: np.ndarray) -> np.ndarray:
    """A @ x for a dense array or a CSR matrix (without scipy's per-call overhead)."""
    if not isinstance(A, sp.csr_matrix):
        return A @ x
    out = np.empty(A.shape[0])
    _csr_matvec(A.indptr, A.indices, A.data, np.ascontiguousarray(x, dtype=float), out)
    return out


def rmatvec(A, y: np.ndarray) -> np.ndarray:
    """A^T @ y for a dense array or a CSR matrix (without building the transpose)."""
    if not isinstance(A, sp.csr_matrix):
        return A.T @ y
    out = np.empty(A.shape[1])
    _csr_rmatvec(A.indptr, A.indices, A.data, np.ascontiguousarray(y, dtype=float), out)
    return out


@njit(cache=True)
def _band_lu_solve(ab, kl, ku, n, b, ipiv):
    """Banded LU with partial pivoting (LAPACK's dgbtf2 / dgbtrs, unblocked) of the matrix in
    LAPACK band storage ``ab`` (column j at ab[j * ld :], A[i, j] at row kl + ku + i - j,
    ld = 2 kl + ku + 1), then the solve of A x = b in place. Returns 0, or j + 1 for a zero
    pivot in column j (singular)."""
    ld = 2 * kl + ku + 1
    kv = kl + ku
    ju = 0
    for j in range(n):
        cj = j * ld
        km = min(kl, n - 1 - j)
        p = 0
        big = abs(ab[cj + kv])
        for i in range(1, km + 1):
            a = abs(ab[cj + kv + i])
            if a > big:
                big, p = a, i
        ipiv[j] = j + p
        if big == 0.0:
            return j + 1
        ju = max(ju, min(j + ku + p, n - 1))
        if p != 0:
            for c in range(j, ju + 1):
                o = c * ld + kv - c
                t = ab[o + j]
                ab[o + j] = ab[o + j + p]
                ab[o + j + p] = t
        r = 1.0 / ab[cj + kv]
        for i in range(1, km + 1):
            ab[cj + kv + i] *= r
        for c in range(j + 1, ju + 1):
            o = c * ld + kv - c
            u = ab[o + j]
            if u != 0.0:
                for i in range(1, km + 1):
                    ab[o + j + i] -= ab[cj + kv + i] * u
    for j in range(n):  # L: the row interchanges and unit lower triangle
        km = min(kl, n - 1 - j)
        pj = ipiv[j]
        if pj != j:
            t = b[j]
            b[j] = b[pj]
            b[pj] = t
        bj = b[j]
        if bj != 0.0:
            for i in range(1, km + 1):
                b[j + i] -= ab[j * ld + kv + i] * bj
    for j in range(n - 1, -1, -1):  # U: upper band of width kl + ku
        b[j] /= ab[j * ld + kv]
        bj = b[j]
        if bj != 0.0:
            for i in range(1, min(kv, j) + 1):
                b[j - i] -= ab[j * ld + kv - i] * bj
    return 0


@njit(cache=True)
def _band_solve(ab, index, data, starts, kls, kus, offs, b, ipiv):
    """The matrix given by ``data`` at ``index`` (block c: rows and columns starts[c] to
    starts[c + 1], band kls[c] / kus[c], storage from offs[c]) solved block by block with
    :func:`_band_lu_solve`; b in place. Returns 0, or 1 + the first singular column."""
    ab[:] = 0.0
    for k in range(len(index)):
        ab[index[k]] += data[k]
    for c in range(len(kls)):
        s0, s1 = starts[c], starts[c + 1]
        ld = 2 * kls[c] + kus[c] + 1
        info = _band_lu_solve(
            ab[offs[c] : offs[c] + ld * (s1 - s0)], kls[c], kus[c], s1 - s0, b[s0:s1], ipiv[s0:s1]
        )
        if info:
            return s0 + info
    return 0


class Pattern:
    """The sparsity pattern of an n x n matrix in CSC order (columns, then rows), from groups
    of (row, column) entries; ``positions[g]`` places group g's entries in the data array."""

    def __init__(self, n: int, groups: list[tuple[np.ndarray, np.ndarray]]):
        self.n = int(n)
        parts = [c.astype(np.int64) * n + r for r, c in groups]
        keys = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        uniq, inv = np.unique(keys, return_inverse=True)
        bounds = np.cumsum([0] + [len(p) for p in parts])
        positions = [
            inv[a:b].astype(np.int64) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        self._set(uniq, positions, 0)

    def _set(self, keys: np.ndarray, positions: list[np.ndarray], extra: int) -> None:
        n = self.n
        self.keys = keys  # c * n + r, sorted
        self.nnz = len(keys)
        self.rows, self.cols = keys % n, keys // n
        self.indices = self.rows.astype(np.int32)
        counts = np.bincount(self.cols, minlength=n)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.positions = positions
        self.extra = extra  # entries beyond the groups'

    def find(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, int]:
        """Positions of entries (rows, cols) in the pattern (-1: not in it), and how many
        are not."""
        pos = np.empty(len(rows), np.int64)
        return pos, locate(self.indptr, self.indices, rows, cols, pos)

    def extend(self, rows: np.ndarray, cols: np.ndarray) -> Pattern:
        """A pattern with the same groups and these entries added (merged in O(nnz))."""
        new = np.unique(np.asarray(cols, np.int64) * self.n + np.asarray(rows, np.int64))
        at = np.searchsorted(self.keys, new)
        have = at < self.nnz
        have[have] = self.keys[at[have]] == new[have]
        new, at = new[~have], at[~have]
        out = Pattern.__new__(Pattern)
        out.n = self.n
        if not len(new):
            out._set(self.keys, self.positions, self.extra)
            return out
        old_to_new = np.arange(self.nnz) + np.searchsorted(new, self.keys)
        keys = np.empty(self.nnz + len(new), np.int64)
        keys[old_to_new] = self.keys
        keys[at + np.arange(len(new))] = new
        out._set(keys, [old_to_new[p] for p in self.positions], self.extra + len(new))
        return out

    def csc(self, data: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


#: the banded LU takes a pattern whose half bands (after reverse Cuthill-McKee, per
#: independent block) are at most BAND_LIMIT, or whose LU work sum n kl (kl + ku) over the
#: blocks is at most BAND_WORK times its nonzeros; SuperLU the others. Measured
#: (docs/benchmarks.md, "Structural step vs Exudyn"): clusters of coupled fibres are faster
#: banded up to a work of ~800 nnz, plane-stress discs faster with SuperLU from ~500 nnz
BAND_LIMIT = 40
BAND_WORK = 300


class PatternSolver:
    """Linear solves A x = b for matrices of one :class:`Pattern`, given by their data array:
    dense LAPACK (``dense``), a banded LU after a reverse Cuthill-McKee ordering when the
    band is narrow (a chain of beam elements: O(n)), block by block for blocks that are not
    coupled (bodies without contact), else SuperLU with the column ordering (minimum degree
    on A^T + A) computed at the first factorisation and reused after."""

    def __init__(self, pattern: Pattern, dense: bool):
        self.p = p = pattern
        n = p.n
        self.kind = "dense" if dense or n == 0 else "sparse"
        if self.kind == "dense":
            self.index = p.keys  # Fortran order: A[r, c] at c * n + r
            self.buf = np.zeros(n * n)
            return
        A = sp.csr_matrix((np.ones(p.nnz), (p.rows, p.cols)), shape=(n, n))
        A = (A + A.T).tocsr()
        perm = reverse_cuthill_mckee(A, symmetric_mode=True).astype(np.int64)
        # independent blocks (bodies not coupled: fibres without contact) one after the
        # other, each in its reverse Cuthill-McKee order, each with its own band
        _, label = connected_components(A, directed=False)
        perm = perm[np.argsort(label[perm], kind="stable")]
        lab = label[perm]
        first = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
        starts = np.r_[first, n].astype(np.int64)
        comp = np.searchsorted(first, np.arange(n), side="right") - 1  # block of new row i
        ip = np.empty(n, np.int64)
        ip[perm] = np.arange(n)
        r, c = ip[p.rows], ip[p.cols]
        blk = comp[r]
        kls = np.zeros(len(first), np.int64)
        kus = np.zeros(len(first), np.int64)
        np.maximum.at(kls, blk, r - c)
        np.maximum.at(kus, blk, c - r)
        sizes = np.diff(starts)
        lds = 2 * kls + kus + 1
        work = int(np.sum(sizes * kls * (kls + kus)))  # multiply-adds of the LU
        if max(int(kls.max(initial=0)), int(kus.max(initial=0))) <= BAND_LIMIT or (
            work <= BAND_WORK * p.nnz
        ):
            self.kind = "banded"
            self.kl, self.ku = int(kls.max(initial=0)), int(kus.max(initial=0))
            self.perm, self.starts, self.kls, self.kus = perm, starts, kls, kus
            self.offs = np.r_[0, np.cumsum(sizes * lds)].astype(np.int64)
            s0 = starts[blk]
            # ab[kl + ku + i - j, j] of the block, Fortran order
            self.index = self.offs[blk] + (c - s0) * lds[blk] + kls[blk] + kus[blk] + r - c
            self.buf = np.zeros(int(self.offs[-1]))
            self.ipiv = np.zeros(n, np.int64)
            return
        self.perm_c = None  # SuperLU's column ordering, from the first factorisation

    def solve(self, data: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """x with A x = rhs; LinAlgError or RuntimeError when A is singular."""
        n = self.p.n
        if self.kind == "dense":
            self.buf[:] = 0.0
            self.buf[self.index] = data
            A = self.buf.reshape((n, n), order="F")
            _, _, x, info = lapack.dgesv(A, rhs, overwrite_a=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"singular matrix (LAPACK dgesv info {info})")
            return x
        if self.kind == "banded":
            y = rhs[self.perm]
            info = _band_solve(
                self.buf, self.index, data, self.starts, self.kls, self.kus, self.offs, y, self.ipiv
            )
            if info != 0:
                raise np.linalg.LinAlgError(f"singular matrix (zero pivot in column {info - 1})")
            x = np.empty(n)
            x[self.perm] = y
            return x
        if self.perm_c is None:
            # minimum degree on A^T + A: 1.6-2.2x faster than the default COLAMD on
            # plane-stress meshes (docs/flexible.md)
            lu = spla.splu(self.p.csc(data), permc_spec="MMD_AT_PLUS_A")
            self._permute(lu.perm_c)
            return lu.solve(rhs)
        # the same ordering again: the columns permuted, then no further ordering
        A = sp.csc_matrix((data[self.gather], self.indices_c, self.indptr_c), shape=(n, n))
        self.lu = spla.splu(A, permc_spec="NATURAL")
        return self.solve_again(rhs)

    def forget(self) -> None:
        """Drop the kept factors: the next solve factorises its matrix anew."""
        self.lu = None

    def solve_again(self, rhs: np.ndarray) -> np.ndarray | None:
        """x with A x = rhs for the matrix of the last :meth:`solve`, from its factors (the
        sparse kind: SuperLU's L and U are kept; a back-substitution only), or None where no
        factors are kept (the dense and banded kinds factor in place, and the first sparse
        factorisation is not kept)."""
        lu = getattr(self, "lu", None)
        if lu is None:
            return None
        x = np.empty(self.p.n)
        x[self.inv_c] = lu.solve(rhs)
        return x

    def _permute(self, perm_c: np.ndarray) -> None:
        """The pattern of A Pc (SuperLU: Pr A Pc = L U, Pc[i, perm_c[i]] = 1): column j of
        A Pc is column inv[j] of A, and A x = b gives x[inv] = y for (A Pc) y = b."""
        p = self.p
        inv = np.empty_like(perm_c)
        inv[perm_c] = np.arange(len(perm_c))
        counts = np.diff(p.indptr)[inv].astype(np.int64)
        ends = np.cumsum(counts)
        self.indptr_c = np.concatenate([[0], ends]).astype(np.int32)
        # the data positions of columns inv[0], inv[1], ... one after the other
        shift = p.indptr[inv].astype(np.int64) - (ends - counts)
        self.gather = np.repeat(shift, counts) + np.arange(int(ends[-1]) if len(ends) else 0)
        self.indices_c = p.indices[self.gather]
        self.inv_c = inv.astype(np.int64)
        self.perm_c = perm_c


class NewtonMatrix:
    """The iteration matrix of a :class:`~mbs_server.system.System` in a fixed pattern,

        [ c_M M + c_K K_int + c_D D_int + c_Ke K_ext + c_De D_ext + c_Kc K_c    s C_q^T ]
        [ s C_q                                                                  0       ]

    (K = -dQ/dq, D = -dQ/dv; int: the bodies' internal forces, ext: force elements and the
    fluid; K_c = d(C_q^T lambda)/dq). The pattern holds the mass matrix, the element
    tangents of bodies that give them (``element_tangents``, on their ``asm`` element map)
    and a constant C_q; everything else (force elements, the fluid, other bodies' tangents,
    a C_q that changes, K_c) is added as triplets each time, located in the pattern, which
    grows when they fall outside it. Dense systems fill a dense matrix from the same data."""

    def __init__(self, system):
        s = self.sys = system
        self.dense, self.M = s.dense, s.M
        self.n_q, self.n_c = s.n_q, s.n_c
        n = self.n = s.n_q + s.n_c
        groups = []
        M = s.M
        if sp.issparse(M):
            Mc = M.tocoo()
            mr, mc, mv = Mc.row.astype(np.int64), Mc.col.astype(np.int64), Mc.data
        else:
            mr, mc = np.nonzero(M)
            mv = M[mr, mc]
        groups.append((mr, mc))
        self.m_vals = np.ascontiguousarray(mv, dtype=float)
        self.fixed_bodies, self.other_bodies = [], []
        for b in s.bodies:
            if hasattr(b, "element_tangents"):
                dofs = b.asm.dofs + b.offset
                nd = dofs.shape[1]
                groups.append((np.repeat(dofs, nd, axis=1).ravel(), np.tile(dofs, (1, nd)).ravel()))
                self.fixed_bodies.append(b)
            else:
                self.other_bodies.append(b)
        self.cq_const = None
        if s.n_c and all(c.constant_jacobian for c in s.constraints):
            Cq = s.constraint_jacobian(s.q0(), 0.0)
            self.cq_const = Cq
            if sp.issparse(Cq):
                Cc = Cq.tocoo()
                cr, cc, cv = Cc.row.astype(np.int64), Cc.col.astype(np.int64), Cc.data
            else:
                cr, cc = np.nonzero(Cq)
                cv = Cq[cr, cc]
            self.cq_vals = np.ascontiguousarray(cv, dtype=float)
            groups += [(self.n_q + cr, cc), (cc, self.n_q + cr)]
        self.fixed = Pattern(n, groups)
        self._use(self.fixed)
        self.data = np.zeros(self.pattern.nnz)

    def _use(self, pattern: Pattern) -> None:
        self.pattern = pattern
        self.solver = PatternSolver(pattern, self.dense)

    def assemble(self, q, v, t, lam, Cq, cM, cK, cD, cKe, cDe, cKc, s) -> None:
        """Fill the matrix at (q, v, t) with multipliers ``lam`` and constraint Jacobian
        ``Cq`` (as :meth:`System.constraint_jacobian` gives it)."""
        sy = self.sys
        rows, cols, vals = [], [], []
        for b in self.other_bodies:
            tg = b.internal_tangents(q[sy._sl(b)], v[sy._sl(b)])
            if tg is not None:
                add_block(rows, cols, vals, b.offset, b.offset, tg[0], cK)
                if cD:
                    add_block(rows, cols, vals, b.offset, b.offset, tg[1], cD)
        if cKe or cDe:
            for fe in sy.force_elements:
                if not fe.active:
                    continue
                bodies = fe.bodies()
                qs = [q[sy._sl(b)] for b in bodies]
                vs = [v[sy._sl(b)] for b in bodies]
                if hasattr(fe, "tangent_triplets"):  # e.g. contact: no per-body-pair blocks
                    r, c, kv, dv = element_triplets(fe, bodies, qs, vs, t)
                    if len(r):
                        for coef, x in ((cKe, kv), (cDe, dv)):
                            if coef:
                                rows.append(r)
                                cols.append(c)
                                vals.append(coef * x)
                    continue
                for i, j, K, D in fe.tangents(qs, vs, t):
                    r0, c0 = bodies[i].offset, bodies[j].offset
                    if cKe:
                        add_block(rows, cols, vals, r0, c0, K, cKe)
                    if cDe:
                        add_block(rows, cols, vals, r0, c0, D, cDe)
            if sy.fluid is not None:
                Kf, Df = sy.fluid_tangents(q, v)
                if cKe:
                    add_block(rows, cols, vals, 0, 0, Kf, cKe)
                if cDe:
                    add_block(rows, cols, vals, 0, 0, Df, cDe)
        if self.n_c and cKc:
            for c in sy.constraints:
                if c.constant_jacobian:  # C_q does not depend on q: K_c = 0
                    continue
                bodies = c.bodies()
                for i, j, blk in c.hessian(
                    [q[sy._sl(b)] for b in bodies], t, lam[c.row : c.row + c.neq]
                ):
                    add_block(rows, cols, vals, bodies[i].offset, bodies[j].offset, blk, cKc)
        if self.n_c and self.cq_const is None:
            add_block(rows, cols, vals, self.n_q, 0, Cq, s)
            add_block(rows, cols, vals, 0, self.n_q, Cq.T, s)
        if rows:
            vr, vc, vv = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
            pos, missing = self.pattern.find(vr, vc)
            if missing:
                self._grow(vr, vc, pos)
                pos, _ = self.pattern.find(vr, vc)
        p = self.pattern
        data = self.data
        data[:] = 0.0
        if cM:
            scatter(data, p.positions[0], self.m_vals, cM)
        for k, b in enumerate(self.fixed_bodies):
            ke, de = b.element_tangents(q[sy._sl(b)], v[sy._sl(b)])
            scatter(data, p.positions[1 + k], ke.reshape(-1), cK)
            if cD and de is not None:
                scatter(data, p.positions[1 + k], de.reshape(-1), cD)
        if self.cq_const is not None:
            g = 1 + len(self.fixed_bodies)
            scatter(data, p.positions[g], self.cq_vals, s)
            scatter(data, p.positions[g + 1], self.cq_vals, s)
        if rows:
            scatter(data, pos, vv, 1.0)

    def _grow(self, rows, cols, pos) -> None:
        """Extend the pattern by the entries (rows, cols) not in it (pos = -1). Entries
        that other iterations added stay (a contact that comes and goes does not rebuild
        every time) while they are fewer than twice the entries now given; past that, the
        pattern starts again from the fixed one and the entries now given, so that stale
        entries do not pile up fill in the factorisation."""
        extended = self.pattern.extra + int(np.count_nonzero(pos < 0))
        if extended <= 2 * len(rows):
            self._use(self.pattern.extend(rows[pos < 0], cols[pos < 0]))
        else:
            self._use(self.fixed.extend(rows, cols))
        self.data = np.zeros(self.pattern.nnz)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self.n == 0:
            return np.zeros(0)
        return self.solver.solve(self.data, np.ascontiguousarray(rhs, dtype=float))

    def forget(self) -> None:
        """Drop the kept factors (``PatternSolver.forget``)."""
        self.solver.forget()

    def solve_again(self, rhs: np.ndarray) -> np.ndarray | None:
        """The last assembled matrix's solve from its kept factors (``PatternSolver.
        solve_again``), or None: the matrix must then be assembled and solved anew."""
        if self.n == 0:
            return None
        return self.solver.solve_again(np.ascontiguousarray(rhs, dtype=float))

    def matrix(self):
        """The assembled matrix (dense array or CSC), for tests and diagnostics."""
        A = self.pattern.csc(self.data.copy())
        return A.toarray() if self.dense else A
