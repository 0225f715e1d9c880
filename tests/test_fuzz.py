"""Property tests of the decoder: whatever the frames hold, ``decode`` returns a message or
raises ProtocolError with a code of the protocol, never another exception (ValueError,
TypeError, OverflowError, MemoryError, ...), and never the INTERNAL code with which it wraps a
defect of its own.

The wire fuzzer (``benchmarks/fuzz_wire.py``) sends such messages to real peers; its CI-sized
run is in ``tests/test_transport.py``.
"""

from __future__ import annotations

import copy

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import codec, schema
from protocol.codec import decode, encode
from protocol.errors import ProtocolError
from protocol.schema import ErrorCode

LIMIT = 1 << 30
SETTINGS = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _check(frames, limit=LIMIT):
    """decode ``frames``: a message, or a ProtocolError that is not a decoder defect."""
    try:
        msg = decode(frames, limit)
    except ProtocolError as exc:
        assert exc.code != ErrorCode.INTERNAL, f"decoder defect: {exc}"
        assert "\n" not in str(exc)
        return exc
    assert msg.type in schema.MESSAGES
    return msg


# -- valid messages to start from ------------------------------------------------------------


def _fields(spec) -> dict:
    vals = {
        "int": 1,
        "float": 0.5,
        "str": "s",
        "bool": True,
        "map": {"k": 1},
        "list": [],
        "version": [1, 0],
    }
    out = {}
    for f in spec.fields:
        v = f.choices[0] if f.choices else vals[f.type]
        if f.minimum is not None and f.type != "bool" and v < f.minimum:
            v = type(v)(f.minimum) + (1 if f.exclusive else 0)
        out[f.name] = v
    return out


def _arrays(spec) -> dict:
    sizes = {"N": 3, "D": 2, "S1": 2, "M": 3, "K": 2, "P": 4}
    return {
        a.name: np.zeros(
            tuple(sizes[s] if isinstance(s, str) else s for s in a.shape), dtype=a.dtypes[-1]
        )
        for a in spec.arrays
    }


VALID = [
    [bytes(f) for f in encode(t, 3, _fields(s), _arrays(s), re=2 if s.reply_to else None)]
    for t, s in schema.MESSAGES.items()
]


def test_the_valid_messages_decode():
    for frames in VALID:
        assert decode(frames, LIMIT).seq == 3


# -- strategies ------------------------------------------------------------------------------

