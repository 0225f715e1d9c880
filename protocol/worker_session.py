"""The worker role of a session: :class:`WorkerHandler` and :class:`WorkerSession`.

:class:`WorkerSession` runs a worker over a connected
:class:`~protocol.transport.WorkerSocket`: it owns the loop (HELLO, SETUP, STEP...,
BYE) and calls a :class:`WorkerHandler`, so that a fluid solver adds only its physics
(``setup``, ``prepare_step``, ``step``, ``snapshot``, ``checkpoint``). Every request is
checked against SETUP and the negotiated capabilities before the handler sees it.
"""

from __future__ import annotations

import time

import numpy as np

from . import states
from .codec import Msg
from .errors import CosimError, Interrupted, PeerError, ProtocolError, Rejected, SetupError
from .schema import (
    DEFAULT_HEARTBEAT_MS,
    DEFAULT_MAX_MESSAGE_BYTES,
    DEFAULT_TIMEOUT_MS,
    MAX_HEARTBEAT_MS,
    MIN_HEARTBEAT_MS,
    MIN_TIMEOUT_FACTOR,
    VERSION,
    ErrorCode,
)
from .session import Session, all_finite, error_code
from .transport import WorkerSocket, host_info

_LINEARIZATION = ("dfdv_rows", "dfdv_cols", "dfdv")


class WorkerHandler:
    """What a fluid solver implements to be a worker. Override the methods it supports.

    Every method runs in the worker's session thread. Raise :class:`SetupError` for a case the
    solver cannot build and :class:`SolverFailure` when the physics fails; both are reported
    to the server with their code and end the session.
    """

    name = "fsi-cosim worker"
    impl_version = "0"
    capabilities: tuple[str, ...] = ()

    def setup(self, msg: Msg) -> dict:
        """Build the model from SETUP; return READY fields (at least ``dt`` and ``dt_stable``)."""
        raise NotImplementedError

    def prepare_step(self) -> None:
        """Fluid-only first part of the next step; runs while the server integrates.

        SNAPSHOT and CHECKPOINT may arrive after it: they must describe the state at the end
        of the last completed step.
        """

    def step(self, msg: Msg) -> dict:
        """Finish the step with the surface state of STEP; return FORCES arrays (``f``; with
        ``dfdv_rows``, ``dfdv_cols``, ``dfdv`` when ``msg.get('linearization')``) and
        optionally timing fields under the key ``"fields"``."""
        raise NotImplementedError

    def save_step_start(self, msg: Msg) -> None:
        """Capability ``rollback`` (SPEC 21): keep the fluid's state at the start of the step
        that the STEP ``msg`` begins (the end of the last completed one). Called before
        :meth:`prepare_step` of every new step; a worker copies into buffers it allocated
        once."""
        raise SetupError("rollback is not supported", ErrorCode.UNSUPPORTED)

    def restore_step_start(self, msg: Msg) -> None:
        """Capability ``rollback``: put the fluid back into the state kept by the last
        :meth:`save_step_start`; ``msg`` is the STEP with ``redo`` (:meth:`prepare_step`
        and :meth:`step` follow, with its surface state)."""
        raise SetupError("rollback is not supported", ErrorCode.UNSUPPORTED)

    def snapshot(self, msg: Msg) -> tuple[list[str], dict]:
        """Write a snapshot; return (files written, arrays to send when ``inline``)."""
        raise SetupError("snapshots are not supported", ErrorCode.UNSUPPORTED)

    def checkpoint(self, msg: Msg) -> tuple[str, int]:
        """Save the full state; return (reference for SETUP.restart, size in bytes)."""
        raise SetupError("checkpoints are not supported", ErrorCode.UNSUPPORTED)

    def close(self) -> None:
        """Flush outputs; called when the session ends, normally or not."""


