"""Solid bodies as dummy particles (``solid_model: dummy``): the generalized wall boundary of
Adami, Hu & Adams (2012) for the server's closed surfaces.

The inside of each body, to a depth of one kernel support, is filled with dummy particles on
the fluid's lattice, which take part in the fluid's sums (pressure, density and no-slip
velocity as in :mod:`.dummy`):

* **Position and motion** follow the surface nodes through mean value coordinates
  (Floater 2003, Comput. Aided Geom. Des. 20; Hormann & Floater 2006, ACM TOG 25) computed
  once in the reference configuration of SETUP: ``x_d = sum_k lambda_dk X_k``,
  ``u_d = sum_k lambda_dk V_k``. The weights reproduce affine maps exactly, so a rigid body's
  dummies move rigidly, and a deformable body's follow its boundary smoothly. The body
  acceleration ``a_d`` is the difference of ``u_d`` over the step.
* **Force on the body**: the reaction to the pair forces the dummies exert on the fluid
  (pressure and viscous), mapped to the surface nodes by virtual work, ``f_k = sum_d
  lambda_dk f_d``; because the weights reproduce affine maps, the nodal forces have exactly the
  dummies' resultant force and torque about any point.
* **Linearisation** (the protocol's ``dfdv``): the viscous reaction is linear in ``u_d``
  (through ``2 u_d``): ``d f_k / d V_l = sum_d lambda_dk C_d lambda_dl`` with ``C_d`` the 2x2
  derivative of ``f_d`` (negative semi-definite: added damping). The dependence through the
  pressure's acceleration term is left out.

Units: SI (m, m/s, kg/m^3, Pa; forces per unit depth, N/m).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..fluid import FluidParams, viscous_coefficient
from .common import segment_distance
from .dummy import apply_dummies


def mean_value_coordinates(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Mean value coordinates (P, V) of ``points`` (P, 2) inside the closed polygon (V, 2).

    ``w_k = (tan(a_{k-1} / 2) + tan(a_k / 2)) / |p_k - x|`` with ``a_k`` the signed angle at
    x between p_k and p_{k+1}, normalised to sum 1 (Floater 2003, eq. 3.1). Rows reproduce
    every affine function of the vertices exactly.
    """
    d = poly[None, :, :] - points[:, None, :]  # (P, V, 2)
    r = np.hypot(d[..., 0], d[..., 1])
    if np.any(r < 1e-12 * np.abs(poly).max()):
        raise ValueError("a dummy particle coincides with a surface node")
    dn = np.roll(d, -1, axis=1)
    rn = np.roll(r, -1, axis=1)
    cross = d[..., 0] * dn[..., 1] - d[..., 1] * dn[..., 0]
    dot = d[..., 0] * dn[..., 0] + d[..., 1] * dn[..., 1]
    # tan(a/2) = sin a / (1 + cos a) = cross / (r rn + dot)
    tan_half = cross / (r * rn + dot)
    w = (np.roll(tan_half, 1, axis=1) + tan_half) / r
    return w / w.sum(axis=1, keepdims=True)


def dummy_points(poly: np.ndarray, dx: float, origin, depth: float) -> np.ndarray:
    """Lattice points (spacing dx, cell-centred from ``origin``, as the fluid's) inside the
    closed polygon, no deeper than ``depth`` (m) below its boundary."""
    from ..setup import inside_polygon, lattice

    origin = np.asarray(origin, float)
    lo = origin + np.floor((poly.min(axis=0) - origin) / dx) * dx
    p = lattice(lo, poly.max(axis=0) + dx, dx)
    p = p[inside_polygon(p, poly)]
    if len(p) == 0:
        return p
    dist = segment_distance(p, poly, np.roll(poly, -1, axis=0))
    return p[(dist <= depth) & (dist > 1e-6 * dx)]


