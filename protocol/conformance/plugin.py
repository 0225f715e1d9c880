"""pytest plugin of the conformance suite (registered through the ``pytest11`` entry point).

Options
-------
``--worker-cmd CMD``
    command that starts a worker under test; ``{endpoint}`` is replaced by the server endpoint
    it must connect to, ``{python}`` by the interpreter, and ``{heartbeat_ms}`` and
    ``{timeout_ms}``, where the template has them, by the liveness settings a test needs (the
    silent-server test waits for the larger of the worker's time-out and its own without
    them: 30 s with the protocol's default). May be given several times.
``--worker-fluid FILE``
    YAML map sent as SETUP ``fluid`` to the workers under test (default: the mock drag fluid).
``--server-cmd CMD``
    command that starts a server under test; it must bind ``{endpoint}``, accept one worker,
    run at least 5 coupling steps and exit 0 after BYE. ``{heartbeat_ms}`` and
    ``{timeout_ms}``, where the template has them, are replaced by the liveness settings the
    suite needs (the time-out test is skipped without ``{timeout_ms}``). May be given several
    times.

Without either option the suite runs against this package's own peers (the mocks and
``sph-worker``). Given only one of
them, the other role's tests are skipped.

Example: ``pytest --pyargs protocol.conformance --worker-cmd "my-worker --connect {endpoint}"``
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

_SPH_FLUID = Path(__file__).resolve().parents[2] / "sph_client" / "cases" / "conformance.yaml"
_LBM_FLUID = Path(__file__).resolve().parents[2] / "lbm_worker" / "cases" / "conformance.yaml"
_LIVENESS = " --heartbeat-ms {heartbeat_ms} --timeout-ms {timeout_ms}"
DEFAULT_WORKERS = {
    "mock-worker": "{python} -m protocol.mock_worker --connect {endpoint}" + _LIVENESS,
    "sph-worker": "{python} -m sph_client --connect {endpoint} --outdir {tmpdir}" + _LIVENESS,
    "sph-worker-sph-fluid": "{python} -m sph_client --connect {endpoint} --outdir {tmpdir}/sph"
    + _LIVENESS,
    "lbm-worker-lbm-fluid": "{python} -m lbm_worker --connect {endpoint} --outdir {tmpdir}/lbm"
    + _LIVENESS,
}
#: SETUP fluid file for a default worker target (the others get --worker-fluid, or the mock
#: drag fluid)
DEFAULT_FLUIDS = {DEFAULT_WORKERS["sph-worker-sph-fluid"]: _SPH_FLUID,
                  DEFAULT_WORKERS["lbm-worker-lbm-fluid"]: _LBM_FLUID}
_MBS_CASE = Path(__file__).resolve().parents[2] / "mbs_server" / "cases" / "conformance.yaml"
DEFAULT_SERVERS = {
    "mbs-server": "{python} -m mbs_server run " + shlex.quote(str(_MBS_CASE))
    + " --bind {endpoint} --wait 30 -q -o {tmpdir}/out.h5 "
    "--heartbeat-ms {heartbeat_ms} --timeout-ms {timeout_ms}",
    "mock-server": "{python} -m protocol.mock_server --bind {endpoint} --steps 20 --wait 30 -q "
    "--heartbeat-ms {heartbeat_ms} --timeout-ms {timeout_ms}"
}


def pytest_addoption(parser):
    g = parser.getgroup("fsic-conformance", "fsi-cosim protocol conformance")
    g.addoption("--worker-cmd", action="append", default=[], metavar="CMD",
                help="worker under test; {endpoint} is replaced")
    g.addoption("--worker-fluid", default=None, metavar="FILE",
                help="YAML SETUP fluid map for the workers under test")
    g.addoption("--server-cmd", action="append", default=[], metavar="CMD",
                help="server under test; it must bind {endpoint}")


def _targets(config, opt: str, defaults: dict) -> dict:
    given = config.getoption(opt)
    if given:
        return {f"{opt[2:]}-{i}": c for i, c in enumerate(given)}
    other = "--server-cmd" if opt == "--worker-cmd" else "--worker-cmd"
    return {} if config.getoption(other) else dict(defaults)


def pytest_generate_tests(metafunc):
    for fixture, opt, defaults in (("worker_cmd", "--worker-cmd", DEFAULT_WORKERS),
                                   ("server_cmd", "--server-cmd", DEFAULT_SERVERS)):
        if fixture in metafunc.fixturenames:
            targets = _targets(metafunc.config, opt, defaults)
            if targets:
                metafunc.parametrize(fixture, list(targets.values()), ids=list(targets))
            else:
                metafunc.parametrize(fixture, [pytest.param(None, marks=pytest.mark.skip(
                    reason=f"no {opt} given"))], ids=["none"])
