"""Transport and sessions: endpoints, negotiation, heartbeats from a busy thread, liveness."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from protocol.codec import decode, encode
from protocol.conformance.harness import (
    FakeServer,
    FakeWorker,
    PeerProcess,
    free_port,
    header,
    raw,
)
from protocol.errors import CosimError, PeerGone, PeerTimeout, ProtocolError
from protocol.schema import MAX_HEARTBEAT_MS, MIN_HEARTBEAT_MS, MIN_TIMEOUT_FACTOR, ErrorCode
from protocol.session import all_finite, negotiate
from protocol.transport import (
    ServerSocket,
    WorkerSocket,
    allowed_cpus,
    normalize_endpoint,
    parse_cpus,
)


@pytest.mark.parametrize(
    "addr, bind, expected",
    [
        ("server", False, "tcp://server:5555"),
        ("server:6000", False, "tcp://server:6000"),
        ("tcp://10.0.0.2:7", False, "tcp://10.0.0.2:7"),
        ("tcp://*:5555", True, "tcp://*:5555"),
        ("127.0.0.1:*", True, "tcp://127.0.0.1:*"),
        ("ipc:///tmp/x", False, "ipc:///tmp/x"),
        ("[::1]:5000", False, "tcp://[::1]:5000"),
    ],
)
def test_normalize_endpoint(addr, bind, expected):
    assert normalize_endpoint(addr, bind=bind) == expected


@pytest.mark.parametrize(
    "addr, bind, match",
    [
        ("", False, "empty"),
        ("udp://h:1", False, "only tcp"),
        ("tcp://*:5", False, "--bind"),
        ("h:notaport", False, "invalid port"),
        ("h:*", False, "wildcard"),
    ],
)
def test_normalize_endpoint_errors(addr, bind, match):
    with pytest.raises(ValueError, match=match):
        normalize_endpoint(addr, bind=bind)


def test_bind_conflict_is_a_clear_error():
    a = ServerSocket("tcp://127.0.0.1:*")
    try:
        with pytest.raises(OSError, match=f"cannot bind tcp://127.0.0.1:{a.port}"):
            ServerSocket(f"tcp://127.0.0.1:{a.port}")
    finally:
        a.close()


def test_parse_cpus():
    have = allowed_cpus()
    assert parse_cpus(str(have[0])) == have[:1]
    assert parse_cpus(f"{have[-1]},{have[0]}") == tuple(sorted({have[0], have[-1]}))
    assert parse_cpus(",".join(map(str, have))) == have
    assert parse_cpus([have[0], have[0]]) == have[:1]
    for bad in ("", "a", "1-0", "0-", "-1", "0,,1"):
        with pytest.raises(ValueError, match="not of the form"):
            parse_cpus(bad)
    with pytest.raises(ValueError, match="may not use"):
        parse_cpus(str(have[-1] + 1))
    # the CPUs this process may use, which need not be contiguous (a cgroup cpuset)
    assert parse_cpus("0,2-3", allowed=(0, 2, 3, 5)) == (0, 2, 3)
    with pytest.raises(ValueError, match=r"may not use \(it may use 0,2-3,5\)"):
        parse_cpus("1", allowed=(0, 2, 3, 5))
    t0 = time.monotonic()  # a huge range is refused without being enumerated
    with pytest.raises(ValueError, match="may not use"):
        parse_cpus("0-99999999999", allowed=(0, 1))
    assert time.monotonic() - t0 < 1.0


def _io_threads() -> dict[int, set]:
    """This process's ZeroMQ I/O threads: {thread id: CPUs it may run on} (Linux /proc)."""
    out = {}
    for t in os.listdir(f"/proc/{os.getpid()}/task"):
        with open(f"/proc/{os.getpid()}/task/{t}/comm") as fh:
            if fh.read().startswith("ZMQbg/IO"):
                out[int(t)] = os.sched_getaffinity(int(t))
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_io_cpus_put_the_sockets_io_thread_on_those_cpus():
    """A socket with io_cpus has a context of its own whose I/O thread runs on those CPUs
    only (and ends with the socket); messages still flow."""
    cpu = allowed_cpus()[-1]
    before = set(_io_threads())
    srv = ServerSocket("tcp://127.0.0.1:*", io_cpus=[cpu])
    wrk = WorkerSocket(srv.endpoint, io_cpus=str(cpu))
    try:
        deadline = time.monotonic() + 5.0  # each thread names and binds itself as it starts
        while True:
            new = {t: c for t, c in _io_threads().items() if t not in before}
            if (
                len(new) == 2
                and all(c == {cpu} for c in new.values())
                or time.monotonic() > deadline
            ):
                break
            time.sleep(0.01)
        assert len(new) == 2 and all(c == {cpu} for c in new.values()), new
        wrk.sock.send(b"hello")
        ident, frames = srv.wait_first(5.0)
        assert frames[0].bytes == b"hello"
    finally:
        wrk.close()
        srv.close()
    time.sleep(0.1)
    assert not set(new) & set(_io_threads())


