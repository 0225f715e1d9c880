"""The command-line programs: a real two-process run, and clean failures for bad input."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from protocol import schema
from protocol.conformance.harness import PeerProcess, free_port

pytestmark = [pytest.mark.e2e]

PY = sys.executable


def run(*argv, timeout=120):
    return subprocess.run([PY, *argv], capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_embedded_run_with_sph_worker_matches_the_analytic_fluid(tmp_path):
    r = run(
        "-m",
        "protocol.mock_server",
        "--embedded",
        "--steps",
        "40",
        "--linearization",
        "--snapshot-every",
        "10",
        "--checkpoint-at",
        "20",
        "--worker-cmd",
        f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}",
    )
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


@pytest.mark.parametrize(
    "addr, needle",
    [("udp://x:1", "only tcp"), ("host:99999999", "invalid port"), ("5555", "bare port")],
)
def test_worker_bad_address(addr, needle):
    """A malformed address is a usage error (status 2) naming --connect, before any socket."""
    r = run("-m", "sph_client", "--connect", addr)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--connect" in r.stderr and needle in r.stderr, r.stderr


def test_worker_without_server_gives_up_cleanly():
    r = run("-m", "sph_client", "--connect", f"127.0.0.1:{free_port()}", "--connect-timeout", "0.5")
    assert r.returncode == 1
    _one_line_error(r.stderr, "sph-worker", "TIMEOUT", "WELCOME")


@pytest.mark.slow
def test_unknown_fluid_model_is_refused_by_name(tmp_path):
    fluid = tmp_path / "fluid.yaml"
    fluid.write_text("model: lattice-gas\n")
    r = run(
        "-m",
        "protocol.mock_server",
        "--embedded",
        "--fluid",
        str(fluid),
        "--worker-cmd",
        f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}",
    )
    assert r.returncode == 1
    _one_line_error(r.stderr, "mock-server", "UNSUPPORTED", "lattice-gas", "mock-drag")


@pytest.mark.slow
def test_sph_worker_refuses_the_lbm_model_naming_its_worker(tmp_path):
    """sph-worker serves sph and mock-drag only: SETUP with fluid.model lbm is UNSUPPORTED,
    and the reason names the worker that serves lbm."""
    fluid = tmp_path / "fluid.yaml"
    fluid.write_text("model: lbm\n")
    r = run(
        "-m",
        "protocol.mock_server",
        "--embedded",
        "--fluid",
        str(fluid),
        "--worker-cmd",
        f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}",
    )
    assert r.returncode == 1
    _one_line_error(r.stderr, "mock-server", "UNSUPPORTED", "'lbm'", "lbm-worker")


def test_lbm_worker_has_no_overlap_option():
    r = run("-m", "lbm_worker", "--no-overlap", "--connect", "127.0.0.1:1", timeout=60)
    assert r.returncode == 2 and "No such option '--no-overlap'" in r.stderr, r.stderr


@pytest.mark.slow
def test_bad_fluid_parameter_is_named(tmp_path):
    fluid = tmp_path / "fluid.yaml"
    fluid.write_text("model: mock-drag\nc: -1\n")
    r = run("-m", "protocol.mock_server", "--embedded", "--fluid", str(fluid))
    assert r.returncode == 1
    _one_line_error(r.stderr, "mock-server", "BAD_SETUP", "'c'")


@pytest.mark.slow
def test_sigterm_to_worker_ends_both_cleanly(tmp_path):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    fluid = tmp_path / "slow.yaml"
    fluid.write_text("model: mock-drag\ndelay_s: 0.01\n")
    server = PeerProcess(
        f"{{python}} -m protocol.mock_server --bind {{endpoint}} --steps 100000 --fluid {fluid}",
        endpoint,
    )
    worker = PeerProcess("{python} -m sph_client --connect {endpoint} --outdir {tmpdir}", endpoint)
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
@pytest.mark.parametrize(
    "opt, value, needle",
    [
        ("--cpus", "99999", "may not use"),
        ("--io-cpus", "99999", "may not use"),
        ("--io-cpus", "x", "not of the form"),
    ],
)
def test_worker_bad_cpu_list_is_named(prog, opt, value, needle):
    r = run("-m", prog, opt, value, "--connect", "127.0.0.1:1", timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert opt in r.stderr and value in r.stderr and needle in r.stderr


def test_layout_plans(monkeypatch):
    from mbs_server import cli

    monkeypatch.setattr(cli.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    split = cli.plan_layout("auto")
    assert split == {
        "layout": "split",
        "server_cpus": (3,),
        "worker_cpus": (0, 1, 2),
        "io_cpus": (3,),
        "threads": 3,
        "overlap": True,
    }
    assert cli.plan_layout("auto", custom_worker=True)["layout"] == "shared"
    cmd = cli.worker_command(cli.default_worker_cmd("out", split), "tcp://h:1", split)
    assert cmd[1:3] == ["-m", "sph_client"]
    assert cmd[-5:] == ["--overlap", "--cpus", "0-2", "--io-cpus", "3"]
    assert "tcp://h:1" in cmd
    assert cli.local_worker_env(split)["NUMBA_NUM_THREADS"] in (
        "3",
        cli.os.environ.get("NUMBA_NUM_THREADS"),
    )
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


def test_the_local_worker_is_the_one_of_the_fluid_model(capsys):
    """fluid.model picks the local worker through its fluid-model module's WORKER_MODULE; only
    a worker that has a fluid-only part is told whether to overlap it."""
    from mbs_server import cli

    plan = cli.plan_layout("shared")
    lbm = cli.worker_command(cli.default_worker_cmd("out", plan, "lbm"), "e", plan)
    assert lbm[1:3] == ["-m", "lbm_worker"] and not any("overlap" in a for a in lbm)
    mock = cli.worker_command(cli.default_worker_cmd("out", plan, "mock-drag"), "e", plan)
    assert mock[1:3] == ["-m", "protocol.mock_worker"]
    assert mock[-1] == ("--overlap" if plan["overlap"] else "--no-overlap")
    with pytest.raises(SystemExit) as exc:
        cli.default_worker_cmd("out", plan, "lattice-gas")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'lattice-gas' is not installed here" in err and "--worker-cmd" in err


@pytest.mark.slow
def test_mbs_server_prints_the_schema():
    r = run("-m", "mbs_server", "protocol", "--json")
    assert r.returncode == 0
    assert json.loads(r.stdout) == json.loads(schema.to_json())
    r = run("-m", "mbs_server", "--version")
    assert "mbs-server" in r.stdout


CELL_CHANNEL = str(Path(__file__).resolve().parents[1] / "cases" / "demo_cell_channel.yaml")


def _bad_fluid_case(tmp_path, edit) -> Path:
    c = yaml.safe_load(Path(CELL_CHANNEL).read_text())
    edit(c["fluid"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(c))
    return path


BAD_FLUIDS = [
    (lambda f: f.update(dx=-2e-6), "fluid.dx: -2e-06 is not allowed: a number > 0 (m)"),
    (lambda f: f.update(wall_model="foo"), "fluid.wall_model: 'foo' is not allowed: "),
    (lambda f: f.update(colour="blue"), "fluid.colour: unknown key; allowed: "),
    (
        lambda f: f["domain"].update(periodc=[True, False]),
        "fluid.domain.periodc: unknown key (did you mean 'periodic'?)",
    ),
    (
        lambda f: f.update(force_field={"k": -1.0}),
        "fluid.force_field.k: -1.0 is not allowed: a number >= 0 (N/m^2)",
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize("edit, expected", BAD_FLUIDS)
def test_validate_checks_the_fluid_section(tmp_path, edit, expected):
    path = _bad_fluid_case(tmp_path, edit)
    r = run("-m", "mbs_server", "validate", str(path), timeout=60)
    assert r.returncode == 2 and "valid" not in r.stdout
    _one_line_error(r.stderr, "mbs-server", f"{path}: {expected}")
    assert r.stderr.count("\n") == 1, r.stderr


def _marker_worker(marker) -> str:
    """A worker command that only leaves a file behind: it shows whether a worker started."""
    return f"{PY} -c \"open({str(marker)!r}, 'w').close()\""


@pytest.mark.slow
@pytest.mark.parametrize("edit, expected", BAD_FLUIDS[:2] + BAD_FLUIDS[3:4])
def test_run_refuses_a_bad_fluid_before_starting_a_worker(tmp_path, edit, expected):
    path = _bad_fluid_case(tmp_path, edit)
    marker = tmp_path / "worker_started"
    r = run(
        "-m",
        "mbs_server",
        "run",
        str(path),
        "-o",
        str(tmp_path / "x.h5"),
        "--worker-cmd",
        _marker_worker(marker),
        "--wait",
        "30",
        timeout=60,
    )
    assert r.returncode == 2
    _one_line_error(r.stderr, "mbs-server", expected)
    assert "listening on" not in r.stderr
    assert not marker.exists() and not (tmp_path / "x.h5").exists()


@pytest.mark.slow
def test_run_starts_the_worker_of_a_valid_case(tmp_path):
    """The control of the test above: with a valid fluid the marker worker does start."""
    marker = tmp_path / "worker_started"
    r = run(
        "-m",
        "mbs_server",
        "run",
        CELL_CHANNEL,
        "-o",
        str(tmp_path / "x.h5"),
        "--worker-cmd",
        _marker_worker(marker),
        "--wait",
        "30",
        timeout=60,
    )
    assert r.returncode == 1 and "listening on" in r.stderr
    assert marker.exists()


@pytest.mark.slow
def test_validate_warns_for_a_fluid_model_not_installed_here(tmp_path):
    path = _bad_fluid_case(tmp_path, lambda f: (f.clear(), f.update(model="lattice-gas", tau=0.7)))
    r = run("-m", "mbs_server", "validate", str(path), timeout=60)
    assert r.returncode == 0, r.stderr
    assert "valid" in r.stdout and "'lattice-gas' (not checked here)" in r.stdout
    [line] = r.stderr.strip().splitlines()
    assert line.startswith("mbs-server: warning: ") and "'lattice-gas' is not installed" in line
    assert "installed: lbm, mock-drag, sph" in line
