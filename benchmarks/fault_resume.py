"""Restart after a fault: a coupled run with checkpoints is faulted after its second
checkpoint, must end with one clear line and an intact results file, and ``mbs-server run
--resume`` must then finish it with the results of the run that was never faulted.

The faults are those of :mod:`benchmarks.fault_detection` (SIGKILL or SIGSTOP of the worker
or of the server; on two network namespaces a link set down, every packet lost or delayed)
and two that land in a checkpoint: the worker or the server killed while it writes its half
of one (``kill-worker-in-checkpoint``, ``kill-server-in-checkpoint``: a process that dies
halfway through writing the file). Two layouts:

- ``local``: the server starts its worker (``--worker-cmd``, the default command with short
  heartbeats; the main path); a stopped worker is left stopped (the server kills it when it
  reaps it), a stopped server is continued once its worker has timed out and exited;
- ``bind``: ``mbs-server run --bind`` and an external ``protocol.mock_worker`` (on two hosts
  for the network faults, CURVE on); the stopped side is continued once the other has ended,
  a cut link restored before the resume, which again runs server and worker on their hosts.

:func:`benchmarks.results_check.differences` compares every dataset of two results files
(max abs difference; the wall times and file names excepted). tests/test_fault_resume.py
asserts it is 0;
``python benchmarks/fault_detection.py --resume`` prints it per fault (docs/reliability.md,
"Restart after a fault").
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

if str(Path(__file__).resolve().parents[1]) not in sys.path:  # run as a script
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.fault_detection import (  # noqa: E402
    PORT,
    PY,
    ROOT,
    SERVER_ADDR,
    Hosts,
    Peer,
    cut,
    free_port,
)
from benchmarks.results_check import differences, intact  # noqa: E402

#: a disc on a spring in a linear-drag stream: 1000 steps, checkpoints every 200; the worker
#: sleeps 2 ms in every STEP, so that a fault lands in the middle of a step and of the run
MOCK_CASE = {
    "name": "disc_fault_resume",
    "time": {"end": 1.0, "dt": 1.0e-3},
    "bodies": [
        {
            "type": "rigid",
            "name": "disc",
            "density": 1000.0,
            "position": [0.0, 0.0],
            "surface": {"type": "circle", "radius": 0.01, "nodes": 16},
        }
    ],
    "forces": [
        {
            "type": "spring",
            "body": "disc",
            "other_point": [0.0, 0.0],
            "stiffness": 50.0,
            "damping": 0.1,
        }
    ],
    "solver": {"coupling": "linearized"},
    "fluid": {"model": "mock-drag", "U": [0.2, 0.05], "c": 2.5, "dt": 1.0e-3, "delay_s": 0.002},
    "output": {"every": 1, "flush_every": 7, "checkpoint_interval": 0.2},
}

#: a cell in a periodic SPH channel (also tests/test_resume.py's), checkpoints every 3e-5 s
SPH_CASE = {
    "name": "cell_fault_resume",
    "time": {"end": 1.2e-4, "dt": "auto"},
    "bodies": [
        {
            "type": "rigid",
            "name": "cell",
            "density": 1000.0,
            "position": [30.0e-6, 12.5e-6],
            "surface": {"type": "circle", "radius": 5.0e-6, "nodes": 24},
        }
    ],
    "solver": {"coupling": "linearized"},
    "fluid": {
        "model": "sph",
        "dx": 2.5e-6,
        "v_ref": 0.3,
        "gravity": [960.0, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [60.0e-6, 25.0e-6], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [60.0e-6, 0.0]]},
            {"name": "top", "points": [[0.0, 25.0e-6], [60.0e-6, 25.0e-6]]},
        ],
    },
    "output": {"every": 5, "checkpoint_interval": 3.0e-5, "snapshot_interval": 2.0e-5},
}

LOCAL_FAULTS = ("kill-worker", "stop-worker", "stop-server", "kill-server")
IN_CHECKPOINT = ("kill-worker-in-checkpoint", "kill-server-in-checkpoint")
#: the checkpoints listed before the fault (it comes some steps after the last of them);
#: the faults in a checkpoint hit the writing of this one
AFTER_CHECKPOINTS = 2
#: a bound on each wait: a hang, not a slow machine
BOUND_S = 120.0

#: the mock worker, dying halfway through writing its checkpoint AFTER_CHECKPOINTS
DYING_IN_CHECKPOINT_WORKER = f"""
import os, signal
import protocol.mock_worker as m

