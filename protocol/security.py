"""CURVE security of a link: the key folders, and when a peer must have them.

``mbs-server keygen DIR`` (:func:`keygen`) writes two folders of ZeroMQ certificates
(:mod:`zmq.auth` format; secret files mode 0600)::

    DIR/server/server.key_secret    the server's key pair      (give to the server only)
    DIR/server/server.key           its public key
    DIR/server/workers/worker.key   the worker keys the server accepts (one file each)
    DIR/worker/worker.key_secret    the worker's key pair      (give to the worker only)
    DIR/worker/worker.key           its public key
    DIR/worker/server.key           the server's public key, which the worker checks

The server takes ``--keys DIR/server`` (:func:`load_server_keys`), a worker ``--keys
DIR/worker`` (:func:`load_worker_keys`). A tcp:// endpoint whose host is not loopback
needs keys unless ``--insecure`` (:func:`check_keys_needed`); loopback, ipc:// and inproc://
links stay keyless by default.
SPEC.md, section "Security considerations".
"""

from __future__ import annotations

import ipaddress
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

import zmq
import zmq.auth

SERVER_SECRET = "server.key_secret"
SERVER_PUBLIC = "server.key"
WORKER_SECRET = "worker.key_secret"
WORKER_PUBLIC = "worker.key"
#: the folder, inside the server's key folder, of the worker public keys it accepts
WORKERS_DIR = "workers"
#: the option that gives a key folder
KEYS_OPTION = "--keys"
#: seconds a connection may take for its CURVE handshake (ZMQ_HANDSHAKE_IVL): what it holds
#: before it is authenticated is held at most this long
HANDSHAKE_S = 10
#: the ZAP domain of the server's socket (its authenticator answers for this domain only)
ZAP_DOMAIN = "fsi-cosim"


class KeyFileError(ValueError):
    """A key folder that cannot be used (missing, unreadable or malformed file)."""


@dataclass(frozen=True)
class ServerKeys:
    """The server's CURVE key pair and the public keys (z85) of the workers it accepts."""

    public: bytes
    secret: bytes
    workers: frozenset
    workers_dir: str


@dataclass(frozen=True)
class WorkerKeys:
    """A worker's CURVE key pair and the public key (z85) of the server it accepts."""

    public: bytes
    secret: bytes
    server: bytes


def has_curve() -> bool:
    return bool(zmq.has("curve"))


def keygen(folder) -> tuple[Path, Path]:
    """Write a server and a worker key folder under ``folder`` (layout in the module
    docstring); return their paths. Refuses (FileExistsError) to overwrite keys."""
    if not has_curve():
        raise OSError("this libzmq has no CURVE support (zmq.has('curve') is False)")
    root = Path(folder)
    server, worker = root / "server", root / "worker"
    for d in (server, worker):
        if d.exists() and any(d.iterdir()):
            raise FileExistsError(
                f"{d} exists and is not empty: keys are never overwritten; "
                "remove it or choose another folder"
            )
    old = os.umask(0o077)  # the secret files are never readable by others, not even briefly
    try:
        for d in (server / WORKERS_DIR, worker):
            d.mkdir(parents=True, exist_ok=True)
        zmq.auth.create_certificates(str(server), "server")
        zmq.auth.create_certificates(str(worker), "worker")
    finally:
        os.umask(old)
    for d, name in ((server, "server"), (worker, "worker")):
        os.chmod(d / f"{name}.key_secret", 0o600)
        os.chmod(d / f"{name}.key", 0o644)
    shutil.copyfile(worker / WORKER_PUBLIC, server / WORKERS_DIR / WORKER_PUBLIC)
    shutil.copyfile(server / SERVER_PUBLIC, worker / SERVER_PUBLIC)
    for p in (server / WORKERS_DIR / WORKER_PUBLIC, worker / SERVER_PUBLIC):
        os.chmod(p, 0o644)
    os.chmod(server / WORKERS_DIR, 0o755)
    return server, worker


def _load(path: Path, secret: bool, what: str) -> tuple[bytes, bytes | None]:
    try:
        public, sec = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise KeyFileError(
            f"{what} {path}: cannot read it ({exc}); make keys with 'mbs-server keygen DIR'"
        ) from None
    if not public or len(public) != 40 or (secret and (not sec or len(sec) != 40)):
        raise KeyFileError(
            f"{what} {path}: not a CURVE certificate" + (" with a secret key" if secret else "")
        )
    return public, sec


