"""Helpers the tests import (fixtures are in conftest.py): a child process's exit, event-based."""

from __future__ import annotations

import selectors
import subprocess
import sys

import pytest

#: how long a child may take to exit once it has printed its last line (the exit hang that
#: numba's TBB layer showed lasted 16-55 s; a clean exit takes well under a second)
EXIT_DEADLINE_S = 10.0


def last_words_then_exit(code: str, work_timeout: float = 300.0) -> str:
    """Run ``python -c code``, wait for the one line it prints when its work is done, then
    for its exit: fails when the work does not finish in ``work_timeout`` s, when the process
    exits non-zero, or when it is still alive :data:`EXIT_DEADLINE_S` after that line (an
    exit hang). Event-based: how fast the machine does the work does not matter."""
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(work_timeout):
            pytest.fail(f"the child printed nothing in {work_timeout:.0f} s")
        line = proc.stdout.readline()
        try:
            rc = proc.wait(timeout=EXIT_DEADLINE_S)
        except subprocess.TimeoutExpired:
            pytest.fail(
                f"the child was still alive {EXIT_DEADLINE_S:.0f} s after its work was "
                f"done (exit hang)"
            )
        assert rc == 0, proc.stderr.read()
        return line
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()
