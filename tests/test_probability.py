"""Probability of loss: the exact (Clopper-Pearson) interval, its coverage, the events, and no interval for a grid."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from clfstudy.probability import (
    EVENTS,
    cases_for_bound,
    design_of,
    event_probabilities,
    event_table,
    exact_interval,
)


def test_exact_interval_is_the_beta_quantiles():
    # Clopper-Pearson: low = Beta(k, n - k + 1) at alpha/2, high = Beta(k + 1, n - k) at 1 - alpha/2
    for k, n in ((1, 10), (7, 30), (23, 30), (50, 400), (167, 400)):
        low, high = exact_interval(k, n)
        assert low == pytest.approx(stats.beta.ppf(0.025, k, n - k + 1), rel=1e-9)
        assert high == pytest.approx(stats.beta.ppf(0.975, k + 1, n - k), rel=1e-9)
    low, high = exact_interval(0, 50)  # no event: the upper bound 1 - 0.025 ** (1 / n)
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 50), rel=1e-9)
    low, high = exact_interval(50, 50)
    assert high == 1.0 and low == pytest.approx(0.025 ** (1 / 50), rel=1e-9)
    assert all(math.isnan(v) for v in exact_interval(0, 0))


@pytest.mark.parametrize("p", [0.02, 0.2453, 0.4173, 0.9])
def test_coverage_of_200_seeded_replications(p):
    rng = np.random.default_rng(20261224)
    n = 100
    covered = 0
    for k in rng.binomial(n, p, size=200):
        low, high = exact_interval(int(k), n)
        covered += low <= p <= high
    assert covered / 200 >= 0.91


def test_cases_for_a_stated_bound():
    for bound in (0.01, 0.03, 0.1):
        n = cases_for_bound(bound)
        assert exact_interval(0, n)[1] <= bound < exact_interval(0, n - 1)[1]
    assert cases_for_bound(0.01) == pytest.approx(3.7 / 0.01, rel=0.02)  # about 3.7 / bound


def _pairs(rows):
    return pd.DataFrame(rows, columns=["case_id", "atmosphere.turbulence.seed", "aircraft.mass",
                                       "outcome_simplified", "outcome_full", "verdict"])


PAIRS = _pairs([
    ("a", 1, 9300.0, "tracking", "tracking", "transfers"),
    ("b", 2, 9300.0, "tracking", "lost", "unconservative"),
    ("c", 3, 9300.0, "tracking", "departed", "unconservative"),
    ("d", 1, 9400.0, "lost", "tracking", "conservative"),
    ("e", 2, 9400.0, "lost", "lost", "fails_on_both"),
    ("f", 3, 9400.0, "failed", "tracking", "failed_run"),
])


def test_events_of_a_sampled_study():
    table = event_probabilities(PAIRS, {"sample": {"method": "lhs"}})
    assert list(table.index) == list(EVENTS)
    assert list(table.columns) == ["k", "n", "p", "low", "high"]
    assert table.loc["F_not_tracking", "k"] == 3 and table.loc["F_departed", "k"] == 1
    assert table.loc["S_not_tracking", "k"] == 3 and table.loc["unconservative", "k"] == 2
    assert (table["n"] == 6).all() and table.loc["unconservative", "p"] == pytest.approx(2 / 6)
    assert (table.loc["unconservative", ["low", "high"]].to_numpy()
            == pytest.approx(exact_interval(2, 6)))


def test_events_per_group_of_seeds():
    table = event_probabilities(PAIRS, {"grid": {"aircraft.mass": [9300, 9400]}, "seeds": 3},
                                inputs=["aircraft.mass", "atmosphere.turbulence.seed"])
    assert table.index.names == ["group", "event"]
    groups = list(dict.fromkeys(table.index.get_level_values("group")))
    assert groups == ["aircraft.mass=9300.0", "aircraft.mass=9400.0"]
    assert table.loc[("aircraft.mass=9300.0", "unconservative"), "k"] == 2
    assert (table["n"] == 3).all()
    assert event_table(PAIRS.iloc[3:]).equals(table.xs("aircraft.mass=9400.0", level="group"))


@pytest.mark.parametrize("study", [{"grid": {"aircraft.mass": [1, 2]}}, {"search": {}}, {},
                                   {"sample": {"method": "sobol"}}])
def test_chosen_cases_get_no_interval(study):
    assert design_of(study) is None
    with pytest.raises(ValueError, match="no probabilities and get no interval"):
        event_probabilities(PAIRS, study)


# ------------------------------------------------------------------ known answers on the models
@pytest.mark.slow
@pytest.mark.parametrize("law, expected", [
    ("[45000, 45400]", {"F_not_tracking": 0.4173, "unconservative": 0.2453}),
    ("{normal: [45200, 100]}", {"F_not_tracking": 0.306, "unconservative": 0.208}),
])
def test_intervals_of_a_sampled_thrust_cover_the_reference(tmp_path, law, expected):
    # the reference: the probabilities of the bisected band edges of an independent implementation
    # (nominal case, one period) under the sampled thrust
    import clfstudy
    from clfstudy.study import parse_study

    study = parse_study(f"name: p\nsample: {{method: uniform, n: 400, seed: 1, ranges: "
                        f"{{engine.thrust: {law}}}}}\n")
    clfstudy.run_study(study, tmp_path / "p", jobs=2)
    table = clfstudy.load(tmp_path / "p").probabilities()
    for event, p in expected.items():
        assert table.loc[event, "n"] == 400
        assert table.loc[event, "low"] <= p <= table.loc[event, "high"], (event, table.loc[event].to_dict())
