"""Transport and roles: endpoints, negotiation, heartbeats from a busy thread, liveness."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from protocol.errors import PeerGone, PeerTimeout
from protocol.roles import all_finite, negotiate
from protocol.schema import MAX_HEARTBEAT_MS, MIN_HEARTBEAT_MS, MIN_TIMEOUT_FACTOR
from protocol.transport import (
    ServerSocket,
    WorkerSocket,
    allowed_cpus,
    normalize_endpoint,
    parse_cpus,
)


@pytest.mark.parametrize("addr, bind, expected", [
    ("server", False, "tcp://server:5555"),
    ("server:6000", False, "tcp://server:6000"),
    ("tcp://10.0.0.2:7", False, "tcp://10.0.0.2:7"),
    ("tcp://*:5555", True, "tcp://*:5555"),
    ("127.0.0.1:*", True, "tcp://127.0.0.1:*"),
    ("ipc:///tmp/x", False, "ipc:///tmp/x"),
    ("[::1]:5000", False, "tcp://[::1]:5000"),
])
def test_normalize_endpoint(addr, bind, expected):
    assert normalize_endpoint(addr, bind=bind) == expected


@pytest.mark.parametrize("addr, bind, match", [
    ("", False, "empty"), ("udp://h:1", False, "only tcp"), ("tcp://*:5", False, "--bind"),
    ("h:notaport", False, "invalid port"), ("h:*", False, "wildcard"),
])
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
            if (len(new) == 2 and all(c == {cpu} for c in new.values())
                    or time.monotonic() > deadline):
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
    s = {"version": [1, 3], "heartbeat_ms": 500, "timeout_ms": 2000,
         "max_message_bytes": 1 << 24, "capabilities": ["linearization", "snapshot"]}
    w = {"version": [1, 1], "heartbeat_ms": 800, "timeout_ms": 1000,
         "max_message_bytes": 1 << 22, "capabilities": ["snapshot", "teleport"]}
    n = negotiate(s, w)
    assert n["version"] == [1, 1]  # the lower minor wins
    assert n["heartbeat_ms"] == 800  # the longer interval wins
    assert n["timeout_ms"] == max(2000, MIN_TIMEOUT_FACTOR * 800)
    assert n["max_message_bytes"] == 1 << 22  # the smaller limit wins
    assert n["capabilities"] == ["snapshot"]  # both must name it
    assert negotiate(dict(s, heartbeat_ms=1), dict(w, heartbeat_ms=1))["heartbeat_ms"] == \
        MIN_HEARTBEAT_MS
    assert negotiate(dict(s, heartbeat_ms=10**9), w)["heartbeat_ms"] == MAX_HEARTBEAT_MS


@pytest.fixture
def pair():
    srv = ServerSocket("tcp://127.0.0.1:*")
    wrk = WorkerSocket(srv.endpoint)
    wch = wrk.channel()
    wch.send("HELLO", {"name": "t", "capabilities": [], "heartbeat_ms": 50,
                       "timeout_ms": 400, "max_message_bytes": 1 << 20})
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
    from protocol.transport import defer_or_raise, signal_safe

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
