"""Conformance of a worker to the rules FSIC 1.1 settles (SPEC.md section 20), and to
sub-cycling, restart and REJECT ``BUSY``: the suite plays the server.

Each test names the SPEC section it checks. Where 1.1 changed what the 1.0 reference did
(duplicate and ``bin`` keys, descriptor codes, HEARTBEAT before WELCOME, ``restart`` without
``checkpoint``, segments, inline snapshots without particles, ``re_seq`` on a refused SETUP)
the test fails on the 1.0 reference; the others pin down what it already did.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from ..codec import decode, encode
from ..mock_server import Script
from ..mock_worker import MOCK_MODEL, drag_forces, parse_mock_fluid
from ..schema import VERSION, ErrorCode
from .conftest import TIMEOUT
from .harness import Pairs, desc, header, pack, raw, step_frames
from .test_worker import NODES, _expect_fatal, _setup

pytestmark = pytest.mark.conformance


def _setup_message(script: Script, fluid, **over) -> tuple[dict, dict]:
    """SETUP fields and arrays of ``script`` (one closed disc), with ``over`` applied: field
    values, or arrays given by their names."""
    x0, v0 = script.state(0.0)
    fields = {
        "dim": 2,
        "t0": 0.0,
        "dt": script.dt,
        "substeps": 1,
        "fluid": fluid,
        "surfaces": [{"name": "disc", "body": "disc", "closed": True}],
    }
    arrays = {
        "x": x0,
        "v": v0,
        "node_offsets": np.array([0, script.nodes], np.int64),
        "segments": script.segments(),
    }
    for k, v in over.items():
        (arrays if k in arrays else fields)[k] = v
    return fields, arrays


def _step_raw(srv, script, fields=None, arrays=None, top=()) -> list[bytes]:
    """The frames of STEP 1 (raw, unchecked), with ``fields`` replacing the STEP fields,
    ``arrays`` the descriptors and the pairs ``top`` added to the header; ``Pairs`` kept as
    they are."""
    x, v = script.state(script.dt)
    h = Pairs(header("STEP", srv.next_seq()).items())
    h = Pairs((k, v) for k, v in h if k not in ("fields", "arrays"))
    h.append(("fields", fields if fields is not None else {"step": 1, "t": script.dt, "dt": 1e-3}))
    h.append(("arrays", arrays if arrays is not None else [desc("x", x), desc("v", v)]))
    h.extend(top)
    return [pack(h), x.tobytes(), v.tobytes()]


# -- section 4.2, 4.7 step 3: duplicate keys and bin keys ------------------------------------


@pytest.mark.parametrize("where", ["header", "fields", "descriptor"])
def test_duplicate_key_is_bad_frame(start_worker, worker_fluid, where):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    dt = script.dt
    if where == "header":
        frames = _step_raw(srv, script, {"step": 1, "t": dt, "dt": dt}, top=[("type", "STEP")])
    elif where == "fields":
        frames = _step_raw(srv, script, Pairs([("step", 1), ("t", dt), ("dt", dt), ("t", dt)]))
    else:
        d = Pairs([*desc("x", x).items(), ("name", "x")])
        frames = _step_raw(srv, script, {"step": 1, "t": dt, "dt": dt}, [d, desc("v", v)])
    srv.send_raw(frames)
    err = _expect_fatal(srv, proc, ErrorCode.BAD_FRAME)
    assert "twice" in err["message"] or "duplicate" in err["message"], err.fields


@pytest.mark.parametrize("where", ["header", "fields", "nested"])
def test_bin_key_is_bad_frame(start_worker, worker_fluid, where):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    dt = script.dt
    fields = {"step": 1, "t": dt, "dt": dt}
    if where == "header":
        frames = _step_raw(srv, script, fields, top=[(b"x_vendor", 1)])
    elif where == "fields":
        frames = _step_raw(srv, script, Pairs([*fields.items(), (b"colour", "red")]))
    else:
        frames = _step_raw(srv, script, Pairs([*fields.items(), ("x_vendor", {b"k": 1})]))
    srv.send_raw(frames)
    _expect_fatal(srv, proc, ErrorCode.BAD_FRAME)


# -- section 4.7 step 17: descriptor codes ----------------------------------------------------


@pytest.mark.parametrize(
    "change, code, field",
    [
        ({"shape": None}, ErrorCode.MISSING_FIELD, "x"),  # None: the key left out
        ({"dtype": None}, ErrorCode.MISSING_FIELD, "x"),
        ({"dtype": 8}, ErrorCode.BAD_DTYPE, "x"),
        ({"name": ["x"]}, ErrorCode.BAD_FIELD, "arrays"),
    ],
    ids=["no-shape", "no-dtype", "dtype-not-str", "name-not-str"],
)
def test_descriptor_codes(start_worker, worker_fluid, change, code, field):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    d = desc("x", x)
    for k, val in change.items():
        if val is None:
            del d[k]
        else:
            d[k] = val
    dt = script.dt
    srv.send_raw(_step_raw(srv, script, {"step": 1, "t": dt, "dt": dt}, [d, desc("v", v)]))
    err = _expect_fatal(srv, proc, code)
    assert err.get("field") == field, err.fields


# -- sections 4.2 and 4.7 step 13: fields nil -------------------------------------------------


@pytest.mark.parametrize("key", ["fields", "arrays"])
def test_nil_fields_or_arrays_is_bad_field(start_worker, worker_fluid, key):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    dt = script.dt
    f = {"step": 1, "t": dt, "dt": dt}
    frames = _step_raw(srv, script, None if key == "fields" else f)
    h = decode_pairs(frames[0])
    h = Pairs((k, None if k == key else v) for k, v in h)
    srv.send_raw([pack(h), *([] if key == "arrays" else frames[1:])])
    err = _expect_fatal(srv, proc, ErrorCode.BAD_FIELD)
    assert err.get("field") == key, err.fields


def decode_pairs(frame: bytes) -> Pairs:
    import msgpack

    return Pairs(msgpack.unpackb(frame, raw=False).items())


# -- sections 5 and 11.1: re on replies, re_seq on errors -------------------------------------


def test_welcome_without_re_is_bad_sequence(start_worker):
    srv, proc = start_worker()
    ident, frames = srv.first_message(TIMEOUT)
    hello = decode(frames, 1 << 30)
    w = {
        "session": "conformance",
        "version": list(VERSION),
        "capabilities": [],
        "heartbeat_ms": hello["heartbeat_ms"],
        "timeout_ms": max(hello["timeout_ms"], 3 * hello["heartbeat_ms"]),
        "max_message_bytes": hello["max_message_bytes"],
    }
    srv.sock.send_to(ident, raw(header("WELCOME", 0, w)))
    _, got = srv.sock.wait_first(TIMEOUT)
    err = decode(got, 1 << 30)
    assert err.type == "ERROR" and err["code"] == ErrorCode.BAD_SEQUENCE, err.fields
    assert err.get("field") == "re" and err.get("re_seq") == 0, err.fields
    proc.assert_clean_failure(proc.wait(TIMEOUT), "BAD_SEQUENCE")


def test_errors_about_a_message_carry_its_seq(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    x, v = script.state(script.dt)
    seq = srv.next_seq()
    srv.send_raw(step_frames(seq, 1, "soon", script.dt, x, v))
    err = _expect_fatal(srv, proc, ErrorCode.BAD_FIELD, "t")
    assert err.get("re_seq") == seq, err.fields


def test_setup_the_worker_cannot_build_is_answered_with_its_seq(start_worker):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    fields, arrays = _setup_message(Script(nodes=NODES), {"model": "no-such-fluid-model"})
    seq = srv.chan.send("SETUP", fields, arrays)
    err = srv.recv_error(TIMEOUT)
    assert err["code"] in (ErrorCode.BAD_SETUP, ErrorCode.UNSUPPORTED), err.fields
    assert err.get("re_seq") == seq, err.fields
    proc.assert_clean_failure(proc.wait(TIMEOUT))


# -- section 7: before WELCOME ----------------------------------------------------------------


def test_no_welcome_times_out(start_worker, worker_cmd):
    if "{connect_timeout_s}" not in worker_cmd:
        pytest.skip("worker command has no {connect_timeout_s} placeholder")
    srv, proc = start_worker(connect_timeout_s=1)
    srv.first_message(TIMEOUT)  # HELLO, never answered
    t0 = time.monotonic()
    rc = proc.wait(TIMEOUT)
    proc.assert_clean_failure(rc, "TIMEOUT")
    assert time.monotonic() - t0 < TIMEOUT
    got = srv.sock.wait_first(0.5)  # its ERROR, best effort: TIMEOUT if it came
    if got is not None:
        msg = decode(got[1], 1 << 30)
        assert msg.type == "ERROR" and msg["code"] == ErrorCode.TIMEOUT, msg.fields


def test_heartbeat_before_welcome_is_illegal(start_worker):
    srv, proc = start_worker()
    ident, _ = srv.first_message(TIMEOUT)
    srv.sock.send_to(ident, encode("HEARTBEAT", 0))
    _, got = srv.sock.wait_first(TIMEOUT)
    err = decode(got, 1 << 30)
    assert err.type == "ERROR" and err["code"] == ErrorCode.ILLEGAL_STATE, err.fields
    assert err.get("field") == "type" and err.get("re_seq") == 0, err.fields
    proc.assert_clean_failure(proc.wait(TIMEOUT), "ILLEGAL_STATE")


# -- section 13.2: BYE while a message is due -------------------------------------------------


def test_bye_code_0_before_setup_is_answered_and_fails(start_worker):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)  # the worker now waits for SETUP
    srv.chan.send("BYE", {"reason": "conformance: changed my mind", "code": 0})
    msg = srv.recv_raw(TIMEOUT)
    assert msg.type == "BYE", f"worker must answer BYE with BYE, sent {msg.type}"
    proc.assert_clean_failure(proc.wait(TIMEOUT), "PEER_GONE", "ended the session")


# -- sections 6.5, 10.3, 14: capabilities in SETUP --------------------------------------------


def test_restart_without_checkpoint_is_unsupported(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.offer["capabilities"] = ["linearization"]
    srv.session.accept(timeout_s=TIMEOUT)
    assert "checkpoint" not in srv.session.capabilities
    fields, arrays = _setup_message(Script(nodes=NODES), worker_fluid, restart="ckpt-0")
    srv.chan.send("SETUP", fields, arrays)  # past ServerSession's own refusal
    _expect_fatal(srv, proc, ErrorCode.UNSUPPORTED, "restart")


def test_substeps_without_subcycling_is_unsupported(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.offer["capabilities"] = ["linearization"]
    srv.session.accept(timeout_s=TIMEOUT)
    fields, arrays = _setup_message(Script(nodes=NODES), worker_fluid, substeps=2)
    srv.chan.send("SETUP", fields, arrays)
    _expect_fatal(srv, proc, ErrorCode.UNSUPPORTED, "substeps")


# -- section 8.1: the coupling step ------------------------------------------------------------


@pytest.mark.parametrize("proposed", ["server's", "worker's"])
def test_ready_dt(start_worker, worker_fluid, proposed):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    script = Script(nodes=NODES, fluid=worker_fluid)
    dt = script.dt if proposed == "server's" else 0.0
    ready = srv.session.setup(*_setup_message(script, worker_fluid, dt=dt), timeout_s=TIMEOUT)
    assert ready["dt"] > 0 and ready["dt_stable"] > 0
    if dt > 0:
        assert ready["dt"] == dt, f"READY dt {ready['dt']!r}, SETUP proposed {dt!r}"
    h = ready["dt"]
    for n in (1, 2):
        x, v = script.state(n * h)
        f = srv.session.step(n, n * h, h, x, v)
        assert f["f"].shape == (NODES, 2)
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


# -- section 8.1 (1.1): segments of closed surfaces -------------------------------------------


@pytest.mark.parametrize("defect", ["no-closing-segment", "across-surfaces", "loop"])
def test_bad_segments_are_bad_field(start_worker, worker_fluid, defect):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    script = Script(nodes=NODES, fluid=worker_fluid)
    seg = script.segments()
    over = {}
    if defect == "no-closing-segment":
        seg = seg[:-1]
    elif defect == "loop":
        seg = np.vstack([seg, [[3, 3]]]).astype(seg.dtype)
    else:  # two closed halves, one segment joining them
        h = NODES // 2
        i = np.arange(h)
        a = np.stack([i, (i + 1) % h], 1)
        seg = np.vstack([a, a + h]).astype(np.int32)
        seg[h - 1] = [h - 1, h]
        over = {
            "surfaces": [{"name": n, "body": n, "closed": True} for n in ("a", "b")],
            "node_offsets": np.array([0, h, NODES], np.int64),
        }
    fields, arrays = _setup_message(script, worker_fluid, segments=seg, **over)
    srv.chan.send("SETUP", fields, arrays)
    _expect_fatal(srv, proc, ErrorCode.BAD_FIELD, "segments")


# -- the mock-drag fluid (section 15.1) -------------------------------------------------------


def test_mock_drag_on_an_open_surface(start_worker, worker_fluid):
    if worker_fluid.get("model") != MOCK_MODEL:
        pytest.skip("the worker is tested with another fluid")
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    x = np.stack([np.linspace(0, 3e-3, 4), np.zeros(4)], 1)  # a straight plate, 1 mm segments
    v = np.tile([0.01, 0.0], (4, 1))
    fields, arrays = _setup_message(
        Script(nodes=4),
        worker_fluid,
        x=x,
        v=v,
        segments=np.array([[0, 1], [1, 2], [2, 3]], np.int32),
        surfaces=[{"name": "plate", "body": "plate", "closed": False}],
    )
    ready = srv.session.setup(fields, arrays, timeout_s=TIMEOUT)
    p = parse_mock_fluid(worker_fluid)
    lengths = np.array([0.5e-3, 1e-3, 1e-3, 0.5e-3])  # ends: half a segment
    want = p["c"] * lengths[:, None] * (p["U"] - v)
    assert np.allclose(ready["f"], want, rtol=1e-12, atol=0), ready["f"]
    assert ready["dt_stable"] == p["dt"] and ready.get("n_particles", 0) == 0
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


def test_mock_drag_refuses_unknown_keys(start_worker, worker_fluid):
    if worker_fluid.get("model") != MOCK_MODEL:
        pytest.skip("the worker is tested with another fluid")
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    fluid = dict(worker_fluid, viscosity=1e-3)
    srv.chan.send("SETUP", *_setup_message(Script(nodes=NODES), fluid))
    err = _expect_fatal(srv, proc, ErrorCode.BAD_SETUP)
    assert "viscosity" in err["message"]


# -- section 9.2 (1.1): inline snapshots of a fluid without particles -------------------------


def test_inline_snapshot_p_is_n_particles(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    if "snapshot" not in srv.session.capabilities:
        pytest.skip("the worker does not offer 'snapshot'")
    script = Script(nodes=NODES, fluid=worker_fluid)
    ready = srv.session.setup(*_setup_message(script, worker_fluid), timeout_s=TIMEOUT)
    x, v = script.state(script.dt)
    srv.session.step(1, script.dt, script.dt, x, v)
    snap = srv.session.snapshot(0, 1, script.dt, inline=True, timeout_s=TIMEOUT)
    ps = {k: a.shape[0] for k, a in snap.arrays.items() if k in ("x", "v", "rho", "p")}
    assert len(set(ps.values())) <= 1, f"inline arrays with different P: {ps}"
    if "n_particles" in ready.fields and ps:
        assert set(ps.values()) == {ready["n_particles"]}, (
            f"READY n_particles {ready['n_particles']} but inline P = {ps}"
        )
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


# -- section 6.5: sub-cycling ------------------------------------------------------------------


def test_subcycling_moves_surfaces_linearly_and_averages_forces(start_worker, worker_fluid):
    srv, proc = start_worker()
    srv.session.accept(timeout_s=TIMEOUT)
    if "subcycling" not in srv.session.capabilities:
        pytest.skip("the worker does not offer 'subcycling'")
    k = 4
    mock = worker_fluid.get("model") == MOCK_MODEL
    # the mock: a large rotation per step, so that the mean differs from the end state's force
    script = Script(nodes=NODES, fluid=worker_fluid, omega=300.0 if mock else 3.0)
    fields, arrays = _setup_message(script, worker_fluid, substeps=k)
    ready = srv.session.setup(fields, arrays, timeout_s=TIMEOUT)
    dt = ready["dt"]
    x0, v0 = script.state(0.0)
    x1, v1 = script.state(dt)
    lin = "linearization" in srv.session.capabilities
    got = srv.session.step(1, dt, dt, x1, v1, linearization=lin)
    assert got["f"].shape == (NODES, 2) and np.all(np.isfinite(got["f"]))
    if mock:
        p, seg = parse_mock_fluid(worker_fluid), script.segments()
        want, dg = np.zeros_like(x0), np.zeros(NODES)
        for j in range(1, k + 1):
            s = j / k
            f, d = drag_forces(x0 + s * (x1 - x0), v0 + s * (v1 - v0), seg, p["U"], p["c"])
            want += f / k
            dg += s * d / k
        assert np.allclose(got["f"], want, rtol=1e-12, atol=1e-15), "f is not the sub-step mean"
        end, _ = drag_forces(x1, v1, seg, p["U"], p["c"])
        assert not np.allclose(got["f"], end, rtol=1e-6), "f is that of t_{n+1} alone"
        if lin:
            blocks = np.zeros((NODES, 2, 2))
            np.add.at(blocks, got["dfdv_rows"], got["dfdv"])
            assert np.allclose(blocks, dg[:, None, None] * np.eye(2), rtol=1e-12, atol=0)
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


# -- section 14: restart -----------------------------------------------------------------------


def test_restart_from_a_checkpoint(start_worker, worker_fluid):
    srv, proc = start_worker()
    script = _setup(srv, worker_fluid)
    if "checkpoint" not in srv.session.capabilities:
        pytest.skip("the worker does not offer 'checkpoint'")
    dt = script.dt
    for n in (1, 2):
        x, v = script.state(n * dt)
        srv.session.step(n, n * dt, dt, x, v)
    ck = srv.session.checkpoint(0, 2, 2 * dt, timeout_s=TIMEOUT)
    assert ck["index"] == 0 and isinstance(ck["ref"], str) and ck["ref"]
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr

    srv2, proc2 = start_worker(tmpdir=proc.tmpdir)  # a new session, the same file system
    srv2.session.accept(timeout_s=TIMEOUT)
    x2, v2 = script.state(2 * dt)
    fields, arrays = _setup_message(script, worker_fluid, t0=2 * dt, x=x2, v=v2)
    fields["restart"] = ck["ref"]
    ready = srv2.session.setup(fields, arrays, timeout_s=TIMEOUT)
    assert ready.get("step", 0) == 2, f"READY step {ready.get('step')} after a restart at 2"
    x, v = script.state(3 * dt)
    f = srv2.session.step(3, 3 * dt, dt, x, v)
    assert f["step"] == 3 and np.all(np.isfinite(f["f"]))
    x, v = script.state(4 * dt)
    srv2.send_raw(step_frames(srv2.next_seq(), 5, 4 * dt, dt, x, v))  # 4 expected
    _expect_fatal(srv2, proc2, ErrorCode.BAD_FIELD, "step")


# -- section 11.4: REJECT BUSY -----------------------------------------------------------------


def test_reject_busy_makes_worker_exit_nonzero(start_worker):
    srv, proc = start_worker()
    ident, _ = srv.first_message(TIMEOUT)
    srv.sock.send_to(
        ident,
        encode(
            "REJECT",
            0,
            {
                "code": int(ErrorCode.BUSY),
                "message": "server is busy with session 5f3c0a9e21b4",
                "versions": [list(VERSION)],
            },
            re=0,
        ),
    )
    proc.assert_clean_failure(proc.wait(TIMEOUT), "BUSY")
    assert srv.sock.wait_first(0.3) is None, "a rejected worker must send nothing more"