class DummySolids:
    """The closed surfaces of SETUP as dummy-particle solids (see the module docstring).

    Parameters
    ----------
    X, V : (nodes, 2) arrays
        All surface nodes of SETUP (m, m/s): the reference configuration.
    polygons : list of int arrays
        For each solid, its node indices in polygon order.
    dx : float
        Lattice spacing (m); the dummies' volume is dx^2.
    fluid : FluidParams
    origin : (2,) lattice origin (the fluid's: the domain's lower corner).
    mirror : bool
        No slip by the velocity at each dummy's mirror point (:func:`mirror_velocity`)
        instead of Adami's Shepard average at the dummy.
    midpoint_torque : bool
        Let the viscous reactions act at the midpoints of their dummy-fluid pairs instead of
        at the dummies (:func:`_interact`'s ``md``): a couple per body, spread over its nodes.
    """

    def __init__(
        self,
        X,
        V,
        polygons,
        dx: float,
        fluid: FluidParams,
        origin,
        mirror: bool = False,
        midpoint_torque: bool = False,
    ):
        X = np.asarray(X, float)
        V = np.asarray(V, float)
        self.fluid = fluid
        self.n_nodes = len(X)
        self.vol = dx * dx
        depth = fluid.support + 0.5 * dx
        rows, cols, vals, pts = [], [], [], []
        n = 0
        self.body_of = []
        for b, nodes in enumerate(polygons):
            nodes = np.asarray(nodes, np.int64)
            poly = X[nodes]
            p = dummy_points(poly, dx, origin, depth)
            if len(p) == 0:
                raise ValueError(
                    f"closed surface {b} holds no dummy particle (smaller than dx = {dx:.3g} m?)"
                )
            lam = mean_value_coordinates(p, poly)
            rows.append(np.repeat(np.arange(n, n + len(p)), len(nodes)))
            cols.append(np.tile(nodes, len(p)))
            vals.append(lam.ravel())
            pts.append(p)
            self.body_of.extend([b] * len(p))
            n += len(p)
        import scipy.sparse as sp

        self.n = n
        #: (dummies x nodes) mean value weights: x_d = L X
        self.L = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n, self.n_nodes),
        )
        self.LT = self.L.T.tocsr()
        self.x0 = np.concatenate(pts)
        self.xd = np.ascontiguousarray((self.L @ X).T)
        self.ud = np.ascontiguousarray((self.L @ V).T)
        self.ad = np.zeros((2, n))
        self._u_prev = self.ud.copy()
        self.active = np.zeros(n, np.bool_)
        self.pd = np.zeros(n)
        self.rhod = np.full(n, fluid.rho0)
        self.vvd = np.zeros((2, n))
        self.fd = np.zeros((2, n))
        self.fdp = np.zeros((2, n))  #: the pressure part of fd (N/m)
        self.cd = np.zeros((n, 2, 2))
        self.f = np.zeros((2, self.n_nodes))  #: nodal forces of the last call (2, nodes)
        self._cv = viscous_coefficient(fluid)
        self._eta2 = (fluid.eta_over_h * fluid.h) ** 2
        self._morris = fluid.viscosity == "morris"
        self._first = True
        # the surfaces as segments, for the mirror-point no-slip rule
        self._sx = np.array(X, float)  # a copy: set_state writes into it
        self._sv = np.array(V, float)
        self.mirror = bool(mirror)
        self._ws = np.zeros((2, n))  # nearest segment parameter and index (mirror rule)
        self.md = np.zeros(n)
        self.cmd = np.zeros((n, 2))
        self.midpoint_torque = bool(midpoint_torque)
        self._polys = [np.asarray(p_, np.int64) for p_ in polygons]
        self._sa = np.concatenate([np.asarray(p_, np.int64) for p_ in polygons])
        self._sb = np.concatenate([np.roll(np.asarray(p_, np.int64), -1) for p_ in polygons])
        self._sstart = np.cumsum([0] + [len(p_) for p_ in polygons]).astype(np.int64)
        self._body_of = np.asarray(self.body_of, np.int64)
        # per body: its dummies [d0, d1), its nodes and their mean value weights (dense,
        # dummies x nodes of that body only): the damping is block-diagonal by body, so its
        # cost is sum_b D_b N_b^2, not D N^2 over all bodies (20 fibres: 0.3 ms, not 1.5 s)
        counts = np.bincount(self._body_of, minlength=len(polygons))
        self._dstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._local = np.full(self.n_nodes, -1, np.int64)  # node -> index in its polygon
        self._Lb = []
        for b, nodes in enumerate(self._polys):
            self._local[nodes] = np.arange(len(nodes))
            d0, d1 = self._dstart[b], self._dstart[b + 1]
            self._Lb.append(self.L[d0:d1][:, nodes].toarray())

    def set_state(self, X, V, dt: float | None = None) -> None:
        """New node positions and velocities ((nodes, 2), m and m/s); ``dt`` (s) since the
        last state gives the dummies' acceleration (none on the first call)."""
        self.xd[...] = (self.L @ np.asarray(X, float)).T
        self._sx[...] = X
        self._sv[...] = V
        u = (self.L @ np.asarray(V, float)).T
        if dt is not None and dt > 0 and not self._first:
            self.ad[...] = (u - self._u_prev) / dt
        self._u_prev[...] = u
        self.ud[...] = u
        self._first = False

    def apply(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs) -> None:
        """Add the dummies' forces on the fluid to ``fw`` (2, N) and their density rates to
        ``drho``; store the nodal reactions in :attr:`f` (N/m). ``x, v, rho, pr2, m`` are the
        fluid's arrays in the cell order of ``cells``."""
        apply_dummies(self, x, v, rho, pr2, m, cells, fw, drho, gs, dvs)
        self.f[0] = self.LT @ self.fd[0]
        self.f[1] = self.LT @ self.fd[1]
        if self.midpoint_torque:
            for b, e in self._couple_arms():
                M = self.md[self._body_of == b].sum()
                self.f[0, self._polys[b]] += M * e[:, 0]
                self.f[1, self._polys[b]] += M * e[:, 1]

    def _couple_arms(self):
        """For each body b: (b, e) with e (nodes of b, 2) the nodal forces of a unit couple,
        e_k = z x (X_k - X_c) / sum_k |X_k - X_c|^2 (no net force, torque 1 about any
        point), at the current node positions."""
        for b, nodes in enumerate(self._polys):
            r = self._sx[nodes] - self._sx[nodes].mean(axis=0)
            yield b, np.stack([-r[:, 1], r[:, 0]], axis=1) / np.sum(r * r)

    def node_damping(self):
        """d f_nodes / d V_nodes of the last :meth:`apply` (the viscous reaction; N s/m^2) as
        a sparse (2 nodes, 2 nodes) CSR matrix, block-diagonal by body (a dummy's force
        depends only on its own body's nodes)."""
        import scipy.sparse as sp

        nn = self.n_nodes
        rows, cols, vals = [], [], []
        for b, nodes in enumerate(self._polys):
            d0, d1 = self._dstart[b], self._dstart[b + 1]
            D = self._body_damping(b, nodes, d0, d1)
            g = (2 * nodes[:, None] + np.arange(2)[None, :]).ravel()  # global rows/cols
            rows.append(np.repeat(g, len(g)))
            cols.append(np.tile(g, len(g)))
            vals.append(D.ravel())
        if not rows:
            return sp.csr_matrix((2 * nn, 2 * nn))
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(2 * nn, 2 * nn),
        )

    def _body_damping(self, b: int, nodes, d0: int, d1: int) -> np.ndarray:
        """Body ``b``'s block of :meth:`node_damping`, dense (2 N_b, 2 N_b), in the order of
        its polygon's nodes (x, y interleaved)."""
        L = self._Lb[b]
        nb = len(nodes)
        # the dummies' no-slip velocity follows u_d = L V (Adami), or with the mirror
        # rule the surface point's velocity u_s = S V
        S = L
        cd = self.cd[d0:d1]
        out = np.zeros((2 * nb, 2 * nb))
        if self.mirror:
            # S has two entries per row (the mirror point's segment ends): O(D_b N_b), in
            # one compiled loop, instead of four dense products of O(D_b N_b^2)
            t = self._ws[0, d0:d1]
            k = self._ws[1, d0:d1].astype(np.int64)
            ja, jb = self._local[self._sa[k]], self._local[self._sb[k]]
            _mirror_damping(L, cd, t, ja, jb, out)
        else:
            for a in range(2):
                for c in range(2):
                    out[a::2, c::2] = L.T @ (cd[:, a, c][:, None] * S)
        if self.midpoint_torque:
            r = self._sx[nodes] - self._sx[nodes].mean(axis=0)
            e = np.stack([-r[:, 1], r[:, 0]], axis=1) / np.sum(r * r)  # :meth:`_couple_arms`
            cmd = self.cmd[d0:d1]
            if self.mirror:  # cmd^T S with S's two entries per row
                G = np.array(
                    [
                        np.bincount(ja, cmd[:, c] * (1.0 - t), nb)
                        + np.bincount(jb, cmd[:, c] * t, nb)
                        for c in range(2)
                    ]
                )
            else:
                G = cmd.T @ S  # (2, N_b): d M_b / d V
            for a in range(2):
                for c in range(2):
                    out[a::2, c::2] += e[:, a][:, None] * G[c][None, :]
        return out

    def damping_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) int32 of the dfdv blocks that :meth:`damping_into` writes: every pair
        of nodes of the same solid, body by body, row-major in each polygon's node order."""
        if not self._polys:
            return np.zeros(0, np.int32), np.zeros(0, np.int32)
        rows = [np.repeat(nodes, len(nodes)) for nodes in self._polys]
        cols = [np.tile(nodes, len(nodes)) for nodes in self._polys]
        return np.concatenate(rows).astype(np.int32), np.concatenate(cols).astype(np.int32)

    def damping_into(self, out: np.ndarray, scale: float = 1.0, add: bool = False) -> None:
        """:meth:`node_damping` of the last :meth:`apply`, times ``scale``, as (K, 2, 2)
        blocks at the pattern of :meth:`damping_pattern`, written into (or with ``add``
        added to) ``out``: the time loop's form, without a sparse matrix or a new pattern
        per step (the same values as :func:`damping_blocks` of :meth:`node_damping`)."""
        k = 0
        for b, nodes in enumerate(self._polys):
            nb = len(nodes)
            D = self._body_damping(b, nodes, self._dstart[b], self._dstart[b + 1])
            blk = D.reshape(nb, 2, nb, 2).transpose(0, 2, 1, 3)
            seg = out[k : k + nb * nb].reshape(nb, nb, 2, 2)
            if add:
                seg += blk * scale
            else:
                np.multiply(blk, scale, out=seg)
            k += nb * nb

    def linearization(self, scale: float = 1.0):
        """dfdv blocks (rows, cols as int32, blocks (K, 2, 2)) of the last :meth:`apply`,
        multiplied by ``scale``: one block per pair of nodes of the same solid."""
        return damping_blocks(self.node_damping() * scale, self.n_nodes)

    def positions(self) -> np.ndarray:
        """Dummy positions (D, 2), m."""
        return self.xd.T.copy()


