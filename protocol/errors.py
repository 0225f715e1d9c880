"""Exceptions of the protocol layer. Each carries an :class:`~protocol.schema.ErrorCode`."""

from __future__ import annotations

from .schema import NON_FATAL_CODES, ErrorCode


class CosimError(Exception):
    """Base class: something ended or endangers a co-simulation session.

    ``str(exc)`` is a single line fit for stderr: ``"<CODE_NAME>: <message>"``.
    """

    code: ErrorCode = ErrorCode.INTERNAL

    def __init__(
        self,
        message: str,
        code: ErrorCode | None = None,
        *,
        field: str | None = None,
        seq: int | None = None,
    ):
        if code is not None:
            self.code = ErrorCode(code)
        self.message = " ".join(str(message).split())  # one line
        self.field = field
        self.seq = seq
        super().__init__(self.message)

    @property
    def fatal(self) -> bool:
        return self.code not in NON_FATAL_CODES

    def __str__(self) -> str:
        return f"{self.code.name}: {self.message}"


class ProtocolError(CosimError):
    """A received message violates the protocol (bad frame, field, dtype, sequence, state)."""

    code = ErrorCode.BAD_FRAME


class PeerTimeout(CosimError):
    """The peer was silent for longer than the negotiated time-out."""

    code = ErrorCode.TIMEOUT


class PeerGone(CosimError):
    """The connection to the peer was lost (process killed, host down, socket closed)."""

    code = ErrorCode.PEER_GONE


class PeerError(CosimError):
    """The peer sent a fatal ERROR, or ended the session with BYE carrying a non-zero code."""


class Rejected(CosimError):
    """The server answered HELLO with REJECT."""

    code = ErrorCode.VERSION_MISMATCH


class SetupError(CosimError):
    """A worker cannot build the case described by SETUP (raise from a handler)."""

    code = ErrorCode.BAD_SETUP


class SolverFailure(CosimError):
    """A solver failed (divergence, non-finite values, Newton non-convergence)."""

    code = ErrorCode.SOLVER_FAILURE


class Interrupted(CosimError):
    """The local process was asked to stop (SIGINT or SIGTERM)."""

    code = ErrorCode.INTERRUPTED
