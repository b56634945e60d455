"""Boundary refinement: where a yes/no figure or a class of the cases changes along a grid axis.

A study with a ``refine`` block runs its grid first.  Then, along every refine axis, each
*line* of the grid (the grid cases that differ in that axis only) is searched for
neighbouring cases whose target differs (e.g. the full model tracks at one thrust and not at
the next, or the pair's verdict is ``transfers`` at one and ``hazard`` at the next); the interval between them is bisected until it is narrower than the axis's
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

import difflib
import json
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from .adequacy import TRANSFERS, VERDICTS
from .trajectory import MODELS

__all__ = ["TARGETS", "TARGET_PAIRS_COLUMNS", "TARGET_RUNS_COLUMNS", "Target", "RefineSpec", "check_refine", "target_values", "next_round",
           "boundary_rows", "line_key", "max_cases_per_crossing", "BOUNDARY_COLUMNS"]

REFINE_KEYS = ("target", "axes", "tolerance", "max_cases")


@dataclass(frozen=True)
class Target:
    """One refine target: a yes/no figure or a class of a case, read from the stored tables.

    Attributes
    ----------
    description : str
        What "yes" means, or what the classes are (documentation and messages).
    models : tuple of str
        The models the study must run for the figure to exist.
    read : callable
        ``read(runs, pairs) -> pandas.Series`` indexed by ``case_id``, of bool (a flag) or
        of str (a class) (``runs``, ``pairs``: DataFrames with the columns named in
        :data:`TARGET_PAIRS_COLUMNS` and :data:`TARGET_RUNS_COLUMNS`).
    classes : tuple of str
        The values of a class target (empty for a flag).
    """

    description: str
    models: tuple
    read: Callable[[pd.DataFrame, pd.DataFrame | None], pd.Series]
    classes: tuple = ()


def _tracking(model: str) -> Callable:
    def read(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.Series:
        return pd.Series((pairs[f"outcome_{model}"].astype(object) == "tracking").to_numpy(dtype=bool),
                         index=pairs["case_id"].to_numpy())
    return read


def _completed(model: str) -> Callable:
    def read(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.Series:
        mine = runs[runs["model"] == model]
        return pd.Series((mine["status"] == "completed").to_numpy(), index=mine["case_id"].to_numpy())
    return read


def _verdict(column: str) -> Callable:
    def read(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.Series:
        values = pairs[column].astype("boolean").fillna(False).astype(bool)  # null (unknown): not
        return pd.Series(values.to_numpy(), index=pairs["case_id"].to_numpy())
    return read


def _class(column: str) -> Callable:
    def read(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.Series:
        return pd.Series([str(v) for v in pairs[column].astype(object)], index=pairs["case_id"].to_numpy(),
                         dtype=object)
    return read


TARGETS: dict[str, Target] = {
    **{f"tracking_{m}": Target(f"the {m} model tracks the reference (its `outcome_{m}` is `tracking`: "
                               f"completed, and the errors within the tolerances after the first "
                               f"10 % of the horizon)", tuple(MODELS), _tracking(m)) for m in MODELS},
    **{f"completed_{m}": Target(f"the {m} model's run completed (status `completed`)", (m,),
                                _completed(m)) for m in MODELS},
    "transfer": Target("the pair's class `transfer` (" + ", ".join(TRANSFERS) + "): where it "
                       "changes", tuple(MODELS), _class("transfer"), TRANSFERS),
    "verdict": Target("the pair's headline class `verdict` (" + ", ".join(VERDICTS) + "): where it "
                      "changes", tuple(MODELS), _class("verdict"), VERDICTS),
    "adequate": Target("the pair's verdict `adequate` (bounded and equivalent; null, unknown, counts as "
                       "not adequate)", tuple(MODELS), _verdict("adequate")),
    "bounded": Target("the pair's verdict `bounded` (B1, B2, B3 pass)", tuple(MODELS),
                      _verdict("bounded")),
    "equivalent": Target("the pair's verdict `equivalent` (T1..T5 pass; null counts as not)", tuple(MODELS),
                         _verdict("equivalent")),
}
"""Registry of refine targets: name -> :class:`Target`."""

TARGET_RUNS_COLUMNS = ("case_id", "model", "status")
"""The runs.parquet columns the targets read."""
TARGET_PAIRS_COLUMNS = ("case_id", *(f"outcome_{m}" for m in MODELS), "transfer", "verdict", "bounded",
                        "equivalent", "adequate")
"""The pairs.parquet columns the targets read."""


@dataclass(frozen=True)
class RefineSpec:
    """A validated ``refine`` block.

    Attributes
    ----------
    targets : tuple of str
        Names of :data:`TARGETS` (``target:`` a name or a list of names); every bracket of
        each of them is refined.
    axes : tuple of str
        Numeric grid axes (dotted leaf paths) to refine along.
    tolerance : dict of str to float
        Axis -> the bracket width to stop at [the axis's unit].
    max_cases : int
        Most refinement cases in all (the grid's cases are not counted).
    """

    targets: tuple
    axes: tuple
    tolerance: dict
    max_cases: int

    def as_dict(self) -> dict:
        return {"target": list(self.targets), "axes": list(self.axes),
                "tolerance": {a: self.tolerance[a] for a in self.axes}, "max_cases": self.max_cases}


# ---------------------------------------------------------------- validation
def _numeric_grid_axes(grid: Any, shown: Mapping) -> list[str]:
    """The grid axes that are numeric leaves with at least two values."""
    if not isinstance(grid, Mapping):
        return []
    out = []
    for key in grid:
        values = shown.get(key)
        if isinstance(key, str) and key.count(".") == 1 and key != "engine.schedule" and values \
                and len(values) >= 2 and all(isinstance(v, float) for v in values):
            out.append(key)
    return out


def check_refine(ctx: Any, value: Any, *, grid: Any, shown: Mapping, models: Sequence[str],
                 pairs: bool = True) -> RefineSpec:
    """Validate a ``refine`` block (``ctx``: the study's message context, whose ``fail`` and
    ``unknown`` raise :class:`clfstudy.study.StudyError` naming the YAML path; ``pairs``:
    whether the study computes the adequacy metrics)."""
    from .study import describe, is_int, real

    ypath = ("refine",)
    example = "{target: tracking_full, axes: [engine.thrust], tolerance: {engine.thrust: 2.0}, max_cases: 500}"
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping, got {describe(value)}; write e.g. refine: {example}")
    for key in value:
        if key not in REFINE_KEYS:
            ctx.unknown(ypath + (key,), key, REFINE_KEYS)
    for key in REFINE_KEYS:
        if key not in value:
            ctx.fail(ypath, f"missing key {key!r}; refine needs {', '.join(REFINE_KEYS)}, e.g. {example}")
    given = value["target"]
    names = list(given) if isinstance(given, (list, tuple)) else [given]
    if not names:
        ctx.fail(ypath + ("target",), f"expected a target name or a list of them ({', '.join(TARGETS)}), "
                                      f"got an empty list")
    for i, target in enumerate(names):
        tp = ypath + ("target",) + ((i,) if isinstance(given, (list, tuple)) else ())
        if target not in TARGETS:
            if isinstance(target, str):
                ctx.unknown(tp, target, tuple(TARGETS), what="target")
            ctx.fail(tp, f"expected a target name ({', '.join(TARGETS)}), got {describe(target)}")
        if target in names[:i]:
            ctx.fail(tp, f"target {target!r} is listed twice; list each target once")
        missing = [m for m in TARGETS[target].models if m not in models]
        if missing:
            ctx.fail(tp, f"target {target!r} needs the model(s) {', '.join(missing)}, which the study "
                         f"does not run; add them to models or choose another target")
        if not pairs and set(TARGETS[target].models) == set(MODELS):
            ctx.fail(tp, f"target {target!r} is read from pairs.parquet, which a study with adequacy: "
                         f"{{enabled: false}} does not compute; enable the adequacy metrics or choose "
                         f"completed_full / completed_simplified")
    numeric = _numeric_grid_axes(grid, shown)
    axes = value["axes"]
    if not isinstance(axes, (list, tuple)) or not axes:
        ctx.fail(ypath + ("axes",), f"expected a non-empty list of grid axes, got {describe(axes)}; "
                                    f"write e.g. axes: [{', '.join(numeric[:2]) or 'engine.thrust'}]")
    for i, axis in enumerate(axes):
        if axis not in numeric:
            near = difflib.get_close_matches(str(axis), numeric, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            allowed = ", ".join(numeric) or "none (add a grid axis of numbers with two values or more)"
            ctx.fail(ypath + ("axes", i), f"{describe(axis)} is not a numeric axis of the grid; {hint}"
                                          f"refine axes must be grid axes of numbers with at least two "
                                          f"values: {allowed}")
        if axis in axes[:i]:
            ctx.fail(ypath + ("axes", i), f"axis {axis!r} is listed twice; list each axis once")
    tol = value["tolerance"]
    tpath = ypath + ("tolerance",)
    if not isinstance(tol, Mapping):
        ctx.fail(tpath, f"expected a mapping axis -> bracket width, got {describe(tol)}; "
                        f"write e.g. tolerance: {{{axes[0]}: 1.0}}")
    for key in tol:
        if key not in axes:
            ctx.unknown(tpath + (key,), key, tuple(axes), what="axis")
    tolerance = {}
    for axis in axes:
        if axis not in tol:
            ctx.fail(tpath, f"missing the tolerance of axis {axis!r}; give one per refine axis, "
                            f"e.g. {{{axis}: 1.0}}")
        x = real(ctx, tpath + (axis,), tol[axis], expected="a positive number (the axis's unit)",
                  example="1.0")
        if x <= 0:
            ctx.fail(tpath + (axis,), f"got {describe(tol[axis])}; expected a positive bracket width "
                                      f"(the axis's unit), e.g. 1.0")
        tolerance[axis] = x
    budget = value["max_cases"]
    if not is_int(budget) or budget <= 0:
        ctx.fail(ypath + ("max_cases",), f"expected a positive whole number of cases, got "
                                         f"{describe(budget)}; write e.g. max_cases: 500")
    return RefineSpec(targets=tuple(names), axes=tuple(axes), tolerance=tolerance, max_cases=int(budget))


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
    group, key = axis.split(".")
    return group, key


def line_key(tree: Mapping, axis: str) -> str:
    """The case tree without the axis's leaf, as canonical JSON: cases with the same key
    lie on one line along ``axis``."""
    group, key = _leaf(axis)
    rest = {g: ({k: v for k, v in sub.items() if k != key} if g == group else sub)
            for g, sub in tree.items()}
    return json.dumps(rest, sort_keys=True, separators=(",", ":"))


def _lines(cases: Sequence[Any], spec: RefineSpec) -> dict[tuple[str, str], list]:
    """``(axis, line key) -> [(value, case), ...]`` sorted by value, for the lines of the grid
    (a line exists where grid cases, ``refine_round`` 0, lie); refinement cases join the
    line they were made on."""
    from .study import REFINE_ROUND

    grid_keys = {(axis, line_key(c.tree, axis)) for c in cases if c.inputs.get(REFINE_ROUND, 0) == 0
                 for axis in spec.axes}
    lines: dict[tuple[str, str], list] = {}
    for case in cases:
        for axis in spec.axes:
            key = (axis, line_key(case.tree, axis))
            if key in grid_keys:
                group, leaf = _leaf(axis)
                lines.setdefault(key, []).append((float(case.tree[group][leaf]), case))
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
    from .study import REFINE_ROUND

    spent = sum(1 for c in cases if c.inputs.get(REFINE_ROUND, 0) > 0)
    left = spec.max_cases - spent
    out, seen = [], set()
    for _, axis, lo, hi, c_lo, _ in _brackets(cases, values, spec):
        if hi - lo <= spec.tolerance[axis]:
            continue
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:  # the bracket is as narrow as floats go
            continue
        group, leaf = _leaf(axis)
        tree = {g: dict(sub) for g, sub in c_lo.tree.items()}
        tree[group][leaf] = mid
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
    from .study import LEAVES, REFINE_ROUND

    lines = _lines(cases, spec)
    rows = []
    for name, axis, lo, hi, c_lo, c_hi in _brackets(cases, values, spec):
        targets = values[name]
        group, leaf = _leaf(axis)
        fixed = {k: v for k, v in c_lo.inputs.items() if k != REFINE_ROUND}
        fixed[axis] = None
        rows.append({"axis": axis, "axis_unit": LEAVES[group][leaf].unit or "1", "lo": lo, "hi": hi,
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
