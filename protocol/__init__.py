"""fsi-cosim protocol, version 1.2: the wire between an MBS server and a fluid worker.

See ``protocol/SPEC.md`` for the normative description. Public API:

- :mod:`protocol.schema`: message types, fields, arrays, error codes; :mod:`protocol.states`:
  the state tables of both roles; :mod:`protocol.specgen`: SPEC.md's tables, schema.json
- :mod:`protocol.codec`: :func:`encode`, :func:`decode`, :class:`Msg`
- :mod:`protocol.transport`: :class:`ServerSocket`, :class:`WorkerSocket`;
  :mod:`protocol.channel`: :class:`Channel`, one session's message stream
- :mod:`protocol.session` (what both roles share), :mod:`protocol.server_session`
  (:class:`ServerSession`), :mod:`protocol.worker_session` (:class:`WorkerSession`,
  :class:`WorkerHandler`: the physics plugs in here)
- :mod:`protocol.process`: a peer as a program (exit statuses, signals, :func:`run_worker`);
  :mod:`protocol.worker_cli`: the command line of a worker program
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
from .process import run_worker
from .schema import DEFAULT_ENDPOINT, VERSION, ErrorCode
from .server_session import ServerSession
from .transport import ServerSocket, WorkerSocket
from .worker_session import WorkerHandler, WorkerSession

__all__ = [
    "DEFAULT_ENDPOINT",
    "VERSION",
    "CosimError",
    "ErrorCode",
    "Msg",
    "PeerError",
    "PeerGone",
    "PeerTimeout",
    "ProtocolError",
    "Rejected",
    "ServerSession",
    "ServerSocket",
    "SetupError",
    "SolverFailure",
    "WorkerHandler",
    "WorkerSession",
    "WorkerSocket",
    "decode",
    "encode",
    "run_worker",
]
