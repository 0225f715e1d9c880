"""STEP -> FORCES round trip over TCP loopback, against a raw pyzmq ping-pong floor.

For each size (surface nodes; float64 x and v of shape (N, 2) out, float64 f (N, 2) back) it
times, after a warm-up and in interleaved blocks (so that every path sees the same machine
noise), four paths whose server side runs in this process and whose worker side runs in a
separate process each:

- ``raw``: pyzmq ROUTER/DEALER ping-pong with the same frames and bytes as STEP / FORCES (a
  small header frame, then the array frames), no codec, no validation: the floor;
- ``codec``: the same ping-pong with ``protocol.codec`` encode + decode on both sides;
- ``null``: ``ServerSession.step()`` against a ``WorkerSession`` whose handler returns
  precomputed forces: all of the protocol (roles, transport, codec, checks), no physics;
- ``drag``: ``ServerSession.step()`` against ``python -m protocol.mock_worker``: the full round
  trip, mock drag included. Its forces are checked bit for bit against the analytic drag.

Throughput is (bytes of x + v + f) / median round trip, in MB/s (1 MB = 10^6 bytes). Unless
``--no-breakdown``, it also times the in-process pieces of one round trip (codec, validation,
finiteness checks, the mock drag, copies) without sockets.

    python benchmarks/protocol_roundtrip.py [--sizes 100,10000,1000000] [--out docs/benchmarks.md]

``--out -`` prints only; otherwise the section between the ``protocol_roundtrip`` markers of
the output file is replaced (or appended) and the rest of the file is left as it is. The
tables and that section are written by ``protocol_roundtrip_report.py`` (its sibling).
"""

from __future__ import annotations

import argparse
import gc
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import zmq

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from protocol_roundtrip_report import (  # noqa: E402
    breakdown_table,
    cpu_table,
    machine,
    section,
    table,
    targets,
    write_section,
)

from protocol.codec import decode, encode  # noqa: E402
from protocol.mock_server import Script, accept_with_child  # noqa: E402
from protocol.mock_worker import MockDragWorker, drag_forces  # noqa: E402
from protocol.schema import DEFAULT_MAX_MESSAGE_BYTES  # noqa: E402
from protocol.server_session import ServerSession  # noqa: E402
from protocol.transport import ServerSocket  # noqa: E402

DIM = 2
RAW_HEADER = b"\x80" * 140  # as long as the msgpack header of STEP / FORCES (130-145 bytes)


def steps_for(n: int) -> tuple[int, int]:
    """(timed steps, warm-up steps) per size: enough for a stable median."""
    if n <= 1_000:
        return 2000, 200
    if n <= 100_000:
        return 200, 20
    return 30, 5


