"""A network cut between server and worker on two "hosts" (network namespaces joined by a
veth pair, CURVE on; tests/test_two_hosts.py): the veth link set down, every packet lost
(netem loss 100 %, or the blackhole qdisc where the kernel has no netem) and every packet
delayed far past the time-out (netem delay, or tbf at 8 bit/s). TCP notices none of these
for minutes: each side must find it by the negotiated time-out, report TIMEOUT in one line
and leave its results intact (benchmarks/fault_detection.py runs the scenarios and measures
the times of docs/reliability.md). Needs root and iproute2; skips otherwise.
"""

from __future__ import annotations

import pytest

from benchmarks.fault_detection import Unavailable, problems, run_fault, two_hosts

pytestmark = [pytest.mark.e2e, pytest.mark.netns]


@pytest.fixture
def hosts():
    try:
        with two_hosts() as h:
            yield h
    except Unavailable as exc:
        pytest.skip(str(exc))


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["link-down", "loss", "delay"])
def test_network_cut_is_reported_by_both_sides(fault, hosts, tmp_path):
    o = run_fault(fault, tmp_path, heartbeat_ms=100, timeout_ms=500, hosts=hosts)
    assert not problems(o), "\n".join(problems(o))  # both sides: TIMEOUT, one line each
