"""The ``search`` block of a study file: a box of inputs, the column to maximize or minimize, its constraints and budget.

``search: {over: {engine.thrust: [45000, 45600]}, maximize: track_error_full, subject_to:
{track_error_simplified: {max: 1.0}}, budget: 150, seed: 1}`` asks for the worst case in the
box (:mod:`clfstudy.study.search_design` is the search; every point it evaluates is an
ordinary case of the study).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from clfstudy.adequacy import PAIR_COLUMNS, PAIR_UNITS, T3_LIST_COLUMNS
from clfstudy.trajectory import MODELS

from . import limits
from .casetree import check_leaf, check_path
from .messages import Context, describe, is_int, real
from .search_design import MIN_BUDGET

__all__ = ["SEARCH_KEYS", "SEARCH_ROUND", "LIMIT_KEYS", "SEARCH_ALONE", "SearchSpec", "objective_columns",
           "check_search"]

SEARCH_KEYS = ("over", "maximize", "minimize", "subject_to", "budget", "seed")
LIMIT_KEYS = ("min", "max")
SEARCH_ROUND = "search_round"
"""Input column of a study with a ``search`` block: the round of the search that asked for the
case (1: the initial population)."""
SEARCH_ALONE = ("grid", "zip", "sample", "seeds", "refine", "sensitivity")
"""The sections a study with ``search`` may not have: every other input comes from ``base``."""


def objective_columns() -> list[str]:
    """The numeric columns of pairs.parquet a search may maximize, minimize or constrain."""
    return [c for c in PAIR_COLUMNS if PAIR_UNITS.get(c) not in (None, "bool") and c not in T3_LIST_COLUMNS]


@dataclass(frozen=True)
class SearchSpec:
    """A validated ``search`` block.

    Attributes
    ----------
    names : tuple of str
        The searched inputs (dotted leaf paths), in the order of ``over``.
    bounds : tuple of (float, float)
        The box: (low, high) per input [the input's unit].
    column : str
        The pairs.parquet column searched.
    maximize : bool
        ``maximize`` (True) or ``minimize`` (False).
    constraints : tuple of (str, float, float)
        ``(column, lower, upper)`` per ``subject_to`` entry (``-inf`` / ``inf`` where not given).
    budget : int
        Most cases in all.
    seed : int
        The evolution's seed.
    """

    names: tuple
    bounds: tuple
    column: str
    maximize: bool
    constraints: tuple
    budget: int
    seed: int

    @property
    def limits(self) -> tuple:
        """``(lower, upper)`` per constraint."""
        return tuple((lo, hi) for _, lo, hi in self.constraints)

    def as_dict(self) -> dict:
        """The block as plain data (hashed with the study; infinite limits as None)."""
        def bound(x: float) -> float | None:
            return None if math.isinf(x) else x

        return {"over": {n: list(b) for n, b in zip(self.names, self.bounds)},
                ("maximize" if self.maximize else "minimize"): self.column,
                "subject_to": {c: {"min": bound(lo), "max": bound(hi)} for c, lo, hi in self.constraints},
                "budget": self.budget, "seed": self.seed}


def check_search(ctx: Context, value: Any, *, data: Mapping, models: Sequence[str],
                 pairs: bool = True) -> SearchSpec:
    """Validate a ``search`` block (``ctx``: the study's message context; ``data``: the whole
    study, for the sections that may not go with it; ``pairs``: whether the adequacy metrics run)."""
    ypath = ("search",)
    example = ("{over: {engine.thrust: [45000, 45600]}, maximize: track_error_full, "
               "subject_to: {track_error_simplified: {max: 1.0}}, budget: 150, seed: 1}")
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping, got {describe(value)}; write e.g. search: {example}")
    for section in SEARCH_ALONE:
        if data.get(section) is not None:
            ctx.fail((section,), f"a study with search takes every input but the searched ones from "
                                 f"base, so it cannot have {section!r}; remove {section} (set its inputs "
                                 f"in base) or remove search")
    for key in value:
        if key not in SEARCH_KEYS:
            ctx.unknown(ypath + (key,), key, SEARCH_KEYS)
    if set(MODELS) - set(models) or not pairs:
        ctx.fail(ypath, "a search reads pairs.parquet, which needs both models and the adequacy metrics; "
                        "remove models and adequacy: {enabled: false}")
    names, bounds = _box(ctx, value.get("over"))
    allowed = objective_columns()
    goals = [k for k in ("maximize", "minimize") if k in value]
    if len(goals) != 1:
        ctx.fail(ypath, f"give exactly one of maximize or minimize (a numeric column of pairs.parquet), "
                        f"got {' and '.join(goals) or 'neither'}; write e.g. maximize: track_error_full")
    column = _column(ctx, ypath + (goals[0],), value[goals[0]], allowed)
    constraints = _constraints(ctx, value.get("subject_to"), allowed)
    budget = value.get("budget")
    if not is_int(budget) or not MIN_BUDGET <= budget <= limits.MAX_CASES:
        ctx.fail(ypath + ("budget",), f"expected a whole number of cases from {MIN_BUDGET} to "
                                      f"{limits.MAX_CASES}, got {describe(budget)}; write e.g. budget: 300")
    seed = value.get("seed", 0)
    if not is_int(seed) or seed < 0:
        ctx.fail(ypath + ("seed",), f"expected a whole number >= 0, got {describe(seed)}; write e.g. seed: 1")
    return SearchSpec(names=names, bounds=bounds, column=column, maximize=goals[0] == "maximize",
                      constraints=constraints, budget=int(budget), seed=int(seed))


def _box(ctx: Context, over: Any) -> tuple[tuple, tuple]:
    """``over``: dotted numeric leaf -> [low, high]."""
    opath = ("search", "over")
    if not isinstance(over, Mapping) or not over:
        ctx.fail(opath, f"expected a non-empty mapping of dotted path -> [low, high], got {describe(over)}; "
                        f"write e.g. over: {{engine.thrust: [45000, 45600]}}")
    names, bounds = [], []
    for key, box in over.items():
        kpath = opath + (key,)
        group, sub = check_path(ctx, kpath, key, leaf_only=True)
        if not isinstance(box, (list, tuple)) or len(box) != 2:
            ctx.fail(kpath, f"expected [low, high], got {describe(box)}; write e.g. {key}: [45000, 45600]")
        lo, hi = (check_leaf(ctx, kpath + (i,), group, sub, b, numbers_only=True) for i, b in enumerate(box))
        if not lo < hi:
            ctx.fail(kpath, f"low {lo!r} is not below high {hi!r}; write [low, high] with low < high")
        names.append(key)
        bounds.append((float(lo), float(hi)))
    return tuple(names), tuple(bounds)


def _column(ctx: Context, path: tuple, name: Any, allowed: list[str]) -> str:
    if name not in allowed:
        near = difflib.get_close_matches(str(name), allowed, n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        ctx.fail(path, f"{describe(name)} is not a numeric column of pairs.parquet; {hint}e.g. "
                       f"track_error_full, B1, rms_error_full (docs/results.md lists them)")
    return name


def _constraints(ctx: Context, given: Any, allowed: list[str]) -> tuple:
    spath = ("search", "subject_to")
    if given is None:
        return ()
    if not isinstance(given, Mapping):
        ctx.fail(spath, f"expected a mapping column -> {{min: x, max: y}}, got {describe(given)}; "
                        f"write e.g. subject_to: {{track_error_simplified: {{max: 1.0}}}}")
    out = []
    for column, limit in given.items():
        cpath = spath + (column,)
        _column(ctx, cpath, column, allowed)
        if not isinstance(limit, Mapping) or not limit:
            ctx.fail(cpath, f"expected {{min: x}}, {{max: y}} or both, got {describe(limit)}; write e.g. "
                            f"{column}: {{max: 1.0}}")
        for key in limit:
            if key not in LIMIT_KEYS:
                ctx.unknown(cpath + (key,), key, LIMIT_KEYS)
        lo = real(ctx, cpath + ("min",), limit["min"], expected="a number", example="0.0") \
            if "min" in limit else -math.inf
        hi = real(ctx, cpath + ("max",), limit["max"], expected="a number", example="1.0") \
            if "max" in limit else math.inf
        if not lo <= hi:
            ctx.fail(cpath, f"min {lo!r} is above max {hi!r}; write min <= max")
        out.append((column, lo, hi))
    return tuple(out)
