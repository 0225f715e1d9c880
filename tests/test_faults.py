"""Faults of a coupled run that the server must report plainly, and the end of its time span.

- a local worker that dies (before HELLO, or killed at step 0): the server's one error line
  says how the child ended (its exit status or signal) and where its output went;
- a time.dt that does not divide time.end: the run lands on time.end (mock-drag fluid);
- SIGSTOP of the worker or of the server mid-run (benchmarks/fault_detection.py, which
  also measures the times of docs/reliability.md): the other side reports TIMEOUT after about
  the negotiated time-out, in one line, and the results flushed before the fault stay intact.
"""

from __future__ import annotations

import shlex
import sys

import h5py
import numpy as np
import pytest
import yaml

from benchmarks.fault_detection import problems, run_fault

pytestmark = [pytest.mark.e2e]

PY = sys.executable

#: a worker that joins (HELLO) and then dies when SETUP arrives, as it says in argv[2]
DYING_WORKER = """
import os, signal, sys
from protocol.mock_worker import MockDragWorker
from protocol.process import run_worker

class Dying(MockDragWorker):
    def setup(self, msg):
        if sys.argv[2] == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        os._exit(3)

sys.exit(run_worker(Dying(), sys.argv[1], prog="dying-worker"))
"""


@pytest.fixture
def case(tmp_path, shipped_case):
    """The spring-disc demo (mock-drag fluid) over 0.02 s; ``case(**time)`` edits its time."""

    def make(**time):
        c = shipped_case("demo_spring_disc")
        c["time"].update({"end": 0.02, **time})
        c["output"] = {"file": str(tmp_path / "out.h5")}
        p = tmp_path / "case.yaml"
        p.write_text(yaml.safe_dump(c))
        return p

    return make


def _one_error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.strip().splitlines() if "error" in ln]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


@pytest.mark.parametrize(
    "how, says", [("kill", "was killed by SIGKILL"), ("exit", "exited with status 3")]
)
def test_local_worker_dying_at_step_0_is_reported(how, says, case, tmp_path, run_case):
    script = tmp_path / "dying.py"
    script.write_text(DYING_WORKER)
    cmd = f"{shlex.quote(PY)} {shlex.quote(str(script))} {{endpoint}} {how}"
    r = run_case(case(), tmp_path / "out.h5", "--worker-cmd", cmd, "--wait", "30", timeout=120)
    assert r.returncode == 1
    line = _one_error_line(r.stderr)
    assert "PEER_GONE" in line and says in line and "local worker (pid" in line, line
    assert "stderr" in line, line  # where its output went


def test_local_worker_dying_before_hello_is_reported(case, tmp_path, run_case):
    cmd = f"{shlex.quote(PY)} -c 'import os; os._exit(4)'"
    r = run_case(case(), tmp_path / "out.h5", "--worker-cmd", cmd, "--wait", "30", timeout=120)
    assert r.returncode == 1
    line = _one_error_line(r.stderr)
    assert "exited with status 4 before saying HELLO" in line and "stderr" in line, line


@pytest.mark.parametrize("dt, steps", [(3e-3, 7), (1.0e-3, 20), (0.03, 1), (2.000125e-4, 100)])
def test_run_lands_on_time_end(dt, steps, case, tmp_path, run_case):
    r = run_case(
        case(dt=dt),
        tmp_path / "out.h5",
        "--worker-cmd",
        f"{shlex.quote(PY)} -m protocol.mock_worker --connect {{endpoint}}",
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    fitted = abs(steps * dt - 0.02) > 1e-12
    assert ("does not divide time.end" in r.stderr) is fitted, r.stderr
    with h5py.File(tmp_path / "out.h5", "r") as f:
        t = f["time"][:]
        assert f.attrs["complete"]
    assert len(t) == steps + 1
    if fitted:  # exactly; a step that divides time.end keeps the round-off of its sum
        assert t[-1] == 0.02
    else:
        assert t[-1] == pytest.approx(0.02, rel=1e-14)
    np.testing.assert_allclose(np.diff(t), 0.02 / steps, rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["worker", "server"])
def test_sigstop_is_reported_within_the_time_out(victim, tmp_path):
    """The other side: TIMEOUT after about 500 ms, one line; the stopped side, continued: the
    peer's ERROR or the lost link, in one line; the results intact (problems())."""
    o = run_fault(f"stop-{victim}", tmp_path, heartbeat_ms=100, timeout_ms=500)
    assert not problems(o), "\n".join(problems(o))


@pytest.mark.slow
def test_a_continued_worker_reads_the_servers_error_before_timing_out(tmp_path):
    """A worker stopped for 3 s (1 s heartbeats) wakes past its own time-out: it must first
    read what arrived meanwhile, the server's ERROR TIMEOUT, not blame the server (its poll
    returned before libzmq's I/O thread had delivered it: 2 of 3 runs before the fix)."""
    o = run_fault("stop-worker", tmp_path, heartbeat_ms=1000, timeout_ms=3000)
    assert not problems(o), "\n".join(problems(o))
    assert "peer reports TIMEOUT" in o.line("worker"), o.line("worker")


@pytest.mark.slow
def test_sigstop_is_found_by_the_negotiated_time_out(tmp_path):
    """The server asks for 100/500 ms, the worker 50/1000 ms: WELCOME says 100/1000 ms, and
    the server times the stopped worker out by that, not by its own 500 ms."""
    o = run_fault("stop-worker", tmp_path, 100, 500, worker_timing=(50, 1000))
    assert (o.heartbeat_ms, o.timeout_ms) == (100, 1000)
    assert not problems(o), "\n".join(problems(o))
    assert "(time-out 1000 ms)" in o.line("server"), o.line("server")
    assert o.detection_s("server") > 0.6, o.detection_s("server")  # not the local 500 ms


def test_a_stopped_local_worker_is_named_and_killed_at_once():
    """A stopped child does not exit by itself: the server names it as stopped (instead of
    waiting 2 s for an exit that cannot come) and kills it at once when it reaps it (instead
    of after the 15 s grace of a worker that is still finishing)."""
    import signal
    import subprocess
    import time

    from protocol.process import child_failure, is_stopped, reap_worker

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        assert not is_stopped(child.pid)
        assert child_failure(child, wait_s=0.1) is None  # running: nothing to say
        child.send_signal(signal.SIGSTOP)
        for _ in range(200):  # the signal is delivered asynchronously
            if is_stopped(child.pid):
                break
            time.sleep(0.01)
        assert is_stopped(child.pid)
        why = child_failure(child, wait_s=60.0)
        assert why is not None and "is stopped" in why and str(child.pid) in why
        t0 = time.monotonic()
        status = reap_worker(child, 0, "test", timeout_s=60.0)
        assert time.monotonic() - t0 < 30.0  # killed, not waited for (60 s)
        assert child.returncode == -signal.SIGKILL and status == 1
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert not is_stopped(child.pid)  # gone: no /proc entry
