"""This repository's programs as default targets of the conformance suite.

:func:`pytest_fsic_targets` (the hook of :mod:`protocol.conformance.plugin`) adds
``sph-worker`` (with the mock drag fluid, and with its own SPH fluid), ``lbm-worker`` (with
its LB fluid) and ``mbs-server`` (with its conformance case) to the protocol's mock peers.
The suite takes them whenever pytest runs in this repository (this file sits at its root, so
``pytest`` and ``pytest protocol/conformance`` both load it) and neither ``--worker-cmd`` nor
``--server-cmd`` is given. An installed copy of the suite (``pytest --pyargs
protocol.conformance``) knows only the protocol's mock peers and what the command line names.
The case files are package data, found with importlib.resources. Shared fixtures of the tests
live in ``tests/conftest.py``.
"""

from __future__ import annotations

import shlex
from importlib.resources import files


def _case(package: str) -> str:
    """The conformance case shipped with ``package`` (``<package>/cases/conformance.yaml``)."""
    return str(files(package) / "cases" / "conformance.yaml")


_LIVENESS = " --heartbeat-ms {heartbeat_ms} --timeout-ms {timeout_ms}"
_W = _LIVENESS + " --connect-timeout {connect_timeout_s}"
#: worker name -> command template (placeholders: protocol.conformance.plugin)
WORKERS = {
    "sph-worker": "{python} -m sph_client --connect {endpoint} --outdir {tmpdir}" + _W,
    "sph-worker-sph-fluid": "{python} -m sph_client --connect {endpoint} --outdir {tmpdir}/sph"
    + _W,
    "lbm-worker-lbm-fluid": "{python} -m lbm_worker --connect {endpoint} --outdir {tmpdir}/lbm"
    + _W,
}
#: worker name -> the SETUP fluid it is tested with (the others: the mock drag fluid)
FLUIDS = {"sph-worker-sph-fluid": _case("sph_client"), "lbm-worker-lbm-fluid": _case("lbm_worker")}
#: server name -> command template
SERVERS = {
    "mbs-server": "{python} -m mbs_server run "
    + shlex.quote(_case("mbs_server"))
    + " --bind {endpoint} --wait 30 -q -o {tmpdir}/out.h5"
    + _LIVENESS,
}


def pytest_fsic_targets(config):
    return {"workers": WORKERS, "servers": SERVERS, "fluids": FLUIDS}


def pytest_collection_modifyitems(config, items):
    """The fast tier (``make test-fast``: ``-m "not slow"``) runs the conformance suite against
    the protocol's mock peers only; against this repository's programs it is ``slow`` (each
    case starts a worker or server process that imports numba: 1-3 s a case, 130 s in all), and
    so are the suite's cases that wait out heartbeats or a killed peer (2-4 s each)."""
    import pytest

    waits = {"test_heartbeats_while_idle", "test_server_process_killed_mid_run"}
    for item in items:
        spec = getattr(item, "callspec", None)
        if spec is None or item.get_closest_marker("conformance") is None:
            continue
        if not spec.id.startswith("mock-") or item.originalname in waits:
            item.add_marker(pytest.mark.slow)
