"""ZeroMQ transport: the two sockets, their endpoints and the CPUs of their I/O thread.

The server binds a ROUTER socket (:class:`ServerSocket`), the worker connects a DEALER
(:class:`WorkerSocket`) (SPEC.md, "Transport"). Each hands out the
:class:`~protocol.channel.Channel` of a session: the numbered message stream with its
heartbeats and dead-peer detection. This module also reads endpoints
(:func:`normalize_endpoint`) and CPU lists (:func:`parse_cpus`, for ``--cpus`` and
``--io-cpus``).
"""

from __future__ import annotations

import logging
import os
import socket as _socket
import time
from urllib.parse import urlsplit

import zmq
from zmq.utils.monitor import parse_monitor_message

from .channel import Channel, poll_ms, recv_bounded, strip_identity
from .schema import (
    DEFAULT_HEARTBEAT_MS,
    DEFAULT_MAX_MESSAGE_BYTES,
    DEFAULT_PORT,
    DEFAULT_TIMEOUT_MS,
)
from .security import HANDSHAKE_FAILED, HANDSHAKE_S, ZAP_DOMAIN, handshake_failure

log = logging.getLogger("fsic.transport")

_LINGER_MS = 2000
ZMTP_MIN_TIMEOUT_MS = 60000
_MAX_MSGSIZE = 2**63 - 1  # ZMQ_MAXMSGSIZE is an int64


def allowed_cpus() -> tuple[int, ...]:
    """The CPUs this process may run on (its affinity mask: a cgroup cpuset or taskset may
    allow fewer than the machine has, and their numbers need not be contiguous)."""
    if hasattr(os, "sched_getaffinity"):
        return tuple(sorted(os.sched_getaffinity(0)))
    return tuple(range(os.cpu_count() or 1))


#: the CPUs this process could use when it started: binding a thread later (``--cpus``)
#: narrows that thread's mask, not the CPUs another thread may be put on (``--io-cpus``)
_START_CPUS = allowed_cpus()


def format_cpus(cpus) -> str:
    """A CPU list as :func:`parse_cpus` reads it: '0-3,6' for (0, 1, 2, 3, 6)."""
    out, run = [], []
    for c in cpus:
        if run and c != run[-1] + 1:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
            run = []
        run.append(c)
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)


def parse_cpus(spec, allowed=None) -> tuple[int, ...]:
    """CPU numbers from a list such as ``"3"``, ``"0,2"``, ``"0-6"`` or ``"0,4-7"`` (or an
    iterable of ints), sorted and unique. ValueError names the list and the CPUs allowed
    (``allowed``, default: those this process could use when it started) when it is
    malformed, empty or names a CPU outside them."""
    allowed = tuple(_START_CPUS if allowed is None else allowed)
    top = max(allowed, default=0)
    cpus: set[int] = set()
    try:
        if isinstance(spec, str):
            for part in spec.replace(" ", "").split(","):
                lo, sep, hi = part.partition("-")
                a, b = int(lo), int(hi) if sep else int(lo)
                if a > b or a < 0:
                    raise ValueError
                cpus.update(range(a, min(b, top + 1) + 1))  # bounded: "0-99999999999"
        else:
            cpus.update(int(c) for c in spec)
    except (TypeError, ValueError):
        raise ValueError(f"CPU list {spec!r} is not of the form 0,2-3") from None
    if not cpus or not cpus <= set(allowed):
        raise ValueError(
            f"CPU list {spec!r} names CPUs this process may not use "
            f"(it may use {format_cpus(allowed)})"
        )
    return tuple(sorted(cpus))


