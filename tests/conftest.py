"""Fixtures shared by the tests: the repository's paths, shipped cases, and running a case.

The tiers (markers, registered in pyproject.toml): ``conformance`` (the protocol suite against
a program), ``e2e`` (starts processes: coupled runs, command lines, two hosts, compose) and
``slow`` (validation-size runs). ``make test`` runs them all; ``make test-fast`` leaves out
``slow``. The conformance suite's targets are set in the root ``conftest.py``.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


@pytest.fixture
def shipped_case() -> Callable[[str], dict]:
    """``shipped_case("demo_cell_channel")``: a case of cases/ as a dict, to edit freely."""

    def load(name: str) -> dict:
        return yaml.safe_load((CASES / f"{name.removesuffix('.yaml')}.yaml").read_text())

    return load


@pytest.fixture
def write_case(tmp_path) -> Callable[..., Path]:
    """``write_case(data, name="case.yaml")``: a case file in tmp_path from a dict (YAML), a
    str (written as is) or bytes (written raw); returns its path."""

    def write(data, name: str = "case.yaml") -> Path:
        p = tmp_path / name
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
        return p

    return write


def run_server(case: Path, out: Path, *extra: str, timeout: float = 300):
    """``mbs-server run CASE -o OUT -q EXTRA...`` with its local worker; the CompletedProcess."""
    return subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(case), "-o", str(out), "-q", *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture
def run_case() -> Callable[..., subprocess.CompletedProcess]:
    """``run_case(case_path, out_h5, *extra, timeout=300)``: :func:`run_server`."""
    return run_server
