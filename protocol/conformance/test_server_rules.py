"""Conformance of a server to the rules FSIC 1.1 settles (SPEC.md section 20): the suite
plays the worker.

Each test names the SPEC section it checks. Where 1.1 changed what the 1.0 reference did
(duplicate and ``bin`` keys, descriptor codes, READY's ``dt``) the test fails on the 1.0
reference; the others pin down what it already did.
"""

from __future__ import annotations

import numpy as np
import pytest

from ..schema import ErrorCode
from .conftest import TIMEOUT
from .harness import FakeWorker, Pairs, desc, header, pack, raw
from .test_server import _a_good_worker_completes, _expect_fatal, _run_to_bye, _to_first_step

pytestmark = pytest.mark.conformance


def _forces_raw(fw, step, fields=None, arrays=None, top=()) -> list[bytes]:
    """FORCES answering ``step`` (raw, unchecked): ``fields`` and ``arrays`` (descriptors)
    replace the right ones, the pairs ``top`` are added to the header."""
    f = np.zeros_like(step["x"])
    h = Pairs(
        (k, v)
        for k, v in header("FORCES", fw.chan.send_seq, re=step.seq).items()
        if k not in ("fields", "arrays")
    )
    h.append(("fields", fields if fields is not None else {"step": step["step"], "t": step["t"]}))
    h.append(("arrays", arrays if arrays is not None else [desc("f", f)]))
    h.extend(top)
    return [pack(h), f.tobytes()]


# -- section 4.2, 4.7 step 3 ------------------------------------------------------------------


@pytest.mark.parametrize("where", ["header", "fields"])
def test_duplicate_key_is_bad_frame(start_server, where):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    if where == "header":
        frames = _forces_raw(fw, step, top=[("seq", fw.chan.send_seq)])
    else:
        frames = _forces_raw(fw, step, Pairs([("step", 1), ("t", step["t"]), ("step", 1)]))
    fw.send_raw(frames)
    _expect_fatal(fw, proc, ErrorCode.BAD_FRAME)


@pytest.mark.parametrize("where", ["fields", "nested"])
def test_bin_key_is_bad_frame(start_server, where):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    fields = [("step", 1), ("t", step["t"])]
    extra = (b"mood", 1) if where == "fields" else ("x_vendor", {b"k": 1})
    fw.send_raw(_forces_raw(fw, step, Pairs([*fields, extra])))
    _expect_fatal(fw, proc, ErrorCode.BAD_FRAME)


def test_duplicate_key_in_a_first_message_is_answered_and_server_keeps_listening(start_server):
    fw, proc, endpoint = start_server()
    h = Pairs([*header("HELLO", 0, fw.hello_fields()).items(), ("type", "HELLO")])
    fw.send_raw([pack(h)])
    err = fw.recv_error(TIMEOUT)
    assert err["code"] == ErrorCode.BAD_FRAME and err.seq == 0 and err.re is None
    fw.close()
    _a_good_worker_completes(endpoint, proc)


# -- section 4.7 step 17 ----------------------------------------------------------------------


