"""protocol/SPEC.md and protocol/schema.json must agree with protocol/schema.py.

The message, error and state tables of SPEC.md are generated (``python -m protocol.specgen
--markdown``), as is schema.json (``--json``); the prose must mention every message type and
error code; and the example headers in SPEC.md must be accepted by the codec, so that the
document cannot drift from the implementation.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from protocol import codec, schema, specgen

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "protocol" / "SPEC.md"
SCHEMA_JSON = ROOT / "protocol" / "schema.json"

REGENERATE = (
    "regenerate with the commands of SPEC.md section 18 "
    "('Maintaining this document'): python -m protocol.specgen --markdown (between the "
    "marker lines of SPEC.md) and python -m protocol.specgen --json > protocol/schema.json"
)

FENCE = re.compile(r"^```json[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
DIRECTION = re.compile(r"\b(worker|server) -> (worker|server)\b")


def spec_text() -> str:
    return SPEC.read_text(encoding="utf-8")


def split_generated(text: str) -> tuple[str, str, str]:
    """(prose before, generated block, prose after); the markers each on a line of their own."""
    lines = text.split("\n")
    begins = [i for i, ln in enumerate(lines) if ln == specgen.SPEC_BEGIN]
    ends = [i for i, ln in enumerate(lines) if ln == specgen.SPEC_END]
    assert len(begins) == 1 and len(ends) == 1, (
        f"SPEC.md must hold each marker line exactly once, alone on its line "
        f"({specgen.SPEC_BEGIN!r}: {len(begins)}, {specgen.SPEC_END!r}: {len(ends)})"
    )
    b, e = begins[0], ends[0]
    assert b < e, "the BEGIN marker must come before the END marker"
    return "\n".join(lines[:b]), "\n".join(lines[b + 1 : e]), "\n".join(lines[e + 1 :])


def prose() -> str:
    before, _, after = split_generated(spec_text())
    return before + "\n" + after


def json_blocks(text: str) -> list[tuple[int, dict]]:
    """Every fenced ```json block as (offset in text, parsed object)."""
    out = []
    for m in FENCE.finditer(text):
        try:
            obj = json.loads(m.group(1))
        except json.JSONDecodeError as exc:
            line = text.count("\n", 0, m.start()) + 1
            raise AssertionError(f"SPEC.md line {line}: ```json block is not JSON: {exc}") from None
        out.append((m.start(), obj))
    return out


def fsic_headers(text: str, span: tuple[int, int] | None = None) -> list[tuple[int, dict]]:
    """The ```json blocks that are FSIC headers, optionally only those within ``span``."""
    lo, hi = span or (0, len(text))
    return [
        (pos, h)
        for pos, h in json_blocks(text)
        if lo <= pos < hi and isinstance(h, dict) and h.get("proto") == schema.PROTOCOL_NAME
    ]


def frames_for(header: dict) -> list[bytes]:
    """The header frame and zero-filled array frames of the sizes the descriptors state."""
    frames = [codec.encode_header(header)]
    for d in header.get("arrays", []):
        nbytes = math.prod(d["shape"]) * np.dtype(d["dtype"]).itemsize
        frames.append(bytes(nbytes))
    return frames


def section(text: str, number: int) -> tuple[int, int]:
    """The span of section ``number`` (from its '## n.' heading to the next one)."""
    m = re.search(rf"^## {number}\. .*?(?=^## \d+\. |\Z)", text, re.M | re.S)
    assert m, f"SPEC.md has no section '## {number}.'"
    return m.span()


# --------------------------------------------------------------------------------------------
# (a) and (b): the generated parts are up to date
# --------------------------------------------------------------------------------------------


def test_generated_block_matches_schema():
    _, block, _ = split_generated(spec_text())
    expected = specgen.to_markdown().strip("\n")
    assert block.strip("\n") == expected, (
        "the generated block of protocol/SPEC.md differs from protocol.specgen.to_markdown(); "
        + REGENERATE
    )


