"""The co-simulation driver: the paper's weakly coupled partitioned scheme (section 2.4).

Each coupling step the server integrates the multibody system implicitly with the fluid
forces of the last step, sends the surface node positions and velocities at t_{n+1} (STEP),
and receives the new nodal forces (FORCES). Meanwhile the worker has computed the fluid-only
part of its step, so both processes compute at once::

    server:  [MBS step n+1]--STEP-->[wait]          [MBS step n+2]--STEP-->
    worker:  [fluid part n+1]......[FSI n+1]-FORCES->[fluid part n+2].....[FSI n+2]

With ``coupling: linearized`` the worker's force linearisation d f / d v (the fluid's added
damping) enters the implicit step: f(v) = f_n + D (v - v_n), which keeps light and neutrally
buoyant bodies stable where the explicit scheme (``coupling: explicit``) is not.

With ``coupling: implicit`` (strong coupling, docs/coupling.md) every step is sub-iterated
until the interface residual is below ``solver.implicit.tol``: MBS step from the step's start
state with the forces f_k -> STEP (``redo`` from the second sub-iteration on: the worker goes
back to the step's start, capability ``rollback``, FSIC 1.2) -> FORCES f~_k -> residual ->
f_{k+1} from the acceleration (:mod:`mbs_server.coupling`). The worker's fluid part then
waits for STEP (no overlap).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import scipy.sparse as sp

from protocol.errors import CosimError, Interrupted
from protocol.schema import ErrorCode
from protocol.server_session import ServerSession
from protocol.session import KNOWN_CAPABILITIES

from . import restart
from .assembly import blocks_matrix
from .case import case_scales, check_steps
from .coupling import Residual, make_acceleration
from .integrator import ConvergenceError, GeneralizedAlpha, State, runaway_bounds
from .output import ResultsWriter
from .progress import STEP_S_INITIAL, Progress, RunSummary
from .restart import Checkpoint
from .schema import CaseError
from .surfaces import FluidLoad
from .system import System


def linearization_matrix(msg, n_nodes: int) -> sp.csr_matrix:
    """The FORCES blocks d f_i / d v_j as a (2N x 2N) sparse matrix (duplicates summed)."""
    return blocks_matrix(msg["dfdv_rows"], msg["dfdv_cols"], msg["dfdv"], n_nodes)


def fluid_load(system: System, f, msg, v_ref) -> FluidLoad:
    """The FluidLoad of a FORCES (or READY) message; its linearisation, when present, as
    blocks (small systems) or a sparse matrix (large ones)."""
    if msg is None or "dfdv" not in msg.arrays:
        return FluidLoad(f)
    if system.dense:
        blocks = (
            np.asarray(msg["dfdv_rows"]),
            np.asarray(msg["dfdv_cols"]),
            np.asarray(msg["dfdv"]),
        )
        return FluidLoad(f, v_ref=v_ref, blocks=blocks)
    return FluidLoad(f, linearization_matrix(msg, system.n_nodes), v_ref)


def saved_load(system: System, ck: Checkpoint) -> FluidLoad:
    """The fluid load a checkpoint kept (the forces of its step and their linearisation)."""
    if ck.lin is None:
        return FluidLoad(np.asarray(ck.f))
    msg = _Saved({k: ck.lin[k] for k in ("dfdv_rows", "dfdv_cols", "dfdv")})
    return fluid_load(system, np.asarray(ck.f), msg, np.asarray(ck.lin["v_ref"]))


class _Saved(dict):
    """A FORCES message's linearisation arrays as :func:`fluid_load` reads them."""

    @property
    def arrays(self):
        return self


def body_resultants(system: System, q: np.ndarray, f: np.ndarray) -> dict:
    """Fluid force (N/m) and torque about the current centre of mass (N m/m) on each body
    (rigid or flexible: :meth:`~mbs_server.bodies.Body.centre_of_mass`)."""
    out = {}
    x = system.surface_nodes(q) if system.n_nodes else np.zeros((0, 2))
    for s in system.surfaces:
        sl = slice(s.node_offset, s.node_offset + s.n_nodes)
        F = f[sl].sum(axis=0)
        b = s.body
        c = b.centre_of_mass(q[b.offset : b.offset + b.ndof])
        r = x[sl] - c
        T = float(np.sum(r[:, 0] * f[sl, 1] - r[:, 1] * f[sl, 0]))
        F0, T0 = out.get(s.body.name, (np.zeros(2), 0.0))
        out[s.body.name] = (F0 + F, T0 + T)
    return out