def _context(context: zmq.Context | None, io_cpus, own: bool = False) -> tuple[zmq.Context, bool]:
    """The ZeroMQ context of a socket, and whether the socket owns it: with ``io_cpus`` a
    context of its own whose I/O thread runs on those CPUs (libzmq's
    ZMQ_THREAD_AFFINITY_CPU_ADD), so that receiving and sending does not preempt the
    computation on the others; otherwise the process's shared one (``own``: a new one, for a
    socket whose context holds its own authenticator). ValueError for a CPU list this process
    may not use (libzmq would abort the process when its thread cannot bind)."""
    if context is not None:
        return context, False
    if not io_cpus:
        return (zmq.Context(), True) if own else (zmq.Context.instance(), False)
    cpus = parse_cpus(io_cpus)
    ctx = zmq.Context()
    try:
        for c in cpus:
            ctx.set(zmq.THREAD_AFFINITY_CPU_ADD, c)
    except zmq.ZMQError as exc:
        ctx.term()
        raise OSError(
            f"cannot bind ZeroMQ's I/O thread to CPUs {format_cpus(cpus)}: {exc}"
        ) from None
    return ctx, True


def normalize_endpoint(addr: str, *, bind: bool = False) -> str:
    """Turn ``host``, ``host:port`` or a ZeroMQ endpoint into ``tcp://host:port``.

    ``bind=True`` allows ``*`` / ``0.0.0.0`` as host. Raises ValueError with a clear message.
    """
    a = addr.strip()
    if not a:
        raise ValueError("empty address")
    if a.startswith(("ipc://", "inproc://")):
        return a
    if "://" not in a:
        a = "tcp://" + a
    parts = urlsplit(a)
    if parts.scheme != "tcp":
        raise ValueError(f"address {addr!r}: only tcp://, ipc:// and inproc:// are supported")
    host = parts.hostname or ""
    if parts.netloc.startswith("*"):
        host = "*"
    if not host:
        raise ValueError(f"address {addr!r} has no host")
    if host == "*" and not bind:
        raise ValueError(f"address {addr!r}: '*' is only valid for --bind")
    port_str = parts.netloc.rsplit("]", 1)[-1].rpartition(":")[2] if ":" in parts.netloc else ""
    if port_str == "*" or port_str == "0":
        if not bind:
            raise ValueError(f"address {addr!r}: a wildcard port is only valid for --bind")
        port = "*"
    else:
        try:
            port = parts.port
        except ValueError:
            raise ValueError(f"address {addr!r} has an invalid port") from None
        port = DEFAULT_PORT if port is None else port
    if ":" in host and host != "*":
        host = f"[{host}]"
    return f"tcp://{host}:{port}"


