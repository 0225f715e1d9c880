"""Sensors and runs: what a user records while the system is integrated to a time.

:func:`run` (also :meth:`System.run <mbs_server.system.System.run>`) steps the generalized-alpha
integrator to ``t_end`` and samples each sensor at the start, every ``every`` steps and at the
end, returning one array per sensor (a :class:`Recording`)::

    rec = system.run(2.0, 1e-3, sensors=[BodySensor(disc), EnergySensor(),
                                          PointSensor(beam, (beam.length, 0.0), name="tip")])
    rec["t"], rec["disc.q"], rec["energy"][:, 3], rec["tip"]

A sensor is any object with a ``name`` and ``sample(system, state) -> array``. Units: those
of what is sampled (m, rad, m/s, J; in 2D per unit depth where the system is).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .bodies import Body
from .integrator import GeneralizedAlpha, State


class BodySensor:
    """A body's coordinates ``"q"`` (rigid: x, y, theta in m, m, rad), velocities ``"v"``
    or centre of mass ``"com"`` (m)."""

    WHAT = ("q", "v", "com")

    def __init__(self, body: Body, what: str = "q", name: str | None = None):
        if what not in self.WHAT:
            raise ValueError(
                f"BodySensor: what must be one of {', '.join(self.WHAT)}, got {what!r}"
            )
        self.body, self.what = body, what
        self.name = name or f"{body.name}.{what}"

    def sample(self, system, st: State) -> np.ndarray:
        sl = slice(self.body.offset, self.body.offset + self.body.ndof)
        if self.what == "q":
            return st.q[sl].copy()
        if self.what == "v":
            return st.v[sl].copy()
        return self.body.centre_of_mass(st.q[sl])


class PointSensor:
    """World position ``"position"`` (m) or velocity ``"velocity"`` (m/s) of a material
    point of a body: a rigid body's point in its frame, a beam's (x along it, y across: the
    tip is (length, 0)), a plane-stress body's reference coordinates (a node)."""

    def __init__(
        self, body: Body, local: Sequence[float], what: str = "position", name: str | None = None
    ):
        if what not in ("position", "velocity"):
            raise ValueError(f"PointSensor: what must be position or velocity, got {what!r}")
        self.body, self.local, self.what = body, np.asarray(local, float), what
        self.name = name or f"{body.name}.{what}"

    def sample(self, system, st: State) -> np.ndarray:
        sl = slice(self.body.offset, self.body.offset + self.body.ndof)
        if self.what == "position":
            return np.asarray(self.body.point(st.q[sl], self.local), float).copy()
        return np.asarray(self.body.point_velocity(st.q[sl], st.v[sl], self.local), float).copy()


class EnergySensor:
    """[kinetic, strain, gravity, total] energy of the system (J, per depth J/m):
    :meth:`System.energy <mbs_server.system.System.energy>`."""

    COLUMNS = ("kinetic", "strain", "gravity", "total")

    def __init__(self, name: str = "energy"):
        self.name = name

    def sample(self, system, st: State) -> np.ndarray:
        e = system.energy(st.q, st.v)
        return np.array([e.kinetic, e.strain, e.gravity, e.total])


class Recording(dict):
    """``"t"`` (s) and one array per sensor, first axis the samples; ``integrator`` goes on
    from the last state (pass it to the next :func:`run` to continue)."""

    integrator: GeneralizedAlpha


def run(
    system,
    t_end: float,
    h: float,
    sensors: Sequence = (),
    integrator: GeneralizedAlpha | None = None,
    every: int = 1,
    **options,
) -> Recording:
    """Integrate ``system`` from its initial state (or from ``integrator``'s current state)
    to ``t_end`` (s) in steps of ``h`` (s); the last step lands on ``t_end`` to round-off
    (ceil((t_end - t) / h) steps of h). ``options`` go to :class:`GeneralizedAlpha`."""
    if not h > 0:
        raise ValueError(f"run: step h must be > 0, got {h}")
    if every < 1:
        raise ValueError(f"run: every must be >= 1, got {every}")
    names = [s.name for s in sensors]
    if len(set(names)) != len(names) or "t" in names:
        raise ValueError(f"run: sensor names must be unique and not 't': {names}")
    if integrator is None:
        integrator = GeneralizedAlpha(system, **options)
    elif options:
        raise ValueError("run: integrator options go with a new integrator only")
    st = integrator.state if integrator.state is not None else integrator.initialize(0.0)
    n = max(0, math.ceil((t_end - st.t) / h - 1e-9))
    ts, samples = [st.t], [[s.sample(system, st)] for s in sensors]
    for k in range(1, n + 1):
        st = integrator.step(h)
        if k % every == 0 or k == n:
            ts.append(st.t)
            for s, out in zip(sensors, samples, strict=True):
                out.append(s.sample(system, st))
    rec = Recording(t=np.array(ts))
    for s, out in zip(sensors, samples, strict=True):
        rec[s.name] = np.array(out)
    rec.integrator = integrator
    return rec