def test_negotiation_rules():
    s = {
        "version": [1, 3],
        "heartbeat_ms": 500,
        "timeout_ms": 2000,
        "max_message_bytes": 1 << 24,
        "capabilities": ["linearization", "snapshot"],
    }
    w = {
        "version": [1, 1],
        "heartbeat_ms": 800,
        "timeout_ms": 1000,
        "max_message_bytes": 1 << 22,
        "capabilities": ["snapshot", "teleport"],
    }
    n = negotiate(s, w)
    assert n["version"] == [1, 1]  # the lower minor wins
    assert n["heartbeat_ms"] == 800  # the longer interval wins
    assert n["timeout_ms"] == max(2000, MIN_TIMEOUT_FACTOR * 800)
    assert n["max_message_bytes"] == 1 << 22  # the smaller limit wins
    assert n["capabilities"] == ["snapshot"]  # both must name it
    assert (
        negotiate(dict(s, heartbeat_ms=1), dict(w, heartbeat_ms=1))["heartbeat_ms"]
        == MIN_HEARTBEAT_MS
    )
    assert negotiate(dict(s, heartbeat_ms=10**9), w)["heartbeat_ms"] == MAX_HEARTBEAT_MS


@pytest.fixture
def pair():
    srv = ServerSocket("tcp://127.0.0.1:*")
    wrk = WorkerSocket(srv.endpoint)
    wch = wrk.channel()
    wch.send(
        "HELLO",
        {
            "name": "t",
            "capabilities": [],
            "heartbeat_ms": 50,
            "timeout_ms": 400,
            "max_message_bytes": 1 << 20,
        },
    )
    ident, frames = srv.wait_first(5)
    sch = srv.channel(ident)
    sch.recv_seq = 1
    for ch in (sch, wch):
        ch.negotiated((1, 0), 50, 400, 1 << 20)
    yield srv, sch, wrk, wch
    for ch in (sch, wch):
        ch.close()
    wrk.close()
    srv.close()


def test_heartbeats_flow_while_the_session_thread_computes(pair):
    srv, sch, wrk, wch = pair
    time.sleep(0.6)  # the worker "computes"; its heartbeat thread must keep it alive
    assert wch.heartbeats_sent >= 4
    assert sch.recv(0.05) is None  # only heartbeats arrived, all in sequence
    assert sch.heartbeats_received >= 4


def test_a_long_computation_does_not_drop_the_connection(monkeypatch):
    """The worker's session thread computes (does not read) for 4 s while the server sends a
    heartbeat every 10 ms. Unread, those fill libzmq's queue (64 messages), libzmq stops
    reading the connection, the server's ZMTP pings go unanswered and its libzmq drops the
    connection after the ZMTP time-out (here lowered to 0.5 s; 60 s in a run: a worker 160 s
    in SETUP was reported as gone). The worker's heartbeat thread takes the messages in, so
    the connection stays up and every heartbeat arrives in sequence."""
    import protocol.transport as transport

    monkeypatch.setattr(transport, "ZMTP_MIN_TIMEOUT_MS", 500)
    srv = ServerSocket("tcp://127.0.0.1:*", heartbeat_ms=10, timeout_ms=100)
    wrk = WorkerSocket(srv.endpoint, heartbeat_ms=10, timeout_ms=100)
    wch = wrk.channel()
    hello = {"name": "t", "capabilities": [], "heartbeat_ms": 10, "timeout_ms": 2000}
    wch.send("HELLO", {**hello, "max_message_bytes": 1 << 20})
    ident, _ = srv.wait_first(5)
    sch = srv.channel(ident)
    sch.recv_seq = 1
    for ch in (sch, wch):
        ch.negotiated((1, 0), 10, 2000, 1 << 20)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:  # the server waits, and reads what comes
            assert sch.recv(0.1) is None
        assert sch.heartbeats_sent > 200
        assert wch.recv(0.2) is None  # the worker "computed"; only heartbeats had arrived
        assert wch.heartbeats_received >= sch.heartbeats_sent - 20
    finally:
        for ch in (sch, wch):
            ch.close()
        wrk.close()
        srv.close()


