"""Server and worker on two "hosts": network namespaces joined by a veth pair.

Namespace A holds 198.51.100.1/24, namespace B 198.51.100.2/24 (TEST-NET-2, which this
machine does not use: TEST-NET-1 is taken by eth0 here); the mock server binds
tcp://198.51.100.1:5555 in A and the mock worker connects to it from B, so every message crosses
the veth link. Needs root and iproute2; skips (does not fail) where namespaces cannot be made.
"""

from __future__ import annotations

import errno
import os
import shutil
import socket
import subprocess
import sys
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
SERVER_ADDR = "198.51.100.1"
WORKER_ADDR = "198.51.100.2"
PREFIX = 24
PORT = 5555
STEPS = 50
RUN_TIMEOUT_S = 60.0
IP_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class Hosts:
    """Two namespaces and the veth ends inside them."""

    a: str
    b: str
    veth_a: str
    veth_b: str


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``ip ARGS``; raise with ip's message when ``check`` and it fails."""
    proc = subprocess.run(
        ["ip", *args], capture_output=True, text=True, timeout=IP_TIMEOUT_S, check=False
    )
    if check and proc.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)} failed: {proc.stderr.strip()}")
    return proc


def _root_addresses() -> str:
    """``ip -o addr`` of the root (test runner's) namespace."""
    return _ip("-o", "addr", "show").stdout


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    """Namespaces A and B with a veth link between them; always removed afterwards."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (euid != 0)")
    if shutil.which("ip") is None:
        pytest.skip("iproute2 'ip' not found on PATH")
    tag = f"{os.getpid()}-{uuid.uuid4().hex[:4]}"
    h = Hosts(a=f"fsic-a-{tag}", b=f"fsic-b-{tag}", veth_a="fsic-va", veth_b="fsic-vb")
    made: list[str] = []
    try:
        for ns in (h.a, h.b):
            proc = _ip("netns", "add", ns, check=False)
            if proc.returncode != 0:
                pytest.skip(
                    f"'ip netns add' failed (unprivileged container?): {proc.stderr.strip()}"
                )
            made.append(ns)
        # Create the pair inside A with its peer directly in B: nothing in the root namespace.
        _ip(
            "-n",
            h.a,
            "link",
            "add",
            h.veth_a,
            "type",
            "veth",
            "peer",
            "name",
            h.veth_b,
            "netns",
            h.b,
        )
        for ns, dev, addr in ((h.a, h.veth_a, SERVER_ADDR), (h.b, h.veth_b, WORKER_ADDR)):
            _ip("-n", ns, "addr", "add", f"{addr}/{PREFIX}", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
        yield h
    finally:
        for ns in made:  # deleting a namespace also deletes its veth end (and so the pair)
            _ip("netns", "del", ns, check=False)


def _netns_python(ns: str, module: str, *args: str) -> list[str]:
    """argv running ``python -m module args`` (this interpreter) inside namespace ``ns``."""
    return ["ip", "netns", "exec", ns, sys.executable, "-m", module, *args]


def _env() -> dict[str, str]:
    """Environment for the peers: the repository importable, output unbuffered."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _stop(proc: subprocess.Popen[str]) -> None:
    """Kill ``proc`` if it is still running and reap it."""
    if proc.poll() is None:
        proc.kill()
        proc.communicate(timeout=IP_TIMEOUT_S)


@pytest.mark.netns
def test_mock_run_across_veth(hosts: Hosts, tmp_path: Path) -> None:
    """A 50-step mock run between namespaces A and B succeeds, every reply valid."""
    # The server's address exists only in A: the root namespace neither lists nor can bind it.
    for addr in (SERVER_ADDR, WORKER_ADDR):
        assert f" {addr}/" not in _root_addresses(), (
            f"{addr} exists in the root namespace; the test would not prove anything"
        )
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s, pytest.raises(OSError) as bind_err:
        s.bind((SERVER_ADDR, 0))
    assert bind_err.value.errno == errno.EADDRNOTAVAIL
    assert f" {SERVER_ADDR}/{PREFIX}" in _ip("-n", hosts.a, "-o", "addr", "show").stdout
    assert f" {WORKER_ADDR}/{PREFIX}" in _ip("-n", hosts.b, "-o", "addr", "show").stdout

    if shutil.which("ping") is not None:
        ping = subprocess.run(
            ["ip", "netns", "exec", hosts.a, "ping", "-c1", "-W1", WORKER_ADDR],
            capture_output=True,
            text=True,
            timeout=IP_TIMEOUT_S,
            check=False,
        )
        assert ping.returncode == 0, f"A cannot ping B over the veth:\n{ping.stdout}"

    # a link off the host needs keys (README, "Security"): CURVE across the veth
    keys = tmp_path / "keys"
    made = subprocess.run(
        [sys.executable, "-m", "mbs_server", "keygen", str(keys)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert made.returncode == 0, made.stderr
    endpoint = f"tcp://{SERVER_ADDR}:{PORT}"
    server = subprocess.Popen(
        _netns_python(
            hosts.a,
            "protocol.mock_server",
            "--bind",
            endpoint,
            "--keys",
            str(keys / "server"),
            "--steps",
            str(STEPS),
            "--wait",
            str(RUN_TIMEOUT_S / 2),
        ),
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        worker = subprocess.run(
            _netns_python(
                hosts.b,
                "protocol.mock_worker",
                "--connect",
                endpoint,
                "--keys",
                str(keys / "worker"),
                "--connect-timeout",
                str(RUN_TIMEOUT_S / 2),
            ),
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=RUN_TIMEOUT_S,
            check=False,
        )
        _, server_err = server.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        _stop(server)

    assert worker.returncode == 0, f"worker exited {worker.returncode}:\n{worker.stderr}"
    assert server.returncode == 0, f"server exited {server.returncode}:\n{server_err}"
    assert f"listening on {endpoint}" in server_err
    assert "all replies valid" in server_err, server_err
    assert f"{STEPS} steps" in server_err, server_err
