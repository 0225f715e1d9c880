"""CURVE security of the link (SPEC.md, "Security considerations"): keys from
``mbs-server keygen``, a server that accepts only its listed worker keys, a worker that checks
the server's key, and an address off this host refused without keys.

Every socket here is on loopback: CURVE is forced on by ``--keys``; the "not loopback" refusal
happens before any socket is bound (checked with the port taken).
"""

from __future__ import annotations

import shutil
import socket
import stat
import subprocess
import sys
import time

import pytest
import yaml

from protocol.conformance.harness import free_port
from protocol.security import (
    check_keys_needed,
    is_local,
    keygen,
    load_server_keys,
    load_worker_keys,
)

pytestmark = [pytest.mark.e2e]

PY = sys.executable


def _run(*argv, timeout=60):
    return subprocess.run([PY, *argv], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    """Two key sets: ``a`` (the server's) and ``b`` (a stranger's)."""
    root = tmp_path_factory.mktemp("keys")
    r = _run("-m", "mbs_server", "keygen", str(root / "a"))
    assert r.returncode == 0, r.stderr
    keygen(root / "b")
    return root


@pytest.fixture
def short_case(tmp_path, shipped_case):
    case = shipped_case("demo_spring_disc")
    case["time"]["end"] = 0.02
    case["output"] = {"file": str(tmp_path / "out.h5")}
    p = tmp_path / "case.yaml"
    p.write_text(yaml.safe_dump(case))
    return p


def _session(case, keys_server, worker_args, tmp_path, wait="8"):
    """mbs-server with --keys on a loopback port, and a mock worker with ``worker_args``;
    (server, worker) CompletedProcess-like pairs (returncode, stderr)."""
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    server = subprocess.Popen(
        [
            PY,
            "-m",
            "mbs_server",
            "run",
            str(case),
            "--bind",
            endpoint,
            "--keys",
            str(keys_server),
            "--wait",
            wait,
            "-q",
            "-o",
            str(tmp_path / "out.h5"),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t0 = time.monotonic()
        worker = _run(
            "-m",
            "protocol.mock_worker",
            "--connect",
            endpoint,
            "--connect-timeout",
            "20",
            *worker_args,
            timeout=60,
        )
        worker_s = time.monotonic() - t0
        _, server_err = server.communicate(timeout=60)
    finally:
        server.kill()
    return server.returncode, server_err, worker, worker_s


def test_keygen_writes_both_folders_with_private_secrets(keys):
    for side, name in (("server", "server"), ("worker", "worker")):
        d = keys / "a" / side
        assert stat.S_IMODE((d / f"{name}.key_secret").stat().st_mode) == 0o600
        assert "secret-key" in (d / f"{name}.key_secret").read_text()
        assert "secret-key" not in (d / f"{name}.key").read_text()
    s, w = load_server_keys(keys / "a" / "server"), load_worker_keys(keys / "a" / "worker")
    assert s.workers == {w.public} and w.server == s.public
    r = _run("-m", "mbs_server", "keygen", str(keys / "a"))  # never overwritten
    assert r.returncode == 1 and "never overwritten" in r.stderr


def test_worker_with_the_right_keys_runs_a_session(keys, short_case, tmp_path):
    rc, err, worker, _ = _session(
        short_case, keys / "a" / "server", ["--keys", str(keys / "a" / "worker")], tmp_path
    )
    assert worker.returncode == 0, worker.stderr
    assert rc == 0, err


@pytest.mark.slow
@pytest.mark.parametrize("who", ["no keys", "wrong server key", "unlisted worker key"])
def test_unauthenticated_or_wrong_key_worker_is_refused(who, keys, short_case, tmp_path):
    if who == "no keys":
        args = []
    elif who == "wrong server key":  # keys of another server: the handshake fails
        args = ["--keys", str(keys / "b" / "worker")]
    else:  # the right server key, but a worker key the server does not list
        d = tmp_path / "unlisted"
        shutil.copytree(keys / "b" / "worker", d)
        shutil.copy(keys / "a" / "worker" / "server.key", d / "server.key")
        args = ["--keys", str(d)]
    rc, err, worker, worker_s = _session(
        short_case, keys / "a" / "server", args, tmp_path, wait="4"
    )
    # the worker stops at once with one clear line, not after its 20 s connect time-out
    assert worker.returncode == 1 and worker_s < 15, worker.stderr
    lines = worker.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in worker.stderr, worker.stderr
    need = "refused this worker's key" if who == "unlisted worker key" else "handshake"
    assert need in lines[0], lines
    # the server reported the refusal, went on listening, and ended on its --wait
    assert "refused" in err and "still listening" in err, err
    assert rc == 1 and "no worker" in err and "Traceback" not in err, err


@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
def test_bind_off_loopback_without_keys_is_refused_before_binding(short_case):
    # the port is taken: a refusal that came after binding would say "cannot bind"
    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        port = taken.getsockname()[1]
        for bind in (f"tcp://0.0.0.0:{port}", f"tcp://*:{port}"):
            r = _run("-m", "mbs_server", "run", str(short_case), "--bind", bind, "--wait", "1")
            assert r.returncode == 2, r.stderr
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and "--keys" in lines[0] and "--insecure" in lines[0], lines
            assert "not loopback" in lines[0] and "cannot bind" not in r.stderr
        r = _run("-m", "protocol.mock_server", "--bind", f"tcp://0.0.0.0:{port}")
        assert r.returncode == 2 and "--keys" in r.stderr


def test_insecure_bind_warns_loudly(short_case):
    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        port = taken.getsockname()[1]
        r = _run(
            "-m",
            "mbs_server",
            "run",
            str(short_case),
            "--bind",
            f"tcp://*:{port}",
            "--insecure",
            "--wait",
            "1",
        )
    assert "WARNING" in r.stderr and "WITHOUT authentication" in r.stderr
    assert "cannot bind" in r.stderr  # it went on to bind (the port was taken)


@pytest.mark.parametrize("prog", ["sph_client", "lbm_worker", "protocol.mock_worker"])
def test_worker_connecting_off_loopback_without_keys_is_refused(prog):
    r = _run("-m", prog, "--connect", "192.0.2.1:5555", "--connect-timeout", "1")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--keys" in lines[0] and "192.0.2.1" in lines[0], lines


def test_bad_key_folder_is_one_line(tmp_path, short_case):
    r = _run(
        "-m",
        "mbs_server",
        "run",
        str(short_case),
        "--bind",
        "tcp://127.0.0.1:1",
        "--keys",
        str(tmp_path / "none"),
    )
    assert r.returncode == 2 and "does not exist" in r.stderr and "keygen" in r.stderr
    (tmp_path / "empty").mkdir()
    r = _run(
        "-m", "protocol.mock_worker", "--connect", "127.0.0.1:1", "--keys", str(tmp_path / "empty")
    )
    assert r.returncode == 2 and "worker key" in r.stderr and "Traceback" not in r.stderr


def test_keys_on_an_embedded_run_are_a_usage_error(short_case, keys):
    r = _run("-m", "mbs_server", "run", str(short_case), "--keys", str(keys / "a" / "server"))
    assert r.returncode == 2 and "--bind" in r.stderr


@pytest.mark.parametrize(
    "endpoint, local",
    [
        ("tcp://127.0.0.1:5555", True),
        ("tcp://127.3.4.5:1", True),
        ("tcp://[::1]:5555", True),
        ("tcp://localhost:5555", True),
        ("ipc:///tmp/x", True),
        ("inproc://x", True),
        ("tcp://*:5555", False),
        ("tcp://0.0.0.0:5555", False),
        ("tcp://[::]:1", False),
        ("tcp://10.0.0.1:5555", False),
        ("tcp://server:5555", False),
    ],
)
def test_which_endpoints_need_keys(endpoint, local):
    assert is_local(endpoint) is local
    if local:
        assert check_keys_needed(endpoint, None, False, bind=True) is None
    else:
        with pytest.raises(ValueError, match="--keys"):
            check_keys_needed(endpoint, None, False, bind=True)
        assert "WITHOUT" in check_keys_needed(endpoint, None, True, bind=False)


@pytest.mark.slow
def test_worker_with_keys_against_a_keyless_server_stops_with_one_line(keys, tmp_path):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    server = subprocess.Popen(
        [PY, "-m", "protocol.mock_server", "--bind", endpoint, "--wait", "4", "-q"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        worker = _run(
            "-m",
            "protocol.mock_worker",
            "--connect",
            endpoint,
            "--connect-timeout",
            "20",
            "--keys",
            str(keys / "a" / "worker"),
        )
        server.communicate(timeout=30)
    finally:
        server.kill()
    lines = worker.stderr.strip().splitlines()
    assert worker.returncode == 1 and len(lines) == 1, worker.stderr
    assert "security handshake" in lines[0] and "server has no keys" in lines[0], lines
