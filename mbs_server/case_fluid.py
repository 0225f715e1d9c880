"""The fluid section of a case, checked by the installed fluid model that ``fluid.model``
names (entry-point group ``fsi_cosim.fluid_models``: a module with ``SCHEMA`` and
``parse``), before any worker starts; the model's SetupError told as a case error with its
path in the case; the installed models' tables for docs/case-schema.md."""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from importlib.metadata import entry_points

from protocol.worker_cli import FLUID_MODELS_GROUP as FLUID_MODELS

from .schema import CaseError


def fluid_models() -> dict:
    """The installed fluid models: name (a case's ``fluid.model``) -> entry point, by name."""
    found: dict = {}
    for ep in entry_points(group=FLUID_MODELS):
        found.setdefault(ep.name, ep)
    return dict(sorted(found.items()))


def _fluid_module(name: str, ep):
    """The module of an entry point, with its ``SCHEMA`` and ``parse``; CaseError if broken."""
    try:
        mod = ep.load()
    except Exception as exc:  # a broken plug-in: say which, not a traceback
        raise CaseError(
            f"fluid.model: the installed fluid model {name!r} ({ep.value}) cannot "
            f"be loaded ({type(exc).__name__}: {exc})"
        ) from None
    if not (
        isinstance(getattr(mod, "SCHEMA", None), Mapping) and callable(getattr(mod, "parse", None))
    ):
        raise CaseError(
            f"fluid.model: the installed fluid model {name!r} ({ep.value}) has no "
            "SCHEMA and parse (entry points " + FLUID_MODELS + ")"
        )
    return mod


