"""Conformance of a worker: the suite plays the server (SPEC.md sections 3-13).

Each bad input must be answered with ERROR carrying the right code and naming the field,
and, being fatal, make the worker exit non-zero with a one-line reason and no traceback.
"""

from __future__ import annotations

import time

import msgpack
import numpy as np
import pytest

from ..codec import decode, encode
from ..mock_server import Script, drive
from ..schema import DEFAULT_HEARTBEAT_MS, VERSION, ErrorCode
from .conftest import TIMEOUT
from .harness import PeerProcess, desc, free_port, header, raw, step_frames

pytestmark = pytest.mark.conformance

NODES = 16


def _setup(srv, fluid, nodes=NODES) -> Script:
    srv.session.accept(timeout_s=TIMEOUT)
    script = Script(nodes=nodes, fluid=fluid)
    x0, v0 = script.state(0.0)
    srv.session.setup(
        {
            "dim": 2,
            "t0": 0.0,
            "dt": script.dt,
            "substeps": 1,
            "fluid": fluid,
            "surfaces": [{"name": "disc", "body": "disc", "closed": True}],
        },
        {
            "x": x0,
            "v": v0,
            "node_offsets": np.array([0, nodes], np.int64),
            "segments": script.segments(),
        },
        timeout_s=TIMEOUT,
    )
    return script


def _expect_fatal(srv, proc, code: ErrorCode, field: str | None = None):
    err = srv.recv_error(TIMEOUT)
    assert err["code"] == int(code), f"expected {code.name}, got {err['name']}: {err['message']}"
    assert err["name"] == code.name
    assert err["fatal"] is True
    if field is not None:
        assert err.get("field") == field or field in err["message"], (
            f"ERROR does not name '{field}': {err.fields}"
        )
    proc.assert_clean_failure(proc.wait(TIMEOUT), code.name)
    return err


# -- the good path ---------------------------------------------------------------------------


def test_hello_is_first_and_valid(start_worker):
    srv, proc = start_worker()
    _, frames = srv.first_message(TIMEOUT)
    msg = decode(frames, 1 << 30)
    assert msg.type == "HELLO" and msg.seq == 0
    assert msg.version[0] == VERSION[0]
    assert msg["heartbeat_ms"] >= 1 and msg["timeout_ms"] >= 1
    assert all(isinstance(c, str) for c in msg["capabilities"])