INTS = st.sampled_from(
    [
        0,
        1,
        2,
        4,
        5,
        -1,
        2**31,
        2**32,
        2**62,
        2**63 - 1,
        2**63,
        2**64 - 1,
        -(2**63),
        1 << 20,
        1 << 30,
        (1 << 30) + 1,
    ]
)
SCALARS = st.one_of(
    INTS,
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.booleans(),
    st.none(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.binary(max_size=8),
    st.sampled_from(["FSIC", "HELLO", "STEP", "FORCES", "<f8", "<i4", "|b1", "x", "f", ""]),
)
VALUES = st.recursive(
    SCALARS,
    lambda kids: st.one_of(
        st.lists(kids, max_size=6), st.dictionaries(st.text(max_size=6), kids, max_size=6)
    ),
    max_leaves=20,
)
SHAPES = st.one_of(
    st.sampled_from(
        [
            [0, 2**63],
            [2**62, 0, 2**62],
            [0, 2**64 - 1],
            [2**63, 0],
            [0, 0, 0, 0],
            [0, 2**31, 2**31, 2**31],
            [2**32, 2**32, 0],
            [-1],
            [0, -1],
            [True, 2],
            [1.5],
            [1, 1, 1, 1, 1],
            [0] * 5,
            [],
            [None],
            "shape",
            {"a": 1},
        ]
    ),
    st.lists(INTS, max_size=5),
    st.lists(st.integers(-(2**63), 2**64 - 1), max_size=5),
)


def _paths(obj, prefix=()):
    """Every path (tuple of keys and indices) into a header."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _set(obj, path, value):
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value


def _delete(obj, path):
    for k in path[:-1]:
        obj = obj[k]
    del obj[path[-1]]


@st.composite
def mutated(draw):
    """A valid message with one to three mutations of its header and frames."""
    frames = list(draw(st.sampled_from(VALID)))
    header = msgpack.unpackb(frames[0])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(
            st.sampled_from(["set", "set", "shape", "shape", "delete", "add", "frames", "bytes"])
        )
        paths = [p for p in _paths(header) if p]
        if op == "set" and paths:
            _set(header, draw(st.sampled_from(paths)), draw(VALUES))
        elif op == "shape" and isinstance(header.get("arrays"), list) and header["arrays"]:
            i = draw(st.integers(0, len(header["arrays"]) - 1))
            d = header["arrays"][i]
            if isinstance(d, dict):
                d["shape"] = copy.deepcopy(draw(SHAPES))
                if i + 1 < len(frames) and draw(st.booleans()):
                    frames[i + 1] = b""  # an empty frame: what a shape with a 0 needs
        elif op == "delete" and paths:
            _delete(header, draw(st.sampled_from(paths)))
        elif op == "add":
            where = draw(
                st.sampled_from(
                    [p for p in _paths(header) if isinstance(_get(header, p), dict | list)]
                )
            )
            target = _get(header, where)
            if isinstance(target, dict):
                target[draw(st.text(max_size=6))] = draw(VALUES)
            else:
                target.append(draw(VALUES))
        elif op == "frames":
            i = draw(st.integers(0, len(frames)))
            kind = draw(st.sampled_from(["drop", "add", "grow", "cut"]))
            if kind == "drop" and i < len(frames) and i > 0:
                del frames[i]
            elif kind == "add":
                frames.insert(max(i, 1), draw(st.binary(max_size=64)))
            elif i < len(frames) and i > 0:
                frames[i] = (
                    frames[i] + draw(st.binary(max_size=16))
                    if kind == "grow"
                    else frames[i][: draw(st.integers(0, len(frames[i])))]
                )
    head = msgpack.packb(header, use_bin_type=draw(st.booleans()))
    if draw(st.booleans()):  # flip bytes of the packed header
        head = bytearray(head)
        for _ in range(draw(st.integers(1, 4))):
            head[draw(st.integers(0, len(head) - 1))] = draw(st.integers(0, 255))
        head = bytes(head)
    return [head, *frames[1:]]


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


# -- properties ------------------------------------------------------------------------------


@SETTINGS
@given(st.lists(st.binary(max_size=256), min_size=0, max_size=5))
def test_arbitrary_frames_raise_only_protocol_errors(frames):
    _check(frames)


@pytest.mark.slow
@SETTINGS
@given(VALUES, st.lists(st.binary(max_size=64), max_size=4))
def test_arbitrary_msgpack_headers_raise_only_protocol_errors(head, rest):
    _check([msgpack.packb(head, use_bin_type=True), *rest])


@pytest.mark.slow
@SETTINGS
@given(
    st.dictionaries(
        st.sampled_from(["proto", "version", "type", "seq", "re", "fields", "arrays", "x"]),
        VALUES,
        max_size=8,
    ),
    st.lists(st.binary(max_size=64), max_size=4),
)
def test_header_like_maps_raise_only_protocol_errors(head, rest):
    h = {"proto": "FSIC", "version": [1, 0], "type": "HEARTBEAT", "seq": 0}
    h.update(head)
    _check([msgpack.packb(h, use_bin_type=True), *rest])


@pytest.mark.slow
@SETTINGS
@given(mutated(), st.sampled_from([LIMIT, 1 << 20]))
def test_mutated_valid_messages_raise_only_protocol_errors(frames, limit):
    _check(frames, limit)
    _check(frames, limit)  # again: a layout that passed once takes the known-layout path


@SETTINGS
@given(
    st.sampled_from(range(len(VALID))),
    SHAPES,
    st.sampled_from(schema.DTYPES),
    st.sampled_from([b"", b"\0" * 8, b"\0" * 64]),
)
def test_any_array_descriptor_is_checked_before_numpy_sees_it(i, shape, dtype, payload):
    header = msgpack.unpackb(VALID[i][0])
    header["arrays"].append({"name": "extra", "dtype": dtype, "shape": shape})
    err = _check([msgpack.packb(header), *VALID[i][1:], payload])
    if isinstance(err, ProtocolError) and err.field == "extra":
        assert err.code == ErrorCode.BAD_SHAPE


# -- the exact shapes that crashed peers (issue 20) -------------------------------------------


@pytest.mark.parametrize(
    "shape", [[0, 2**63], [2**62, 0, 2**62], [0, 2**64 - 1], [0, 1 << 28], [1 << 20, 0, 1 << 20]]
)
@pytest.mark.parametrize("mtype", ["HELLO", "WELCOME", "STEP"])
def test_an_empty_array_with_huge_dimensions_is_bad_shape(mtype, shape):
    spec = schema.MESSAGES[mtype]
    header = msgpack.unpackb(
        encode(mtype, 0, _fields(spec), _arrays(spec), re=0 if spec.reply_to else None)[0]
    )
    frames = [
        bytes(f)
        for f in encode(mtype, 0, _fields(spec), _arrays(spec), re=0 if spec.reply_to else None)
    ]
    header["arrays"].append({"name": "pad", "dtype": "<f8", "shape": shape})
    frames = [msgpack.packb(header), *frames[1:], b""]
    for _ in range(2):  # the second time through the cache of known layouts
        with pytest.raises(ProtocolError) as ei:
            decode(frames, LIMIT)
        assert (ei.value.code, ei.value.field, ei.value.seq) == (ErrorCode.BAD_SHAPE, "pad", 0)
        assert "size limit" in ei.value.message


def test_empty_array_dimensions_are_bounded_by_the_limit_in_force():
    """[0, 2**27] of <f8 fits 1 GiB with its zero taken as 1, not 1 MiB; the cache of known
    layouts, filled at the larger limit, must not let it through at the smaller."""
    h = {
        "proto": "FSIC",
        "version": [1, 0],
        "type": "HEARTBEAT",
        "seq": 0,
        "arrays": [{"name": "e", "dtype": "<f8", "shape": [0, 1 << 27]}],
    }
    frames = [msgpack.packb(h), b""]
    assert decode(frames, LIMIT).arrays["e"].shape == (0, 1 << 27)
    with pytest.raises(ProtocolError) as ei:
        decode(frames, 1 << 20)
    assert (ei.value.code, ei.value.field) == (ErrorCode.BAD_SHAPE, "e")
    h["arrays"][0]["shape"] = [0, (1 << 27) + 1]
    with pytest.raises(ProtocolError, match="1073741832 bytes"):
        decode([msgpack.packb(h), b""], LIMIT)


def test_a_decoder_defect_becomes_an_internal_protocol_error(monkeypatch):
    def broken(*args):
        raise ValueError("boom")

    monkeypatch.setattr(codec, "_decode_checked", broken)
    monkeypatch.setattr(codec, "_decode_known", lambda *a: None)
    with pytest.raises(ProtocolError) as ei:
        decode(VALID[0], LIMIT)
    assert ei.value.code == ErrorCode.INTERNAL and ei.value.seq == 3
    assert "ValueError: boom" in ei.value.message


# -- the wire fuzzer, CI-sized (benchmarks/fuzz_wire.py; the long run is in docs/benchmarks.md) -


@pytest.mark.slow
def test_wire_fuzzer_finds_no_crash_or_hang_in_a_ci_budget(tmp_path):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz_wire.py"
    spec = importlib.util.spec_from_file_location("fuzz_wire", path)
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    out = tmp_path / "fuzz.json"
    rc = fuzz.main(
        ["--listen", "800", "--sessions", "2", "--workers", "6", "--seed", "7", "--json", str(out)]
    )
    result = json.loads(out.read_text())
    for name, n in (("listen", 800), ("session", 2), ("worker", 6)):
        r = result[name]
        assert r["messages"] == n, r
        assert (r["crashes"], r["hangs"], r["noisy"]) == (0, 0, 0), r["failures"]
    assert rc == 0
