"""Fake-server messages: what the MBS server would send a worker, built without a server.

Tests, benchmarks, validation drivers and the workers' warm-ups drive a worker class
directly (no server, no sockets) with these: a SETUP with one surface (:func:`setup_message`),
a STEP with its state (:func:`step_message`), and the state of a rigid circle turning at a
constant rate (:func:`circle`), the surface most of them use. Positions in m, velocities in
m/s, times in s.

This module sits below both workers: it imports only the wire protocol's message type.
"""

from __future__ import annotations

import numpy as np

from protocol.codec import Msg


def ring(n: int) -> np.ndarray:
    """Segments (n, 2) int32 of a closed polygon of the nodes 0..n-1 in order."""
    return np.stack([np.arange(n), (np.arange(n) + 1) % n], 1).astype(np.int32)


def setup_message(
    fluid: dict,
    x0,
    v0,
    segments=None,
    closed: bool | None = None,
    dt: float = 0.0,
    substeps: int = 1,
    name: str = "s",
    body: str = "b",
) -> Msg:
    """A SETUP message with one surface of nodes ``x0``, velocities ``v0`` ((n, 2) each).

    ``segments`` (M, 2) node pairs; None: the closed polygon of the nodes in order
    (:func:`ring`). ``closed`` defaults to True for that polygon, else False.
    """
    x0 = np.asarray(x0, float)
    if segments is None:
        segments = ring(len(x0))
        closed = True if closed is None else closed
    return Msg(
        "SETUP",
        1,
        (1, 0),
        fields={
            "dim": 2,
            "t0": 0.0,
            "dt": dt,
            "substeps": substeps,
            "fluid": fluid,
            "surfaces": [{"name": name, "body": body, "closed": bool(closed)}],
        },
        arrays={
            "x": x0,
            "v": np.asarray(v0, float),
            "node_offsets": np.array([0, len(x0)], np.int64),
            "segments": np.asarray(segments, np.int32),
        },
    )


def step_message(step: int, t: float, dt: float, x, v, linearization: bool = False) -> Msg:
    """A STEP message: the surface state (x, v) at time t, asking with ``linearization`` for
    the force derivative dfdv too."""
    f = {"step": step, "t": t, "dt": dt}
    if linearization:
        f["linearization"] = True
    return Msg(
        "STEP",
        step + 1,
        (1, 0),
        fields=f,
        arrays={"x": np.asarray(x, float), "v": np.asarray(v, float)},
    )


def circle(centre, radius: float, omega: float, t: float, nodes: int = 64, vel=(0.0, 0.0)):
    """Nodes (nodes, 2) of a rigid circle about ``centre`` turned by omega t (rad/s times s),
    translating at ``vel``, and their velocities."""
    phi = 2 * np.pi * np.arange(nodes) / nodes + omega * t
    r = radius * np.stack([np.cos(phi), np.sin(phi)], 1)
    x = np.asarray(centre, float) + r
    v = np.asarray(vel, float) + omega * np.stack([-r[:, 1], r[:, 0]], 1)
    return x, v