def fit_dt(end: float, dt: float) -> tuple[float, int, bool]:
    """The coupling step of a case with ``time.dt = dt`` that lands on ``end``: (step, number
    of steps, changed). A ``dt`` that divides ``end`` (to 1e-9 of a step) is kept; another is
    shortened to ``end / ceil(end / dt)``, never longer than the case asks (so no less
    stable), and the run ends on ``end`` instead of up to one step past it. The workers get
    that step in SETUP. CaseError where the steps exceed the limit."""
    n = check_steps(end, dt)
    if abs(n * dt - end) <= 1e-9 * dt:
        return dt, n, False
    return end / n, n, True


def step_length(n: int, n_steps: int, dt: float, t: float, end: float, fitted: bool) -> float:
    """The length of step ``n`` from time ``t``: ``dt``; the last one of a fitted run
    (:func:`fit_dt`) ``end - t``, so that it ends exactly on ``end`` (it differs from ``dt``
    by the round-off of the sum of the steps)."""
    return end - t if fitted and n == n_steps and end > t else dt


def server_capabilities(case: dict) -> list[str]:
    """What the server offers in WELCOME for ``case``: all it knows, less ``rollback`` unless
    the case couples implicitly (a worker that negotiated it gives up the overlap of its
    fluid part with the server's step, SPEC 21)."""
    implicit = case.get("solver", {}).get("coupling") == "implicit"
    return [c for c in KNOWN_CAPABILITIES if c != "rollback" or implicit]


