"""One session's message stream with its peer: :class:`Channel`.

A Channel numbers outgoing messages, checks the numbers of incoming ones, sends HEARTBEAT
when the local side has been silent for one interval (also while the local side computes,
from a background thread), and raises :class:`~protocol.errors.PeerTimeout` or
:class:`~protocol.errors.PeerGone` when the peer is silent past the time-out or its
connection drops (SPEC.md, "Transport"). The sockets it runs on are made by
:mod:`protocol.transport`. A receive first waits in one blocking libzmq call of up to 20 ms
(the lock-step case: the reply comes within it), then polls the socket and its monitor.

Threading: a Channel is used by one thread (the session's). The heartbeat thread sends only
when it can take the channel's lock without waiting, i.e. while that thread is busy computing;
so a compute kernel that holds the GIL for longer than the time-out (numba without
``nogil=True``) starves the heartbeats. Long kernels release the GIL. While it holds the lock
the heartbeat thread also takes what has arrived off the socket into an inbox, which the
session thread reads first: a peer's heartbeats must not pile up in libzmq while this side
computes, or the full queue stops libzmq reading the connection, its ZMTP pings go
unanswered, and the peer's libzmq drops the connection (a worker 160 s in SETUP was seen as
gone by its server; the queue of 64 messages fills in 64 heartbeats, then the ZMTP time-out).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Mapping
from contextlib import contextmanager

import zmq
from zmq.utils.monitor import parse_monitor_message

from .codec import Msg, decode, encode
from .errors import CosimError, PeerGone, PeerTimeout, ProtocolError
from .schema import (
    DEFAULT_HEARTBEAT_MS,
    DEFAULT_MAX_MESSAGE_BYTES,
    DEFAULT_TIMEOUT_MS,
    MAX_ARRAYS,
    VERSION,
    ErrorCode,
)
from .security import HANDSHAKE_FAILED, handshake_failure

log = logging.getLogger("fsic.transport")

_PROBE_WINDOW_S = 1.0  # after a disconnect event, keep probing our peer this long
_PROBE_EVERY_S = 0.02
_LAST_WORDS_MS = 200  # after a disconnect event, how long a last message may still arrive
_LAST_WORDS_S = 1.0  # and how long messages may still be read before PeerGone is raised
_STALL_S = 0.2  # a poll that returns this much later than asked: this process stood still
_ZERO_COPY_BYTES = 1 << 16  # messages from this size on are sent without copying
#: messages the heartbeat thread may take off the socket while the session thread computes
#: (then libzmq's own queue applies again): a bound against a peer that floods
_INBOX_MAX = 4096
# the frames of a small message go straight to pyzmq's compiled send (the Python layer of
# zmq.Socket.send only routes a copying send of a buffer there), flags as plain ints
_SEND = zmq.backend.Socket.send
_NB = int(zmq.NOBLOCK)
_MORE = int(zmq.SNDMORE)
_EVENTS = int(zmq.EVENTS)
_POLLIN = int(zmq.POLLIN)
#: the longest blocking receive of the lock-step wait (Channel._fast_wait), after which the
#: receive polls the socket and its monitor
_FAST_WAIT_MS = 20
_FAST_WAIT_S = _FAST_WAIT_MS / 1000
_MAX_POLL_MS = 2**31 - 1  # zmq_poll takes a C long: a longer negotiated time-out waits this


def poll_ms(seconds: float) -> int:
    """A wait in seconds as zmq_poll's milliseconds, rounded up and clamped to what it takes
    (a peer may negotiate a time-out of 2**64 - 1 ms)."""
    return min(int(seconds * 1000) + 1, _MAX_POLL_MS)


class CutFrames(list):
    """The frames kept of a message cut short as it was taken off the socket
    (:func:`recv_bounded`): ``count`` frames and ``total`` bytes in all, the ROUTER identity
    excluded; :func:`~protocol.codec.decode` reports it with the code the whole would get."""

    count: int = 0
    total: int = 0

    def without_identity(self) -> CutFrames:
        out = CutFrames(self[1:])
        out.count, out.total = self.count, self.total
        return out


def strip_identity(frames: list) -> list:
    """A ROUTER's frames without the routing identity (a cut message stays cut)."""
    return frames.without_identity() if isinstance(frames, CutFrames) else frames[1:]