def test_schema_json_matches_schema():
    assert SCHEMA_JSON.read_text(encoding="utf-8") == schema.to_json(), (
        "protocol/schema.json differs from protocol.schema.to_json(); " + REGENERATE
    )


def test_spec_documents_regeneration():
    text = spec_text()
    assert "python -m protocol.specgen --markdown" in prose()
    assert "python -m protocol.specgen --json" in text


# --------------------------------------------------------------------------------------------
# (c): the prose covers every message type and error code
# --------------------------------------------------------------------------------------------


def _mentioned(name: str, text: str) -> bool:
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", text) is not None


@pytest.mark.parametrize("mtype", list(schema.MESSAGES))
def test_prose_mentions_message_type(mtype):
    assert _mentioned(mtype, prose()), (
        f"message type {mtype} is not mentioned in the prose of SPEC.md (outside the "
        "generated block)"
    )


@pytest.mark.parametrize("name", [c.name for c in schema.ErrorCode])
def test_prose_mentions_error_code(name):
    assert _mentioned(name, prose()), (
        f"error code {name} is not mentioned in the prose of SPEC.md (outside the generated block)"
    )


# --------------------------------------------------------------------------------------------
# (d): the example headers are valid messages
# --------------------------------------------------------------------------------------------


def test_spec_has_example_headers():
    text = spec_text()
    headers = fsic_headers(text, section(text, 15))
    types = {h["type"] for _, h in headers}
    assert {"HELLO", "WELCOME", "SETUP", "READY", "STEP", "FORCES", "BYE"} <= types


def test_json_blocks_parse():
    assert json_blocks(spec_text())  # raises with the line number on a bad block


def test_example_headers_decode():
    text = spec_text()
    headers = fsic_headers(text)
    assert headers
    for pos, header in headers:
        line = text.count("\n", 0, pos) + 1
        try:
            msg = codec.decode(frames_for(header), 1 << 30)
        except Exception as exc:  # ProtocolError, or a descriptor the helper cannot size
            raise AssertionError(
                f"SPEC.md line {line}: example {header.get('type')} is not a valid message: {exc}"
            ) from None
        assert msg.type == header["type"]
        assert msg.seq == header["seq"]
        assert msg.re == header.get("re")


def test_worked_example_sequence_numbers_and_re():
    """Section 15: seq counts from 0 per direction, replies answer the right request."""
    text = spec_text()
    sent: dict[str, list[dict]] = {"server": [], "worker": []}
    for pos, header in fsic_headers(text, section(text, 15)):
        line = text[:pos].rstrip("\n").rsplit("\n\n", 1)[-1]  # the paragraph before the block
        m = DIRECTION.findall(line)
        assert m, f"no 'server -> worker' or 'worker -> server' before the {header['type']} block"
        sender, receiver = m[-1]
        spec = schema.MESSAGES[header["type"]]
        assert spec.sender in (sender, "both"), f"{header['type']} is not sent by the {sender}"
        mine = sent[sender]
        assert header["seq"] == len(mine), (
            f"{sender}'s {header['type']} has seq {header['seq']}, expected {len(mine)}"
        )
        if spec.reply_to:
            answered = [h for h in sent[receiver] if h["seq"] == header.get("re")]
            assert answered and answered[0]["type"] in spec.reply_to, (
                f"{header['type']} seq {header['seq']} has re {header.get('re')}, which is not "
                f"a {'/'.join(spec.reply_to)} of the {receiver}"
            )
        else:
            assert "re" not in header, f"{header['type']} is not a reply but carries 're'"
        mine.append(header)
    assert sent["worker"] and sent["worker"][0]["type"] == "HELLO"
    assert sent["server"] and sent["server"][0]["type"] == "WELCOME"
    assert sent["server"][-1]["type"] == "BYE" and sent["worker"][-1]["type"] == "BYE"