def test_silent_peer_raises_timeout(pair):
    srv, sch, wrk, wch = pair
    wch._hb_stop.set()
    wch.heartbeats_enabled = False
    t0 = time.monotonic()
    with pytest.raises(PeerTimeout, match="silent"):
        sch.recv(None)
    assert time.monotonic() - t0 >= 0.3


def test_closed_peer_connection_raises_peer_gone_on_both_sides(pair):
    srv, sch, wrk, wch = pair
    x = np.zeros((3, 2))
    sch.send("STEP", {"step": 1, "t": 1.0, "dt": 1.0}, {"x": x, "v": x})
    msg = wch.recv(5)
    assert msg.type == "STEP"
    wch.close()
    wrk.sock.close(linger=0)  # like a killed process: the TCP connection drops
    with pytest.raises(PeerGone):
        sch.recv(5)


def test_server_death_is_seen_by_worker(pair):
    srv, sch, wrk, wch = pair
    got = []

    def wait():
        try:
            wch.recv(5)
        except PeerGone as exc:
            got.append(exc)

    t = threading.Thread(target=wait)
    t.start()
    time.sleep(0.1)
    sch.close()
    srv.sock.close(linger=0)
    t.join(6)
    assert got and "lost" in str(got[0])


def test_a_signal_inside_a_send_is_deferred_until_the_message_is_numbered():
    from protocol.channel import defer_or_raise, signal_safe

    seen = []
    with pytest.raises(KeyboardInterrupt):
        with signal_safe():
            defer_or_raise(KeyboardInterrupt())  # as a handler would, mid-send
            seen.append("finished the section")
    assert seen == ["finished the section"]
    with pytest.raises(KeyboardInterrupt):
        defer_or_raise(KeyboardInterrupt())  # outside a section: at once


