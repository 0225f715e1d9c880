"""A network cut between server and worker on two "hosts" (network namespaces joined by a
veth pair, CURVE on; tests/test_two_hosts.py): the veth link set down, every packet lost
(netem loss 100 %, or the blackhole qdisc where the kernel has no netem) and every packet
delayed far past the time-out (netem delay, or tbf at 8 bit/s). TCP notices none of these
for minutes: each side must find it by the negotiated time-out, report TIMEOUT in one line
and leave its results intact (benchmarks/fault_detection.py runs the scenarios and measures
the times of docs/reliability.md). After each cut the link is restored and ``mbs-server run
--resume`` finishes the run on the same two hosts (or on one, the server starting its worker):
the results are those of the run without the cut, bit for bit (benchmarks/fault_resume.py).
Needs root and iproute2; skips otherwise.
"""

from __future__ import annotations

import pytest

from benchmarks import fault_resume as fr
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


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """The checkpointed mock-drag case run without a fault (on one host)."""
    return fr.reference(
        fr.Layout("local", "mock-drag", tmp_path_factory.mktemp("ref")), fr.MOCK_CASE
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    "fault, resume_on",
    [("link-down", "hosts"), ("loss", "hosts"), ("delay", "hosts"), ("link-down", "one")],
)
def test_a_cut_run_resumes_to_the_uninterrupted_result(
    fault, resume_on, hosts, reference_run, tmp_path
):
    """Server on host A, worker on host B, checkpoints every 200 steps; the link is cut
    after the second. Both sides report TIMEOUT in one line; once the link is back the run
    resumes on the two hosts, the new worker on B restoring the checkpoint it wrote there
    (the server's checkpoint names it), or on one host with a local worker."""
    two = fr.Layout("bind", "mock-drag", tmp_path, (100, 500), hosts)
    one = fr.Layout("local", "mock-drag", tmp_path, (100, 500))
    o = fr.fault_and_resume(
        fault, two, fr.MOCK_CASE, resume_in=two if resume_on == "hosts" else one
    )
    assert not fr.problems(o, 500), "\n".join(fr.problems(o, 500))
    assert "TIMEOUT" in o.line("server") and "TIMEOUT" in o.line("worker"), o.lines
    n, worst, bad = fr.differences(reference_run, tmp_path / "run.h5")
    assert not bad and worst == 0.0 and n >= 8, (bad, worst)
