"""The system: bodies, constraints, force elements and surfaces assembled into the index-3
DAE of the equations of motion,

    M q'' + C_q^T lambda = Q(q, q', t),        C(q, t) = 0,

with dense matrices for small systems and sparse ones (scipy.sparse) for large (flexible)
ones. Units: SI; in 2D every mass, force and inertia is per unit depth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .assembly import NewtonMatrix, add_block, coo
from .bodies import Body
from .constraints import Constraint
from .dense_matrix import DenseNewtonMatrix
from .loads import ForceElement
from .rigid_fluid import RigidFluid
from .surfaces import FluidLoad, Surface, SurfaceCoupling

if TYPE_CHECKING:
    from .sensors import Recording

DENSE_LIMIT = 64  # unknowns (coordinates + constraint equations) below which matrices are dense


@dataclass(frozen=True)
class Energy:
    """Mechanical energy of a state, J (per depth J/m): ``kinetic`` 1/2 v^T M v, ``strain``
    (elastic energy of the flexible bodies and of the springs), ``gravity`` (the potential of
    gravity, zero at the coordinates' origin). Loads and the fluid are not in it: their work
    is not a stored energy."""

    kinetic: float
    strain: float
    gravity: float

    @property
    def total(self) -> float:
        return self.kinetic + self.strain + self.gravity


class System(SurfaceCoupling):
    """Assembles bodies, constraints, forces and surfaces into the global DAE."""

    def __init__(self, gravity: Sequence[float] = (0.0, 0.0)):
        self.gravity = np.asarray(gravity, dtype=float)
        self.bodies: list[Body] = []
        self.constraints: list[Constraint] = []
        self.force_elements: list[ForceElement] = []
        self.surfaces: list[Surface] = []
        self.fluid: FluidLoad | None = None
        self.assembled = False

    def add(self, item):
        if isinstance(item, Body):
            if any(b.name == item.name for b in self.bodies):
                raise ValueError(f"two bodies named '{item.name}'")
            self.bodies.append(item)
        elif isinstance(item, Constraint):
            self.constraints.append(item)
        elif isinstance(item, ForceElement):
            self.force_elements.append(item)
        elif isinstance(item, Surface):
            self.surfaces.append(item)
        else:
            raise TypeError(f"cannot add {type(item).__name__} to a System")
        self.assembled = False
        return item

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    def force_element(self, name: str) -> ForceElement:
        for fe in self.force_elements:
            if fe.name == name:
                return fe
        raise KeyError(name)

    def switch(self, load: str | ForceElement, on: bool) -> ForceElement:
        """Switch a load (any force element, by name or itself) off or on again, without
        rebuilding the system; a run in progress sees the change from its next step."""
        fe = self.force_element(load) if isinstance(load, str) else load
        if fe not in self.force_elements:
            raise ValueError(f"force element '{fe.name}' is not part of this system")
        fe.active = bool(on)
        return fe

    # -- energy and runs ----------------------------------------------------------------------
    def energy(self, q: np.ndarray, v: np.ndarray) -> Energy:
        """The mechanical energy at (q, v): kinetic 1/2 v^T M v, strain (the bodies' elastic
        energy and that of active springs) and gravity's potential -Q_g . q (zero at the
        coordinates' origin: m g y for a rigid body in g = (0, -g)). J; per depth J/m."""
        if not self.assembled:
            self.assemble()
        q, v = np.asarray(q, float), np.asarray(v, float)
        kinetic = 0.5 * float(v @ (self.M @ v))
        strain = sum(b.strain_energy(q[self._sl(b)]) for b in self.bodies)
        strain += sum(
            fe.potential([q[self._sl(b)] for b in fe.bodies()])
            for fe in self.force_elements
            if fe.active
        )
        return Energy(kinetic, float(strain), -float(self.Q_gravity @ q))

    def run(
        self, t_end: float, h: float, sensors=(), integrator=None, every: int = 1, **options
    ) -> Recording:
        """Integrate to time ``t_end`` (s) in steps of ``h`` (s), recording ``sensors`` at
        the start and every ``every`` steps (and at the end): :func:`mbs_server.sensors.run`;
        ``options`` (rho_inf, rtol, ...) go to the generalized-alpha integrator."""
        from .sensors import run

        return run(self, t_end, h, sensors, integrator=integrator, every=every, **options)

    # -- assembly -----------------------------------------------------------------------------
    def assemble(self) -> None:
        off = 0
        for b in self.bodies:
            b.offset = off
            off += b.ndof
        self.n_q = off
        row = 0
        for c in self.constraints:
            c.row = row
            row += c.neq
        self.n_c = row
        node = 0
        for s in self.surfaces:
            s.node_offset = node
            node += s.n_nodes
        self.n_nodes = node
        # small systems use dense matrices (scipy.sparse overhead dominates below ~64
        # unknowns); large ones (flexible bodies) stay sparse throughout
        self.dense = self.n_q + self.n_c <= DENSE_LIMIT
        blocks = [sp.csr_matrix(b.mass_matrix()) for b in self.bodies]
        M = sp.block_diag(blocks, format="csr") if blocks else sp.csr_matrix((0, 0))
        self.M = M.toarray() if self.dense else M
        self.Q_gravity = (
            np.concatenate([b.gravity_forces(self.gravity) for b in self.bodies])
            if self.bodies
            else np.zeros(0)
        )
        self._cq_const = None  # C_q, once known to be constant
        self._fcache = None  # dense fluid load at the last (q, v): see _fluid_dense
        self._nm = None  # the Newton matrix's fixed pattern and solver: see newton_matrix
        self._ftcache = None  # fluid tangents of linear-kinematics surfaces, per fluid load
        self._dsplit = None  # the fluid load's D_f per surface (surface_tangents), per load
        self._jcache = None  # the surface nodes' Jacobian at the last q (large systems)
        # small systems whose surfaces are all on rigid bodies: compiled fluid terms
        self._rigid_fluid = RigidFluid(self) if self.dense and RigidFluid.eligible(self) else None
        self.assembled = True

    def _fast_fluid(self) -> RigidFluid | None:
        rf = self._rigid_fluid
        if rf is not None and self.dense and RigidFluid.applies(self.fluid):
            return rf
        return None

    def fluid_generalized(self, q, v) -> np.ndarray:
        rf = self._fast_fluid()
        if rf is not None:
            return rf.generalized(self.fluid, q, v)
        return super().fluid_generalized(q, v)

    def fluid_tangents(self, q, v):
        rf = self._fast_fluid()
        if rf is not None:
            return rf.tangents(self.fluid, q, v)
        return super().fluid_tangents(q, v)

    def newton_matrix(self) -> NewtonMatrix | DenseNewtonMatrix:
        """The iteration matrix: in its fixed pattern (:class:`~mbs_server.assembly.NewtonMatrix`)
        or, for a small system, a dense array (:class:`~mbs_server.dense_matrix.DenseNewtonMatrix`);
        made at the first call after :meth:`assemble` (again if ``dense`` or ``M`` changed)."""
        nm = self._nm
        if nm is None or nm.dense != self.dense or nm.M is not self.M:
            nm = self._nm = (DenseNewtonMatrix if self.dense else NewtonMatrix)(self)
        return nm

    def q0(self) -> np.ndarray:
        return np.concatenate([b.q0 for b in self.bodies])

    def v0(self) -> np.ndarray:
        return np.concatenate([b.v0 for b in self.bodies])

    def _sl(self, b: Body) -> slice:
        return slice(b.offset, b.offset + b.ndof)

    # -- constraints --------------------------------------------------------------------------
    def constraint_residual(self, q, t) -> np.ndarray:
        out = np.empty(self.n_c)
        for c in self.constraints:
            out[c.row : c.row + c.neq] = c.residual([q[self._sl(b)] for b in c.bodies()], t)
        return out

    def constraint_jacobian(self, q, t) -> sp.csr_matrix:
        """C_q (dense or CSR, as the system is). Do not modify it: when every constraint has
        a constant Jacobian the same (read-only) matrix is returned every time."""
        if self._cq_const is not None and self._cq_const[0] == self.dense:
            return self._cq_const[1]
        Cq = self._constraint_jacobian(q, t)
        if all(c.constant_jacobian for c in self.constraints):  # also: no constraints
            if self.dense:
                Cq.flags.writeable = False
            self._cq_const = (self.dense, Cq)
        return Cq

    def _constraint_jacobian(self, q, t):
        if self.dense:  # each block at its offsets: no triplets
            out = np.zeros((self.n_c, self.n_q))
            for c in self.constraints:
                bodies = c.bodies()
                for b, blk in zip(
                    bodies, c.jacobian([q[self._sl(b)] for b in bodies], t), strict=True
                ):
                    out[c.row : c.row + c.neq, b.offset : b.offset + b.ndof] += (
                        blk.toarray() if sp.issparse(blk) else blk
                    )
            return out
        rows, cols, vals = [], [], []
        for c in self.constraints:
            bodies = c.bodies()
            for b, blk in zip(bodies, c.jacobian([q[self._sl(b)] for b in bodies], t), strict=True):
                r, k = np.nonzero(blk) if blk.size else ([], [])
                rows.append(c.row + r)
                cols.append(b.offset + k)
                vals.append(blk[r, k])
        return self._mat(rows, cols, vals, (self.n_c, self.n_q))

    def constraint_dt(self, q, t) -> np.ndarray:
        out = np.zeros(self.n_c)
        for c in self.constraints:
            out[c.row : c.row + c.neq] = c.dt([q[self._sl(b)] for b in c.bodies()], t)
        return out

    def constraint_hessian(self, q, t, lam) -> sp.csr_matrix:
        """d (C_q^T lambda) / d q."""
        rows, cols, vals = [], [], []
        for c in self.constraints:
            bodies = c.bodies()
            for i, j, blk in c.hessian(
                [q[self._sl(b)] for b in bodies], t, lam[c.row : c.row + c.neq]
            ):
                add_block(rows, cols, vals, bodies[i].offset, bodies[j].offset, blk)
        return self._mat(rows, cols, vals, (self.n_q, self.n_q))

    def constraint_accel_rhs(self, q, v, t) -> np.ndarray:
        """gamma with C_q q'' = gamma: -(d/dt)(C_q v + C_t) at q'' = 0 (central differences)."""
        eps = 1e-6 * max(1.0, float(np.max(np.abs(v))) if len(v) else 1.0)
        h = eps / (float(np.max(np.abs(v))) + 1.0)

        def g(s):
            qs, ts = q + s * v, t + s
            return self.constraint_jacobian(qs, ts) @ v + self.constraint_dt(qs, ts)

        return -(g(h) - g(-h)) / (2 * h)

    # -- forces -------------------------------------------------------------------------------
    def forces(self, q, v, t) -> np.ndarray:
        """Q(q, v, t): gravity, internal, force elements, loads and the fluid."""
        Q = self.Q_gravity.copy()
        for b in self.bodies:
            f = b.internal_forces(q[self._sl(b)], v[self._sl(b)])
            if f is not None:
                Q[self._sl(b)] += f
        for fe in self.force_elements:
            if not fe.active:
                continue
            bodies = fe.bodies()
            fs = fe.forces([q[self._sl(b)] for b in bodies], [v[self._sl(b)] for b in bodies], t)
            for b, f in zip(bodies, fs, strict=True):
                Q[self._sl(b)] += f
        if self.fluid is not None:
            Q += self.fluid_generalized(q, v)
        return Q

    def force_tangents(self, q, v, t) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """K = -dQ/dq and D = -dQ/dv (sparse)."""
        rk, ck, vk, rd, cd, vd = [], [], [], [], [], []
        for b in self.bodies:
            tg = b.internal_tangents(q[self._sl(b)], v[self._sl(b)])
            if tg is not None:
                add_block(rk, ck, vk, b.offset, b.offset, tg[0])
                add_block(rd, cd, vd, b.offset, b.offset, tg[1])
        for fe in self.force_elements:
            if not fe.active:
                continue
            bodies = fe.bodies()
            for i, j, K, D in fe.tangents(
                [q[self._sl(b)] for b in bodies], [v[self._sl(b)] for b in bodies], t
            ):
                add_block(rk, ck, vk, bodies[i].offset, bodies[j].offset, K)
                add_block(rd, cd, vd, bodies[i].offset, bodies[j].offset, D)
        K = self._mat(rk, ck, vk, (self.n_q, self.n_q))
        D = self._mat(rd, cd, vd, (self.n_q, self.n_q))
        if self.fluid is not None:
            Kf, Df = self.fluid_tangents(q, v)
            K, D = K + Kf, D + Df
        return K, D

    def _mat(self, rows, cols, vals, shape):
        """Assemble triplet blocks (duplicates summed): dense or CSR, as the system is."""
        if not self.dense:
            return coo(rows, cols, vals, shape)
        out = np.zeros(shape)
        if rows:
            np.add.at(out, (np.concatenate(rows), np.concatenate(cols)), np.concatenate(vals))
        return out
