"""The lock-step fast path (protocol/fastpath.py, Channel._fast_wait): the same bytes, the same
messages and the same errors as the full encoder and decoder, and the channel's lock-step
wait still sees a lost connection."""

from __future__ import annotations

import math
import time

import msgpack
import numpy as np
import pytest

from protocol import codec, fastpath
from protocol.codec import decode, encode
from protocol.errors import PeerGone, ProtocolError
from protocol.schema import VERSION, ErrorCode
from protocol.transport import ServerSocket, WorkerSocket

LIMIT = 1 << 30
X = np.arange(20.0).reshape(10, 2)


def _step(seq: int, step: int, t: float, **extra) -> list:
    frames = encode("STEP", seq, {"step": step, "t": t, "dt": 1e-3, **extra}, {"x": X, "v": X})
    return [bytes(f) for f in frames]


def _full(frames):
    """What the full decoder makes of ``frames`` (the cached paths switched off)."""
    saved = codec._decode_known
    codec._decode_known = lambda *a: None
    try:
        return decode(frames, LIMIT)
    finally:
        codec._decode_known = saved


def _same(a, b) -> None:
    assert (a.type, a.seq, a.re, a.version, a.fields, a.header) == (
        b.type,
        b.seq,
        b.re,
        b.version,
        b.fields,
        b.header,
    )
    assert a.arrays.keys() == b.arrays.keys()
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k])
        assert a.arrays[k].dtype == b.arrays[k].dtype and not a.arrays[k].flags.writeable


@pytest.fixture(autouse=True)
def _fresh_caches():
    fastpath._TEMPLATES.clear()
    codec._RECEIVED_LAYOUTS.clear()
    codec._SENT_LAYOUTS.clear()
    yield
    fastpath._TEMPLATES.clear()


@pytest.mark.parametrize("re", [None, 0, 5, 300, 70_000])
@pytest.mark.parametrize("seq", [0, 127, 128, 255, 256, 65_536, 2**40])
def test_encoded_headers_are_msgpacks_bytes(seq, re):
    fields = {"step": 3, "t": 0.1, "wall_wait_s": 1e-3}
    for _ in range(2):  # the second time from the cached pieces
        header = encode("FORCES", seq, fields, {"f": X}, re=re)[0]
        want = {
            "proto": "FSIC",
            "version": list(VERSION),
            "type": "FORCES",
            "seq": seq,
            "fields": fields,
            "arrays": [{"name": "f", "dtype": "<f8", "shape": [10, 2]}],
        }
        if re is not None:
            want["re"] = re
        assert header == msgpack.packb(want, use_bin_type=True)


def test_a_header_that_differs_only_in_its_numbers_decodes_from_the_template():
    for k in range(1, 4):  # the layout, then the template, are learnt
        decode(_step(k, k, k * 1e-3), LIMIT)
    assert fastpath._TEMPLATES, "no template learnt"
    hits = []
    match = fastpath.match

    def counting(raw, major):
        got = match(raw, major)
        hits.append(got is not None)
        return got

    fastpath.match = counting
    try:
        for seq, step, t in [(4, 4, 4e-3), (9, 100, -2.5), (120, 7, 1e300)]:
            frames = _step(seq, step, t)
            _same(decode(frames, LIMIT), _full(frames))
    finally:
        fastpath.match = match
    assert hits == [True, True, True]


@pytest.mark.parametrize(
    "change",
    [
        {"seq": 128},  # a wider integer: not a match, the full decoder
        {"step": 200},
        {"t": 1},  # an int where the template had a float
        {"linearization": True},  # a field more
    ],
)
def test_a_header_that_differs_otherwise_takes_the_full_decoder(change):
    for k in range(1, 4):
        decode(_step(k, k, k * 1e-3), LIMIT)
    seq = change.pop("seq", 4)
    step = change.pop("step", 4)
    t = change.pop("t", 4e-3)
    raw = _step(seq, step, t, **change)
    assert fastpath.match(raw[0], VERSION[0]) is None
    _same(decode(raw, LIMIT), _full(raw))


def _patched(frames: list, path: tuple, value) -> list:
    """``frames`` with one header value replaced, packed as a peer's msgpack would."""
    h = msgpack.unpackb(frames[0])
    d = h
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return [msgpack.packb(h, use_bin_type=True), *frames[1:]]


@pytest.mark.parametrize(
    "path, value, code, field",
    [
        (("fields", "t"), math.nan, ErrorCode.BAD_FIELD, "t"),
        (("fields", "t"), math.inf, ErrorCode.BAD_FIELD, "t"),
        (("fields", "dt"), -1e-3, ErrorCode.BAD_FIELD, "dt"),
        (("fields", "dt"), 0.0, ErrorCode.BAD_FIELD, "dt"),
        (("fields", "step"), 0, ErrorCode.BAD_FIELD, "step"),
        (("fields", "step"), -1, ErrorCode.BAD_FIELD, "step"),
        (("seq",), -1, ErrorCode.BAD_FIELD, "seq"),
    ],
)
def test_a_bad_number_in_a_matching_header_gets_the_full_decoders_error(path, value, code, field):
    """The template's numbers are checked as the full decoder checks them: a value it refuses
    is not a match, and the full decoder's error (code, field, message) is what comes out."""
    for k in range(1, 4):
        decode(_step(k, k, k * 1e-3), LIMIT)
    good = _step(5, 5, 5e-3)
    bad = _patched(good, path, value)
    if path == ("fields", "step") and value == 0:  # the same width as the template's 5
        assert len(bad[0]) == len(good[0])
    with pytest.raises(ProtocolError) as fast:
        decode(bad, LIMIT)
    with pytest.raises(ProtocolError) as full:
        _full(bad)
    assert (fast.value.code, fast.value.field, fast.value.message, fast.value.seq) == (
        full.value.code,
        full.value.field,
        full.value.message,
        full.value.seq,
    )
    assert (fast.value.code, fast.value.field) == (code, field)


