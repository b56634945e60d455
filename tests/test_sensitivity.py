"""Sensitivity: Sobol' indices of the Ishigami function through the study's own path (design
from a study file, outputs read from the tables), Morris on a linear function, validation."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from clfstudy.run.sensitivity import analyze_tables
from clfstudy.study import StudyError, parse_study

ISHIGAMI_A, ISHIGAMI_B = 7.0, 0.1
INPUTS = ("aircraft.CY_dm", "aircraft.CY_alpha", "aircraft.k")  # leaves that take any real
ABS_TOL = 0.03
"""Loose absolute slack besides the confidence interval (the intervals are bootstrap estimates)."""


def _ishigami_exact(a: float = ISHIGAMI_A, b: float = ISHIGAMI_B):
    """Analytic first-order and total indices of the Ishigami function on [-pi, pi]^3."""
    v1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    v2 = a ** 2 / 8
    v13 = b ** 2 * math.pi ** 8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var


def _study(method: str, n: int, outputs: str = "[B1, max_abs_e_theta_full]"):
    ranges = ", ".join(f"{k}: [{-math.pi}, {math.pi}]" for k in INPUTS)
    return parse_study(f"name: ish\nsample: {{method: {method}, n: {n}, seed: 11, ranges: {{{ranges}}}}}\n"
                       f"sensitivity: {{outputs: {outputs}}}\n")


def _tables(study, f):
    """runs and pairs as a study would store them, with outputs f(inputs)."""
    x = np.array([[c.inputs[k] for k in INPUTS] for c in study.cases])
    y = f(x)
    runs = pd.DataFrame([{"case_id": c.case_id, "model": m, **c.inputs, "max_abs_e_theta": 2 * y[i]}
                         for i, c in enumerate(study.cases) for m in ("simplified", "full")])
    pairs = pd.DataFrame({"case_id": [c.case_id for c in study.cases], "B1": y})
    return runs, pairs


def _ishigami(x):
    return np.sin(x[:, 0]) + ISHIGAMI_A * np.sin(x[:, 1]) ** 2 + ISHIGAMI_B * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_sobol_indices_of_the_ishigami_function_match_the_analytic_values():
    study = _study("sobol", 1024)
    assert len(study.cases) == 1024 * (3 + 2)
    out = analyze_tables(study, *_tables(study, _ishigami))
    s1, st = _ishigami_exact()
    for output in ("B1", "max_abs_e_theta_full"):  # a pair column and a run figure
        got = out[out["output"] == output].set_index("input").loc[list(INPUTS)]
        assert (got["n_missing"] == 0).all()
        assert np.all(np.abs(got["S1"] - s1) <= got["S1_conf"] + ABS_TOL), (got["S1"], s1)
        assert np.all(np.abs(got["ST"] - st) <= got["ST_conf"] + ABS_TOL), (got["ST"], st)
        assert np.all(got["S1_conf"] < 0.1) and np.all(got["ST_conf"] < 0.1)  # informative intervals
    # the ranking the analytic values give: x2 first by S1, x1 first by ST
    got = out[out["output"] == "B1"].set_index("input")
    assert got["S1"].idxmax() == "aircraft.CY_alpha" and got["ST"].idxmax() == "aircraft.CY_dm"


def test_morris_ranks_the_inputs_of_a_linear_function_by_their_slopes():
    study = _study("morris", 20, outputs="[B1]")
    weights = np.array([3.0, 1.0, 0.0])
    out = analyze_tables(study, *_tables(study, lambda x: x @ weights))
    got = out.set_index("input").loc[list(INPUTS)]
    # a linear function: every elementary effect is the output's change over the input's whole
    # range (SALib divides by the step as a fraction of the range), the slope times 2 pi
    assert np.allclose(got["mu_star"], weights * 2 * math.pi) and np.allclose(got["sigma"], 0, atol=1e-9)


def test_a_missing_output_value_gives_null_indices_and_says_so():
    study = _study("sobol", 8, outputs="[B1]")
    runs, pairs = _tables(study, _ishigami)
    pairs.loc[3, "B1"] = np.nan
    out = analyze_tables(study, runs, pairs)
    assert (out["n_missing"] == 1).all() and out["S1"].isna().all()


@pytest.mark.parametrize("sample, extra, match", [
    ("{method: sobol, n: 100, seed: 1, ranges: {aircraft.mass: [9200, 9400], engine.thrust: [44000, 46000]}}",
     "", r"sample\.n.*power of 2.*n: 64 or n: 128"),
    ("{method: morris, n: 1, seed: 1, ranges: {aircraft.mass: [9200, 9400], engine.thrust: [44000, 46000]}}",
     "", r"sample\.n.*at least 2 trajectories"),
    ("{method: lhs, n: 8, seed: 1, ranges: {aircraft.mass: [9200, 9400]}}",
     "sensitivity: {outputs: [B1]}", r"sensitivity.*need a sample of method sobol or morris"),
    ("{method: sobol, n: 8, seed: 1, ranges: {aircraft.mass: [9200, 9400], engine.thrust: [44000, 46000]}}",
     "sensitivity: {outputs: [max_abs_e_theta]}",
     r"sensitivity\.outputs\[0\].*unknown output.*did you mean 'max_abs_e_theta_\w+'"),
    ("{method: sobol, n: 8, seed: 1, ranges: {aircraft.mass: [9200, 9400], engine.thrust: [44000, 46000]}}",
     "sensitivity: {output: [B1]}", r"sensitivity\.output.*did you mean 'outputs'"),
])
def test_bad_sensitivity_inputs_are_refused(sample, extra, match):
    with pytest.raises(StudyError, match=match):
        parse_study(f"name: s\nsample: {sample}\n{extra}\n")
