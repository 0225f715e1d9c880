"""The header frame as one MessagePack object under FSIC's map rules (SPEC.md 4.2, 4.7 step 3).

MessagePack can hold maps that FSIC refuses: a key twice in one map (libraries keep the first,
keep the last or fail) and keys that are not ``str`` (``bin``, integers). :func:`unpack_header`
decodes frame 0 and raises :class:`BadMap` for either, at any depth of the header.
"""

from __future__ import annotations

import msgpack


class BadMap(ValueError):
    """A map of the header has a key twice, or a key that is not a ``str``."""


def _key(k) -> str:
    r = repr(k)
    return r if len(r) <= 60 else f"{r[:60]}... ({len(r)} characters)"


def _unique_pairs(pairs: list) -> dict:
    d = dict(pairs)
    if len(d) != len(pairs):
        seen = set()
        for k, _ in pairs:
            if k in seen:
                raise BadMap(f"a map of the header has the key {_key(k)} twice")
            seen.add(k)
    return d


def _str_key_pairs(pairs: list) -> dict:
    for k, _ in pairs:
        if type(k) is not str:
            kind = "bin" if isinstance(k, bytes) else type(k).__name__
            raise BadMap(
                f"a map of the header has the key {_key(k)} of MessagePack type {kind}, not str"
            )
    return _unique_pairs(pairs)


# Only a header holding one of the bin markers (0xc4-0xc6) can hold a bin key: the others are
# unpacked with the cheaper hook (duplicates only; strict_map_key refuses every other type).
_BIN_MARKERS = (b"\xc4", b"\xc5", b"\xc6")


def unpack_header(buf) -> object:
    """Frame 0 as one MessagePack object: every map key at every depth a ``str``, no key twice
    in a map, nothing after the object. Raises :class:`BadMap` for a refused map, and
    msgpack's own errors (``ValueError`` and others) for anything that is not MessagePack."""
    raw = bytes(buf)
    hook = _str_key_pairs if any(m in raw for m in _BIN_MARKERS) else _unique_pairs
    return msgpack.unpackb(raw, raw=False, strict_map_key=True, object_pairs_hook=hook)
