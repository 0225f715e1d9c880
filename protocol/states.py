"""The state machines of the two protocol roles (SPEC.md, "State machines").

For each role: state -> {message type: next state}, separately for the messages the role
receives and those it sends. The sessions (:mod:`protocol.session`) enforce them; SPEC.md's
state tables are generated from them (:mod:`protocol.specgen`).
"""

# For each role: state -> {message type: next state}, separately for messages the role
# receives and messages it sends. HEARTBEAT and ERROR (non-fatal) are legal in every state
# after the handshake started and do not change the state; a fatal ERROR, BYE and connection
# loss end the session (state CLOSED). They are therefore not listed per state.

SERVER_STATES = (
    "LISTENING",
    "HANDSHAKE",
    "SETUP",
    "STARTING",
    "IDLE",
    "STEPPING",
    "SNAPSHOTTING",
    "CHECKPOINTING",
    "CLOSING",
    "CLOSED",
)
WORKER_STATES = (
    "CONNECTING",
    "HANDSHAKE",
    "SETUP",
    "BUILDING",
    "IDLE",
    "WORKING",
    "CLOSING",
    "CLOSED",
)

# server: what it may receive in each state
SERVER_RECV = {
    "LISTENING": {"HELLO": "HANDSHAKE"},
    "HANDSHAKE": {},
    "SETUP": {},
    "STARTING": {"READY": "IDLE"},
    "IDLE": {},
    "STEPPING": {"FORCES": "IDLE"},
    "SNAPSHOTTING": {"SNAPSHOT_DATA": "IDLE"},
    "CHECKPOINTING": {"CHECKPOINT_DONE": "IDLE"},
    "CLOSING": {},
    "CLOSED": {},
}
# server: what it may send in each state
SERVER_SEND = {
    "LISTENING": {},
    "HANDSHAKE": {"WELCOME": "SETUP", "REJECT": "LISTENING"},
    "SETUP": {"SETUP": "STARTING"},
    "STARTING": {},
    "IDLE": {"STEP": "STEPPING", "SNAPSHOT": "SNAPSHOTTING", "CHECKPOINT": "CHECKPOINTING"},
    "STEPPING": {},
    "SNAPSHOTTING": {},
    "CHECKPOINTING": {},
    "CLOSING": {},
    "CLOSED": {},
}
WORKER_RECV = {
    "CONNECTING": {},
    "HANDSHAKE": {"WELCOME": "SETUP", "REJECT": "CLOSED"},
    "SETUP": {"SETUP": "BUILDING"},
    "BUILDING": {},
    "IDLE": {"STEP": "WORKING", "SNAPSHOT": "WORKING", "CHECKPOINT": "WORKING"},
    "WORKING": {},
    "CLOSING": {},
    "CLOSED": {},
}
WORKER_SEND = {
    "CONNECTING": {"HELLO": "HANDSHAKE"},
    "HANDSHAKE": {},
    "SETUP": {},
    "BUILDING": {"READY": "IDLE"},
    "IDLE": {},
    "WORKING": {"FORCES": "IDLE", "SNAPSHOT_DATA": "IDLE", "CHECKPOINT_DONE": "IDLE"},
    "CLOSING": {},
    "CLOSED": {},
}
ANY_STATE_TYPES = ("HEARTBEAT", "ERROR", "BYE")
