"""The repository stands on its own and stays readable: no tracked file cites a document
outside it, and no Python module grows past a size a newcomer can read.

* Documents outside the repository: the project's working notes lived beside the checkout
  (``../shared/...``: the physics notes, the peers' measurements, the style and architecture
  notes). A clone has none of them, so every citation must point into the repository
  instead: docs/physics.md and docs/peers.md keep those notes' section titles.
* Module size: at most MAX_LINES lines per tracked ``.py`` file, except the generated files
  listed in GENERATED.

Both tests read the files ``git ls-files`` lists (binary files skipped) and fail with one
``file:line`` per offence.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SELF = Path(__file__).resolve().relative_to(ROOT).as_posix()

#: the largest Python module, in lines
MAX_LINES = 650
#: tracked .py files written by a program, exempt from MAX_LINES (paths from the root)
GENERATED: frozenset[str] = frozenset()

#: the names of the notes that lived outside the repository
NOTES = ("PHYSICS", "PEERS", "STYLE", "ARCHITECTURE")
#: what a citation of a document outside the repository looks like
OUTSIDE = [
    # the folder beside the checkout: ../shared, ../shared/PHYSICS.md, ../shared/peers
    re.compile(r"\.\./shared\b"),
    # shared/<note or folder> without the leading ../
    re.compile(r"(?<![\w./-])shared/(?:" + "|".join(NOTES) + r"|peers|seed|hooks)\b"),
    # the notes by name (upper case), unless they are the repository's docs/ copies
    re.compile(r"(?<![\w/])(?:" + "|".join(NOTES) + r")\.md\b"),
    re.compile(r"(?<!docs/)(?<=/)(?:" + "|".join(NOTES) + r")\.md\b"),
    # the folder joined as a path in code: ROOT.parent / "shared"
    re.compile(r"/\s*[\"']shared[\"']"),
]


def _tracked() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout
    return [ROOT / p for p in out.decode().split("\0") if p]


def _text(path: Path) -> str | None:
    """The file's text, or None for a binary (or missing) file."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def outside_references(text: str) -> list[tuple[int, str]]:
    """(line number, line) of each line of ``text`` that cites a document outside the
    repository."""
    return [
        (n, line.strip())
        for n, line in enumerate(text.splitlines(), 1)
        if any(p.search(line) for p in OUTSIDE)
    ]


def test_patterns():
    """The patterns catch the citations seen before and pass the repository's own docs."""
    bad = [
        "see ../shared/PHYSICS.md section 2",
        "(../shared PHYSICS.md section 2)",
        "the peers' deck (../shared/peers)",
        "as PHYSICS.md reads it",
        "(PEERS.md: 160)",
        "STYLE.md says",
        "see ARCHITECTURE.md",
        "shared/PEERS.md",
        "notes/PHYSICS.md",
        'PEERS = ROOT.parent / "shared" / "peers"',
    ]
    good = [
        "docs/physics.md, section 2",
        "docs/peers.md",
        "docs/PHYSICS.md",
        "physics.md",
        "a shared/ folder",
        "shared memory",
        "sph_client/physics.py",
    ]
    assert [s for s in bad if not outside_references(s)] == []
    assert [s for s in good if outside_references(s)] == []


def test_no_references_outside_the_repository():
    offences = []
    for path in _tracked():
        rel = path.relative_to(ROOT).as_posix()
        text = None if rel == SELF else _text(path)
        if text is None:
            continue
        offences += [f"{rel}:{n}: {line[:120]}" for n, line in outside_references(text)]
    assert not offences, (
        "documents outside the repository cited (point at docs/physics.md "
        "or docs/peers.md instead):\n" + "\n".join(offences)
    )


def test_python_modules_stay_small():
    too_long = []
    for path in _tracked():
        rel = path.relative_to(ROOT).as_posix()
        if path.suffix != ".py" or rel in GENERATED:
            continue
        text = _text(path)
        if text is None:
            continue
        n = len(text.splitlines())
        if n > MAX_LINES:
            too_long.append(f"{rel}:{n}: {n} lines (at most {MAX_LINES})")
    assert not too_long, "modules too long to read (split them):\n" + "\n".join(too_long)