def recv_bounded(sock: zmq.Socket, limit: int, flags: int = 0, routed: bool = False) -> list:
    """One multi-part message, taken off ``sock`` frame by frame: its frames; or, once they
    exceed ``limit`` bytes in all or the frames a message can have (MAX_ARRAYS + 1), a
    :class:`CutFrames` of the first ones (the header frame always), every later frame read
    and released at once, never collected. (libzmq hands a message over only when all its
    frames are in; ZMQ_MAXMSGSIZE bounds each of them.) ``routed``: frame 0 is a ROUTER's
    routing identity, kept and not counted."""
    frames: list = []
    total = count = 0
    cut = False
    more = True
    while more:
        fr = sock.recv(flags, copy=False)
        flags = 0
        more = fr.more
        if routed and not frames:
            frames.append(fr)
            continue
        total += len(fr)
        count += 1
        if not cut and count > 1 and (total > limit or count > MAX_ARRAYS + 1):
            cut = True
        if not cut:
            frames.append(fr)
    if not cut:
        return frames
    out = CutFrames(frames)
    out.count, out.total = count, total
    return out


# --------------------------------------------------------------------------------------------
# signal safety: a SIGINT/SIGTERM handler must not raise between sending a message's frames
# and counting its sequence number (the next message would reuse the number, or a
# half-sent multipart message would swallow the next one). Sections that must not be torn
# apart run inside ``signal_safe()``; a handler calls ``defer_or_raise``.
# --------------------------------------------------------------------------------------------

_tls = threading.local()


@contextmanager
def signal_safe():
    _tls.depth = getattr(_tls, "depth", 0) + 1
    try:
        yield
    finally:
        _tls.depth -= 1
        pending = getattr(_tls, "pending", None)
        if _tls.depth == 0 and pending is not None:
            _tls.pending = None
            raise pending


def defer_or_raise(exc: BaseException) -> None:
    """From a signal handler: raise ``exc`` now, or when the current section ends."""
    if getattr(_tls, "depth", 0) > 0:
        _tls.pending = exc
        return
    raise exc


