"""The ``refine`` block of a study file: the registry of refine targets and the block's check.

:data:`TARGETS` (name -> what it says and how it is read from the tables) drives the
validation of the study file, the documentation and the search of :mod:`clfstudy.run.refine`.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from clfstudy.adequacy import TRANSFERS, VERDICTS
from clfstudy.trajectory import MODELS

from .messages import Context, describe, is_int, real

__all__ = ["REFINE_KEYS", "TARGETS", "TARGET_PAIRS_COLUMNS", "TARGET_RUNS_COLUMNS", "Target", "RefineSpec",
           "check_refine"]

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
        if isinstance(key, str) and key.count(".") >= 1 and key != "engine.schedule" and values \
                and len(values) >= 2 and all(isinstance(v, float) for v in values):
            out.append(key)
    return out


def check_refine(ctx: Context, value: Any, *, grid: Any, shown: Mapping, models: Sequence[str],
                 pairs: bool = True) -> RefineSpec:
    """Validate a ``refine`` block (``ctx``: the study's message context, whose ``fail`` and
    ``unknown`` raise :class:`clfstudy.study.StudyError` naming the YAML path; ``pairs``:
    whether the study computes the adequacy metrics)."""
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
