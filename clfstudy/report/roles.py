"""The cases of the case pages: one case per role of :data:`ROLES` (:func:`select_cases`).

The nominal case (:func:`nominal_case`: the varying inputs all equal
:data:`clfstudy.aircraft.NOMINAL_CASE`), the worst adequate and worst inadequate pairs by
B1, and the first case with a run that did not complete.
"""
from __future__ import annotations

import json
import math
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..trajectory import MODELS
from .axes import axis_codes
from .values import FLAT_NOMINAL, flag_value, hashable, is_number


ROLES: dict[str, str] = {
    "nominal": "the nominal case",
    "worst_adequate": "the worst adequate case (largest B1)",
    "worst_inadequate": "the worst inadequate case with both runs completed (largest B1)",
    "first_failed": "the first case with a run that did not complete",
}
"""Roles of the case pages, in page order; a role no case fills has no page."""


def _same(a: Any, b: Any) -> bool:
    a, b = hashable(a), hashable(b)
    if is_number(a) and is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def case_table(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.DataFrame:
    """One row per case in case order (first appearance in runs, then pairs)."""
    frames = [f for f in (runs, pairs) if f is not None and len(f)]
    if not frames:
        return pd.DataFrame({"case_id": pd.Series([], dtype=object)})
    table = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return table.drop_duplicates("case_id", keep="first").reset_index(drop=True)


def varying_columns(cases: pd.DataFrame) -> list[str]:
    return [c for c in cases.columns if "." in c and len(set(axis_codes(cases[c]).tolist())) > 1]


def _is_nominal(column: str, value: Any) -> bool:
    """Whether an input value is the nominal one (a constant schedule = the nominal thrust)."""
    if column == "engine.schedule":
        value = hashable(value)
        if value is None:  # the case has a thrust instead
            return True
        try:
            steps = json.loads(value) if isinstance(value, str) else value
            return len(steps) == 1 and _same(steps[0][1], FLAT_NOMINAL["engine.thrust"])
        except (TypeError, ValueError, IndexError):
            return False
    if column == "engine.thrust" and hashable(value) is None:
        return True  # the case has a schedule instead; judged by that column
    return column in FLAT_NOMINAL and _same(value, FLAT_NOMINAL[column])


def nominal_case(cases: pd.DataFrame, varying: Sequence[str] | None = None) -> tuple[str | None, bool]:
    """The case whose varying inputs all equal the nominal data set.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case (``case_id`` and flat inputs), in case order.
    varying : sequence of str, optional
        The inputs to compare (default: every input column that varies over ``cases``).

    Returns
    -------
    case_id : str or None
        The first such case, else the first case (None for no cases).
    exact : bool
        Whether it is nominal in every varying input.
    """
    if not len(cases):
        return None, False
    varying = varying_columns(cases) if varying is None else list(varying)
    for row in cases.to_dict("records"):
        if all(_is_nominal(c, row.get(c)) for c in varying):
            return row["case_id"], True
    return cases["case_id"].iloc[0], False


def _worst(frame: pd.DataFrame, mask: pd.Series) -> str | None:
    chosen = frame[mask]
    if not len(chosen):
        return None
    b1 = pd.to_numeric(chosen.get("B1", pd.Series(np.nan, index=chosen.index)), errors="coerce")
    b1 = b1.fillna(-np.inf).to_numpy()
    return str(chosen["case_id"].iloc[int(np.argmax(b1))])  # argmax: the first of ties


def select_cases(runs: pd.DataFrame, pairs: pd.DataFrame | None = None, *,
                 varying: Sequence[str] | None = None) -> dict[str, str]:
    """The case of each role of :data:`ROLES` that some case fills.

    Parameters
    ----------
    runs : pandas.DataFrame
        runs.parquet (``case_id``, ``model``, ``status``, flat inputs), in case order.
    pairs : pandas.DataFrame, optional
        pairs.parquet (``case_id``, ``B1``, ``adequate``, ``status_simplified``,
        ``status_full``); None for a single-model study.
    varying : sequence of str, optional
        Inputs compared with the nominal data set (default: those that vary).

    Returns
    -------
    dict of str to str
        Role -> case id, in :data:`ROLES` order:

        * ``nominal``: the first case whose varying inputs are all nominal
          (:data:`clfstudy.aircraft.NOMINAL_CASE`), else the first case;
        * ``worst_adequate``: the adequate pair of largest B1;
        * ``worst_inadequate``: the pair of largest B1 that is not adequate and whose
          runs both completed;
        * ``first_failed``: the first case with a run whose status is not ``completed``.

        A NaN B1 ranks below every number; ties go to the first case.
    """
    cases = case_table(runs, pairs)
    out: dict[str, str] = {}
    nominal, _ = nominal_case(cases, varying)
    if nominal is not None:
        out["nominal"] = str(nominal)
    if pairs is not None and len(pairs):
        adequate = flag_value(pairs, "adequate")
        both = pd.Series(True, index=pairs.index)
        for model in MODELS:
            col = f"status_{model}"
            if col in pairs:
                both &= pairs[col].astype(object).eq("completed")
        for role, mask in (("worst_adequate", adequate), ("worst_inadequate", ~adequate & both)):
            case = _worst(pairs, mask)
            if case is not None:
                out[role] = case
    failed = None
    if runs is not None and len(runs) and "status" in runs:
        bad = runs[~runs["status"].astype(object).eq("completed")]
        failed = str(bad["case_id"].iloc[0]) if len(bad) else None
    elif pairs is not None and len(pairs):
        bad = pd.Series(False, index=pairs.index)
        for model in MODELS:
            if f"status_{model}" in pairs:
                bad |= ~pairs[f"status_{model}"].astype(object).eq("completed")
        failed = str(pairs["case_id"][bad].iloc[0]) if bad.any() else None
    if failed is not None:
        out["first_failed"] = failed
    return {role: out[role] for role in ROLES if role in out}
