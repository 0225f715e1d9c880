"""A small declarative schema for case files: validation with errors that name the field, the
value and what is allowed, defaults filled in, and the documentation generated from the same
definitions (``python -m mbs_server.schema`` writes docs/case-schema.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class CaseError(ValueError):
    """A case file is invalid. ``str`` names the field path, the value and what is allowed."""


_MISSING = object()


@dataclass
class Key:
    """One key of a map. ``type``: float, int, bool, str, vector (list of 2 floats), points
    (list of [x, y]), map (free-form), or a :class:`Map` / :class:`ListOf` / :class:`OneOf`."""

    type: Any
    doc: str = ""
    unit: str = "-"
    default: Any = _MISSING
    minimum: float | None = None
    maximum: float | None = None
    exclusive: bool = False  # minimum exclusive
    choices: tuple | None = None
    max_items: int | None = None  # the most points a ``points`` key may hold

    @property
    def required(self) -> bool:
        return self.default is _MISSING


@dataclass
class Map:
    keys: dict[str, Key]
    doc: str = ""
    name: str = ""


@dataclass
class ListOf:
    item: Any
    min_items: int = 0
    max_items: int | None = None


@dataclass
class OneOf:
    """A map whose ``type`` key selects one of several maps."""

    variants: dict[str, Map]
    tag: str = "type"


@dataclass
class _Ctx:
    errors: list[str] = field(default_factory=list)


def _fmt(v) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def validate(spec: Map, data: Any, path: str = "") -> dict:
    """Return ``data`` with defaults filled in; raise CaseError naming every problem."""
    ctx = _Ctx()
    out = _check_map(spec, data, path, ctx)
    if ctx.errors:
        raise CaseError(
            "; ".join(ctx.errors)
            if len(ctx.errors) < 2
            else f"{len(ctx.errors)} problems:\n  " + "\n  ".join(ctx.errors)
        )
    return out


def _check_map(spec: Map, data, path, ctx) -> dict:
    where = path or "case"
    if not isinstance(data, dict):
        ctx.errors.append(f"{where}: {_fmt(data)} is not allowed: expected a map")
        return {}
    out = {}
    for k in data:
        if k not in spec.keys:
            close = [n for n in spec.keys if n.lower() == str(k).lower()]
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            ctx.errors.append(
                f"{_join(path, k)}: unknown key{hint}; allowed: {', '.join(spec.keys)}"
            )
    for name, key in spec.keys.items():
        p = _join(path, name)
        if name not in data or data[name] is None and key.default is None:
            if key.required:
                ctx.errors.append(f"{p}: missing (required{_unit(key)})")
            else:
                out[name] = _default(key)
            continue
        out[name] = _check_value(key, data[name], p, ctx)
    return out


def _default(key: Key):
    d = key.default
    if isinstance(key.type, Map) and d is not None:
        return validate(key.type, d if isinstance(d, dict) else {})
    return d


def _join(path: str, name) -> str:
    if isinstance(name, int):
        return f"{path}[{name}]"
    return f"{path}.{name}" if path else str(name)


def _unit(key: Key) -> str:
    return f", in {key.unit}" if key.unit not in ("-", "") else ""


def _check_value(key: Key, v, p, ctx):
    t = key.type
    if isinstance(t, Map):
        return _check_map(t, v, p, ctx)
    if isinstance(t, ListOf):
        if not isinstance(v, list):
            ctx.errors.append(f"{p}: {_fmt(v)} is not allowed: expected a list")
            return []
        if len(v) < t.min_items:
            ctx.errors.append(f"{p}: needs at least {t.min_items} entries, has {len(v)}")
        if t.max_items is not None and len(v) > t.max_items:
            ctx.errors.append(f"{p}: {len(v)} entries exceed the limit of {t.max_items}")
            return []
        return [_check_value(Key(t.item), x, _join(p, i), ctx) for i, x in enumerate(v)]
    if isinstance(t, OneOf):
        if not isinstance(v, dict) or t.tag not in v:
            ctx.errors.append(f"{p}: expected a map with '{t.tag}': one of {', '.join(t.variants)}")
            return {}
        if v[t.tag] not in t.variants:
            ctx.errors.append(
                f"{p}.{t.tag}: {_fmt(v[t.tag])} is not allowed: one of {', '.join(t.variants)}"
            )
            return {}
        rest = {k: x for k, x in v.items() if k != t.tag}
        out = _check_map(t.variants[v[t.tag]], rest, p, ctx)
        out[t.tag] = v[t.tag]
        return out
    if t in _NUMERIC and _non_finite(v):
        ctx.errors.append(f"{p}: {_fmt(v)} is not allowed: not finite ({_NOT_FINITE}){_unit(key)}")
        return v
    if key.max_items is not None and isinstance(v, list) and len(v) > key.max_items:
        ctx.errors.append(f"{p}: {len(v)} entries exceed the limit of {key.max_items}")
        return v
    ok, val, what = _scalar(t, v)
    if not ok:
        ctx.errors.append(f"{p}: {_fmt(v)} is not allowed: expected {what}{_unit(key)}")
        return v
    if key.choices is not None and val not in key.choices:
        ctx.errors.append(
            f"{p}: {_fmt(v)} is not allowed: one of {', '.join(map(str, key.choices))}"
        )
    if key.minimum is not None and isinstance(val, int | float):
        bad = val <= key.minimum if key.exclusive else val < key.minimum
        if bad:
            op = ">" if key.exclusive else ">="
            ctx.errors.append(
                f"{p}: {_fmt(v)} is not allowed: must be {op} {key.minimum}{_unit(key)}"
            )
    if key.maximum is not None and isinstance(val, int | float) and val > key.maximum:
        ctx.errors.append(f"{p}: {_fmt(v)} is not allowed: must be <= {key.maximum}{_unit(key)}")
    return val


#: the schema types made of numbers, whose values must be finite
_NUMERIC = ("float", "float_or_auto", "vector", "points")
_NOT_FINITE = "NaN, infinite, or beyond the largest double, 1.8e308"


def _non_finite(v, depth: int = 0) -> bool:
    """True where ``v``, or a number in its lists (two levels deep), is NaN or infinite."""
    if isinstance(v, float):
        return not math.isfinite(v)
    if isinstance(v, list) and depth < 2:
        return any(_non_finite(x, depth + 1) for x in v)
    return False


def _is_num(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _scalar(t, v):
    if t == "float":
        return _is_num(v), float(v) if _is_num(v) else v, "a finite number"
    if t == "int":
        ok = isinstance(v, int) and not isinstance(v, bool)
        return ok, v, "an integer"
    if t == "bool":
        return isinstance(v, bool), v, "true or false"
    if t == "str":
        return isinstance(v, str), v, "a string"
    if t == "vector":
        ok = isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)
        return ok, [float(x) for x in v] if ok else v, "[x, y]"
    if t == "points":
        ok = (
            isinstance(v, list)
            and len(v) >= 2
            and all(isinstance(p, list) and len(p) == 2 and all(_is_num(x) for x in p) for p in v)
        )
        return ok, [[float(a), float(b)] for a, b in v] if ok else v, "a list of [x, y] (>= 2)"
    if t == "map":
        return isinstance(v, dict), v, "a map"
    if t == "float_or_auto":
        if v == "auto":
            return True, v, ""
        return _is_num(v), float(v) if _is_num(v) else v, "a finite number or 'auto'"
    raise TypeError(f"unknown schema type {t!r}")


# --------------------------------------------------------------------------------------------
# documentation
# --------------------------------------------------------------------------------------------


def _type_name(t) -> str:
    if isinstance(t, Map):
        return "map"
    if isinstance(t, ListOf):
        return f"list of {_type_name(t.item)}"
    if isinstance(t, OneOf):
        return f"map by `{t.tag}`"
    return {"float_or_auto": "float or `auto`"}.get(t, t)


def to_markdown(spec: Map, title: str) -> str:
    out = [f"# {title}", "", spec.doc, ""]
    sections: list[tuple[str, Map]] = []

    def table(m: Map, path: str):
        rows = ["| key | type | unit | default | description |", "|---|---|---|---|---|"]
        for name, k in m.keys.items():
            d = "required" if k.required else f"`{k.default}`"
            extra = []
            if k.minimum is not None:
                extra.append(f"{'>' if k.exclusive else '>='} {k.minimum}")
            if k.maximum is not None:
                extra.append(f"<= {k.maximum}")
            if k.choices:
                extra.append("one of " + ", ".join(f"`{c}`" for c in k.choices))
            items = k.max_items if k.max_items is not None else getattr(k.type, "max_items", None)
            if items is not None:
                extra.append(f"at most {items} entries")
            desc = k.doc + (f" ({'; '.join(extra)})" if extra else "")
            rows.append(f"| `{name}` | {_type_name(k.type)} | {k.unit} | {d} | {desc} |")
            sub = k.type.item if isinstance(k.type, ListOf) else k.type
            if isinstance(sub, Map):
                sections.append((f"{path}.{name}" if path else name, sub))
            elif isinstance(sub, OneOf):
                for tag, vm in sub.variants.items():
                    sections.append(
                        (f"{path}.{name}" if path else name + f" ({sub.tag}: {tag})", vm)
                    )
        return rows

    out += table(spec, "")
    out.append("")
    i = 0
    while i < len(sections):
        path, m = sections[i]
        out += [f"## `{path}`", "", m.doc, ""] if m.doc else [f"## `{path}`", ""]
        out += table(m, path.split(" ")[0])
        out.append("")
        i += 1
    return "\n".join(out).replace("\n\n\n", "\n\n")
