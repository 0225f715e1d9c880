"""Header templates of the lock-step exchange: a header whose array layout and field names
were seen before is encoded from cached bytes, and a STEP, FORCES or HEARTBEAT header that
differs from an earlier one of its kind only in its numbers is decoded without msgpack.

Encoding (:func:`header_bytes`): the header map's constant parts (``proto``, ``version``,
``type``, the array descriptors) are packed once per layout; each message packs only its
``seq``, ``fields`` and ``re``. The bytes are those of ``msgpack.packb`` of the whole map.

Decoding (:func:`match`, :func:`learn`):
a template is a header that passed every check of :mod:`protocol.codec`, with the places of
its numbers (``seq``, ``re`` and the number fields) marked as slots. A later header matches
when it has the same length, the same bytes outside the slots and, in each slot, a number of
the same MessagePack type and width; it then decodes to the template's header with the
slots' numbers put in, which is checked as :func:`~protocol.codec.decode` checks it (``seq``
and ``re`` >= 0, each number field by its schema entry). Anything else (a changed name, a
number grown to a wider type, a bool, a string) is not a match and takes the full decoder,
which learns the new header as the next template: matching never accepts a header that the
full decoder refuses, nor decodes one differently.
"""

from __future__ import annotations

import struct
import threading

import msgpack

from .errors import ProtocolError
from .message_checks import check_field
from .schema import PROTOCOL_NAME

#: the message types whose headers are learnt: the lock-step exchange and its heartbeats
TEMPLATE_TYPES = frozenset({"STEP", "FORCES", "HEARTBEAT"})
_MAX_TEMPLATES = 64  # in all; more empties the store (a peer that keeps changing its headers)

# MessagePack number types (first byte) and how their payload reads
_STRUCTS = {
    0xCA: struct.Struct(">f"),
    0xCB: struct.Struct(">d"),
    0xCC: struct.Struct(">B"),
    0xCD: struct.Struct(">H"),
    0xCE: struct.Struct(">I"),
    0xCF: struct.Struct(">Q"),
    0xD0: struct.Struct(">b"),
    0xD1: struct.Struct(">h"),
    0xD2: struct.Struct(">i"),
    0xD3: struct.Struct(">q"),
}
_POSFIX, _NEGFIX = -1, -2  # one-byte integers: 0x00-0x7f and 0xe0-0xff (-32..-1)


def _kind(first: int) -> int:
    if first <= 0x7F:
        return _POSFIX
    if first >= 0xE0:
        return _NEGFIX
    return first


class Template:
    """One learnt header (see the module's docstring)."""

    __slots__ = ("ref", "mask", "slots", "mtype", "version", "fields", "header", "checks", "layout")

    def __init__(self, raw: bytes, slots: list, header: dict, layout: tuple):
        # the bytes that must match, as one integer: ``mask`` has all bits of a byte outside
        # the slots, the type byte of a slot, and the class bits of a one-byte integer
        mask = bytearray(b"\xff" * len(raw))
        for off, kind, _, _ in slots:
            if kind == _POSFIX:
                mask[off] = 0x80
            elif kind == _NEGFIX:
                mask[off] = 0xE0
            else:
                end = off + 1 + _STRUCTS[kind].size
                mask[off + 1 : end] = bytes(end - off - 1)
        self.ref = int.from_bytes(raw, "big")
        self.mask = int.from_bytes(mask, "big")
        self.slots = tuple(
            (off, None if kind < 0 else _STRUCTS[kind].unpack_from, kind == _NEGFIX, where, name)
            for off, kind, where, name in slots
        )
        self.mtype = header["type"]
        self.version = tuple(header["version"])
        self.fields = header.get("fields", {})
        self.header = header
        self.layout = layout  # the codec's (spec, arrays, bytes bound) of its array layout
        by_name = {f.name: f for f in layout[0].fields}
        self.checks = tuple(  # (a field the schema does not name is not checked)
            (n, by_name[n]) for _, _, w, n in slots if w == "fields" and n in by_name
        )

    def match(self, raw: bytes):
        """(seq, re, fields, header) of ``raw`` when it matches, else None."""
        if (int.from_bytes(raw, "big") ^ self.ref) & self.mask:
            return None
        seq = re = None
        fields = self.fields.copy()
        for off, read, neg, where, name in self.slots:
            if read is not None:
                v = read(raw, off + 1)[0]
            else:
                v = raw[off] - 256 if neg else raw[off]
            if where == "fields":
                fields[name] = v
            elif where == "seq":
                seq = v
            else:
                re = v
        if seq < 0 or (re is not None and re < 0):
            return None
        mtype = self.mtype
        try:
            for name, f in self.checks:
                check_field(mtype, f, fields[name])
        except ProtocolError:
            return None
        header = dict(self.header, seq=seq, fields=fields)
        if re is not None:
            header["re"] = re
        return seq, re, fields, header


