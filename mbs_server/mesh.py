"""Structured quadrilateral meshes for the plane-stress bodies: a rectangle and a disc.

Elements are Q4 (4 nodes, counter-clockwise) or Q9 (9 nodes in tensor order: node a + 3 b
sits at (xi, eta) = (a - 1, b - 1), a, b in 0..2). Meshes are unions of mapped blocks whose
shared nodes are merged.

Disc (O-grid)
    A central square of half-width a = R/2 with ``n`` x ``n`` elements, and four blocks of
    ``n`` x ``layers`` elements between each side of the square and a quarter of the circle,
    mapped by linear blending between the straight side and the arc. ``layers`` defaults to
    n/2 (rounded up), which makes the elements about R/n in size. 3 n^2 elements for the
    default; 4 n (Q4) or 8 n (Q9) nodes on the circle. The circle's nodes lie exactly on it;
    Q9 edges between them are parabolic arcs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

Q9_EDGES = ((0, 1, 2), (2, 5, 8), (8, 7, 6), (6, 3, 0))
Q4_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0))


@dataclass
class Mesh:
    """nodes (nn, 2) m; elements (ne, 4 or 9) node indices; named node sets (e.g. 'left')."""

    nodes: np.ndarray
    elements: np.ndarray
    sets: dict[str, np.ndarray] = field(default_factory=dict)
    kind: str = ""

    @property
    def order(self) -> int:
        return 1 if self.elements.shape[1] == 4 else 2

    def boundary_loop(self) -> np.ndarray:
        """Nodes of the outer boundary, counter-clockwise, each once (a closed polyline; Q9
        mid-edge nodes included). Raises if the boundary is not a single loop."""
        edges = Q4_EDGES if self.order == 1 else Q9_EDGES
        count: dict[tuple[int, int], int] = {}
        oriented = []
        for el in self.elements:
            for ed in edges:
                nodes = tuple(int(el[i]) for i in ed)
                key = (min(nodes[0], nodes[-1]), max(nodes[0], nodes[-1]))
                count[key] = count.get(key, 0) + 1
                oriented.append((key, nodes))
        nxt = {}
        for key, nodes in oriented:
            if count[key] == 1:
                nxt[nodes[0]] = nodes
        if not nxt:
            raise ValueError("mesh has no boundary")
        start = min(nxt)
        loop, cur = [], start
        for _ in range(len(nxt)):
            seg = nxt[cur]
            loop.extend(seg[:-1])
            cur = seg[-1]
            if cur == start:
                break
        if cur != start or len(loop) != sum(len(s) - 1 for s in nxt.values()):
            raise ValueError("mesh boundary is not a single closed loop")
        return np.array(loop, np.int64)


def _block(mapping: Callable, nu: int, nv: int, p: int):
    """Grid points of one mapped block and its elements in grid indices."""
    u = np.linspace(0.0, 1.0, nu * p + 1)
    v = np.linspace(0.0, 1.0, nv * p + 1)
    U, V = np.meshgrid(u, v, indexing="ij")
    P = mapping(U, V)  # (nu p + 1, nv p + 1, 2)
    # orientation: d/du x d/dv must be positive, or the elements would be inverted
    du = P[1, 0] - P[0, 0]
    dv = P[0, 1] - P[0, 0]
    if du[0] * dv[1] - du[1] * dv[0] < 0:
        P = P[::-1]
    idx = np.arange(P.shape[0] * P.shape[1]).reshape(P.shape[:2])
    els = []
    for i in range(nu):
        for j in range(nv):
            i0, j0 = i * p, j * p
            if p == 1:
                els.append([idx[i0, j0], idx[i0 + 1, j0], idx[i0 + 1, j0 + 1], idx[i0, j0 + 1]])
            else:
                els.append([idx[i0 + a, j0 + b] for b in range(3) for a in range(3)])
    return P.reshape(-1, 2), np.array(els, np.int64)


def _merge(blocks, scale: float) -> tuple[np.ndarray, np.ndarray]:
    pts = np.vstack([b[0] for b in blocks])
    offs = np.cumsum([0] + [len(b[0]) for b in blocks])
    key = np.round(pts / (1e-9 * scale)).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(first)  # keep nodes in order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    nodes = pts[first[order]]
    els = np.vstack([rank[inv[offs[k] + b[1]]] for k, b in enumerate(blocks)])
    return nodes, els


def _p(element: str) -> int:
    if element not in ("q4", "q9"):
        raise ValueError(f"element must be 'q4' or 'q9', got {element!r}")
    return 1 if element == "q4" else 2


def rectangle(
    origin: Sequence[float], size: Sequence[float], nx: int, ny: int, element: str = "q9"
) -> Mesh:
    """[x0, x0 + Lx] x [y0, y0 + Ly] with nx x ny elements; node sets left, right, bottom,
    top (m)."""
    x0, y0 = map(float, origin)
    lx, ly = map(float, size)
    if not (lx > 0 and ly > 0 and nx >= 1 and ny >= 1):
        raise ValueError("rectangle: size must be > 0 and nx, ny >= 1")
    p = _p(element)
    pts, els = _block(lambda U, V: np.stack([x0 + lx * U, y0 + ly * V], axis=-1), nx, ny, p)
    tol = 1e-9 * max(lx, ly)
    sets = {
        "left": np.nonzero(np.abs(pts[:, 0] - x0) < tol)[0],
        "right": np.nonzero(np.abs(pts[:, 0] - x0 - lx) < tol)[0],
        "bottom": np.nonzero(np.abs(pts[:, 1] - y0) < tol)[0],
        "top": np.nonzero(np.abs(pts[:, 1] - y0 - ly) < tol)[0],
    }
    return Mesh(pts, els, sets, kind="rectangle")


def disc(
    centre: Sequence[float],
    radius: float,
    n: int = 4,
    layers: int | None = None,
    element: str = "q9",
) -> Mesh:
    """O-grid disc mesh (module docstring): n elements per side of the inner square,
    ``layers`` radial element layers outside it. Node set 'boundary' (the circle)."""
    R = float(radius)
    if not R > 0 or n < 1:
        raise ValueError("disc: radius must be > 0 and n >= 1")
    m = layers if layers is not None else max(1, -(-n // 2))
    p = _p(element)
    a = 0.5 * R
    cx, cy = map(float, centre)

    def square(U, V):
        return np.stack([-a + 2 * a * U, -a + 2 * a * V], axis=-1)

    blocks = [_block(square, n, n, p)]
    for k in range(4):
        c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
        rot = np.array([[c, -s], [s, c]])

        def outer(U, V, rot=rot):
            side = np.stack([np.full_like(U, a), -a + 2 * a * U], axis=-1)
            phi = -np.pi / 4 + 0.5 * np.pi * U
            arc = R * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
            P = (1 - V)[..., None] * side + V[..., None] * arc
            return P @ rot.T

        blocks.append(_block(outer, n, m, p))
    nodes, els = _merge(blocks, R)
    r = np.linalg.norm(nodes, axis=1)
    sets = {"boundary": np.nonzero(np.abs(r - R) < 1e-9 * R)[0]}
    return Mesh(nodes + np.array([cx, cy]), els, sets, kind="disc")
