"""Restart after a fault: a run with checkpoints that is faulted after its second one ends
with one clear error line and intact results, and ``mbs-server run --resume`` then finishes
it with the results of the run that was never faulted, bit for bit (every dataset but the
wall times and file names; benchmarks/fault_resume.py runs the scenarios).

The faults: SIGKILL of the worker in the middle of a step (it sleeps in every STEP), SIGSTOP
of the worker (left stopped: its server must kill it), SIGSTOP of the server (continued
once its worker has timed out: it must exit with one line, not hang), SIGKILL of the
server, and a kill in the middle of writing a checkpoint, of the worker's half or of the
server's (the previous checkpoint must stay usable). The server starts its worker (the main
path) or, for the stopped side being continued, it is an external one (``--bind``); the SPH
worker too; and a resumed run faulted again and resumed again. The network cuts are in
tests/test_netfaults.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from benchmarks.fault_resume import (
    LOCAL_FAULTS,
    MOCK_CASE,
    SPH_CASE,
    Layout,
    fault_and_resume,
    gone,
    problems,
    progress,
    reference,
    wait_until,
    worker_gone_early,
    worker_of,
    write_case,
)
from benchmarks.results_check import differences
from mbs_server import restart

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

#: heartbeat and time-out of both sides (ms)
TIMING = (100, 500)


@pytest.fixture(scope="module")
def mock_reference(tmp_path_factory) -> Path:
    """The mock-drag case run without a fault."""
    return reference(Layout("local", "mock-drag", tmp_path_factory.mktemp("ref")), MOCK_CASE)


@pytest.fixture(scope="module")
def sph_reference(tmp_path_factory) -> Path:
    return reference(Layout("local", "sph", tmp_path_factory.mktemp("sph_ref")), SPH_CASE)


def assert_resumed_bit_for_bit(o, ref: Path, out: Path, at_least: int = 8) -> None:
    assert not problems(o, TIMING[1]), "\n".join(problems(o, TIMING[1]))
    n, worst, bad = differences(ref, out)
    assert not bad, f"differ from the uninterrupted run: {bad} (max abs difference {worst})"
    assert n >= at_least and worst == 0.0


@pytest.mark.parametrize("fault", LOCAL_FAULTS)
def test_a_faulted_run_resumes_to_the_uninterrupted_result(fault, mock_reference, tmp_path):
    o = fault_and_resume(fault, Layout("local", "mock-drag", tmp_path, TIMING), MOCK_CASE)
    assert o.ck_step >= 400, o.ck_step  # the second checkpoint or later: the fault after it
    says = "PEER_GONE" if fault.startswith("kill-") else "TIMEOUT"
    side = "worker" if fault.endswith("server") else "server"
    assert says in o.line(side), o.line(side)
    if fault == "stop-server":  # continued, it names its lost worker and how it ended
        assert "PEER_GONE" in o.line("server") and "exited with status 1" in o.line("server")
    if fault == "kill-worker":
        assert "was killed by SIGKILL" in o.line("server"), o.line("server")
    assert_resumed_bit_for_bit(o, mock_reference, tmp_path / "run.h5")


@pytest.mark.parametrize("fault", ["stop-worker", "stop-server"])
def test_an_external_worker_stopped_or_its_server_stopped_resumes(fault, mock_reference, tmp_path):
    """``--bind`` and an external worker: the stopped side is continued once the other has
    ended and must end with one line of its own; the resumed worker, started again with its
    ``--outdir``, finds its checkpoint by the ``ref`` in the server's."""
    o = fault_and_resume(fault, Layout("bind", "mock-drag", tmp_path, TIMING), MOCK_CASE)
    victim = fault.split("-")[1]
    assert o.status[victim] == 1 and o.line(victim), (o.status, o.lines)
    assert_resumed_bit_for_bit(o, mock_reference, tmp_path / "run.h5")


@pytest.mark.parametrize("side", ["worker", "server"])
def test_a_kill_while_a_checkpoint_is_written_leaves_the_previous_one(
    side, mock_reference, tmp_path
):
    """The worker (or the server) dies halfway through writing the third checkpoint: its
    half is a partial file, the checkpoint is not listed, the run resumes from the second
    and writes the third again."""
    seen = {}

    def inspect(out: Path) -> None:
        ck = restart.latest(out)
        seen["latest"] = ck.index, ck.step
        folder = restart.checkpoint_dir(out)
        seen["server_files"] = sorted(p.name for p in folder.glob("mbs_*"))
        seen["worker_files"] = {
            p.name: p.stat().st_size for p in (out.parent / "run_fluid").glob("mock_checkpoint_*")
        }

    fault = f"kill-{side}-in-checkpoint"
    o = fault_and_resume(
        fault, Layout("local", "mock-drag", tmp_path, TIMING), MOCK_CASE, inspect=inspect
    )
    assert seen["latest"] == (1, 400), seen
    if side == "server":  # the partial file is the temporary one; the listed ones are whole
        assert seen["server_files"] == ["mbs_00000.h5", "mbs_00001.h5", "mbs_00002.h5.tmp"]
    else:
        partial = [n for n in seen["worker_files"] if n.endswith("_00002.json")]
        assert len(partial) == 1 and seen["worker_files"][partial[0]] < 12, seen
        assert seen["server_files"] == ["mbs_00000.h5", "mbs_00001.h5"]
    assert_resumed_bit_for_bit(o, mock_reference, tmp_path / "run.h5")
    out = tmp_path / "run.h5"
    assert not list(restart.checkpoint_dir(out).glob("*.tmp"))
    with h5py.File(out, "r") as f:
        assert list(f["checkpoints/index"][:]) == [0, 1, 2, 3, 4]


