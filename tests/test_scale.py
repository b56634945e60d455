"""Scale: run_pair is the study's per-case computation, budgets from the axis lengths, bounded
validation, free space that covers the end phase."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import clfstudy
from clfstudy.runner import run_study
from clfstudy.study import StudyError, parse_study

SHORT = {"simulation": {"t_end": 4.0, "dt_out": 0.05}}
TIMING_COLUMNS = ("wall_s",)
"""Columns that measure the machine, not the case."""


def _missing(value) -> bool:
    """The store's rule: NaN, None and an empty string are all stored as null."""
    return value is None or value == "" or (isinstance(value, float) and math.isnan(value))


def _same(a, b) -> bool:
    if not isinstance(a, (list, tuple, np.ndarray)) and _missing(a):
        return not isinstance(b, (list, tuple, np.ndarray)) and _missing(b)
    if isinstance(a, (list, tuple, np.ndarray)):
        return isinstance(b, (list, tuple, np.ndarray)) and len(a) == len(b) and \
            all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _assert_row_equal(computed: dict, stored: pd.Series) -> None:
    keys = [k for k in computed if k not in TIMING_COLUMNS]
    missing = [k for k in keys if k not in stored.index]
    assert not missing, f"computed but not stored: {missing}"
    different = {k: (computed[k], stored[k]) for k in keys if not _same(computed[k], stored[k])}
    assert not different


def test_run_pair_rows_equal_the_stored_rows_of_a_one_case_study(tmp_path):
    case = {**SHORT, "aircraft": {"CY_dm": 0.3}}
    text = ("name: one\nbase:\n  aircraft: {CY_dm: 0.3}\n"
            "simulation: {t_end: 4.0, dt_out: 0.05}\n")
    study = parse_study(text)
    out = clfstudy.run_pair(case)
    assert out.case_id == study.cases[0].case_id
    run_study(study, tmp_path / "one", backend="serial")
    res = clfstudy.load(tmp_path / "one")
    assert [r["model"] for r in out.runs] == list(res.runs["model"])
    for row, (_, stored) in zip(out.runs, res.runs.iterrows()):
        _assert_row_equal(row, stored)
    _assert_row_equal(out.pair, res.pairs.iloc[0])
    assert out.verdict == res.pairs["verdict"].iloc[0]
    for model, run in out.trajectories.items():
        stored = res.trajectories(case_id=out.case_id, model=model)
        assert np.array_equal(run["theta"], stored["theta"].to_numpy())


def test_run_pair_without_adequacy_and_its_errors():
    out = clfstudy.run_pair(SHORT, adequacy=False)
    assert out.pair is None and out.verdict is None
    assert {r["status"] for r in out.runs} == {"completed"}
    with pytest.raises(StudyError, match="CY_dmm"):
        clfstudy.run_pair({"aircraft": {"CY_dmm": 0.3}})
    with pytest.raises(StudyError, match="tolerances.theta_dg"):
        clfstudy.run_pair(SHORT, tolerances={"theta_dg": 1.0})


def test_run_pair_tolerances_change_the_verdict_figures_only():
    loose = clfstudy.run_pair(SHORT, tolerances={"theta_deg": 100.0})
    tight = clfstudy.run_pair(SHORT, tolerances={"theta_deg": 1e-6})
    assert loose.pair["B1_theta"] < tight.pair["B1_theta"]
    assert [r["t_final"] for r in loose.runs] == [r["t_final"] for r in tight.runs]
