"""Coupled checkpoint and restart (``mbs-server run --resume``): a run killed with SIGKILL
after a checkpoint and resumed from it ends with the results of the run that was never
interrupted, bit for bit; checkpoints that do not belong to the run are refused by name."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from benchmarks.fault_resume import SPH_CASE
from benchmarks.results_check import differences
from mbs_server import restart
from mbs_server.case import load_case
from mbs_server.case_build import build_system

DISC = {
    "name": "disc_resume",
    "time": {"end": 1.0, "dt": 1.0e-3},
    "bodies": [
        {
            "type": "rigid",
            "name": "disc",
            "density": 1000.0,
            "position": [0.0, 0.0],
            "surface": {"type": "circle", "radius": 0.01, "nodes": 16},
        }
    ],
    "forces": [
        {
            "type": "spring",
            "body": "disc",
            "other_point": [0.0, 0.0],
            "stiffness": 50.0,
            "damping": 0.1,
        }
    ],
    "solver": {"coupling": "linearized"},
    "fluid": {"model": "mock-drag", "U": [0.2, 0.05], "c": 2.5, "dt": 1.0e-3},
    "output": {"every": 1, "flush_every": 7, "checkpoint_interval": 0.2},
}

#: the SPH cell case of the fault benchmark, under its own name
SPH = {**SPH_CASE, "name": "cell_resume"}


def _server(case: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mbs_server", "run", str(case), "-o", str(out), "-q", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _checkpoints(path: Path) -> int:
    try:
        with h5py.File(path, "r", libver="latest", swmr=True) as f:
            f["checkpoints/step"].refresh()
            return len(f["checkpoints/step"])
    except (OSError, KeyError):
        return 0


def _kill_after_checkpoints(case: Path, out: Path, n: int, timeout: float = 240.0) -> None:
    """Run ``case`` and SIGKILL the server once the results file lists ``n`` checkpoints."""
    p = _server(case, out)
    t0 = time.monotonic()
    while _checkpoints(out) < n:
        assert p.poll() is None, f"the run ended before {n} checkpoints: {p.communicate()}"
        assert time.monotonic() - t0 < timeout, "no checkpoint in time"
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=30)


def _same_results(a: Path, b: Path) -> int:
    """Assert every dataset of ``a`` equals ``b``'s bit for bit (but the wall times and
    file names: benchmarks.results_check.differences); returns how many."""
    n, worst, bad = differences(a, b)
    assert not bad, f"{bad} differ (max abs difference {worst})"
    return n


@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
@pytest.mark.e2e
def _killed_and_resumed(tmp_path, case: Path, check_killed=None) -> tuple[Path, Path]:
    """The uninterrupted run of ``case`` and the run killed after its second checkpoint
    (``check_killed(file)`` then) and resumed: (reference file, resumed file)."""
    ref = tmp_path / "ref.h5"
    r = _server(case, ref)
    assert r.wait(timeout=120) == 0, r.communicate()
    out = tmp_path / "killed.h5"
    _kill_after_checkpoints(case, out, 2)
    if check_killed is not None:
        check_killed(out)
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(case), "--resume", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return ref, out


def _killed_mid_run(out: Path) -> None:
    with h5py.File(out, "r", libver="latest", swmr=True) as f:
        assert 400 <= f["step"][-1] < 1000  # killed mid-run, the file readable


def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path, write_case):
    ref, out = _killed_and_resumed(tmp_path, write_case(DISC), _killed_mid_run)
    assert _same_results(ref, out) >= 8
    with h5py.File(out, "r") as f:
        assert f.attrs["resumed_from_step"] >= 400


@pytest.mark.slow
@pytest.mark.e2e
def test_an_sph_run_resumes_bit_for_bit_with_its_snapshots(tmp_path, write_case):
    """The SPH worker restores its particles from its own checkpoint; the snapshots written
    before the checkpoint stay in its field file, the later ones are written again."""
    case = write_case(SPH)
    ref = tmp_path / "ref.h5"
    r = _server(case, ref)
    assert r.wait(timeout=300) == 0, r.communicate()
    out = tmp_path / "killed.h5"
    _kill_after_checkpoints(case, out, 2, timeout=300)
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(case), "--resume", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert _same_results(ref, out) >= 6
    fa, fb = tmp_path / "ref_fluid" / "sph_fields.h5", tmp_path / "killed_fluid" / "sph_fields.h5"
    with h5py.File(fa, "r") as a, h5py.File(fb, "r") as b:
        assert sorted(a["snapshots"]) == sorted(b["snapshots"]) and len(a["snapshots"]) == 7
        for k in a["snapshots"]:
            for field in ("x", "v", "rho", "p"):
                assert np.array_equal(a["snapshots"][k][field][:], b["snapshots"][k][field][:])


#: a plane-stress disc (sparse: SuperLU, whose factors Newton reuses across steps:
#: solver.matrix_reuse) on a spring in the mock drag
PLATE = {
    **DISC,
    "name": "plate_resume",
    "time": {"end": 0.3, "dt": 1.0e-3},
    "bodies": [
        {
            "type": "plane_stress",
            "name": "disc",
            "mesh": {"type": "disc", "centre": [0.0, 0.0], "radius": 0.01, "divisions": 4},
            "element": "q9",
            "E": 2.0e4,
            "nu": 0.3,
            "thickness": 1.0,
            "density": 1000.0,
        }
    ],
    "forces": [],
    "output": {"every": 1, "flush_every": 7, "checkpoint_interval": 0.05},
}


@pytest.mark.slow
@pytest.mark.e2e
def test_a_plate_reusing_its_newton_matrix_resumes_bit_for_bit(tmp_path, write_case):
    """Newton's kept factors are not in a checkpoint: the run drops them at each one, so
    that the resumed and the uninterrupted run take the same iterations."""
    ref, out = _killed_and_resumed(tmp_path, write_case(PLATE))
    assert _same_results(ref, out) >= 6
    with h5py.File(out, "r") as f:
        assert f.attrs["resumed_from_step"] >= 100


def _one_checkpoint(tmp_path, write_case) -> tuple[Path, Path]:
    c = dict(DISC, time={"end": 0.3, "dt": 1.0e-3})
    case = write_case(c)
    out = tmp_path / "run.h5"
    r = _server(case, out)
    assert r.wait(timeout=120) == 0, r.communicate()
    return case, out


@pytest.mark.e2e
def test_checkpoints_of_another_case_or_broken_ones_are_refused(tmp_path, write_case):
    case, out = _one_checkpoint(tmp_path, write_case)
    ck = restart.latest(out)
    assert ck.step == 200 and ck.worker_ref
    system = build_system(load_case(case))
    restart.check_matches(ck, load_case(case)["_text"], system)  # its own case: fine
    other = tmp_path / "other.yaml"
    other.write_text(case.read_text().replace("stiffness: 50.0", "stiffness: 60.0"))
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(other), "--resume", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "cannot resume" in r.stderr and "case texts differ at line" in r.stderr
    assert "stiffness: 50.0" in r.stderr and "Traceback" not in r.stderr
    # a truncated (corrupt) checkpoint file
    data = ck.path.read_bytes()
    ck.path.write_bytes(data[: len(data) // 3])
    with pytest.raises(restart.RestartError, match="not a readable checkpoint"):
        restart.latest(out)


def test_versions_follow_the_protocol_rules(tmp_path, monkeypatch):
    n = 3
    ck = restart.Checkpoint(
        index=0,
        step=4,
        t=4e-3,
        dt=1e-3,
        n_steps=10,
        fitted=False,
        worker_ref="w",
        worker_name="x",
        case_text="name: a\n",
        q=np.zeros(n),
        v=np.ones(n),
        qdd=np.zeros(n),
        a=np.zeros(n),
        lam=np.zeros(0),
        f=np.zeros((2, 2)),
        lin=None,
        schedule={"next_snap": 5e-3, "n_snap": 1, "next_ck": 8e-3, "n_ck": 1},
    )
    p = restart.save(tmp_path / "ck.h5", ck)
    got = restart.load(p)
    assert got.step == 4 and np.array_equal(got.v, ck.v) and got.schedule == ck.schedule
    monkeypatch.setattr(restart, "VERSION", (1, 7))  # a newer reader opens an older minor
    assert restart.load(p).step == 4
    monkeypatch.setattr(restart, "VERSION", (2, 0))  # another major: refused
    with pytest.raises(restart.RestartError, match=r"version 1\.0; this server reads 2\.0"):
        restart.load(p)
    with h5py.File(p, "a") as f:
        f.attrs["version"] = np.array([1, 9])
    monkeypatch.setattr(restart, "VERSION", (1, 0))  # a newer minor than ours: refused
    with pytest.raises(restart.RestartError, match=r"version 1\.9"):
        restart.load(p)


def test_a_run_without_checkpoints_cannot_resume(tmp_path, write_case):
    with h5py.File(tmp_path / "r.h5", "w") as f:
        f.create_dataset("checkpoints/file", data=np.zeros(0, "S8"), maxshape=(None,))
    with pytest.raises(restart.RestartError, match="wrote no checkpoint"):
        restart.latest(tmp_path / "r.h5")


def test_a_results_file_being_written_is_held_and_cannot_be_resumed(tmp_path):
    """restart.hold marks a results file as written by a live process (the lock goes with
    the descriptor, or the process); latest() refuses it by name meanwhile."""
    out = tmp_path / "run.h5"
    assert restart.writer_pid(out) is None
    fd = restart.hold(out)
    try:
        assert restart.writer_pid(out) == os.getpid()
        with pytest.raises(restart.RestartError, match=rf"still going \(process {os.getpid()}"):
            restart.latest(out)
        with pytest.raises(restart.RestartError, match="still going"):
            restart.hold(out)  # a second writer
    finally:
        restart.release(fd)
    assert restart.writer_pid(out) is None
    with pytest.raises(restart.RestartError, match="not a readable results file"):
        restart.latest(out)  # no longer held: the file itself is looked at
