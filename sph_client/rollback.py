"""The SPH worker's redo state, for FSIC 1.2's capability ``rollback`` (SPEC.md 21).

A STEP with ``redo`` repeats the last coupling step with another surface state. The fluid's
first half of a step (:meth:`~sph_client.integrator.Integrator.first_half`: kick, drift,
sort, the fluid and static-wall rates, the density diffusion of the free surface; the bulk of
a step's cost) does not read the server's surfaces, so with one fluid sub-step per coupling
step (the usual case) :class:`StepStart` keeps the state *after* it:

* :meth:`StepStart.save` (the session's ``save_step_start``, a new step) arms the capture;
  :meth:`StepStart.after_first_half` (the worker's ``prepare_step``, right after the first
  half) copies what the second half and the worker's ``step`` write, and the next step's
  first half reads: the integrator's velocities, densities, rates, wall forces and shift
  sums (positions, masses, ids, the predictor and the cell list are the second half's
  inputs and stay as they are), the implicit viscous solver's last change (the solve's
  first guess, and the next drift's), the dummy solids' acceleration state, the wall
  dummies' reactions (the viscous solve adds to them), the clock and the worker's surface
  state at t_n;
* :meth:`StepStart.restore` (``restore_step_start``) copies them back and marks the first
  half done: ``prepare_step`` then does nothing and ``step`` runs the second half alone with
  the redo's surfaces, the same numbers in the same order as a first try with that state.

With n > 1 fluid sub-steps per coupling step only the first sub-step's first half is free of
the surfaces (the next ones start from states that depend on them): the whole step-start
state is kept before the first half, and a redo repeats the whole step.

Every buffer is allocated at the first capture, with the arrays' shapes (they keep them):
no allocation in the time loop.
"""

from __future__ import annotations

import time

import numpy as np

#: after the first half (n = 1): the integrator's arrays the second half writes
_HALF_INTEGRATOR = ("v", "rho", "a", "drho", "fw", "gs")
#: ... the implicit viscous solver's last velocity change (its guess and the next drift's)
_HALF_VISCOUS = ("dv",)
#: ... the dummy solids' acceleration state (set_state writes xd, ud, _sx, _sv whole)
_HALF_SOLIDS = ("ad", "_u_prev")
#: ... the wall dummies' reactions, to which the implicit viscous solve adds its own
_HALF_WALL_DUMMIES = ("fd", "cd", "md", "cmd", "force")

#: at the step's start (n > 1): the integrator's arrays that carry a state to the next step
_START_INTEGRATOR = ("x", "v", "a", "rho", "drho", "m", "ids", "gs")
#: ... the implicit viscous solver's (the last change enters the next drift and CG's guess)
_START_VISCOUS = ("dv", "v0")
#: ... the dummy solids' kinematic state (their acceleration is a difference of velocities)
_START_SOLIDS = ("xd", "ud", "ad", "_u_prev", "_sx", "_sv")


class StepStart:
    """What a redo of the current coupling step of an SPH worker starts from."""

    def __init__(self):
        self._buf: dict[tuple[str, str], np.ndarray] = {}
        self._scalars: dict = {}
        self._half: bool | None = None  # the kept state: after the first half, or the start
        self._armed = False  # a new step began: capture after its first half
        self._kept = False

    @staticmethod
    def _parts(worker, half: bool):
        m = worker.model
        it = m.integrator
        parts = [("it", it, _HALF_INTEGRATOR if half else _START_INTEGRATOR)]
        if it.viscous is not None:
            parts.append(("visc", it.viscous, _HALF_VISCOUS if half else _START_VISCOUS))
            if half and m.wall_dummies is not None:
                parts.append(("walls", m.wall_dummies, _HALF_WALL_DUMMIES))
        if m.solids is not None:
            parts.append(("sol", m.solids, _HALF_SOLIDS if half else _START_SOLIDS))
        return parts

    def _copy_in(self, worker, half: bool) -> None:
        if self._half is not half:  # the first capture (the kind never changes in a run)
            self._buf = {}
            self._half = half
        buf = self._buf
        for tag, obj, names in self._parts(worker, half):
            for name in names:
                a = getattr(obj, name)
                b = buf.get((tag, name))
                if b is None:
                    b = buf[tag, name] = np.empty_like(a)
                b[...] = a
        it = worker.model.integrator
        s = self._scalars
        s["t"], s["steps"] = it.t, it.steps
        if worker.model.solids is not None:
            s["solids_first"] = worker.model.solids._first
        # the message arrays are read-only and stay valid while referenced: no copies
        s["X0"], s["V0"], s["step_done"] = worker.X0, worker.V0, worker.step_done
        self._kept = True

    def save(self, worker) -> None:
        """A new coupling step begins (before the worker's ``prepare_step``)."""
        it = worker.model.integrator
        self._kept = False
        if worker.n_sub == 1:
            if it._half_done:  # its first half ran already: keep the state now
                self._armed = False
                self._copy_in(worker, True)
            else:
                self._armed = True
            return
        if it._half_done:  # the fluid part of the next step is done: not a step's start
            raise RuntimeError("rollback state saved within a step")
        self._armed = False
        self._copy_in(worker, False)

    def after_first_half(self, worker) -> None:
        """The worker's ``prepare_step`` ran the first half: keep its result when armed."""
        if self._armed:
            self._armed = False
            self._copy_in(worker, True)

    def restore(self, worker) -> None:
        """Back to the kept state: after the first half (``_half_done``), or the start."""
        if not self._kept:
            raise RuntimeError("rollback without a saved step start")
        t0 = time.perf_counter()
        half = bool(self._half)
        for tag, obj, names in self._parts(worker, half):
            for name in names:
                getattr(obj, name)[...] = self._buf[tag, name]
        it = worker.model.integrator
        s = self._scalars
        it.t, it.steps, it._half_done = s["t"], s["steps"], half
        if worker.model.solids is not None:
            worker.model.solids._first = s["solids_first"]
        worker.X0, worker.V0, worker.step_done = s["X0"], s["V0"], s["step_done"]
        # the redo's fluid-only part: this copy (a step-start restore runs it again)
        worker.t_fluid = time.perf_counter() - t0 if half else 0.0
