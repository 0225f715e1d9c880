"""Mutations of valid protocol messages for the wire fuzzer (benchmarks/fuzz_wire.py): a
frame list in, a frame list out, with one of: a field removed, added or replaced by an
interesting value (boundary numbers, wrong types, huge and empty containers), a message type
changed, frames dropped, duplicated, truncated or bit-flipped.
"""

from __future__ import annotations

import copy
import math
import random

import msgpack

from protocol import schema

INTERESTING = [
    0,
    1,
    -1,
    2,
    5,
    10,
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
    True,
    False,
    None,
    0.0,
    -0.0,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
    1e-300,
    "",
    "x",
    "FSIC",
    "HELLO",
    "WELCOME",
    "STEP",
    "FORCES",
    "ERROR",
    "BYE",
    "<f8",
    "<i4",
    "|b1",
    ">f8",
    "\u00e9\u4e2d",
    "x" * 300,
    b"",
    b"\x00\xff",
    [],
    {},
    [1, 0],
    [2, 0],
    [1],
    [[1, 0]],
    [1, 0, 0],
    ["linearization"],
    {"a": 1},
    {"": None},
    [None],
    [[[[[]]]]],
]
SHAPES = [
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
    [None],
    [1, 1, 1, 1, 1],
    [0] * 5,
    [],
    [0],
    [1],
    [3, 2],
    [4, 2],
    [2**31],
    [0, 1 << 27],
    [0, (1 << 27) + 1],
    "shape",
    {"a": 1},
    None,
]
MTYPES = list(schema.MESSAGES) + ["NOPE", ""]


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


def _value(rng: random.Random):
    r = rng.random()
    if r < 0.6:
        return copy.deepcopy(rng.choice(INTERESTING))
    if r < 0.8:
        return rng.randint(-(2**63), 2**64 - 1)
    if r < 0.9:
        return rng.uniform(-1e6, 1e6)
    return [_value(rng) for _ in range(rng.randint(0, 3))]


def mutate(frames: list, rng: random.Random) -> list:
    """One to three mutations of a valid message (header values, descriptors, frames, bytes)."""
    frames = [bytes(f) for f in frames]
    header = msgpack.unpackb(frames[0], raw=False)
    for _ in range(rng.randint(1, 3)):
        op = rng.choice(
            [
                "set",
                "set",
                "shape",
                "shape",
                "dtype",
                "delete",
                "add",
                "type",
                "seq",
                "frames",
                "frames",
            ]
        )
        paths = [p for p in _paths(header) if p]
        arrays = header.get("arrays") if isinstance(header.get("arrays"), list) else []
        if op == "set" and paths:
            p = rng.choice(paths)
            _get(header, p[:-1])[p[-1]] = _value(rng)
        elif op in ("shape", "dtype") and arrays:
            i = rng.randrange(len(arrays))
            if isinstance(arrays[i], dict):
                if op == "shape":
                    arrays[i]["shape"] = copy.deepcopy(rng.choice(SHAPES))
                    if i + 1 < len(frames) and rng.random() < 0.5:
                        frames[i + 1] = b""  # what a shape with a 0 in it needs
                else:
                    arrays[i]["dtype"] = rng.choice([*schema.DTYPES, "<c8", 4, None])
        elif op == "shape":  # a message without arrays gets one
            header["arrays"] = [
                {
                    "name": "pad",
                    "dtype": rng.choice(schema.DTYPES),
                    "shape": copy.deepcopy(rng.choice(SHAPES)),
                }
            ]
            frames.append(b"" if rng.random() < 0.7 else bytes(rng.choice([1, 8, 16])))
        elif op == "delete" and paths:
            p = rng.choice(paths)
            del _get(header, p[:-1])[p[-1]]
        elif op == "add":
            where = [p for p in _paths(header) if isinstance(_get(header, p), dict | list)]
            t = _get(header, rng.choice(where))
            if isinstance(t, dict):
                t[rng.choice(["x", "re", "seq", "type", "fields", "arrays", "extra", "f"])] = (
                    _value(rng)
                )
            else:
                t.append(_value(rng))
        elif op == "type":
            header["type"] = rng.choice(MTYPES)
        elif op == "seq":
            header[rng.choice(["seq", "re"])] = (
                _value(rng) if rng.random() < 0.5 else rng.randint(0, 5)
            )
        else:
            i = rng.randint(1, max(1, len(frames)))
            kind = rng.choice(["drop", "add", "grow", "cut", "empty", "flip"])
            if kind == "add" or i >= len(frames):
                frames.insert(i, rng.randbytes(rng.choice([0, 1, 8, 16, 64])))
            elif kind == "drop":
                del frames[i]
            elif kind == "grow":
                frames[i] += rng.randbytes(rng.choice([1, 8]))
            elif kind == "cut":
                frames[i] = frames[i][: rng.randint(0, len(frames[i]))]
            elif kind == "empty":
                frames[i] = b""
            elif frames[i]:
                b = bytearray(frames[i])
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                frames[i] = bytes(b)
    head = msgpack.packb(header, use_bin_type=rng.random() < 0.8)
    r = rng.random()
    if r < 0.1:  # raw damage to the packed header
        b = bytearray(head)
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        head = bytes(b)
    elif r < 0.13:
        head = head[: rng.randint(0, len(head))]
    elif r < 0.15:
        head = rng.randbytes(rng.randint(0, 40))
    return [head, *frames[1:]]