def _set_common(sock: zmq.Socket, heartbeat_ms: int, timeout_ms: int, max_bytes: int) -> None:
    sock.linger = _LINGER_MS
    sock.sndhwm = 64
    sock.rcvhwm = 64
    # Transport-level backstops: ZMTP heartbeats (answered by libzmq's own I/O thread) drop a
    # connection whose peer host or process is gone; a frame over the local size limit drops
    # the connection before libzmq allocates it (no frame of a valid message can be larger:
    # the negotiated limit is at most the local one, and it bounds the sum of the frames).
    # The protocol's own checks come first for everything below it.
    # The ZMTP time-out is at least ZMTP_MIN_TIMEOUT_MS: these options are fixed before the
    # handshake, so they must not undercut a longer time-out negotiated later.
    zmtp_timeout = max(timeout_ms, ZMTP_MIN_TIMEOUT_MS)
    sock.setsockopt(zmq.HEARTBEAT_IVL, heartbeat_ms)
    sock.setsockopt(zmq.HEARTBEAT_TIMEOUT, zmtp_timeout)
    sock.setsockopt(zmq.HEARTBEAT_TTL, min(zmtp_timeout, 6553500) // 100 * 100)
    sock.setsockopt(zmq.MAXMSGSIZE, min(max_bytes, _MAX_MSGSIZE))
    sock.setsockopt(zmq.TCP_KEEPALIVE, 1)


# --------------------------------------------------------------------------------------------
# socket factories
# --------------------------------------------------------------------------------------------


def _monitor(sock: zmq.Socket) -> zmq.Socket:
    return sock.get_monitor_socket(
        zmq.EVENT_CONNECTED | zmq.EVENT_ACCEPTED | zmq.EVENT_DISCONNECTED | HANDSHAKE_FAILED
    )


class _RefusalLog:
    """Warns of refused connections at most once every ``every_s`` seconds (a stranger
    retrying every 100 ms must not flood the log), with the count of those in between."""

    def __init__(self, every_s: float = 10.0):
        self.every_s, self.last, self.quiet = every_s, -1e18, 0

    def __call__(self, reason: str) -> None:
        now = time.monotonic()
        if now - self.last < self.every_s:
            self.quiet += 1
            return
        more = f" ({self.quiet} more since the last report)" if self.quiet else ""
        log.warning("%s; still listening%s", reason, more)
        self.last, self.quiet = now, 0


class _Socket:
    """What the two sockets share: a ZeroMQ socket ``sock`` with its ``monitor``, in the
    context ``ctx`` (``_own_ctx``: made for this socket, ended with it)."""

    sock: zmq.Socket
    monitor: zmq.Socket
    ctx: zmq.Context
    _own_ctx: bool
    auth = None  # the server's ZAP authenticator (CURVE), stopped with the socket
    secure = False  # CURVE on

    def close(self) -> None:
        try:
            self.sock.disable_monitor()
        except zmq.ZMQError:
            pass
        self.monitor.close(linger=0)
        self.sock.close()
        self._stop_auth()
        if self._own_ctx:
            self.ctx.term()  # waits for queued messages up to the linger time

    def _stop_auth(self) -> None:
        if self.auth is not None:
            self.auth.stop()
            self.auth = None

    def _abandon(self) -> None:
        """Undo a half-made socket (set-up failed): close what exists, end an owned context."""
        for name in ("monitor", "sock"):
            obj = getattr(self, name, None)
            if obj is not None:
                obj.close(linger=0)
        self._stop_auth()
        if self._own_ctx:
            self.ctx.term()


class ServerSocket(_Socket):
    """The server's bound ROUTER socket. Accepts one worker session at a time.

    ``io_cpus`` (a CPU list, see :func:`parse_cpus`): run this socket's ZeroMQ I/O thread on
    those CPUs (the socket then has a ZeroMQ context of its own). ``curve``
    (:class:`~protocol.security.ServerKeys`): CURVE on, with its key pair; only the workers
    whose public keys it lists complete the handshake (a ZAP authenticator in a context of
    the socket's own).
    """

    def __init__(
        self,
        endpoint: str,
        *,
        heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
        timeout_ms: int = DEFAULT_TIMEOUT_MS,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        context: zmq.Context | None = None,
        io_cpus=None,
        curve=None,
    ):
        self.ctx, self._own_ctx = _context(context, io_cpus, own=curve is not None)
        self.refused = _RefusalLog()
        try:
            self.sock = self.ctx.socket(zmq.ROUTER)
            self.sock.setsockopt(zmq.ROUTER_MANDATORY, 1)
            _set_common(self.sock, heartbeat_ms, timeout_ms, max_message_bytes)
            if curve is not None:
                self._curve(curve)
            self.monitor = _monitor(self.sock)
        except zmq.ZMQError as exc:
            self._abandon()
            raise OSError(f"cannot open the server socket: {exc}") from None
        self.heartbeat_ms, self.timeout_ms = heartbeat_ms, timeout_ms
        self.max_message_bytes = max_message_bytes
        ep = normalize_endpoint(endpoint, bind=True)
        try:
            self.sock.bind(ep)
        except zmq.ZMQError as exc:
            self.close()
            raise OSError(f"cannot bind {ep}: {exc}") from None
        self.endpoint = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)

    def _curve(self, keys) -> None:
        """CURVE server with ``keys``; a ZAP handler accepting the listed worker keys."""
        from zmq.auth.thread import ThreadAuthenticator

        listed = keys.workers

        class _Listed:
            def callback(self, domain, key):  # key: the worker's public key, z85
                if key in listed:
                    return True
                log.info(
                    "refused worker key %s (not in %s)",
                    key.decode("ascii", "replace"),
                    keys.workers_dir,
                )
                return False

        self.auth = ThreadAuthenticator(self.ctx, log=logging.getLogger("fsic.auth"))
        self.auth.start()
        self.auth.configure_curve_callback(ZAP_DOMAIN, credentials_provider=_Listed())
        self.sock.curve_secretkey = keys.secret
        self.sock.curve_publickey = keys.public
        self.sock.curve_server = True
        self.sock.zap_domain = ZAP_DOMAIN.encode()
        self.sock.setsockopt(zmq.HANDSHAKE_IVL, HANDSHAKE_S * 1000)
        self.secure = True

    @property
    def port(self) -> int:
        return int(self.endpoint.rsplit(":", 1)[1])

    def wait_first(self, timeout_s: float | None) -> tuple[bytes, list] | None:
        """Wait for any peer's first message; return (identity, frames) or None on timeout."""
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0, deadline - time.monotonic())
            events = dict(poller.poll(None if left is None else poll_ms(left)))
            self._drain_monitor_quietly()
            if self.sock in events:
                parts = recv_bounded(self.sock, self.max_message_bytes, routed=True)
                return parts[0].bytes, strip_identity(parts)
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def _drain_monitor_quietly(self) -> None:
        """Read the monitor's events; a failed handshake is reported (:class:`_RefusalLog`)."""
        while True:
            try:
                parts = self.monitor.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return
            self.monitor_event(parse_monitor_message(parts))

    def monitor_event(self, ev: dict) -> None:
        if ev["event"] & HANDSHAKE_FAILED:
            self.refused(handshake_failure(ev["event"], ev["value"], server=True))

    def channel(self, identity: bytes) -> Channel:
        chan = Channel(
            self.sock,
            self.monitor,
            identity,
            heartbeat_ms=self.heartbeat_ms,
            timeout_ms=self.timeout_ms,
            max_message_bytes=self.max_message_bytes,
        )
        chan.on_handshake_failed = self.monitor_event
        return chan

    def send_to(self, identity: bytes, frames: list) -> None:
        """Send frames to a peer outside any channel (REJECT, ERROR to strangers)."""
        try:
            self.sock.send_multipart([identity, *frames], flags=zmq.NOBLOCK)
        except zmq.ZMQError as exc:
            log.info("could not answer a stray peer: %s", exc)