class CoupledRun:
    """One coupled run of ``case`` over an accepted :class:`ServerSession`."""

    def __init__(
        self,
        case: dict,
        system: System,
        session: ServerSession,
        output: str,
        progress: Progress | None = None,
        resume: Checkpoint | None = None,
    ):
        self.case, self.sys, self.session = case, system, session
        self.output = output
        #: the checkpoint this run continues from (``mbs-server run --resume``), or None
        self.resume = resume
        self.progress = progress or Progress(case["time"]["end"], enabled=False)
        sv = case["solver"]
        self.linearized = sv["coupling"] == "linearized"
        self.implicit = sv["coupling"] == "implicit"
        #: the implicit scheme's residual and acceleration (None: explicit or linearized)
        self.residual = self.acc = None
        #: sub-iterations of the run's steps, and steps that hit max_iterations (accepted)
        self.iterations_total = self.unconverged = 0
        self._last_iterations = 1
        self.integ = GeneralizedAlpha(
            system,
            rho_inf=sv["rho_inf"],
            rtol=sv["rtol"],
            ctol=sv["ctol"],
            max_iter=sv["max_iter"],
            formulation=sv["formulation"],
        )
        self.integ.reuse_matrix = sv["matrix_reuse"]

    def setup_message(self) -> tuple[dict, dict]:
        s, case, ck = self.sys, self.case, self.resume
        q0, v0 = (s.q0(), s.v0()) if ck is None else (ck.q, ck.v)
        dt = case["time"]["dt"]
        if dt != "auto":
            dt = fit_dt(case["time"]["end"], float(dt))[0]
        fields = {
            "dim": 2,
            "t0": 0.0 if ck is None else ck.t,
            "dt": 0.0 if dt == "auto" else float(dt),
            "substeps": case["time"]["substeps"],
            "fluid": case["fluid"],
            "surfaces": [
                {"name": x.name, "body": x.body.name, "closed": x.closed} for x in s.surfaces
            ],
        }
        arrays = {
            "x": s.surface_nodes(q0) if s.n_nodes else np.zeros((0, 2)),
            "v": s.surface_velocities(q0, v0) if s.n_nodes else np.zeros((0, 2)),
            "node_offsets": s.node_offsets(),
            "segments": s.surface_segments(),
        }
        if ck is not None:  # the worker restores its half from its own checkpoint
            fields["restart"] = ck.worker_ref
        return fields, arrays

    def run(self) -> RunSummary:
        """The coupled loop: each step MBS step -> send STEP -> receive FORCES -> apply them
        -> record; snapshots, checkpoints, timing and progress around it."""
        s, sess = self.sys, self.session
        dt, n_steps, lin, ready, v0 = self._start()
        summary = self.summary = RunSummary(
            dt=dt, worker=sess.hello["name"], output=str(self.output)
        )
        ck = self.resume
        # a run that can be resumed marks its results as being written (restart.hold)
        self._lock = None
        if self.case["output"]["checkpoint_interval"] and "checkpoint" in sess.capabilities:
            try:
                self._lock = restart.hold(self.output)
            except restart.RestartError as exc:
                raise CosimError(str(exc), ErrorCode.BAD_SETUP) from None
        writer = self.writer = ResultsWriter(
            self.output,
            self.case,
            s,
            flush_every=self.case["output"]["flush_every"],
            meta=self._meta(dt, ready, lin),
            resume_step=None if ck is None else ck.step,
            resume_checkpoint=None if ck is None else ck.index,
        )
        sched = _Schedule(self.case["output"], sess.capabilities, dt)
        complete = False
        summary.step_s = np.zeros(min(n_steps, STEP_S_INITIAL))
        ck = self.resume
        if ck is None:
            # forces in the initial state, when the worker sends them with READY
            f = np.array(ready.arrays["f"]) if "f" in ready.arrays else np.zeros((s.n_nodes, 2))
            load = fluid_load(s, f, ready if lin else None, v0)
            s.fluid = load if s.n_nodes else None
            st = self.integ.initialize(0.0)  # consistent q''(0) includes the initial fluid force
            first = 1
        else:  # the state, load and schedule of the checkpoint: the run goes on as before
            f, load, st = ck.f, saved_load(s, ck), self.integ.state
            sched.restore(ck.schedule)
            first = ck.step + 1
            summary.steps, summary.t = ck.step, ck.t
        self.recorded = first - 1  # the last step written to the results file
        t_start = time.monotonic()
        try:
            if ck is None:
                writer.record(0, 0.0, st.q, st.v, st.lam, body_resultants(s, st.q, f), {})
            self._t_step = time.perf_counter()
            end, fitted = self.case["time"]["end"], self.fitted
            for n in range(first, n_steps + 1):
                self._snapshot_if_due(sched, n - 1, st.t)
                h = step_length(n, n_steps, dt, st.t, end, fitted)
                if self.implicit:  # sub-iterate the step to the interface's fixed point
                    st, x, v, f, msg, mbs_s, wait_s = self._implicit_step(n, h, f)
                else:
                    st, x, v, mbs_s = self._mbs_step(load, h)  # step, with the last forces
                    sess.send_step(n, st.t, h, x, v, linearization=lin)  # send
                    msg, wait_s = self._receive()  # receive
                    f = np.array(msg["f"])  # apply: the new forces act in the next step
                    self.iterations_total += 1
                load = fluid_load(s, f, msg if lin else None, v)
                self._record(n, n_steps, st, f, msg, mbs_s, wait_s)  # record
                self._checkpoint_if_due(sched, n, st, f, msg if lin else None, v)
                self._bookkeep(n, st.t)
            # the end state too, when it falls on the snapshot interval
            self._snapshot_if_due(sched, summary.steps, st.t)
            complete = True
        except KeyboardInterrupt:
            raise Interrupted("keyboard interrupt") from None
        except ConvergenceError:
            if summary.steps > self.recorded:  # the last good state, not yet in the file
                with np.errstate(all="ignore"):
                    writer.record(
                        summary.steps, st.t, st.q, st.v, st.lam, body_resultants(s, st.q, f), {}
                    )
            raise
        finally:
            self.progress.update(st.t, summary.steps, force=True)
            self.progress.done()
            summary.iterations = self.iterations_total
            summary.unconverged = self.unconverged
            steps_run = summary.steps - (first - 1)
            writer.final_attrs = {
                "iterations_total": int(self.iterations_total),
                "steps": int(steps_run),
                "unconverged_steps": int(self.unconverged),
            }
            writer.close(complete)
            restart.release(self._lock)
            summary.wall_s = time.monotonic() - t_start
            summary.final_q = {
                b.name: st.q[b.offset : b.offset + b.ndof].tolist() for b in s.bodies
            }
        return summary

    # -- the steps of the loop -----------------------------------------------------------------
    def _start(self):
        """SETUP/READY: (coupling step, number of steps, linearized?, READY, node velocities
        sent with SETUP); the runaway bounds set from the case's scales."""
        s, case, sess = self.sys, self.case, self.session
        if case["time"]["substeps"] > 1 and "subcycling" not in sess.capabilities:
            raise CosimError(
                f"case asks for time.substeps = {case['time']['substeps']} but "
                f"worker '{sess.hello['name']}' does not sub-cycle",
                ErrorCode.UNSUPPORTED,
            )
        if self.implicit:
            self._check_rollback()
        fields, arrays = self.setup_message()
        ready = sess.setup(fields, arrays)
        auto = case["time"]["dt"] == "auto"
        end = case["time"]["end"]
        try:
            if auto:  # the worker's fixed step: the run ends at its first multiple >= end
                dt = float(ready["dt"])
                n_steps = check_steps(end, dt, "time.end / READY.dt")
                self.fitted = False
            else:
                dt, n_steps, self.fitted = fit_dt(end, float(case["time"]["dt"]))
        except CaseError as exc:
            raise CosimError(str(exc), ErrorCode.BAD_SETUP) from None
        self.n_steps = n_steps
        for fe in s.force_elements:  # contact's default stiffness follows the step (READY)
            if hasattr(fe, "set_time_step") and fe.dt is None:
                fe.set_time_step(dt)
        ck = self.resume
        if ck is not None:
            self._check_resume(ck, ready, dt, n_steps)
            self.integ.state = State(
                ck.t, ck.q.copy(), ck.v.copy(), ck.qdd.copy(), ck.a.copy(), ck.lam.copy()
            )
            self.integ.steps, self.integ.newton_iterations = ck.step, ck.newton_iterations
        # a state beyond the case's scales is a divergence: named at the step it happens
        self.integ.bounds = runaway_bounds(s, *case_scales(case))
        lin = self.linearized and "linearization" in sess.capabilities and s.n_nodes > 0
        if self.implicit:
            cfg = case["solver"]["implicit"]
            self.residual = Residual(cfg["tol"], cfg["force_floor"])
            self.acc = make_acceleration(cfg)
        return dt, n_steps, lin, ready, arrays["v"]

    def _check_rollback(self) -> None:
        """``coupling: implicit`` needs a worker that negotiated ``rollback`` (FSIC 1.2); with
        another, one clear line (or ``solver.implicit.fallback``: linearized coupling)."""
        sess = self.session
        if "rollback" in sess.capabilities:
            return
        ver = ".".join(map(str, sess.welcome.get("version", [])))
        why = (
            f"worker '{sess.hello['name']}' (FSIC {ver}) does not offer 'rollback', which "
            "solver.coupling: implicit needs (FSIC 1.2)"
        )
        if self.case["solver"]["implicit"]["fallback"]:
            sys.stderr.write(f"mbs-server: warning: {why}; coupling linearized instead\n")
            self.implicit, self.linearized = False, True
            return
        raise CosimError(
            why + "; use solver.coupling: linearized, or set solver.implicit.fallback: true",
            ErrorCode.UNSUPPORTED,
        )

    def _check_resume(self, ck: Checkpoint, ready, dt: float, n_steps: int) -> None:
        """The restarted worker and the run's steps must be those of the checkpoint."""
        problems = []
        if int(ready.get("step", 0)) != ck.step:
            problems.append(f"the worker restarted at step {ready.get('step', 0)}, not {ck.step}")
        if dt != ck.dt or n_steps != ck.n_steps:
            problems.append(
                f"the run's step is {dt:.6g} s x {n_steps}, the checkpoint's {ck.dt:.6g} s x "
                f"{ck.n_steps}"
            )
        if self.session.hello["name"] != ck.worker_name:
            problems.append(
                f"worker {self.session.hello['name']!r} is not the checkpoint's {ck.worker_name!r}"
            )
        if problems:
            raise CosimError(
                f"{ck.path}: cannot resume: " + "; ".join(problems), ErrorCode.BAD_SETUP
            )

    def _meta(self, dt: float, ready, lin: bool) -> dict:
        sess = self.session
        return {
            "worker": sess.hello["name"],
            "dt": dt,
            "dt_stable": float(ready["dt_stable"]),
            "n_particles": int(ready.get("n_particles", 0)),
            "coupling": "implicit" if self.implicit else "linearized" if lin else "explicit",
            "protocol_version": ".".join(map(str, sess.welcome["version"])),
        }

    def _mbs_step(self, load: FluidLoad, dt: float):
        """One implicit MBS step with the fluid load of the last step: (state, surface node
        positions and velocities at t_{n+1}, its wall time)."""
        s = self.sys
        c0 = time.perf_counter()
        s.fluid = load if s.n_nodes else None
        st = self.integ.step(dt)
        x = s.surface_nodes(st.q) if s.n_nodes else np.zeros((0, 2))
        v = s.surface_velocities(st.q, st.v) if s.n_nodes else np.zeros((0, 2))
        return st, x, v, time.perf_counter() - c0

    def _implicit_step(self, n: int, h: float, f: np.ndarray):
        """Step ``n`` of length ``h`` sub-iterated to the interface's fixed point, from the
        last step's forces ``f``: (state, node positions and velocities, forces, the last
        FORCES, MBS and waiting wall times summed over the sub-iterations)."""
        s, sess, integ = self.sys, self.session, self.integ
        res, acc = self.residual, self.acc
        start, steps0 = integ.state, integ.steps  # the step's start (a step makes a new State)
        x_n = s.surface_nodes(start.q) if s.n_nodes else np.zeros((0, 2))
        res.start_step()
        acc.start_step()
        f_in, mbs_s, wait_s = np.array(f, float), 0.0, 0.0
        max_k = self.case["solver"]["implicit"]["max_iterations"]
        for k in range(1, max_k + 1):
            if k > 1:  # back to the step's start, on both sides
                integ.state, integ.steps = start, steps0
            st, x, v, dt_mbs = self._mbs_step(FluidLoad(f_in), h)  # server step with f_k
            sess.send_step(n, st.t, h, x, v, redo=k > 1)  # worker step from the same start
            msg, dt_wait = self._receive()
            mbs_s, wait_s = mbs_s + dt_mbs, wait_s + dt_wait
            f_out = np.array(msg["f"])  # f~_k = H(f_k)
            if res.update(f_in, f_out, x - x_n):
                break
            if k < max_k:
                f_in = acc.next(f_in, f_out)
        else:
            self._not_converged(n, st.t, max_k)
        acc.end_step()
        self.iterations_total += k
        self._last_iterations = k
        return st, x, v, f_out, msg, mbs_s, wait_s

    def _not_converged(self, n: int, t: float, max_k: int) -> None:
        """Step ``n`` did not converge in ``max_k`` sub-iterations: an error naming it, or
        (``on_max_iterations: warn``) one warning line for the first such step."""
        cfg, res = self.case["solver"]["implicit"], self.residual
        why = (
            f"step {n} at t = {t:.6e} s: implicit coupling did not converge in {max_k} "
            f"sub-iterations (force residual {res.force:.2e}, displacement residual "
            f"{res.displacement:.2e}, solver.implicit.tol {cfg['tol']:.2e}, acceleration "
            f"{cfg['acceleration']})"
        )
        if cfg["on_max_iterations"] == "error":
            raise CosimError(
                why + ": raise solver.implicit.max_iterations or tol, or try acceleration: iqn-ils",
                ErrorCode.SOLVER_FAILURE,
            )
        if not self.unconverged:
            sys.stderr.write(f"mbs-server: warning: {why}; accepted (on_max_iterations: warn)\n")
        self.unconverged += 1

    def _receive(self):
        """FORCES, and the time spent waiting for it."""
        w0 = time.perf_counter()
        msg = self.session.recv_forces()
        return msg, time.perf_counter() - w0

    def _record(self, n: int, n_steps: int, st, f, msg, mbs_s: float, wait_s: float) -> None:
        """The step's times into the summary; its state into the results file every
        ``output.every`` steps and at the last."""
        self.summary.mbs_s += mbs_s
        self.summary.wait_s += wait_s
        if n % self.case["output"]["every"] == 0 or n == n_steps:
            self.recorded = n
            self.writer.record(
                n,
                st.t,
                st.q,
                st.v,
                st.lam,
                body_resultants(self.sys, st.q, f),
                {
                    "mbs_s": mbs_s,
                    "wait_s": wait_s,
                    "worker_fluid_s": msg.get("wall_fluid_s", np.nan),
                    "worker_fsi_s": msg.get("wall_fsi_s", np.nan),
                },
                self._coupling_record(),
            )

    def _coupling_record(self):
        """(iterations, force residual, displacement residual) of the last step for the
        results file; None for the explicit schemes (one iteration)."""
        if not self.implicit:
            return None
        r = self.residual
        return self._last_iterations, r.force, r.displacement

    def _snapshot_if_due(self, sched: _Schedule, step: int, t: float) -> None:
        """A fluid snapshot of the state at ``t`` (after ``step`` steps), when due."""
        if sched.snapshot_due(t):
            rep = self.session.snapshot(sched.n_snap, step, t)
            self.writer.snapshot(sched.n_snap, step, t, list(rep["files"]))
            sched.snapshot_taken()

    def _checkpoint_if_due(self, sched: _Schedule, step: int, st, f, msg, v) -> None:
        """A coupled checkpoint after ``step``, when due: the worker's (CHECKPOINT), then the
        server's file with the worker's ``ref`` (:mod:`mbs_server.restart`), listed in the
        results file."""
        if not sched.checkpoint_due(st.t):
            return
        index = sched.n_ck
        rep = self.session.checkpoint(index, step, st.t)
        sched.checkpoint_taken()
        # a run resumed from here has no kept matrix factors: nor has this one after it
        self.integ.forget_matrix()
        lin = None
        if msg is not None and "dfdv" in msg.arrays:
            lin = {k: np.asarray(msg[k]) for k in ("dfdv_rows", "dfdv_cols", "dfdv")}
            lin["v_ref"] = np.asarray(v)
        ck = Checkpoint(
            index=index,
            step=step,
            t=st.t,
            dt=self.summary.dt,
            n_steps=self.n_steps,
            fitted=self.fitted,
            worker_ref=str(rep["ref"]),
            worker_name=self.session.hello["name"],
            case_text=self.case.get("_text", ""),
            q=st.q,
            v=st.v,
            qdd=st.qdd,
            a=st.a,
            lam=st.lam,
            f=f,
            lin=lin,
            schedule=sched.state(),
            newton_iterations=self.integ.newton_iterations,
        )
        path = restart.save(restart.checkpoint_dir(self.output) / f"mbs_{index:05d}.h5", ck)
        self.writer.checkpoint(index, step, st.t, str(path.resolve()))

    def _bookkeep(self, n: int, t: float) -> None:
        """Steps done, progress line and the wall time of the step (everything included)."""
        summary = self.summary
        summary.steps, summary.t = n, t
        self.progress.iterations = self.iterations_total if self.implicit else None
        self.progress.update(t, n)
        t_end = time.perf_counter()
        summary.add_step(n, t_end - self._t_step)
        self._t_step = t_end