def test_full_scripted_run_then_bye(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    script = Script(
        nodes=NODES,
        steps=12,
        fluid=worker_fluid,
        linearization=True,
        snapshot_every=5,
        checkpoint_at=6,
    )
    rep = drive(srv.session, script, ready_timeout_s=TIMEOUT)
    assert rep.steps == 12
    srv.session.bye("conformance run complete")
    rc = proc.wait(TIMEOUT)
    assert rc == 0, f"worker exited {rc} after BYE:\n{proc.stderr}"


def test_negotiated_minor_version_is_used(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.offer["version"] = [VERSION[0], 99]  # a server from the future
    hello = srv.session.accept(timeout_s=TIMEOUT)
    assert srv.session.welcome["version"] == [VERSION[0], hello.version[1]]
    x0, v0 = Script(nodes=NODES).state(0.0)
    script = Script(nodes=NODES)
    srv.chan.send(
        "SETUP",
        {
            "dim": 2,
            "t0": 0.0,
            "dt": 1e-3,
            "substeps": 1,
            "fluid": worker_fluid,
            "surfaces": [{"name": "s", "body": "b", "closed": True}],
        },
        {"x": x0, "v": v0, "node_offsets": np.array([0, NODES]), "segments": script.segments()},
    )
    ready = srv.recv_raw(TIMEOUT)  # HEARTBEATs may come first while the worker sets up
    assert ready.type == "READY"
    assert list(ready.version) == srv.session.welcome["version"]


def test_heartbeats_while_idle(start_worker, worker_fluid):
    srv, proc = start_worker(heartbeat_ms=50, timeout_ms=5000)
    _setup(srv, worker_fluid)
    hb_ms = srv.session.welcome["heartbeat_ms"]
    assert hb_ms == max(50, _hello_hb(srv))
    seqs = []
    deadline = time.monotonic() + 12 * hb_ms / 1000 + 1.0
    while time.monotonic() < deadline and len(seqs) < 4:
        frames = srv.chan.recv_frames(0.2)
        if frames is not None:
            m = decode(frames, 1 << 30)
            assert m.type == "HEARTBEAT", f"unexpected {m.type} while idle"
            seqs.append(m.seq)
    assert len(seqs) >= 4, f"only {len(seqs)} heartbeats in {12 * hb_ms} ms (interval {hb_ms})"
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "heartbeat seqs not consecutive"


def _hello_hb(srv) -> int:
    return srv.session.hello["heartbeat_ms"]


def test_unknown_header_keys_and_fields_are_ignored(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": script.dt, "dt": script.dt, "colour": "red"},
        arrays=[desc("x", x), desc("v", v)],
        x_vendor_extension={"a": 1},
    )
    srv.send_raw(raw(h, x.tobytes(), v.tobytes()))
    msg = srv.recv_raw(TIMEOUT)
    assert msg.type == "FORCES" and msg["step"] == 1
    assert msg["f"].shape == (NODES, 2)


def test_unknown_type_gets_nonfatal_error_and_session_goes_on(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    srv.send_raw(raw(header("FROBNICATE", srv.next_seq(), {"level": 3})))
    err = srv.recv_error(TIMEOUT)
    assert err["code"] == ErrorCode.UNKNOWN_TYPE and err["fatal"] is False
    assert "FROBNICATE" in err["message"]
    x, v = script.state(script.dt)
    srv.send_raw(step_frames(srv.next_seq(), 1, script.dt, script.dt, x, v))
    msg = srv.recv_raw(TIMEOUT)
    assert msg.type == "FORCES" and msg.re is not None
    srv.session.state = "IDLE"
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0


# -- rejection and version errors ------------------------------------------------------------


def test_reject_makes_worker_exit_nonzero(start_worker):
    srv, proc = start_worker()
    ident, _ = srv.first_message(TIMEOUT)
    srv.sock.send_to(
        ident,
        encode(
            "REJECT",
            0,
            {
                "code": int(ErrorCode.VERSION_MISMATCH),
                "message": "conformance: we speak 9.0 only",
                "versions": [[9, 0]],
            },
            re=0,
        ),
    )
    proc.assert_clean_failure(proc.wait(TIMEOUT), "VERSION_MISMATCH", "reject")


def test_welcome_with_wrong_major_is_refused(start_worker):
    srv, proc = start_worker()
    ident, _ = srv.first_message(TIMEOUT)
    h = header(
        "WELCOME",
        0,
        {
            "session": "x",
            "version": [VERSION[0] + 1, 0],
            "capabilities": [],
            "heartbeat_ms": DEFAULT_HEARTBEAT_MS,
            "timeout_ms": 30000,
            "max_message_bytes": 1 << 30,
        },
        version=(VERSION[0] + 1, 0),
        re=0,
    )
    srv.sock.send_to(ident, raw(h))
    proc.assert_clean_failure(proc.wait(TIMEOUT), "VERSION_MISMATCH")


# -- bad input after SETUP -------------------------------------------------------------------


def test_garbage_frame(start_worker, worker_fluid):
    srv, proc = start_worker()
    _setup(srv, worker_fluid)
    srv.send_raw([b"\xc1\xffthis is not msgpack"])
    _expect_fatal(srv, proc, ErrorCode.BAD_FRAME)


def test_truncated_frame(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    frames = step_frames(srv.next_seq(), 1, script.dt, script.dt, x, v)
    srv.send_raw([bytes(frames[0])[: len(frames[0]) // 2]])
    _expect_fatal(srv, proc, ErrorCode.BAD_FRAME)


def test_missing_array_frame(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    frames = step_frames(srv.next_seq(), 1, script.dt, script.dt, x, v)
    srv.send_raw(frames[:2])  # the v frame is lost
    _expect_fatal(srv, proc, ErrorCode.BAD_FRAME, "arrays")


@pytest.mark.parametrize("dtype", [">f8", "<c16", "<f2", "O"])
def test_disallowed_dtype(start_worker, worker_fluid, dtype):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    xb = x.astype(">f8").tobytes() if dtype == ">f8" else x.tobytes()
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": script.dt, "dt": script.dt},
        arrays=[{"name": "x", "dtype": dtype, "shape": list(x.shape)}, desc("v", v)],
    )
    srv.send_raw(raw(h, xb, v.tobytes()))
    _expect_fatal(srv, proc, ErrorCode.BAD_DTYPE, "x")


def test_allowed_dtype_not_allowed_for_this_array(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    x4 = x.astype("<f4")
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": script.dt, "dt": script.dt},
        arrays=[desc("x", x4), desc("v", v)],
    )
    srv.send_raw(raw(h, x4.tobytes(), v.tobytes()))
    _expect_fatal(srv, proc, ErrorCode.BAD_DTYPE, "x")


def test_shape_disagrees_with_byte_length(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": script.dt, "dt": script.dt},
        arrays=[desc("x", x), desc("v", v)],
    )
    srv.send_raw(raw(h, x.tobytes()[:-8], v.tobytes()))
    _expect_fatal(srv, proc, ErrorCode.BAD_SHAPE, "x")


def test_shape_disagrees_with_setup(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    srv.send_raw(step_frames(srv.next_seq(), 1, script.dt, script.dt, x[:-1], v[:-1]))
    _expect_fatal(srv, proc, ErrorCode.BAD_SHAPE, "x")


def test_missing_field(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    h = header(
        "STEP", srv.next_seq(), {"step": 1, "dt": script.dt}, arrays=[desc("x", x), desc("v", v)]
    )
    srv.send_raw(raw(h, x.tobytes(), v.tobytes()))
    err = _expect_fatal(srv, proc, ErrorCode.MISSING_FIELD, "t")
    assert "'t'" in err["message"]


def test_bad_field_value(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": "soon", "dt": script.dt},
        arrays=[desc("x", x), desc("v", v)],
    )
    srv.send_raw(raw(h, x.tobytes(), v.tobytes()))
    _expect_fatal(srv, proc, ErrorCode.BAD_FIELD, "t")


def test_out_of_order_sequence_number(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    srv.send_raw(step_frames(srv.next_seq() + 5, 1, script.dt, script.dt, x, v))
    _expect_fatal(srv, proc, ErrorCode.BAD_SEQUENCE, "seq")


def test_message_illegal_in_state(start_worker):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)  # worker now waits for SETUP
    x, v = Script(nodes=NODES).state(0.0)
    srv.send_raw(step_frames(srv.next_seq(), 1, 1e-3, 1e-3, x, v))
    err = _expect_fatal(srv, proc, ErrorCode.ILLEGAL_STATE)
    assert "STEP" in err["message"]


def test_oversize_message(start_worker, worker_fluid):
    srv, proc = start_worker(max_message_bytes=1 << 20)
    script = _setup(srv, worker_fluid)
    assert srv.session.welcome["max_message_bytes"] == 1 << 20
    x, v = script.state(script.dt)
    pad = np.zeros(300_000)  # 2.4 MB
    h = header(
        "STEP",
        srv.next_seq(),
        {"step": 1, "t": script.dt, "dt": script.dt},
        arrays=[desc("x", x), desc("v", v), desc("padding", pad)],
    )
    srv.send_raw(raw(h, x.tobytes(), v.tobytes(), pad.tobytes()))
    _expect_fatal(srv, proc, ErrorCode.TOO_LARGE)


def test_fatal_error_from_server_ends_worker(start_worker, worker_fluid):
    srv, proc = start_worker()
    _setup(srv, worker_fluid)
    srv.chan.send(
        "ERROR",
        {
            "code": int(ErrorCode.SOLVER_FAILURE),
            "name": "SOLVER_FAILURE",
            "message": "conformance: Newton diverged",
            "fatal": True,
        },
    )
    proc.assert_clean_failure(proc.wait(TIMEOUT), "SOLVER_FAILURE")


# -- dead and silent servers -----------------------------------------------------------------


def test_silent_server_times_out(start_worker, worker_fluid):
    srv, proc = start_worker(heartbeat_ms=50, timeout_ms=300, worker_liveness=True)
    _setup(srv, worker_fluid)
    timeout_ms = srv.session.welcome["timeout_ms"]
    srv.go_silent()
    t0 = time.monotonic()
    rc = proc.wait(timeout_ms / 1000 + TIMEOUT)
    waited = time.monotonic() - t0
    proc.assert_clean_failure(rc, "TIMEOUT")
    assert waited >= 0.8 * timeout_ms / 1000, f"worker gave up after {waited:.2f} s"


def test_server_process_killed_mid_run(worker_cmd, worker_fluid, tmp_path):
    fluid_file = tmp_path / "fluid.yaml"
    fluid_file.write_text(__import__("yaml").safe_dump(worker_fluid))
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    server = PeerProcess(
        "{python} -m protocol.mock_server --bind {endpoint} --steps 10000000 "
        f"--nodes {NODES} --fluid {fluid_file} --wait {TIMEOUT:g}",
        endpoint,
    )
    worker = PeerProcess(worker_cmd, endpoint)
    try:
        _wait_running(server, worker)
        server.kill()  # SIGKILL: no BYE, no ERROR, just a dropped connection
        t0 = time.monotonic()
        rc = worker.wait(TIMEOUT)
        worker.assert_clean_failure(rc, "PEER_GONE", "TIMEOUT")
        assert time.monotonic() - t0 < TIMEOUT
    finally:
        server.kill()
        worker.kill()


def _wait_running(server: PeerProcess, worker: PeerProcess) -> None:
    """Wait until the pair is in the step loop (the mock server says "stepping" once READY
    is in; a worker's first SETUP may compile its kernels for minutes on a cold cache)."""
    deadline = time.monotonic() + 5 * TIMEOUT
    while True:
        assert server.proc.poll() is None, f"server exited early:\n{server.stderr}"
        assert worker.proc.poll() is None, f"worker exited early:\n{worker.stderr}"
        if any("stepping" in ln for ln in server.stderr_lines):
            break
        assert time.monotonic() < deadline, "the pair did not start stepping in time"
        time.sleep(0.05)
    time.sleep(0.5)
    assert worker.proc.poll() is None, f"worker exited early:\n{worker.stderr}"


_ = msgpack  # keep the import for users extending the suite with raw frames