@njit(cache=True)
def _mirror_damping(L, cd, t, ja, jb, out) -> None:
    """out[2i+a, 2j+c] = sum_r L[r, i] cd[r, a, c] S[r, j] for the mirror rule's S, whose row
    r is 1 - t_r at node ja_r and t_r at node jb_r (``out`` zeroed by the caller)."""
    nd, nb = L.shape
    for r in range(nd):
        tr = t[r]
        a0 = 2 * ja[r]
        b0 = 2 * jb[r]
        for i in range(nb):
            w = L[r, i]
            if w == 0.0:
                continue
            for a in range(2):
                for c in range(2):
                    v = w * cd[r, a, c]
                    out[2 * i + a, a0 + c] += v * (1.0 - tr)
                    out[2 * i + a, b0 + c] += v * tr


def damping_blocks(D, nn: int):
    """A (2 nn, 2 nn) node damping matrix (dense or sparse) as dfdv blocks: (rows, cols
    int32, blocks (K, 2, 2)), the node pairs with a non-zero block, in row-major order."""
    import scipy.sparse as sp

    if not sp.issparse(D):
        blk = np.asarray(D).reshape(nn, 2, nn, 2).transpose(0, 2, 1, 3)
        r, c = np.nonzero(np.abs(blk).sum(axis=(2, 3)) > 0)
        return r.astype(np.int32), c.astype(np.int32), np.ascontiguousarray(blk[r, c])
    B = sp.bsr_matrix(D, blocksize=(2, 2))  # (2, 2) blocks in row-major order
    B.sum_duplicates()
    rows = np.repeat(np.arange(nn, dtype=np.int32), np.diff(B.indptr))
    keep = np.abs(B.data).sum(axis=(1, 2)) > 0
    return rows[keep], B.indices[keep].astype(np.int32), np.ascontiguousarray(B.data[keep])