class Dying(m.MockDragWorker):
    def checkpoint(self, msg):
        if msg["index"] == {AFTER_CHECKPOINTS}:
            name = f"mock_checkpoint_{{os.getpid()}}_{{msg['index']:05d}}.json"
            with open(os.path.join(self.outdir, name), "w") as fh:
                fh.write('{{"step": ')
                fh.flush()
                os.kill(os.getpid(), signal.SIGKILL)
        return super().checkpoint(msg)

m.worker_command("mock-worker", Dying.impl_version, Dying, overlap=True,
                 connect_default=m.DEFAULT_ENDPOINT, outdir_default=None, doc="dying")()
"""

#: the server, dying halfway through writing its checkpoint AFTER_CHECKPOINTS
DYING_IN_CHECKPOINT_SERVER = f"""
import os, signal, sys
from mbs_server import restart

_save = restart.save

def save(path, ck):
    if ck.index == {AFTER_CHECKPOINTS}:
        whole = _save(str(path) + ".whole", ck).read_bytes()
        os.remove(str(path) + ".whole")
        tmp = str(path) + ".tmp"
        with open(tmp, "wb") as fh:
            fh.write(whole[: len(whole) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    return _save(path, ck)

restart.save = save
from mbs_server.cli import main
sys.argv[0] = "mbs-server"
main()
"""


def write_case(case: dict, folder: Path, name: str = "case.yaml") -> Path:
    p = folder / name
    p.write_text(yaml.safe_dump(case))
    return p


def worker_cmd(model: str, outdir: Path, timing: tuple[int, int], script: Path | None = None):
    """The local worker's command (``--worker-cmd``): the one ``mbs-server run`` starts for
    ``model`` without it, plus the heartbeat and time-out ``timing`` (the default worker asks
    for a 30 s time-out, and the longer one wins); ``script`` instead of the module."""
    from mbs_server.cli import default_worker_cmd, plan_layout

    cmd = default_worker_cmd(outdir, plan_layout("shared"), model)
    if script is not None:
        cmd = cmd.replace("-m protocol.mock_worker", shlex.quote(str(script)))
    return cmd + f" --heartbeat-ms {timing[0]} --timeout-ms {timing[1]}"


def _timing(timing) -> list[str]:
    return ["--heartbeat-ms", str(timing[0]), "--timeout-ms", str(timing[1])]


@dataclass
class Layout:
    """How the server and its worker run: ``local`` (the server starts it) or ``bind`` (an
    external ``protocol.mock_worker``; on two hosts where ``hosts`` is given)."""

    kind: str
    model: str
    folder: Path
    timing: tuple[int, int] = (100, 500)
    hosts: Hosts | None = None

    def start(self, case: Path, out: Path, resume: bool = False, fault: str = ""):
        """(server, worker): Peers; worker None for a local one (its stderr is the server's)."""
        where = ["--resume", str(out)] if resume else ["-o", str(out)]
        head = [PY, "-m", "mbs_server"]
        if fault == "kill-server-in-checkpoint":
            head = [PY, "-c", DYING_IN_CHECKPOINT_SERVER]
        script = None
        if fault == "kill-worker-in-checkpoint":
            script = self.folder / "dying_worker.py"
            script.write_text(DYING_IN_CHECKPOINT_WORKER)
        if self.kind == "local":
            wcmd = worker_cmd(self.model, out.parent / f"{out.stem}_fluid", self.timing, script)
            argv = [*head, "run", str(case), *where, "-q", *_timing(self.timing)]
            return Peer("server", [*argv, "--worker-cmd", wcmd]), None
        if self.hosts is None:
            endpoint = f"tcp://127.0.0.1:{free_port()}"
            s_pre = w_pre = s_sec = w_sec = []
        else:
            h, keys = self.hosts, self.folder / "keys"
            endpoint = f"tcp://{SERVER_ADDR}:{PORT}"
            if not keys.exists():
                subprocess.run(
                    [PY, "-m", "mbs_server", "keygen", str(keys)],
                    cwd=ROOT,
                    check=True,
                    capture_output=True,
                    timeout=60,
                )
            s_pre, w_pre = ["ip", "netns", "exec", h.a], ["ip", "netns", "exec", h.b]
            s_sec, w_sec = ["--keys", str(keys / "server")], ["--keys", str(keys / "worker")]
        argv = [*s_pre, *head, "run", str(case), *where, "-q", *_timing(self.timing)]
        server = Peer("server", [*argv, "--bind", endpoint, "--wait", "60", *s_sec])
        outdir = out.parent / f"{out.stem}_fluid"  # as a local worker's: either resumes
        mod = ["-m", "protocol.mock_worker"] if script is None else [str(script)]
        opts = ["--connect", endpoint, "--connect-timeout", "60", "--outdir", str(outdir)]
        worker = Peer("worker", [*w_pre, PY, *mod, *opts, *_timing(self.timing), *w_sec])
        return server, worker


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            st = _stat(int(d))
            if st is not None and int(st[1]) == pid:
                out.append(int(d))
    return out


def _stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def gone(pid: int) -> bool:
    """Whether ``pid`` has exited (a zombie too)."""
    st = _stat(pid)
    return st is None or st[0] in ("Z", "X")


def wait_until(cond, what: str, bound: float = BOUND_S) -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > bound:
            raise TimeoutError(f"{what}: not within {bound:.0f} s")
        time.sleep(0.01)


def progress(path: Path) -> tuple[int, int, int, int]:
    """(records, the last step recorded, checkpoints listed, the last checkpoint's step) of
    a results file being written; zeros (-1 for steps) while it cannot be read."""
    from mbs_server.output import open_results

    try:
        with open_results(path) as f:
            step, ck = f["step"], f["checkpoints/step"]
            last = int(step[-1]) if len(step) else -1
            return len(step), last, len(ck), int(ck[-1]) if len(ck) else -1
    except (OSError, KeyError, IndexError):
        return 0, -1, 0, -1


def worker_of(server: Peer) -> int:
    """The pid of the worker a server started (its child with ``--connect``)."""
    found: list[int] = []

    def started():
        for pid in children(server.proc.pid):
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    if b"--connect" in fh.read():
                        found.append(pid)
                        return True
            except OSError:
                continue
        if server.proc.poll() is not None:
            raise RuntimeError(f"the server ended before its worker started:\n{server.stderr}")
        return False

    wait_until(started, "the local worker starts")
    return found[0]


@dataclass
class Faulted:
    """One faulted run and its resume: the error lines of each side (with their arrival
    times), the exit statuses, the results file's state, the resume's outcome."""

    fault: str
    how: str = ""
    t_fault: float = 0.0
    ck_step: int = -1  # the step of the last checkpoint listed before the fault
    lines: dict[str, list[tuple[float, str]]] = field(default_factory=dict)
    status: dict[str, int | None] = field(default_factory=dict)
    results: str | None = None  # what is wrong with the faulted run's file (None: intact)
    resume_rc: int | None = None
    resume_stderr: str = ""
    resumed_from: int | None = None

    def detection_s(self, side: str) -> float | None:
        ls = self.lines.get(side) or []
        return ls[0][0] - self.t_fault if ls else None

    def line(self, side: str) -> str:
        ls = self.lines.get(side) or []
        return ls[0][1] if ls else ""


def _split(server: Peer, worker: Peer | None) -> dict[str, list[tuple[float, str]]]:
    """Each side's error lines (a local worker writes to the server's stderr)."""
    lines = server.lines + (worker.lines if worker is not None else [])
    errs = [(t, ln) for t, ln in lines if ": error: " in ln]
    return {
        "server": [e for e in errs if e[1].startswith("mbs-server")],
        "worker": [e for e in errs if not e[1].startswith("mbs-server")],
    }


def _inject(fault: str, server: Peer, worker: Peer | None, wpid: int, hosts) -> str:
    if fault.startswith(("stop-", "kill-")):
        sig = signal.SIGSTOP if fault.startswith("stop-") else signal.SIGKILL
        if fault.endswith("server"):
            server.signal(sig)
        else:
            try:
                os.kill(wpid, sig)
            except ProcessLookupError:
                raise RuntimeError(worker_gone_early(server)) from None
        return f"{sig.name} of the {fault.split('-')[1]}"
    return cut(hosts, fault)


def worker_gone_early(server: Peer) -> str:
    """What to say when the worker is gone before its fault: the server's state and lines
    (a rare failure of the fault tests, not understood yet: the worker reported a lost
    connection to a server that printed nothing)."""
    time.sleep(1.0)
    rc = server.proc.poll()
    return (
        f"the worker had exited before its fault was injected; the server's exit status: "
        f"{rc!r} (None: still running); its output:\n{server.stderr}"
    )


def restore(hosts: Hosts, fault: str) -> None:
    """Undo a network fault of :func:`benchmarks.fault_detection.cut`."""
    if fault == "link-down":
        hosts.ip("-n", hosts.a, "link", "set", hosts.veth_a, "up")
    else:
        for ns, dev in ((hosts.a, hosts.veth_a), (hosts.b, hosts.veth_b)):
            hosts.tc(ns, "qdisc", "del", "dev", dev, "root", check=False)


def _end(fault: str, server: Peer, worker: Peer | None, wpid: int) -> dict[str, int | None]:
    """Wait for both sides to end after ``fault``; a stopped one is continued once the other
    has ended (a local worker left stopped: its server kills it when it reaps it)."""
    status: dict[str, int | None] = {}
    if fault == "stop-server":  # the worker times out first, then the server is continued
        if worker is not None:
            status["worker"] = worker.wait(BOUND_S)
        else:
            wait_until(lambda: gone(wpid), "the worker of a stopped server exits")
        server.signal(signal.SIGCONT)
    if fault == "stop-worker" and worker is not None:
        status["server"] = server.wait(BOUND_S)
        worker.signal(signal.SIGCONT)
    status.setdefault("server", server.wait(BOUND_S))
    if worker is not None:
        status.setdefault("worker", worker.wait(BOUND_S))
    else:
        wait_until(lambda: gone(wpid), "the local worker exits")
    return status


def fault_and_resume(
    fault: str,
    layout: Layout,
    case: dict,
    lead_steps: int | None = None,
    inspect=None,
    resume_in: Layout | None = None,
    during=None,
) -> Faulted:
    """Run ``case``, inject ``fault`` once its second checkpoint is listed and a step
    ``lead_steps`` after it recorded (default: 50 where every step is recorded, else 0), or
    in the writing of its third (:data:`IN_CHECKPOINT`), call ``during(results)``; wait for
    both sides to end, call ``inspect(results)``, restore a cut link, then resume the run
    (in ``resume_in``, by default the same layout). Never hangs: each wait is bounded by
    :data:`BOUND_S` (TimeoutError), and every process it started is killed at the end."""
    if lead_steps is None:
        lead_steps = 50 if case["output"].get("every", 1) == 1 else 0
    folder = layout.folder
    case_path, out = write_case(case, folder), folder / "run.h5"
    o = Faulted(fault)
    server, worker = layout.start(case_path, out, fault=fault)
    peers = [server, worker]
    try:
        wpid = worker_of(server) if worker is None else worker.proc.pid
        if fault in IN_CHECKPOINT:  # the victim kills itself in the middle of its write
            before = 0
            victim = server.proc.pid if fault.startswith("kill-server") else wpid
            wait_until(lambda: gone(victim), "a death in a checkpoint")
            o.t_fault, o.how = time.monotonic(), "SIGKILL while writing a checkpoint"
        else:

            def due():
                _, last, k, step = progress(out)
                if server.proc.poll() is not None:
                    raise RuntimeError(f"the run ended before the fault:\n{server.stderr}")
                # (records may be sparser than steps: lead_steps 0 is "at once")
                return k >= AFTER_CHECKPOINTS and (not lead_steps or last >= step + lead_steps)

            wait_until(due, f"{AFTER_CHECKPOINTS} checkpoints")
            before = progress(out)[0]
            o.t_fault = time.monotonic()
            o.how = _inject(fault, server, worker, wpid, layout.hosts)
        if during is not None:
            during(out)
        o.status = _end(fault, server, worker, wpid)
        o.lines = _split(server, worker)
        o.results = intact(out, before)
        o.ck_step = progress(out)[3]
        if inspect is not None:
            inspect(out)
        if fault in ("link-down", "loss", "delay"):
            restore(layout.hosts, fault)
        server, worker = (resume_in or layout).start(case_path, out, resume=True)
        peers += [server, worker]
        o.resume_rc = server.wait(BOUND_S)
        if worker is not None:
            worker.wait(BOUND_S)
        o.resume_stderr = "\n".join(ln for _, ln in server.lines)
        from mbs_server.output import open_results

        with open_results(out) as f:
            o.resumed_from = int(f.attrs.get("resumed_from_step", -1))
        return o
    finally:
        for p in peers:
            if p is not None:
                p.stop()


def reference(layout: Layout, case: dict) -> Path:
    """The run of ``case`` without a fault, in ``layout``'s folder (``reference.h5``)."""
    case_path, out = write_case(case, layout.folder), layout.folder / "reference.h5"
    server, worker = layout.start(case_path, out)
    try:
        rc = server.wait(BOUND_S)
        if rc != 0:
            raise RuntimeError(f"the reference run failed ({rc}):\n{server.stderr}")
    finally:
        for p in (server, worker):
            if p is not None:
                p.stop()
    return out


#: each fault: (the side whose line must come first and what it names, the other side's)
EXPECTED = {
    "kill-worker": ("server", "PEER_GONE", None),
    "stop-worker": ("server", "TIMEOUT", None),
    "stop-server": ("worker", "TIMEOUT", "server"),
    "kill-server": ("worker", "PEER_GONE", None),
    "kill-worker-in-checkpoint": ("server", "PEER_GONE", None),
    "kill-server-in-checkpoint": ("worker", "PEER_GONE", None),
    "link-down": ("server", "TIMEOUT", "worker"),
    "loss": ("server", "TIMEOUT", "worker"),
    "delay": ("server", "TIMEOUT", "worker"),
}


def problems(o: Faulted, timeout_ms: int) -> list[str]:
    """What is wrong with the faulted run (empty: all as it should be): each side alive at
    the end has exactly one error line and status 1, the detecting side names the fault
    (TIMEOUT or PEER_GONE) within six time-outs; the results file intact; the resume exited
    with status 0 from the last checkpoint listed before the fault."""
    out = []
    first, says, other = EXPECTED[o.fault]
    killed = "server" if "kill-server" in o.fault else "worker" if "kill-worker" in o.fault else ""
    for side in ("server", "worker"):
        if side == killed:
            continue
        n = len(o.lines.get(side, []))
        stopped_local = o.fault == "stop-worker" and side == "worker" and "worker" not in o.status
        if n != (0 if stopped_local else 1):  # a local stopped worker is killed, silent
            out.append(f"{side}: {n} error lines: {o.lines.get(side)}")
        if side in o.status and o.status[side] != 1:
            out.append(f"{side} ended with status {o.status[side]}")
    took = o.detection_s(first)
    if took is None or says not in o.line(first):
        out.append(f"{first} did not report {says}: {o.line(first)!r}")
    elif took > 6 * timeout_ms / 1000:
        out.append(f"{first} reported it after {took:.2f} s")
    if other is not None and o.detection_s(other) is None:
        out.append(f"{other} said nothing")
    if o.results is not None:
        out.append(f"results: {o.results}")
    if o.resume_rc != 0:
        out.append(f"the resume ended with status {o.resume_rc}:\n{o.resume_stderr}")
    elif o.resumed_from != o.ck_step:
        out.append(f"resumed from step {o.resumed_from}, not the checkpoint's {o.ck_step}")
    if "Traceback" in o.resume_stderr:
        out.append(o.resume_stderr)
    return out


# -- the table of docs/reliability.md ----------------------------------------------------------
def table(faults, kind: str, timing: tuple[int, int], repeat: int = 1) -> tuple[list[str], int]:
    """Each fault ``repeat`` times in layout ``kind`` (network faults: ``bind`` on two
    hosts), resumed and compared with one run without a fault: Markdown rows, and how many
    faults had problems (:func:`problems`, or a difference)."""
    import tempfile

    from benchmarks.fault_detection import NET_FAULTS, Unavailable, two_hosts

    rows = [
        "| fault | layout | injected by | first line | detection (s) | other side "
        "| resumed from step | resume | datasets compared | max abs difference | checks |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    bad = 0
    with tempfile.TemporaryDirectory(prefix="fsif-ref-") as tmp:
        ref = reference(Layout("local", "mock-drag", Path(tmp), timing), MOCK_CASE)
        for fault in faults:
            runs = []
            for _ in range(repeat):
                with tempfile.TemporaryDirectory(prefix="fsif-") as d:
                    d = Path(d)
                    try:
                        if fault in NET_FAULTS:
                            with two_hosts() as hosts:
                                lay = Layout("bind", "mock-drag", d, timing, hosts)
                                o = fault_and_resume(fault, lay, MOCK_CASE)
                            where = "bind, two hosts"
                        else:
                            o = fault_and_resume(
                                fault, Layout(kind, "mock-drag", d, timing), MOCK_CASE
                            )
                            where = kind
                    except Unavailable as exc:
                        rows.append(f"| {fault} | skipped: {exc} | | | | | | | | | |")
                        break
                    runs.append((o, differences(ref, d / "run.h5"), where))
            if not runs:
                continue
            wrong = [p for o, _, _ in runs for p in problems(o, timing[1])]
            wrong += [f"differs: {b}" for _, (_, _, b), _ in runs if b]
            bad += bool(wrong)
            for p in wrong:
                sys.stderr.write(f"{fault}: {p}\n")
            o, (n, _, _), where = runs[0]
            first = EXPECTED[fault][0]
            dets = [r[0].detection_s(first) for r in runs]
            dets = [x for x in dets if x is not None]
            det = (
                "none"
                if not dets
                else f"{min(dets):.3f}" + (f" - {max(dets):.3f}" if len(dets) > 1 else "")
            )
            worst = max(w for _, (_, w, _), _ in runs)
            ok = sum(r[0].resume_rc == 0 for r in runs)
            rows.append(
                f"| {fault} | {where} | {o.how} | `{o.line(first)}` | {det} | {_other(o, first)} | "
                f"{', '.join(sorted({str(r[0].resumed_from) for r in runs}))} | "
                f"{ok}/{len(runs)} exit 0 | {n} | {worst:g} | {'FAILED' if wrong else 'ok'} |"
            )
    return rows, bad


def _other(o: Faulted, first: str) -> str:
    side = "worker" if first == "server" else "server"
    if "kill-" + side in o.fault:
        return "(killed)"
    if not o.line(side):
        return "(stopped, killed by its server)" if o.fault == "stop-worker" else "no line"
    return f"`{o.line(side)}`, at {o.detection_s(side):.3f}"