def test_a_killed_sph_worker_resumes_bit_for_bit(sph_reference, tmp_path):
    """The SPH worker killed in the middle of a step (it spends nearly all its time in
    them): the server starts a new one, which restores its particles from its own
    checkpoint; the snapshots of its field file match too. (A stopped SPH worker ends the
    same way, killed by its server: about 20 s more.)"""
    o = fault_and_resume("kill-worker", Layout("local", "sph", tmp_path, TIMING), SPH_CASE)
    assert "was killed by SIGKILL" in o.line("server"), o.line("server")
    # checkpoints at steps 106, 212, 317 and 423 (the end): killed after the second
    assert o.ck_step in (212, 317), o.ck_step
    assert_resumed_bit_for_bit(o, sph_reference, tmp_path / "run.h5", at_least=6)
    fa = sph_reference.parent / "reference_fluid" / "sph_fields.h5"
    fb = tmp_path / "run_fluid" / "sph_fields.h5"
    with h5py.File(fa, "r") as a, h5py.File(fb, "r") as b:
        assert sorted(a["snapshots"]) == sorted(b["snapshots"]) and len(a["snapshots"]) == 7
        for k in a["snapshots"]:
            for field in ("x", "v", "rho", "p"):
                assert np.array_equal(a["snapshots"][k][field][:], b["snapshots"][k][field][:])


def test_no_resume_while_the_stopped_server_lives(mock_reference, tmp_path):
    """A resume while the server of the run is stopped is refused in one line, the file
    untouched (the stopped server, continued, would write the same checkpoints); once it has
    been continued and has ended, the resume finishes the run."""
    tried = {}

    def during(out: Path) -> None:
        tried["records"] = progress(out)[0]
        tried["pid"] = restart.writer_pid(out)
        r = subprocess.run(
            [sys.executable, "-m", "mbs_server", "run", str(tmp_path / "case.yaml")]
            + ["--resume", str(out), "-q"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        tried["rc"], tried["stderr"] = r.returncode, r.stderr
        tried["after"] = progress(out)[0]

    layout = Layout("local", "mock-drag", tmp_path, TIMING)
    o = fault_and_resume("stop-server", layout, MOCK_CASE, during=during)
    assert tried["rc"] == 2, tried
    assert "cannot resume" in tried["stderr"] and "still going" in tried["stderr"], tried
    assert f"process {tried['pid']}" in tried["stderr"] and "Traceback" not in tried["stderr"]
    assert tried["after"] == tried["records"]
    assert_resumed_bit_for_bit(o, mock_reference, tmp_path / "run.h5")


def test_a_resumed_run_faulted_again_resumes_again(mock_reference, tmp_path):
    """The worker killed after the second checkpoint; the resumed run's server stopped
    after the fourth (continued once its worker timed out); a second resume finishes it."""
    layout = Layout("local", "mock-drag", tmp_path, TIMING)
    case, out = write_case(MOCK_CASE, tmp_path), tmp_path / "run.h5"
    server, _ = layout.start(case, out)
    try:
        worker = worker_of(server)
        wait_until(lambda: progress(out)[2] >= 2 and progress(out)[1] > 450, "2 checkpoints")
        try:
            os.kill(worker, signal.SIGKILL)
        except ProcessLookupError:
            pytest.fail(worker_gone_early(server))
        assert server.wait(60) == 1 and _continued_server_line(server.stderr), server.stderr
    finally:
        server.stop()
    server, _ = layout.start(case, out, resume=True)
    try:
        worker = worker_of(server)
        wait_until(lambda: progress(out)[2] >= 4 and progress(out)[1] > 850, "4 checkpoints")
        server.signal(signal.SIGSTOP)
        wait_until(lambda: gone(worker), "the worker of the stopped server exits")
        server.signal(signal.SIGCONT)
        assert server.wait(60) == 1 and _continued_server_line(server.stderr), server.stderr
    finally:
        server.stop()
    server, _ = layout.start(case, out, resume=True)
    try:
        assert server.wait(60) == 0, server.stderr
    finally:
        server.stop()
    n, worst, bad = differences(mock_reference, out)
    assert not bad and worst == 0.0 and n >= 8, (bad, worst)
    with h5py.File(out, "r") as f:
        assert f.attrs["resumed_from_step"] == 800
        assert list(f["checkpoints/index"][:]) == [0, 1, 2, 3, 4]


def _continued_server_line(err: str) -> bool:
    """One line of the continued server naming the fault: the connection gone (PEER_GONE), or
    the worker's ERROR TIMEOUT when it was delivered before the connection closed (a race,
    both are right; docs/reliability.md)."""
    lines = [ln for ln in err.splitlines() if ln.startswith("mbs-server: error:")]
    return len(lines) == 1 and (
        "PEER_GONE" in lines[0] or "TIMEOUT: peer reports TIMEOUT" in lines[0]
    )
