"""Codec: every message round-trips, arrays are zero-copy, and each violation gets its code."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from protocol import schema
from protocol.codec import decode, encode, wire_array
from protocol.errors import ProtocolError
from protocol.schema import DTYPES, ErrorCode

BIG = 1 << 30


def _example_fields(spec) -> dict:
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
        v = vals[f.type]
        if f.choices:
            v = f.choices[0]
        if f.minimum is not None and v < f.minimum:
            v = type(v)(f.minimum) if f.type != "bool" else v
        out[f.name] = v
    return out


def _example_arrays(spec, n=5) -> dict:
    sizes = {"N": n, "D": 2, "S1": 2, "M": 4, "K": 3, "P": 7}
    out = {}
    for a in spec.arrays:
        shape = tuple(sizes[s] if isinstance(s, str) else s for s in a.shape)
        out[a.name] = np.arange(np.prod(shape)).reshape(shape).astype(a.dtypes[0])
    return out


@pytest.mark.parametrize("mtype", list(schema.MESSAGES))
def test_every_message_type_round_trips(mtype):
    spec = schema.MESSAGES[mtype]
    fields, arrays = _example_fields(spec), _example_arrays(spec)
    frames = encode(mtype, 7, fields, arrays, re=3)
    msg = decode(frames, BIG)
    assert (msg.type, msg.seq, msg.re, msg.version) == (mtype, 7, 3, schema.VERSION)
    assert msg.fields == fields
    assert set(msg.arrays) == set(arrays)
    for k, a in arrays.items():
        np.testing.assert_array_equal(msg.arrays[k], a)
        assert msg.arrays[k].dtype == a.dtype


def test_arrays_are_sent_and_received_without_copies():
    x = np.random.default_rng(1).random((1000, 2))
    frames = encode("STEP", 0, {"step": 1, "t": 1.0, "dt": 1.0}, {"x": x, "v": x})
    assert np.shares_memory(np.frombuffer(frames[1], dtype="<f8"), x)  # send: our buffer
    msg = decode(frames, BIG)
    assert np.shares_memory(msg["x"], np.frombuffer(frames[1], dtype="<f8"))  # recv: a view
    assert not msg["x"].flags.writeable


@pytest.mark.parametrize("dtype", DTYPES)
def test_every_whitelisted_dtype_round_trips(dtype):
    a = np.ones((3, 2), dtype=dtype)
    frames = encode("SNAPSHOT_DATA", 0, {"index": 0, "t": 0.0, "files": []}, {"extra": a})
    assert decode(frames, BIG)["extra"].dtype == np.dtype(dtype)


def test_wire_array_makes_little_endian_contiguous():
    a = np.arange(12, dtype=">f8").reshape(3, 4)[:, ::2]
    w = wire_array(a)
    assert w.dtype.str == "<f8" and w.flags.c_contiguous
    np.testing.assert_array_equal(w, a)
    with pytest.raises(TypeError, match="not allowed"):
        wire_array(np.zeros(2, complex))


def test_zero_length_arrays():
    z = np.zeros((0, 2))
    msg = decode(encode("STEP", 0, {"step": 1, "t": 1.0, "dt": 0.1}, {"x": z, "v": z}), BIG)
    assert msg["x"].shape == (0, 2)


def _h(**over):
    h = {"proto": "FSIC", "version": [1, 0], "type": "HEARTBEAT", "seq": 0}
    h.update(over)
    return h


def _code(frames, limit=BIG):
    with pytest.raises(ProtocolError) as ei:
        decode(frames, limit)
    return ei.value


@pytest.mark.parametrize(
    "frames, code, field",
    [
        ([b"\xc1"], ErrorCode.BAD_FRAME, None),
        ([msgpack.packb(_h())[:-3]], ErrorCode.BAD_FRAME, None),
        ([msgpack.packb([1, 2])], ErrorCode.BAD_FRAME, None),
        ([msgpack.packb(_h(proto="HTTP"))], ErrorCode.BAD_PROTOCOL, "proto"),
        (
            [msgpack.packb({"proto": "FSIC", "version": [1, 0], "type": "BYE"})],
            ErrorCode.MISSING_FIELD,
            "seq",
        ),
        ([msgpack.packb(_h(version=[2, 0]))], ErrorCode.VERSION_MISMATCH, "version"),
        ([msgpack.packb(_h(version="1.0"))], ErrorCode.BAD_FIELD, "version"),
        ([msgpack.packb(_h(seq=-1))], ErrorCode.BAD_FIELD, "seq"),
        ([msgpack.packb(_h(seq=True))], ErrorCode.BAD_FIELD, "seq"),
        ([msgpack.packb(_h(type="NOPE"))], ErrorCode.UNKNOWN_TYPE, "type"),
        ([msgpack.packb(_h(type="BYE", fields={}))], ErrorCode.MISSING_FIELD, "reason"),
        ([msgpack.packb(_h(type="BYE", fields={"reason": 3}))], ErrorCode.BAD_FIELD, "reason"),
        (
            [msgpack.packb(_h(arrays=[{"name": "a", "dtype": "<f8", "shape": [1]}]))],
            ErrorCode.BAD_FRAME,
            "arrays",
        ),
        (
            [msgpack.packb(_h(arrays=[{"name": "a", "dtype": "<c8", "shape": [1]}])), b"12345678"],
            ErrorCode.BAD_DTYPE,
            "a",
        ),
        (
            [msgpack.packb(_h(arrays=[{"name": "a", "dtype": "<f8", "shape": [2]}])), b"12345678"],
            ErrorCode.BAD_SHAPE,
            "a",
        ),
        (
            [
                msgpack.packb(_h(arrays=[{"name": "a", "dtype": "<f8", "shape": [1, 1, 1, 1, 1]}])),
                b"12345678",
            ],
            ErrorCode.BAD_SHAPE,
            "a",
        ),
    ],
)
def test_violations_get_their_code(frames, code, field):
    err = _code(frames)
    assert err.code == code, str(err)
    assert err.field == field
    assert "\n" not in str(err)


def test_schema_dtype_and_shape_rules():
    x = np.zeros((4, 2))
    step = {"step": 1, "t": 1.0, "dt": 1.0}
    f4 = encode("STEP", 0, step, {"x": x.astype("<f4"), "v": x}, validate=False)
    assert _code(f4).code == ErrorCode.BAD_DTYPE
    mism = encode("STEP", 0, step, {"x": x, "v": x[:3]}, validate=False)
    err = _code(mism)
    assert err.code == ErrorCode.BAD_SHAPE and "N = 3" in err.message
    flat = encode("STEP", 0, step, {"x": x.ravel(), "v": x}, validate=False)
    assert _code(flat).code == ErrorCode.BAD_SHAPE
    missing = encode("STEP", 0, step, {"x": x}, validate=False)
    assert _code(missing).code == ErrorCode.MISSING_FIELD


def test_field_rules():
    x = np.zeros((4, 2))
    for fields, code in [
        ({"step": 1, "t": float("nan"), "dt": 1.0}, ErrorCode.BAD_FIELD),
        ({"step": 0, "t": 1.0, "dt": 1.0}, ErrorCode.BAD_FIELD),
        ({"step": True, "t": 1.0, "dt": 1.0}, ErrorCode.BAD_FIELD),
        ({"step": 1.0, "t": 1.0, "dt": 1.0}, ErrorCode.BAD_FIELD),
    ]:
        frames = encode("STEP", 0, fields, {"x": x, "v": x}, validate=False)
        assert _code(frames).code == code, fields
    setup3d = _example_fields(schema.MESSAGES["SETUP"]) | {"dim": 3}
    frames = encode("SETUP", 0, setup3d, _example_arrays(schema.MESSAGES["SETUP"]), validate=False)
    assert "allowed: [2]" in _code(frames).message


def test_size_limit_counts_every_frame_and_keeps_seq():
    a = np.zeros(200_000)
    frames = encode("SNAPSHOT_DATA", 4, {"index": 0, "t": 0.0, "files": []}, {"pad": a})
    err = _code(frames, limit=1 << 20)
    assert err.code == ErrorCode.TOO_LARGE and err.seq == 4


def test_unknown_header_keys_fields_and_arrays_are_ignored():
    h = _h(
        type="BYE",
        fields={"reason": "done", "future": 1},
        colour="red",
        arrays=[{"name": "later", "dtype": "<f8", "shape": [1]}],
    )
    msg = decode([msgpack.packb(h), np.ones(1).tobytes()], BIG)
    assert msg["reason"] == "done" and "later" in msg.arrays


def test_encode_validates_outgoing_messages():
    with pytest.raises(ProtocolError, match="'reason' is missing"):
        encode("BYE", 0, {})
    with pytest.raises(ValueError, match="unknown message type"):
        encode("NOPE", 0)


def test_a_known_layout_still_gets_every_check():
    """After a layout passed once (its array checks are then skipped), each violation that
    does not change the layout is still caught, with the same code, field and seq."""
    x = np.zeros((4, 2))
    ok = {"step": 1, "t": 1.0, "dt": 1.0}
    decode(encode("STEP", 0, ok, {"x": x, "v": x}), BIG)  # the layout is now known
    for fields, field in [
        ({"step": 1, "t": float("inf"), "dt": 1.0}, "t"),
        ({"step": True, "t": 1.0, "dt": 1.0}, "step"),
        ({"t": 1.0, "dt": 1.0}, "step"),
        ({"step": 1, "t": 1.0, "dt": 0.0}, "dt"),
    ]:
        err = _code(encode("STEP", 3, fields, {"x": x, "v": x}, validate=False))
        assert (err.code, err.field, err.seq) == (
            ErrorCode.BAD_FIELD if fields.get("step") is not None else ErrorCode.MISSING_FIELD,
            field,
            3,
        )
    frames = encode("STEP", 5, ok, {"x": x, "v": x})
    short = [frames[0], frames[1], bytes(frames[2])[:-8]]  # same header, a short frame
    err = _code(short)
    assert (err.code, err.field, err.seq) == (ErrorCode.BAD_SHAPE, "v", 5)
    err = _code(frames, limit=len(frames[0]) + 100)
    assert (err.code, err.seq) == (ErrorCode.TOO_LARGE, 5)
    assert _code(frames[:2]).code == ErrorCode.BAD_FRAME  # a frame missing
    # a shape [True, 2] equals (1, 2) as a tuple: it must not pass as the known [1, 2]
    one = np.zeros((1, 2))
    decode(encode("STEP", 0, ok, {"x": one, "v": one}), BIG)
    h = msgpack.unpackb(encode("STEP", 0, ok, {"x": one, "v": one})[0])
    h["arrays"][0]["shape"] = [True, 2]
    err = _code([msgpack.packb(h), one.tobytes(), one.tobytes()])
    assert (err.code, err.field) == (ErrorCode.BAD_SHAPE, "x")
    h["arrays"][0]["shape"] = [1, 2]
    h["version"] = [2, 0]
    assert (
        _code([msgpack.packb(h), one.tobytes(), one.tobytes()]).code == ErrorCode.VERSION_MISMATCH
    )
    # an array's name or dtype that is not a string (a list would not even hash) is a
    # protocol error, not a TypeError
    h["version"] = [1, 0]
    for key in ("name", "dtype"):
        for bad in (["x"], {"x": 1}):
            h2 = dict(h, arrays=[dict(a) for a in h["arrays"]])
            h2["arrays"][0][key] = bad
            err = _code([msgpack.packb(h2), one.tobytes(), one.tobytes()])
            # 1.1: a present key of the wrong type gets that key's own code (SPEC 4.7, 17)
            want = ErrorCode.BAD_FIELD if key == "name" else ErrorCode.BAD_DTYPE
            assert err.code == want and err.seq == 0


def test_encode_checks_a_known_layout_again_after_an_unchecked_one():
    x = np.zeros((3, 2))
    encode("STEP", 0, {"step": 1, "t": 1.0, "dt": 1.0}, {"x": x, "v": x}, validate=False)
    with pytest.raises(ProtocolError, match="'t' is nan"):
        encode("STEP", 0, {"step": 1, "t": float("nan"), "dt": 1.0}, {"x": x, "v": x})
    bad = {"x": x.astype("<f4"), "v": x}
    encode("STEP", 0, {"step": 1, "t": 1.0, "dt": 1.0}, bad, validate=False)
    with pytest.raises(ProtocolError, match="dtype <f4"):
        encode("STEP", 0, {"step": 1, "t": 1.0, "dt": 1.0}, bad)


@pytest.mark.parametrize("mtype", ["HELLO", "WELCOME"])
def test_timeout_ms_has_a_maximum(mtype):
    """timeout_ms is at most MAX_TIMEOUT_MS (a C int of ms, what ZeroMQ's heartbeat options
    hold): above it, BAD_FIELD naming the field; at it, accepted."""
    spec = schema.message_spec(mtype)
    fields = _example_fields(spec)
    fields["timeout_ms"] = schema.MAX_TIMEOUT_MS
    decode(encode(mtype, 0, fields, re=0 if mtype == "WELCOME" else None), BIG)
    for bad in (schema.MAX_TIMEOUT_MS + 1, 2**64 - 1):
        fields["timeout_ms"] = bad
        frames = encode(mtype, 0, fields, validate=False)
        err = _code(frames)
        assert (err.code, err.field) == (ErrorCode.BAD_FIELD, "timeout_ms")
        assert f"<= {schema.MAX_TIMEOUT_MS}" in err.message


# -- FSIC 1.1: the points SPEC.md section 20 settles in the decoder ---------------------------


def _pairs_map(pairs) -> bytes:
    """A MessagePack map of exactly ``pairs`` (a dict cannot hold a key twice)."""
    p = msgpack.Packer(use_bin_type=True)
    return p.pack_map_header(len(pairs)) + b"".join(p.pack(k) + p.pack(v) for k, v in pairs)


def test_a_key_twice_is_bad_frame_at_any_depth():
    head = list(_h().items())
    assert decode([_pairs_map(head)], BIG).type == "HEARTBEAT"
    err = _code([_pairs_map([*head, ("seq", 0)])])
    assert err.code == ErrorCode.BAD_FRAME and "'seq' twice" in err.message
    p = msgpack.Packer(use_bin_type=True)
    fields = _pairs_map([("reason", "a"), ("reason", "b")])  # a dict would keep one silently
    frame = p.pack_map_header(5) + b"".join(
        p.pack(k) + p.pack(v) for k, v in _h(type="BYE").items()
    )
    err = _code([frame + p.pack("fields") + fields])
    assert err.code == ErrorCode.BAD_FRAME and "'reason' twice" in err.message


@pytest.mark.parametrize("fields", [{b"reason": "x"}, {"reason": "x", "info": {b"k": 1}}])
def test_a_bin_key_is_bad_frame_at_any_depth(fields):
    err = _code([msgpack.packb(_h(type="BYE", fields=fields), use_bin_type=True)])
    assert err.code == ErrorCode.BAD_FRAME and "bin" in err.message
    # a bin value (not a key) is data: the header decodes up to the field check
    ok = _h(type="BYE", fields={"reason": "x", "blob": b"\xc4\x01"})
    assert decode([msgpack.packb(ok, use_bin_type=True)], BIG).type == "BYE"


@pytest.mark.parametrize("key", ["fields", "arrays"])
def test_nil_fields_or_arrays_is_bad_field(key):
    err = _code([msgpack.packb(_h(**{key: None}))])
    assert (err.code, err.field, err.seq) == (ErrorCode.BAD_FIELD, key, 0)
    assert decode([msgpack.packb(_h(re=None))], BIG).re is None  # re nil is absent


@pytest.mark.parametrize(
    "change, code, field",
    [
        ({"name": None}, ErrorCode.MISSING_FIELD, "arrays"),
        ({"name": ""}, ErrorCode.BAD_FIELD, "arrays"),
        ({"dtype": None}, ErrorCode.MISSING_FIELD, "x"),
        ({"dtype": 8}, ErrorCode.BAD_DTYPE, "x"),
        ({"shape": None}, ErrorCode.MISSING_FIELD, "x"),
        ({"shape": "4,2"}, ErrorCode.BAD_SHAPE, "x"),
    ],
)
def test_descriptor_codes_are_even(change, code, field):
    one = np.zeros((1, 2))
    d = {"name": "x", "dtype": "<f8", "shape": [1, 2]}
    for k, v in change.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    h = _h(arrays=[d])
    err = _code([msgpack.packb(h), one.tobytes()])
    assert (err.code, err.field) == (code, field), err.message
