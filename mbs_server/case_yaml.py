"""Reading a case file's YAML, with its guards: YAML 1.2 floats, a literal beyond the largest
double kept as an error, and bounds on the file's size, its aliases and the nodes they expand
to (a billion-laughs document is refused before it is built)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

from .schema import CaseError

#: the case file (bytes), and the YAML document: aliases, and the nodes it expands to
MAX_FILE_BYTES = 64 << 20
MAX_ALIASES = 10_000
MAX_YAML_NODES = 10_000_000
#: aliases may expand a document beyond this many nodes only up to this factor of the nodes
#: written (a billion-laughs document is thousands of times larger expanded than written)
ALIAS_FLOOR_NODES, MAX_ALIAS_EXPANSION = 100_000, 10


def g3(x: float) -> str:
    """``x`` in 3 digits, exponents without '+' or leading zeros (5e17, 1e-6)."""
    return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", f"{x:.3g}")


#: YAML 1.2 floats that YAML 1.1 (PyYAML) reads as text: an exponent without a dot in the
#: mantissa (5e-2, 1e3) or without a sign (1.0e5, .5e3)
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class NonFinite(float):
    """A number literal beyond the largest double (``1e400``): infinite, shown as written."""

    text = ""

    def __repr__(self) -> str:
        return self.text


class CaseLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats (:data:`_FLOAT_12`), a literal that overflows
    kept as a :class:`NonFinite` (an error in any number key), and a count of aliases
    (:data:`MAX_ALIASES`)."""

    aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise CaseError(
                    f"line {mark.line + 1}: more than {MAX_ALIASES} YAML aliases "
                    "(the limit; write the values out)"
                )
        return super().compose_node(parent, index)

    def construct_yaml_float(self, node):
        value = super().construct_yaml_float(node)
        text = str(node.value).strip()
        if math.isinf(value) and "inf" not in text.lower():
            value = NonFinite(value)
            value.text = text
        return value


CaseLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))
CaseLoader.add_constructor("tag:yaml.org,2002:float", CaseLoader.construct_yaml_float)


def read_text(path: Path) -> str:
    """The text of a case file: at most :data:`MAX_FILE_BYTES`, UTF-8; CaseError naming the
    file otherwise."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise CaseError(f"{path}: cannot read ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise CaseError(
            f"{path}: larger than the limit of {MAX_FILE_BYTES >> 20} MiB for a case file"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError(
            f"{path}: not a text file: byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start} is not UTF-8"
        ) from None


def parse_yaml(text: str, name: str = "<case>"):
    """The YAML document ``text`` (the file ``name``) read with :class:`CaseLoader`: YAML 1.2
    floats; CaseError, naming ``name``, for invalid YAML, a document nested too deeply,
    recursive aliases, or aliases that expand it past the limits (:data:`MAX_YAML_NODES`,
    :data:`MAX_ALIAS_EXPANSION`)."""
    try:
        loader = CaseLoader(text)
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        raise CaseError(
            f"{name}: line {line}: not valid YAML (character #x{exc.character:04x} is not allowed)"
        ) from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f": line {mark.line + 1}" if mark else ""
        raise CaseError(
            f"{name}{where}: not valid YAML ({getattr(exc, 'problem', None) or exc})"
        ) from None
    except CaseError as exc:
        raise CaseError(f"{name}: {exc}") from None
    except RecursionError:
        raise CaseError(f"{name}: not valid YAML (nested too deeply)") from None
    finally:
        loader.dispose()


def _check_expansion(root) -> None:
    """Refuse a document whose aliases make it recursive or expand it past the limits."""
    memo: dict[int, int] = {}
    open_: set[int] = set()

    def size(n) -> int:
        k = id(n)
        if k in memo:
            return memo[k]
        if k in open_:
            mark = n.start_mark
            raise CaseError(
                f"line {mark.line + 1}: a YAML alias refers to a node that "
                "contains it (a recursive document)"
            )
        open_.add(k)
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(size(c) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(size(a) + size(b) for a, b in n.value)
        else:
            total = 1
        open_.discard(k)
        memo[k] = total
        return total

    expanded = size(root)
    written = len(memo)
    if expanded > MAX_YAML_NODES:
        raise CaseError(
            f"the YAML document expands to {g3(expanded)} nodes (the limit "
            f"is {MAX_YAML_NODES}; {written} written, the rest by aliases)"
        )
    if expanded > max(ALIAS_FLOOR_NODES, MAX_ALIAS_EXPANSION * written):
        raise CaseError(
            f"YAML aliases expand the document to {expanded} nodes from "
            f"{written} written (the limit: {MAX_ALIAS_EXPANSION} times the nodes "
            f"written, beyond {ALIAS_FLOOR_NODES}); write the values out"
        )
