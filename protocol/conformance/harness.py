"""Building blocks of the conformance suite: the peer under test as a process, a fake server
and a fake worker that can speak correct or deliberately broken protocol.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping

import msgpack
import numpy as np

from ..codec import Msg, decode, encode, peek_header
from ..mock_worker import MOCK_MODEL, drag_forces, parse_mock_fluid
from ..schema import DEFAULT_HEARTBEAT_MS, DEFAULT_TIMEOUT_MS, PROTOCOL_NAME, VERSION
from ..server_session import ServerSession
from ..transport import ServerSocket, WorkerSocket

PY = shlex.quote(sys.executable)
#: ``{connect_timeout_s}``: how long a worker under test waits for WELCOME, unless a test says
CONNECT_TIMEOUT_S = 60


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PeerProcess:
    """The implementation under test, started from a command template.

    ``{endpoint}`` in the template is replaced by the endpoint to bind or connect to and
    ``{python}`` by the running interpreter, ``{tmpdir}`` by a fresh folder for its outputs
    (removed with the process), ``{name}`` by the keyword ``name`` (``{heartbeat_ms}`` and
    ``{timeout_ms}`` by the protocol's defaults unless given).
    """

    def __init__(
        self,
        template: str,
        endpoint: str,
        extra_env: Mapping | None = None,
        tmpdir: str | None = None,
        **placeholders,
    ):
        placeholders.setdefault("heartbeat_ms", DEFAULT_HEARTBEAT_MS)
        placeholders.setdefault("timeout_ms", DEFAULT_TIMEOUT_MS)
        placeholders.setdefault("connect_timeout_s", CONNECT_TIMEOUT_S)
        # ``tmpdir``: an earlier process's folder (a restarted worker reads its checkpoints)
        self.tmpdir = tmpdir or tempfile.mkdtemp(prefix="fsic-peer-")
        cmd = (
            template.replace("{endpoint}", endpoint)
            .replace("{python}", PY)
            .replace("{tmpdir}", shlex.quote(self.tmpdir))
        )
        for k, v in placeholders.items():
            cmd = cmd.replace("{" + k + "}", str(v))
        env = dict(os.environ, PYTHONUNBUFFERED="1", **(extra_env or {}))
        self.argv = shlex.split(cmd)
        self.proc = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True
        )
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        self._readers = [
            threading.Thread(
                target=self._pump, args=(self.proc.stdout, self.stdout_lines), daemon=True
            ),
            threading.Thread(
                target=self._pump, args=(self.proc.stderr, self.stderr_lines), daemon=True
            ),
        ]
        for t in self._readers:
            t.start()

    @staticmethod
    def _pump(stream, sink: list[str]) -> None:
        for line in stream:
            sink.append(line.rstrip("\n"))

    def wait(self, timeout: float) -> int:
        """Exit status; fails the test (AssertionError) if the process hangs."""
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"peer did not exit within {timeout:g} s: {self.argv}") from None
        for t in self._readers:
            t.join(timeout=2)
        return rc

    @property
    def stderr(self) -> str:
        return "\n".join(self.stderr_lines)

    def wait_for_stdout(self, needle: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(needle in ln for ln in self.stdout_lines):
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.01)
        return False

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Stop the process if it still runs; remove its folder."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.tmpdir, ignore_errors=True)

    def assert_clean_failure(self, rc: int, *needles: str) -> None:
        """Non-zero status, a short reason on stderr naming one of ``needles``, no traceback."""
        err = self.stderr
        assert rc != 0, f"peer exited 0 after a fatal protocol error; stderr:\n{err}"
        assert "Traceback" not in err, f"peer printed a traceback:\n{err}"
        assert err.strip(), "peer exited non-zero without a reason on stderr"
        if needles:
            assert any(n in err for n in needles), f"stderr does not name any of {needles}:\n{err}"


# --------------------------------------------------------------------------------------------
# crafting messages, including broken ones
# --------------------------------------------------------------------------------------------


def header(
    mtype: str,
    seq: int,
    fields: Mapping | None = None,
    *,
    version=VERSION,
    re: int | None = None,
    arrays: list | None = None,
    **extra,
) -> dict:
    h = {
        "proto": PROTOCOL_NAME,
        "version": list(version),
        "type": mtype,
        "seq": seq,
        "fields": dict(fields or {}),
        "arrays": list(arrays or []),
    }
    if re is not None:
        h["re"] = re
    h.update(extra)
    return h


def raw(h: Mapping, *payloads: bytes) -> list[bytes]:
    """Frames from a header map and raw payloads, with no validation at all."""
    return [msgpack.packb(dict(h), use_bin_type=True), *payloads]


class Pairs(list):
    """A map as a list of (key, value) pairs, for :func:`pack`: packed in this order, with
    keys twice or keys that are not ``str`` (``bytes`` keys become MessagePack ``bin``)."""


def pack(obj) -> bytes:
    """MessagePack of ``obj``, where a :class:`Pairs` anywhere inside is packed as a map of
    exactly its pairs (what a dict cannot hold: a key twice)."""
    packer = msgpack.Packer(use_bin_type=True)
    if isinstance(obj, dict):
        obj = Pairs(obj.items())
    if isinstance(obj, Pairs):
        return packer.pack_map_header(len(obj)) + b"".join(pack(k) + pack(v) for k, v in obj)
    if isinstance(obj, list | tuple):
        return packer.pack_array_header(len(obj)) + b"".join(pack(v) for v in obj)
    return packer.pack(obj)


def desc(name: str, a: np.ndarray) -> dict:
    return {"name": name, "dtype": a.dtype.str, "shape": list(a.shape)}


def step_frames(
    seq: int, step: int, t: float, dt: float, x: np.ndarray, v: np.ndarray, **fields
) -> list:
    return encode(
        "STEP",
        seq,
        dict({"step": step, "t": t, "dt": dt}, **fields),
        {"x": x, "v": v},
        validate=False,
    )


class _RawPeer:
    """What both fakes share: raw sends that keep the sequence count, unchecked receives,
    and falling silent."""

    chan = None
    peer = "peer"

    def send_raw(self, frames: list) -> None:
        """Send frames as they are; count their seq when it is the next one."""
        self.chan.send_frames(frames)
        h = peek_header(frames)
        if h is not None and h.get("seq") == self.chan.send_seq:
            self.chan.send_seq += 1

    def recv_raw(self, timeout_s: float, skip=("HEARTBEAT",)) -> Msg:
        """Next message whose type is not in ``skip``, decoded without sequence or state
        checks."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            assert left > 0, f"no message from the {self.peer} within {timeout_s:g} s"
            frames = self.chan.recv_frames(left)
            assert frames is not None, f"no message from the {self.peer} within {timeout_s:g} s"
            msg = decode(frames, 1 << 31)
            self.chan.recv_seq = msg.seq + 1
            if msg.type not in skip:
                return msg

    def recv_error(self, timeout_s: float, skip=("HEARTBEAT",)) -> Msg:
        """The next message (heartbeats skipped), which must be ERROR."""
        msg = self.recv_raw(timeout_s, skip)
        assert msg.type == "ERROR", f"expected ERROR, got {msg.type} {msg.fields}"
        return msg

    def go_silent(self) -> None:
        """Stop all traffic from our side (no heartbeats), keeping the connection open."""
        self.chan.heartbeats_enabled = False
        self.chan._hb_stop.set()


# --------------------------------------------------------------------------------------------
# fake server (for testing workers)
# --------------------------------------------------------------------------------------------


class FakeServer(_RawPeer):
    """A real :class:`ServerSession` plus raw access to its channel, for testing workers."""

    peer = "worker"

    def __init__(
        self, heartbeat_ms: int = 200, timeout_ms: int = 5000, max_message_bytes: int = 1 << 30
    ):
        self.sock = ServerSocket(
            "tcp://127.0.0.1:*",
            heartbeat_ms=heartbeat_ms,
            timeout_ms=timeout_ms,
            max_message_bytes=max_message_bytes,
        )
        self.endpoint = self.sock.endpoint
        self.session = ServerSession(
            self.sock,
            name="fsi-cosim conformance",
            heartbeat_ms=heartbeat_ms,
            timeout_ms=timeout_ms,
            max_message_bytes=max_message_bytes,
        )

    @property
    def chan(self):
        return self.session.chan

    def first_message(self, timeout_s: float) -> tuple[bytes, list]:
        got = self.sock.wait_first(timeout_s)
        assert got is not None, f"worker sent nothing within {timeout_s:g} s"
        return got

    def next_seq(self) -> int:
        return self.chan.send_seq

    def close(self) -> None:
        if self.chan is not None:
            self.chan.close()
        self.sock.close()


def reference_forces(fluid: Mapping, x, v, segments) -> tuple[np.ndarray, np.ndarray]:
    """What a stand-in worker answers: the mock drag law when SETUP asks for the mock fluid
    (a server may check it), zero force otherwise. Returns (f, per-node d f / d v)."""
    if fluid.get("model") == MOCK_MODEL:
        p = parse_mock_fluid(dict(fluid))
        return drag_forces(x, v, segments, p["U"], p["c"])
    return np.zeros_like(x), np.zeros(len(x))


# --------------------------------------------------------------------------------------------
# fake worker (for testing servers)
# --------------------------------------------------------------------------------------------


class FakeWorker(_RawPeer):
    """A DEALER speaking to the server under test; raw or via the normal helpers."""

    peer = "server"

    def __init__(
        self,
        endpoint: str,
        heartbeat_ms: int = 200,
        timeout_ms: int = 5000,
        max_message_bytes: int = 1 << 30,
    ):
        self.sock = WorkerSocket(
            endpoint,
            heartbeat_ms=heartbeat_ms,
            timeout_ms=timeout_ms,
            max_message_bytes=max_message_bytes,
        )
        self.chan = self.sock.channel()
        self.proposal = {
            "heartbeat_ms": heartbeat_ms,
            "timeout_ms": timeout_ms,
            "max_message_bytes": max_message_bytes,
        }
        self.welcome: Msg | None = None
        self.setup: Msg | None = None

    def hello_fields(self, **over) -> dict:
        f = dict(
            self.proposal,
            name="fsi-cosim conformance worker",
            capabilities=["linearization"],
            impl_version="1.0",
        )
        f.update(over)
        return f

    def handshake(self, timeout_s: float, **hello_over) -> Msg:
        self.chan.send("HELLO", self.hello_fields(**hello_over))
        msg = self.recv(timeout_s)
        assert msg.type == "WELCOME", f"expected WELCOME, got {msg.type}: {msg.fields}"
        self.welcome = msg
        self.chan.negotiated(
            msg["version"], msg["heartbeat_ms"], msg["timeout_ms"], msg["max_message_bytes"]
        )
        return msg

    def recv(self, timeout_s: float) -> Msg:
        msg = self.chan.recv(timeout_s)
        assert msg is not None, f"no message from the server within {timeout_s:g} s"
        return msg

    def ready(self, timeout_s: float) -> Msg:
        """Wait for SETUP and answer READY; returns SETUP."""
        msg = self.recv(timeout_s)
        assert msg.type == "SETUP", f"expected SETUP, got {msg.type}"
        self.setup = msg
        dt = msg["dt"] if msg["dt"] > 0 else 1e-4
        self.chan.send("READY", {"dt": dt, "dt_stable": dt}, re=msg.seq)
        return msg

    def reference_forces(self, step_msg: Msg) -> tuple[np.ndarray, np.ndarray]:
        return reference_forces(
            self.setup["fluid"], step_msg["x"], step_msg["v"], self.setup["segments"]
        )

    def forces_arrays(self, step_msg: Msg, f: np.ndarray | None = None) -> dict:
        """FORCES arrays answering STEP: :func:`reference_forces` (or ``f``), with the
        linearisation when the STEP asks for it."""
        ref, diag = self.reference_forces(step_msg)
        arrays = {"f": ref if f is None else f}
        if step_msg.get("linearization"):
            idx = np.arange(len(ref), dtype=np.int32)
            arrays.update(dfdv_rows=idx, dfdv_cols=idx, dfdv=diag[:, None, None] * np.eye(2)[None])
        return arrays

    def forces(self, step_msg: Msg, f: np.ndarray | None = None) -> None:
        """Answer STEP with :meth:`forces_arrays`."""
        fields = {"step": step_msg["step"], "t": step_msg["t"]}
        self.chan.send("FORCES", fields, self.forces_arrays(step_msg, f), re=step_msg.seq)

    def recv_error(self, timeout_s: float, skip=("HEARTBEAT", "BYE")) -> Msg:
        return super().recv_error(timeout_s, skip)

    def close(self) -> None:
        self.chan.close()
        self.sock.close()
