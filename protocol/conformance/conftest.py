"""Fixtures of the conformance suite (options live in :mod:`protocol.conformance.plugin`)."""

from __future__ import annotations

import os

import pytest
import yaml

from ..mock_server import Script
from .harness import FakeServer, FakeWorker, PeerProcess, free_port
from .plugin import default_targets

#: seconds allowed for a peer to start, answer or exit (a cold numba cache is slow); the
#: environment variable FSIC_CONFORMANCE_TIMEOUT sets another (a slow or loaded machine)
TIMEOUT = float(os.environ.get("FSIC_CONFORMANCE_TIMEOUT", "60"))


@pytest.fixture
def worker_fluid(request, worker_cmd) -> dict:
    path = request.config.getoption("--worker-fluid") or default_targets(request.config)[
        "fluids"
    ].get(worker_cmd)
    if path is None:
        return Script().fluid
    with open(path) as fh:
        return yaml.safe_load(fh)


@pytest.fixture
def start_worker(worker_cmd):
    """start_worker(**FakeServer kwargs) -> (FakeServer, PeerProcess of the worker); also
    ``tmpdir`` (the folder of an earlier worker, for a restart) and ``connect_timeout_s``."""
    made: list = []

    def start(worker_liveness=False, tmpdir=None, connect_timeout_s=None, **server_kw):
        # {heartbeat_ms} and {timeout_ms} in the worker's command: the protocol's defaults, or
        # with worker_liveness the fake server's own (so that a time-out test takes the
        # fake server's short time-out, not the larger of the two)
        srv = FakeServer(**server_kw)
        live = (
            {
                "heartbeat_ms": server_kw.get("heartbeat_ms", 200),
                "timeout_ms": server_kw.get("timeout_ms", 5000),
            }
            if worker_liveness
            else {}
        )
        if connect_timeout_s is not None:
            live["connect_timeout_s"] = connect_timeout_s
        proc = PeerProcess(worker_cmd, srv.endpoint, tmpdir=tmpdir, **live)
        made.append((srv, proc))
        return srv, proc

    yield start
    for srv, proc in made:
        proc.kill()
        srv.close()


@pytest.fixture
def start_server(server_cmd):
    """start_server(**FakeWorker kwargs) -> (FakeWorker, PeerProcess of the server)."""
    made: list = []

    def start(server_heartbeat_ms=200, server_timeout_ms=10000, connect=True, **worker_kw):
        endpoint = f"tcp://127.0.0.1:{free_port()}"
        proc = PeerProcess(
            server_cmd, endpoint, heartbeat_ms=server_heartbeat_ms, timeout_ms=server_timeout_ms
        )
        fw = FakeWorker(endpoint, **worker_kw) if connect else None
        made.append((fw, proc))
        return fw, proc, endpoint

    yield start
    for fw, proc in made:
        proc.kill()
        if fw is not None:
            fw.close()
