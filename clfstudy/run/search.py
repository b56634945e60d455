"""The search for the worst case in a box as rounds of ordinary cases, and its answer ``search.json``.

A study with a ``search`` block starts with the first round of the search (the initial
population of the differential evolution, :mod:`clfstudy.study.search_design`).  Once every
case of a round is finished, :func:`grow_search` replays the search on the finished cases'
values and appends the next round (a generation of the evolution, or a step of the local
polish) as new cases: each point is the base case with the searched inputs set, an ordinary
case with its own id (the study's id rule) and its round in ``search_round``.  The rounds are
a function of the finished cases alone, so a resumed study finds the same rounds again and
the same answer; :func:`search_answer` is that answer, written as ``search.json``.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..study.search_block import SEARCH_ROUND, SearchSpec
from ..study.search_design import Evaluation, feasible, point_key, replay, violation

__all__ = ["SEARCH_ROUND", "search_columns", "known_values", "grow_search", "search_answer", "point_of"]


def search_columns(spec: SearchSpec) -> tuple[str, ...]:
    """The pairs.parquet columns the search reads."""
    return ("case_id", spec.column, *(c for c, _, _ in spec.constraints if c != spec.column))


def point_of(spec: SearchSpec, case: Any) -> tuple:
    """The searched inputs of ``case`` as the search's point (:func:`point_key`)."""
    out = []
    for name in spec.names:
        group, key = name.split(".", 1)
        out.append(case.tree[group][key])
    return point_key(out)


def _number(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x if math.isfinite(x) else math.nan


def known_values(spec: SearchSpec, cases: Sequence[Any], pairs: Any) -> dict[tuple, Evaluation]:
    """Point -> :class:`Evaluation` for every case of ``cases`` whose pair is in ``pairs`` (a
    DataFrame with :func:`search_columns`; None: nothing finished)."""
    if pairs is None or not len(pairs):
        return {}
    rows = {str(r["case_id"]): r for r in pairs.to_dict("records")}
    out = {}
    for case in cases:
        row = rows.get(case.case_id)
        if row is None:
            continue
        out[point_of(spec, case)] = Evaluation(_number(row.get(spec.column)),
                                               tuple(_number(row.get(c)) for c, _, _ in spec.constraints))
    return out


def _replay(spec: SearchSpec, known: Mapping[tuple, Evaluation]) -> Any:
    return replay(spec.bounds, known, maximize=spec.maximize, limits=spec.limits, budget=spec.budget,
                  seed=spec.seed)


def grow_search(study: Any, results: Any, cases: Sequence[Any]) -> tuple:
    """``cases`` with the rounds of the search that the finished cases determine: every round up
    to the first one that is not finished (the next round once all are).  A function of the
    finished cases only, so a resumed study finds the same rounds again."""
    from ..study import make_case
    from ..study.expand import search_tree

    spec = study.search
    _, pairs = results.read_finished(("case_id",), search_columns(spec))
    cases = list(cases)
    by_point = {point_of(spec, c): c for c in cases}
    trace = _replay(spec, known_values(spec, cases, pairs))
    base = cases[0].tree
    for number, points in enumerate(trace.rounds, start=1):
        for point in points:
            if point not in by_point:
                case = make_case(search_tree(base, spec.names, point), len(cases),
                                 extra={SEARCH_ROUND: number})
                by_point[point] = case
                cases.append(case)
    return tuple(cases)


def _clean(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def search_answer(spec: SearchSpec, cases: Sequence[Any], pairs: Any) -> dict:
    """What ``search.json`` holds, from the finished cases (``pairs``: with :func:`search_columns`).

    Keys: ``column``, ``goal`` (``maximize`` / ``minimize``), ``over`` (input -> [low, high]),
    ``subject_to``, ``budget``, ``seed``; ``best_case_id``, ``best_value`` (the column's unit),
    ``best_inputs`` (input -> value), ``feasible`` (whether any evaluated case met every
    constraint; when none did, the best is the case of least violation), ``n_evaluations``,
    ``n_infeasible``, ``n_undefined`` (cases whose column is null: a failed run), ``finished``
    and ``message`` (how the evolution and the polish ended), and ``history``: per round,
    ``round``, ``phase``, ``n_evaluations`` so far, ``best_value`` and ``best_case_id`` so far.
    """
    known = known_values(spec, cases, pairs)
    trace = _replay(spec, known)
    lower = np.array([lo for lo, _ in spec.limits], dtype=float)
    upper = np.array([hi for _, hi in spec.limits], dtype=float)
    sign = -1.0 if spec.maximize else 1.0
    by_point = {point_of(spec, c): c for c in cases}
    best: tuple | None = None  # (rank, case) : feasible first, then the value
    history, n = [], 0
    n_infeasible = n_undefined = 0
    for number, points in enumerate(trace.rounds, start=1):
        for point in points:
            e = known.get(point)
            if e is None:
                continue
            n += 1
            ok = feasible(e, lower, upper) if spec.constraints else True
            n_infeasible += not ok
            n_undefined += not math.isfinite(e.value)
            rank = (0.0 if ok else 1.0, 0.0 if ok else violation(e, lower, upper),
                    sign * e.value if math.isfinite(e.value) else math.inf)
            if best is None or rank < best[0]:
                best = (rank, by_point[point], e, ok)
        history.append({"round": number, "phase": trace.phases[number - 1], "n_evaluations": n,
                        "best_value": _clean(best[2].value) if best and best[3] else None,
                        "best_case_id": best[1].case_id if best and best[3] else None})
    answer: dict = {"column": spec.column, "goal": "maximize" if spec.maximize else "minimize",
                    **{k: v for k, v in spec.as_dict().items() if k in ("over", "subject_to", "budget",
                                                                        "seed")}}
    case = best[1] if best else None
    answer.update({
        "best_case_id": case.case_id if case else None,
        "best_value": _clean(best[2].value) if best else None,
        "best_inputs": ({name: float(x) for name, x in zip(spec.names, point_of(spec, case))}
                        if case else None),
        "feasible": bool(best and best[3]),
        "n_evaluations": n, "n_infeasible": n_infeasible, "n_undefined": n_undefined,
        "finished": bool(trace.finished), "message": trace.message, "history": history,
    })
    return answer
