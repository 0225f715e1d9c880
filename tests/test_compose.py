"""The container set-up: docker-compose.yml as the real Compose parser reads it, and the Dockerfile.

The compose checks run ``docker-compose config`` (Compose 1.29, no engine needed) and skip when
the binary is absent; the Dockerfile checks are plain text checks.
"""

from __future__ import annotations

import functools
import shlex
import shutil
import subprocess
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml

pytestmark = [pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_FILE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"
DOCKERIGNORE = ROOT / ".dockerignore"
SERVICES = {"server", "worker"}


def _compose_bin() -> str:
    """Path of the ``docker-compose`` binary, or skip the test."""
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose binary not found on PATH; cannot parse docker-compose.yml")
    return exe


def _compose(*args: str) -> subprocess.CompletedProcess[str]:
    """Run ``docker-compose -f docker-compose.yml ARGS`` in the repository root."""
    return subprocess.run(
        [_compose_bin(), "--project-directory", str(ROOT), "-f", str(COMPOSE_FILE), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )


@functools.cache
def _resolved() -> dict[str, Any]:
    """The compose file as resolved by ``docker-compose config`` (YAML); failures not cached."""
    proc = _compose("config")
    assert proc.returncode == 0, f"docker-compose config failed:\n{proc.stderr}"
    data = yaml.safe_load(proc.stdout)
    assert isinstance(data, dict), f"docker-compose config printed no map:\n{proc.stdout}"
    return data


def _argv(service: dict[str, Any]) -> list[str]:
    """A service's command as an argument list."""
    cmd = service.get("command")
    assert cmd, "service has no command"
    return shlex.split(cmd) if isinstance(cmd, str) else [str(c) for c in cmd]


def _option(argv: list[str], name: str) -> str:
    """Value of ``--name VALUE`` or ``--name=VALUE`` in ``argv``."""
    for i, arg in enumerate(argv):
        if arg == name and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith(name + "="):
            return arg.split("=", 1)[1]
    raise AssertionError(f"{name} not found in command {argv}")


def _host_port(endpoint: str) -> tuple[str, int]:
    """(host, port) of a ``tcp://host:port`` endpoint."""
    parts = urlsplit(endpoint)
    assert parts.scheme == "tcp", f"{endpoint!r} is not a tcp:// endpoint"
    host = "*" if parts.netloc.startswith("*") else parts.hostname
    assert host and parts.port, f"{endpoint!r} lacks a host or port"
    return host, parts.port


def test_compose_config_quiet() -> None:
    """``docker-compose config -q`` accepts the file."""
    proc = _compose("config", "-q")
    assert proc.returncode == 0, f"docker-compose config -q failed:\n{proc.stderr}"


def test_exactly_server_and_worker() -> None:
    """The file defines the two roles and nothing else."""
    config = _resolved()
    assert set(config.get("services", {})) == SERVICES


def test_one_image_for_both() -> None:
    """Both services build the repository into the same image."""
    config = _resolved()
    server, worker = (config["services"][s] for s in ("server", "worker"))
    assert server.get("image") and server.get("image") == worker.get("image")
    assert server.get("build") and server.get("build") == worker.get("build")
    assert Path(server["build"]["context"]).resolve() == ROOT


def test_server_binds_all_interfaces() -> None:
    """The server binds 0.0.0.0 (or ``*``): it must be reachable from the worker's container."""
    config = _resolved()
    argv = _argv(config["services"]["server"])
    host, _ = _host_port(_option(argv, "--bind"))
    assert host in {"0.0.0.0", "*"}, f"server binds {host!r}, not all interfaces"


def test_worker_connects_to_server_service() -> None:
    """The worker connects by service name to the port the server binds, after it starts."""
    config = _resolved()
    services = config["services"]
    _, bind_port = _host_port(_option(_argv(services["server"]), "--bind"))
    worker = services["worker"]
    host, port = _host_port(_option(_argv(worker), "--connect"))
    assert host == "server", f"worker connects to {host!r}, not the service name 'server'"
    assert port == bind_port, f"worker connects to port {port}, server binds {bind_port}"
    assert "server" in worker.get("depends_on", {}), "worker does not depend on server"


def test_no_restart() -> None:
    """A finished (or failed) run stays finished: neither service is restarted."""
    config = _resolved()
    for name in SERVICES:
        assert config["services"][name].get("restart", "no") == "no", f"{name} restarts"


def test_results_volume() -> None:
    """Both services mount the shared results directory at /work/results."""
    config = _resolved()
    for name in SERVICES:
        targets = [str(v).split(":")[1] if isinstance(v, str) else v.get("target")
                   for v in config["services"][name].get("volumes", [])]
        assert "/work/results" in targets, f"{name} does not mount /work/results"


def _dockerfile_instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of every Dockerfile instruction, continuation lines joined."""
    joined = DOCKERFILE.read_text().replace("\\\n", " ")
    out: list[tuple[str, str]] = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), " ".join(rest.split())))
    return out


def test_dockerfile_installs_package() -> None:
    """The Dockerfile builds on python:3.11-slim, installs the copied repo, and drops root."""
    instr = _dockerfile_instructions()
    assert instr and instr[0] == ("FROM", "python:3.11-slim")
    copies = [args.split() for word, args in instr if word == "COPY"]
    dests = {c[-1].rstrip("/") for c in copies if len(c) >= 2 and c[0] == "."}
    assert dests, "the repository is not copied in (COPY . DEST)"
    runs = " && ".join(args for word, args in instr if word == "RUN")
    assert any(f"pip install --no-cache-dir {d}" in runs for d in dests | {"."}), \
        f"the copied repository ({', '.join(sorted(dests))}) is not pip-installed"
    users = [args for word, args in instr if word == "USER"]
    assert users and users[-1].split(":")[0] not in {"root", "0"}, "the image runs as root"
    assert ("EXPOSE", "5555") in instr


def test_dockerignore_excludes_local_state() -> None:
    """The build context leaves out the virtualenv, git data, caches and results."""
    patterns = {ln.strip() for ln in DOCKERIGNORE.read_text().splitlines()}
    for needed in (".venv", ".git", "results", "*.h5"):
        assert needed in patterns, f".dockerignore lacks {needed}"
    assert patterns & {"__pycache__", "**/__pycache__"}, ".dockerignore lacks __pycache__"


def test_server_case_ships_in_the_image() -> None:
    """The case the server runs is a file of cases/, which the Dockerfile copies to
    /work/cases, and it is a valid case."""
    from mbs_server.case import load_case

    argv = _argv(_resolved()["services"]["server"])
    case = next(a for a in argv if a.endswith(".yaml"))
    assert case.startswith("/work/cases/"), case
    assert load_case(ROOT / "cases" / Path(case).name)
    assert "COPY cases /work/cases" in DOCKERFILE.read_text()
