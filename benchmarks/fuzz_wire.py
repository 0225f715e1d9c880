"""Fuzz real peers over the wire: mutated valid messages to a listening server and to workers.

Three campaigns, each against real processes (the conformance suite's default commands,
``protocol.conformance.plugin``):

- ``listen``: one listening server (default ``mbs-server``) gets ``--listen`` mutated first
  messages over one connection. Every first message must be answered (ERROR or REJECT; a
  mutation that the reference decoder predicts to be an acceptable HELLO is mutated again, so
  the server stays in LISTENING). Counted: a *crash* when the server exits or writes a
  traceback, a *hang* when no answer comes within ``--reply-s``. A crash or a hang restarts it.
- ``session``: ``--sessions`` times, a fresh server, a valid handshake and SETUP, then a
  mutated READY (or, every other time, a valid READY and a mutated FORCES); then the fake
  worker leaves. The server must end within ``--exit-s`` with status 0 or 1 and at most one
  line on stderr, never a traceback.
- ``worker``: ``--workers`` times, a fresh worker process (default ``mock-worker``) gets a
  mutated WELCOME, or a valid WELCOME and a mutated SETUP, or those and a mutated STEP; then the
  fake server leaves. The worker must end within ``--exit-s`` as above.

A *crash* is a traceback on stderr, a death by a signal, or an exit status other than 0 and 1;
*noisy* counts endings with more than one line on stderr; a *hang* is a peer that does not
answer or exit in time (it is killed). The exit status is 1 when anything crashed or hung.

    python benchmarks/fuzz_wire.py --listen 2000 --sessions 4 --workers 20 --seed 1
    python benchmarks/fuzz_wire.py --listen 100000 --sessions 100 --workers 600 --seed 20

``--server`` and ``--worker`` pick other default peers (``mock-server``, ``sph-worker``, ...);
``--json FILE`` writes the counts and the first failures.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path

import numpy as np
import zmq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.fuzz_mutations import mutate  # noqa: E402
from protocol import schema  # noqa: E402
from protocol.codec import decode, encode  # noqa: E402
from protocol.conformance.harness import (  # noqa: E402
    FakeServer,
    FakeWorker,
    PeerProcess,
    free_port,
)
from protocol.conformance.plugin import MOCK_SERVERS, MOCK_WORKERS  # noqa: E402
from protocol.errors import CosimError  # noqa: E402


def _repo_targets() -> tuple[dict, dict]:
    """This repository's conformance targets, from the root conftest.py (loaded by its path:
    ``import conftest`` could find tests/conftest.py first)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "conftest.py"
    spec = importlib.util.spec_from_file_location("fsic_repo_targets", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.SERVERS, mod.WORKERS


SERVERS, WORKERS = _repo_targets()
#: the conformance suite's default targets (protocol.conformance.plugin, conftest.py)
DEFAULT_SERVERS = {**MOCK_SERVERS, **SERVERS}
DEFAULT_WORKERS = {**MOCK_WORKERS, **WORKERS}

LIMIT = 1 << 31  # what the fuzzer's own decoder accepts from the peers under test

# -- valid messages ----------------------------------------------------------------------------

HELLO = {
    "name": "fuzz",
    "capabilities": ["linearization", "snapshot", "checkpoint"],
    "heartbeat_ms": 200,
    "timeout_ms": 5000,
    "max_message_bytes": 1 << 30,
    "impl_version": "1",
    "host": "h",
    "pid": 1,
}


def _example(spec) -> tuple[dict, dict]:
    vals = {
        "int": 1,
        "float": 0.5,
        "str": "s",
        "bool": True,
        "map": {"k": 1},
        "list": [],
        "version": [1, 0],
    }
    fields = {}
    for f in spec.fields:
        v = f.choices[0] if f.choices else vals[f.type]
        if f.minimum is not None and f.type != "bool" and v < f.minimum:
            v = type(v)(f.minimum) + (1 if f.exclusive else 0)
        fields[f.name] = v
    sizes = {"N": 3, "D": 2, "S1": 2, "M": 3, "K": 2, "P": 4}
    arrays = {
        a.name: np.zeros(
            tuple(sizes[s] if isinstance(s, str) else s for s in a.shape), dtype=a.dtypes[-1]
        )
        for a in spec.arrays
    }
    return fields, arrays


def first_messages() -> list[list]:
    """Valid messages of every type (HELLO several times over): what a listening server's
    first messages are mutated from."""
    out = [encode("HELLO", 0, HELLO)] * 4
    for t, spec in schema.MESSAGES.items():
        f, a = _example(spec)
        out.append(encode(t, 0, f, a, re=0 if spec.reply_to else None))
    return [[bytes(x) for x in m] for m in out]


def acceptable_hello(frames: list) -> bool:
    """Would a reference server start a session with this first message?"""
    try:
        msg = decode(frames, 1 << 30)
    except Exception:  # ProtocolError; anything else (an older codec) is no HELLO either
        return False
    return msg.type == "HELLO" and msg.seq == 0 and msg.version[0] == schema.VERSION[0]


# -- outcome bookkeeping -----------------------------------------------------------------------


class Tally:
    def __init__(self):
        self.counts = {"messages": 0, "crashes": 0, "hangs": 0, "noisy": 0}
        self.failures: list[dict] = []

    def fail(self, kind: str, what: str, frames=None, stderr: str = "") -> None:
        self.counts[kind] += 1
        if len(self.failures) < 20:
            self.failures.append(
                {
                    "kind": kind,
                    "what": what,
                    "stderr": stderr[-2000:],
                    "frames": [f[:200].hex() for f in frames or []],
                }
            )
        last = stderr.strip().splitlines()[-1:] or [""]
        print(f"  {kind}: {what}: {last[0][:300]}", file=sys.stderr)


def judge_exit(proc: PeerProcess, tally: Tally, exit_s: float, what: str, frames) -> None:
    """The peer must end within ``exit_s``, with status 0 or 1, no traceback, one line."""
    try:
        rc = proc.wait(exit_s)
    except AssertionError:
        tally.fail("hangs", f"{what}: no exit within {exit_s:g} s", frames, proc.stderr)
        return
    err = proc.stderr
    if "Traceback" in err or rc not in (0, 1):
        tally.fail("crashes", f"{what}: exit status {rc}", frames, err)
    elif len([ln for ln in err.splitlines() if ln.strip()]) > 1:
        tally.fail("noisy", f"{what}: {len(err.splitlines())} lines on stderr", frames, err)


# -- campaigns ---------------------------------------------------------------------------------


def server_cmd(name: str) -> str:
    """The conformance suite's command for the server ``name``, waiting for a worker for as
    long as the campaign lasts (the suite's ``--wait 30`` would end a long listening run)."""
    cmd = DEFAULT_SERVERS[name]
    assert "--wait 30 " in cmd, cmd
    return cmd.replace("--wait 30 ", "--wait 1000000 ")


def _start_server(cmd: str):
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    proc = PeerProcess(cmd, endpoint, heartbeat_ms=200, timeout_ms=5000)
    return proc, endpoint


def _dealer(ctx, endpoint: str):
    s = ctx.socket(zmq.DEALER)
    s.linger = 0
    s.connect(endpoint)
    return s


def listen(cmd: str, n: int, rng: random.Random, tally: Tally, reply_s: float) -> None:
    bases = first_messages()
    ctx = zmq.Context.instance()
    proc, endpoint = _start_server(cmd)
    sock = _dealer(ctx, endpoint)
    started = time.monotonic()
    try:
        for i in range(n):
            base = rng.choice(bases)
            for _ in range(20):
                frames = mutate(base, rng)
                if not acceptable_hello(frames):
                    break
            tally.counts["messages"] += 1
            sock.send_multipart(frames)
            wait = reply_s if i else max(reply_s, 60.0)  # the first: the server starts
            if sock.poll(int(wait * 1000)):
                reply = sock.recv_multipart()
                try:
                    rtype = decode(reply, LIMIT).type
                except Exception as exc:
                    rtype = f"undecodable ({exc})"
                if rtype not in ("ERROR", "REJECT"):
                    tally.fail("crashes", f"listening server answered {rtype}", frames)
                if "Traceback" not in proc.stderr and proc.proc.poll() is None:
                    continue
            alive = proc.proc.poll() is None
            kind = "hangs" if alive and "Traceback" not in proc.stderr else "crashes"
            tally.fail(
                kind,
                f"listening server: {'no answer' if alive else 'exited'} (message {i})",
                frames,
                proc.stderr,
            )
            proc.kill()
            sock.close()
            proc, endpoint = _start_server(cmd)
            sock = _dealer(ctx, endpoint)
    finally:
        sock.close()
        proc.kill()
    dt = time.monotonic() - started
    print(f"listen: {n} messages in {dt:.1f} s ({n / dt:.0f}/s)", file=sys.stderr)


def session(cmd: str, n: int, rng: random.Random, tally: Tally, exit_s: float) -> None:
    for i in range(n):
        proc, endpoint = _start_server(cmd)
        fw = FakeWorker(endpoint)
        frames = None
        try:
            fw.handshake(60.0)
            setup = fw.setup = fw.recv(30.0)
            dt = setup["dt"] if setup["dt"] > 0 else 1e-4
            if i % 2 == 0:
                valid = encode("READY", fw.chan.send_seq, {"dt": dt, "dt_stable": dt}, re=setup.seq)
                what = "mutated READY"
            else:
                fw.chan.send("READY", {"dt": dt, "dt_stable": dt}, re=setup.seq)
                step = fw.recv(30.0)
                while step.type != "STEP":
                    step = fw.recv(30.0)
                valid = encode(
                    "FORCES",
                    fw.chan.send_seq,
                    {"step": step["step"], "t": step["t"]},
                    fw.forces_arrays(step),
                    re=step.seq,
                )
                what = "mutated FORCES"
            frames = mutate(valid, rng)
            tally.counts["messages"] += 1
            fw.chan.send_frames(frames)
            time.sleep(0.05)
        except (AssertionError, CosimError) as exc:
            tally.fail(
                "hangs" if proc.proc.poll() is None else "crashes",
                f"server session {i}: before the mutation: {exc}",
                frames,
                proc.stderr,
            )
            proc.kill()
            fw.close()
            continue
        fw.close()  # the fake worker leaves; the server must notice and end
        judge_exit(proc, tally, exit_s, f"server session {i} ({what})", frames)
        proc.kill()


def worker(cmd: str, n: int, rng: random.Random, tally: Tally, exit_s: float) -> None:
    for i in range(n):
        srv = FakeServer(heartbeat_ms=200, timeout_ms=5000)
        proc = PeerProcess(cmd, srv.endpoint, heartbeat_ms=200, timeout_ms=5000)
        stage = i % 3
        frames = None
        try:
            ident, hello = srv.first_message(60.0)
            welcome = {
                "session": "fuzz",
                "version": [1, 0],
                "capabilities": ["linearization"],
                "heartbeat_ms": 200,
                "timeout_ms": 5000,
                "max_message_bytes": 1 << 30,
            }
            valid = encode("WELCOME", 0, welcome, re=0)
            what = "mutated WELCOME"
            if stage:
                srv.sock.send_to(ident, valid)
                x = np.array([[1e-3, 0], [0, 1e-3], [-1e-3, 0], [0, -1e-3]])
                setup = {
                    "dim": 2,
                    "t0": 0.0,
                    "dt": 1e-3,
                    "substeps": 1,
                    "fluid": {"model": "mock-drag", "U": [0.2, 0.0], "c": 2.5, "dt": 1e-3},
                    "surfaces": [{"name": "disc", "body": "disc", "closed": True}],
                }
                arrays = {
                    "x": x,
                    "v": np.zeros_like(x),
                    "node_offsets": np.array([0, 4]),
                    "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]], np.int32),
                }
                valid = encode("SETUP", 1, setup, arrays)
                what = "mutated SETUP"
                if stage == 2:
                    srv.sock.send_to(ident, valid)
                    got = srv.sock.wait_first(60.0)
                    assert got is not None, "no READY"
                    assert decode(got[1], LIMIT).type in ("READY", "HEARTBEAT"), "no READY"
                    valid = encode(
                        "STEP",
                        2,
                        {"step": 1, "t": 1e-3, "dt": 1e-3, "linearization": True},
                        {"x": x, "v": x * 0},
                    )
                    what = "mutated STEP"
            frames = mutate(valid, rng)
            tally.counts["messages"] += 1
            srv.sock.send_to(ident, frames)
            deadline = time.monotonic() + 2.0  # let it answer or end; then we leave
            while time.monotonic() < deadline and proc.proc.poll() is None:
                srv.sock.wait_first(0.05)
        except (AssertionError, CosimError) as exc:
            tally.fail(
                "hangs" if proc.proc.poll() is None else "crashes",
                f"worker {i}: before the mutation: {exc}",
                frames,
                proc.stderr,
            )
            proc.kill()
            srv.close()
            continue
        srv.close()
        judge_exit(proc, tally, exit_s, f"worker {i} ({what})", frames)
        proc.kill()


def run(args) -> dict:
    rng = random.Random(args.seed)
    out = {"seed": args.seed, "server": args.server, "worker": args.worker}
    t0 = time.monotonic()
    for name, n, fn, cmd, bound in (
        ("listen", args.listen, listen, server_cmd(args.server), args.reply_s),
        ("session", args.sessions, session, server_cmd(args.server), args.exit_s),
        ("worker", args.workers, worker, DEFAULT_WORKERS[args.worker], args.exit_s),
    ):
        if n:
            tally = Tally()
            t = time.monotonic()
            fn(cmd, n, rng, tally, bound)
            out[name] = dict(
                tally.counts, seconds=round(time.monotonic() - t, 1), failures=tally.failures
            )
            print(f"{name}: {tally.counts}", file=sys.stderr)
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", type=int, default=2000, help="mutated first messages")
    p.add_argument("--sessions", type=int, default=4, help="server sessions, one mutation each")
    p.add_argument("--workers", type=int, default=20, help="worker sessions, one mutation each")
    p.add_argument("--server", default="mbs-server", choices=sorted(DEFAULT_SERVERS))
    p.add_argument("--worker", default="mock-worker", choices=sorted(DEFAULT_WORKERS))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--reply-s", type=float, default=5.0, help="bound on a server's answer")
    p.add_argument("--exit-s", type=float, default=15.0, help="bound on a peer's exit")
    p.add_argument("--json", default=None, help="write the result here")
    args = p.parse_args(argv)
    out = run(args)
    text = json.dumps(out, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    summary = {
        k: {c: v[c] for c in ("messages", "crashes", "hangs", "noisy", "seconds")}
        for k, v in out.items()
        if isinstance(v, dict)
    }
    print(json.dumps(summary))
    bad = sum(v["crashes"] + v["hangs"] for v in summary.values())
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
