"""Fault injection into a running coupled session: how long each side takes to report it.

A coupled run (``mbs-server run`` with the mock-drag spring-disc demo, ``--bind``, and an
external ``protocol.mock_worker``, both with the same ``--heartbeat-ms`` and
``--timeout-ms``) is faulted once it has flushed some records, and the time from the fault
to each side's one error line is measured:

- ``stop-worker``, ``stop-server``: SIGSTOP of that process (the other side must report
  TIMEOUT after about the negotiated time-out); the stopped process is then continued and
  must end with its own one line;
- ``kill-worker``, ``kill-server``: SIGKILL (the other side sees the connection drop at once:
  PEER_GONE);
- ``link-down``, ``loss``, ``delay`` (two network namespaces joined by a veth pair, CURVE
  on, as in tests/test_two_hosts.py; root and iproute2): the veth link set down; every packet
  dropped (``tc netem loss 100%`` on both ends; where the kernel has no netem, the
  ``blackhole`` qdisc, which drops every packet the same way); every packet delayed by far
  more than the time-out (``netem delay``; without netem, ``tbf`` at 8 bit/s: packets wait in
  its queue for tens of seconds). Both sides must report TIMEOUT.

After each fault the results file must still read, with at least the records flushed before
the fault, all finite, marked incomplete. The script prints a Markdown table (the one in
docs/reliability.md)::

    python benchmarks/fault_detection.py                       # 100 ms / 500 ms, every fault
    python benchmarks/fault_detection.py --heartbeat-ms 200 --timeout-ms 1000 --repeat 3
    python benchmarks/fault_detection.py --faults stop-worker,loss

tests/test_faults.py and tests/test_netfaults.py run the same scenarios (:func:`run_fault`)
and assert only event-based bounds.

With ``--resume`` each fault hits a run with checkpoints instead, which ``mbs-server run
--resume`` then finishes; the table gives the difference from the run without the fault
(benchmarks/fault_resume.py; ``--layout local``, the default, or ``bind``)::

    python benchmarks/fault_detection.py --resume --repeat 2
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script: `python benchmarks/fault_detection.py`
    sys.path.insert(0, str(ROOT))
PY = sys.executable
LOCAL_FAULTS = ("stop-worker", "stop-server", "kill-worker", "kill-server")
NET_FAULTS = ("link-down", "loss", "delay")
FAULTS = LOCAL_FAULTS + NET_FAULTS
#: records flushed before the fault is injected (the case flushes every 20 steps)
RECORDS_BEFORE = 60
FLUSH_EVERY = 20
START_TIMEOUT_S = 90.0
SERVER_ADDR, WORKER_ADDR, PORT = "198.51.100.1", "198.51.100.2", 5555


class Unavailable(Exception):
    """The machine cannot set up a scenario (no root, no iproute2, no namespaces)."""


@dataclass
class Peer:
    """A process whose stderr lines are kept with the monotonic time they arrived."""

    name: str
    argv: list[str]
    proc: subprocess.Popen = field(init=False)
    lines: list[tuple[float, str]] = field(default_factory=list)
    t_exit: float | None = None  # when it exited (monotonic)

    def __post_init__(self):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen(
            self.argv,
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        for ln in self.proc.stderr:
            self.lines.append((time.monotonic(), ln.rstrip("\n")))
        self.proc.wait()
        self.t_exit = time.monotonic()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        """Exit status, or None if still running after ``timeout`` s."""
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        self._reader.join(timeout=2)
        return rc

    @property
    def stderr(self) -> str:
        return "\n".join(ln for _, ln in self.lines)

    def error_lines(self) -> list[tuple[float, str]]:
        return [(t, ln) for t, ln in self.lines if ": error: " in ln]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=2)


# -- two hosts -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hosts:
    """Network namespaces ``a`` (server) and ``b`` (worker) joined by veth ``veth_a``-``veth_b``."""

    a: str
    b: str
    veth_a: str = "fsif-va"
    veth_b: str = "fsif-vb"

    def ip(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        proc = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
        if check and proc.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)} failed: {proc.stderr.strip()}")
        return proc

    def tc(self, ns: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        return self.ip("netns", "exec", ns, "tc", *args, check=check)

    def has_netem(self) -> bool:
        """Whether the kernel has the netem qdisc (tried on A's end, then removed)."""
        ok = (
            self.tc(
                self.a,
                "qdisc",
                "add",
                "dev",
                self.veth_a,
                "root",
                "netem",
                "delay",
                "1ms",
                check=False,
            ).returncode
            == 0
        )
        if ok:
            self.tc(self.a, "qdisc", "del", "dev", self.veth_a, "root", check=False)
        return ok


@contextmanager
def two_hosts() -> Iterator[Hosts]:
    """Namespaces A and B with a veth link (as tests/test_two_hosts.py); always removed.
    Raises :class:`Unavailable` where namespaces cannot be made."""
    if os.geteuid() != 0:
        raise Unavailable("network namespaces need root (euid != 0)")
    if shutil.which("ip") is None or shutil.which("tc") is None:
        raise Unavailable("iproute2 'ip' and 'tc' are needed on PATH")
    tag = f"{os.getpid()}-{uuid.uuid4().hex[:4]}"
    h = Hosts(a=f"fsif-a-{tag}", b=f"fsif-b-{tag}")
    made: list[str] = []
    try:
        for ns in (h.a, h.b):
            proc = h.ip("netns", "add", ns, check=False)
            if proc.returncode != 0:
                raise Unavailable(f"'ip netns add' failed: {proc.stderr.strip()}")
            made.append(ns)
        h.ip(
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
            h.ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            h.ip("-n", ns, "link", "set", "lo", "up")
            h.ip("-n", ns, "link", "set", dev, "up")
        yield h
    finally:
        for ns in made:
            h.ip("netns", "del", ns, check=False)


def cut(hosts: Hosts, fault: str) -> str:
    """Inject a network fault between A and B; returns how (for the table)."""
    ends = ((hosts.a, hosts.veth_a), (hosts.b, hosts.veth_b))
    if fault == "link-down":
        hosts.ip("-n", hosts.a, "link", "set", hosts.veth_a, "down")
        return "ip link set down"
    netem = hosts.has_netem()
    if fault == "loss":
        qdisc = ["netem", "loss", "100%"] if netem else ["blackhole"]
    elif fault == "delay":
        qdisc = (
            ["netem", "delay", "10s", "limit", "100000"]
            if netem
            else ["tbf", "rate", "8bit", "burst", "1600", "latency", "60s"]
        )
    else:
        raise ValueError(fault)
    for ns, dev in ends:
        hosts.tc(ns, "qdisc", "add", "dev", dev, "root", *qdisc)
    return "tc " + " ".join(qdisc)


# -- the run ---------------------------------------------------------------------------------
def long_case(folder: Path) -> tuple[Path, Path]:
    """The spring-disc demo (mock-drag) over 1000 s, flushed every 20 steps: case, output."""
    c = yaml.safe_load((ROOT / "cases" / "demo_spring_disc.yaml").read_text())
    out = folder / "out.h5"
    c["time"]["end"] = 1000.0
    c["output"] = {"file": str(out), "flush_every": FLUSH_EVERY}
    case = folder / "case.yaml"
    case.write_text(yaml.safe_dump(c))
    return case, out


def records(path: Path) -> int:
    """Records in a results file that may be open for writing (0 while it cannot be read)."""
    from mbs_server.output import open_results

    try:
        with open_results(path) as f:
            return int(f["time"].shape[0])
    except (OSError, KeyError):
        return 0


def check_results(path: Path, at_least: int) -> str | None:
    """None when the results file reads, holds ``at_least`` records or more, all finite and
    increasing in time, and is marked incomplete; else what is wrong."""
    from mbs_server.output import open_results

    try:
        with open_results(path) as f:
            t, q = f["time"][:], f["bodies/disc/q"][:]
            forces = f["bodies/disc/fsi_force"].shape[0]
            complete = bool(f.attrs.get("complete", False))
    except (OSError, KeyError) as exc:
        return f"{path} does not read: {exc}"
    if len(t) < at_least:
        return f"{len(t)} records, fewer than the {at_least} flushed before the fault"
    if not (np.all(np.diff(t) > 0) and np.all(np.isfinite(q)) and forces == len(t)):
        return "records not increasing, not finite or of uneven length"
    if complete:
        return "marked complete"
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Outcome:
    """One fault: when it was injected, how, and each side's ending."""

    fault: str
    how: str
    heartbeat_ms: int
    timeout_ms: int
    t_fault: float
    peers: dict[str, Peer]
    status: dict[str, int | None]
    results: str | None  # None: the results file is intact

    def detection_s(self, side: str) -> float | None:
        """Seconds from the fault to ``side``'s first error line (None: none)."""
        lines = self.peers[side].error_lines()
        return lines[0][0] - self.t_fault if lines else None

    def exit_s(self, side: str) -> float | None:
        """Seconds from the fault to ``side``'s exit (None: it did not exit by itself)."""
        t = self.peers[side].t_exit
        return None if t is None or self.status[side] is None else t - self.t_fault

    def line(self, side: str) -> str:
        lines = self.peers[side].error_lines()
        return lines[0][1] if lines else ""


#: which sides must report each fault, first the one that detects it
DETECTORS = {
    "stop-worker": ("server", "worker"),
    "stop-server": ("worker", "server"),
    "kill-worker": ("server",),
    "kill-server": ("worker",),
    "link-down": ("server", "worker"),
    "loss": ("server", "worker"),
    "delay": ("server", "worker"),
}


def negotiated(server: tuple[int, int], worker: tuple[int, int]) -> tuple[int, int]:
    """The (heartbeat_ms, timeout_ms) that WELCOME carries for these two sides' options."""
    from protocol.session import negotiate

    side = {"version": [1, 0], "max_message_bytes": 1, "capabilities": []}
    w = negotiate(
        {**side, "heartbeat_ms": server[0], "timeout_ms": server[1]},
        {**side, "heartbeat_ms": worker[0], "timeout_ms": worker[1]},
    )
    return w["heartbeat_ms"], w["timeout_ms"]


def run_fault(
    fault: str,
    folder: Path,
    heartbeat_ms: int = 100,
    timeout_ms: int = 500,
    hosts: Hosts | None = None,
    worker_timing: tuple[int, int] | None = None,
) -> Outcome:
    """Run the demo between a server and a worker, inject ``fault`` once RECORDS_BEFORE
    records are flushed, wait for both sides to end; never hangs (a peer still running
    after a generous bound is killed and has status None). ``heartbeat_ms``,
    ``timeout_ms``: both sides' options, or the server's where ``worker_timing`` gives the
    worker's; the Outcome holds the negotiated values."""
    if fault in NET_FAULTS and hosts is None:
        raise ValueError(f"{fault} needs two hosts")
    case, out = long_case(folder)
    w_hb, w_to = worker_timing or (heartbeat_ms, timeout_ms)
    timing = ["--heartbeat-ms", str(heartbeat_ms), "--timeout-ms", str(timeout_ms)]
    w_timing = ["--heartbeat-ms", str(w_hb), "--timeout-ms", str(w_to)]
    if hosts is None:
        endpoint = f"tcp://127.0.0.1:{free_port()}"
        s_pre = w_pre = []
        s_sec = w_sec = []
    else:
        endpoint = f"tcp://{SERVER_ADDR}:{PORT}"
        keys = folder / "keys"
        subprocess.run(
            [PY, "-m", "mbs_server", "keygen", str(keys)],
            cwd=ROOT,
            check=True,
            capture_output=True,
            timeout=60,
        )
        s_pre, w_pre = ["ip", "netns", "exec", hosts.a], ["ip", "netns", "exec", hosts.b]
        s_sec, w_sec = ["--keys", str(keys / "server")], ["--keys", str(keys / "worker")]
    server = Peer(
        "server",
        [
            *s_pre,
            PY,
            "-m",
            "mbs_server",
            "run",
            str(case),
            "-o",
            str(out),
            "-q",
            "--bind",
            endpoint,
            "--wait",
            "60",
            *timing,
            *s_sec,
        ],
    )
    worker = Peer(
        "worker",
        [
            *w_pre,
            PY,
            "-m",
            "protocol.mock_worker",
            "--connect",
            endpoint,
            "--connect-timeout",
            "60",
            *w_timing,
            *w_sec,
        ],
    )
    peers = {"server": server, "worker": worker}
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while records(out) < RECORDS_BEFORE:
            if time.monotonic() > deadline or server.proc.poll() is not None:
                raise RuntimeError(
                    f"the run did not reach {RECORDS_BEFORE} records:\n{server.stderr}\n"
                    f"{worker.stderr}"
                )
            time.sleep(0.05)
        before = records(out)
        t_fault = time.monotonic()
        if fault.startswith(("stop-", "kill-")):
            sig = signal.SIGSTOP if fault.startswith("stop-") else signal.SIGKILL
            peers[fault.split("-")[1]].signal(sig)
            how = f"{sig.name} of the {fault.split('-')[1]}"
        else:
            how = cut(hosts, fault)
        bound = 10 * timeout_ms / 1000 + 10  # generous: a hang, not a slow detection
        first, *rest = DETECTORS[fault]
        status = {first: peers[first].wait(bound)}
        for side in rest:
            peers[side].signal(signal.SIGCONT)  # a stopped peer goes on and finds out
            status[side] = peers[side].wait(bound)
        for side in peers:
            status.setdefault(side, peers[side].wait(1))
        hb, to = negotiated((heartbeat_ms, timeout_ms), (w_hb, w_to))
        return Outcome(fault, how, hb, to, t_fault, peers, status, check_results(out, before))
    finally:
        for p in peers.values():
            p.stop()


#: detection must come before this many time-outs: a generous, event-based bound (a hang or a
#: missed fault exceeds it, a loaded machine does not)
TIMEOUTS_BOUND = 6


def problems(o: Outcome) -> list[str]:
    """What is wrong with how a fault was reported (empty: all as it should be): every side
    must end with status 1 and exactly one error line, no traceback; each side that detects
    the fault itself (the first of DETECTORS, both for a network cut) within TIMEOUTS_BOUND
    time-outs, naming TIMEOUT (or PEER_GONE for a kill), not before the peer can have gone
    silent (half a time-out); the results file intact to its last flush."""
    out = []
    for side in DETECTORS[o.fault]:  # a killed side says nothing
        peer = o.peers[side]
        if o.status[side] != 1:
            out.append(f"{side} ended with status {o.status[side]}:\n{peer.stderr}")
        if "Traceback" in peer.stderr or len(peer.error_lines()) != 1:
            out.append(f"{side} did not end with one error line:\n{peer.stderr}")
    timeout_s = o.timeout_ms / 1000
    detectors = DETECTORS[o.fault] if o.fault in NET_FAULTS else DETECTORS[o.fault][:1]
    for side in detectors:
        took, line = o.detection_s(side), o.line(side)
        says = "PEER_GONE" if o.fault.startswith("kill-") else "TIMEOUT"
        if took is None or says not in line:
            out.append(f"{side} did not report {says}: {line!r}")
        elif took > TIMEOUTS_BOUND * timeout_s:
            out.append(f"{side} reported it after {took:.2f} s")
        elif says == "TIMEOUT" and took < 0.5 * timeout_s:
            out.append(f"{side} reported TIMEOUT after only {took:.3f} s")
    if o.fault.startswith("stop-"):  # the stopped side, continued, learns of the end from
        victim = o.fault.split("-")[1]  # the peer's ERROR or the lost link, blames no one
        if not any(w in o.line(victim) for w in ("peer reports TIMEOUT", "PEER_GONE")):
            out.append(f"the continued {victim} said {o.line(victim)!r}")
    if o.results is not None:
        out.append(f"results: {o.results}")
    return out


# -- the table -------------------------------------------------------------------------------
def _span(xs: list[float | None]) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "none"
    return f"{xs[0]:.3f}" if len(xs) == 1 else f"{min(xs):.3f} - {max(xs):.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--heartbeat-ms", type=int, default=100, help="both sides' (server's)")
    ap.add_argument("--timeout-ms", type=int, default=500, help="both sides' (server's)")
    ap.add_argument("--worker-heartbeat-ms", type=int, default=None, help="default: the same")
    ap.add_argument("--worker-timeout-ms", type=int, default=None, help="default: the same")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--faults", default=None, help="default: every fault")
    ap.add_argument(
        "--resume",
        action="store_true",
        help="after each fault resume the run (checkpoints every 200 steps) and compare it "
        "with the run without a fault (benchmarks/fault_resume.py); also the kills in a "
        "checkpoint",
    )
    ap.add_argument(
        "--layout",
        choices=("local", "bind"),
        default="local",
        help="with --resume: the server starts its worker, or an external one (the "
        "network faults are always bind, on two hosts)",
    )
    args = ap.parse_args(argv)
    if args.resume:
        return _resume_table(args)
    faults = [f.strip() for f in (args.faults or ",".join(FAULTS)).split(",") if f.strip()]
    server = (args.heartbeat_ms, args.timeout_ms)
    worker = (args.worker_heartbeat_ms or server[0], args.worker_timeout_ms or server[1])
    hb, to = negotiated(server, worker)
    bad = 0
    print(
        f"Options: server --heartbeat-ms {server[0]} --timeout-ms {server[1]}, worker "
        f"--heartbeat-ms {worker[0]} --timeout-ms {worker[1]}; negotiated heartbeat_ms {hb}, "
        f"timeout_ms {to}. {args.repeat} run(s) each (min - max); times in s from the fault.\n"
    )
    print(
        "| fault | injected by | detected by | its line | detection | exit | other side "
        "| results | checks |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for fault in faults:
        runs: list[Outcome] = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory(prefix="fsif-") as tmp:
                try:
                    if fault in NET_FAULTS:
                        with two_hosts() as hosts:
                            runs.append(run_fault(fault, Path(tmp), *server, hosts, worker))
                    else:
                        runs.append(run_fault(fault, Path(tmp), *server, None, worker))
                except Unavailable as exc:
                    print(f"| {fault} | skipped: {exc} | | | | | | | |")
                    break
        if not runs:
            continue
        first, *rest = DETECTORS[fault]
        wrong = [p for o in runs for p in problems(o)]
        bad += bool(wrong)
        for p in wrong:
            sys.stderr.write(f"{fault}: {p}\n")
        other = (
            "; ".join(
                f"{s}{' (continued)' if fault.startswith('stop-') else ''}: "
                f"`{runs[0].line(s) or 'no line'}`, at {_span([o.detection_s(s) for o in runs])}"
                for s in rest
            )
            or "-"
        )
        print(
            f"| {fault} | {runs[0].how} | {first} | `{runs[0].line(first)}` | "
            f"{_span([o.detection_s(first) for o in runs])} | "
            f"{_span([o.exit_s(first) for o in runs])} | {other} | "
            f"{runs[0].results or 'intact'} | {'FAILED' if wrong else 'ok'} |"
        )
    return 1 if bad else 0


def _resume_table(args) -> int:
    from benchmarks.fault_resume import IN_CHECKPOINT, table

    every = ",".join((*FAULTS[:4], *IN_CHECKPOINT, *NET_FAULTS))
    faults = [f.strip() for f in (args.faults or every).split(",") if f.strip()]
    timing = (args.heartbeat_ms, args.timeout_ms)
    print(
        f"Restart after a fault: both sides --heartbeat-ms {timing[0]} --timeout-ms "
        f"{timing[1]}; {args.repeat} run(s) each; detection in s from the fault to the "
        "first side's line; the difference is over every dataset but the wall times and "
        "file names.\n"
    )
    rows, bad = table(faults, args.layout, timing, args.repeat)
    print("\n".join(rows))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
