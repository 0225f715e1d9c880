"""What the two protocol roles share (SPEC.md, "State machines"): the session base class.

:class:`Session` sends and receives over a :class:`~protocol.channel.Channel` under the state
tables of :mod:`protocol.states`: a message the table does not allow here is answered with
ERROR (code, message naming the field or value) and, being fatal, ends the session with an
exception whose ``str`` is a one-line reason. It also answers the peer's ERROR and BYE. The
roles themselves are :class:`~protocol.server_session.ServerSession` and
:class:`~protocol.worker_session.WorkerSession`; :func:`negotiate` holds the handshake's
rules and :func:`all_finite` the finiteness test both roles apply to arrays.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable, Iterable, Mapping

import numpy as np

from . import states
from .channel import Channel
from .codec import Msg
from .errors import CosimError, Interrupted, PeerError, PeerGone, PeerTimeout, ProtocolError
from .schema import MAX_HEARTBEAT_MS, MIN_HEARTBEAT_MS, MIN_TIMEOUT_FACTOR, VERSION, ErrorCode

log = logging.getLogger("fsic.session")

KNOWN_CAPABILITIES = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")
#: what a server offers unless told otherwise: ``rollback`` costs a worker the overlap of its
#: fluid part with the server's step, so a server offers it only when it sub-iterates
DEFAULT_SERVER_CAPABILITIES = tuple(c for c in KNOWN_CAPABILITIES if c != "rollback")
#: the minor version that introduced each capability after 1.0 (SPEC 6.5, 21): a session
#: negotiated at a lower minor does not use it, whatever the peers name
CAPABILITY_SINCE = {"rollback": 2}


def negotiate(server: Mapping, worker: Mapping) -> dict:
    """Negotiation rules of SPEC.md, section "Handshake": returns the WELCOME values.

    Major versions must match (checked before); the lower minor wins; the longer heartbeat
    interval and the longer time-out win, the time-out being at least MIN_TIMEOUT_FACTOR
    intervals; the smaller size limit wins; capabilities are those both sides name, less
    those newer than the negotiated minor (:data:`CAPABILITY_SINCE`).
    """
    minor = min(server["version"][1], worker["version"][1])
    hb = max(server["heartbeat_ms"], worker["heartbeat_ms"])
    hb = min(max(hb, MIN_HEARTBEAT_MS), MAX_HEARTBEAT_MS)
    timeout = max(server["timeout_ms"], worker["timeout_ms"], MIN_TIMEOUT_FACTOR * hb)
    return {
        "version": [VERSION[0], minor],
        "heartbeat_ms": int(hb),
        "timeout_ms": int(timeout),
        "max_message_bytes": int(min(server["max_message_bytes"], worker["max_message_bytes"])),
        "capabilities": [
            c
            for c in worker["capabilities"]
            if c in server["capabilities"] and CAPABILITY_SINCE.get(c, 0) <= minor
        ],
    }


class Session:
    """One session of either role: subclasses set ``role`` and the state tables they
    receive and send under (:mod:`protocol.states`)."""

    role = ""
    recv_table: dict = {}
    send_table: dict = {}

    def __init__(self):
        self.state = next(iter(self.recv_table))
        self.chan: Channel | None = None
        self.on_message: Callable[[Msg], None] | None = None

    # -- state checks -------------------------------------------------------------------------
    def _send(self, mtype: str, fields=None, arrays=None, re=None) -> int:
        """Send ``mtype`` if the state table allows it here, and take the transition."""
        table = self.send_table[self.state]
        if mtype not in table and mtype not in states.ANY_STATE_TYPES:
            raise RuntimeError(f"{self.role} may not send {mtype} in state {self.state}")
        seq = self.chan.send(mtype, fields, arrays, re=re)
        self.state = table.get(mtype, self.state)
        return seq

    def _expect(
        self, types: Iterable[str], timeout_s: float | None, re: int | None = None, what: str = ""
    ) -> Msg:
        """Receive the next message, which must be one of ``types`` (or BYE / ERROR)."""
        types = tuple(types)
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                msg = self.chan.recv(left)
            except ProtocolError as exc:
                self._report(exc)
                if exc.fatal:
                    self._abort()
                    raise
                continue
            except (PeerTimeout, PeerGone) as exc:
                if isinstance(exc, PeerTimeout):
                    self._report(exc)
                self._abort()
                raise
            except CosimError:
                raise
            except Exception as exc:  # a defect of the receive path, triggered by the peer
                raise self._internal(exc, "while receiving") from exc
            if msg is None:
                exc = PeerTimeout(f"no {what or '/'.join(types)} within {timeout_s:g} s")
                self._report(exc)
                self._abort()
                raise exc
            if self.on_message is not None:
                self.on_message(msg)
            if msg.type == "ERROR":
                if msg["fatal"]:
                    self._abort()
                    raise PeerError(
                        f"peer reports {msg['name']}: {msg['message']}",
                        error_code(msg["code"]),
                        field=msg.get("field"),
                    )
                log.warning("peer reports %s: %s", msg["name"], msg["message"])
                continue
            if msg.type == "BYE" and "BYE" not in types:
                self._answer_bye()
                code = msg.get("code", 0) or 0
                raise PeerError(
                    f"peer ended the session: {msg['reason']}",
                    error_code(code) if code else ErrorCode.PEER_GONE,
                )
            if msg.type not in types:
                legal = ", ".join(types)
                exc = ProtocolError(
                    f"{msg.type} is not legal in {self.role} state {self.state} (expected {legal})",
                    ErrorCode.ILLEGAL_STATE,
                    field="type",
                    seq=msg.seq,
                )
                self._report(exc)
                self._abort()
                raise exc
            if re is not None and msg.re != re:
                exc = ProtocolError(
                    f"{msg.type} has re = {msg.re}, expected {re} (the seq of the request)",
                    ErrorCode.BAD_SEQUENCE,
                    field="re",
                    seq=msg.seq,
                )
                self._report(exc)
                self._abort()
                raise exc
            self.state = self.recv_table[self.state].get(msg.type, self.state)
            return msg

    def _internal(self, exc: Exception, where: str) -> CosimError:
        """An unexpected exception while the session handles a message (a defect here, which
        the peer's message may have triggered): ERROR INTERNAL to the peer, the session
        ends; the returned error's ``str`` is one line (the traceback is logged at DEBUG)."""
        log.debug("internal error %s", where, exc_info=True)
        err = CosimError(f"{type(exc).__name__} {where}: {exc}", ErrorCode.INTERNAL)
        self._report(err)
        self._abort()
        return err

    def _report(self, exc: CosimError) -> None:
        """Send ERROR for ``exc`` (best effort: the peer may be gone)."""
        if self.chan is None or self.chan.closed:
            return
        fields = {
            "code": int(exc.code),
            "name": exc.code.name,
            "message": exc.message,
            "fatal": exc.fatal,
        }
        if exc.field:
            fields["field"] = str(exc.field)
        if exc.seq is not None:
            fields["re_seq"] = int(exc.seq)
        try:
            self.chan.send("ERROR", fields)
        except CosimError:
            pass

    def fail(self, exc: CosimError) -> None:
        """Tell the peer about a local fatal failure (solver, interrupt) and end the session."""
        if isinstance(exc, Interrupted):
            self.bye(f"interrupted: {exc.message}", code=int(exc.code), wait_s=0)
            return
        self._report(exc)
        self._abort()

    def _answer_bye(self) -> None:
        try:
            self.chan.send("BYE", {"reason": "acknowledged", "code": 0})
        except CosimError:
            pass
        self._abort()

    def bye(self, reason: str = "run complete", code: int = 0, wait_s: float = 5.0) -> None:
        """End the session: send BYE and wait (up to ``wait_s``) for the peer's BYE."""
        if self.chan is None or self.chan.closed:
            self.state = "CLOSED"
            return
        try:
            self.chan.send("BYE", {"reason": reason, "code": int(code)})
            self.state = "CLOSING"
            if wait_s > 0:
                deadline = time.monotonic() + wait_s
                while time.monotonic() < deadline:
                    msg = self.chan.recv(max(0.0, deadline - time.monotonic()))
                    if msg is None or msg.type == "BYE":
                        break
        except CosimError as exc:
            log.info("while closing: %s", exc)
        self._abort()

    def _abort(self) -> None:
        self.state = "CLOSED"
        if self.chan is not None:
            self.chan.close()


def error_code(c) -> ErrorCode:
    """The ErrorCode of a received code number (INTERNAL for one this side does not know)."""
    try:
        return ErrorCode(int(c))
    except (ValueError, TypeError):
        return ErrorCode.INTERNAL


_SMALL = 4096  # entries: below this the direct test costs less than the errstate switch


_NATIVE_F8 = "<f8" if sys.byteorder == "little" else ">f8"


def all_finite(a: np.ndarray) -> bool:
    """True when no entry is NaN or infinite. A sum is taken first (any NaN or inf makes the
    sum non-finite), and the exact test only when the sum is not finite (overflow or a bad
    value). Large arrays: one numpy pass, several times faster than
    ``np.isfinite(a).all()``. Small float64 arrays (most STEP and FORCES messages): Python's
    own sum over the buffer, which right after a compiled fluid step (cold caches) costs a
    fraction of a numpy call; other small arrays take the exact test directly."""
    if a.size < _SMALL:
        if a.dtype.str == _NATIVE_F8:
            try:
                if math.isfinite(sum(memoryview(a).cast("B").cast("d"))):
                    return True
            except TypeError:  # not C-contiguous
                pass
        return bool(np.isfinite(a).all())
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(a.sum()):
            return True
    return bool(np.isfinite(a).all())
