"""FSI surfaces: polylines on bodies across which the fluid acts, the fluid load they carry
(nodal forces and their linearisation) and the coupling terms the system gets from them
(node kinematics, the generalized fluid forces J^T f and their tangents).

Units: m, m/s; nodal forces in N (per depth N/m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .assembly import add_block, block_entries, blocks_matrix, matvec, rmatvec
from .bodies import Body
from .surface_tangents import surface_blocks, surface_tangents


class Surface:
    """A polyline on a body across which the fluid acts (the paper's surface mesh in 2D).

    ``points`` are material coordinates (for a rigid body: relative to its centre of mass,
    in the body frame at theta = 0). ``closed`` joins the last node to the first.
    """

    def __init__(self, name: str, body: Body, points: np.ndarray, closed: bool = True):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"surface '{name}': points must be an (n >= 2, 2) array")
        self.name, self.body, self.points, self.closed = name, body, pts, bool(closed)
        self.node_offset = -1  # first global surface node, set by System.assemble

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    def segments(self) -> np.ndarray:
        i = np.arange(self.n_nodes)
        seg = np.stack([i[:-1], i[1:]], axis=1)
        if self.closed:
            seg = np.vstack([seg, [self.n_nodes - 1, 0]])
        return seg


def circle_points(radius: float, n: int) -> np.ndarray:
    """n nodes on a circle, counter-clockwise from angle 0 (m)."""
    phi = 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


@dataclass
class FluidLoad:
    """Nodal fluid forces held by the system for the current step, with their optional
    linearisation: f(v_nodes) = f0 + D (v_nodes - v_ref) (D sparse, 2N x 2N).

    Treat it as immutable once it is the system's ``fluid``: small systems derive a dense D
    from it and keep results for the last (q, v); a new load is a new FluidLoad."""

    f0: np.ndarray
    D: sp.csr_matrix | None = None
    v_ref: np.ndarray | None = None
    #: the same linearisation as FORCES blocks (rows, cols, dfdv (K, 2, 2)): small (dense)
    #: systems use it directly, without building a sparse matrix every step
    blocks: tuple | None = None
    #: D as a dense (2N, 2N) array, made by small (dense) systems when first needed
    dense: np.ndarray | None = None


class SurfaceCoupling:
    """The fluid side of :class:`~mbs_server.system.System` (a mixin): node positions and
    velocities of its surfaces, and the fluid's generalized forces and tangents."""

    def surface_nodes(self, q) -> np.ndarray:
        out = np.empty((self.n_nodes, 2))
        for s in self.surfaces:
            out[s.node_offset : s.node_offset + s.n_nodes] = s.body.point(
                q[self._sl(s.body)], s.points
            )
        return out

    def surface_velocities(self, q, v) -> np.ndarray:
        out = np.empty((self.n_nodes, 2))
        for s in self.surfaces:
            sl = self._sl(s.body)
            out[s.node_offset : s.node_offset + s.n_nodes] = s.body.point_velocity(
                q[sl], v[sl], s.points
            )
        return out

    def surface_segments(self) -> np.ndarray:
        if not self.surfaces:
            return np.zeros((0, 2), np.int64)
        return np.vstack([s.segments() + s.node_offset for s in self.surfaces])

    def node_offsets(self) -> np.ndarray:
        return np.array([s.node_offset for s in self.surfaces] + [self.n_nodes], np.int64)

    def _face_entries(self, s, q, which, v=None, w=None):
        """Entries (rows, cols, vals) of a surface on a body with per-point element terms
        (``_face``: ANCF beams), without building scipy matrices: ``which`` "J" (d x / d q),
        "V" (d v_nodes / d q), rows 2 (node) + component, or "H" (d2 (w . x) / d q2)."""
        sl = self._sl(s.body)
        J, V, H, cols, y = s.body._face(q[sl], s.points, v=None if v is None else v[sl], w=w)
        cols = s.body.offset + cols  # (n, 8)
        if which == "H":
            on = y != 0
            blk, cc = H[on], cols[on]
            r = np.broadcast_to(cc[:, :, None], blk.shape)
            c = np.broadcast_to(cc[:, None, :], blk.shape)
            return r.ravel(), c.ravel(), blk.ravel()
        blk = J if which == "J" else V
        n = len(cols)
        r = (2 * (s.node_offset + np.arange(n)))[:, None, None] + np.arange(2)[None, :, None]
        return (
            np.broadcast_to(r, blk.shape).ravel(),
            np.broadcast_to(cols[:, None, :], blk.shape).ravel(),
            blk.ravel(),
        )

    def surface_jacobian(self, q) -> sp.csr_matrix:
        """d (surface node positions, flattened 2N) / d q."""
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            if hasattr(s.body, "_face"):  # ANCF beams: element terms, no scipy matrix
                r, c, x = self._face_entries(s, q, "J")
                rows.append(r)
                cols.append(c)
                vals.append(x)
                continue
            if getattr(s.body, "sparse_kinematics", False):  # flexible bodies
                Js = s.body.point_jacobian_sparse(q[self._sl(s.body)], s.points).tocoo()
                rows.append(2 * s.node_offset + Js.row.astype(np.int64))
                cols.append(s.body.offset + Js.col.astype(np.int64))
                vals.append(Js.data)
                continue
            J = s.body.point_jacobian(q[self._sl(s.body)], s.points)  # (n, 2, ndof)
            n, _, nd = J.shape
            r = (2 * (s.node_offset + np.arange(n)))[:, None, None] + np.arange(2)[None, :, None]
            c = s.body.offset + np.arange(nd)[None, None, :]
            rows.append(np.broadcast_to(r, J.shape).ravel())
            cols.append(np.broadcast_to(c, J.shape).ravel())
            vals.append(J.ravel())
        return self._mat(rows, cols, vals, (2 * self.n_nodes, self.n_q))

    def _node_jacobian_sparse(self, q) -> sp.csr_matrix:
        """:meth:`surface_jacobian` (large systems), kept for the last q: the forces and
        the tangents of a Newton iteration are asked for at the same q (and for every q
        where all surfaces move linearly with it)."""
        c = self._jcache
        if c is not None and (c[2] or np.array_equal(c[0], q)):
            return c[1]
        J = self.surface_jacobian(q)
        # every surface on a body with linear kinematics (plane stress: x = N q): J is the
        # same at every q, kept for the run
        const = all(getattr(s.body, "linear_kinematics", False) for s in self.surfaces)
        self._jcache = (np.array(q, copy=True), J, const)
        return J

    def _fluid_dense(self, q, v):
        """Small (dense) systems: the node Jacobian Jn (2N, n_q), the node velocities and
        forces (N, 2) and the dense linearisation D_f (2N, 2N) or None, at (q, v). Kept for
        the last point, since the forces and their tangents are asked for at the same one."""
        fl = self.fluid
        c = self._fcache
        if c is not None and c[0] is fl and np.array_equal(c[1], q) and np.array_equal(c[2], v):
            return c[3]
        if fl.dense is None and (fl.blocks is not None or fl.D is not None):
            n2 = 2 * self.n_nodes
            if fl.blocks is not None:
                r, c, vals = block_entries(*fl.blocks)
                fl.dense = np.bincount(r * n2 + c, weights=vals, minlength=n2 * n2).reshape(n2, n2)
            else:
                fl.dense = fl.D.toarray()
        Jn = self._node_jacobians(q).reshape(2 * self.n_nodes, self.n_q)
        vn = (Jn @ v).reshape(-1, 2)  # the node velocities: no body moves its nodes in time
        f = fl.f0
        if fl.dense is not None:
            f = f + (fl.dense @ (vn - fl.v_ref).reshape(-1)).reshape(-1, 2)
        out = (Jn, vn, f, fl.dense)
        self._fcache = (fl, q.copy(), v.copy(), out)
        return out

    def nodal_forces(self, q, v) -> np.ndarray:
        """Current fluid nodal forces (N, 2), with the linearisation applied."""
        fl = self.fluid
        if self.dense:
            return self._fluid_dense(q, v)[2].copy()
        if fl.blocks is None and fl.D is None:
            return fl.f0.reshape(-1, 2).copy()
        # the node velocities J v (no body moves its nodes in time), J shared with the
        # generalized forces and the tangents at this q
        vn = matvec(self._node_jacobian_sparse(q), v)
        if fl.blocks is not None:
            rows, cols, B = fl.blocks
            dv = vn.reshape(-1, 2) - fl.v_ref
            f = fl.f0.copy()
            np.add.at(f, rows, np.einsum("kab,kb->ka", B, dv[cols]))
            return f
        f = fl.f0.reshape(-1) + fl.D @ (vn - fl.v_ref.reshape(-1))
        return f.reshape(-1, 2)

    def _node_jacobians(self, q, v=None) -> np.ndarray:
        """Dense (N, 2, n_q) d x_i / d q, or with ``v`` d v_i / d q (small systems)."""
        out = np.zeros((self.n_nodes, 2, self.n_q))
        for s in self.surfaces:
            sl = self._sl(s.body)
            J = (
                s.body.point_jacobian(q[sl], s.points)
                if v is None
                else s.body.point_velocity_jacobian_q(q[sl], v[sl], s.points)
            )
            out[s.node_offset : s.node_offset + s.n_nodes, :, sl] = J
        return out

    def fluid_generalized(self, q, v) -> np.ndarray:
        """Q_fsi = sum_i J_i^T f_i (virtual work of the nodal forces)."""
        if self.dense:
            Jn, _, f, _ = self._fluid_dense(q, v)
            return Jn.T @ f.reshape(-1)
        f = self.nodal_forces(q, v)
        return rmatvec(self._node_jacobian_sparse(q), f.reshape(-1))

    def fluid_tangents(self, q, v):
        """K = -dQ_fsi/dq (geometric part, plus the linearisation's dv_nodes/dq part) and
        D = -dQ_fsi/dv = -J^T D_f J (the fluid's added damping)."""
        if self.dense:
            return self._fluid_tangents_dense(q, v)
        if all(getattr(s.body, "linear_kinematics", False) for s in self.surfaces):
            return self._fluid_tangents_linear(q)
        f = self.nodal_forces(q, v)
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            sl = self._sl(s.body)
            fs = f[s.node_offset : s.node_offset + s.n_nodes]
            if hasattr(s.body, "_face"):
                r, c, x = self._face_entries(s, q, "H", w=fs)
                rows.append(r)
                cols.append(c)
                vals.append(-x)
                continue
            H = s.body.point_hessian(q[sl], s.points, fs)
            add_block(rows, cols, vals, s.body.offset, s.body.offset, -H)
        K = self._mat(rows, cols, vals, (self.n_q, self.n_q))
        fl = self.fluid
        if fl.blocks is not None and fl.D is None:  # a large system given blocks: sparse
            fl.D = blocks_matrix(*fl.blocks, self.n_nodes)
        if fl.D is None:
            return K, self._mat([], [], [], (self.n_q, self.n_q))
        c = self._dsplit  # D_f per surface, once per fluid load (surface_tangents.py)
        if c is None or c[0] is not fl:
            c = self._dsplit = (fl, surface_blocks(self, fl.D))
        if c[1] is not None:  # every block within one surface: dense products per surface
            Kv, D = surface_tangents(self, q, v, c[1])
            return (K + Kv).tocsr(), D
        J = self._node_jacobian_sparse(q)
        D = -(J.T @ (fl.D @ J))
        # dependence of the node velocities on q (rotation of the lever arms)
        rows, cols, vals = [], [], []
        for s in self.surfaces:
            sl = self._sl(s.body)
            if hasattr(s.body, "_face"):
                r, c, x = self._face_entries(s, q, "V", v=v)
                rows.append(r)
                cols.append(c)
                vals.append(x)
                continue
            if getattr(s.body, "sparse_kinematics", False):
                Jvs = s.body.point_velocity_jacobian_q_sparse(q[sl], v[sl], s.points).tocoo()
                rows.append(2 * s.node_offset + Jvs.row.astype(np.int64))
                cols.append(s.body.offset + Jvs.col.astype(np.int64))
                vals.append(Jvs.data)
                continue
            Jv = s.body.point_velocity_jacobian_q(q[sl], v[sl], s.points)
            n, _, nd = Jv.shape
            r = (2 * (s.node_offset + np.arange(n)))[:, None, None] + np.arange(2)[None, :, None]
            c = s.body.offset + np.arange(nd)[None, None, :]
            rows.append(np.broadcast_to(r, Jv.shape).ravel())
            cols.append(np.broadcast_to(c, Jv.shape).ravel())
            vals.append(Jv.ravel())
        Jvq = self._mat(rows, cols, vals, (2 * self.n_nodes, self.n_q))
        K = K - J.T @ (fl.D @ Jvq)
        return (K, D) if self.dense else (K.tocsr(), D.tocsr())

    def _fluid_tangents_linear(self, q):
        """Surfaces on bodies whose points are linear in q (plane stress): J is constant and
        there is no Hessian and no dv_nodes/dq, so K = 0 and D = -J^T D_f J, the same for
        every Newton iteration with this fluid load (kept until the load changes)."""
        fl, c = self.fluid, self._ftcache
        if c is not None and c[0] is fl:
            return c[1], c[2]
        shape = (self.n_q, self.n_q)
        if fl.blocks is not None and fl.D is None:
            fl.D = blocks_matrix(*fl.blocks, self.n_nodes)
        if fl.D is None:
            D = sp.csr_matrix(shape)
        else:
            J = self.surface_jacobian(q)
            D = (-(J.T @ (fl.D @ J))).tocsr()
        self._ftcache = (fl, sp.csr_matrix(shape), D)
        return self._ftcache[1], D

    def _fluid_tangents_dense(self, q, v):
        Jn, _, f, Df = self._fluid_dense(q, v)
        K = np.zeros((self.n_q, self.n_q))
        for s in self.surfaces:
            sl = self._sl(s.body)
            K[sl, sl] -= s.body.point_hessian(
                q[sl], s.points, f[s.node_offset : s.node_offset + s.n_nodes]
            )
        if Df is None:
            return K, np.zeros((self.n_q, self.n_q))
        JtD = Jn.T @ Df
        Jvn = self._node_jacobians(q, v).reshape(2 * self.n_nodes, self.n_q)
        return K - JtD @ Jvn, -(JtD @ Jn)
