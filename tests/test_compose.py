"""The container set-up: docker-compose.yml as the real Compose parser reads it, and the Dockerfile.

The compose checks run ``docker-compose config`` (Compose 1.29, no engine needed) and skip when
the binary is absent; the Dockerfile checks are plain text checks.
"""

from __future__ import annotations

import functools
import os
import re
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
HOST_OVERRIDE = ROOT / "scripts" / "compose.host.yml"
COMPOSE_RUN = ROOT / "scripts" / "compose_run.sh"


def _compose_bin() -> str:
    """Path of the ``docker-compose`` binary, or skip the test."""
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose binary not found on PATH; cannot parse docker-compose.yml")
    return exe


def _compose(
    *args: str, files: tuple[Path, ...] = (COMPOSE_FILE,)
) -> subprocess.CompletedProcess[str]:
    """Run ``docker-compose -f FILE... ARGS`` in the repository root, with none of the FSIC_
    variables that the compose files read set."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("FSIC_")}
    return subprocess.run(
        [
            _compose_bin(),
            "--project-directory",
            str(ROOT),
            *(a for f in files for a in ("-f", str(f))),
            *args,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        env=env,
    )


@functools.cache
def _resolved(files: tuple[Path, ...] = (COMPOSE_FILE,)) -> dict[str, Any]:
    """The compose files as resolved by ``docker-compose config`` (YAML); failures not cached."""
    proc = _compose("config", files=files)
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
        targets = [
            str(v).split(":")[1] if isinstance(v, str) else v.get("target")
            for v in config["services"][name].get("volumes", [])
        ]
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
    """The Dockerfile builds on BASE_IMAGE (python:3.11-slim unless told), installs the copied
    repo, and drops root."""
    instr = _dockerfile_instructions()
    assert instr[:2] == [("ARG", "BASE_IMAGE=python:3.11-slim"), ("FROM", "${BASE_IMAGE}")]
    copies = [args.split() for word, args in instr if word == "COPY"]
    dests = {c[-1].rstrip("/") for c in copies if len(c) >= 2 and c[0] == "."}
    assert dests, "the repository is not copied in (COPY . DEST)"
    runs = " && ".join(args for word, args in instr if word == "RUN")
    assert any(
        re.search(rf"pip install --no-cache-dir (--no-deps )?{re.escape(d)}( |$)", runs)
        for d in dests | {"."}
    ), f"the copied repository ({', '.join(sorted(dests))}) is not pip-installed"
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


def test_dockerfile_pip_trusts_a_given_ca_bundle() -> None:
    """PIP_CERT_FILE, a path in the build context, becomes pip's CA bundle for every install
    (the dependencies and the package)."""
    instr = _dockerfile_instructions()
    assert ("ARG", "PIP_CERT_FILE=") in instr
    assert ("COPY", "${PIP_CERT_FILE:-pyproject.toml} /deps/pip-ca") in instr
    installs = [args for word, args in instr if word == "RUN" and "pip install" in args]
    assert len(installs) == 2
    for install in installs:
        assert 'if [ -n "$PIP_CERT_FILE" ]; then export PIP_CERT=/deps/pip-ca; fi' in install
        assert install.index("PIP_CERT=") < install.index("pip install")


def test_services_end_on_their_own() -> None:
    """Stopped by --abort-on-container-exit, each service gets a signal it ignores (SIGWINCH)
    and a grace period, so that it finishes and exits with its own status, and neither runs
    as root."""
    for name, service in _resolved()["services"].items():
        assert service.get("stop_signal") == "SIGWINCH", name
        assert service.get("stop_grace_period"), name
        assert str(service.get("user", "")).split(":")[0] not in {"", "0", "root"}, name


def test_host_network_override() -> None:
    """scripts/compose.host.yml: both services on the host's network, the server bound to
    loopback only and the worker connecting to it there, the case from a mounted folder."""
    config = _resolved((COMPOSE_FILE, HOST_OVERRIDE))
    services = config["services"]
    assert set(services) == SERVICES
    for name in SERVICES:
        assert services[name].get("network_mode") == "host", name
    server_argv = _argv(services["server"])
    host, port = _host_port(_option(server_argv, "--bind"))
    assert host == "127.0.0.1", f"server binds {host!r}, not loopback"
    whost, wport = _host_port(_option(_argv(services["worker"]), "--connect"))
    assert (whost, wport) == ("127.0.0.1", port)
    case = next(a for a in server_argv if a.endswith(".yaml"))
    assert case == "/work/cases-run/demo_cell_channel.yaml", case
    mounts = {
        str(v).split(":")[1]: str(v).split(":")[0] for v in services["server"].get("volumes", [])
    }
    assert Path(mounts["/work/cases-run"]).resolve() == ROOT / "cases"
    assert "/work/results" in mounts


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("FSIC_COMPOSE_RUN") != "1",
    reason="the two-container run needs root, apt and a few minutes: set "
    "FSIC_COMPOSE_RUN=1 (or run scripts/compose_run.sh; "
    "docs/containers.md)",
)
def test_compose_run(tmp_path: Path) -> None:
    """scripts/compose_run.sh brings up the server and worker containers on the shortened demo
    and checks the results file they write to the mounted folder."""
    env = {**os.environ, "FSIC_COMPOSE_DIR": str(tmp_path / "compose-run")}
    proc = subprocess.run(
        ["bash", str(COMPOSE_RUN)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=1500,
        check=False,
    )
    tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-30:])
    assert proc.returncode == 0, f"scripts/compose_run.sh failed:\n{tail}"
    assert "demo_cell_channel.h5: complete, " in proc.stdout + proc.stderr, tail
