"""The server role of a session: :class:`ServerSession`, what a server drives.

A server (the MBS, the mock server, a conformance harness) calls
``accept() -> setup() -> step()... -> bye()`` on a bound
:class:`~protocol.transport.ServerSocket`; each reply is checked against the request it
answers (shapes declared by SETUP, finite forces, the linearisation when asked for).
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Iterable, Mapping

import numpy as np

from . import states
from .codec import Msg, encode, peek_header
from .errors import PeerTimeout, ProtocolError
from .schema import (
    DEFAULT_HEARTBEAT_MS,
    DEFAULT_MAX_MESSAGE_BYTES,
    DEFAULT_TIMEOUT_MS,
    VERSION,
    ErrorCode,
)
from .session import DEFAULT_SERVER_CAPABILITIES, Session, all_finite, negotiate
from .transport import ServerSocket

log = logging.getLogger("fsic.session")


class ServerSession(Session):
    """The server side of one session, over a bound :class:`ServerSocket`.

    Example
    -------
    >>> srv = ServerSocket("tcp://127.0.0.1:5555")              # doctest: +SKIP
    >>> s = ServerSession(srv, name="my-mbs")                    # doctest: +SKIP
    >>> hello = s.accept(timeout_s=60)                           # doctest: +SKIP
    >>> ready = s.setup(fields, arrays)                          # doctest: +SKIP
    >>> forces = s.step(1, dt, dt, x, v)                         # doctest: +SKIP
    >>> s.bye("run complete")                                    # doctest: +SKIP
    """

    role = "server"
    recv_table = states.SERVER_RECV
    send_table = states.SERVER_SEND

    def __init__(
        self,
        sock: ServerSocket,
        *,
        name: str = "fsi-cosim server",
        capabilities: Iterable[str] = DEFAULT_SERVER_CAPABILITIES,
        heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
        timeout_ms: int = DEFAULT_TIMEOUT_MS,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
    ):
        super().__init__()
        self.sock = sock
        self.name = name
        self.offer = {
            "version": list(VERSION),
            "heartbeat_ms": heartbeat_ms,
            "timeout_ms": timeout_ms,
            "max_message_bytes": max_message_bytes,
            "capabilities": list(capabilities),
        }
        self.session_id = uuid.uuid4().hex[:12]
        self.hello: Msg | None = None
        self.welcome: dict = {}
        self.n_nodes = 0
        self.dim = 2
        self.last_step = 0
        self.dt = 0.0  # READY's dt: the coupling step
        self._pending: tuple[str, int] | None = None  # (type, seq) of the open request

    @property
    def capabilities(self) -> list[str]:
        return self.welcome.get("capabilities", [])

    # -- handshake ----------------------------------------------------------------------------
    def accept(self, timeout_s: float | None = None) -> Msg:
        """Wait for a worker's HELLO and answer WELCOME; REJECT or ERROR others and go on.

        Raises PeerTimeout when no acceptable worker arrives within ``timeout_s``.
        """
        from .codec import decode  # local: the handshake decodes outside a channel

        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            got = self.sock.wait_first(left)
            if got is None:
                raise PeerTimeout(
                    f"no worker connected within {timeout_s:g} s "
                    f"(listening on {self.sock.endpoint})"
                )
            ident, frames = got
            try:
                msg = self._first(ident, frames, decode)
            except Exception as exc:  # a defect here must not end a listening server
                log.debug("internal error on a first message", exc_info=True)
                log.warning(
                    "could not handle a first message (%s: %s); still listening",
                    type(exc).__name__,
                    " ".join(str(exc).split())[:200],
                )
                try:
                    self._error_to(
                        ident,
                        ProtocolError(
                            f"{type(exc).__name__} while handling this message: {exc}",
                            ErrorCode.INTERNAL,
                        ),
                    )
                except Exception:  # (the ERROR itself could not be built or sent)
                    pass
                continue
            if msg is not None:
                break
        self.hello = msg
        self.chan = self.sock.channel(ident)
        self.chan.recv_seq = 1
        self.chan.stranger = self._stranger
        self.state = "HANDSHAKE"
        self._send(
            "WELCOME", dict(self.welcome, session=self.session_id, name=self.name), re=msg.seq
        )
        self.chan.negotiated(
            self.welcome["version"],
            self.welcome["heartbeat_ms"],
            self.welcome["timeout_ms"],
            self.welcome["max_message_bytes"],
        )
        return msg

    def _first(self, ident: bytes, frames: list, decode) -> Msg | None:
        """Check a connection's first message (SPEC section 11.4): the HELLO that starts a
        session, with :attr:`welcome` negotiated, or None once a failure is answered."""
        try:
            msg = decode(frames, self.sock.max_message_bytes)
        except ProtocolError as exc:
            if exc.code == ErrorCode.VERSION_MISMATCH:
                self._reject(ident, exc.code, exc.message)
            else:
                self._error_to(ident, exc)
            return None
        if msg.type == "HELLO" and msg.version[0] != VERSION[0]:
            self._reject(
                ident,
                ErrorCode.VERSION_MISMATCH,
                f"worker speaks protocol {msg.version[0]}.{msg.version[1]}, this "
                f"server {VERSION[0]}.{VERSION[1]}: major versions must match",
            )
            return None
        if msg.type != "HELLO" or msg.seq != 0:
            self._error_to(
                ident,
                ProtocolError(
                    f"first message must be HELLO with seq 0, got {msg.type} seq {msg.seq}",
                    ErrorCode.ILLEGAL_STATE if msg.type != "HELLO" else ErrorCode.BAD_SEQUENCE,
                    field="type" if msg.type != "HELLO" else "seq",
                    seq=msg.seq,
                ),
            )
            return None
        self.welcome = negotiate(self.offer, dict(msg.fields, version=list(msg.version)))
        return msg

    def _reject(self, ident: bytes, code: ErrorCode, message: str) -> None:
        frames = encode(
            "REJECT", 0, {"code": int(code), "message": message, "versions": [list(VERSION)]}, re=0
        )
        self.sock.send_to(ident, frames)

    def _error_to(self, ident: bytes, exc: ProtocolError) -> None:
        fields = {
            "code": int(exc.code),
            "name": exc.code.name,
            "message": exc.message,
            "fatal": exc.fatal,
        }
        if exc.field:
            fields["field"] = exc.field
        if exc.seq is not None:
            fields["re_seq"] = exc.seq
        self.sock.send_to(ident, encode("ERROR", 0, fields))

    def _stranger(self, ident: bytes, frames: list) -> None:
        h = peek_header(frames)
        if h is not None and h.get("type") == "HELLO":
            self._reject(ident, ErrorCode.BUSY, f"server is busy with session {self.session_id}")

    # -- set-up -------------------------------------------------------------------------------
    def setup(self, fields: Mapping, arrays: Mapping, timeout_s: float | None = None) -> Msg:
        """Send SETUP and wait for READY."""
        x = np.asarray(arrays["x"])
        self.n_nodes, self.dim = int(x.shape[0]), int(fields.get("dim", 2))
        if fields.get("substeps", 1) > 1 and "subcycling" not in self.capabilities:
            raise ValueError("substeps > 1 needs a worker with the 'subcycling' capability")
        if "restart" in fields and "checkpoint" not in self.capabilities:
            raise ValueError("SETUP 'restart' needs a worker with the 'checkpoint' capability")
        seq = self._send("SETUP", fields, arrays)
        ready = self._expect(("READY",), timeout_s, re=seq)
        self.last_step = int(ready.get("step", 0))
        self.dt = float(ready["dt"])
        try:
            dt = float(fields["dt"])
            if dt > 0 and ready["dt"] != dt:  # SPEC 8.1 (1.1): READY echoes SETUP's dt
                raise ProtocolError(
                    f"READY field 'dt' is {ready['dt']!r}, SETUP proposed {dt!r}: a worker "
                    "takes the server's step (or refuses it with BAD_SETUP)",
                    ErrorCode.BAD_FIELD,
                    field="dt",
                )
            if "f" in ready.arrays:
                self._check_nodal(ready, "READY")
            _check_linearization(ready, self.n_nodes, self.dim, required=False)
        except ProtocolError as exc:
            exc.seq = ready.seq
            self._report(exc)
            self._abort()
            raise
        if "restart" not in fields and self.last_step != 0:
            exc = ProtocolError(
                f"READY field 'step' is {self.last_step} but SETUP asked for a fresh start",
                ErrorCode.BAD_FIELD,
                field="step",
                seq=ready.seq,
            )
            self._report(exc)
            self._abort()
            raise exc
        return ready

    # -- stepping -----------------------------------------------------------------------------
    def send_step(
        self,
        step: int,
        t: float,
        dt: float,
        x: np.ndarray,
        v: np.ndarray,
        linearization: bool = False,
        redo: bool = False,
    ) -> int:
        """Send STEP (surface state at t_{n+1}); pair with :meth:`recv_forces`. With ``redo``
        (capability ``rollback``, SPEC 21) the worker first goes back to the start of the
        last answered step, which ``step``, ``t`` and ``dt`` must repeat.

        ``x`` and ``v`` must not be modified until :meth:`recv_forces` returns.
        """
        fields = {"step": int(step), "t": float(t), "dt": float(dt)}
        if linearization:
            if "linearization" not in self.capabilities:
                raise ValueError("worker did not offer the 'linearization' capability")
            fields["linearization"] = True
        if redo:
            if "rollback" not in self.capabilities:
                raise ValueError("worker did not offer the 'rollback' capability")
            if int(step) != self.last_step:
                raise ValueError(f"a redo repeats step {self.last_step}, not {step}")
            fields["redo"] = True
        seq = self._send("STEP", fields, {"x": x, "v": v})
        self._pending = ("STEP", seq, int(step), bool(linearization))
        return seq

    def recv_forces(self, timeout_s: float | None = None) -> Msg:
        """Wait for the FORCES answering the last STEP, and check it against that STEP."""
        _, seq, step, lin = self._pending
        msg = self._expect(("FORCES",), timeout_s, re=seq)
        self._pending = None
        try:
            self._check_forces(msg, step, lin)
        except ProtocolError as exc:
            exc.seq = msg.seq
            self._report(exc)
            self._abort()
            raise
        self.last_step = step
        return msg

    def step(
        self, step: int, t: float, dt: float, x, v, linearization: bool = False, redo: bool = False
    ) -> Msg:
        self.send_step(step, t, dt, x, v, linearization, redo)
        return self.recv_forces()

    def _check_forces(self, msg: Msg, step: int, lin: bool) -> None:
        if msg.fields["step"] != step:
            raise ProtocolError(
                f"FORCES field 'step' is {msg.fields['step']}, expected {step}",
                ErrorCode.BAD_FIELD,
                field="step",
            )
        self._check_nodal(msg, "FORCES")
        _check_linearization(msg, self.n_nodes, self.dim, required=lin)

    def _check_nodal(self, msg: Msg, what: str) -> None:
        f = msg.arrays["f"]
        if f.shape != (self.n_nodes, self.dim):
            raise ProtocolError(
                f"{what} array 'f' has shape {list(f.shape)}, SETUP declared "
                f"[{self.n_nodes}, {self.dim}]",
                ErrorCode.BAD_SHAPE,
                field="f",
            )
        if not all_finite(f):
            bad = int(np.flatnonzero(~np.isfinite(f).all(axis=1))[0])
            raise ProtocolError(
                f"{what} array 'f' is not finite at node {bad}", ErrorCode.BAD_FIELD, field="f"
            )

    # -- outputs ------------------------------------------------------------------------------
    def snapshot(
        self, index: int, step: int, t: float, inline: bool = False, timeout_s: float | None = None
    ) -> Msg:
        self._need("snapshot")
        seq = self._send(
            "SNAPSHOT", {"index": index, "step": step, "t": float(t), "inline": bool(inline)}
        )
        return self._expect(("SNAPSHOT_DATA",), timeout_s, re=seq)

    def checkpoint(self, index: int, step: int, t: float, timeout_s: float | None = None) -> Msg:
        self._need("checkpoint")
        seq = self._send("CHECKPOINT", {"index": index, "step": step, "t": float(t)})
        return self._expect(("CHECKPOINT_DONE",), timeout_s, re=seq)

    def _need(self, cap: str) -> None:
        if cap not in self.capabilities:
            raise ValueError(f"worker did not offer the '{cap}' capability")

    def close_socket(self) -> None:
        self.sock.close()


_LINEARIZATION = ("dfdv_rows", "dfdv_cols", "dfdv")


def _check_linearization(msg: Msg, n: int, d: int, required: bool) -> None:
    arrays = msg.arrays
    if not required and len(arrays) == 1 and "f" in arrays:  # the lock-step case: f alone
        return
    names = _LINEARIZATION
    have = [k in arrays for k in names]
    if not any(have):
        if required:
            raise ProtocolError(
                f"{msg.type} array 'dfdv' is missing (STEP asked for linearization)",
                ErrorCode.MISSING_FIELD,
                field="dfdv",
            )
        return
    if not all(have):
        missing = names[have.index(False)]
        raise ProtocolError(
            f"FORCES array '{missing}' is missing (dfdv needs all three arrays)",
            ErrorCode.MISSING_FIELD,
            field=missing,
        )
    blocks = msg["dfdv"]
    if blocks.shape[1:] != (d, d):
        raise ProtocolError(
            f"FORCES array 'dfdv' has shape {list(blocks.shape)}, expected [K, {d}, {d}]",
            ErrorCode.BAD_SHAPE,
            field="dfdv",
        )
    for k in names[:2]:
        idx = msg[k]
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ProtocolError(
                f"FORCES array '{k}' has node indices outside [0, {n})",
                ErrorCode.BAD_FIELD,
                field=k,
            )
    if not all_finite(blocks):
        raise ProtocolError("FORCES array 'dfdv' is not finite", ErrorCode.BAD_FIELD, field="dfdv")