class WorkerSession(Session):
    """Runs a worker over a connected :class:`WorkerSocket` until BYE or failure."""

    role = "worker"
    recv_table = states.WORKER_RECV
    send_table = states.WORKER_SEND

    def __init__(
        self,
        sock: WorkerSocket,
        handler: WorkerHandler,
        *,
        heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
        timeout_ms: int = DEFAULT_TIMEOUT_MS,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        overlap: bool = True,
    ):
        super().__init__()
        self.sock = sock
        self.handler = handler
        # overlap: the fluid-only part runs right after FORCES, while the server integrates
        # (the paper's scheme). Off: it runs when STEP arrives, so that a worker sharing few
        # cores with its server does not compete with the server's step.
        self.overlap = overlap
        self.proposal = {
            "heartbeat_ms": heartbeat_ms,
            "timeout_ms": timeout_ms,
            "max_message_bytes": max_message_bytes,
        }
        self.welcome: Msg | None = None
        self.setup_msg: Msg | None = None
        self.n_nodes = 0
        self.dim = 2
        self.steps_done = 0
        self.t_wait = 0.0  # wall times of the last step: waiting for STEP, fluid-only part
        self.t_fluid = 0.0
        self._caps = frozenset()  # the negotiated capabilities (from WELCOME)
        #: the STEP (step, t, dt) a ``redo`` may repeat: the last one answered in this
        #: session (SPEC 21), None before the first
        self._redoable: tuple | None = None

    @property
    def capabilities(self) -> list[str]:
        return list(self.welcome["capabilities"]) if self.welcome else []

    def run(self, connect_timeout_s: float | None = 60.0) -> None:
        """The whole session. Returns on an orderly BYE; raises CosimError otherwise."""
        self.chan = self.sock.channel()
        self.chan.early_heartbeats_out = True  # a HEARTBEAT before WELCOME is ILLEGAL_STATE
        try:
            self._run(connect_timeout_s)
        except KeyboardInterrupt:
            exc = Interrupted("keyboard interrupt")
            self.fail(exc)
            raise exc from None
        except Interrupted as exc:
            self.fail(exc)
            raise
        except CosimError:
            raise
        except Exception as exc:  # a defect of the session (not the handler's: see _call)
            raise self._internal(exc, "in the worker session") from exc
        finally:
            self.handler.close()
            self._abort()

    def _run(self, connect_timeout_s: float | None) -> None:
        h = self.handler
        fields = dict(
            self.proposal,
            name=h.name,
            impl_version=str(h.impl_version),
            capabilities=list(h.capabilities),
            **host_info(),
        )
        hello_seq = self._send("HELLO", fields)
        msg = self._expect(
            ("WELCOME", "REJECT"),
            connect_timeout_s,
            re=hello_seq,
            what=f"WELCOME from {self.sock.endpoint}",
        )
        if msg.type == "REJECT":
            raise Rejected(f"server rejected us: {msg['message']}", error_code(msg["code"]))
        self._check_welcome(msg)
        self.welcome = msg
        self._caps = frozenset(msg["capabilities"])
        self.chan.negotiated(
            msg["version"], msg["heartbeat_ms"], msg["timeout_ms"], msg["max_message_bytes"]
        )
        msg = self._expect(("SETUP",), None)
        self.setup_msg = msg
        self.n_nodes, self.dim = msg["x"].shape
        self._check_setup(msg)
        ready = dict(self._call(h.setup, msg))
        arrays = ready.pop("arrays", None)
        if msg["dt"] > 0 and ready.get("dt") != msg["dt"]:  # SPEC 8.1: READY echoes SETUP's dt
            err = CosimError(
                f"the worker's READY 'dt' {ready.get('dt')!r} differs from SETUP's {msg['dt']!r}",
                ErrorCode.INTERNAL,
            )
            self.fail(err)
            raise err
        if arrays and "linearization" not in self._caps:  # SPEC 9.3: only when negotiated
            arrays = {k: a for k, a in arrays.items() if k not in _LINEARIZATION}
        self.steps_done = int(ready.get("step", 0))
        self._send("READY", ready, arrays, re=msg.seq)
        prepare = True  # the fluid-only part runs once per step, after READY and each FORCES
        # with 'rollback' the next STEP may redo the last one: the fluid part waits for it
        rollback = "rollback" in self._caps
        while True:
            if prepare and self.overlap and not rollback:
                self._prepare()
                prepare = False
            t0 = time.perf_counter()
            msg = self._expect(("STEP", "SNAPSHOT", "CHECKPOINT", "BYE"), None)
            self.t_wait = time.perf_counter() - t0
            if rollback and msg.type == "STEP":  # SPEC 21: keep, or go back to, the start
                self._check_step(msg)
                self._call(h.restore_step_start if msg.get("redo") else h.save_step_start, msg)
            if prepare and msg.type == "STEP":  # not overlapped: the fluid part now
                self._prepare()
                prepare = False
            if msg.type == "BYE":
                self._answer_bye()
                code = msg.get("code", 0) or 0
                if code:
                    raise PeerError(f"server ended the session: {msg['reason']}", error_code(code))
                return
            if msg.type != "STEP":
                need = msg.type.lower()
                if need not in self.capabilities:
                    self._violation(
                        ProtocolError(
                            f"{msg.type} needs the '{need}' capability, which was not negotiated",
                            ErrorCode.UNSUPPORTED,
                            field="type",
                            seq=msg.seq,
                        )
                    )
            if msg.type == "STEP":
                self._reply_step(msg)
                prepare = True
            elif msg.type == "SNAPSHOT":
                files, arrays = self._call(h.snapshot, msg)
                self._send(
                    "SNAPSHOT_DATA",
                    {"index": msg["index"], "t": msg["t"], "files": list(files)},
                    arrays,
                    re=msg.seq,
                )
            else:
                ref, nbytes = self._call(h.checkpoint, msg)
                self._send(
                    "CHECKPOINT_DONE",
                    {"index": msg["index"], "ref": ref, "bytes": int(nbytes)},
                    re=msg.seq,
                )

    def _prepare(self) -> None:
        t0 = time.perf_counter()
        self._call(self.handler.prepare_step)
        self.t_fluid = time.perf_counter() - t0

    def _reply_step(self, msg: Msg) -> None:
        if "rollback" not in self._caps:  # (checked before the rollback otherwise)
            self._check_step(msg)
        t0 = time.perf_counter()
        out = dict(self._call(self.handler.step, msg))
        f = msg.fields
        step = f["step"]
        fields = {
            "step": step,
            "t": f["t"],
            "wall_wait_s": self.t_wait,
            "wall_fluid_s": self.t_fluid,
            "wall_fsi_s": time.perf_counter() - t0,
        }
        fields.update(out.pop("fields", {}))
        self._send("FORCES", fields, out, re=msg.seq)
        self.steps_done = step
        self._redoable = (step, f["t"], f["dt"])

    def _call(self, fn, *args):
        """Run handler code; a local failure is reported to the server, then re-raised (with
        the ``re_seq`` of the request the handler was answering, SPEC 11.1)."""
        try:
            return fn(*args)
        except CosimError as exc:
            if exc.seq is None and args and isinstance(args[0], Msg):
                exc.seq = args[0].seq
            self.fail(exc)
            raise
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            err = CosimError(
                f"{type(exc).__name__} in {getattr(fn, '__name__', fn)}: {exc}", ErrorCode.INTERNAL
            )
            self.fail(err)
            raise err from exc

    def _violation(self, exc: ProtocolError) -> None:
        self._report(exc)
        self._abort()
        raise exc

    def _check_welcome(self, msg: Msg) -> None:
        mine = set(self.handler.capabilities)
        extra = [c for c in msg["capabilities"] if c not in mine]
        problem = None
        if extra:
            problem = (
                "capabilities",
                f"WELCOME names capabilities {extra} that the worker did not offer",
            )
        elif msg["version"][0] != VERSION[0] or msg["version"][1] > VERSION[1]:
            problem = (
                "version",
                f"WELCOME version {msg['version']} is not one this worker "
                f"offered ({VERSION[0]}.0 to {VERSION[0]}.{VERSION[1]})",
            )
        elif not MIN_HEARTBEAT_MS <= msg["heartbeat_ms"] <= MAX_HEARTBEAT_MS:
            problem = (
                "heartbeat_ms",
                f"WELCOME heartbeat_ms {msg['heartbeat_ms']} is outside "
                f"[{MIN_HEARTBEAT_MS}, {MAX_HEARTBEAT_MS}]",
            )
        elif msg["timeout_ms"] < MIN_TIMEOUT_FACTOR * msg["heartbeat_ms"]:
            problem = (
                "timeout_ms",
                f"WELCOME timeout_ms {msg['timeout_ms']} is less than "
                f"{MIN_TIMEOUT_FACTOR} heartbeat intervals",
            )
        elif msg["max_message_bytes"] > self.proposal["max_message_bytes"]:
            problem = (
                "max_message_bytes",
                f"WELCOME max_message_bytes "
                f"{msg['max_message_bytes']} exceeds the worker's "
                f"{self.proposal['max_message_bytes']}",
            )
        if problem:
            self._violation(
                ProtocolError(problem[1], ErrorCode.BAD_FIELD, field=problem[0], seq=msg.seq)
            )

    def _check_setup(self, msg: Msg) -> None:
        n, d = self.n_nodes, self.dim
        if d != msg["dim"]:
            self._violation(
                ProtocolError(
                    f"SETUP array 'x' has D = {d}, field 'dim' is {msg['dim']}",
                    ErrorCode.BAD_SHAPE,
                    field="x",
                    seq=msg.seq,
                )
            )
        offs = msg["node_offsets"]
        if len(offs) != len(msg["surfaces"]) + 1 or (
            len(offs) and (offs[0] != 0 or offs[-1] != n or np.any(np.diff(offs) < 0))
        ):
            self._violation(
                ProtocolError(
                    f"SETUP array 'node_offsets' must hold {len(msg['surfaces']) + 1} "
                    f"non-decreasing entries from 0 to {n}",
                    ErrorCode.BAD_FIELD,
                    field="node_offsets",
                    seq=msg.seq,
                )
            )
        seg = msg["segments"]
        if seg.size and (seg.min() < 0 or seg.max() >= n):
            self._violation(
                ProtocolError(
                    f"SETUP array 'segments' has node indices outside [0, {n})",
                    ErrorCode.BAD_FIELD,
                    field="segments",
                    seq=msg.seq,
                )
            )
        self._check_segments(msg)
        if msg["substeps"] > 1 and "subcycling" not in self.capabilities:
            self._violation(
                ProtocolError(
                    "SETUP field 'substeps' > 1 needs 'subcycling'",
                    ErrorCode.UNSUPPORTED,
                    field="substeps",
                    seq=msg.seq,
                )
            )
        if "restart" in msg.fields and "checkpoint" not in self.capabilities:
            self._violation(
                ProtocolError(
                    "SETUP field 'restart' needs 'checkpoint', which was not negotiated",
                    ErrorCode.UNSUPPORTED,
                    field="restart",
                    seq=msg.seq,
                )
            )
        for k in ("x", "v"):
            if not all_finite(msg[k]):
                self._violation(
                    ProtocolError(
                        f"SETUP array '{k}' is not finite",
                        ErrorCode.BAD_FIELD,
                        field=k,
                        seq=msg.seq,
                    )
                )

    def _check_segments(self, msg: Msg) -> None:
        """SPEC 8.1 (1.1): a segment joins two different nodes of one surface, and every node
        of a closed surface ends exactly two of its segments (the closing one included)."""
        seg = np.asarray(msg["segments"], np.int64).reshape(-1, 2)
        offs = np.asarray(msg["node_offsets"], np.int64)
        problem = None
        if len(seg):
            surf = np.searchsorted(offs, seg, side="right") - 1  # the surface of each end
            if np.any(seg[:, 0] == seg[:, 1]):
                k = int(np.flatnonzero(seg[:, 0] == seg[:, 1])[0])
                problem = f"segment {k} joins node {int(seg[k, 0])} to itself"
            elif np.any(surf[:, 0] != surf[:, 1]):
                k = int(np.flatnonzero(surf[:, 0] != surf[:, 1])[0])
                problem = (
                    f"segment {k} joins nodes {int(seg[k, 0])} and {int(seg[k, 1])} "
                    "of two different surfaces"
                )
        if problem is None:
            ends = np.bincount(seg.ravel(), minlength=self.n_nodes)
            for k, s in enumerate(msg["surfaces"]):
                if isinstance(s, dict) and s.get("closed") is True:
                    lo, hi = int(offs[k]), int(offs[k + 1])
                    bad = np.flatnonzero(ends[lo:hi] != 2)
                    if len(bad):
                        i = lo + int(bad[0])
                        problem = (
                            f"node {i} of closed surface {k} ends {int(ends[i])} segments, "
                            "not 2 (a closed surface lists its closing segment too)"
                        )
                        break
        if problem is not None:
            self._violation(
                ProtocolError(
                    f"SETUP array 'segments': {problem}",
                    ErrorCode.BAD_FIELD,
                    field="segments",
                    seq=msg.seq,
                )
            )

    def _check_step(self, msg: Msg) -> None:
        f, arrays = msg.fields, msg.arrays
        x = arrays["x"]
        if x.shape != (self.n_nodes, self.dim):
            self._violation(
                ProtocolError(
                    f"STEP array 'x' has shape {list(x.shape)}, SETUP declared "
                    f"[{self.n_nodes}, {self.dim}]",
                    ErrorCode.BAD_SHAPE,
                    field="x",
                    seq=msg.seq,
                )
            )
        if f.get("redo"):
            self._check_redo(msg)
        elif f["step"] != self.steps_done + 1:
            self._violation(
                ProtocolError(
                    f"STEP field 'step' is {f['step']}, expected {self.steps_done + 1}",
                    ErrorCode.BAD_FIELD,
                    field="step",
                    seq=msg.seq,
                )
            )
        if f.get("linearization") and "linearization" not in self._caps:
            self._violation(
                ProtocolError(
                    "STEP asks for linearization, which was not negotiated",
                    ErrorCode.UNSUPPORTED,
                    field="linearization",
                    seq=msg.seq,
                )
            )
        for k in ("x", "v"):
            if not all_finite(arrays[k]):
                self._violation(
                    ProtocolError(
                        f"STEP array '{k}' is not finite", ErrorCode.BAD_FIELD, field=k, seq=msg.seq
                    )
                )

    def _check_redo(self, msg: Msg) -> None:
        """SPEC 21: a STEP with ``redo`` needs 'rollback' and repeats the last STEP answered
        in this session: the same ``step``, ``t`` and ``dt``."""
        if "rollback" not in self._caps:
            self._violation(
                ProtocolError(
                    "STEP asks for redo, which needs the 'rollback' capability (not negotiated)",
                    ErrorCode.UNSUPPORTED,
                    field="redo",
                    seq=msg.seq,
                )
            )
        if self._redoable is None:
            self._violation(
                ProtocolError(
                    f"STEP redo of step {msg['step']}, but no step was answered in this session",
                    ErrorCode.BAD_FIELD,
                    field="step",
                    seq=msg.seq,
                )
            )
        for name, want in zip(("step", "t", "dt"), self._redoable, strict=True):
            if msg[name] != want:
                self._violation(
                    ProtocolError(
                        f"STEP redo field '{name}' is {msg[name]!r}, the last answered STEP's "
                        f"is {want!r}",
                        ErrorCode.BAD_FIELD,
                        field=name,
                        seq=msg.seq,
                    )
                )
