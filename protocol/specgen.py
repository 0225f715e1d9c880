"""The generated parts of the protocol's documents: SPEC.md's tables and schema.json.

``python -m protocol.specgen --markdown`` prints the message, error-code and state tables of
SPEC.md (the block between its marker lines), ``--json`` the machine-readable schema
(``protocol/schema.json``), and ``--write`` rewrites both in place. Both come from
:mod:`protocol.schema` and :mod:`protocol.states`; a test checks that the committed copies
are up to date.
"""

from __future__ import annotations

import sys

from .schema import ERROR_DOCS, MESSAGES, NON_FATAL_CODES, ErrorCode, to_json
from .states import SERVER_RECV, SERVER_SEND, WORKER_RECV, WORKER_SEND


def _shape_str(shape: tuple) -> str:
    return "[" + ", ".join(str(s) for s in shape) + "]"


def to_markdown() -> str:
    """The generated part of SPEC.md: one table per message, the error codes, the states."""
    out: list[str] = []
    for m in MESSAGES.values():
        out.append(f"#### {m.type} (sent by {m.sender})\n")
        out.append(m.doc + ("" if not m.reply_to else f" Answers {', '.join(m.reply_to)}.") + "\n")
        if m.fields:
            out.append("| field | type | unit | required | description |")
            out.append("|---|---|---|---|---|")
            for f in m.fields:
                extra = []
                if f.minimum is not None:
                    extra.append(f"{'>' if f.exclusive else '>='} {f.minimum}")
                if f.maximum is not None:
                    extra.append(f"<= {f.maximum}")
                if f.items is not None:
                    extra.append(f"items: {f.items}")
                if f.choices is not None:
                    extra.append("one of " + ", ".join(map(str, f.choices)))
                desc = f.doc + (f" ({'; '.join(extra)})" if extra else "")
                out.append(
                    f"| `{f.name}` | {f.type} | {f.unit} | {'yes' if f.required else 'no'} "
                    f"| {desc} |"
                )
            out.append("")
        else:
            out.append("No fields.\n")
        if m.arrays:
            out.append("| array | dtype | shape | unit | required | description |")
            out.append("|---|---|---|---|---|---|")
            for a in m.arrays:
                out.append(
                    f"| `{a.name}` | {' or '.join(f'`{d}`' for d in a.dtypes)} "
                    f"| {_shape_str(a.shape)} | {a.unit} | {'yes' if a.required else 'no'} "
                    f"| {a.doc} |"
                )
            out.append("")
    out.append("#### Error codes\n")
    out.append("| code | name | fatal | meaning |")
    out.append("|---|---|---|---|")
    for c in ErrorCode:
        out.append(
            f"| {int(c)} | `{c.name}` | {'no' if c in NON_FATAL_CODES else 'yes'} "
            f"| {ERROR_DOCS[c]} |"
        )
    out.append("")
    for role, recv, send in (
        ("server", SERVER_RECV, SERVER_SEND),
        ("worker", WORKER_RECV, WORKER_SEND),
    ):
        out.append(f"#### State table: {role}\n")
        out.append("| state | may receive -> next state | may send -> next state |")
        out.append("|---|---|---|")
        for st in recv:
            r = ", ".join(f"{k} -> {v}" for k, v in recv[st].items()) or "-"
            s = ", ".join(f"{k} -> {v}" for k, v in send[st].items()) or "-"
            out.append(f"| {st} | {r} | {s} |")
        out.append("")
    return "\n".join(out)


SPEC_BEGIN = "<!-- BEGIN GENERATED: python -m protocol.specgen --markdown -->"
SPEC_END = "<!-- END GENERATED -->"


def write_generated(folder: str | None = None) -> None:
    """Rewrite ``schema.json`` and the generated block of ``SPEC.md`` in ``folder``."""
    from pathlib import Path

    d = Path(folder) if folder else Path(__file__).parent
    (d / "schema.json").write_text(to_json())
    spec = d / "SPEC.md"
    s = spec.read_text()
    a = s.index("\n" + SPEC_BEGIN + "\n") + len(SPEC_BEGIN) + 2
    b = s.index("\n" + SPEC_END + "\n") + 1
    spec.write_text(s[:a] + to_markdown().strip("\n") + "\n" + s[b:])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--json"]:
        sys.stdout.write(to_json())
    elif argv == ["--markdown"]:
        sys.stdout.write(to_markdown())
    elif argv == ["--write"]:
        write_generated()
    else:
        sys.stderr.write("usage: python -m protocol.specgen --json | --markdown | --write\n")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