@pytest.mark.parametrize("n", [3, 5000])  # both branches: direct test, and sum first
@pytest.mark.parametrize("bad", [None, np.nan, np.inf, -np.inf])
def test_all_finite(n, bad):
    a = np.linspace(-1.0, 1.0, 2 * n).reshape(n, 2)
    if bad is not None:
        a[n // 2, 1] = bad
    assert all_finite(a) is (bad is None)


@pytest.mark.parametrize("n", [3, 5000])
def test_all_finite_when_the_sum_overflows(n):
    a = np.full((n, 2), 1e308)  # every entry finite, the sum is not
    assert all_finite(a) is True
    a[1, 0] = np.nan
    assert all_finite(a) is False


@pytest.mark.parametrize("bad", [None, np.nan, np.inf])
@pytest.mark.parametrize("kind", ["strided", "big-endian", "float32", "read-only view"])
def test_all_finite_for_other_small_layouts(kind, bad):
    a = np.linspace(-1.0, 1.0, 40).reshape(20, 2)
    if bad is not None:
        a[5, 0] = bad
    if kind == "strided":
        a = np.repeat(a, 2, axis=1)[:, ::2]
    elif kind == "big-endian":
        a = a.astype(">f8")  # a NaN read in the wrong byte order may look finite
    elif kind == "float32":
        a = a.astype(np.float32)
    else:
        a = np.frombuffer(a.tobytes()).reshape(20, 2)
    assert all_finite(a) is (bad is None)


# -- hostile messages to real peers (issue 20: no input crashes a peer) ------------------------

PEER_TIMEOUT = 60.0
#: the shapes that made mbs-server exit with "INTERNAL: ValueError: Maximum allowed dimension
#: exceeded" and a worker print a traceback: an empty frame matches them
HUGE_EMPTY_SHAPES = [[0, 2**63], [2**62, 0, 2**62]]
HELLO = {
    "name": "hostile",
    "capabilities": [],
    "heartbeat_ms": 200,
    "timeout_ms": 5000,
    "max_message_bytes": 1 << 30,
}


def _with_empty_array(h: dict, shape) -> dict:
    return dict(h, arrays=[*h.get("arrays", []), {"name": "pad", "dtype": "<f8", "shape": shape}])


@pytest.mark.e2e
@pytest.mark.parametrize("server", ["mbs-server", "mock-server"])
def test_a_listening_server_answers_huge_empty_shapes_and_keeps_listening(server, fsic_targets):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    proc = PeerProcess(fsic_targets["servers"][server], endpoint, heartbeat_ms=200, timeout_ms=5000)
    workers = []
    try:
        for shape in HUGE_EMPTY_SHAPES:
            fw = FakeWorker(endpoint)
            workers.append(fw)
            fw.send_raw(raw(_with_empty_array(header("HELLO", 0, HELLO), shape), b""))
            err = fw.recv_error(PEER_TIMEOUT)
            assert (err["name"], err.get("field"), err.get("re_seq")) == ("BAD_SHAPE", "pad", 0)
            assert str(shape[-1]) in err["message"] and "size limit" in err["message"]
            assert proc.proc.poll() is None, f"{server} exited: {proc.stderr}"
        fw = FakeWorker(endpoint)  # still listening: a good worker gets its session
        workers.append(fw)
        assert fw.handshake(PEER_TIMEOUT).type == "WELCOME"
        assert "Traceback" not in proc.stderr and "INTERNAL" not in proc.stderr, proc.stderr
    finally:
        proc.kill()
        for fw in workers:
            fw.close()


@pytest.mark.e2e
@pytest.mark.parametrize("worker", ["mock-worker", "sph-worker"])
@pytest.mark.parametrize("shape", HUGE_EMPTY_SHAPES, ids=["0,2^63", "2^62,0,2^62"])
def test_a_worker_answers_a_huge_empty_shape_in_place_of_welcome_with_error(
    worker, shape, fsic_targets
):
    srv = FakeServer()
    proc = PeerProcess(
        fsic_targets["workers"][worker], srv.endpoint, heartbeat_ms=200, timeout_ms=5000
    )
    try:
        ident, frames = srv.first_message(PEER_TIMEOUT)
        assert decode(frames, 1 << 30).type == "HELLO"
        welcome = {
            "session": "hostile",
            "version": [1, 0],
            "capabilities": [],
            "heartbeat_ms": 200,
            "timeout_ms": 5000,
            "max_message_bytes": 1 << 30,
        }
        srv.sock.send_to(
            ident, raw(_with_empty_array(header("WELCOME", 0, welcome, re=0), shape), b"")
        )
        got = srv.sock.wait_first(PEER_TIMEOUT)
        assert got is not None, f"{worker} sent no ERROR; stderr: {proc.stderr}"
        err = decode(got[1], 1 << 30)
        assert err.type == "ERROR", err
        assert (err["name"], err.get("field"), err.get("re_seq")) == ("BAD_SHAPE", "pad", 0)
        rc = proc.wait(PEER_TIMEOUT)
        proc.assert_clean_failure(rc, "BAD_SHAPE")
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    finally:
        proc.kill()
        srv.close()


def test_a_decoder_defect_does_not_end_a_listening_server(monkeypatch):
    """Whatever escapes the decoder (it should raise only ProtocolError) is answered with
    ERROR INTERNAL, and the server goes on listening."""
    from protocol import codec
    from protocol.server_session import ServerSession

    real = codec.decode

    def flaky(frames, *args, **kw):
        if peek_name(frames) == "bad":
            raise OverflowError("boom")
        return real(frames, *args, **kw)

    def peek_name(frames):
        h = codec.peek_header(frames)
        return (h or {}).get("fields", {}).get("name")

    monkeypatch.setattr(codec, "decode", flaky)
    srv = ServerSocket("tcp://127.0.0.1:*")
    session = ServerSession(srv)
    got = []
    t = threading.Thread(target=lambda: got.append(session.accept(timeout_s=10)))
    t.start()
    bad, good = WorkerSocket(srv.endpoint), WorkerSocket(srv.endpoint)
    try:
        bch = bad.channel()
        bch.send("HELLO", dict(HELLO, name="bad"))
        frames = bch.recv_frames(10)
        err = decode(frames, 1 << 30)
        assert (err.type, err["name"]) == ("ERROR", "INTERNAL")
        assert "OverflowError" in err["message"]
        good.channel().send("HELLO", dict(HELLO, name="good"))
        t.join(10)
        assert got and got[0]["name"] == "good"
    finally:
        if session.chan is not None:
            session.chan.close()
        for s in (bad, good, srv):
            s.close()


def test_an_unexpected_failure_in_a_worker_session_is_an_internal_error_to_the_server(monkeypatch):
    from protocol.worker_session import WorkerHandler, WorkerSession

    srv = ServerSocket("tcp://127.0.0.1:*")
    wrk = WorkerSocket(srv.endpoint)
    session = WorkerSession(wrk, WorkerHandler())

    def broken(msg):
        raise TypeError("boom")

    monkeypatch.setattr(session, "_check_welcome", broken)
    errors = []

    def run():
        try:
            session.run(10)
        except CosimError as exc:
            errors.append(str(exc))

    t = threading.Thread(target=run)
    t.start()
    try:
        ident, frames = srv.wait_first(10)
        welcome = {
            "session": "s",
            "version": [1, 0],
            "capabilities": [],
            "heartbeat_ms": 200,
            "timeout_ms": 5000,
            "max_message_bytes": 1 << 30,
        }
        srv.send_to(ident, encode("WELCOME", 0, welcome, re=0))
        got = srv.wait_first(10)
        assert got is not None
        err = decode(got[1], 1 << 30)
        assert (err.type, err["name"]) == ("ERROR", "INTERNAL") and "boom" in err["message"]
        t.join(10)
        assert errors == ["INTERNAL: TypeError in the worker session: boom"]
    finally:
        wrk.close()
        srv.close()


def test_a_frame_above_the_local_limit_drops_the_connection_before_it_is_buffered():
    """ZMQ_MAXMSGSIZE is the local limit: libzmq drops the sender's connection instead of
    buffering such a frame; the sender sees PEER_GONE at once (no hang), the server nothing,
    and it still accepts the next worker."""
    limit = 1 << 20
    srv = ServerSocket("tcp://127.0.0.1:*", max_message_bytes=limit)
    big, good = WorkerSocket(srv.endpoint), WorkerSocket(srv.endpoint)
    try:
        ch = big.channel()
        h = header(
            "HELLO", 0, HELLO, arrays=[{"name": "pad", "dtype": "|u1", "shape": [limit + 1]}]
        )
        ch.send_frames(raw(h, bytes(limit + 1)))
        t0 = time.monotonic()
        with pytest.raises(PeerGone, match="lost"):
            ch.recv(10)
        assert time.monotonic() - t0 < 5
        assert srv.wait_first(0.3) is None  # nothing was delivered
        gch = good.channel()  # the server's socket serves the next connection as before
        gch.send("HELLO", HELLO)
        got = srv.wait_first(10)
        assert got is not None and decode(got[1], limit).type == "HELLO"
        ch.close()
        gch.close()
    finally:
        for s in (big, good, srv):
            s.close()


def test_a_huge_negotiated_time_out_does_not_overflow_the_poll(pair):
    srv, sch, wrk, wch = pair
    sch.negotiated((1, 0), 50, 2**64 - 1, 1 << 20)
    assert sch.recv(0.2) is None  # heartbeats only
    from protocol.channel import poll_ms

    assert poll_ms(1.8e16) == 2**31 - 1 and poll_ms(0.0101) == 11


def test_protocol_errors_are_the_only_decode_failures_in_a_channel(pair):
    srv, sch, wrk, wch = pair
    h = _with_empty_array(header("HEARTBEAT", 1), [0, 2**63])
    wch.send_frames(raw(h, b""))
    with pytest.raises(ProtocolError) as ei:
        sch.recv(5)
    assert (ei.value.code, ei.value.field, ei.value.seq) == (ErrorCode.BAD_SHAPE, "pad", 1)


# -- a message over the limit is cut as its frames are taken off the socket -------------------


def _pads(n: int, size: int) -> tuple[list, list[bytes]]:
    return (
        [{"name": f"p{i}", "dtype": "|u1", "shape": [size]} for i in range(n)],
        [bytes(size)] * n,
    )


def test_a_message_over_the_limit_is_cut_as_its_frames_arrive():
    """Frames that are each below the limit but together above it: the receiver keeps the
    header and the frames within the limit, releases the others as it reads them, and the
    decoder answers TOO_LARGE with the whole's size and the header's seq, as for the whole."""
    import zmq

    from protocol.channel import CutFrames

    limit = 1 << 20
    srv = ServerSocket("tcp://127.0.0.1:*", max_message_bytes=limit)
    d = zmq.Context.instance().socket(zmq.DEALER)
    d.connect(srv.endpoint)
    try:
        descs, pads = _pads(3, 600_000)
        frames = raw(header("HELLO", 0, HELLO, arrays=descs), *pads)
        d.send_multipart(frames)
        ident, got = srv.wait_first(10)
        assert isinstance(got, CutFrames) and len(got) == 2  # header + the first pad
        assert got.count == 4 and got.total == sum(map(len, frames))
        with pytest.raises(ProtocolError) as exc:
            decode(got, limit)
        whole = pytest.raises(ProtocolError, decode, frames, limit).value
        assert exc.value.code == whole.code == ErrorCode.TOO_LARGE and exc.value.seq == 0
        assert str(exc.value) == str(whole)
        # more frames than a message can have: cut after 33, the code and message of the whole
        frames = raw(header("HELLO", 0, HELLO), *[b"x"] * 40)
        d.send_multipart(frames)
        ident, got = srv.wait_first(10)
        assert isinstance(got, CutFrames) and len(got) == 33 and got.count == 41
        whole = pytest.raises(ProtocolError, decode, frames, limit).value
        assert str(pytest.raises(ProtocolError, decode, got, limit).value) == str(whole)
        # in a channel: the same, and the next message is read as usual
        chan = srv.channel(ident)
        descs, pads = _pads(2, 700_000)
        d.send_multipart(raw(header("HEARTBEAT", 0, arrays=descs), *pads))
        with pytest.raises(ProtocolError, match="exceeds the limit") as exc:
            chan.recv(10)
        assert exc.value.code == ErrorCode.TOO_LARGE
        d.send_multipart(encode("HEARTBEAT", 0))
        d.send_multipart(encode("BYE", 1, {"code": 0, "reason": "done"}))
        assert chan.recv(10).type == "BYE"
        chan.close()
    finally:
        d.close(linger=0)
        srv.close()


def test_a_listening_server_answers_a_cut_message_and_goes_on():
    import zmq

    from protocol.server_session import ServerSession

    limit = 1 << 20
    srv = ServerSocket("tcp://127.0.0.1:*", max_message_bytes=limit)
    session = ServerSession(srv, max_message_bytes=limit)
    d = zmq.Context.instance().socket(zmq.DEALER)
    d.connect(srv.endpoint)
    good = WorkerSocket(srv.endpoint)
    try:
        descs, pads = _pads(3, 600_000)
        d.send_multipart(raw(header("HELLO", 0, HELLO, arrays=descs), *pads))
        gch = good.channel()
        time.sleep(0.3)
        gch.send("HELLO", HELLO)
        assert session.accept(10).type == "HELLO"  # the good worker, after the cut one
        assert d.poll(5000)
        err = decode(d.recv_multipart(), limit)
        assert (err.type, err["name"]) == ("ERROR", "TOO_LARGE")
        gch.close()
    finally:
        d.close(linger=0)
        good.close()
        srv.close()
