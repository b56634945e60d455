"""The answer tables of a study: the verdict distribution, the S x F outcome table, per-group intervals.

Pure tables (pandas, no drawing), shared by the summary page, the maps and ``index.html``:

* :func:`verdict_distribution` — counts and fractions of each headline ``verdict``, in severity order
  (with exact intervals for a sampled study only);
* :func:`by_severity` — the pairs in severity order (the one order of every table and page);
* :func:`verdict_sentence` — a pair's answer in words ("unconservative: S tracks (0.62 of the
  tolerance), F lost at 23.4 s");
* :func:`contingency` — the S x F table of run outcomes (tracking / lost / departed / failed);
* :func:`group_verdicts` — per group of seeds, each class's fraction with its exact (Clopper-Pearson)
  95 % interval (intervals only for sampled groups: never for the cases of a full-factorial grid);
* :func:`adequacy_among_both_track` — the adequate fraction among pairs where both models track;
* :func:`jaccard` — the overlap of the S and F tracking sets over the study's cases.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..adequacy import SEVERITY_ORDER
from ..probability import exact_interval

VERDICT_ORDER = SEVERITY_ORDER
"""The headline classes from the worst to the best (:data:`clfstudy.adequacy.SEVERITY_ORDER`), as
every table and page of the report lists them."""
VERDICT_MEANINGS = {
    "unconservative": "S tracks, F does not: the design looked fine on S and fails on F",
    "transfers": "both track and S is adequate for F",
    "transfers_differs": "both track, but the closed loops differ beyond the limits",
    "transfers_unchecked": "both track; too few valid times to judge equivalence",
    "conservative": "S does not track, F does",
    "fails_on_both": "neither model tracks (adequacy is moot)",
    "failed_run": "a run failed (solver or error)",
}
"""One line per class, for legends and tables."""
OUTCOME_ORDER = ("tracking", "lost", "departed", "failed")
"""Run outcomes in table order."""


def _classes(values: Iterable, order: Sequence[str]) -> list[str]:
    """``order`` followed by any other value seen (sorted), so nothing is hidden."""
    seen = {str(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))}
    return list(order) + sorted(seen - set(order))


def by_severity(pairs: pd.DataFrame) -> pd.DataFrame:
    """The pairs in severity order: by class (:data:`VERDICT_ORDER`, unknown classes last), then
    the larger F ``track_error`` first (NaN last), then case order."""
    if "verdict" not in pairs:
        return pairs
    rank = {cls: i for i, cls in enumerate(VERDICT_ORDER)}
    key = pairs["verdict"].astype(object).map(lambda v: rank.get(v, len(rank)))
    err = pd.to_numeric(pairs.get("track_error_full", pd.Series(np.nan, index=pairs.index)), errors="coerce")
    order = np.lexsort((np.arange(len(pairs)), -err.fillna(-np.inf).to_numpy(), key.to_numpy()))
    return pairs.iloc[order]


def _number(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x


def outcome_phrase(pair: Mapping, model: str) -> str:
    """One model's run in words: ``tracks (0.62 of the tolerance)``, ``lost at 23.4 s``,
    ``departed at 11.7 s, 420 m height lost``, ``failed (solver_failed)``."""
    outcome = pair.get(f"outcome_{model}")
    err = _number(pair.get(f"track_error_{model}"))
    if outcome == "tracking":
        return f"tracks ({err:.2f} of the tolerance)" if math.isfinite(err) else "tracks"
    if outcome == "lost":
        t = _number(pair.get(f"t_lost_{model}"))
        return (f"lost at {t:.1f} s" if math.isfinite(t) else "lost") + (
            f" ({err:.2f} tolerances)" if math.isfinite(err) else "")
    if outcome == "departed":
        t = _number(pair.get(f"t_departed_{model}"))
        loss = _number(pair.get(f"height_loss_{model}"))
        return (f"departed at {t:.1f} s" if math.isfinite(t) else "departed") + (
            f", {loss:.0f} m height lost" if math.isfinite(loss) and loss >= 0.5 else "")
    if outcome == "failed":
        return f"failed ({pair.get(f'status_{model}') or 'error'})"
    return str(outcome or "no run")


def verdict_sentence(pair: Mapping) -> str:
    """The pair's answer in words: its verdict and both runs' outcomes, e.g.
    ``"unconservative: S tracks (0.62 of the tolerance), F lost at 23.4 s"``."""
    if not pair or pair.get("verdict") is None:
        return "no pair"
    return (f"{pair['verdict']}: S {outcome_phrase(pair, 'simplified')}, "
            f"F {outcome_phrase(pair, 'full')}")


def verdict_distribution(pairs: pd.DataFrame, *, intervals: bool = False) -> pd.DataFrame:
    """Counts and fractions of each verdict class.

    Parameters
    ----------
    pairs : pandas.DataFrame
    intervals : bool
        Whether the cases are random draws (a sampled study): only then is a fraction an
        estimate of a probability, with an interval.

    Returns
    -------
    pandas.DataFrame
        Columns ``verdict``, ``count``, ``fraction`` (of all pairs), ``low``, ``high`` (the exact
        Clopper-Pearson 95 % interval; NaN without ``intervals``); one row per class of
        :data:`VERDICT_ORDER` (zero counts included), then any other value seen.
    """
    values = pairs["verdict"].astype(object) if "verdict" in pairs else pd.Series([], dtype=object)
    n = len(values)
    rows = []
    for cls in _classes(values, VERDICT_ORDER):
        k = int((values == cls).sum())
        low, high = exact_interval(k, n) if intervals else (math.nan, math.nan)
        rows.append((cls, k, k / n if n else math.nan, low, high))
    return pd.DataFrame(rows, columns=["verdict", "count", "fraction", "low", "high"])


def contingency(pairs: pd.DataFrame) -> pd.DataFrame:
    """The S x F table of run outcomes: rows the simplified model's, columns the full model's.

    Returns
    -------
    pandas.DataFrame
        Integer counts indexed by :data:`OUTCOME_ORDER` (rows ``S: ...``, columns ``F: ...``, both
        named by the bare outcome), with any other outcome seen appended.
    """
    s = pairs["outcome_simplified"].astype(object) if "outcome_simplified" in pairs else pd.Series([], dtype=object)
    f = pairs["outcome_full"].astype(object) if "outcome_full" in pairs else pd.Series([], dtype=object)
    rows = _classes(s, OUTCOME_ORDER)
    cols = _classes(f, OUTCOME_ORDER)
    table = pd.DataFrame(0, index=pd.Index(rows, name="simplified"), columns=pd.Index(cols, name="full"))
    for a, b in zip(s, f):
        if a in table.index and b in table.columns:
            table.loc[a, b] += 1
    return table


def group_verdicts(pairs: pd.DataFrame, groups: Sequence[tuple[str, Sequence[str]]]) -> pd.DataFrame:
    """Per group of cases (e.g. the seeds of one setting), each verdict class's fraction.

    Parameters
    ----------
    pairs : pandas.DataFrame
        With ``case_id`` and ``verdict``.
    groups : sequence of (label, case ids)

    Returns
    -------
    pandas.DataFrame
        Columns ``group``, ``verdict``, ``k``, ``n``, ``fraction``, ``low``, ``high`` (the exact
        Clopper-Pearson 95 % interval);
        every class of :data:`VERDICT_ORDER` for every group.
    """
    rows = []
    ids = pairs["case_id"].astype(str)
    verdicts = pairs["verdict"].astype(object)
    classes = _classes(verdicts, VERDICT_ORDER)
    for label, members in groups:
        chosen = verdicts[ids.isin(set(map(str, members)))]
        n = len(chosen)
        for cls in classes:
            k = int((chosen == cls).sum())
            low, high = exact_interval(k, n)
            rows.append((label, cls, k, n, k / n if n else math.nan, low, high))
    return pd.DataFrame(rows, columns=["group", "verdict", "k", "n", "fraction", "low", "high"])


def adequacy_among_both_track(pairs: pd.DataFrame) -> tuple[int, int, int]:
    """``(adequate, judged, both_track)``: adequate pairs among the both-tracking pairs.

    ``judged`` counts the both-tracking pairs whose ``adequate`` is known (not null).
    """
    if "transfer" not in pairs:
        return 0, 0, 0
    both = pairs[pairs["transfer"].astype(object) == "both_track"]
    adequate = both["adequate"].astype(object) if "adequate" in both else pd.Series([], dtype=object)
    known = adequate[adequate.notna()]
    return int((known == True).sum()), int(len(known)), int(len(both))  # noqa: E712 (object dtype)


def jaccard(pairs: pd.DataFrame) -> tuple[float, int, int]:
    """Overlap of the cases where S tracks and where F tracks: ``(|S and F| / |S or F|, |S|, |F|)``.

    NaN when neither model tracks anywhere.
    """
    s = pairs["outcome_simplified"].astype(object) == "tracking" if "outcome_simplified" in pairs else None
    f = pairs["outcome_full"].astype(object) == "tracking" if "outcome_full" in pairs else None
    if s is None or f is None:
        return math.nan, 0, 0
    union = int((s | f).sum())
    return (int((s & f).sum()) / union if union else math.nan), int(s.sum()), int(f.sum())


def _pct(x: float) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f} %"


def answer_lines(pairs: pd.DataFrame, *, intervals: bool = False) -> list[str]:
    """The answer as monospace text lines: the verdict distribution (with the exact 95 %
    intervals when ``intervals``: a sampled study), then the S x F table."""
    dist = verdict_distribution(pairs, intervals=intervals)
    n = len(pairs)
    lines = [f"verdicts of {n} pairs (does the design made on S hold on F, and did S predict it?)",
             f"  {'verdict':<21}{'pairs':>7}{'fraction':>10}" + ("   95 % interval" if intervals else "")]
    for row in dist.itertuples(index=False):
        interval = "" if not (n and intervals) else f"[{_pct(row.low)}, {_pct(row.high)}]"
        lines.append(f"  {row.verdict:<21}{row.count:>7}{_pct(row.fraction):>10}   {interval}")
    k, judged, both = adequacy_among_both_track(pairs)
    lines.append(f"  adequate among both-tracking pairs: {k}/{judged}"
                 + (f" ({both - judged} unjudged: too few valid times)" if both > judged else ""))
    table = contingency(pairs)
    lines.append("")
    lines.append("run outcomes, S (rows) x F (columns)")
    width = max(10, *(len(c) + 2 for c in table.columns))
    corner = "S \\ F"
    lines.append(f"  {corner:<10}" + "".join(f"{c:>{width}}" for c in table.columns))
    for idx, row in table.iterrows():
        lines.append(f"  {idx:<10}" + "".join(f"{int(v):>{width}}" for v in row))
    return lines