def load_server_keys(folder) -> ServerKeys:
    """The server's keys from ``folder`` (``server.key_secret``, ``workers/*.key``)."""
    root = Path(folder)
    if not root.is_dir():
        raise KeyFileError(
            f"key folder {root} does not exist; make keys with 'mbs-server keygen DIR'"
        )
    public, secret = _load(root / SERVER_SECRET, True, "server key")
    wdir = root / WORKERS_DIR
    workers = set()
    if wdir.is_dir():
        for p in sorted(wdir.glob("*.key")):
            workers.add(_load(p, False, "worker public key")[0])
    if not workers:
        raise KeyFileError(
            f"no worker public key (*.key) in {wdir}: the server would accept no worker"
        )
    return ServerKeys(public, secret, frozenset(workers), str(wdir))


def load_worker_keys(folder) -> WorkerKeys:
    """A worker's keys from ``folder`` (``worker.key_secret``, ``server.key``)."""
    root = Path(folder)
    if not root.is_dir():
        raise KeyFileError(
            f"key folder {root} does not exist; make keys with 'mbs-server keygen DIR'"
        )
    public, secret = _load(root / WORKER_SECRET, True, "worker key")
    server = _load(root / SERVER_PUBLIC, False, "server public key")[0]
    return WorkerKeys(public, secret, server)


def is_local(endpoint: str) -> bool:
    """Whether ``endpoint`` (as :func:`~protocol.transport.normalize_endpoint` writes it)
    stays on this host: ipc://, inproc://, or tcp:// on a loopback address or
    ``localhost``. ``*``, ``0.0.0.0`` and every other host are not."""
    if not endpoint.startswith("tcp://"):
        return True
    host = (urlsplit(endpoint).hostname or "").strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_keys_needed(endpoint: str, keys, insecure: bool, *, bind: bool) -> str | None:
    """Refuse (ValueError, one line naming the options) an endpoint off this host without
    keys, unless ``insecure``; return the warning to print for an insecure one (else None)."""
    if keys is not None or is_local(endpoint):
        return None
    verb = "binding" if bind else "connecting to"
    if not insecure:
        raise ValueError(
            f"{verb} {endpoint} (not loopback) needs CURVE keys: give "
            f"{KEYS_OPTION} DIR (made by 'mbs-server keygen DIR'), or "
            "--insecure to run unauthenticated"
        )
    return (
        f"WARNING: {verb} {endpoint} WITHOUT authentication or encryption (--insecure): "
        "anyone who reaches this port can join or impersonate the "
        + ("worker and read the whole case" if bind else "server")
    )


#: the handshake failures a monitor reports (a peer without keys, with a wrong key, or with a
#: key the server does not list)
HANDSHAKE_FAILED = (
    zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
    | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
    | zmq.EVENT_HANDSHAKE_FAILED_AUTH
)


#: the ZMTP protocol errors (a HANDSHAKE_FAILED_PROTOCOL event's value) worth a name
_ZMTP_ERRORS = {
    0x11000001: "cryptographic error: not the key pair the other side expects",
    0x11000002: "mechanism mismatch: one side has keys, the other not",
}


def handshake_failure(event: int, value: int, *, server: bool, secure: bool = True) -> str:
    """The one-line reason of a failed ZMTP handshake (a monitor's HANDSHAKE_FAILED event;
    ``secure``: this side has keys)."""
    if event == zmq.EVENT_HANDSHAKE_FAILED_AUTH:
        return (
            "the server refused this worker's key (it is not among the server's listed worker keys)"
            if not server
            else "refused a worker whose key is not listed"
        )
    detail = ""
    if event == zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL:
        detail = f"; {_ZMTP_ERRORS.get(value, f'ZMTP error 0x{value:x}')}"
    if server:
        return (
            "refused a connection that failed the security handshake (no keys, keys for "
            f"another server, or a peer that is no worker{detail})"
        )
    if not secure:
        return (
            "the ZeroMQ handshake with the server failed: it may require CURVE keys "
            f"(give {KEYS_OPTION}), or it is no server of this protocol{detail}"
        )
    return (
        "the security handshake with the server failed: the server has no keys, or its "
        f"key is not the one in this worker's key folder (server.key){detail}"
    )
