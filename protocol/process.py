"""A protocol peer as a command-line process: exit statuses, signals, the local worker.

:func:`run_worker` is the whole life of a worker program (connect, one session, exit
status); :func:`die` prints the one-line reason of a failure; :func:`interrupts_raise` turns
SIGTERM and SIGINT into :class:`~protocol.errors.Interrupted`; :func:`accept_with_child`,
:func:`with_child_status` and :func:`reap_worker` serve a server that starts its worker
itself (how that worker ended is part of the server's error line).
"""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

from .channel import defer_or_raise
from .errors import CosimError, Interrupted, PeerGone, PeerTimeout
from .schema import DEFAULT_HEARTBEAT_MS, DEFAULT_MAX_MESSAGE_BYTES, DEFAULT_TIMEOUT_MS
from .server_session import ServerSession
from .transport import WorkerSocket
from .worker_session import WorkerHandler, WorkerSession

log = logging.getLogger("fsic.session")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130


@contextmanager
def interrupts_raise():
    """Turn SIGTERM (and SIGINT) into :class:`Interrupted` for the duration of the block."""

    def handler(signum, frame):
        defer_or_raise(Interrupted(f"received {signal.Signals(signum).name}"))

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def die(prog: str, exc: BaseException) -> int:
    """Print the one-line reason and return the process exit status for ``exc``."""
    if isinstance(exc, Interrupted | KeyboardInterrupt):
        sys.stderr.write(f"{prog}: interrupted\n")
        return EXIT_INTERRUPTED
    sys.stderr.write(f"{prog}: error: {exc}\n")
    return EXIT_FAILURE


def run_worker(
    handler: WorkerHandler,
    connect: str,
    *,
    prog: str = "worker",
    connect_timeout_s: float | None = 60.0,
    heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
    timeout_ms: int = DEFAULT_TIMEOUT_MS,
    max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
    overlap: bool = True,
    io_cpus=None,
    curve=None,
) -> int:
    """Connect, run one session with ``handler``, return the process exit status.
    ``io_cpus``: the CPUs of the socket's I/O thread; ``curve``: the worker's CURVE keys
    (:class:`WorkerSocket`)."""
    try:
        sock = WorkerSocket(
            connect,
            heartbeat_ms=heartbeat_ms,
            timeout_ms=timeout_ms,
            max_message_bytes=max_message_bytes,
            io_cpus=io_cpus,
            curve=curve,
        )
    except (OSError, ValueError) as exc:
        return die(prog, exc)
    session = WorkerSession(
        sock,
        handler,
        heartbeat_ms=heartbeat_ms,
        timeout_ms=timeout_ms,
        max_message_bytes=max_message_bytes,
        overlap=overlap,
    )
    try:
        with interrupts_raise():
            session.run(connect_timeout_s)
    except (CosimError, KeyboardInterrupt) as exc:
        return die(prog, exc)
    finally:
        sock.close()
    log.info("session ended after %d steps", session.steps_done)
    return EXIT_OK


#: where a local worker's output goes: it inherits the server's stderr
CHILD_OUTPUT = "its output, if any, is above on this stderr"


def exit_status(rc: int) -> str:
    """A child's return code in words: 'exited with status 1', 'was killed by SIGKILL'."""
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        return f"was killed by {name}"
    return f"exited with status {rc}"


def is_stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped (SIGSTOP, SIGTSTP, a debugger): state T or t in
    /proc/<pid>/stat (Linux; False where /proc is not there)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return False
    # the state follows the command name in parentheses, which may itself hold ') '
    return stat[stat.rfind(b")") + 2 : stat.rfind(b")") + 3] in (b"T", b"t")


def child_failure(child: subprocess.Popen | None, wait_s: float = 2.0) -> str | None:
    """How the local worker ended, waiting up to ``wait_s`` for it ('the local worker (pid
    N) was killed by SIGKILL; its output ...'), or that it is stopped (at once: a stopped
    process does not exit); None while it runs or after a clean exit."""
    if child is None:
        return None
    if child.poll() is None and is_stopped(child.pid):
        return f"the local worker (pid {child.pid}) is stopped (SIGSTOP or a debugger)"
    try:
        rc = child.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        return None
    if rc == 0:
        return None
    return f"the local worker (pid {child.pid}) {exit_status(rc)}; {CHILD_OUTPUT}"


def with_child_status(exc: CosimError, child: subprocess.Popen | None) -> CosimError:
    """``exc`` (a lost or silent worker) with how the local worker ended appended, so that
    one line says why the session ended."""
    if not isinstance(exc, PeerGone | PeerTimeout):
        return exc
    why = child_failure(child)
    if why is None:
        return exc
    return type(exc)(f"{exc.message}: {why}", exc.code, field=exc.field, seq=exc.seq)


def accept_with_child(
    session: ServerSession, child: subprocess.Popen | None, timeout_s: float | None
):
    """accept(), but give up early if the locally started worker process exits."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        if child is not None and child.poll() is not None:
            raise PeerGone(
                f"the local worker (pid {child.pid}) "
                f"{exit_status(child.returncode)} before saying HELLO; "
                f"{CHILD_OUTPUT}"
            )
        left = 0.5 if deadline is None else min(0.5, deadline - time.monotonic())
        if left <= 0:
            raise PeerTimeout(f"no worker said HELLO within {timeout_s:g} s")
        try:
            return session.accept(timeout_s=left)
        except PeerTimeout:
            continue


def reap_worker(child, status: int, prog: str, timeout_s: float = 15.0) -> int:
    """Wait for a worker this process started (a stopped one is killed at once: it would not
    exit by itself); its failure turns a clean exit into one."""
    if child is None:
        return status
    if child.poll() is None and is_stopped(child.pid):
        child.kill()
    try:
        rc = child.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        child.kill()
        rc = child.wait()
    if rc != 0 and status == EXIT_OK:
        sys.stderr.write(f"{prog}: error: the local worker {exit_status(rc)}\n")
        return EXIT_FAILURE
    return status