class WorkerSocket(_Socket):
    """The worker's DEALER socket, connected to the server's endpoint. ``io_cpus``: as for
    :class:`ServerSocket`. ``curve`` (:class:`~protocol.security.WorkerKeys`): CURVE on; the
    handshake completes only with the server whose public key it names."""

    def __init__(
        self,
        endpoint: str,
        *,
        heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
        timeout_ms: int = DEFAULT_TIMEOUT_MS,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
        context: zmq.Context | None = None,
        io_cpus=None,
        curve=None,
    ):
        self.endpoint = normalize_endpoint(endpoint)
        self.ctx, self._own_ctx = _context(context, io_cpus)
        try:
            self.sock = self.ctx.socket(zmq.DEALER)
            _set_common(self.sock, heartbeat_ms, timeout_ms, max_message_bytes)
            if curve is not None:
                self.sock.curve_secretkey = curve.secret
                self.sock.curve_publickey = curve.public
                self.sock.curve_serverkey = curve.server
                self.secure = True
            # libzmq retries the connection until the server is up (a worker may start
            # first); once a session has begun, a lost connection ends it
            # (Channel._on_disconnect).
            self.sock.setsockopt(zmq.RECONNECT_IVL, 100)
            self.monitor = _monitor(self.sock)
        except zmq.ZMQError as exc:
            self._abandon()
            raise OSError(f"cannot open the worker socket: {exc}") from None
        self.heartbeat_ms, self.timeout_ms = heartbeat_ms, timeout_ms
        self.max_message_bytes = max_message_bytes
        try:
            self.sock.connect(self.endpoint)
        except zmq.ZMQError as exc:
            self.close()
            raise OSError(f"cannot connect to {self.endpoint}: {exc}") from None

    def channel(self) -> Channel:
        chan = Channel(
            self.sock,
            self.monitor,
            None,
            heartbeat_ms=self.heartbeat_ms,
            timeout_ms=self.timeout_ms,
            max_message_bytes=self.max_message_bytes,
        )
        chan.secure = self.secure
        return chan


def host_info() -> dict:
    return {"host": _socket.gethostname(), "pid": os.getpid()}
