"""The machine-readable message schema of the fsi-cosim protocol.

This module is the single source of truth for protocol version 1: the message types, their
fields and arrays (with units), the limits and the error codes; the two roles' state
machines are in :mod:`protocol.states`. The codec (:mod:`protocol.codec`) validates against
it, and the tables in ``protocol/SPEC.md`` and ``protocol/schema.json`` are generated from it
(:mod:`protocol.specgen`: ``python -m protocol.specgen --markdown`` / ``--json``); a test
checks that the committed copies are up to date.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from enum import IntEnum

from .states import ANY_STATE_TYPES, SERVER_RECV, SERVER_SEND, WORKER_RECV, WORKER_SEND

PROTOCOL_NAME = "FSIC"
VERSION_MAJOR = 1
VERSION_MINOR = 2
VERSION = (VERSION_MAJOR, VERSION_MINOR)

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5555"
DEFAULT_PORT = 5555

# Limits (section "Size limits" of SPEC.md).
MAX_HEADER_BYTES = 1 << 20  # 1 MiB of msgpack header
DEFAULT_MAX_MESSAGE_BYTES = 1 << 30  # 1 GiB for header plus all array frames
MIN_MAX_MESSAGE_BYTES = 1 << 20  # a peer may not announce less than 1 MiB
MAX_ARRAYS = 32
MAX_NDIM = 4

# Heartbeat defaults, milliseconds (section "Heartbeats" of SPEC.md).
DEFAULT_HEARTBEAT_MS = 1000
DEFAULT_TIMEOUT_MS = 30000
MIN_HEARTBEAT_MS = 10
MAX_HEARTBEAT_MS = 60000
#: the longest peer time-out: a C int of milliseconds (24.8 days), what ZeroMQ's heartbeat
#: options hold
MAX_TIMEOUT_MS = 2**31 - 1
MIN_TIMEOUT_FACTOR = 3  # the peer time-out is at least 3 heartbeat intervals

# Little-endian dtypes allowed on the wire, numpy ``dtype.str`` spelling.
DTYPES = ("<f8", "<f4", "<i8", "<i4", "<u8", "<u4", "|u1", "|b1")


class ErrorCode(IntEnum):
    """Error codes carried by ERROR and REJECT messages (SPEC.md, "Error codes")."""

    BAD_FRAME = 400  # undecodable or truncated frame, header not a map
    MISSING_FIELD = 401  # a required header key, field or array is absent
    BAD_FIELD = 402  # a field has the wrong type or an out-of-range value
    BAD_DTYPE = 403  # an array dtype outside the whitelist or the schema
    BAD_SHAPE = 404  # shape vs byte length, or shape vs the schema
    BAD_SEQUENCE = 405  # sequence number out of order
    ILLEGAL_STATE = 406  # message type not legal in the receiver's state
    UNKNOWN_TYPE = 407  # message type not known to the receiver (not fatal)
    TOO_LARGE = 408  # message above the negotiated size limit
    VERSION_MISMATCH = 409  # protocol major versions differ
    BUSY = 410  # the server already has a worker
    TIMEOUT = 411  # peer silent past the negotiated time-out
    PEER_GONE = 412  # connection to the peer lost
    BAD_PROTOCOL = 413  # the header's protocol name is not FSIC
    BAD_SETUP = 420  # SETUP is well formed but the worker cannot build the case
    UNSUPPORTED = 421  # a requested capability or model is not implemented
    SOLVER_FAILURE = 500  # the physics failed (divergence, NaN, non-convergence)
    INTERNAL = 501  # an implementation error
    INTERRUPTED = 502  # the peer was stopped by its user (Ctrl-C, SIGTERM)


ERROR_DOCS = {
    ErrorCode.BAD_FRAME: (
        "Header frame is not valid msgpack, is truncated, is not a map, or has a map key "
        "twice or a key that is not a str."
    ),
    ErrorCode.MISSING_FIELD: "A required header key, field or array is absent.",
    ErrorCode.BAD_FIELD: "A header key or field has the wrong type or an illegal value.",
    ErrorCode.BAD_DTYPE: "An array dtype is not in the whitelist or not allowed for that array.",
    ErrorCode.BAD_SHAPE: "An array's shape disagrees with its byte length or with the schema.",
    ErrorCode.BAD_SEQUENCE: "A sequence number is not the one expected.",
    ErrorCode.ILLEGAL_STATE: "The message type is not legal in the receiver's current state.",
    ErrorCode.UNKNOWN_TYPE: "The message type is unknown to the receiver (not fatal).",
    ErrorCode.TOO_LARGE: "The message exceeds the negotiated size limit.",
    ErrorCode.VERSION_MISMATCH: "Protocol major versions differ.",
    ErrorCode.BUSY: "The server is already in a session with another worker.",
    ErrorCode.TIMEOUT: "The peer was silent for longer than the negotiated time-out.",
    ErrorCode.PEER_GONE: "The connection to the peer was lost.",
    ErrorCode.BAD_PROTOCOL: "The header's protocol name is not 'FSIC'.",
    ErrorCode.BAD_SETUP: "SETUP is well formed but describes a case the worker cannot build.",
    ErrorCode.UNSUPPORTED: "A requested capability or model is not implemented by the receiver.",
    ErrorCode.SOLVER_FAILURE: "The sender's solver failed (divergence, NaN, non-convergence).",
    ErrorCode.INTERNAL: "An implementation error in the sender.",
    ErrorCode.INTERRUPTED: "The sender was stopped by its user (SIGINT/SIGTERM).",
}

NON_FATAL_CODES = frozenset({ErrorCode.UNKNOWN_TYPE})


# --------------------------------------------------------------------------------------------
# Message specifications
# --------------------------------------------------------------------------------------------

#: field value types and the Python types that satisfy them (bool is not an int here)
FIELD_TYPES = {
    "int": (int,),
    "float": (float, int),
    "str": (str,),
    "bool": (bool,),
    "map": (dict,),
    "list": (list,),
    "version": (list,),
}


@dataclass(frozen=True)
class Field:
    """A scalar or structured header field of a message."""

    name: str
    type: str
    unit: str = "-"
    doc: str = ""
    required: bool = True
    minimum: float | None = None
    choices: tuple | None = None
    maximum: float | None = None  # inclusive
    exclusive: bool = False  # minimum is exclusive (value > minimum)
    items: str | None = None  # element type of a list field: "str", "map" or "version"


@dataclass(frozen=True)
class Array:
    """An array payload: described in the header, carried as one raw frame.

    ``shape`` uses symbols (e.g. ``"N"``) that must take the same value in every array of the
    message, and integers that must match exactly.
    """

    name: str
    dtypes: tuple[str, ...]
    shape: tuple
    unit: str = "-"
    doc: str = ""
    required: bool = True


@dataclass(frozen=True)
class Message:
    type: str
    sender: str  # "server", "worker" or "both"
    doc: str
    fields: tuple[Field, ...] = ()
    arrays: tuple[Array, ...] = ()
    reply_to: tuple[str, ...] = ()  # types this message answers (header key "re" applies)

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)


F8 = ("<f8",)
IDX = ("<i4", "<i8")

_caps_doc = (
    "capability names; known in 1.0: 'linearization' (FORCES may carry dfdv), "
    "'snapshot', 'checkpoint', 'subcycling'"
)

MESSAGES: dict[str, Message] = {}


def _msg(m: Message) -> None:
    MESSAGES[m.type] = m


_msg(
    Message(
        "HELLO",
        "worker",
        "First message of a session: the worker introduces itself and proposes timing.",
        fields=(
            Field("name", "str", doc="implementation name, e.g. 'fsi-cosim sph-worker'"),
            Field("impl_version", "str", doc="implementation version string", required=False),
            Field("capabilities", "list", doc=_caps_doc, items="str"),
            Field(
                "heartbeat_ms", "int", "ms", "proposed heartbeat interval", minimum=MIN_HEARTBEAT_MS
            ),
            Field(
                "timeout_ms",
                "int",
                "ms",
                "proposed peer time-out",
                minimum=MIN_HEARTBEAT_MS,
                maximum=MAX_TIMEOUT_MS,
            ),
            Field(
                "max_message_bytes",
                "int",
                "B",
                "largest message the worker accepts",
                minimum=MIN_MAX_MESSAGE_BYTES,
            ),
            Field("host", "str", doc="host name, for logs", required=False),
            Field("pid", "int", doc="process id, for logs", required=False),
        ),
    )
)
_msg(
    Message(
        "WELCOME",
        "server",
        "The server accepts the worker and states the negotiated session parameters.",
        fields=(
            Field("session", "str", doc="session identifier chosen by the server"),
            Field("version", "version", doc="negotiated [major, minor]"),
            Field(
                "capabilities",
                "list",
                doc="capabilities the server will use (a subset)",
                items="str",
            ),
            Field(
                "heartbeat_ms",
                "int",
                "ms",
                "negotiated heartbeat interval",
                minimum=MIN_HEARTBEAT_MS,
            ),
            Field(
                "timeout_ms",
                "int",
                "ms",
                "negotiated peer time-out",
                minimum=MIN_HEARTBEAT_MS,
                maximum=MAX_TIMEOUT_MS,
            ),
            Field(
                "max_message_bytes",
                "int",
                "B",
                "negotiated size limit, both directions",
                minimum=MIN_MAX_MESSAGE_BYTES,
            ),
            Field("name", "str", doc="server implementation name", required=False),
        ),
        reply_to=("HELLO",),
    )
)
_msg(
    Message(
        "REJECT",
        "server",
        "The server refuses the worker; the session ends.",
        fields=(
            Field("code", "int", doc="error code (VERSION_MISMATCH, BUSY, ...)"),
            Field("message", "str", doc="human-readable reason"),
            Field(
                "versions",
                "list",
                doc="[major, minor] pairs the server speaks",
                required=False,
                items="version",
            ),
        ),
        reply_to=("HELLO",),
    )
)
_msg(
    Message(
        "SETUP",
        "server",
        "Describes the fluid problem and the coupling surfaces; the worker builds its model.",
        fields=(
            Field("dim", "int", doc="spatial dimension; 2 in version 1.0", choices=(2,)),
            Field("t0", "float", "s", "initial time"),
            Field(
                "dt",
                "float",
                "s",
                "coupling step proposed by the server; 0 lets the worker choose",
                minimum=0.0,
            ),
            Field(
                "substeps",
                "int",
                doc="worker steps per coupling step (needs 'subcycling' if > 1)",
                minimum=1,
            ),
            Field("fluid", "map", doc="the fluid part of the case, interpreted by the worker"),
            Field(
                "surfaces",
                "list",
                doc="one map per surface: name (str), body (str), closed (bool); nodes of "
                "surface k are rows node_offsets[k]:node_offsets[k+1] of x and v",
                items="map",
            ),
            Field(
                "restart",
                "str",
                doc="checkpoint reference from CHECKPOINT_DONE to resume from (needs 'checkpoint')",
                required=False,
            ),
        ),
        arrays=(
            Array("x", F8, ("N", "D"), "m", "surface node positions at t0"),
            Array("v", F8, ("N", "D"), "m/s", "surface node velocities at t0"),
            Array("node_offsets", IDX, ("S1",), "-", "first node of each surface, and N last"),
            Array("segments", IDX, ("M", 2), "-", "node index pairs (global rows of x)"),
        ),
    )
)
_msg(
    Message(
        "READY",
        "worker",
        "The worker has built its model and is ready for the first STEP.",
        fields=(
            Field(
                "dt",
                "float",
                "s",
                "coupling step the worker will use: SETUP's dt when > 0, else its own",
                minimum=0.0,
                exclusive=True,
            ),
            Field(
                "dt_stable",
                "float",
                "s",
                "largest stable step of the worker's solver",
                minimum=0.0,
                exclusive=True,
            ),
            Field(
                "step",
                "int",
                doc="last completed step: 0, or the checkpoint's step after a restart",
                required=False,
                minimum=0,
            ),
            Field(
                "n_particles",
                "int",
                doc="fluid particles or cells (0 for a fluid without)",
                required=False,
            ),
            Field("info", "map", doc="free-form model summary", required=False),
        ),
        arrays=(
            Array(
                "f",
                F8,
                ("N", "D"),
                "N (per unit depth in 2D: N/m)",
                "fluid force on each surface node in the SETUP state (for the first step)",
                required=False,
            ),
            Array("dfdv_rows", IDX, ("K",), "-", "as in FORCES", required=False),
            Array("dfdv_cols", IDX, ("K",), "-", "as in FORCES", required=False),
            Array(
                "dfdv",
                F8,
                ("K", "D", "D"),
                "N s/m (per unit depth in 2D: N s/m^2)",
                "as in FORCES, at the SETUP state",
                required=False,
            ),
        ),
        reply_to=("SETUP",),
    )
)
_msg(
    Message(
        "STEP",
        "server",
        "Surface state at the end of the coupling step; the worker returns the forces.",
        fields=(
            Field("step", "int", doc="index of the step being completed, 1-based", minimum=1),
            Field("t", "float", "s", "time at the end of the step, t_{n+1}"),
            Field("dt", "float", "s", "length of this coupling step", minimum=0.0, exclusive=True),
            Field(
                "linearization",
                "bool",
                doc="ask for dfdv in the reply (needs 'linearization')",
                required=False,
            ),
            Field(
                "redo",
                "bool",
                doc="1.2: redo the last answered step from its start state with this surface "
                "state (needs 'rollback'; section 21)",
                required=False,
            ),
        ),
        arrays=(
            Array("x", F8, ("N", "D"), "m", "surface node positions at t_{n+1}"),
            Array("v", F8, ("N", "D"), "m/s", "surface node velocities at t_{n+1}"),
        ),
    )
)
_msg(
    Message(
        "FORCES",
        "worker",
        "Nodal fluid forces on the surfaces for the step; optionally their linearisation.",
        fields=(
            Field("step", "int", doc="the step answered", minimum=1),
            Field("t", "float", "s", "time the forces belong to (the STEP's t)"),
            Field("wall_fluid_s", "float", "s", "wall time of the fluid-only part", required=False),
            Field("wall_fsi_s", "float", "s", "wall time of the FSI part", required=False),
            Field("wall_wait_s", "float", "s", "wall time spent waiting for STEP", required=False),
        ),
        arrays=(
            Array(
                "f",
                F8,
                ("N", "D"),
                "N (per unit depth in 2D: N/m)",
                "force of the fluid on each surface node",
            ),
            Array(
                "dfdv_rows",
                IDX,
                ("K",),
                "-",
                "row node i of each linearisation block",
                required=False,
            ),
            Array(
                "dfdv_cols",
                IDX,
                ("K",),
                "-",
                "column node j of each linearisation block",
                required=False,
            ),
            Array(
                "dfdv",
                F8,
                ("K", "D", "D"),
                "N s/m (per unit depth in 2D: N s/m^2)",
                "block K: d f_i / d v_j (added damping); duplicates are summed",
                required=False,
            ),
        ),
        reply_to=("STEP",),
    )
)
_msg(
    Message(
        "SNAPSHOT",
        "server",
        "Ask the worker to write (and optionally send) a snapshot of its fluid fields.",
        fields=(
            Field("index", "int", doc="snapshot number, 0-based", minimum=0),
            Field("step", "int", doc="step the snapshot belongs to", minimum=0),
            Field("t", "float", "s", "time of the snapshot"),
            Field(
                "inline",
                "bool",
                doc="send the fields back as arrays in SNAPSHOT_DATA",
                required=False,
            ),
        ),
    )
)
_msg(
    Message(
        "SNAPSHOT_DATA",
        "worker",
        "Reply to SNAPSHOT: what was written, and the fields when inline was asked.",
        fields=(
            Field("index", "int", doc="the snapshot answered", minimum=0),
            Field("t", "float", "s", "time of the snapshot"),
            Field(
                "files",
                "list",
                doc="paths written on the worker's host (may be empty)",
                items="str",
            ),
        ),
        arrays=(
            Array("x", F8, ("P", "D"), "m", "particle positions", required=False),
            Array("v", F8, ("P", "D"), "m/s", "particle velocities", required=False),
            Array("rho", F8, ("P",), "kg/m^3", "particle densities", required=False),
            Array("p", F8, ("P",), "Pa", "particle pressures", required=False),
        ),
        reply_to=("SNAPSHOT",),
    )
)
_msg(
    Message(
        "CHECKPOINT",
        "server",
        "Ask the worker to save its complete state so that a run can be resumed.",
        fields=(
            Field("index", "int", doc="checkpoint number, 0-based", minimum=0),
            Field("step", "int", doc="last completed step", minimum=0),
            Field("t", "float", "s", "time of the checkpoint"),
        ),
    )
)
_msg(
    Message(
        "CHECKPOINT_DONE",
        "worker",
        "Reply to CHECKPOINT: where the state was saved.",
        fields=(
            Field("index", "int", doc="the checkpoint answered", minimum=0),
            Field("ref", "str", doc="reference to pass back in SETUP.restart (e.g. a path)"),
            Field("bytes", "int", "B", "size of the saved state", minimum=0),
        ),
        reply_to=("CHECKPOINT",),
    )
)
_msg(
    Message(
        "HEARTBEAT",
        "both",
        "Liveness signal, sent when the sender has sent nothing for one interval.",
    )
)
_msg(
    Message(
        "ERROR",
        "both",
        "Reports a problem with a received message or with the sender itself.",
        fields=(
            Field("code", "int", doc="error code, see the table of codes"),
            Field("name", "str", doc="symbolic name of the code, e.g. 'BAD_DTYPE'"),
            Field("message", "str", doc="one line naming the field or value at fault"),
            Field("fatal", "bool", doc="true: the sender ends the session after this"),
            Field("field", "str", doc="offending field or array, if any", required=False),
            Field(
                "re_seq",
                "int",
                doc="seq of the offending message, whenever it could be read",
                required=False,
            ),
        ),
    )
)
_msg(
    Message(
        "BYE",
        "both",
        "Orderly end of the session; the receiver answers BYE (if it has not sent one) and ends.",
        fields=(
            Field("reason", "str", doc="why the session ends, e.g. 'run complete'"),
            Field("code", "int", doc="0 for a normal end, else an error code", required=False),
        ),
    )
)


def message_spec(mtype: str) -> Message | None:
    return MESSAGES.get(mtype)


# Message types whose header and fields are frozen across major versions, so that peers of
# different majors can still tell each other so (HELLO -> REJECT VERSION_MISMATCH).
FROZEN_TYPES = ("HELLO", "REJECT")

# which request each reply answers (for the header key "re")
REPLIES = {m.type: m.reply_to for m in MESSAGES.values() if m.reply_to}


# --------------------------------------------------------------------------------------------
# The machine-readable schema (protocol/schema.json, ``mbs-server protocol --json``)
# --------------------------------------------------------------------------------------------


def as_dict() -> dict:
    """The whole schema as plain data: the messages, the error codes and the state tables."""
    return {
        "protocol": PROTOCOL_NAME,
        "version": list(VERSION),
        "dtypes": list(DTYPES),
        "limits": {
            "max_header_bytes": MAX_HEADER_BYTES,
            "default_max_message_bytes": DEFAULT_MAX_MESSAGE_BYTES,
            "min_max_message_bytes": MIN_MAX_MESSAGE_BYTES,
            "max_arrays": MAX_ARRAYS,
            "max_ndim": MAX_NDIM,
        },
        "heartbeat": {
            "default_heartbeat_ms": DEFAULT_HEARTBEAT_MS,
            "default_timeout_ms": DEFAULT_TIMEOUT_MS,
            "min_heartbeat_ms": MIN_HEARTBEAT_MS,
            "max_heartbeat_ms": MAX_HEARTBEAT_MS,
            "max_timeout_ms": MAX_TIMEOUT_MS,
            "min_timeout_factor": MIN_TIMEOUT_FACTOR,
        },
        "errors": {
            c.name: {"code": int(c), "doc": ERROR_DOCS[c], "fatal": c not in NON_FATAL_CODES}
            for c in ErrorCode
        },
        "messages": {k: asdict(m) for k, m in MESSAGES.items()},
        "states": {
            "server": {"recv": SERVER_RECV, "send": SERVER_SEND},
            "worker": {"recv": WORKER_RECV, "send": WORKER_SEND},
            "any_state": list(ANY_STATE_TYPES),
            "frozen_types": list(FROZEN_TYPES),
        },
    }


def to_json() -> str:
    return json.dumps(as_dict(), indent=1, sort_keys=False) + "\n"
