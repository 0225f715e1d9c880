"""Polygon geometry shared by the boundary models: distances to segments, orientation."""

from __future__ import annotations

import numpy as np


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (P,) of each point to the nearest of the segments a-b ((M, 2) each)."""
    e = b - a
    l2 = np.maximum((e * e).sum(axis=1), 1e-300)
    out = np.full(len(p), np.inf)
    for k in range(len(a)):
        w = p - a[k]
        s = np.clip(w @ e[k] / l2[k], 0.0, 1.0)
        out = np.minimum(out, np.hypot(w[:, 0] - s * e[k, 0], w[:, 1] - s * e[k, 1]))
    return out


def polygon_orientation(X: np.ndarray, poly: np.ndarray) -> float:
    """+1 for a counter-clockwise polygon (node indices ``poly`` into X), -1 for clockwise."""
    p = X[poly]
    q = np.roll(p, -1, axis=0)
    area = 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])
    return 1.0 if area >= 0 else -1.0
