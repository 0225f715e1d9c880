"""Conformance to FSIC 1.2's capability ``rollback`` (SPEC.md section 21): a STEP with
``redo`` redoes the last answered step from its start state.

The worker tests play the server (any worker: one that does not offer ``rollback`` skips the
tests that need it); the last test plays the worker against a server.
"""

from __future__ import annotations

import numpy as np
import pytest

from ..mock_server import Script
from ..mock_worker import MOCK_MODEL
from ..schema import VERSION, ErrorCode
from ..session import KNOWN_CAPABILITIES
from .conftest import TIMEOUT
from .test_server import _to_first_step
from .test_worker import NODES, _expect_fatal
from .test_worker_rules import _setup_message

pytestmark = pytest.mark.conformance


def _start(start_worker, fluid, rollback=True, substeps=1, minor=VERSION[1], **over):
    """A worker after READY, with ``rollback`` offered (or not) at protocol minor ``minor``
    and the SETUP fields ``over``: (fake server, process, script, READY's dt)."""
    srv, proc = start_worker()
    caps = list(KNOWN_CAPABILITIES) if rollback else ["linearization"]
    srv.session.offer["capabilities"] = caps
    srv.session.offer["version"] = [VERSION[0], minor]
    srv.session.accept(timeout_s=TIMEOUT)
    script = Script(nodes=NODES, fluid=fluid, omega=300.0)
    fields, arrays = _setup_message(script, fluid, substeps=substeps, **over)
    ready = srv.session.setup(fields, arrays, timeout_s=TIMEOUT)
    return srv, proc, script, ready["dt"]


def _need_rollback(srv, proc):
    if "rollback" not in srv.session.capabilities:
        srv.session.bye()
        proc.wait(TIMEOUT)
        pytest.skip("the worker does not offer 'rollback'")


def _perturbed(script, t, dt):
    """A trial surface state for step t: the scripted one a quarter step back."""
    return script.state(t - 0.25 * dt)


def _same(a, b, fluid) -> bool:
    """Bit for bit for the mock fluid; to round-off of the forces' scale for the others
    (a threaded solver may sum in another order)."""
    if fluid.get("model") == MOCK_MODEL:
        return np.array_equal(a, b)
    return np.allclose(a, b, rtol=0, atol=1e-12 * (np.max(np.abs(a)) or 1.0))


# -- section 6.4 --------------------------------------------------------------------------------


@pytest.mark.parametrize("minor", [0, 1, 2])
def test_negotiation_keeps_rollback_only_from_1_2(minor):
    """The reference's rule (protocol.session.negotiate): the lower minor wins, and a
    capability newer than it drops out whatever both sides name."""
    from ..session import negotiate

    side = {"heartbeat_ms": 1000, "timeout_ms": 30000, "max_message_bytes": 1 << 30}
    server = dict(side, version=[VERSION[0], 2], capabilities=["linearization", "rollback"])
    worker = dict(side, version=[VERSION[0], minor], capabilities=["rollback", "linearization"])
    got = negotiate(server, worker)
    assert got["version"] == [VERSION[0], minor]
    want = ["rollback", "linearization"] if minor >= 2 else ["linearization"]
    assert got["capabilities"] == want


def test_rollback_is_not_negotiated_below_1_2(start_worker, worker_fluid):
    srv, proc, _, _ = _start(start_worker, worker_fluid, minor=1)
    assert srv.session.welcome["version"][1] <= 1
    assert "rollback" not in srv.session.capabilities
    srv.session.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


# -- section 21: what a redo computes --------------------------------------------------------


