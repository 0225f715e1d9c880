"""Conformance of a server: the suite plays the worker (SPEC.md sections 3-13).

The server under test binds ``{endpoint}``; the suite connects, checks every message it gets,
and feeds it correct or broken replies. Fatal errors must make the server answer ERROR and
exit non-zero with a one-line reason and no traceback; it must never hang.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from ..codec import decode, encode
from ..schema import MIN_TIMEOUT_FACTOR, VERSION, ErrorCode
from .conftest import TIMEOUT
from .harness import FakeWorker, PeerProcess, desc, header, raw

pytestmark = pytest.mark.conformance

MIN_STEPS = 5


def _to_first_step(fw: FakeWorker, **hello):
    fw.handshake(TIMEOUT, **hello)
    setup = fw.ready(TIMEOUT)
    step = fw.recv(TIMEOUT)
    assert step.type == "STEP", f"expected STEP after READY, got {step.type}"
    return setup, step


def _run_to_bye(fw: FakeWorker, setup, msg, done: int = 0) -> int:
    """Answer every request until the server's BYE (``msg``: the first one, ``done``: steps
    already answered); check each STEP. Returns the number of steps answered."""
    n_nodes = setup["x"].shape[0]
    t_prev = setup["t0"]
    while msg.type != "BYE":
        if msg.type == "STEP":
            assert msg["step"] == done + 1, f"STEP {msg['step']}, expected {done + 1}"
            assert msg["t"] > t_prev, "STEP times must increase"
            assert msg["x"].shape == (n_nodes, setup["dim"]) == msg["v"].shape
            assert np.all(np.isfinite(msg["x"])) and np.all(np.isfinite(msg["v"]))
            t_prev, done = msg["t"], done + 1
            fw.forces(msg)
        elif msg.type == "SNAPSHOT":
            fw.chan.send(
                "SNAPSHOT_DATA", {"index": msg["index"], "t": msg["t"], "files": []}, re=msg.seq
            )
        elif msg.type == "CHECKPOINT":
            fw.chan.send(
                "CHECKPOINT_DONE", {"index": msg["index"], "ref": "x", "bytes": 0}, re=msg.seq
            )
        else:
            raise AssertionError(f"unexpected {msg.type} from the server: {msg.fields}")
        msg = fw.recv(TIMEOUT)
    fw.chan.send("BYE", {"reason": "acknowledged", "code": 0})
    return done


def _expect_fatal(fw: FakeWorker, proc: PeerProcess, code: ErrorCode, field: str | None = None):
    err = fw.recv_error(TIMEOUT)
    assert err["code"] == int(code), f"expected {code.name}, got {err['name']}: {err['message']}"
    assert err["fatal"] is True
    if field is not None:
        assert err.get("field") == field or field in err["message"], err.fields
    proc.assert_clean_failure(proc.wait(TIMEOUT), code.name)
    return err


# -- the good path ---------------------------------------------------------------------------


def test_full_session_then_clean_exit(start_server):
    fw, proc, _ = start_server()
    setup, step = _to_first_step(fw)
    assert setup["dim"] == 2 and setup["substeps"] >= 1
    offs = setup["node_offsets"]
    assert offs[0] == 0 and offs[-1] == len(setup["x"]) and len(offs) == len(setup["surfaces"]) + 1
    assert setup["segments"].shape[1] == 2
    steps = _run_to_bye(fw, setup, step)
    assert steps >= MIN_STEPS
    assert proc.wait(TIMEOUT) == 0, proc.stderr


def test_negotiation_rules(start_server):
    fw, proc, _ = start_server()
    w = fw.handshake(
        TIMEOUT,
        heartbeat_ms=333,
        timeout_ms=4444,
        max_message_bytes=3 << 20,
        capabilities=["linearization", "frobnicate"],
    )
    assert w["version"][0] == VERSION[0] and w["version"][1] <= VERSION[1]
    assert w["heartbeat_ms"] >= 333
    assert w["timeout_ms"] >= 4444 and w["timeout_ms"] >= MIN_TIMEOUT_FACTOR * w["heartbeat_ms"]
    assert w["max_message_bytes"] <= 3 << 20
    assert "frobnicate" not in w["capabilities"]
    assert set(w["capabilities"]) <= {"linearization"}
    assert w.re == 0


def test_hello_with_higher_minor_gets_servers_minor(start_server):
    fw, proc, _ = start_server()
    fw.send_raw(raw(header("HELLO", 0, fw.hello_fields(), version=(VERSION[0], 99))))
    msg = fw.recv(TIMEOUT)
    assert msg.type == "WELCOME"
    assert msg["version"][0] == VERSION[0] and msg["version"][1] < 99


def _a_good_worker_completes(endpoint: str, proc: PeerProcess) -> None:
    """After a refused peer, a conforming worker still gets a whole session."""
    good = FakeWorker(endpoint)
    try:
        setup, step = _to_first_step(good)
        _run_to_bye(good, setup, step)
        assert proc.wait(TIMEOUT) == 0, proc.stderr
    finally:
        good.close()


def test_wrong_major_is_rejected_and_server_keeps_listening(start_server):
    fw, proc, endpoint = start_server()
    fw.send_raw(raw(header("HELLO", 0, fw.hello_fields(), version=(VERSION[0] + 1, 0))))
    msg = fw.recv(TIMEOUT)
    assert msg.type == "REJECT" and msg["code"] == ErrorCode.VERSION_MISMATCH
    assert [VERSION[0], VERSION[1]] in msg.get("versions", [[VERSION[0], VERSION[1]]])
    fw.close()
    _a_good_worker_completes(endpoint, proc)


def test_bad_first_message_is_answered_and_server_keeps_listening(start_server):
    fw, proc, endpoint = start_server()
    fw.send_raw([b"\x00\x01garbage"])
    err = fw.recv_error(TIMEOUT)
    assert err["code"] == ErrorCode.BAD_FRAME
    fw.close()
    _a_good_worker_completes(endpoint, proc)


def test_second_worker_is_rejected_busy(start_server):
    fw, proc, endpoint = start_server()
    setup, step = _to_first_step(fw)
    intruder = FakeWorker(endpoint)
    try:
        intruder.chan.send("HELLO", intruder.hello_fields())
        msg = intruder.recv(TIMEOUT)
        assert msg.type == "REJECT" and msg["code"] == ErrorCode.BUSY
    finally:
        intruder.close()
    _run_to_bye(fw, setup, step)
    assert proc.wait(TIMEOUT) == 0, proc.stderr


def test_unknown_type_gets_nonfatal_error_and_session_goes_on(start_server):
    fw, proc, _ = start_server()
    setup, step = _to_first_step(fw)
    fw.send_raw(raw(header("FROBNICATE", fw.chan.send_seq, {})))
    err = fw.recv_error(TIMEOUT)
    assert err["code"] == ErrorCode.UNKNOWN_TYPE and err["fatal"] is False
    _run_to_bye(fw, setup, step)
    assert proc.wait(TIMEOUT) == 0, proc.stderr


def test_unknown_keys_are_ignored(start_server):
    fw, proc, _ = start_server()
    setup, step = _to_first_step(fw)
    arrays = dict(fw.forces_arrays(step), extra=np.ones(3))
    fw.send_raw(
        raw(
            header(
                "FORCES",
                fw.chan.send_seq,
                {"step": 1, "t": step["t"], "mood": 1},
                re=step.seq,
                arrays=[desc(k, a) for k, a in arrays.items()],
                x_vendor=[1, 2],
            ),
            *(a.tobytes() for a in arrays.values()),
        )
    )
    nxt = fw.recv(TIMEOUT)
    assert nxt.type in ("STEP", "SNAPSHOT", "CHECKPOINT", "BYE")
    _run_to_bye(fw, setup, nxt, done=1)
    assert proc.wait(TIMEOUT) == 0, proc.stderr


# -- bad input in the session ----------------------------------------------------------------


def _forces_header(fw, step, arrays, **fields):
    f = {"step": step["step"], "t": step["t"]}
    f.update(fields)
    return header("FORCES", fw.chan.send_seq, f, re=step.seq, arrays=arrays)


def test_garbage_frame(start_server):
    fw, proc, _ = start_server()
    _to_first_step(fw)
    fw.send_raw([b"\xc1\xc1\xc1 not msgpack"])
    _expect_fatal(fw, proc, ErrorCode.BAD_FRAME)


def test_truncated_frame(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    frames = encode("FORCES", fw.chan.send_seq, {"step": 1, "t": step["t"]}, {"f": f}, re=step.seq)
    fw.send_raw([bytes(frames[0])[:-7]])
    _expect_fatal(fw, proc, ErrorCode.BAD_FRAME)


@pytest.mark.parametrize("dtype", ["<f4", ">f8", "<c16"])
def test_disallowed_dtype(start_server, dtype):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros(step["x"].shape, dtype=dtype)
    fw.send_raw(
        raw(
            _forces_header(fw, step, [{"name": "f", "dtype": dtype, "shape": list(f.shape)}]),
            f.tobytes(),
        )
    )
    _expect_fatal(fw, proc, ErrorCode.BAD_DTYPE, "f")


def test_shape_disagrees_with_byte_length(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    fw.send_raw(raw(_forces_header(fw, step, [desc("f", f)]), f.tobytes() + b"\0" * 8))
    _expect_fatal(fw, proc, ErrorCode.BAD_SHAPE, "f")


def test_shape_disagrees_with_setup(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros((len(step["x"]) + 1, 2))
    fw.send_raw(raw(_forces_header(fw, step, [desc("f", f)]), f.tobytes()))
    _expect_fatal(fw, proc, ErrorCode.BAD_SHAPE, "f")


def test_non_finite_forces(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    f[1, 0] = np.nan
    fw.forces(step, f)
    _expect_fatal(fw, proc, ErrorCode.BAD_FIELD, "f")


def test_missing_field(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    h = header("FORCES", fw.chan.send_seq, {"t": step["t"]}, re=step.seq, arrays=[desc("f", f)])
    fw.send_raw(raw(h, f.tobytes()))
    err = _expect_fatal(fw, proc, ErrorCode.MISSING_FIELD, "step")
    assert "'step'" in err["message"]


def test_missing_array(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    fw.send_raw(raw(_forces_header(fw, step, [])))
    _expect_fatal(fw, proc, ErrorCode.MISSING_FIELD, "f")


def test_out_of_order_sequence_number(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    h = _forces_header(fw, step, [desc("f", f)])
    h["seq"] = fw.chan.send_seq + 3
    fw.send_raw(raw(h, f.tobytes()))
    _expect_fatal(fw, proc, ErrorCode.BAD_SEQUENCE, "seq")


def test_reply_to_the_wrong_request(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    f = np.zeros_like(step["x"])
    h = _forces_header(fw, step, [desc("f", f)])
    h["re"] = step.seq + 1
    fw.send_raw(raw(h, f.tobytes()))
    _expect_fatal(fw, proc, ErrorCode.BAD_SEQUENCE, "re")


def test_message_illegal_in_state(start_server):
    fw, proc, _ = start_server()
    fw.handshake(TIMEOUT)
    setup = fw.recv(TIMEOUT)
    assert setup.type == "SETUP"
    f = np.zeros_like(setup["x"])
    fw.chan.send("FORCES", {"step": 1, "t": 1.0}, {"f": f}, re=setup.seq)  # READY expected
    err = _expect_fatal(fw, proc, ErrorCode.ILLEGAL_STATE)
    assert "FORCES" in err["message"]


def test_oversize_message(start_server):
    fw, proc, _ = start_server(max_message_bytes=1 << 20)
    _, step = _to_first_step(fw)
    assert fw.welcome["max_message_bytes"] == 1 << 20
    f = np.zeros_like(step["x"])
    pad = np.zeros(300_000)
    fw.send_raw(
        raw(
            _forces_header(fw, step, [desc("f", f), desc("padding", pad)]),
            f.tobytes(),
            pad.tobytes(),
        )
    )
    _expect_fatal(fw, proc, ErrorCode.TOO_LARGE)


def test_fatal_error_from_worker_ends_server(start_server):
    fw, proc, _ = start_server()
    _to_first_step(fw)
    fw.chan.send(
        "ERROR",
        {
            "code": int(ErrorCode.SOLVER_FAILURE),
            "name": "SOLVER_FAILURE",
            "message": "conformance: SPH diverged at step 1",
            "fatal": True,
        },
    )
    proc.assert_clean_failure(proc.wait(TIMEOUT), "SOLVER_FAILURE")


def test_bye_from_worker_mid_run_ends_server(start_server):
    fw, proc, _ = start_server()
    _to_first_step(fw)
    fw.chan.send(
        "BYE", {"reason": "interrupted: received SIGTERM", "code": int(ErrorCode.INTERRUPTED)}
    )
    msg = fw.recv(TIMEOUT)
    assert msg.type == "BYE", "server must answer BYE with BYE"
    proc.assert_clean_failure(proc.wait(TIMEOUT), "INTERRUPTED", "ended the session")


# -- dead and silent workers -----------------------------------------------------------------


def test_silent_worker_times_out(start_server, server_cmd):
    if "{timeout_ms}" not in server_cmd:
        pytest.skip("server command has no {timeout_ms} placeholder")
    fw, proc, _ = start_server(
        server_heartbeat_ms=50, server_timeout_ms=400, heartbeat_ms=50, timeout_ms=400
    )
    _to_first_step(fw)
    timeout_s = fw.welcome["timeout_ms"] / 1000
    fw.go_silent()
    t0 = time.monotonic()
    rc = proc.wait(timeout_s + TIMEOUT)
    waited = time.monotonic() - t0
    proc.assert_clean_failure(rc, "TIMEOUT")
    assert waited >= 0.8 * timeout_s, f"server gave up after {waited:.2f} s"


def test_worker_process_killed_mid_run(start_server):
    _, proc, endpoint = start_server(connect=False)
    worker = PeerProcess(
        "{python} -m protocol.conformance.peer --connect {endpoint} --delay-s 0.05", endpoint
    )
    try:
        assert worker.wait_for_stdout("step 2", TIMEOUT), (
            f"worker never reached step 2:\n{worker.stderr}\nserver:\n{proc.stderr}"
        )
        worker.kill()  # SIGKILL: no BYE, no ERROR
        t0 = time.monotonic()
        rc = proc.wait(TIMEOUT)
        proc.assert_clean_failure(rc, "PEER_GONE", "TIMEOUT")
        assert time.monotonic() - t0 < TIMEOUT
    finally:
        worker.kill()


_ = decode
