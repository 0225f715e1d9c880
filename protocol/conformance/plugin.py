"""pytest plugin of the conformance suite (registered through the ``pytest11`` entry point).

The suite knows only the protocol: the peers it tests are command templates, given on the
command line or by a project's ``conftest.py`` through the hook
:func:`pytest_fsic_targets`.

Options
-------
``--worker-cmd CMD``
    command that starts a worker under test; ``{endpoint}`` is replaced by the server endpoint
    it must connect to, ``{python}`` by the interpreter, ``{tmpdir}`` by a fresh folder for
    its outputs, and ``{heartbeat_ms}`` and ``{timeout_ms}``, where the template has them, by
    the liveness settings a test needs (the silent-server test waits for the larger of the
    worker's time-out and its own without them: 30 s with the protocol's default), and
    ``{connect_timeout_s}`` by how long it may wait for WELCOME (the test of a server that
    never answers HELLO is skipped without it). May be given several times.
``--worker-fluid FILE``
    YAML map sent as SETUP ``fluid`` to the workers under test (default: the target's own
    fluid, else the mock drag fluid).
``--server-cmd CMD``
    command that starts a server under test; it must bind ``{endpoint}``, accept one worker,
    run at least 5 coupling steps and exit 0 after BYE. ``{heartbeat_ms}`` and
    ``{timeout_ms}``, where the template has them, are replaced by the liveness settings the
    suite needs (the time-out test is skipped without ``{timeout_ms}``). May be given several
    times.

Without either option the suite runs against the default targets: the protocol's own mock
peers (:data:`MOCK_WORKERS`, :data:`MOCK_SERVERS`) and those of every
:func:`pytest_fsic_targets` implementation loaded (a project's ``conftest.py``). Given only
one of the options, the other role's tests are skipped.

Example: ``pytest --pyargs protocol.conformance --worker-cmd "my-worker --connect {endpoint}"``
"""

from __future__ import annotations

import pytest

_LIVENESS = " --heartbeat-ms {heartbeat_ms} --timeout-ms {timeout_ms}"
#: the protocol's mock peers, always among the default targets: name -> command template
#: a worker's wait for WELCOME (``--connect-timeout``), for the test that never answers HELLO
_CONNECT = " --connect-timeout {connect_timeout_s}"
MOCK_WORKERS = {
    "mock-worker": "{python} -m protocol.mock_worker --connect {endpoint}" + _LIVENESS + _CONNECT
}
MOCK_SERVERS = {
    "mock-server": "{python} -m protocol.mock_server --bind {endpoint} --steps 20 "
    "--subiterations 2 --wait 30 -q" + _LIVENESS
}

_TARGETS = pytest.StashKey[dict]()


class TargetHooks:
    """The hook a project implements (in a ``conftest.py`` or a plugin) to add its peers."""

    @pytest.hookspec
    def pytest_fsic_targets(self, config) -> dict:
        """Default targets of the conformance suite, used when neither ``--worker-cmd`` nor
        ``--server-cmd`` is given: a dict with any of the keys ``"workers"`` and
        ``"servers"`` (name -> command template, with the placeholders of the options) and
        ``"fluids"`` (worker name -> path of the YAML SETUP ``fluid`` map for that worker;
        the others get the mock drag fluid). The answers of every implementation are merged.
        """


def pytest_addhooks(pluginmanager):
    pluginmanager.add_hookspecs(TargetHooks)


def pytest_configure(config):
    # every test of the suite carries this marker (``-m conformance`` / ``-m "not conformance"``)
    config.addinivalue_line(
        "markers", "conformance: the protocol conformance suite against a worker or server program"
    )


def pytest_addoption(parser):
    g = parser.getgroup("fsic-conformance", "fsi-cosim protocol conformance")
    g.addoption(
        "--worker-cmd",
        action="append",
        default=[],
        metavar="CMD",
        help="worker under test; {endpoint} is replaced",
    )
    g.addoption(
        "--worker-fluid",
        default=None,
        metavar="FILE",
        help="YAML SETUP fluid map for the workers under test",
    )
    g.addoption(
        "--server-cmd",
        action="append",
        default=[],
        metavar="CMD",
        help="server under test; it must bind {endpoint}",
    )


def default_targets(config) -> dict:
    """The merged default targets: {"workers": {name: cmd}, "servers": {name: cmd},
    "fluids": {worker command: fluid file}}."""
    if _TARGETS not in config.stash:
        out = {"workers": dict(MOCK_WORKERS), "servers": dict(MOCK_SERVERS), "fluids": {}}
        fluids: dict = {}
        for answer in config.hook.pytest_fsic_targets(config=config):
            out["workers"].update(answer.get("workers", {}))
            out["servers"].update(answer.get("servers", {}))
            fluids.update(answer.get("fluids", {}))
        out["fluids"] = {
            out["workers"][name]: str(path)
            for name, path in fluids.items()
            if name in out["workers"]
        }
        config.stash[_TARGETS] = out
    return config.stash[_TARGETS]


@pytest.fixture(scope="session")
def fsic_targets(pytestconfig) -> dict:
    """The default targets (:func:`default_targets`), for tests that start a named peer."""
    return default_targets(pytestconfig)


def _targets(config, opt: str, role: str) -> dict:
    given = config.getoption(opt)
    if given:
        return {f"{opt[2:]}-{i}": c for i, c in enumerate(given)}
    other = "--server-cmd" if opt == "--worker-cmd" else "--worker-cmd"
    return {} if config.getoption(other) else dict(default_targets(config)[role])


def pytest_generate_tests(metafunc):
    for fixture, opt, role in (
        ("worker_cmd", "--worker-cmd", "workers"),
        ("server_cmd", "--server-cmd", "servers"),
    ):
        if fixture in metafunc.fixturenames:
            targets = _targets(metafunc.config, opt, role)
            if targets:
                metafunc.parametrize(fixture, list(targets.values()), ids=list(targets))
            else:
                metafunc.parametrize(
                    fixture,
                    [pytest.param(None, marks=pytest.mark.skip(reason=f"no {opt} given"))],
                    ids=["none"],
                )
