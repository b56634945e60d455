"""The probability of loss over a sampled study: each event's count and its exact (Clopper-Pearson) interval.

A sampled study draws its cases at random (``sample: {method: uniform | lhs}``), so the
fraction of its cases where an event happens estimates the event's probability under the
sampled distributions; a study with ``seeds`` does the same per group of seeds (the cases that
differ only in the turbulence seed).  A full-factorial grid chooses its cases: its fractions
are no probabilities and get no interval.  The interval is SciPy's exact binomial one
(:func:`scipy.stats.binomtest` ``.proportion_ci(method="exact")``): with ``k`` events in ``n``
cases, its coverage is at least the confidence level for every true probability.  With no
event in ``n`` cases the 95 % upper bound is ``1 - 0.025 ** (1 / n)``, about ``3.7 / n``
(the two-sided interval; the one-sided "rule of three" bound is ``3 / n``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

__all__ = ["EVENTS", "RANDOM_METHODS", "CONFIDENCE", "SEED_COLUMN", "exact_interval", "event_flags",
           "event_table", "design_of", "event_probabilities", "cases_for_bound"]

CONFIDENCE = 0.95
"""The default confidence level of the intervals."""
RANDOM_METHODS = ("uniform", "lhs")
"""The sample methods whose cases are random draws (sobol and morris are designs)."""
SEED_COLUMN = "atmosphere.turbulence.seed"
"""The input column of the turbulence seed (the axis of ``seeds``)."""

EVENTS: dict[str, str] = {
    "F_not_tracking": "the full model does not track (outcome_full is not tracking)",
    "F_departed": "the full model's run departs from the flight envelope (outcome_full is departed)",
    "S_not_tracking": "the simplified model does not track (outcome_simplified is not tracking)",
    "unconservative": "S tracks and F does not (verdict unconservative)",
}
"""The events, in table order: name -> what happens."""


def exact_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial probability from ``k`` events in ``n``
    trials, by :func:`scipy.stats.binomtest`; ``(nan, nan)`` for ``n = 0``."""
    if n <= 0:
        return math.nan, math.nan
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def event_flags(pairs: pd.DataFrame) -> pd.DataFrame:
    """One boolean column per event of :data:`EVENTS`, one row per pair."""
    full = pairs["outcome_full"].astype(object)
    simplified = pairs["outcome_simplified"].astype(object)
    verdict = pairs["verdict"].astype(object)
    return pd.DataFrame({"F_not_tracking": (full != "tracking").to_numpy(bool),
                         "F_departed": (full == "departed").to_numpy(bool),
                         "S_not_tracking": (simplified != "tracking").to_numpy(bool),
                         "unconservative": (verdict == "unconservative").to_numpy(bool)},
                        index=pairs.index)


def event_table(pairs: pd.DataFrame, confidence: float = CONFIDENCE) -> pd.DataFrame:
    """``k``, ``n``, ``p`` = k / n, ``low``, ``high`` (the exact interval) per event, indexed by event."""
    flags = event_flags(pairs)
    n = len(flags)
    rows = []
    for event in EVENTS:
        k = int(flags[event].sum())
        low, high = exact_interval(k, n, confidence)
        rows.append((event, k, n, k / n if n else math.nan, low, high))
    return pd.DataFrame(rows, columns=["event", "k", "n", "p", "low", "high"]).set_index("event")


def design_of(study: Mapping[str, Any] | None) -> str | None:
    """How a study's cases are chosen, from its file's mapping: ``"sample"`` (random draws),
    ``"seeds"`` (groups of turbulence seeds) or None (chosen: a grid, a search, one case)."""
    if not isinstance(study, Mapping):
        return None
    sample = study.get("sample")
    if isinstance(sample, Mapping) and sample.get("method") in RANDOM_METHODS:
        return "sample"
    if study.get("seeds") is not None:
        return "seeds"
    return None


def _groups(pairs: pd.DataFrame, inputs: Sequence[str]) -> list[tuple[str, pd.Index]]:
    """The cases that differ only in the seed: (label, index) per group, in case order."""
    columns = [c for c in inputs if c in pairs and c != SEED_COLUMN]
    keys = pairs[columns].astype(str).agg("|".join, axis=1) if columns else pd.Series("", index=pairs.index)
    varying = [c for c in columns if pairs[c].astype(str).nunique() > 1]
    out = []
    for key in dict.fromkeys(keys):
        members = keys.index[keys.to_numpy() == key]
        first = pairs.loc[members[0]]
        label = ", ".join(f"{c}={first[c]}" for c in varying) or "all"
        out.append((label, members))
    return out


def event_probabilities(pairs: pd.DataFrame | None, study: Mapping[str, Any] | None, *,
                        inputs: Sequence[str] = (), confidence: float = CONFIDENCE) -> pd.DataFrame:
    """The probability of each event with its exact interval.

    Parameters
    ----------
    pairs : pandas.DataFrame
        pairs.parquet (``outcome_simplified``, ``outcome_full``, ``verdict`` and the inputs).
    study : mapping
        The study file's mapping (what decides whether its cases are drawn).
    inputs : sequence of str
        The input columns that set a group of seeds (the cases of a group share all of them).
    confidence : float
        The intervals' confidence level (0..1).

    Returns
    -------
    pandas.DataFrame
        Indexed by event (:data:`EVENTS`), columns ``k`` (cases with the event), ``n`` (cases),
        ``p`` = k / n, ``low``, ``high`` (probabilities, 0..1); for a study with ``seeds`` and
        no sample, indexed by (``group``, ``event``), ``group`` naming the inputs that set it.

    Raises
    ------
    ValueError
        For a study whose cases are chosen (a full-factorial grid, a zip, a search, one case),
        or sampled by a design (sobol, morris): their fractions are no probabilities.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be between 0 and 1, got {confidence!r}")
    design = design_of(study)
    if design is None:
        raise ValueError("the cases of this study are chosen (a grid, a zip, a search or one case), not "
                         "drawn at random, so their fractions are no probabilities and get no interval; "
                         "draw the inputs with sample: {method: uniform | lhs, ...} or repeat each case "
                         "over seeds: {n: ...}")
    if pairs is None or not len(pairs):
        raise ValueError("no pairs are stored (a single-model study, or nothing has finished yet)")
    if design == "sample":
        return event_table(pairs, confidence)
    frames = []
    for label, members in _groups(pairs, inputs):
        frame = event_table(pairs.loc[members], confidence)
        frame.index = pd.MultiIndex.from_product([[label], frame.index], names=["group", "event"])
        frames.append(frame)
    return pd.concat(frames)


def cases_for_bound(bound: float, confidence: float = CONFIDENCE) -> int:
    """The fewest cases with no event whose exact upper bound is at most ``bound`` (0..1):
    the smallest ``n`` with ``1 - ((1 - confidence) / 2) ** (1 / n) <= bound``."""
    if not 0.0 < bound < 1.0:
        raise ValueError(f"bound must be between 0 and 1, got {bound!r}")
    alpha = (1.0 - confidence) / 2.0
    return int(np.ceil(np.log(alpha) / np.log1p(-bound)))
