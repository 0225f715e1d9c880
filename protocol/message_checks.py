"""The schema checks of a message's fields and array descriptors, shared by
:func:`protocol.codec.encode` and :func:`protocol.codec.decode`: each field's type, items and
range (:func:`check_fields`), each array's dtype and shape, with the shape symbols (N, M, ...)
equal across the arrays of one message (:func:`check_arrays`). A failure raises
:class:`~protocol.errors.ProtocolError` naming the field, with the code SPEC.md gives it."""

from __future__ import annotations

import math
from collections.abc import Mapping

from .errors import ProtocolError
from .schema import FIELD_TYPES, ErrorCode, Field


def short(v, n: int = 120) -> str:
    """``repr(v)``, cut to about ``n`` characters: error messages echo a peer's values, which
    may be as long as the header frame."""
    r = repr(v)
    return r if len(r) <= n else f"{r[:n]}... ({len(r)} characters)"


_EXACT = {"int": int, "str": str, "bool": bool, "map": dict, "list": list}


def _type_ok(f: Field, v) -> bool:
    tv = type(v)  # the common cases first: a value of exactly the field's type
    if f.type == "float":
        if tv is float or tv is int:
            return math.isfinite(v)
    elif tv is _EXACT.get(f.type) and f.items is None:
        return True
    if isinstance(v, bool) and f.type != "bool":
        return False
    if not isinstance(v, FIELD_TYPES[f.type]):
        return False
    if f.type == "float" and not math.isfinite(v):
        return False
    if f.type == "version":
        return _is_version(v)
    if f.items is not None:
        check = _ITEM_CHECKS[f.items]
        return all(check(x) for x in v)
    return True


def _is_version(v) -> bool:
    return (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v)
    )


_ITEM_CHECKS = {
    "str": lambda x: isinstance(x, str),
    "map": lambda x: isinstance(x, dict),
    "version": _is_version,
}


def check_fields(spec, fields: Mapping, outgoing: bool = False) -> None:
    for f in spec.fields:
        if f.name not in fields:
            if f.required:
                raise ProtocolError(
                    f"{spec.type} field '{f.name}' is missing",
                    ErrorCode.MISSING_FIELD,
                    field=f.name,
                )
            continue
        check_field(spec.type, f, fields[f.name])


def check_field(mtype: str, f: Field, v) -> None:
    """One present field ``f`` of a message of type ``mtype`` with the value ``v``."""
    if not _type_ok(f, v):
        what = "a finite number" if f.type == "float" else f"of type {f.type}"
        if f.items is not None and isinstance(v, list):
            what = f"a list of {f.items}"
        raise ProtocolError(
            f"{mtype} field '{f.name}' is {short(v)}, expected {what}",
            ErrorCode.BAD_FIELD,
            field=f.name,
        )
    if f.minimum is not None and (v <= f.minimum if f.exclusive else v < f.minimum):
        raise ProtocolError(
            f"{mtype} field '{f.name}' is {short(v)}, must be "
            f"{'>' if f.exclusive else '>='} {f.minimum}",
            ErrorCode.BAD_FIELD,
            field=f.name,
        )
    if f.maximum is not None and v > f.maximum:
        raise ProtocolError(
            f"{mtype} field '{f.name}' is {short(v)}, must be <= {f.maximum}",
            ErrorCode.BAD_FIELD,
            field=f.name,
        )
    if f.choices is not None and v not in f.choices:
        raise ProtocolError(
            f"{mtype} field '{f.name}' is {short(v)}, allowed: {list(f.choices)}",
            ErrorCode.BAD_FIELD,
            field=f.name,
        )


def check_arrays(spec, arrays: Mapping[str, tuple[str, tuple]]) -> None:
    symbols: dict[str, tuple[int, str]] = {}
    for a in spec.arrays:
        if a.name not in arrays:
            if a.required:
                raise ProtocolError(
                    f"{spec.type} array '{a.name}' is missing",
                    ErrorCode.MISSING_FIELD,
                    field=a.name,
                )
            continue
        dtype, shape = arrays[a.name]
        if dtype not in a.dtypes:
            raise ProtocolError(
                f"{spec.type} array '{a.name}' has dtype {dtype}; allowed: {', '.join(a.dtypes)}",
                ErrorCode.BAD_DTYPE,
                field=a.name,
            )
        if len(shape) != len(a.shape):
            raise ProtocolError(
                f"{spec.type} array '{a.name}' has shape {list(shape)}, expected "
                f"[{', '.join(map(str, a.shape))}]",
                ErrorCode.BAD_SHAPE,
                field=a.name,
            )
        for n, s in zip(shape, a.shape, strict=True):
            if isinstance(s, int):
                if n != s:
                    raise ProtocolError(
                        f"{spec.type} array '{a.name}' has shape {list(shape)}, expected "
                        f"[{', '.join(map(str, a.shape))}]",
                        ErrorCode.BAD_SHAPE,
                        field=a.name,
                    )
            elif s in symbols and symbols[s][0] != n:
                raise ProtocolError(
                    f"{spec.type} array '{a.name}' has {s} = {n} but array "
                    f"'{symbols[s][1]}' has {s} = {symbols[s][0]}",
                    ErrorCode.BAD_SHAPE,
                    field=a.name,
                )
            else:
                symbols.setdefault(s, (n, a.name))
