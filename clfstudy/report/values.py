"""Values of the stored tables as text and numbers: formatting, units, metric columns, verdicts.

No drawing here: helpers that turn cells of runs / pairs into keys, compact numbers and
labels with units (:func:`fmt_num`, :func:`unit_label`, :func:`value_text`), numeric columns
(:func:`numeric_column`, :func:`b3_max`), flags (:func:`flag_value`, :func:`truthy`) and the text of
a pair's verdict.
"""
from __future__ import annotations

import json
import math
import numbers
import warnings
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from .. import adequacy, store
from ..aircraft import NOMINAL_CASE


LIMITS = {"B1": adequacy.B1_LIMIT, "B2": adequacy.B2_LIMIT, "B3": adequacy.B3_LIMIT,
          "B4": adequacy.B4_LIMIT}
"""Pass limits of the bounded-difference metrics [-]."""

FLAT_NOMINAL = {f"{g}.{k}": v for g, sub in NOMINAL_CASE.items() for k, v in sub.items()}


# --------------------------------------------------------------------------- #
# Values and labels
# --------------------------------------------------------------------------- #
def _plain(value: Any) -> Any:
    """Arrays (a list column read by pandas: arrays of arrays) -> nested Python lists."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.dtype == object else value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def hashable(value: Any) -> Any:
    """A value usable as a dict key: NaN / NA -> None, numpy scalars -> Python, lists -> JSON."""
    if isinstance(value, (np.ndarray, list, tuple)):
        return json.dumps(_plain(value), sort_keys=True)
    if value is None or value is pd.NA:
        return None
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.ndarray):  # a list column read back through pandas
        value = value.tolist()
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True, default=lambda v: v.tolist())
    return value


def is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def fmt_num(x: Any, digits: int = 4) -> str:
    """A compact number: ``45200``, ``0.3``, ``1.11``, ``1e-07``, ``n/a`` for NaN."""
    if x is None:
        return "n/a"
    if not is_number(x):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "n/a" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.{digits}g}"


def unit_label(column: str) -> str:
    """The unit of an input or pair column for a label (``-`` for dimensionless)."""
    if column == "engine.schedule":
        return "kN, step time s"
    unit = store.unit_of(column)
    return "-" if unit in (None, "1") else unit


BELIEF_PREFIX = "controller."
"""Inputs under this prefix are the controller's beliefs, not the plant's values."""


def input_label(column: str) -> str:
    """The name of an input in labels: ``belief: mass`` for ``controller.aircraft.mass``."""
    if column.startswith(BELIEF_PREFIX):
        return "belief: " + column[len(BELIEF_PREFIX):].split(".", 1)[-1]
    return column


def _schedule_text(text: str) -> str:
    """``[[0, 45200], [5, 33900]]`` -> ``45.2→33.9 kN @5 s``."""
    try:
        steps = json.loads(text)
        thrust = [f"{float(p) / 1e3:.4g}" for _, p in steps]
        times = [f"{float(t):.4g}" for t, _ in steps]
    except (TypeError, ValueError):
        return str(text)
    if len(steps) == 1:
        return f"{thrust[0]} kN"
    parts = [thrust[0]] + [f"{p}@{t}" for p, t in zip(thrust[1:], times[1:])]
    if len(steps) == 2:
        return f"{thrust[0]}→{thrust[1]} kN @{times[1]} s"
    return "→".join(parts) + " kN@s"


def value_text(column: str, value: Any) -> str:
    value = hashable(value)
    if value is None:
        return "n/a"
    if column == "engine.schedule" and isinstance(value, str):
        return _schedule_text(value)
    return fmt_num(value)


# --------------------------------------------------------------------------- #
# Numeric columns and flags
# --------------------------------------------------------------------------- #
def _finite(values: Any) -> np.ndarray:
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)
    return arr[np.isfinite(arr)]


def numeric_column(frame: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric column as float (NaN where missing or not a number)."""
    if name not in frame:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)


def b3_max(pairs: pd.DataFrame, channels: Sequence[str]) -> np.ndarray:
    cols = [f"B3_{ch}" for ch in channels if f"B3_{ch}" in pairs]
    if not cols:
        return np.full(len(pairs), np.nan)
    block = np.column_stack([numeric_column(pairs, c) for c in cols])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(block, axis=1)


def flag_value(frame: pd.DataFrame, column: str) -> pd.Series:
    if column not in frame:
        return pd.Series(False, index=frame.index)
    return frame[column].map(lambda v: bool(v) if hashable(v) is not None else False).astype(bool)


def non_discriminating(pairs: pd.DataFrame) -> list[str]:
    """The checks that pass in every pair: in this study they did not discriminate."""
    if pairs is None or not len(pairs):
        return []
    return [c for c in adequacy.CHECKS if f"{c}_pass" in pairs and bool(flag_value(pairs, f"{c}_pass").all())]


# --------------------------------------------------------------------------- #
# Verdicts
# --------------------------------------------------------------------------- #
def verdict_text(pair: Mapping) -> str:
    if not pair:
        return "no pair"
    failed = [c for c in adequacy.CHECKS if f"{c}_pass" in pair and not truthy(pair[f"{c}_pass"])]
    if truthy(pair.get("adequate")):
        return "adequate" + (f" (fails {', '.join(failed)}, outside the verdict)" if failed else "")
    return "not adequate" + (f" (fails {', '.join(failed)})" if failed else "")


def truthy(value: Any) -> bool:
    value = hashable(value)
    return bool(value) if value is not None else False


def worst_channel(pair: Mapping, channels: Sequence[str]) -> str:
    best, name = -np.inf, ""
    for ch in channels:
        v = pair.get(f"B1_{ch}")
        v = float(v) if is_number(hashable(v)) else np.nan
        if np.isfinite(v) and v > max(best, 0.0):  # no worst channel when all are 0
            best, name = v, ch
    return name
