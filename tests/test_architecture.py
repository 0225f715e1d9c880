"""The import graph between the project's packages (docs/architecture.md, "Layers").

Every ``import`` statement of every module is read with :mod:`ast`, those inside functions
included, so that a lazy import counts like any other. Two rules are checked: no package imports
another package's private module (a dotted name with a segment starting with ``_``), and every
edge between packages is one the layering allows, which makes the graph free of cycles.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: package -> the project packages it may import (docs/architecture.md, "Layers")
ALLOWED = {
    "protocol": set(),
    "fsi_common": {"protocol"},
    "sph_client": {"protocol", "fsi_common"},
    "lbm_worker": {"protocol", "fsi_common"},
    "mbs_server": {"protocol", "fsi_common"},
}


def _imports(path: Path, package: str):
    """(line, dotted module name) of every import in one module, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    parts = path.relative_to(ROOT).with_suffix("").parts
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level]
                mod = ".".join(base + ((node.module,) if node.module else ()))
            else:
                mod = node.module or ""
            yield node.lineno, mod
            for a in node.names:  # ``from pkg import _private`` names a private module too
                if a.name.startswith("_") and not a.name.startswith("__"):
                    yield node.lineno, f"{mod}.{a.name}"


def _edges():
    for package in ALLOWED:
        for path in sorted((ROOT / package).rglob("*.py")):
            for line, mod in _imports(path, package):
                top = mod.split(".")[0]
                if top in ALLOWED and top != package:
                    yield path.relative_to(ROOT), line, package, top, mod


def test_the_packages_are_the_ones_documented():
    found = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert found == set(ALLOWED), "a package was added or removed: update ALLOWED and the doc"
    doc = (ROOT / "docs" / "architecture.md").read_text()
    for package in ALLOWED:
        assert f"`{package}`" in doc, f"docs/architecture.md does not describe {package}"


def test_no_package_imports_another_packages_private_module():
    bad = [
        f"{f}:{line}: {mod}"
        for f, line, _, _, mod in _edges()
        if any(s.startswith("_") and not s.startswith("__") for s in mod.split("."))
    ]
    assert not bad, "private modules imported across packages:\n" + "\n".join(bad)


@pytest.mark.slow
def test_every_edge_between_packages_is_allowed():
    bad = [
        f"{f}:{line}: {src} imports {mod}"
        for f, line, src, dst, mod in _edges()
        if dst not in ALLOWED[src]
    ]
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(n, path):
        state[n] = 1
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return path + [n, m]
            if m not in state and (c := visit(m, path + [n])):
                return c
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n, [])):
            return c
    return None


def test_the_allowed_layering_has_no_cycle():
    assert _cycle(ALLOWED) is None


@pytest.mark.parametrize(
    "graph, has_cycle", [({"a": {"b"}, "b": {"a"}}, True), ({"a": {"b"}, "b": set()}, False)]
)
def test_the_cycle_finder_finds_cycles(graph, has_cycle):
    assert (_cycle(graph) is not None) is has_cycle
