"""Checks of the values in a fluid map (SETUP ``fluid``), shared by the fluid models.

A :class:`FieldChecks` reads one key of a map (a number, an ``[x, y]`` pair, one of a few
names, a list of points) or refuses the keys a model does not know, and raises the error
class it was made with (:class:`protocol.errors.SetupError` for the workers), with a message
naming the key, the value and what is allowed::

    SETUP fluid 'dx' is -2e-06, expected a number > 0 (m)

and the key as the error's ``field``. This module imports no other package of the project:
the error class is given to it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping


class FieldChecks:
    """Value checks that raise ``error(message, field=key)``."""

    def __init__(self, error: type[Exception]):
        self.error = error

    def fail(self, key: str, value, expected: str):
        raise self.error(f"SETUP fluid '{key}' is {value!r}, expected {expected}", field=key)

    def number(self, d: Mapping, key: str, default=None, *, positive=False, nonneg=False, unit=""):
        """``d[key]`` (or ``default``) as a finite float; None when both are None."""
        v = d.get(key, default)
        if v is None:
            return None
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not ok or (positive and v <= 0) or (nonneg and v < 0):
            cond = "> 0" if positive else (">= 0" if nonneg else "finite")
            self.fail(key, v, f"a number {cond}" + (f" ({unit})" if unit else ""))
        return float(v)

    def vector(self, d: Mapping, key: str, default=None, unit=""):
        """``d[key]`` (or ``default``) as a pair of finite floats; None when both are None."""
        v = d.get(key, default)
        if v is None:
            return None
        if not (
            isinstance(v, list | tuple)
            and len(v) == 2
            and all(
                isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                for c in v
            )
        ):
            self.fail(key, v, "[x, y]" + (f" ({unit})" if unit else ""))
        return (float(v[0]), float(v[1]))

    def choice(self, d: Mapping, key: str, choices: tuple[str, ...]) -> str:
        """One of ``choices`` (the first is the default)."""
        value = d.get(key, choices[0])
        if value not in choices:
            self.fail(key, value, " or ".join(f"'{c}'" for c in choices))
        return value

    def points(self, key: str, v, closed_min=2) -> list:
        """A list of at least ``closed_min`` [x, y] points (m)."""
        if not (isinstance(v, list) and len(v) >= closed_min):
            self.fail(key, v, f"a list of at least {closed_min} [x, y] points (m)")
        return [self.vector({key: p}, key, unit="m") for p in v]

    def known_keys(self, d: Mapping, allowed: Iterable[str], where: str, model: str) -> None:
        """Refuse the first key of ``d`` (sorted) that is not in ``allowed``; ``where`` is
        the path of ``d`` in the fluid map ("" at the top, else e.g. ``"domain "``)."""
        allowed = set(allowed)
        unknown = sorted(set(d) - allowed)
        if unknown:
            raise self.error(
                f"SETUP fluid {where}key {unknown[0]!r} is not known to the "
                f"{model} model (known: {', '.join(sorted(allowed))})",
                field=unknown[0],
            )