@pytest.mark.parametrize("substeps", [1, 4])
def test_redo_with_the_same_state_gives_the_same_forces(start_worker, worker_fluid, substeps):
    """Step 2, a redo with another state, a redo with step 2's own: its forces again."""
    srv, proc, script, dt = _start(start_worker, worker_fluid, substeps=substeps)
    _need_rollback(srv, proc)
    if substeps > 1 and "subcycling" not in srv.session.capabilities:
        pytest.skip("the worker does not offer 'subcycling'")
    s = srv.session
    s.step(1, dt, dt, *script.state(dt))
    x2, v2 = script.state(2 * dt)
    f2 = np.array(s.step(2, 2 * dt, dt, x2, v2)["f"])
    fp = np.array(s.step(2, 2 * dt, dt, *_perturbed(script, 2 * dt, dt), redo=True)["f"])
    assert not np.allclose(fp, f2, rtol=1e-9, atol=0), "the redo ignored its surface state"
    again = np.array(s.step(2, 2 * dt, dt, x2, v2, redo=True)["f"])
    assert _same(again, f2, worker_fluid), "a redo with the same state gave other forces"
    s.step(3, 3 * dt, dt, *script.state(3 * dt))  # and the run goes on
    s.bye()
    assert proc.wait(TIMEOUT) == 0, proc.stderr


def test_redo_restarts_from_the_step_start(start_worker, worker_fluid):
    """Steps 1, 2, 3 plain, and 1, 2 (trial), redo 2, 3 in a second worker: the same forces
    at step 3 (the trial left nothing behind)."""
    runs = []
    for trial in (False, True):
        srv, proc, script, dt = _start(start_worker, worker_fluid)
        _need_rollback(srv, proc)
        s = srv.session
        s.step(1, dt, dt, *script.state(dt))
        if trial:
            s.step(2, 2 * dt, dt, *_perturbed(script, 2 * dt, dt))
            s.step(2, 2 * dt, dt, *_perturbed(script, 2.1 * dt, dt), redo=True)
        s.step(2, 2 * dt, dt, *script.state(2 * dt), redo=trial)
        runs.append(np.array(s.step(3, 3 * dt, dt, *script.state(3 * dt))["f"]))
        s.bye()
        assert proc.wait(TIMEOUT) == 0, proc.stderr
    assert _same(runs[1], runs[0], worker_fluid), "the trial step changed the next one"


@pytest.mark.parametrize("dt, substeps", [("server", 1), ("server", 4), ("worker", 1)])
def test_redo_is_a_first_try_with_its_state(start_worker, worker_fluid, dt, substeps):
    """Steps 1, 2 (trial), redo 2 with step 2's state, 3; a second worker steps 1, 2, 3 with
    those states at once: the same FORCES (and dfdv) at the redo and at step 3, so that a
    worker that keeps work across the sub-iterations keeps only what the surfaces do not
    change. The coupling step is the server's (SETUP dt > 0: an SPH worker sub-cycles it) or
    the worker's (SETUP dt 0: one fluid step of the SPH worker)."""
    over = {"dt": 0.0} if dt == "worker" else {}
    runs = []
    for trial in (True, False):
        srv, proc, script, dt = _start(start_worker, worker_fluid, substeps=substeps, **over)
        _need_rollback(srv, proc)
        if substeps > 1 and "subcycling" not in srv.session.capabilities:
            pytest.skip("the worker does not offer 'subcycling'")
        s = srv.session
        lin = "linearization" in s.capabilities
        s.step(1, dt, dt, *script.state(dt), linearization=lin)
        if trial:
            s.step(2, 2 * dt, dt, *_perturbed(script, 2 * dt, dt), linearization=lin)
        out = [s.step(2, 2 * dt, dt, *script.state(2 * dt), redo=trial, linearization=lin)]
        out.append(s.step(3, 3 * dt, dt, *script.state(3 * dt), linearization=lin))
        runs.append(out)
        s.bye()
        assert proc.wait(TIMEOUT) == 0, proc.stderr
    for k, what in enumerate(("the redo", "the step after it")):
        got, want = runs[0][k], runs[1][k]
        assert _same(np.array(got["f"]), np.array(want["f"]), worker_fluid), (
            f"{what}: other forces than a first try with the same surface state"
        )
        if want.get("dfdv") is not None:
            assert np.array_equal(got["dfdv_rows"], want["dfdv_rows"]), what
            assert np.array_equal(got["dfdv_cols"], want["dfdv_cols"]), what
            assert _same(np.array(got["dfdv"]), np.array(want["dfdv"]), worker_fluid), what