def test_descriptor_without_shape_is_missing_field(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    fw.send_raw(_forces_raw(fw, step, arrays=[{"name": "f", "dtype": "<f8"}]))
    err = _expect_fatal(fw, proc, ErrorCode.MISSING_FIELD)
    assert err.get("field") == "f", err.fields


# -- section 4.2, step 13 ---------------------------------------------------------------------


def test_nil_fields_is_bad_field(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    frames = _forces_raw(fw, step)
    h = Pairs((k, None if k == "fields" else v) for k, v in _pairs(frames[0]))
    fw.send_raw([pack(h), *frames[1:]])
    err = _expect_fatal(fw, proc, ErrorCode.BAD_FIELD)
    assert err.get("field") == "fields", err.fields


def _pairs(frame: bytes) -> list:
    import msgpack

    return list(msgpack.unpackb(frame, raw=False).items())


# -- sections 5 and 11.1 ----------------------------------------------------------------------


def test_ready_without_re_is_bad_sequence(start_server):
    fw, proc, _ = start_server()
    fw.handshake(TIMEOUT)
    setup = fw.recv(TIMEOUT)
    assert setup.type == "SETUP"
    dt = setup["dt"] if setup["dt"] > 0 else 1e-4
    fw.chan.send("READY", {"dt": dt, "dt_stable": dt})  # no re
    err = _expect_fatal(fw, proc, ErrorCode.BAD_SEQUENCE, "re")
    assert err.get("field") == "re"


def test_errors_about_a_message_carry_its_seq(start_server):
    fw, proc, _ = start_server()
    _, step = _to_first_step(fw)
    seq = fw.chan.send_seq
    fw.send_raw(_forces_raw(fw, step, {"step": 1, "t": "late"}))
    err = _expect_fatal(fw, proc, ErrorCode.BAD_FIELD, "t")
    assert err.get("re_seq") == seq, err.fields


# -- section 7.1 ------------------------------------------------------------------------------


def test_heartbeat_as_first_message_is_illegal_and_server_keeps_listening(start_server):
    fw, proc, endpoint = start_server()
    fw.send_raw(raw(header("HEARTBEAT", 0)))
    err = fw.recv_error(TIMEOUT)
    assert err["code"] == ErrorCode.ILLEGAL_STATE and err.get("field") == "type", err.fields
    fw.close()
    _a_good_worker_completes(endpoint, proc)


# -- section 13.2 -----------------------------------------------------------------------------


def test_bye_code_0_while_forces_are_due_is_answered_and_fails(start_server):
    fw, proc, _ = start_server()
    _to_first_step(fw)
    fw.chan.send("BYE", {"reason": "conformance: done early", "code": 0})
    msg = fw.recv(TIMEOUT)
    assert msg.type == "BYE", "server must answer BYE with BYE"
    proc.assert_clean_failure(proc.wait(TIMEOUT), "PEER_GONE", "ended the session")


# -- sections 6.5 and 14: capabilities in SETUP -----------------------------------------------


def test_setup_uses_only_negotiated_capabilities(start_server):
    fw, proc, _ = start_server()
    fw.handshake(TIMEOUT, capabilities=[])
    setup = fw.recv(TIMEOUT)
    assert setup.type == "SETUP"
    assert setup["substeps"] == 1, "substeps > 1 without 'subcycling'"
    assert "restart" not in setup.fields, "restart without 'checkpoint'"


# -- section 8.1: the coupling step -----------------------------------------------------------


def test_ready_dt_other_than_setup_dt_is_bad_field(start_server):
    fw, proc, _ = start_server()
    fw.handshake(TIMEOUT)
    setup = fw.recv(TIMEOUT)
    if setup["dt"] == 0:
        pytest.skip("the server lets the worker choose the step")
    fw.chan.send("READY", {"dt": 2 * setup["dt"], "dt_stable": setup["dt"]}, re=setup.seq)
    _expect_fatal(fw, proc, ErrorCode.BAD_FIELD, "dt")


def test_steps_have_readys_dt(start_server):
    fw, proc, _ = start_server()
    fw.handshake(TIMEOUT)
    setup = fw.ready(TIMEOUT)
    dt = setup["dt"] if setup["dt"] > 0 else 1e-4  # what FakeWorker.ready answered
    msg, steps = fw.recv(TIMEOUT), []
    while msg.type != "BYE":
        if msg.type == "STEP":
            steps.append(msg["dt"])
            fw.forces(msg)
        else:
            _run_to_bye(fw, setup, msg, done=len(steps))
            break
        msg = fw.recv(TIMEOUT)
    else:
        fw.chan.send("BYE", {"reason": "acknowledged", "code": 0})
    assert proc.wait(TIMEOUT) == 0, proc.stderr
    assert steps, "no STEP"
    assert all(h == dt for h in steps[:-1]), f"STEP dt {steps} with READY dt {dt}"
    assert abs(steps[-1] - dt) <= 1e-9 * dt or steps[-1] < dt, steps[-1]


_ = FakeWorker