class Channel:
    """One session's message stream with a single peer.

    Parameters
    ----------
    sock
        A ROUTER (server) or DEALER (worker) socket, already bound or connected.
    identity
        For a ROUTER: the peer's routing identity; None for a DEALER.
    heartbeat_ms, timeout_ms, max_message_bytes
        Initial values; :meth:`negotiated` sets the values agreed in the handshake.
    """

    def __init__(
        self,
        sock: zmq.Socket,
        monitor: zmq.Socket,
        identity: bytes | None = None,
        *,
        heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
        timeout_ms: int = DEFAULT_TIMEOUT_MS,
        max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
    ):
        self.sock = sock
        self.monitor = monitor
        self.identity = identity
        self.version = VERSION
        self.heartbeat_s = heartbeat_ms / 1000.0
        self.timeout_s = timeout_ms / 1000.0
        self.max_message_bytes = max_message_bytes
        self.send_seq = 0
        self.recv_seq = 0
        self.heartbeats_enabled = False
        self.handshake_done = False  # WELCOME sent (server) or received and checked (worker)
        #: hand a HEARTBEAT that arrives before the handshake to the caller instead of
        #: consuming it (a worker session, which finds it illegal there: SPEC 7.1, 10.2)
        self.early_heartbeats_out = False
        self.last_send = time.monotonic()
        self.last_recv = time.monotonic()
        self.heartbeats_sent = 0
        self.heartbeats_received = 0
        self.bytes_sent = 0
        self.bytes_received = 0
        self.closed = False
        self._lock = threading.Lock()
        self._poller = zmq.Poller()
        self._poller.register(sock, zmq.POLLIN)
        if monitor is not None:
            self._poller.register(monitor, zmq.POLLIN)
        self._connected = identity is not None  # a ROUTER channel starts on a live connection
        self._lost: str | None = None  # reason, once the connection is known to be gone
        self._lost_at: float | None = None  # when recv_frames first saw _lost
        self._probe_until = 0.0
        self._hb_thread: threading.Thread | None = None
        self._hb_stop = threading.Event()
        #: messages (frames) the heartbeat thread took off the socket, oldest first
        self._inbox: deque = deque()
        self.secure = False  # CURVE on (set by the socket that makes the channel)
        #: ZMQ_RCVTIMEO of the socket set to _FAST_WAIT_MS (on the first lock-step wait;
        #: every other receive polls first or does not block)
        self._rcvtimeo_set = False

    # -- configuration ------------------------------------------------------------------------
    def negotiated(self, version, heartbeat_ms: int, timeout_ms: int, max_message_bytes: int):
        self.version = tuple(version)
        self.heartbeat_s = heartbeat_ms / 1000.0
        self.timeout_s = timeout_ms / 1000.0
        self.max_message_bytes = max_message_bytes
        self.last_recv = time.monotonic()
        self.heartbeats_enabled = True
        self.handshake_done = True
        if self._hb_thread is None:
            self._hb_thread = threading.Thread(
                target=self._heartbeat_loop, daemon=True, name="fsic-heartbeat"
            )
            self._hb_thread.start()

    # -- sending ------------------------------------------------------------------------------
    def send(
        self,
        mtype: str,
        fields: Mapping | None = None,
        arrays: Mapping | None = None,
        *,
        re: int | None = None,
    ) -> int:
        """Send one message; returns its sequence number."""
        with self._lock:
            return self._send_locked(mtype, fields, arrays, re)

    def send_frames(self, frames: list) -> None:
        """Send pre-built frames as they are (tests and conformance tools). Consumes no seq."""
        with self._lock:
            self._send_raw(frames)

    def _send_locked(self, mtype, fields, arrays, re, block: bool = True) -> int:
        # signal_safe(), inlined: this is the hot path of every message
        _tls.depth = getattr(_tls, "depth", 0) + 1
        try:
            return self._send_numbered(mtype, fields, arrays, re, block)
        finally:
            _tls.depth -= 1
            pending = getattr(_tls, "pending", None)
            if _tls.depth == 0 and pending is not None:
                _tls.pending = None
                raise pending

    def _send_numbered(self, mtype, fields, arrays, re, block: bool) -> int:
        seq = self.send_seq
        frames = encode(mtype, seq, fields, arrays, re=re, version=self.version)
        nbytes = sum(map(len, frames))  # bytes and 1-D byte views: len is the size
        if nbytes > self.max_message_bytes:
            raise CosimError(
                f"outgoing {mtype} of {nbytes} bytes exceeds the negotiated limit of "
                f"{self.max_message_bytes} bytes",
                ErrorCode.TOO_LARGE,
            )
        if not self._send_raw(frames, block, nbytes):
            return -1
        self.send_seq += 1
        return seq

    def _send_raw(self, frames: list, block: bool = True, nbytes: int | None = None) -> bool:
        """Send; False when ``block`` is off and the peer's queue is full (nothing sent)."""
        if self.closed:
            raise PeerGone("channel already closed")
        parts = [self.identity, *frames] if self.identity is not None else frames
        if nbytes is None:
            nbytes = sum(memoryview(f).nbytes for f in frames)
        try:
            self._send_parts(parts, nbytes, _NB)
        except zmq.Again:
            if not block:
                return False
            # high-water mark reached: the peer is not reading. Wait up to the time-out.
            if not self.sock.poll(poll_ms(self.timeout_s), zmq.POLLOUT):
                raise PeerTimeout(
                    f"peer has not read its messages for {self.timeout_s:g} s"
                ) from None
            self._send_parts(parts, nbytes, 0)
        except zmq.ZMQError as exc:
            if exc.errno == zmq.EHOSTUNREACH:
                self._lost = "connection to the worker was lost"
                raise PeerGone(self._lost) from None
            raise PeerGone(f"send failed: {exc}") from None
        self.bytes_sent += nbytes
        self.last_send = time.monotonic()
        return True

    def _send_parts(self, parts: list, nbytes: int, flags: int) -> None:
        """Small messages: frame by frame, copied (pyzmq's zero-copy machinery costs more
        than the copy below ~64 KiB). Large ones: zero-copy. Either way the multipart
        message is atomic: only the first frame can meet a full queue (EAGAIN)."""
        sock = self.sock
        if nbytes < _ZERO_COPY_BYTES:
            more = flags | _MORE
            for p in parts[:-1]:
                _SEND(sock, p, more)
            _SEND(sock, parts[-1], flags)
        else:
            sock.send_multipart(parts, copy=False, flags=flags)

    def _heartbeat_loop(self) -> None:
        while not self._hb_stop.wait(max(self.heartbeat_s / 4, 0.002)):
            if self.closed:
                return
            if not self._lock.acquire(blocking=False):
                continue  # the session thread is in the transport; it sends its own
            try:
                if self.closed:
                    return
                self._take_in()
                if time.monotonic() - self.last_send >= self.heartbeat_s:
                    if self._send_locked("HEARTBEAT", None, None, None, block=False) >= 0:
                        self.heartbeats_sent += 1
            except Exception as exc:  # the session thread will see the same failure
                log.debug("heartbeat thread: %s", exc)
            finally:
                self._lock.release()

    def _take_in(self) -> None:
        """With the lock held: move the messages waiting on the socket into the inbox (the
        peer's heartbeats, above all, while the session thread computes)."""
        while len(self._inbox) < _INBOX_MAX and self.sock.getsockopt(_EVENTS) & _POLLIN:
            frames = self._arrived(
                recv_bounded(
                    self.sock,
                    self.max_message_bytes,
                    zmq.NOBLOCK,
                    routed=self.identity is not None,
                )
            )
            if frames is not None:
                self._inbox.append(frames)

    # -- receiving ----------------------------------------------------------------------------
    def recv_frames(self, timeout_s: float | None) -> list | None:
        """Wait for the next message from the peer; return its frames, or None on timeout.

        Sends heartbeats while waiting, watches the connection, and raises PeerTimeout when
        the peer is silent past the negotiated time-out (once heartbeats are enabled).
        """
        start = time.monotonic()
        deadline = None if timeout_s is None else start + timeout_s
        stalled = False
        with self._lock:
            if self._inbox:  # taken in by the heartbeat thread while this one computed
                return self._inbox.popleft()
            if not self.closed and self._lost is None and start >= self._probe_until:
                frames = self._fast_wait(start, deadline)
                if frames is not None:
                    return frames
                stalled = time.monotonic() - start > _FAST_WAIT_S + _STALL_S
            while True:
                now = time.monotonic()
                waits = []
                if deadline is not None:
                    waits.append(deadline - now)
                if self.heartbeats_enabled:
                    waits.append(self.last_send + self.heartbeat_s - now)
                    waits.append(self.last_recv + self.timeout_s - now)
                if now < self._probe_until:
                    self._probe()
                    waits.append(_PROBE_EVERY_S)
                wait = max(0.0, min(waits)) if waits else None
                polled = time.monotonic()
                events = dict(self._poller.poll(None if wait is None else poll_ms(wait)))
                if self.monitor is not None and self.monitor in events:
                    self._drain_monitor()
                if self._lost is not None:
                    if self._lost_at is None:
                        self._lost_at = time.monotonic()
                    # deliver what the peer sent before it went (its ERROR, say) first: the
                    # monitor's disconnect event and the last message travel apart inside
                    # libzmq, and on a loaded machine the event can come first. Only for a
                    # while: a peer that reconnects is a stranger whose messages keep coming
                    late = time.monotonic() - self._lost_at > _LAST_WORDS_S
                    if late or (
                        self.sock not in events and not self.sock.poll(_LAST_WORDS_MS, zmq.POLLIN)
                    ):
                        raise PeerGone(self._lost)
                    if self.sock not in events:
                        continue
                if self.sock in events:
                    frames = self._arrived(
                        recv_bounded(
                            self.sock, self.max_message_bytes, routed=self.identity is not None
                        )
                    )
                    if frames is not None:
                        return frames
                    # a stranger's message (answered, dropped): on to the time-out checks
                now = time.monotonic()
                if self.heartbeats_enabled:
                    if now - self.last_recv >= self.timeout_s:
                        if (now - polled > wait + _STALL_S or stalled) and self._poller.poll(
                            _LAST_WORDS_MS
                        ):
                            stalled = False
                            # this process stood still past the time-out (stopped, suspended,
                            # starved): what the peer sent meanwhile (its ERROR, the lost
                            # connection) may still be on its way through libzmq's I/O
                            # thread; read it before blaming the peer (SPEC.md, section 7.2)
                            continue
                        raise PeerTimeout(
                            f"peer silent for {now - self.last_recv:.1f} s "
                            f"(time-out {self.timeout_s * 1000:.0f} ms)"
                        )
                    if now - self.last_send >= self.heartbeat_s:
                        self._send_locked("HEARTBEAT", None, None, None)
                        self.heartbeats_sent += 1
                if deadline is not None and now >= deadline:
                    return None

    def _fast_wait(self, now: float, deadline: float | None) -> list | None:
        """The lock-step wait: a blocking receive of up to _FAST_WAIT_S, when no deadline
        (the caller's, the next heartbeat, the peer's time-out) falls within it; the frames
        of the peer's message, or None (nothing came, a stranger's message, or too close to
        a deadline). One libzmq call instead of a zmq_poll of the socket and its monitor:
        the monitor's news (a lost connection) waits for the poll that follows a miss."""
        if self.heartbeats_enabled:
            due = min(self.last_send + self.heartbeat_s, self.last_recv + self.timeout_s)
            if deadline is not None and deadline < due:
                due = deadline
        elif deadline is not None:
            due = deadline
        else:
            due = now + 1.0
        if due - now <= _FAST_WAIT_S:
            return None
        sock = self.sock
        if not self._rcvtimeo_set:
            sock.setsockopt(zmq.RCVTIMEO, _FAST_WAIT_MS)
            self._rcvtimeo_set = True
        try:
            frames = recv_bounded(sock, self.max_message_bytes, 0, self.identity is not None)
        except zmq.Again:
            return None
        return self._arrived(frames)

    def _arrived(self, frames: list) -> list | None:
        """The frames of a message from the peer (the routing identity stripped), or None
        for a message from a stranger (answered and dropped)."""
        if self.identity is not None:
            ident = frames[0].bytes
            if ident != self.identity:
                self.stranger(ident, strip_identity(frames))
                return None
            frames = strip_identity(frames)
        self.last_recv = time.monotonic()
        self.bytes_received += (
            frames.total if isinstance(frames, CutFrames) else sum(map(len, frames))
        )
        return frames

    def recv(self, timeout_s: float | None) -> Msg | None:
        """Receive, decode and sequence-check the next non-heartbeat message (None: timeout).

        Raises ProtocolError for a message that violates the protocol (its ``seq`` set when
        the header could be read).
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            frames = self.recv_frames(left)
            if frames is None:
                return None
            try:
                msg = decode(frames, self.max_message_bytes, self.version[0])
            except ProtocolError as exc:
                if exc.code == ErrorCode.UNKNOWN_TYPE:
                    if exc.seq != self.recv_seq:
                        raise ProtocolError(
                            f"message of unknown type has seq {exc.seq}, expected {self.recv_seq}",
                            ErrorCode.BAD_SEQUENCE,
                            field="seq",
                            seq=exc.seq,
                        ) from None
                    self.recv_seq += 1  # a well-formed unknown message still takes its number
                raise
            if msg.seq != self.recv_seq:
                raise ProtocolError(
                    f"{msg.type} has seq {msg.seq}, expected {self.recv_seq}",
                    ErrorCode.BAD_SEQUENCE,
                    field="seq",
                    seq=msg.seq,
                )
            self.recv_seq += 1
            if msg.type == "HEARTBEAT" and (self.handshake_done or not self.early_heartbeats_out):
                self.heartbeats_received += 1
                continue
            return msg

    def stranger(self, identity: bytes, frames: list) -> None:
        """A message from a peer other than this channel's (ROUTER only): hook for roles."""
        log.info("ignoring a message from a second peer")

    def _drain_monitor(self) -> None:
        while True:
            try:
                parts = self.monitor.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                return
            event = parse_monitor_message(parts)
            ev = event["event"]
            if ev in (zmq.EVENT_CONNECTED, zmq.EVENT_ACCEPTED):
                self._connected = True
            elif ev == zmq.EVENT_DISCONNECTED:
                self._on_disconnect()
            elif ev & HANDSHAKE_FAILED:
                self._on_handshake_failed(event)

    def on_handshake_failed(self, event: dict) -> None:
        """A ROUTER's hook for a stranger's failed handshake (the server socket's report)."""

    def _on_handshake_failed(self, event: dict) -> None:
        """A DEALER's failed security handshake ends the session at once, with its reason (a
        worker would otherwise retry until its time-out); a ROUTER reports a stranger's."""
        if self.identity is not None:
            self.on_handshake_failed(event)
            return
        if self._lost is None:
            self._lost = handshake_failure(
                event["event"], event["value"], server=False, secure=self.secure
            )

    def _on_disconnect(self) -> None:
        """Record a lost connection; :meth:`recv_frames` raises once the inbox is empty."""
        if self.identity is None:
            if self._connected and self._lost is None:
                self._lost = "connection to the server was lost"
            return
        # ROUTER: some connection dropped, perhaps ours. ROUTER_MANDATORY makes a send to a
        # vanished identity fail with EHOSTUNREACH, but the socket may learn of the loss a
        # little after the event: probe now and then every _PROBE_EVERY_S for a while.
        self._probe_until = time.monotonic() + _PROBE_WINDOW_S
        self._probe()

    def _probe(self) -> None:
        try:
            if self._send_locked("HEARTBEAT", None, None, None, block=False) >= 0:
                self.heartbeats_sent += 1
        except PeerGone:
            self._lost = "connection to the worker was lost"
            self._probe_until = 0.0

    # -- teardown -----------------------------------------------------------------------------
    def close(self) -> None:
        self.closed = True
        self._hb_stop.set()
        if self._hb_thread is not None and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(timeout=1.0)
