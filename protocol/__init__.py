"""fsi-cosim protocol, version 1.0: the wire between an MBS server and a fluid worker.

See ``protocol/SPEC.md`` for the normative description. Public API:

- :mod:`protocol.schema`: message types, fields, arrays, error codes, state tables
- :mod:`protocol.codec`: :func:`encode`, :func:`decode`, :class:`Msg`
- :mod:`protocol.transport`: :class:`ServerSocket`, :class:`WorkerSocket`, :class:`Channel`
- :mod:`protocol.roles`: :class:`ServerSession`, :class:`WorkerSession`, :class:`WorkerHandler`
"""

from .codec import Msg, decode, encode
from .errors import (
    CosimError,
    PeerError,
    PeerGone,
    PeerTimeout,
    ProtocolError,
    Rejected,
    SetupError,
    SolverFailure,
)
from .roles import ServerSession, WorkerHandler, WorkerSession, run_worker
from .schema import DEFAULT_ENDPOINT, VERSION, ErrorCode
from .transport import ServerSocket, WorkerSocket

__all__ = [
    "DEFAULT_ENDPOINT", "VERSION", "CosimError", "ErrorCode", "Msg", "PeerError", "PeerGone",
    "PeerTimeout", "ProtocolError", "Rejected", "ServerSession", "ServerSocket", "SetupError",
    "SolverFailure", "WorkerHandler", "WorkerSession", "WorkerSocket", "decode", "encode",
    "run_worker",
]