def payload(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, v = Script(nodes=n).state(0.0)
    return np.ascontiguousarray(x), np.ascontiguousarray(v)


def payload_bytes(n: int) -> int:
    return 3 * n * DIM * 8  # x + v out, f back


# --------------------------------------------------------------------------------------------
# the peers: one object per path, each talking to its own worker process
# --------------------------------------------------------------------------------------------


def echo_main(endpoint: str, codec: bool) -> None:
    """Worker side of the raw ping-pong: DEALER; [hdr, x, v] in -> [hdr, f] out.

    With ``codec``, frames are decoded (STEP) and encoded (FORCES) with protocol.codec, as the
    protocol does, but without the transport's channel or the roles' checks.
    """
    ctx = zmq.Context()
    s = ctx.socket(zmq.DEALER)
    s.linger = 0
    s.connect(endpoint)
    s.send(b"hi")
    replies: dict[int, np.ndarray] = {}
    seq = 0
    while True:
        frames = s.recv_multipart(copy=False)
        if len(frames) < 2:
            break
        nbytes = frames[1].buffer.nbytes  # x: N x D float64, as f
        f = replies.get(nbytes)
        if f is None:
            f = replies[nbytes] = np.ones((nbytes // 16, DIM))
        if codec:
            m = decode(frames, DEFAULT_MAX_MESSAGE_BYTES)
            out = encode(
                "FORCES",
                seq,
                {"step": m["step"], "t": m["t"], "wall_wait_s": 0.0},
                {"f": f},
                re=m.seq,
            )
            seq += 1
        else:
            out = [RAW_HEADER, f]
        s.send_multipart(out, copy=False)
    s.close()
    ctx.term()


class EchoPeer:
    """Raw ROUTER in this process, echo DEALER in a child (``codec``: both sides use it)."""

    def __init__(self, ctx: zmq.Context, codec: bool):
        self.codec = codec
        self.sock = ctx.socket(zmq.ROUTER)
        self.sock.linger = 0
        port = self.sock.bind_to_random_port("tcp://127.0.0.1")
        endpoint = f"tcp://127.0.0.1:{port}"
        argv = [sys.executable, str(Path(__file__).resolve()), "--echo", endpoint]
        self.child = subprocess.Popen(argv + (["--echo-codec"] if codec else []), cwd=REPO)
        if not self.sock.poll(60_000):
            self.child.kill()
            raise RuntimeError("echo process did not connect")
        self.ident = self.sock.recv_multipart()[0]
        self.seq = 0

    def roundtrip(self, x, v) -> None:
        if self.codec:
            self.seq += 1
            frames = encode(
                "STEP",
                self.seq,
                {"step": self.seq, "t": self.seq * 1e-3, "dt": 1e-3},
                {"x": x, "v": v},
            )
            self.sock.send_multipart([self.ident, *frames], copy=False)
            decode(self.sock.recv_multipart(copy=False)[1:], DEFAULT_MAX_MESSAGE_BYTES)
        else:
            self.sock.send_multipart([self.ident, RAW_HEADER, x, v], copy=False)
            self.sock.recv_multipart(copy=False)

    def setup(self, n: int) -> None:
        pass

    def check(self, x, v) -> None:
        pass

    def close(self) -> None:
        self.sock.send_multipart([self.ident, b"bye"])
        self.child.wait(timeout=10)
        self.sock.close()


class NullFluidWorker(MockDragWorker):
    """The mock worker with the physics taken out: FORCES carry the forces of the SETUP state,
    computed once, so that what remains of a round trip is the protocol's own work."""

    name = "fsi-cosim null-fluid worker (benchmark)"

    def setup(self, msg):
        ready = super().setup(msg)
        self.f, _ = drag_forces(self.x, self.v, self.segments, self.params["U"], self.params["c"])
        return ready

    def step(self, msg):
        self.step_done = msg["step"]
        return {"f": self.f}


def null_worker_main(endpoint: str) -> int:
    from protocol.process import run_worker

    return run_worker(NullFluidWorker(), endpoint, prog="null-fluid-worker")


class ProtocolPeer:
    """ServerSession here, a worker process there: the mock drag fluid or the null fluid."""

    def __init__(self, ctx: zmq.Context, null_fluid: bool):
        self.ctx, self.null = ctx, null_fluid
        self.srv = self.session = self.child = None

    def setup(self, n: int) -> None:
        self.close()
        self.n = n
        self.srv = ServerSocket("tcp://127.0.0.1:*", context=self.ctx)
        self.session = ServerSession(self.srv, name="protocol_roundtrip benchmark")
        if self.null:
            argv = [
                sys.executable,
                str(Path(__file__).resolve()),
                "--null-worker",
                self.srv.endpoint,
            ]
        else:
            argv = [sys.executable, "-m", "protocol.mock_worker", "--connect", self.srv.endpoint]
        self.child = subprocess.Popen(argv, cwd=REPO)
        accept_with_child(self.session, self.child, 60.0)
        script = Script(nodes=n)
        x0, v0 = payload(n)
        fields = {
            "dim": DIM,
            "t0": 0.0,
            "dt": script.dt,
            "substeps": 1,
            "fluid": script.fluid,
            "surfaces": [{"name": "disc", "body": "disc", "closed": True}],
        }
        arrays = {
            "x": x0,
            "v": v0,
            "node_offsets": np.array([0, n], np.int64),
            "segments": script.segments(),
        }
        ready = self.session.setup(fields, arrays, timeout_s=120)
        self.dt = ready["dt"]
        self.step_no = 0
        self.fluid = script.fluid
        self.segments = script.segments()

    def roundtrip(self, x, v):
        self.step_no += 1
        return self.session.step(self.step_no, self.step_no * self.dt, self.dt, x, v)

    def check(self, x, v) -> None:
        """One extra step whose forces must equal the analytic drag exactly."""
        msg = self.roundtrip(x, v)
        ref, _ = drag_forces(
            x, v, self.segments, np.asarray(self.fluid["U"], float), float(self.fluid["c"])
        )
        if not np.array_equal(msg["f"], ref):
            raise RuntimeError(f"forces at {self.n} nodes differ from the analytic drag")

    def close(self) -> None:
        if self.session is None:
            return
        try:
            self.session.bye("benchmark complete")
        finally:
            self.srv.close()
            try:
                self.child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.child.kill()
                self.child.wait()
            self.srv = self.session = self.child = None


class BenchPath:
    def __init__(self, label: str, make, doc: str):
        self.label, self.make, self.doc = label, make, doc


PATHS = {  # --paths key: what is timed
    "raw": BenchPath(
        "raw pyzmq",
        lambda ctx: EchoPeer(ctx, codec=False),
        "ROUTER/DEALER ping-pong with the same frames and bytes, no codec, no validation: "
        "the floor",
    ),
    "codec": BenchPath(
        "pyzmq + codec",
        lambda ctx: EchoPeer(ctx, codec=True),
        "the same ping-pong with protocol.codec encode + decode on both sides (no channel, "
        "no roles)",
    ),
    "null": BenchPath(
        "protocol, null fluid",
        lambda ctx: ProtocolPeer(ctx, null_fluid=True),
        "ServerSession <-> WorkerSession (roles + transport + codec, all checks); the "
        "worker's handler returns precomputed forces",
    ),
    "drag": BenchPath(
        "protocol, mock drag",
        lambda ctx: ProtocolPeer(ctx, null_fluid=False),
        "ServerSession <-> `python -m protocol.mock_worker`: the full STEP -> FORCES round trip",
    ),
}


# --------------------------------------------------------------------------------------------
# measurement
# --------------------------------------------------------------------------------------------


def thread_cpu(pid: int) -> dict[str, float]:
    """CPU seconds (user + system) of a process's threads: its main thread ("main"), the
    ZeroMQ I/O threads ("io"), and the others ("other": the heartbeat thread, ZeroMQ's
    reaper); empty where /proc cannot be read (not Linux, the process gone)."""
    out = {"main": 0.0, "io": 0.0, "other": 0.0}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return {}
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        name = stat.split("(", 1)[1].rsplit(")", 1)[0]
        fields = stat.rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / tick
        kind = "main" if int(tid) == pid else ("io" if name.startswith("ZMQbg/IO") else "other")
        out[kind] += cpu
    return out


def _cpu_pair(p) -> tuple[dict, dict]:
    child = getattr(p, "child", None)
    return thread_cpu(os.getpid()), thread_cpu(child.pid) if child is not None else {}


def _cpu_add(acc: dict, before: tuple, after: tuple) -> None:
    for side, b, a in zip(("server", "worker"), before, after, strict=True):
        for k in a:
            if k in b:
                acc[f"{side} {k}"] = acc.get(f"{side} {k}", 0.0) + a[k] - b[k]


def run_size(n: int, peers: dict, blocks: int, scale: float) -> dict:
    steps, warm = steps_for(n)
    steps = max(blocks, int(steps * scale))
    x, v = payload(n)
    for p in peers.values():
        p.setup(n)
    for p in peers.values():
        for _ in range(warm):
            p.roundtrip(x, v)
        p.check(x, v)
    times: dict[str, list[float]] = {k: [] for k in peers}
    cpu: dict[str, dict] = {k: {} for k in peers}  # CPU seconds per thread kind, both sides
    per_block = -(-steps // blocks)
    clock = time.perf_counter_ns
    for b in range(blocks):
        k = min(per_block, steps - b * per_block)
        for label, p in peers.items():
            gc.collect()
            t = times[label]
            before = _cpu_pair(p)
            for _ in range(k):
                t0 = clock()
                p.roundtrip(x, v)
                t.append((clock() - t0) / 1e3)
            _cpu_add(cpu[label], before, _cpu_pair(p))
    paths = {k: stats(t, n) for k, t in times.items()}
    for k, c in cpu.items():  # us per round trip
        paths[k]["cpu"] = {kind: 1e6 * sec / len(times[k]) for kind, sec in c.items()}
    return {"n": n, "bytes": payload_bytes(n), "steps": steps, "warmup": warm, "paths": paths}


def stats(us: list[float], n: int) -> dict:
    a = np.asarray(us)
    med = float(np.median(a))
    return {
        "median": med,
        "p90": float(np.percentile(a, 90)),
        "min": float(a.min()),
        "mbps": payload_bytes(n) / med,
    }  # bytes/us == MB/s


# --------------------------------------------------------------------------------------------
# in-process breakdown (no sockets)
# --------------------------------------------------------------------------------------------


def _time_us(fn, reps: int, repeat: int = 5) -> float:
    fn()
    best = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        for _ in range(reps):
            fn()
        best.append((time.perf_counter_ns() - t0) / 1e3 / reps)
    return min(best)


def breakdown(n: int) -> list[tuple[str, float]]:
    """Per-piece cost of one STEP -> FORCES exchange, measured in-process (us, best of 5)."""
    reps = 2000 if n <= 1_000 else (100 if n <= 100_000 else 3)
    x, v = payload(n)
    seg = Script(nodes=n).segments()
    U, c = np.array([0.2, 0.0]), 2.5
    fields = {"step": 1, "t": 1e-3, "dt": 1e-3}
    step_frames = encode("STEP", 5, fields, {"x": x, "v": v})
    step_bytes = [step_frames[0]] + [bytes(f) for f in step_frames[1:]]
    step_msg = decode(step_bytes, DEFAULT_MAX_MESSAGE_BYTES)
    h = MockDragWorker()
    h.params = {"U": U, "c": c, "dt": 1e-3, "fail_at_step": None, "delay_s": 0.0}
    h.segments, h.x, h.v = seg.astype(np.int64), x.copy(), v.copy()
    f, _ = drag_forces(x, v, seg, U, c)
    f_fields = {"step": 1, "t": 1e-3, "wall_wait_s": 1e-4}
    f_frames = encode("FORCES", 5, f_fields, {"f": f}, re=5)
    f_bytes = [f_frames[0]] + [bytes(b) for b in f_frames[1:]]
    f_msg = decode(f_bytes, DEFAULT_MAX_MESSAGE_BYTES)
    fx = f_msg["f"]
    xs = step_msg["x"]

    def acct():  # as transport.Channel does per send: once for the size check, once after
        return (
            sum(memoryview(b).nbytes for b in f_frames),
            sum(memoryview(b).nbytes for b in f_frames),
        )

    rows = [
        (
            "server: encode STEP (codec.encode, validate)",
            lambda: encode("STEP", 5, fields, {"x": x, "v": v}),
        ),
        (
            "server: encode STEP, validate=False",
            lambda: encode("STEP", 5, fields, {"x": x, "v": v}, validate=False),
        ),
        (
            "worker: decode STEP (codec.decode)",
            lambda: decode(step_bytes, DEFAULT_MAX_MESSAGE_BYTES),
        ),
        (
            "worker: isfinite(x), isfinite(v) (roles._check_step)",
            lambda: (np.all(np.isfinite(xs)), np.all(np.isfinite(step_msg["v"]))),
        ),
        (
            "worker: copy x, v into handler state (MockDragWorker.step)",
            lambda: (h.x.__setitem__(Ellipsis, xs), h.v.__setitem__(Ellipsis, step_msg["v"])),
        ),
        ("worker: drag_forces (mock fluid)", lambda: drag_forces(x, v, seg, U, c)),
        ("worker: encode FORCES", lambda: encode("FORCES", 5, f_fields, {"f": f}, re=5)),
        ("server: decode FORCES", lambda: decode(f_bytes, DEFAULT_MAX_MESSAGE_BYTES)),
        ("server: isfinite(f) (roles._check_forces)", lambda: np.all(np.isfinite(fx))),
        ("either: byte counts per send (transport._send_locked, _send_raw)", acct),
    ]
    return [(name, _time_us(fn, reps)) for name, fn in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--sizes",
        default="100,10000,1000000",
        help="comma-separated surface node counts [%(default)s]",
    )
    ap.add_argument(
        "--out",
        default="docs/benchmarks.md",
        help="Markdown file (relative to the repository) whose benchmark section "
        "is written; '-': print only [%(default)s]",
    )
    ap.add_argument(
        "--paths",
        default=",".join(PATHS),
        help="comma-separated paths to time: raw, codec, null, drag [all]",
    )
    ap.add_argument(
        "--blocks", type=int, default=5, help="interleaved blocks per size [%(default)s]"
    )
    ap.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="multiply the default step counts (2000 / 200 / 30) [%(default)s]",
    )
    ap.add_argument(
        "--no-breakdown",
        dest="breakdown",
        action="store_false",
        help="skip the in-process breakdown",
    )
    ap.add_argument("--echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    ap.add_argument("--echo-codec", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--null-worker", metavar="ENDPOINT", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.echo:
        echo_main(a.echo, a.echo_codec)
        return 0
    if a.null_worker:
        return null_worker_main(a.null_worker)
    load0 = os.getloadavg()[0]
    sizes = [int(s.replace("_", "")) for s in a.sizes.split(",") if s.strip()]
    labels = [p.strip() for p in a.paths.split(",") if p.strip()]
    unknown = [p for p in labels if p not in PATHS]
    if unknown or not sizes or min(sizes) < 3:
        ap.error(
            f"unknown path {unknown[0]!r} (known: {','.join(PATHS)})"
            if unknown
            else "--sizes needs node counts >= 3"
        )
    ctx = zmq.Context()
    peers = {}
    results = []
    try:
        for label in labels:
            peers[label] = PATHS[label].make(ctx)
        for n in sizes:
            print(f"... {n:,} nodes", file=sys.stderr, flush=True)
            results.append(run_size(n, peers, a.blocks, a.scale))
    finally:
        for p in peers.values():
            p.close()
    rows = {n: breakdown(n) for n in sizes} if a.breakdown else {}
    print(table(results, PATHS))
    t = targets(results, PATHS)
    if t:
        print("\n" + t)
    c = cpu_table(results, PATHS)
    if c:
        print("\n" + c)
    if rows:
        print("\n" + breakdown_table(rows))
    if a.out != "-":
        argv_shown = sys.argv[1:] if argv is None else list(argv)
        cmd = "python benchmarks/protocol_roundtrip.py" + (
            " " + shlex.join(argv_shown) if argv_shown else ""
        )
        out = Path(a.out) if Path(a.out).is_absolute() else REPO / a.out
        m = machine(REPO)
        m["load"] = f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after"
        write_section(out, section(cmd, results, rows, m, PATHS, labels))
        print(f"\nwrote {out}", file=sys.stderr)
    ctx.term()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