# -- sections 6.5 and 10.3: refused redos ---------------------------------------------------


def _step_fields(step, t, dt, redo=True):
    return {"step": step, "t": float(t), "dt": float(dt), "redo": redo}


def test_redo_without_rollback_is_unsupported(start_worker, worker_fluid):
    srv, proc, script, dt = _start(start_worker, worker_fluid, rollback=False)
    assert "rollback" not in srv.session.capabilities
    x, v = script.state(dt)
    srv.session.step(1, dt, dt, x, v)
    srv.chan.send("STEP", _step_fields(1, dt, dt), {"x": x, "v": v})  # past the session
    _expect_fatal(srv, proc, ErrorCode.UNSUPPORTED, "redo")


@pytest.mark.parametrize("what", ["step", "t", "dt"])
def test_redo_of_another_step_is_bad_field(start_worker, worker_fluid, what):
    srv, proc, script, dt = _start(start_worker, worker_fluid)
    _need_rollback(srv, proc)
    x, v = script.state(dt)
    srv.session.step(1, dt, dt, x, v)
    fields = _step_fields(1, dt, dt)
    fields[what] = {"step": 2, "t": 2 * dt, "dt": 0.5 * dt}[what]
    srv.chan.send("STEP", fields, {"x": x, "v": v})
    _expect_fatal(srv, proc, ErrorCode.BAD_FIELD, what)


def test_redo_before_any_step_is_bad_field(start_worker, worker_fluid):
    srv, proc, script, dt = _start(start_worker, worker_fluid)
    _need_rollback(srv, proc)
    x, v = script.state(dt)
    srv.chan.send("STEP", _step_fields(1, dt, dt), {"x": x, "v": v})
    _expect_fatal(srv, proc, ErrorCode.BAD_FIELD, "step")


# -- section 21: the server's side -----------------------------------------------------------


@pytest.mark.parametrize("offer", [False, True])
def test_server_sends_redo_only_with_rollback(start_server, offer):
    """Without 'rollback' no STEP carries ``redo``; with it, a redo repeats the last STEP's
    step, t and dt (the mock server redoes every step; another server may never)."""
    caps = ["linearization", "rollback"] if offer else ["linearization"]
    fw, proc, _ = start_server()
    setup, msg = _to_first_step(fw, capabilities=caps)
    last, done, redos = None, 0, 0
    while msg.type != "BYE":
        if msg.type == "STEP":
            if msg.get("redo"):
                assert offer, "STEP with redo, but 'rollback' was not negotiated"
                assert last is not None, "a redo before any step was answered"
                assert (msg["step"], msg["t"], msg["dt"]) == last, "a redo of another step"
                redos += 1
            else:
                assert msg["step"] == done + 1, f"STEP {msg['step']}, expected {done + 1}"
                done += 1
            last = (msg["step"], msg["t"], msg["dt"])
            fw.forces(msg)
        elif msg.type == "SNAPSHOT":
            fw.chan.send(
                "SNAPSHOT_DATA", {"index": msg["index"], "t": msg["t"], "files": []}, re=msg.seq
            )
        elif msg.type == "CHECKPOINT":
            fw.chan.send(
                "CHECKPOINT_DONE", {"index": msg["index"], "ref": "x", "bytes": 0}, re=msg.seq
            )
        msg = fw.recv(TIMEOUT)
    fw.chan.send("BYE", {"reason": "acknowledged", "code": 0})
    assert proc.wait(TIMEOUT) == 0, proc.stderr
    assert done > 0
    if not offer:
        assert redos == 0
