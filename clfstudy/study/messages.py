"""The study's error and its messages: the YAML path (with its line), what came, and the number checks."""
from __future__ import annotations

import difflib
import math
import numbers
import reprlib
from typing import Any, Mapping, NoReturn

import numpy as np

from .limits import MAX_INTEGER_DIGITS

__all__ = ["StudyError", "Context", "fmt_path", "describe", "is_real", "is_int", "real"]


class StudyError(ValueError):
    """A study that cannot be run: the message names the YAML path and the fix."""


def fmt_path(path: tuple) -> str:
    """A YAML path as text: ``grid.aircraft.mass[2]``."""
    out = ""
    for part in path:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


_SHORT = reprlib.Repr()  # bounded: a list in a message never expands an alias bomb
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxstring = 3, 4, 40


def describe(value: Any) -> str:
    """What a value is, for a message: ``the string 'x'``, ``a boolean (true)``, a bounded list."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({str(bool(value)).lower()})"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10 ** MAX_INTEGER_DIGITS:
        return f"a whole number of {len(str(abs(int(value))))} digits"
    if isinstance(value, numbers.Real):
        try:
            x = float(value)
        except OverflowError:
            return "a number too large for a float"
        if math.isnan(x):
            return ".nan"
        if math.isinf(x):
            return ".inf" if x > 0 else "-.inf"
        return repr(value)
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list {_SHORT.repr(list(value))}"
    return f"a {type(value).__name__}"


class Context:
    """Where a study came from: prefixes messages and maps paths to lines."""

    def __init__(self, source: str, lines: dict | None = None, overridden: set | None = None):
        self.source = source
        self.lines = lines or {}
        self.overridden = overridden or set()

    def where(self, path: tuple) -> str:
        """The message prefix of ``path``: the path, with its line or ``(from overrides)``."""
        if not path:
            return ""
        if any(path[:len(p)] == p for p in self.overridden):
            return f"{fmt_path(path)} (from overrides): "
        for cut in range(len(path), 0, -1):
            if path[:cut] in self.lines:
                return f"{fmt_path(path)} (line {self.lines[path[:cut]]}): "
        return f"{fmt_path(path)}: "

    def fail(self, path: tuple, message: str) -> NoReturn:
        """Raise :class:`StudyError` for ``path`` with ``message``."""
        raise StudyError(f"{self.source}: {self.where(path)}{message}")

    def unknown(self, path: tuple, key: Any, allowed: tuple | list, what: str = "key") -> NoReturn:
        """Fail for an unknown ``key``, naming the nearest allowed one and every allowed one."""
        near = difflib.get_close_matches(str(key), list(allowed), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        self.fail(path, f"unknown {what} {key!r}; {hint}Allowed: {', '.join(allowed)}")


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (not a boolean)."""
    kind = type(value)
    if kind is float or kind is int:
        return True
    return kind is not bool and isinstance(value, numbers.Real) and not isinstance(value, np.bool_)


def is_int(value: Any) -> bool:
    """Whether ``value`` is a whole number type (not a boolean)."""
    kind = type(value)
    if kind is int:
        return True
    return kind is not bool and isinstance(value, numbers.Integral) and not isinstance(value, np.bool_)


def real(ctx: Context, path: tuple, value: Any, *, expected: str, example: str,
          words: tuple[str, ...] = ()) -> float:
    """A finite real number as float (not bool, nan or inf), else fail."""
    also = "".join(f" or {w!r}" for w in words)
    if not is_real(value):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (remove the quotes)"
            except ValueError:
                pass
        ctx.fail(path, f"expected {expected}{also}, got {describe(value)}; write e.g. {example}{hint}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        ctx.fail(path, f"got {describe(value)}, which is not finite; expected {expected}{also}, "
                       f"e.g. {example}")
    return x

