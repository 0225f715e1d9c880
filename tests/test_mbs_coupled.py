"""End-to-end coupled runs of mbs-server with a real worker process over loopback."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from mbs_server.output import open_results
from protocol.conformance.harness import PeerProcess, free_port
from protocol.transport import format_cpus

pytestmark = [pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "cases" / "demo_spring_disc.yaml"


def _case(tmp_path: Path, name="case.yaml", **edits) -> Path:
    c = yaml.safe_load(DEMO.read_text())
    for path, value in edits.items():
        node = c
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        node[keys[-1]] = value
    p = tmp_path / name
    p.write_text(yaml.safe_dump(c))
    return p


def oscillator_reference(t, m, k=20.0, c=5.0, U=0.5, r=0.01, n=64):
    """m x'' + c P x' + k x = c P U: the demo's exact solution (P: polygon perimeter)."""
    P = 2 * n * r * np.sin(np.pi / n)
    sol = solve_ivp(
        lambda _, y: [y[1], (-k * y[0] + c * P * (U - y[1])) / m],
        (0, t[-1]),
        [0.0, 0.0],
        rtol=1e-12,
        atol=1e-15,
        dense_output=True,
    )
    return sol.sol(t)[0], c * P * U / k


@pytest.mark.slow
def test_demo_case_matches_the_damped_oscillator(tmp_path):
    out = tmp_path / "demo.h5"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(DEMO), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )  # not quiet: the summary
    assert r.returncode == 0, r.stderr
    m = re.search(r"(\d+) steps to .* in ([0-9.]+) s \(.*median step ([0-9.]+) ms\)", r.stderr)
    assert m, r.stderr
    steps, wall, median = int(m.group(1)), float(m.group(2)), float(m.group(3)) * 1e-3
    assert 0 < median and steps * median <= 2 * wall + 0.01
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] and f.attrs["coupling"] == "linearized"
        t, x = f["time"][:], f["bodies/disc/q"][:, 0]
        vx = f["bodies/disc/v"][:, 0]
        F = f["bodies/disc/fsi_force"][:]
        assert "demo_spring_disc" in f.attrs["case"]
        # every 0.1 s from 0 to the end, 0.5 s, included
        np.testing.assert_allclose(f["fluid/snapshot_time"][:], np.arange(6) * 0.1, atol=1e-12)
    ref, x_eq = oscillator_reference(t, m=0.05)
    assert np.max(np.abs(x - ref)) < 2e-4 * np.max(np.abs(ref))
    # the recorded fluid force is the drag of the recorded velocity: c P (U - v)
    P = 2 * 64 * 0.01 * np.sin(np.pi / 64)
    np.testing.assert_allclose(F[:, 0], 5.0 * P * (0.5 - vx), rtol=1e-10)
    np.testing.assert_allclose(F[:, 1], 0.0, atol=1e-15)
    assert x[-1] == pytest.approx(x_eq, rel=0.25)  # still ringing down around x_eq


@pytest.mark.slow
def test_explicit_coupling_of_a_light_disc_diverges_linearized_is_accurate(tmp_path, run_case):
    """Added damping: with c P dt / m = 3.1 > 2 the explicit (lagged) drag is unstable."""
    light = {"bodies__0__mass": 1e-4, "bodies__0__inertia": 5e-9, "time__end": 0.1}
    results = {}
    for scheme in ("explicit", "linearized"):
        case = _case(tmp_path, f"{scheme}.yaml", solver__coupling=scheme, **light)
        out = tmp_path / f"{scheme}.h5"
        r = run_case(case, out)
        if scheme == "explicit":  # the server's guard stops the run where it runs away
            assert r.returncode == 1 and "runs away" in r.stderr, r.stderr
            # one line from the server (the worker adds its own), no numpy warnings
            assert [
                ln.startswith("mbs-server: error")
                for ln in r.stderr.splitlines()
                if ln.startswith("mbs-server")
            ] == [True], r.stderr
            assert "Warning" not in r.stderr, r.stderr
        else:
            assert r.returncode == 0, r.stderr
        with h5py.File(out, "r") as f:
            results[scheme] = (f["time"][:], f["bodies/disc/q"][:, 0], f.attrs["coupling"])
    t, x, how = results["linearized"]
    assert how == "linearized"
    ref, x_eq = oscillator_reference(t, m=1e-4)
    # the drag relaxation time m / (c P) = 0.3 ms is shorter than dt = 1 ms: the first steps
    # carry the under-resolved transient, then the run is exact to the integrator's error
    assert np.max(np.abs(x - ref)) < 1e-2 * x_eq
    assert np.max(np.abs(x - ref)[t > 5e-3]) < 1e-4 * x_eq
    t, x, how = results["explicit"]
    assert how == "explicit"
    assert np.max(np.abs(x)) > 1e3 * x_eq  # grew without bound, kept up to the last good step
    assert np.all(np.isfinite(x))


def _wait_for_records(path: Path, n: int, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open_results(path) as f:
                k = f["time"].shape[0]
                if k >= n:
                    return k
        except (OSError, KeyError):
            pass
        time.sleep(0.1)
    raise AssertionError(f"{path} never reached {n} records")


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["server", "worker"])
def test_results_survive_kill9(tmp_path, victim):
    case = _case(tmp_path, time__end=1000.0, output__flush_every=20)
    out = tmp_path / "long.h5"
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    server = PeerProcess(
        f"{{python}} -m mbs_server run {case} -o {out} -q --bind {endpoint} --timeout-ms 5000",
        endpoint,
    )
    worker = PeerProcess("{python} -m sph_client --connect {endpoint} --outdir {tmpdir}", endpoint)
    try:
        _wait_for_records(out, 60, 60)
        (server if victim == "server" else worker).kill(signal.SIGKILL)
        survivor = worker if victim == "server" else server
        rc = survivor.wait(30)
        survivor.assert_clean_failure(rc, "PEER_GONE", "TIMEOUT")
        with open_results(out) as f:
            n = f["time"].shape[0]
            t, q = f["time"][:], f["bodies/disc/q"][:]
            assert n >= 60 and np.all(np.diff(t) > 0) and np.all(np.isfinite(q))
            assert len(f["bodies/disc/fsi_force"]) == n
            assert not f.attrs["complete"]
        r = subprocess.run(
            [sys.executable, "-m", "mbs_server", "recover", str(out)],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0 and f"{n} records" in r.stdout, r.stderr
        with h5py.File(out, "r") as f:  # a plain open works again
            assert f["time"].shape[0] == n
    finally:
        server.kill()
        worker.kill()


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_tells_the_worker(tmp_path):
    case = _case(tmp_path, time__end=1000.0)
    out = tmp_path / "int.h5"
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    server = PeerProcess(
        f"{{python}} -m mbs_server run {case} -o {out} -q --bind {endpoint}", endpoint
    )
    worker = PeerProcess("{python} -m sph_client --connect {endpoint} --outdir {tmpdir}", endpoint)
    try:
        _wait_for_records(out, 150, 60)
        server.kill(signal.SIGINT)
        assert server.proc.returncode == 130, server.stderr
        rc = worker.wait(30)
        worker.assert_clean_failure(rc, "INTERRUPTED")
        with open_results(out) as f:
            assert f["time"].shape[0] >= 150  # everything, flushed on the way out
    finally:
        server.kill()
        worker.kill()


@pytest.mark.slow
def test_plot_writes_the_standard_figures(tmp_path, run_case):
    out = tmp_path / "demo.h5"
    case = _case(tmp_path, time__end=0.05, output__snapshot_interval=0.02)
    assert run_case(case, out).returncode == 0
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "plot", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    pngs = [Path(p) for p in r.stdout.split()]
    assert {p.name for p in pngs} >= {"demo_forces.png", "demo_trajectory.png"}
    assert all(p.stat().st_size > 10_000 and p.read_bytes()[:4] == b"\x89PNG" for p in pngs)

    # stdout's reader gone before the first line (`mbs-server plot out.h5 | head -0`): the
    # figures are still drawn, and no error line says the results file is unreadable
    for p in pngs:
        p.unlink()
    read, write = os.pipe()
    os.close(read)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "mbs_server", "plot", str(out)],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
        )
    finally:
        os.close(write)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert all(p.exists() for p in pngs)


@pytest.mark.slow
def test_subcycling_worker_averages_forces_over_interpolated_motion(tmp_path, run_case):
    """substeps = 4: the worker moves the surface linearly over 4 sub-steps and returns the
    mean force. For the linear drag that mean is the drag of the mid-step velocity
    (5/8 of the new one plus 3/8 of the old), a first-order lag: the run stays close to the
    exact solution and converges as dt shrinks."""
    errs = []
    for dt in (2e-3, 1e-3):
        case = _case(tmp_path, f"sub{dt}.yaml", time__substeps=4, time__dt=dt)
        out = tmp_path / f"sub{dt}.h5"
        r = run_case(case, out)
        assert r.returncode == 0, r.stderr
        with h5py.File(out, "r") as f:
            t, x = f["time"][:], f["bodies/disc/q"][:, 0]
        ref, _ = oscillator_reference(t, m=0.05)
        errs.append(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 2e-2
    assert 1.6 < errs[0] / errs[1] < 2.6, errs  # first order in dt


@pytest.mark.slow
def test_substeps_with_a_worker_that_cannot_subcycle_is_a_clean_error(tmp_path, run_case):
    case = _case(tmp_path, time__substeps=2)
    out = tmp_path / "x.h5"
    r = run_case(
        case,
        out,
        "--worker-cmd",
        f"{sys.executable} -m protocol.conformance.peer --connect {{endpoint}}",
    )
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert "UNSUPPORTED" in r.stderr and "substeps = 2" in r.stderr


@pytest.mark.slow
def test_worker_without_overlap_gives_the_same_results(tmp_path, run_case):
    """--no-overlap only moves the fluid-only part after STEP: the physics is unchanged."""
    q = []
    for flag in ("--overlap", "--no-overlap"):
        out = tmp_path / f"{flag}.h5"
        r = run_case(
            DEMO,
            out,
            "--worker-cmd",
            f"{sys.executable} -m sph_client --connect {{endpoint}} --outdir {tmp_path} {flag}",
        )
        assert r.returncode == 0, r.stderr
        with h5py.File(out, "r") as f:
            q.append(f["bodies/disc/q"][:])
    np.testing.assert_array_equal(q[0], q[1])


@pytest.mark.slow
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_split_layout_binds_the_processes_and_gives_the_same_results(tmp_path):
    """--layout split: the fluid on all CPUs but the last, the server and the messages on
    the last; the SPH forces are those of the shared layout to the last bit (another thread
    count, the fluid-only part overlapped or not)."""
    c = yaml.safe_load((ROOT / "cases" / "demo_cell_channel.yaml").read_text())
    c["time"]["end"] = 200 * 2.273e-7  # 200 steps of the demo
    c["output"] = {"every": 10, "flush_every": 10, "snapshot_interval": 0.0}
    case = tmp_path / "cell.yaml"
    case.write_text(yaml.safe_dump(c))
    res = []
    for layout in ("split", "shared"):
        out = tmp_path / f"{layout}.h5"
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "mbs_server",
                "run",
                str(case),
                "-o",
                str(out),
                "--layout",
                layout,
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        cpus = sorted(os.sched_getaffinity(0))
        line = (
            f"layout split: the fluid on CPUs {format_cpus(cpus[:-1])}, the server and "
            f"the messages on {cpus[-1]}"
        )
        assert (line in r.stderr) == (layout == "split")
        with h5py.File(out, "r") as f:
            res.append((f["bodies/cell/fsi_force"][:], f["bodies/cell/fsi_torque"][:]))
    assert len(res[0][0]) >= 20 and np.abs(res[0][0]).max() > 0
    for a, b in zip(*res, strict=True):
        np.testing.assert_array_equal(a, b)
