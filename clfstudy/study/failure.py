"""The thrust failure ``engine.failure: {t, fraction}``: its checks and the thrust schedule it resolves to.

A failure at time ``t`` [s] to ``fraction`` of the thrust is the schedule
``[[0, P], [t, fraction * P]]``, ``P`` being the case's ``engine.thrust``.  Inside a case tree
(before it is resolved) the failure is the two keys ``"failure.t"`` and ``"failure.fraction"``
of the engine group; :func:`resolve_failure` replaces them (and the thrust) by the schedule,
so that a case stores and hashes the schedule itself, as if it had been written by hand.
"""
from __future__ import annotations

from typing import Any, Mapping

from .generators import expand_numbers, generated_length, is_generator
from .messages import Context, describe, real

__all__ = ["FAILURE", "FAILURE_KEYS", "FAILURE_LEAVES", "FAILURE_DOCS", "check_failure",
           "failure_lists", "failure_count", "resolve_failure", "has_failure"]

FAILURE = "failure"
"""The key of the failure in the engine group (``engine.failure``)."""
FAILURE_KEYS = ("t", "fraction")
FAILURE_LEAVES = tuple(f"{FAILURE}.{k}" for k in FAILURE_KEYS)
"""The keys of the failure inside a case tree's engine group (before it is resolved)."""
FAILURE_DOCS = {"t": ("s", "time of the thrust step, > 0"),
                "fraction": ("", "thrust after the step / the case's thrust, in (0, 1]")}
"""key -> (unit, what it is) of the failure's two values."""
_EXAMPLE = "{t: 12.0, fraction: 0.5}"
_GRID_EXAMPLE = "engine.failure: {t: [8, 16], fraction: [0.75, 0.5]}"


def _number(ctx: Context, path: tuple, key: str, value: Any) -> float:
    if key == "t":
        x = real(ctx, path, value, expected="a time [s] > 0", example="12.0")
        if x <= 0:
            ctx.fail(path, f"got {describe(value)}; the failure time must be > 0 [s] (the thrust at t = 0 "
                           f"is engine.thrust), e.g. 12.0")
        return x
    x = real(ctx, path, value, expected="a fraction of the thrust in (0, 1]", example="0.5")
    if not 0 < x <= 1:
        ctx.fail(path, f"got {describe(value)}; expected a fraction of the case's thrust in (0, 1] (0.5: half "
                       f"the thrust); for a thrust increase write engine.schedule instead")
    return x


def _mapping(ctx: Context, path: tuple, value: Any, example: str) -> Mapping:
    if not isinstance(value, Mapping):
        ctx.fail(path, f"expected a mapping with t and fraction, got {describe(value)}; write e.g. {example}")
    for key in value:
        if key not in FAILURE_KEYS:
            ctx.unknown(path + (key,), key, FAILURE_KEYS)
    for key in FAILURE_KEYS:
        if key not in value:
            ctx.fail(path, f"missing key {key!r}; a failure needs t and fraction, e.g. {example}")
    return value


def check_failure(ctx: Context, path: tuple, value: Any) -> dict:
    """One failure (in ``base``, or a value of an ``engine`` group axis): the case-tree keys
    ``{"failure.t": t, "failure.fraction": fraction}``."""
    value = _mapping(ctx, path, value, _EXAMPLE)
    out = {}
    for key in FAILURE_KEYS:
        if isinstance(value[key], (list, tuple)) or is_generator(value[key]):
            ctx.fail(path + (key,), f"one failure takes one {key}, got {describe(value[key])}; to sweep "
                                    f"failures put them in the grid: {_GRID_EXAMPLE}")
        out[f"{FAILURE}.{key}"] = _number(ctx, path + (key,), key, value[key])
    return out


def failure_lists(ctx: Context, path: tuple, value: Any) -> list[tuple[str, list[float], bool]]:
    """The grid entry ``engine.failure: {t: ..., fraction: ...}``: ``(key, values, listed)`` per key,
    ``listed`` False for a single number (a fixed value, not an axis)."""
    value = _mapping(ctx, path, value, _GRID_EXAMPLE)
    out = []
    for key in value:  # in the order given: the first key is the slower axis
        kpath = path + (key,)
        raw = expand_numbers(ctx, kpath, value[key])
        if isinstance(raw, (list, tuple)):
            if not raw:
                ctx.fail(kpath, f"empty list; give at least one {key}, e.g. {_GRID_EXAMPLE}")
            values = [_number(ctx, kpath + (i,), key, v) for i, v in enumerate(raw)]
            for i, v in enumerate(values):
                if v in values[:i]:
                    ctx.fail(kpath + (i,), f"value repeats {key}[{values.index(v)}]; every value of an "
                                           f"axis must differ: remove the repeat")
            out.append((key, values, True))
        else:
            out.append((key, [_number(ctx, kpath, key, raw)], False))
    return out


def failure_count(value: Any) -> int:
    """The number of failures a grid entry gives (values unchecked; 1 when malformed)."""
    n = 1
    if isinstance(value, Mapping):
        for key in FAILURE_KEYS:
            item = value.get(key)
            if isinstance(item, (list, tuple)):
                n *= max(1, len(item))
            elif generated_length(item):
                n *= generated_length(item)
    return n


def has_failure(engine: Mapping) -> bool:
    """Whether an engine group (of a case tree) holds a failure still to resolve."""
    return any(k in engine for k in FAILURE_LEAVES)


def resolve_failure(engine: dict) -> dict:
    """The engine group with its failure replaced by the thrust schedule ``[[0, P], [t, fraction P]]``.

    Parameters
    ----------
    engine : dict
        An engine group with ``thrust`` [N] and ``failure.t`` [s], ``failure.fraction`` [-];
        a group without a failure is returned as it is.
    """
    if not has_failure(engine):
        return engine
    out = {k: v for k, v in engine.items() if k not in FAILURE_LEAVES and k != "thrust"}
    thrust = float(engine["thrust"])
    t, fraction = float(engine["failure.t"]), float(engine["failure.fraction"])
    out["schedule"] = [[0.0, thrust], [t, fraction * thrust]]
    return out