def check_fluid(fluid: Mapping) -> str | None:
    """Check the fluid section with the installed model named by ``fluid["model"]``.

    Raises CaseError naming the path, the value and what is allowed (``fluid.dx: -2e-06 is not
    allowed: a number > 0 (m)``). Returns a warning line when no such model is installed here
    (the worker checks the section at SETUP), else None."""
    from protocol.errors import SetupError

    name = fluid.get("model")
    models = fluid_models()
    if name not in models:
        close = difflib.get_close_matches(str(name), list(models), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        return (
            f"fluid.model: {name!r} is not installed here{hint}, so the fluid section is "
            f"checked only by the worker (installed: {', '.join(models) or 'none'})"
        )
    mod = _fluid_module(name, models[name])
    try:
        mod.parse(fluid)
    except SetupError as exc:
        raise CaseError(fluid_error(fluid, exc.message, exc.field)) from None
    except Exception as exc:  # the model's check itself failed: name it, no traceback
        raise CaseError(
            f"fluid: the {name} model's check failed on this section ({type(exc).__name__}: {exc})"
        ) from None
    return None


_EXPECTED = re.compile(
    r"SETUP fluid '(?P<key>[^']+)' is (?P<value>.*), expected (?P<what>.*)", re.S
)
_MISSING = re.compile(r"SETUP fluid '(?P<key>[^']+)' is missing ?(?P<rest>.*)", re.S)
_UNKNOWN = re.compile(
    r"SETUP fluid (?:(?P<where>\S+) )?key (?P<key>'[^']*'|\S+) (?P<why>.*?)"
    r" ?\(known: (?P<known>[^)]*)\)",
    re.S,
)
_IS = re.compile(r"SETUP fluid '(?P<key>[^']+)' is (?P<value>[^:{}\[\]]+): (?P<why>.*)", re.S)
_ANY_KEY = re.compile(r"SETUP fluid '(?P<key>[^']+)'")


def fluid_error(fluid: Mapping, message: str, field: str | None = None) -> str:
    """A fluid model's SetupError (``message``, ``field``) as a case error: the path in the
    case (``fluid.walls[1].points[0]``), the value and what is allowed."""
    m = _UNKNOWN.fullmatch(message)
    if m:
        key = m["key"].strip("'")
        where = (m["where"] or "").strip(".")
        path = _locate(fluid, f"{where}.{key}" if where else key, None)
        known = [k.strip() for k in m["known"].split(",") if k.strip()]
        close = difflib.get_close_matches(key, known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        why = m["why"].strip()
        if why and not why.startswith("is not known"):
            hint += f" ({why.removeprefix('and ')})"
        return f"{path}: unknown key{hint}; allowed: {', '.join(known)}"
    m = _EXPECTED.fullmatch(message)
    if m:
        value = m["value"]
        path = _locate(fluid, field or m["key"], value)
        if value == "None" and not _exists(fluid, path):
            return f"{path}: missing (required: {m['what']})"
        shown = value if len(value) <= 60 else value[:57] + "..."
        return f"{path}: {shown} is not allowed: {m['what']}"
    m = _MISSING.fullmatch(message)
    if m:
        return f"{_locate(fluid, field or m['key'], None)}: missing {m['rest']}".rstrip()
    m = _IS.fullmatch(message)
    if m:
        return f"{_locate(fluid, field or m['key'], None)}: {m['value']} is not allowed: {m['why']}"
    m = _ANY_KEY.match(message)
    key = field or (m["key"] if m else None)
    rest = message.removeprefix("SETUP fluid ").removeprefix("SETUP ")
    if key in (None, "fluid"):
        return f"fluid: {rest}"
    return f"{_locate(fluid, key, None)}: {rest}"


def _nodes(node, path: str):
    """Every (path, node) of a fluid map, depth first."""
    yield path, node
    if isinstance(node, Mapping):
        for k, v in node.items():
            yield from _nodes(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _nodes(v, f"{path}[{i}]")


def _locate(fluid: Mapping, dotted: str, value: str | None) -> str:
    """The path in the case of a model's ``field`` (``walls.points``, or a bare ``k`` for
    ``force_field.k``): the nodes whose path, list indices left out, is ``fluid.<dotted>`` or
    ends with it; of several, the one whose repr is ``value``. A value found in one place
    only is taken when no path fits; else ``fluid.<dotted>``."""
    want = f"fluid.{dotted}"
    nodes = list(_nodes(fluid, "fluid"))
    plain = [(p, n, re.sub(r"\[\d+\]", "", p)) for p, n in nodes]
    for found in (
        [(p, n) for p, n, q in plain if q == want],
        [(p, n) for p, n, q in plain if q.endswith("." + dotted)],
    ):
        if found:
            same = [p for p, n in found if value is not None and repr(n) == value]
            return same[0] if same else found[0][0]
    same = [p for p, n in nodes if value is not None and repr(n) == value]
    return same[0] if len(same) == 1 else want


def _exists(fluid: Mapping, path: str) -> bool:
    return any(p == path for p, _ in _nodes(fluid, "fluid"))


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def fluid_markdown() -> str:
    """One table per installed fluid model, from its ``SCHEMA``."""
    models = fluid_models()
    out = [
        "## `fluid`",
        "",
        "The fluid section goes to the worker as SETUP.fluid. `mbs-server validate` and "
        "`mbs-server run` check it with the installed fluid model that `fluid.model` names "
        f"(entry points `{FLUID_MODELS}`: a module with `SCHEMA` and `parse`) before "
        "anything starts; unknown keys are errors. A model not installed here is checked by "
        "its worker only (validate warns). Installed: " + ", ".join(f"`{n}`" for n in models) + ".",
        "",
    ]
    for name, ep in models.items():
        mod = _fluid_module(name, ep)
        out += [
            f"## `fluid (model: {name})`",
            "",
            f"From `{ep.value}`.",
            "",
            "| key | unit | default | description |",
            "|---|---|---|---|",
        ]
        for key, (unit, default, doc) in mod.SCHEMA.items():
            d = "required" if default == "required" else f"`{_cell(default)}`"
            out.append(f"| `{key}` | {_cell(unit)} | {d} | {_cell(doc)} |")
        out.append("")
    return "\n".join(out)
