"""Boundary refinement: where a yes/no figure or a class of the cases changes along a grid axis.

A study with a ``refine`` block runs its grid first.  Then, along every refine axis, each
*line* of the grid (the grid cases that differ in that axis only) is searched for
neighbouring cases whose target differs (e.g. the full model tracks at one thrust and not at
the next, or the pair's verdict is ``transfers`` at one and ``unconservative`` at the next); the interval between them is bisected until it is narrower than the axis's
tolerance.  Each new point is an ordinary case (a grid case's tree with the axis value
changed, the study's id rule), run in rounds: round ``k`` holds the midpoints of every
bracket still too wide after round ``k - 1``.

Everything here is a pure function of the finished cases and their targets: the next round
depends only on the cases of the earlier rounds (sorted by line and value, never by the
order they finished in), so the result is the same whatever backend or number of jobs
ran them, and a run resumed in the middle of a round recomputes the same rounds.

:data:`TARGETS` is the registry of targets (name -> what it says and how it is read from
the tables); it drives the validation of the study file and the documentation.
"""
from __future__ import annotations

import json
import math
from typing import Any, Mapping, Sequence

import pandas as pd

from ..study.refine_block import (REFINE_KEYS, TARGET_PAIRS_COLUMNS, TARGET_RUNS_COLUMNS, TARGETS,  # noqa: F401
                                  RefineSpec, Target, check_refine)  # (re-exported)

__all__ = ["TARGETS", "TARGET_PAIRS_COLUMNS", "TARGET_RUNS_COLUMNS", "Target", "RefineSpec", "check_refine", "target_values", "next_round",
           "boundary_rows", "line_key", "max_cases_per_crossing", "BOUNDARY_COLUMNS"]


# ---------------------------------------------------------------- the search
def target_values(spec: RefineSpec, runs: pd.DataFrame, pairs: pd.DataFrame | None) -> dict:
    """``target name -> {case_id -> value}`` of the cases in the tables (bool for a flag,
    str for a class)."""
    out = {}
    for name in spec.targets:
        series = TARGETS[name].read(runs, pairs)
        cast = str if TARGETS[name].classes else bool
        out[name] = {str(k): cast(v) for k, v in series.items()}
    return out


def _leaf(axis: str) -> tuple[str, str]:
    """``(group, key)`` of an axis as the case tree holds it: the group's sub-groups are flat
    (``controller.aircraft.mass`` -> ``("controller", "aircraft.mass")``)."""
    group, key = axis.split(".", 1)
    return group, key


def _value(tree: Mapping, axis: str) -> Any:
    group, key = _leaf(axis)
    return tree[group][key]


def _replaced(tree: Mapping, axis: str, value: Any) -> dict:
    """A copy of ``tree`` with the axis's leaf set to ``value`` (``_DROP``: removed)."""
    group, key = _leaf(axis)
    out = {g: dict(sub) for g, sub in tree.items()}
    if value is _DROP:
        out[group].pop(key, None)
    else:
        out[group][key] = value
    return out


_DROP = object()


def line_key(tree: Mapping, axis: str) -> str:
    """The case tree without the axis's leaf, as canonical JSON: cases with the same key
    lie on one line along ``axis``."""
    return json.dumps(_replaced(tree, axis, _DROP), sort_keys=True, separators=(",", ":"))


def _unit(axis: str) -> str:
    from ..study import LEAVES

    node: Any = LEAVES
    for key in axis.split("."):
        node = node[key]
    return node.unit or "1"


def _lines(cases: Sequence[Any], spec: RefineSpec) -> dict[tuple[str, str], list]:
    """``(axis, line key) -> [(value, case), ...]`` sorted by value, for the lines of the grid
    (a line exists where grid cases, ``refine_round`` 0, lie); refinement cases join the
    line they were made on."""
    from ..study import REFINE_ROUND

    grid_keys = {(axis, line_key(c.tree, axis)) for c in cases if c.inputs.get(REFINE_ROUND, 0) == 0
                 for axis in spec.axes}
    lines: dict[tuple[str, str], list] = {}
    for case in cases:
        for axis in spec.axes:
            key = (axis, line_key(case.tree, axis))
            if key in grid_keys:
                lines.setdefault(key, []).append((float(_value(case.tree, axis)), case))
    # line order: axis in spec order, then the first grid case's position; values ascending
    first = {}
    for key, members in lines.items():
        first[key] = min(c.index for _, c in members)
    order = sorted(lines, key=lambda k: (spec.axes.index(k[0]), first[k]))
    return {k: sorted(lines[k], key=lambda vc: vc[0]) for k in order}