# learnt templates by (header length, expected major version); tuples, replaced whole
_TEMPLATES: dict = {}
_lock = threading.Lock()


def match(raw: bytes, expect_major: int):
    """(template, (seq, re, fields, header)) for a header that matches a learnt template."""
    for t in _TEMPLATES.get((len(raw), expect_major), ()):
        got = t.match(raw)
        if got is not None:
            return t, got
    return None


def learn(raw: bytes, header: dict, layout: tuple, expect_major: int) -> None:
    """Keep ``raw``, a header that passed every check, as a template of its kind. Only the
    lock-step types, and only headers whose fields are all numbers, bools, strings or nil
    (nothing mutable is shared between the messages decoded from one template)."""
    if header.get("type") not in TEMPLATE_TYPES:
        return
    fields = header.get("fields", {})
    for v in fields.values():
        if v is not None and type(v) not in (int, float, bool, str):
            return
    try:
        slots = _slots(raw)
    except Exception:  # (it passed the decoder: a surprise here only means no template)
        return
    if slots is None:
        return
    # copies: the message it was learnt from keeps its own header and fields, which its
    # reader may change (the lists of the header, version and arrays, are shared by the
    # messages decoded from the template: Msg.header is for reading)
    t = Template(raw, slots, dict(header, fields=dict(fields)), layout)
    key = (len(raw), expect_major)
    with _lock:
        if sum(map(len, _TEMPLATES.values())) >= _MAX_TEMPLATES:
            _TEMPLATES.clear()
        same = [o for o in _TEMPLATES.get(key, ()) if o.mtype != t.mtype]
        _TEMPLATES[key] = (t, *same)


def _slots(raw: bytes) -> list | None:
    """The number slots of a header: (offset, kind, 'seq' | 're' | 'fields', name)."""
    up = msgpack.Unpacker(raw=False, strict_map_key=True)
    up.feed(raw)
    slots = []
    for _ in range(up.read_map_header()):
        key = up.unpack()
        if key in ("seq", "re"):
            slot = _slot(raw, up, key, key)
            if slot is None:  # (the decoder allows no other)
                return None
            slots.append(slot)
        elif key == "fields":
            for _ in range(up.read_map_header()):
                name = up.unpack()
                slot = _slot(raw, up, "fields", name)
                if slot is not None:
                    slots.append(slot)
        else:
            up.skip()
    return slots


def _slot(raw: bytes, up, where: str, name: str):
    """The next value's slot, or None when it is not a number (bool is not)."""
    off = up.tell()
    v = up.unpack()
    kind = _kind(raw[off])
    if type(v) not in (int, float) or (kind >= 0 and kind not in _STRUCTS):
        return None
    return off, kind, where, name


# --------------------------------------------------------------------------------------------
# encoding
# --------------------------------------------------------------------------------------------

_tls = threading.local()  # a Packer per thread (a Packer is not thread-safe)


def _packer() -> msgpack.Packer:
    p = getattr(_tls, "packer", None)
    if p is None:
        p = _tls.packer = msgpack.Packer(use_bin_type=True)
    return p


def header_bytes(parts: dict, mtype: str, version, descs: list, seq, fields: dict, re) -> bytes:
    """The header frame ``msgpack.packb({"proto", "version", "type", "seq", "fields",
    "arrays"[, "re"]})``; ``parts``: the cache of its constant pieces for this layout."""
    ver = version if type(version) is tuple else tuple(version)
    key = (ver, re is None)
    pieces = parts.get(key)
    if pieces is None:
        pieces = parts[key] = _pieces(mtype, ver, descs, re is not None)
    pack = _packer().pack
    pre, mid = pieces
    if re is None:
        return b"".join((pre, pack(int(seq)), _FIELDS_KEY, pack(fields), mid))
    return b"".join((pre, pack(int(seq)), _FIELDS_KEY, pack(fields), mid, pack(int(re))))


_FIELDS_KEY = msgpack.packb("fields")


def _pieces(mtype: str, version: tuple, descs: list, has_re: bool) -> tuple[bytes, bytes]:
    """What comes before ``seq``'s value, and what between ``fields``' value and ``re``'s."""
    pack = msgpack.Packer(use_bin_type=True).pack
    pre = b"".join(
        (
            bytes((0x87 if has_re else 0x86,)),  # a fixmap of 7 or 6 entries
            pack("proto"),
            pack(PROTOCOL_NAME),
            pack("version"),
            pack(list(version)),
            pack("type"),
            pack(mtype),
            pack("seq"),
        )
    )
    mid = b"".join((pack("arrays"), pack(descs), pack("re") if has_re else b""))
    return pre, mid
