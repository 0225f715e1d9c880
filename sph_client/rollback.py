"""The SPH worker's step-start state, for FSIC 1.2's capability ``rollback`` (SPEC.md 21).

:class:`StepStart` keeps what a step of :class:`~sph_client.model.FluidModel` changes and the
next step reads: the particle state of the integrator (positions, velocities, rates,
densities, masses, ids and the transport shift sums, in their slot order), its clock, the
implicit viscous solver's last velocity change, the dummy solids' kinematic state and the
worker's surface state at t_n. :meth:`save` copies it into buffers allocated at the first
call (the arrays keep their shapes: no allocation in the time loop), :meth:`restore` copies it
back, so that a STEP with ``redo`` starts from exactly the state of the first try. It is
called only between steps (the integrator's first half not done: the worker session runs the
fluid part after STEP when ``rollback`` is negotiated).
"""

from __future__ import annotations

import numpy as np

#: the integrator's arrays that carry the state from one step to the next
_INTEGRATOR = ("x", "v", "a", "rho", "drho", "m", "ids", "gs")
#: the implicit viscous solver's (the last change enters the next drift and CG's guess)
_VISCOUS = ("dv", "v0")
#: the dummy solids' kinematic state (their acceleration is a difference of velocities)
_SOLIDS = ("xd", "ud", "ad", "_u_prev", "_sx", "_sv")


class StepStart:
    """The state at the start of the current coupling step of an SPH worker."""

    def __init__(self):
        self._buf: dict[tuple[str, str], np.ndarray] | None = None
        self._scalars: dict = {}

    def _parts(self, worker):
        m = worker.model
        it = m.integrator
        parts = [("it", it, _INTEGRATOR)]
        if it.viscous is not None:
            parts.append(("visc", it.viscous, _VISCOUS))
        if m.solids is not None:
            parts.append(("sol", m.solids, _SOLIDS))
        return parts

    def save(self, worker) -> None:
        it = worker.model.integrator
        if it._half_done:  # the fluid part of the next step is done: not a step's start
            raise RuntimeError("rollback state saved within a step")
        first = self._buf is None
        if first:
            self._buf = {}
        for tag, obj, names in self._parts(worker):
            for name in names:
                a = getattr(obj, name)
                if first:
                    self._buf[tag, name] = np.empty_like(a)
                self._buf[tag, name][...] = a
        s = self._scalars
        s["t"], s["steps"] = it.t, it.steps
        if worker.model.solids is not None:
            s["solids_first"] = worker.model.solids._first
        # the message arrays are read-only and stay valid while referenced: no copies
        s["X0"], s["V0"], s["step_done"] = worker.X0, worker.V0, worker.step_done

    def restore(self, worker) -> None:
        if self._buf is None:
            raise RuntimeError("rollback without a saved step start")
        it = worker.model.integrator
        for tag, obj, names in self._parts(worker):
            for name in names:
                getattr(obj, name)[...] = self._buf[tag, name]
        s = self._scalars
        it.t, it.steps, it._half_done = s["t"], s["steps"], False
        if worker.model.solids is not None:
            worker.model.solids._first = s["solids_first"]
        worker.X0, worker.V0, worker.step_done = s["X0"], s["V0"], s["step_done"]
        worker.t_fluid = 0.0
