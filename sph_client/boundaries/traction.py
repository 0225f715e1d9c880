"""The viscous traction the Morris term does not pass on (``traction_correction``), and the
nodal forces of a sub-step without dummy solids (force fields plus this correction).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .common import polygon_orientation


@njit(cache=True)
def _traction_forces(V, a, b, coef, out):
    """Add F_ab = coef/2 e_z x (V_b - V_a) to both nodes of every segment a-b (into ``out``,
    (nodes, 2)): all first nodes, then all second nodes, as ``np.add.at`` twice would."""
    m = a.shape[0]
    for pas in range(2):
        for s in range(m):
            i = a[s]
            j = b[s]
            h = 0.5 * coef[s]
            k = i if pas == 0 else j
            out[k, 0] += h * -(V[j, 1] - V[i, 1])
            out[k, 1] += h * (V[j, 0] - V[i, 0])


@njit(cache=True)
def forces_and_dfdv(sf, mom, where, ta, tb, tcoef, V, f, blocks, lin, has_surf):
    """FORCES of one sub-step without dummy solids, in place: ``f`` (nodes, 2) the force
    fields' nodal forces ``sf`` (2, nodes) plus the traction correction's (segments ``ta`` -
    ``tb``, coefficients ``tcoef``, for the node velocities ``V``); with ``lin``, the force
    fields' dfdv scalars (``Surfaces.linearization_scalars`` of ``mom``) added into the
    merged ``blocks`` (holding the constant part) at ``where``. Every sum is taken in the
    order of ``SPHWorker.step``'s general path (and of ``np.bincount``)."""
    nn = f.shape[0]
    tr = np.zeros((nn, 2))
    _traction_forces(V, ta, tb, tcoef, tr)
    for i in range(nn):
        if has_surf:
            f[i, 0] = sf[0, i] + tr[i, 0]
            f[i, 1] = sf[1, i] + tr[i, 1]
        else:
            f[i, 0] = tr[i, 0]
            f[i, 1] = tr[i, 1]
    if lin and has_surf:
        ns = mom.shape[1]
        acc = np.zeros(blocks.shape[0])
        for part in range(4):  # -[p0 - 2 p1 + p2, p1 - p2, p1 - p2, p2]
            for s in range(ns):
                p0 = mom[0, s]
                p1 = mom[1, s]
                p2 = mom[2, s]
                if part == 0:
                    c = -(p0 - 2.0 * p1 + p2)
                elif part == 3:
                    c = -p2
                else:
                    c = -(p1 - p2)
                acc[where[part * ns + s]] += c
        for k in range(blocks.shape[0]):
            blocks[k, 0, 0] += acc[k]
            blocks[k, 1, 1] += acc[k]


class TractionCorrection:
    """The part of the viscous traction on closed surfaces that the Morris viscous term misses.

    Morris et al.'s (1997) term is the Laplacian ``mu lap v`` = ``div(mu grad v)``; its pair
    forces (and the force fields calibrated to it) pass to a surface the traction of the
    stress ``mu grad v``, while the Newtonian traction is that of ``mu (grad v + grad v^T)``.
    In the bulk the two give the same force (``div (grad v)^T = grad div v = 0``), at a
    surface they differ by ``t = mu (grad v)^T n``. On a no-slip surface moving with velocity
    u(s) (arc length s, unit tangent s^, outward normal n), incompressibility gives
    ``t = mu [(du/ds . n) s^ - (du/ds . s^) n]``, known from the surface motion alone. Over a
    straight segment a-b of a counter-clockwise polygon this integrates to

        F_ab = mu e_z x (u_b - u_a),      half on each node,

    independent of the segment's length. Its sum over a closed surface is zero (no net force,
    for any motion); its torque is -2 mu omega A for a rigid body turning at omega (area A):
    without it the torque on a cylinder turning in fluid at rest, 4 pi mu omega R^2, comes out
    half as large (measured here, and by the Taylor-Couette test). A fixed or translating body
    gets nothing. Open surfaces are not corrected.
    """

    def __init__(self, X, polygons, mu: float):
        X = np.asarray(X, float)
        a, b, sg = [], [], []
        for poly in polygons:
            poly = np.asarray(poly, np.int64)
            a.append(poly)
            b.append(np.roll(poly, -1))
            sg.append(np.full(len(poly), polygon_orientation(X, poly)))
        self.a = np.concatenate(a) if a else np.zeros(0, np.int64)
        self.b = np.concatenate(b) if b else np.zeros(0, np.int64)
        self.coef = mu * (np.concatenate(sg) if sg else np.zeros(0))
        self.n_nodes = len(X)

    def forces(self, V) -> np.ndarray:
        """Nodal forces (nodes, 2), N/m, for node velocities V (nodes, 2), m/s."""
        out = np.zeros((self.n_nodes, 2))
        _traction_forces(np.asarray(V, float), self.a, self.b, self.coef, out)
        return out

    def linearization(self):
        """dfdv blocks (rows, cols, (K, 2, 2)): d f / d V, constant (skew: no dissipation)."""
        J = np.array([[0.0, -1.0], [1.0, 0.0]])
        rows, cols, blocks = [], [], []
        for node in (self.a, self.b):
            for other, sgn in ((self.a, -1.0), (self.b, 1.0)):
                rows.append(node)
                cols.append(other)
                blocks.append(0.5 * sgn * self.coef[:, None, None] * J[None])
        return (
            np.concatenate(rows).astype(np.int32),
            np.concatenate(cols).astype(np.int32),
            np.concatenate(blocks),
        )