def _brackets(cases: Sequence[Any], values: Mapping[str, Mapping[str, bool]], spec: RefineSpec):
    """Every pair of neighbours on a line whose target differs:
    (target, axis, lo, hi, case_lo, case_hi), target by target."""
    lines = _lines(cases, spec)
    for name in spec.targets:
        targets = values[name]
        for (axis, _), members in lines.items():
            for (v0, c0), (v1, c1) in zip(members, members[1:]):
                t0, t1 = targets.get(c0.case_id), targets.get(c1.case_id)
                if t0 is None or t1 is None or t0 == t1:
                    continue
                yield name, axis, v0, v1, c0, c1


def next_round(cases: Sequence[Any], values: Mapping[str, Mapping[str, Any]], spec: RefineSpec) -> list[dict]:
    """The case trees of the next round: the midpoint of every bracket wider than its
    axis's tolerance, in line then value order, cut to the budget left.

    Parameters
    ----------
    cases : sequence of clfstudy.study.Case
        Every case so far (grid and earlier rounds; ``inputs["refine_round"]`` says which).
    values : mapping of str to mapping of str to bool or str
        ``target name -> {case_id -> value}`` of those cases (:func:`target_values`).
    spec : RefineSpec

    Returns
    -------
    list of dict
        Full case trees (a bracket end's tree with the axis value halfway); empty when every
        bracket is within tolerance or the budget ``max_cases`` is spent.
    """
    from ..study import REFINE_ROUND

    spent = sum(1 for c in cases if c.inputs.get(REFINE_ROUND, 0) > 0)
    left = spec.max_cases - spent
    out, seen = [], set()
    for _, axis, lo, hi, c_lo, _ in _brackets(cases, values, spec):
        if hi - lo <= spec.tolerance[axis]:
            continue
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:  # the bracket is as narrow as floats go
            continue
        tree = _replaced(c_lo.tree, axis, mid)
        text = json.dumps(tree, sort_keys=True)
        if text not in seen:
            seen.add(text)
            out.append(tree)
    return out[:max(0, left)]


BOUNDARY_COLUMNS = ("axis", "axis_unit", "lo", "hi", "width", "tolerance", "converged", "target",
                    "target_lo", "target_hi", "class_lo", "class_hi", "case_id_lo", "case_id_hi",
                    "n_cases_line")
"""The columns of ``boundary.parquet`` before the fixed inputs: ``target_lo`` / ``target_hi``
hold a flag target's value at each end (null for a class target), ``class_lo`` / ``class_hi`` a
class target's class at each end (null for a flag)."""


def boundary_rows(cases: Sequence[Any], values: Mapping[str, Mapping[str, bool]], spec: RefineSpec) -> list[dict]:
    """One row per located crossing: the axis, the bracket ``[lo, hi]`` (the axis's unit),
    the target (or its class) at each end, whether the bracket is within tolerance, the two cases, and
    the fixed inputs of the line (every input column of the lower case, the axis's own
    column null)."""
    from ..study import REFINE_ROUND

    lines = _lines(cases, spec)
    rows = []
    for name, axis, lo, hi, c_lo, c_hi in _brackets(cases, values, spec):
        targets = values[name]
        fixed = {k: v for k, v in c_lo.inputs.items() if k != REFINE_ROUND}
        fixed[axis] = None
        rows.append({"axis": axis, "axis_unit": _unit(axis), "lo": lo, "hi": hi,
                     "width": hi - lo, "tolerance": spec.tolerance[axis],
                     "converged": bool(hi - lo <= spec.tolerance[axis]), "target": name,
                     **_ends(name, targets[c_lo.case_id], targets[c_hi.case_id]),
                     "case_id_lo": c_lo.case_id, "case_id_hi": c_hi.case_id,
                     "n_cases_line": len(lines[(axis, line_key(c_lo.tree, axis))]), **fixed})
    return rows


def _ends(name: str, lo: Any, hi: Any) -> dict:
    if TARGETS[name].classes:
        return {"target_lo": None, "target_hi": None, "class_lo": str(lo), "class_hi": str(hi)}
    return {"target_lo": bool(lo), "target_hi": bool(hi), "class_lo": None, "class_hi": None}


def max_cases_per_crossing(width: float, tolerance: float) -> int:
    """Bisections a bracket of ``width`` needs to get within ``tolerance``:
    ``ceil(log2(width / tolerance))`` (0 when it is already)."""
    return max(0, math.ceil(math.log2(width / tolerance))) if width > tolerance else 0
