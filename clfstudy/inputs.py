"""The flat input columns of runs and pairs: one schema for every study, from the leaf table.

Every leaf of the case tree (:func:`clfstudy.leaves.nested_table`, walked recursively, so that
a new group or sub-group adds its columns here without a change) is one column named by
its dotted path, with one Arrow type whatever the study:

* a number leaf -> ``float64`` (the value of the case; null when the case has none);
* a leaf that also accepts words (``initial.theta_deg: ref``, ``initial.dP: trim``) ->
  ``float64`` holding the *resolved* number (the initial value the run actually started
  from, filled by :func:`resolve_initial`), plus ``<path>_mode`` (``string``): the word
  given, or ``"given"`` for a number;
* the thrust schedule -> ``list<list<float64>>`` of ``[t s, P N]`` steps, null when the
  thrust is constant; ``engine.thrust`` is then always the initial thrust;
* a leaf of any other rule -> ``string``.

Missing values are nulls, never NaN or an empty string.
"""
from __future__ import annotations

import math
from typing import Any, Iterator, Mapping

from .leaves import RULES, nested_table
from .trajectory import STATE_NAMES

__all__ = ["MODE_SUFFIX", "GIVEN", "leaves", "input_columns", "input_arrow_types",
           "input_units", "flatten", "resolve_initial"]

MODE_SUFFIX = "_mode"
"""Suffix of the column that says how a word-accepting leaf was given."""
GIVEN = "given"
"""Mode of a leaf given as a number."""
SCHEDULE_RULE = "schedule"
NUMBER_RULES = ("real", "positive", "negative", "nonnegative", "nonzero", "unit_open", "integer",
                "probability")
"""Rules of the leaf table whose values are numbers (stored as float64)."""
SCHEDULE_UNIT = "[s, N]"
"""Unit of a thrust schedule column: a list of [time s, thrust N] steps."""

# A leaf absent from a case tree whose value follows from another leaf of its group:
# engine.thrust is the initial thrust of a schedule.
_DERIVED = {("engine", "thrust"): lambda group: (group["schedule"][0][1]
                                                 if group.get("schedule") else None)}


def leaves(table: Mapping | None = None, prefix: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    """``(path tuple, leaf)`` of every leaf of the leaf table, in table order."""
    if table is None:
        table = nested_table()
    for key, item in table.items():
        if isinstance(item, Mapping):
            yield from leaves(item, prefix + (key,))
        else:
            yield prefix + (key,), item


def _kind(leaf: Any) -> str:
    rule = getattr(leaf, "rule", "")
    if rule == SCHEDULE_RULE:
        return "schedule"
    if rule in NUMBER_RULES or rule in RULES:  # every rule of the validator tests a number
        return "number"
    return "string"


def input_columns(table: Mapping | None = None) -> list[tuple[str, str, str | None]]:
    """``(column, kind, unit)`` of every input column in order; kind number | schedule | string | mode."""
    out = []
    for path, leaf in leaves(table):
        name = ".".join(path)
        kind = _kind(leaf)
        unit = SCHEDULE_UNIT if kind == "schedule" else (getattr(leaf, "unit", "") or "1") \
            if kind == "number" else None
        out.append((name, kind, unit))
        if getattr(leaf, "words", ()):
            out.append((name + MODE_SUFFIX, "mode", None))
    return out


def input_arrow_types(table: Mapping | None = None) -> dict:
    """Column -> Arrow type of every input column (the same for every study)."""
    import pyarrow as pa

    types = {"number": pa.float64(), "schedule": pa.list_(pa.list_(pa.float64())),
             "string": pa.string(), "mode": pa.string()}
    return {name: types[kind] for name, kind, _ in input_columns(table)}


def input_units(table: Mapping | None = None) -> dict[str, str]:
    """Column -> unit of the input columns that have one."""
    return {name: unit for name, _, unit in input_columns(table) if unit is not None}


def _lookup(tree: Mapping, path: tuple) -> tuple[bool, Any]:
    node: Any = tree
    for part in path:
        if not (type(node) is dict or isinstance(node, Mapping)) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    x = float(value)
    return x if math.isfinite(x) else None


_PLANS: dict[int, tuple[Mapping | None, list]] = {}
"""id(table) -> (the table, ``(path, column, kind, words)`` of its leaves): computed once."""


def _plan(table: Mapping | None) -> list:
    kept = _PLANS.get(id(table))
    if kept is None or kept[0] is not table:
        kept = (table, [(path, ".".join(path), _kind(leaf), getattr(leaf, "words", ()))
                        for path, leaf in leaves(table)])
        _PLANS[id(table)] = kept
    return kept[1]


def flatten(tree: Mapping, table: Mapping | None = None) -> dict[str, Any]:
    """The flat inputs of a full case tree: a value (or None) for every input column."""
    flat: dict[str, Any] = {}
    for path, name, kind, words in _plan(table):
        found, value = _lookup(tree, path)
        if not found and path[-2:] in _DERIVED:
            group = _lookup(tree, path[:-1])[1] or {}
            found, value = True, _DERIVED[path[-2:]](group)
        if kind == "schedule":
            steps = [[float(t), float(p)] for t, p in value] if found and value else None
            flat[name] = steps if steps and len(steps) > 1 else None
        elif kind == "number":
            flat[name] = _number(value) if found else None
        else:
            flat[name] = None if not found or value is None else str(value)
        if words:
            flat[name + MODE_SUFFIX] = (value if isinstance(value, str) else GIVEN) if found else None
    return flat


# Initial-state leaves given as words, resolved from the initial state vector
# (v, theta, alpha, q, h, dP): column -> (state index, factor to the column's unit).
_INITIAL = {"initial.theta_deg": (STATE_NAMES.index("theta"), 180.0 / math.pi),
            "initial.alpha_deg": (STATE_NAMES.index("alpha"), 180.0 / math.pi),
            "initial.dP": (STATE_NAMES.index("dP"), 1.0)}


def resolve_initial(inputs: Mapping[str, Any], y0: Any) -> dict[str, Any]:
    """``inputs`` with the initial values given as words replaced by the resolved numbers.

    Parameters
    ----------
    inputs : mapping
        Flat inputs (:func:`flatten`).
    y0 : sequence of float, shape (6,)
        The initial state ``(v, theta, alpha, q, h, dP)`` the run started from [SI, rad].
    """
    out = dict(inputs)
    for name, (index, factor) in _INITIAL.items():
        if name in out and out.get(name + MODE_SUFFIX) not in (None, GIVEN):
            out[name] = float(y0[index]) * factor
    return out
