"""The study's error and its messages: the YAML path (with its line), what came, and the number checks."""
from __future__ import annotations

import difflib
import math
import numbers
import reprlib
from typing import Any, Callable, Mapping, NoReturn

import numpy as np

from .limits import MAX_INTEGER_DIGITS

__all__ = ["StudyError", "Context", "fmt_path", "describe", "is_real", "is_int", "real"]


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


class StudyError(ValueError):
    """A study that cannot be run: the message names the YAML path and the fix.

    Attributes
    ----------
    messages : tuple of str
        Every problem found, in file order (one line each); the message is the one problem,
        or a count followed by them all.
    """

    def __init__(self, message: str, *, messages: tuple[str, ...] | None = None):
        super().__init__(message)
        self.messages = tuple(messages) if messages else (message,)


class _Problem(StudyError):
    """One problem found by :meth:`Context.fail`, with the line it is at (0: none known)."""

    def __init__(self, message: str, line: int):
        super().__init__(message)
        self.line = line


class Context:
    """Where a study came from: prefixes messages, maps paths to lines, and collects problems.

    Parameters
    ----------
    source : str
        Prefix of every message (a file name).
    lines : dict, optional
        ``{path tuple: line}`` of the YAML document.
    overridden : mapping, optional
        ``{path tuple: label}`` of the paths an override set: a message about such a path (or
        below it) names the override (e.g. ``aircraft.CY_dm=x (from the command line)``)
        instead of a line.
    """

    def __init__(self, source: str, lines: dict | None = None, overridden: Mapping | None = None):
        self.source = source
        self.lines = lines or {}
        self.overridden = dict(overridden or {})
        self.problems: list[_Problem] = []

    def _override(self, path: tuple) -> tuple[tuple, str] | None:
        for cut in range(len(path), 0, -1):
            if path[:cut] in self.overridden:
                return path[:cut], self.overridden[path[:cut]]
        return None

    def line(self, path: tuple) -> int:
        """The line of ``path`` (or of the nearest path above it); 0 when none is known,
        -1 when an override set it."""
        if self._override(path) is not None:
            return -1
        for cut in range(len(path), 0, -1):
            if path[:cut] in self.lines:
                return self.lines[path[:cut]]
        return 0

    def where(self, path: tuple) -> str:
        """The message prefix of ``path``: the path, with its line or the override that set it."""
        if not path:
            return ""
        found = self._override(path)
        if found is not None:
            top, label = found
            rest = fmt_path(path[len(top):]) if len(path) > len(top) else ""
            return f"{label}{', at ' + rest if rest else ''}: "
        for cut in range(len(path), 0, -1):
            if path[:cut] in self.lines:
                return f"{fmt_path(path)} (line {self.lines[path[:cut]]}): "
        return f"{fmt_path(path)}: "

    def fail(self, path: tuple, message: str) -> NoReturn:
        """Raise :class:`StudyError` for ``path`` with ``message``."""
        raise _Problem(f"{self.source}: {self.where(path)}{message}", self.line(path))

    def unknown(self, path: tuple, key: Any, allowed: tuple | list, what: str = "key") -> NoReturn:
        """Fail for an unknown ``key``, naming the nearest allowed one and every allowed one."""
        near = difflib.get_close_matches(str(key), list(allowed), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        self.fail(path, f"unknown {what} {key!r}; {hint}Allowed: {', '.join(allowed)}")

    def check(self, check: Callable[..., Any], *args: Any, default: Any = None, **kwargs: Any) -> Any:
        """``check(*args, **kwargs)``; a problem it raises is kept (:meth:`raise_problems`)
        and ``default`` returned instead, so that the checks after it still run."""
        try:
            return check(*args, **kwargs)
        except _Problem as exc:
            self.problems.append(exc)
            return default

    def keep(self, exc: StudyError) -> None:
        """Keep a problem raised outside :meth:`check`."""
        self.problems.append(exc if isinstance(exc, _Problem) else _Problem(str(exc), 0))

    def raise_problems(self) -> None:
        """Raise one :class:`StudyError` with every problem kept so far, in file order
        (the overrides first); nothing when there is none."""
        if not self.problems:
            return
        seen, ordered = set(), []
        for exc in sorted(self.problems, key=lambda e: e.line):  # stable: same line, found order
            if str(exc) not in seen:
                seen.add(str(exc))
                ordered.append(str(exc))
        self.problems.clear()
        if len(ordered) == 1:
            raise StudyError(ordered[0])
        raise StudyError(f"{self.source}: {len(ordered)} problems, in file order:\n" + "\n".join(ordered),
                         messages=tuple(ordered))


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