class _Schedule:
    """When fluid snapshots (every ``output.snapshot_interval``, from t = 0) and checkpoints
    (every ``output.checkpoint_interval``) are due, for a worker that can take them."""

    def __init__(self, out: dict, capabilities, dt: float):
        self.snap_dt, self.ck_dt, self.dt = out["snapshot_interval"], out["checkpoint_interval"], dt
        self.next_snap = 0.0 if self.snap_dt else math.inf
        self.next_ck = self.ck_dt or math.inf
        self.n_snap = self.n_ck = 0
        self.can_snap = "snapshot" in capabilities
        self.can_ck = "checkpoint" in capabilities

    def snapshot_due(self, t: float) -> bool:
        # (a millionth of a step: the sum of the steps carries round-off)
        return self.next_snap <= t + 1e-6 * self.dt and self.can_snap

    def snapshot_taken(self) -> None:
        self.n_snap += 1
        self.next_snap += self.snap_dt

    def checkpoint_due(self, t: float) -> bool:
        return t >= self.next_ck - 1e-12 * self.dt and self.can_ck

    def checkpoint_taken(self) -> None:
        self.n_ck += 1
        self.next_ck += self.ck_dt

    def state(self) -> dict:
        """What a checkpoint keeps of the schedule (:meth:`restore` takes it back)."""
        return {
            "next_snap": float(self.next_snap),
            "n_snap": int(self.n_snap),
            "next_ck": float(self.next_ck),
            "n_ck": int(self.n_ck),
        }

    def restore(self, state: dict) -> None:
        self.next_snap, self.n_snap = float(state["next_snap"]), int(state["n_snap"])
        self.next_ck, self.n_ck = float(state["next_ck"]), int(state["n_ck"])


__all__ = ["CoupledRun", "Progress", "RunSummary", "CosimError"]