def test_a_matching_header_with_frames_of_the_wrong_size_gets_the_full_decoders_error():
    for k in range(1, 4):
        decode(_step(k, k, k * 1e-3), LIMIT)
    frames = _step(5, 5, 5e-3)
    for bad in ([frames[0], frames[1][:-8], frames[2]], frames[:2], [*frames, b""]):
        with pytest.raises(ProtocolError) as fast:
            decode(bad, LIMIT)
        with pytest.raises(ProtocolError) as full:
            _full(bad)
        assert (fast.value.code, fast.value.field, fast.value.message) == (
            full.value.code,
            full.value.field,
            full.value.message,
        )


def test_a_template_is_not_used_under_another_major_version_or_a_smaller_limit():
    for k in range(1, 4):
        decode(_step(k, k, k * 1e-3), LIMIT)
    frames = _step(5, 5, 5e-3)
    with pytest.raises(ProtocolError) as ei:
        decode(frames, LIMIT, expect_major=VERSION[0] + 1)
    assert ei.value.code == ErrorCode.VERSION_MISMATCH
    with pytest.raises(ProtocolError) as ei:
        decode(frames, 200)
    assert ei.value.code == ErrorCode.TOO_LARGE


def test_decoded_fields_are_not_shared_between_messages():
    for k in range(1, 4):
        decode(_step(k, k, k * 1e-3), LIMIT)
    a = decode(_step(4, 4, 4e-3), LIMIT)
    a.fields["t"] = "changed"
    b = decode(_step(5, 5, 5e-3), LIMIT)
    assert b["t"] == 5e-3 and b.header["fields"] is b.fields and b.header["seq"] == 5


def test_the_lock_step_wait_still_sees_a_lost_connection():
    """The blocking receive of the lock-step wait does not watch the monitor; the poll after
    it does: a worker whose server vanishes mid-wait gets PeerGone within a second."""
    srv = ServerSocket("tcp://127.0.0.1:*")
    wrk = WorkerSocket(srv.endpoint)
    wch = wrk.channel()
    hello = {"name": "t", "capabilities": [], "heartbeat_ms": 1000, "timeout_ms": 30000}
    wch.send("HELLO", {**hello, "max_message_bytes": 1 << 20})
    ident, _ = srv.wait_first(5)
    sch = srv.channel(ident)
    sch.recv_seq = 1
    try:
        for ch in (sch, wch):
            ch.negotiated((1, 0), 1000, 30000, 1 << 20)
        x = np.zeros((3, 2))
        for step in (1, 2, 3):  # lock-step: every reply through the fast wait
            sch.send("STEP", {"step": step, "t": 1.0 * step, "dt": 1.0}, {"x": x, "v": x})
            assert wch.recv(5).type == "STEP"
            wch.send("FORCES", {"step": step, "t": 1.0 * step}, {"f": x})
            assert sch.recv(5).type == "FORCES"
        assert wch._rcvtimeo_set and sch._rcvtimeo_set
        sch.close()
        srv.close()
        t0 = time.monotonic()
        with pytest.raises(PeerGone):
            wch.recv(10)
        assert time.monotonic() - t0 < 5
    finally:
        wch.close()
        wrk.close()


def test_a_negative_seq_in_a_signed_slot_gets_the_full_decoders_error():
    """A peer's encoder may write seq as a signed int8 (0xd0): a template learnt from such a
    header reads -1 from the same slot, which is refused as the full decoder refuses it."""

    def signed(seq: int) -> list:
        frames = _step(1, 1, 1e-3)
        int8 = b"\xa3seq\xd0" + seq.to_bytes(1, "big", signed=True)
        raw = frames[0].replace(b"\xa3seq\x01", int8)
        return [raw, *frames[1:]]

    for _ in range(3):
        assert decode(signed(5), LIMIT).seq == 5
    assert fastpath.match(signed(6)[0], VERSION[0]) is not None
    with pytest.raises(ProtocolError) as fast:
        decode(signed(-1), LIMIT)
    with pytest.raises(ProtocolError) as full:
        _full(signed(-1))
    assert (fast.value.code, fast.value.field, fast.value.message) == (
        full.value.code,
        full.value.field,
        full.value.message,
    )
    assert fast.value.field == "seq"


def test_changing_the_message_a_template_was_learnt_from_changes_no_later_message():
    msgs = [decode(_step(k, k, k * 1e-3), LIMIT) for k in range(1, 4)]
    for m in msgs:  # whichever of them the template was learnt from
        m.fields["dt"] = 99.0
        m.fields["extra"] = "x"
    later = decode(_step(4, 4, 4e-3), LIMIT)
    assert later.fields == {"step": 4, "t": 4e-3, "dt": 1e-3}
