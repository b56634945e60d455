"""The pages of a study with a ``search`` block: ``search`` (convergence and the evaluated points) and ``case_search_best``.

* ``search`` — left, the best value found against the cases evaluated, one step per round (the
  evolution's generations, then the polish); right, every evaluated case over the box (over the
  first two searched inputs; with one input, the objective against it), coloured by the
  objective, the cases that break a constraint marked apart, the best case starred;
* ``case_search_best`` — the case page of the best (worst-case) point.

Each returns None for a study without ``search.json``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .. import store
from .cases import fig_case
from .context import ReportContext
from .format import NEUTRAL_COLOR, figure, unit_label

__all__ = ["search_answer", "fig_search", "fig_search_case", "INFEASIBLE_COLOR", "BEST_COLOR"]

INFEASIBLE_COLOR = "#9e9e9e"
"""Colour of an evaluated case that breaks a constraint."""
BEST_COLOR = "#d62728"
"""Colour of the best case's star."""
PHASE_COLORS = {"evolution": NEUTRAL_COLOR, "polish": "#ff7f0e"}
"""Colour of the convergence steps per phase of the search."""


def search_answer(ctx: ReportContext) -> dict | None:
    """``search.json`` of the results, or None."""
    path = Path(ctx.results.path) / store.SEARCH_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _label(column: str) -> str:
    unit = unit_label(column)
    return f"{column} [{unit}]" if unit else column


def _feasible(pairs, answer: dict) -> np.ndarray:
    ok = np.ones(len(pairs), dtype=bool)
    for column, limit in (answer.get("subject_to") or {}).items():
        values = pairs[column].to_numpy(dtype=float)
        ok &= np.isfinite(values)
        if limit.get("min") is not None:
            ok &= values >= limit["min"]
        if limit.get("max") is not None:
            ok &= values <= limit["max"]
    return ok


def _limit_text(column: str, limit: dict) -> str:
    lo, hi = limit.get("min"), limit.get("max")
    if lo is not None and hi is not None:
        return f"{lo:g} <= {column} <= {hi:g}"
    return f"{column} >= {lo:g}" if lo is not None else f"{column} <= {hi:g}"


def fig_search(ctx: ReportContext) -> Figure | None:
    """Convergence of the search and the evaluated cases over the box."""
    answer = search_answer(ctx)
    if answer is None or not ctx.has_pairs:
        return None
    column, names = answer["column"], list(answer["over"])
    pairs = ctx.pairs
    fig = figure()
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.3]})
    history = answer.get("history") or []
    for phase, color in PHASE_COLORS.items():
        xs = [h["n_evaluations"] for h in history if h["phase"] == phase and h["best_value"] is not None]
        ys = [h["best_value"] for h in history if h["phase"] == phase and h["best_value"] is not None]
        if xs:
            left.step(xs, ys, where="post", color=color, lw=2.0, marker="o", ms=4,
                      label=f"best so far, {phase}")
    left.set_xlabel("cases evaluated [-]")
    left.set_ylabel(f"best {_label(column)}")
    left.set_title(f"convergence: {answer['goal']} {column}" + (" (no feasible case)"
                                                                   if not answer["feasible"] else ""))
    left.grid(True, alpha=0.3)
    if history:
        left.legend(loc="best", fontsize=9)

    value = pairs[column].to_numpy(dtype=float)
    ok = _feasible(pairs, answer)
    x = pairs[names[0]].to_numpy(dtype=float)
    y = pairs[names[1]].to_numpy(dtype=float) if len(names) > 1 else value
    best = (pairs["case_id"].astype(str) == str(answer.get("best_case_id"))).to_numpy()
    if len(names) > 1:
        shown = ok & np.isfinite(value)
        points = right.scatter(x[shown], y[shown], c=value[shown], cmap="viridis", s=22, zorder=3,
                               edgecolors="none")
        fig.colorbar(points, ax=right, label=_label(column))
        box = answer["over"]
        (x0, x1), (y0, y1) = box[names[0]], box[names[1]]
        right.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="k", lw=1.0, label="the box")
        right.set_ylabel(_label(names[1]))
    else:
        right.scatter(x[ok], y[ok], color=NEUTRAL_COLOR, s=22, zorder=3, label="feasible case")
        right.set_ylabel(_label(column))
        right.axvspan(*answer["over"][names[0]], color="0.93", zorder=0, label="the box")
    if (~ok).any():
        yy = y if len(names) > 1 else np.where(np.isfinite(value), value, np.nan)
        right.scatter(x[~ok], yy[~ok], marker="x", color=INFEASIBLE_COLOR, s=26, zorder=3,
                      label="breaks a constraint")
    if best.any():
        right.scatter(x[best], y[best], marker="*", s=260, color=BEST_COLOR, edgecolors="k", zorder=5,
                      label=f"best: {column} = {answer['best_value']:.4g}")
    right.set_xlabel(_label(names[0]))
    others = names[2:]
    right.set_title(f"{answer['n_evaluations']} evaluated cases" + (f" (over {', '.join(others)} too)"
                                                                   if others else ""))
    right.grid(True, alpha=0.3)
    right.legend(loc="best", fontsize=9, framealpha=0.85)
    constraints = ", ".join(_limit_text(c, lim) for c, lim in (answer.get("subject_to") or {}).items())
    fig.suptitle(f"{ctx.name}: search for the worst case — {answer['goal']} {column}"
                 + (f" subject to {constraints}" if constraints else "")
                 + f"; budget {answer['budget']}, seed {answer['seed']}")
    return fig


def fig_search_case(ctx: ReportContext) -> Figure | None:
    """The case page of the search's best case."""
    answer = search_answer(ctx)
    if answer is None or not answer.get("best_case_id"):
        return None
    return fig_case(ctx, "search_best", case_id=str(answer["best_case_id"]))
