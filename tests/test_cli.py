"""The command-line programs: a real two-process run, and clean failures for bad input."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from protocol import schema
from protocol.conformance.harness import PeerProcess, free_port

PY = sys.executable


def run(*argv, timeout=120):
    return subprocess.run([PY, *argv], capture_output=True, text=True, timeout=timeout)


def test_embedded_run_with_sph_worker_matches_the_analytic_fluid(tmp_path):
    r = run("-m", "protocol.mock_server", "--embedded", "--steps", "40", "--linearization",
            "--snapshot-every", "10", "--checkpoint-at", "20", "--worker-cmd",
            f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}")
    assert r.returncode == 0, r.stderr
    assert "40 steps with worker 'fsi-cosim sph-worker'" in r.stderr
    assert "all replies valid" in r.stderr and "max nodal error 0.00e+00" in r.stderr
    assert "4 snapshots, 1 checkpoints" in r.stderr
    assert len(list(tmp_path.glob("mock_snapshot_*.npz"))) == 4


def _one_line_error(stderr: str, prog: str, *needles: str) -> None:
    lines = [ln for ln in stderr.strip().splitlines() if ln.startswith(f"{prog}: error:")]
    assert lines, stderr
    assert "Traceback" not in stderr, stderr
    assert all(n in lines[-1] for n in needles), lines[-1]


@pytest.mark.parametrize("addr, needle", [("udp://x:1", "only tcp"),
                                          ("host:99999999", "invalid port")])
def test_worker_bad_address(addr, needle):
    r = run("-m", "sph_client", "--connect", addr)
    assert r.returncode == 1
    _one_line_error(r.stderr, "sph-worker", needle)


def test_worker_without_server_gives_up_cleanly():
    r = run("-m", "sph_client", "--connect", f"127.0.0.1:{free_port()}",
            "--connect-timeout", "0.5")
    assert r.returncode == 1
    _one_line_error(r.stderr, "sph-worker", "TIMEOUT", "WELCOME")


def test_unknown_fluid_model_is_refused_by_name(tmp_path):
    fluid = tmp_path / "fluid.yaml"
    fluid.write_text("model: lattice-gas\n")
    r = run("-m", "protocol.mock_server", "--embedded", "--fluid", str(fluid), "--worker-cmd",
            f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}")
    assert r.returncode == 1
    _one_line_error(r.stderr, "mock-server", "UNSUPPORTED", "lattice-gas", "mock-drag")


def test_bad_fluid_parameter_is_named(tmp_path):
    fluid = tmp_path / "fluid.yaml"
    fluid.write_text("model: mock-drag\nc: -1\n")
    r = run("-m", "protocol.mock_server", "--embedded", "--fluid", str(fluid))
    assert r.returncode == 1
    _one_line_error(r.stderr, "mock-server", "BAD_SETUP", "'c'")


def test_sigterm_to_worker_ends_both_cleanly(tmp_path):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    fluid = tmp_path / "slow.yaml"
    fluid.write_text("model: mock-drag\ndelay_s: 0.01\n")
    server = PeerProcess("{python} -m protocol.mock_server --bind {endpoint} --steps 100000 "
                         f"--fluid {fluid}", endpoint)
    worker = PeerProcess("{python} -m sph_client --connect {endpoint} --outdir {tmpdir}",
                         endpoint)
    try:
        time.sleep(2.0)
        assert worker.proc.poll() is None, worker.stderr
        worker.kill(signal.SIGTERM)
        assert worker.proc.returncode == 130, worker.stderr
        rc = server.wait(30)
        assert rc == 1
        _one_line_error(server.stderr, "mock-server", "INTERRUPTED")
    finally:
        server.kill()
        worker.kill()


@pytest.mark.parametrize("prog", ["sph_client", "lbm_worker"])
@pytest.mark.parametrize("opt, value, needle", [
    ("--cpus", "99999", "may not use"), ("--io-cpus", "99999", "may not use"),
    ("--io-cpus", "x", "not of the form")])
def test_worker_bad_cpu_list_is_named(prog, opt, value, needle):
    r = run("-m", prog, opt, value, "--connect", "127.0.0.1:1", timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert opt in r.stderr and value in r.stderr and needle in r.stderr


def test_layout_plans(monkeypatch):
    from mbs_server import cli

    monkeypatch.setattr(cli.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    split = cli.plan_layout("auto")
    assert split == {"layout": "split", "server_cpus": (3,), "worker_cpus": (0, 1, 2),
                     "io_cpus": (3,), "threads": 3, "overlap": True}
    assert cli.plan_layout("auto", custom_worker=True)["layout"] == "shared"
    cmd = cli.worker_command(cli.default_worker_cmd("out", split), "tcp://h:1", split)
    assert cmd[-5:] == ["--overlap", "--cpus", "0-2", "--io-cpus", "3"]
    assert "tcp://h:1" in cmd
    assert cli.local_worker_env(split)["NUMBA_NUM_THREADS"] in ("3", cli.os.environ.get(
        "NUMBA_NUM_THREADS"))
    shared = cli.plan_layout("shared")
    assert shared["worker_cpus"] is None and shared["threads"] == 3 and shared["overlap"]
    assert cli.worker_command("w {cpus} {io_cpus}", "e", shared) == ["w", "0-3", "0-3"]
    monkeypatch.setattr(cli.os, "sched_getaffinity", lambda pid: {0, 1})
    two = cli.plan_layout("auto")
    assert two["layout"] == "shared" and two["threads"] == 2 and not two["overlap"]
    assert cli.plan_layout("split")["worker_cpus"] == (0,)
    monkeypatch.setattr(cli.os, "sched_getaffinity", lambda pid: {5})
    with pytest.raises(Exception, match="needs two CPUs or more"):
        cli.plan_layout("split")


def test_mbs_server_prints_the_schema():
    r = run("-m", "mbs_server", "protocol", "--json")
    assert r.returncode == 0
    assert json.loads(r.stdout) == json.loads(schema.to_json())
    r = run("-m", "mbs_server", "--version")
    assert "mbs-server" in r.stdout
