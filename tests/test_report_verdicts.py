"""The answer tables: counts that add up, the S x F table, exact intervals, the Jaccard overlap."""
from __future__ import annotations


import pandas as pd
import pytest

from clfstudy.adequacy import SEVERITY_ORDER
from clfstudy.report.verdicts import (VERDICT_ORDER, adequacy_among_both_track, answer_lines, contingency,
                                      group_verdicts, jaccard, verdict_distribution)


def _pairs(rows):
    return pd.DataFrame(rows, columns=["case_id", "outcome_simplified", "outcome_full", "transfer",
                                       "adequate", "verdict"])


PAIRS = _pairs([
    ("a", "tracking", "tracking", "both_track", True, "transfers"),
    ("b", "tracking", "tracking", "both_track", False, "transfers_differs"),
    ("c", "tracking", "tracking", "both_track", None, "transfers_unchecked"),
    ("d", "tracking", "lost", "unconservative", False, "unconservative"),
    ("e", "tracking", "departed", "unconservative", False, "unconservative"),
    ("f", "lost", "tracking", "conservative", False, "conservative"),
    ("g", "lost", "lost", "neither", True, "fails_on_both"),
    ("h", "failed", "tracking", "failed", False, "failed_run"),
])


def test_distribution_counts_every_class_in_severity_order():
    dist = verdict_distribution(PAIRS, intervals=True)
    assert tuple(dist["verdict"]) == VERDICT_ORDER == SEVERITY_ORDER
    assert dist.iloc[0]["verdict"] == "failed_run" and dist.iloc[0]["count"] == 1
    assert dist.iloc[1]["verdict"] == "unconservative" and dist.iloc[1]["count"] == 2
    assert dist["count"].sum() == len(PAIRS)
    assert dist["fraction"].sum() == pytest.approx(1.0)
    assert (dist["low"] <= dist["fraction"]).all() and (dist["fraction"] <= dist["high"]).all()


def test_a_grid_gets_no_interval():
    dist = verdict_distribution(PAIRS)  # the cases are chosen: the fractions are no probabilities
    assert dist["low"].isna().all() and dist["high"].isna().all()
    assert not any("interval" in line for line in answer_lines(PAIRS))
    assert any("95 % interval" in line for line in answer_lines(PAIRS, intervals=True))


def test_unknown_class_is_listed_not_hidden():
    extra = pd.concat([PAIRS, _pairs([("z", "lost", "lost", "neither", None, "something_new")])])
    dist = verdict_distribution(extra)
    assert dist["verdict"].iloc[-1] == "something_new" and dist["count"].sum() == len(extra)


def test_contingency_is_the_cross_tabulation():
    table = contingency(PAIRS)
    expected = pd.crosstab(PAIRS["outcome_simplified"], PAIRS["outcome_full"])
    for s in expected.index:
        for f in expected.columns:
            assert table.loc[s, f] == expected.loc[s, f]
    assert table.to_numpy().sum() == len(PAIRS)
    assert list(table.index[:4]) == ["tracking", "lost", "departed", "failed"]


def test_group_verdicts_fractions_per_group():
    groups = [("first", ["a", "b", "c", "d"]), ("second", ["e", "f", "g", "h"])]
    table = group_verdicts(PAIRS, groups)
    for label, ids in groups:
        sub = table[table["group"] == label]
        assert sub["k"].sum() == len(ids) and (sub["n"] == len(ids)).all()
        assert sub["fraction"].sum() == pytest.approx(1.0)
    first = table[(table["group"] == "first") & (table["verdict"] == "unconservative")].iloc[0]
    assert first["k"] == 1 and first["fraction"] == 0.25


def test_adequacy_among_both_track_ignores_unjudged():
    assert adequacy_among_both_track(PAIRS) == (1, 2, 3)


def test_jaccard_of_tracking_sets():
    value, n_s, n_f = jaccard(PAIRS)
    s = {"a", "b", "c", "d", "e"}
    f = {"a", "b", "c", "f", "h"}
    assert (n_s, n_f) == (len(s), len(f))
    assert value == pytest.approx(len(s & f) / len(s | f))


def test_answer_lines_name_every_class_and_the_table():
    text = "\n".join(answer_lines(PAIRS))
    for cls in VERDICT_ORDER:
        assert cls in text
    assert "adequate among both-tracking pairs: 1/2 (1 unjudged" in text
    assert "S \\ F" in text
