"""Encoding and validating protocol messages (SPEC.md, "Framing").

A message is a list of ZeroMQ frames: frame 0 is a msgpack map (the header), frames 1..n are
the raw little-endian bytes of the arrays that ``header["arrays"]`` describes, in that order.
Everything that :func:`decode` accepts satisfies :mod:`protocol.schema`; everything else raises
:class:`~protocol.errors.ProtocolError` with the code and a message naming the field or value.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import msgpack
import numpy as np

from . import fastpath
from .errors import ProtocolError
from .header_map import BadMap, unpack_header
from .message_checks import check_arrays, check_fields, short
from .schema import (
    DTYPES,
    FROZEN_TYPES,
    MAX_ARRAYS,
    MAX_HEADER_BYTES,
    MAX_NDIM,
    PROTOCOL_NAME,
    VERSION,
    ErrorCode,
    message_spec,
)

_ITEMSIZE = {d: np.dtype(d).itemsize for d in DTYPES}
#: numpy cannot hold an array of more bytes than this, whatever the limit a caller passes
_MAX_NBYTES = sys.maxsize

log = logging.getLogger("fsic.codec")


@dataclass
class Msg:
    """A decoded, validated message.

    Arrays are read-only numpy views of the receive buffers (no copy); copy them if they must
    outlive the next receive or be modified. ``header`` is the decoded header map, for
    reading: its lists may be shared with other messages (:mod:`protocol.fastpath`).
    """

    type: str
    seq: int
    version: tuple[int, int]
    fields: dict = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    re: int | None = None
    header: dict = field(default_factory=dict, repr=False)

    def __getitem__(self, key: str):
        if key in self.fields:
            return self.fields[key]
        return self.arrays[key]

    def get(self, key: str, default=None):
        f = self.fields
        return f[key] if key in f else self.arrays.get(key, default)


# --------------------------------------------------------------------------------------------
# encoding
# --------------------------------------------------------------------------------------------


_WIRE_DTYPES = {np.dtype(d) for d in DTYPES}

# Array layouts ((type, (name, dtype, shape), ...)) that passed every check once, sent and
# received: a message's array checks depend on its layout alone, and STEP and FORCES keep
# theirs for a whole session, so the checks run once per layout. Bounded (a peer that keeps
# changing shapes only empties them).
_SENT_LAYOUTS: dict = {}
_RECEIVED_LAYOUTS: dict = {}
_MAX_LAYOUTS = 256


def _remember(cache: dict, key, value) -> None:
    if len(cache) >= _MAX_LAYOUTS:
        cache.clear()
    cache[key] = value


def wire_array(a) -> np.ndarray:
    """Return ``a`` as a C-contiguous little-endian array with a whitelisted dtype."""
    if type(a) is np.ndarray and a.dtype in _WIRE_DTYPES and a.flags.c_contiguous:
        return a  # already fit for the wire (the common case): no copy, no checks
    a = np.asarray(a)
    if a.dtype.byteorder == ">" or (a.dtype.byteorder == "=" and np.little_endian is False):
        a = a.astype(a.dtype.newbyteorder("<"))
    a = np.ascontiguousarray(a)
    if a.dtype.str not in DTYPES:
        raise TypeError(f"dtype {a.dtype.str} is not allowed on the wire (allowed: {DTYPES})")
    return a


def encode(
    mtype: str,
    seq: int,
    fields: Mapping | None = None,
    arrays: Mapping[str, np.ndarray] | None = None,
    *,
    re: int | None = None,
    version: Sequence[int] = VERSION,
    validate: bool = True,
) -> list:
    """Build the frames of one message.

    Array frames are the arrays' own buffers (no copy): the caller must not modify them until
    the peer's reply shows they were received (the protocol's lock-step guarantees this for
    STEP and FORCES).
    """
    fields = fields if type(fields) is dict else dict(fields or {})
    wire = []  # the arrays fit for the wire, and the layout key, in one pass
    key = [mtype]
    if arrays:
        for k, v in arrays.items():
            if not (type(v) is np.ndarray and v.dtype in _WIRE_DTYPES and v.flags.c_contiguous):
                v = wire_array(v)
            wire.append(v)
            key.append((k, v.dtype, v.shape))
    if validate:
        spec = message_spec(mtype)
        if spec is None:
            raise ValueError(f"unknown message type {mtype!r}")
        check_fields(spec, fields, outgoing=True)
    key = tuple(key)
    # (descriptors, checked, the header's constant pieces); the lists are never modified
    known = _SENT_LAYOUTS.get(key)
    if known is None or (validate and not known[1]):
        descs = [{"name": k, "dtype": dt.str, "shape": list(sh)} for k, dt, sh in key[1:]]
        if validate:  # the arrays' checks depend on their layout alone
            check_arrays(spec, {d["name"]: (d["dtype"], d["shape"]) for d in descs})
        known = (descs, validate, {})
        _remember(_SENT_LAYOUTS, key, known)
    frames = [fastpath.header_bytes(known[2], mtype, version, known[0], seq, fields, re)]
    for v in wire:
        frames.append(memoryview(v).cast("B") if v.size else b"")
    return frames


def encode_header(header: Mapping) -> bytes:
    """Pack an arbitrary header map (for tests and tools that build non-conforming messages)."""
    return msgpack.packb(dict(header), use_bin_type=True)


# --------------------------------------------------------------------------------------------
# decoding
# --------------------------------------------------------------------------------------------


def _buf(frame) -> memoryview:
    b = getattr(frame, "buffer", None)
    return b if b is not None else memoryview(frame)


def peek_header(frames: Sequence) -> dict | None:
    """Best-effort header decode (for error replies); None when frame 0 is not a msgpack map."""
    try:
        h = msgpack.unpackb(_buf(frames[0]), raw=False)
    except Exception:
        return None
    return h if isinstance(h, dict) else None


def decode(frames: Sequence, max_message_bytes: int, expect_major: int = VERSION[0]) -> Msg:
    """Decode and validate one message. Raises ProtocolError (with ``seq`` when known), and
    nothing else, whatever the frames hold: the checks bound every size a peer can state
    before anything is allocated from it, and an unexpected exception (a defect of this
    decoder) becomes a ProtocolError with code INTERNAL instead of escaping."""
    try:
        if not frames:
            raise ProtocolError("empty message", ErrorCode.BAD_FRAME)
        bufs = [_buf(f) for f in frames]
        if getattr(frames, "total", None) is not None:  # cut short on arrival (CutFrames)
            bufs = _Cut(bufs, frames.count, frames.total)
        msg = _decode_known(bufs, max_message_bytes, expect_major)
        if msg is not None:
            return msg
        return _decode_checked(frames, bufs, max_message_bytes, expect_major)
    except ProtocolError:
        raise
    except Exception as exc:  # a decoder defect; the peer's message is what triggered it
        log.debug("decoder failure", exc_info=True)
        seq = None
        try:
            h = peek_header(frames)
            seq = h.get("seq") if h is not None else None
        except Exception:
            pass
        raise ProtocolError(
            f"cannot decode this message: {type(exc).__name__}: {str(exc)[:200]}",
            ErrorCode.INTERNAL,
            seq=seq if type(seq) is int else None,
        ) from None


def _decode_known(bufs: list, max_message_bytes: int, expect_major: int) -> Msg | None:
    """The message, if it is well formed and its array layout passed :func:`_decode_checked`
    before; None for anything else (which the full checks then decode or reject, with their
    error messages). Accepts only what those checks accept: each test here is the same or
    stricter (``type(x) is int`` where they allow any int but bool)."""
    b0 = bufs[0]
    if b0.nbytes > MAX_HEADER_BYTES or len(bufs) > MAX_ARRAYS + 1 or cut(bufs):
        return None
    raw = bytes(b0)
    hit = fastpath.match(raw, expect_major)
    if hit is not None:  # a header of the lock-step kind seen before: only its numbers new
        t, (seq, re, fields, h) = hit
        mtype, ver = t.mtype, t.version
        layout = t.layout
        if len(bufs) != len(layout[1]) + 1:
            return None
    else:
        got = _known_header(raw, len(bufs), expect_major)
        if got is None:
            return None
        mtype, seq, ver, re, fields, h, layout = got
    spec, entries, need = layout
    if need > max_message_bytes:  # an empty array whose other dimensions exceed this limit
        return None
    total = b0.nbytes
    arrays = {}
    for (name, dtype, shape, size), buf in zip(entries, bufs[1:], strict=True):
        if buf.nbytes != size:
            return None
        total += size
        if size:  # a read-only view of the frame (one constructor call: cheapest cold)
            arrays[name] = np.ndarray(shape, dtype, buf.toreadonly())
        else:
            arr = np.empty(shape, dtype)
            arr.flags.writeable = False
            arrays[name] = arr
    if total > max_message_bytes:
        return None
    if hit is None:
        try:
            check_fields(spec, fields)
        except ProtocolError:
            return None
        fastpath.learn(raw, h, layout, expect_major)
    return Msg(mtype, seq, (ver[0], ver[1]), fields, arrays, re, h)


def _known_header(raw: bytes, n_bufs: int, expect_major: int):
    """(type, seq, version, re, fields, header, layout) of a well-formed header whose array
    layout passed :func:`_decode_checked` before; None for anything else."""
    try:
        h = unpack_header(raw)
    except Exception:
        return None
    if type(h) is not dict:
        return None
    mtype, seq, ver, re = h.get("type"), h.get("seq"), h.get("version"), h.get("re")
    fields, descs = h.get("fields", {}), h.get("arrays", [])
    if (
        h.get("proto") != PROTOCOL_NAME
        or type(mtype) is not str
        or type(seq) is not int
        or seq < 0
        or type(ver) is not list
        or len(ver) != 2
        or type(ver[0]) is not int
        or type(ver[1]) is not int
        or ver[0] < 0
        or ver[1] < 0
        or (ver[0] != expect_major and mtype not in FROZEN_TYPES)
        or (re is not None and (type(re) is not int or re < 0))
        or type(fields) is not dict
        or type(descs) is not list
        or len(descs) != n_bufs - 1
    ):
        return None
    key = [mtype]
    for d in descs:
        if type(d) is not dict:
            return None
        shape = d.get("shape")
        if type(shape) is not list:
            return None
        for n in shape:
            if type(n) is not int:  # not bool: True == 1 would share 1's layout
                return None
        name, dtype = d.get("name"), d.get("dtype")
        if type(name) is not str or type(dtype) is not str:  # (a list would not hash)
            return None
        key.append((name, dtype, tuple(shape)))
    layout = _RECEIVED_LAYOUTS.get(tuple(key))
    if layout is None:
        return None
    return mtype, seq, (ver[0], ver[1]), re, fields, h, layout


class _Cut(list):
    """The buffers of a message cut short on arrival: the first frames, with the ``count``
    frames and ``total`` bytes the whole had (decode's checks up to the frame count, steps
    1-16, see them all; a cut message fails one of them, steps 12, 15 or 16)."""

    def __init__(self, bufs, count: int, total: int):
        super().__init__(bufs)
        self.count, self.total = count, total


def cut(bufs) -> bool:
    return isinstance(bufs, _Cut)


def _decode_checked(frames: Sequence, bufs: list, max_message_bytes: int, expect_major: int) -> Msg:
    total = bufs.total if cut(bufs) else sum(b.nbytes for b in bufs)
    n_frames = bufs.count if cut(bufs) else len(frames)
    if bufs[0].nbytes > MAX_HEADER_BYTES:
        raise ProtocolError(
            f"header of {bufs[0].nbytes} bytes exceeds the limit of {MAX_HEADER_BYTES} bytes",
            ErrorCode.TOO_LARGE,
        )
    try:
        header = unpack_header(bufs[0])
    except BadMap as exc:
        raise ProtocolError(str(exc), ErrorCode.BAD_FRAME) from None
    except Exception as exc:  # msgpack raises several types for garbage and truncation
        raise ProtocolError(
            f"header frame is not valid msgpack ({type(exc).__name__}: {exc})",
            ErrorCode.BAD_FRAME,
        ) from None
    if not isinstance(header, dict):
        raise ProtocolError(
            f"header frame decodes to {type(header).__name__}, not a map", ErrorCode.BAD_FRAME
        )
    seq = header.get("seq")
    seq = seq if isinstance(seq, int) and not isinstance(seq, bool) else None

    def fail(msg: str, code: ErrorCode, fld: str | None = None):
        raise ProtocolError(msg, code, field=fld, seq=seq)

    for key in ("proto", "version", "type", "seq"):
        if key not in header:
            fail(f"header key '{key}' is missing", ErrorCode.MISSING_FIELD, key)
    if header["proto"] != PROTOCOL_NAME:
        fail(
            f"header 'proto' is {short(header['proto'])}, expected {PROTOCOL_NAME!r}",
            ErrorCode.BAD_PROTOCOL,
            "proto",
        )
    ver = header["version"]
    if not (
        isinstance(ver, list)
        and len(ver) == 2
        and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in ver)
    ):
        fail(
            f"header 'version' is {short(ver)}, expected [major, minor]",
            ErrorCode.BAD_FIELD,
            "version",
        )
    if seq is None or seq < 0:
        fail(
            f"header 'seq' is {short(header['seq'])}, expected an integer >= 0",
            ErrorCode.BAD_FIELD,
            "seq",
        )
    mtype = header["type"]
    if not isinstance(mtype, str):
        fail(f"header 'type' is {short(mtype)}, expected a string", ErrorCode.BAD_FIELD, "type")
    if ver[0] != expect_major and mtype not in FROZEN_TYPES:
        fail(
            f"protocol major version {ver[0]} (message {ver[0]}.{ver[1]}) is not {expect_major}",
            ErrorCode.VERSION_MISMATCH,
            "version",
        )
    re = header.get("re")
    if re is not None and (not isinstance(re, int) or isinstance(re, bool) or re < 0):
        fail(f"header 're' is {short(re)}, expected an integer >= 0", ErrorCode.BAD_FIELD, "re")
    if total > max_message_bytes:
        fail(
            f"{mtype} message of {total} bytes exceeds the limit of {max_message_bytes} bytes",
            ErrorCode.TOO_LARGE,
        )

    fields = header.get("fields", {})
    if not isinstance(fields, dict):
        fail(
            f"header 'fields' is {type(fields).__name__}, expected a map",
            ErrorCode.BAD_FIELD,
            "fields",
        )
    descs = header.get("arrays", [])
    if not isinstance(descs, list):
        fail(
            f"header 'arrays' is {type(descs).__name__}, expected a list",
            ErrorCode.BAD_FIELD,
            "arrays",
        )
    if len(descs) > MAX_ARRAYS:
        fail(f"{len(descs)} arrays exceed the limit of {MAX_ARRAYS}", ErrorCode.TOO_LARGE, "arrays")
    if len(descs) != n_frames - 1:
        fail(
            f"header describes {len(descs)} arrays but {n_frames - 1} array frames arrived",
            ErrorCode.BAD_FRAME,
            "arrays",
        )
    arrays: dict[str, np.ndarray] = {}
    for i, d in enumerate(descs):
        name, arr = _decode_array(d, bufs[i + 1], i, fail, max_message_bytes)
        if name in arrays:
            fail(f"array {short(name)} appears twice", ErrorCode.BAD_FIELD, name)
        arrays[name] = arr

    spec = message_spec(mtype)
    if spec is None:
        fail(f"unknown message type {short(mtype)}", ErrorCode.UNKNOWN_TYPE, "type")
    try:
        check_fields(spec, fields)
        check_arrays(spec, {k: (v.dtype.str, v.shape) for k, v in arrays.items()})
    except ProtocolError as exc:
        exc.seq = seq
        raise
    if type(seq) is int and all(type(d) is dict for d in descs):
        key = (mtype, *((d["name"], d["dtype"], tuple(d["shape"])) for d in descs))
        # per array: name, dtype, shape, bytes
        entries = tuple((k, v.dtype, v.shape, v.nbytes) for k, v in arrays.items())
        need = max((_extent(v.dtype.str, v.shape) for v in arrays.values()), default=0)
        _remember(_RECEIVED_LAYOUTS, key, (spec, entries, need))
    return Msg(mtype, seq, (ver[0], ver[1]), fields, arrays, re, header)


def _extent(dtype: str, shape) -> int:
    """Bytes of an array of ``shape`` with its zero dimensions taken as 1: what bounds the
    array's dimensions (Python ints: no overflow, whatever the shape's entries)."""
    n = _ITEMSIZE[dtype]
    for k in shape:
        if k:
            n *= k
    return n


def _decode_array(d, buf: memoryview, i: int, fail, max_message_bytes: int):
    """One descriptor and its frame (SPEC 4.7 step 17): an absent key is MISSING_FIELD, a
    present one of the wrong type or value the key's own code (``name``: BAD_FIELD, ``dtype``:
    BAD_DTYPE, ``shape``: BAD_SHAPE); the error's field is the array's name once it is
    known, ``arrays`` before."""
    if not isinstance(d, dict):
        fail(f"array descriptor {i} is not a map", ErrorCode.BAD_FIELD, "arrays")
    if "name" not in d:
        fail(f"array descriptor {i} has no 'name'", ErrorCode.MISSING_FIELD, "arrays")
    name = d["name"]
    if not isinstance(name, str) or not name:
        fail(
            f"array descriptor {i} has 'name' {short(name)}, expected a non-empty string",
            ErrorCode.BAD_FIELD,
            "arrays",
        )
    if "dtype" not in d:
        fail(f"array {short(name)} has no 'dtype'", ErrorCode.MISSING_FIELD, name)
    dtype = d["dtype"]
    if not isinstance(dtype, str) or dtype not in DTYPES:
        fail(
            f"array {short(name)} has dtype {short(dtype)}; allowed: {', '.join(DTYPES)}",
            ErrorCode.BAD_DTYPE,
            name,
        )
    if "shape" not in d:
        fail(f"array {short(name)} has no 'shape'", ErrorCode.MISSING_FIELD, name)
    shape = d["shape"]
    if type(shape) is not list or not all(type(n) is int and n >= 0 for n in shape):
        fail(
            f"array {short(name)} has shape {short(shape)}, expected a list of integers >= 0",
            ErrorCode.BAD_SHAPE,
            name,
        )  # type(True) is bool, not int
    if len(shape) > MAX_NDIM:
        fail(
            f"array {short(name)} has {len(shape)} dimensions (limit {MAX_NDIM})",
            ErrorCode.BAD_SHAPE,
            name,
        )
    # Bound every dimension before numpy sees the shape: an empty frame matches [0, 2**63]
    # as well as [0, 2], and numpy cannot make the former. With its zero dimensions taken as
    # 1, the array must fit in the message size limit, as any array with elements must.
    extent = _extent(dtype, shape)
    if extent > min(max_message_bytes, _MAX_NBYTES):
        fail(
            f"array {short(name)} has shape {short(shape)}: with dtype {dtype} its "
            f"non-zero dimensions need {extent} bytes, more than the message size limit of "
            f"{max_message_bytes} bytes",
            ErrorCode.BAD_SHAPE,
            name,
        )
    expected = _ITEMSIZE[dtype]
    for n in shape:
        expected *= n
    if expected != buf.nbytes:
        fail(
            f"array {short(name)} of shape {shape} and dtype {dtype} needs {expected} bytes, "
            f"its frame has {buf.nbytes}",
            ErrorCode.BAD_SHAPE,
            name,
        )
    if expected:
        arr = np.frombuffer(buf, dtype=dtype).reshape(shape)
    else:
        arr = np.empty(shape, dtype=dtype)
    arr.flags.writeable = False  # a view of the receive buffer, whatever owns it
    return name, arr
