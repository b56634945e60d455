"""The answer everywhere (spec v4): one severity order, the verdict in words on every case page,
the worst-unconservative page, verdict counts in the done line, the repr and ``--json``, rerun's
verdict against the stored one, binomial intervals only for a random sample."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pypdf
import pytest
from click.testing import CliRunner

import clfstudy
from clfstudy import store
from clfstudy.adequacy import SEVERITY_ORDER, VERDICTS, verdict_counts
from clfstudy.cli import main
from clfstudy.report import build_report, make_context
from clfstudy.report.cases import fig_case
from clfstudy.report.verdicts import answer_lines, by_severity, verdict_sentence
from clfstudy.run.runner import run_study
from clfstudy.study import study_from_mapping


def test_the_severity_order_is_every_verdict_once_worst_first():
    assert SEVERITY_ORDER == ("failed_run", "unconservative", "fails_on_both", "conservative",
                              "transfers_differs", "transfers_unchecked", "transfers")
    assert sorted(SEVERITY_ORDER) == sorted(VERDICTS)
    counts = verdict_counts(["transfers", "unconservative", None, "transfers", float("nan")])
    assert list(counts) == list(SEVERITY_ORDER) and counts["transfers"] == 2 and sum(counts.values()) == 3


def test_by_severity_sorts_by_class_then_by_the_full_models_track_error():
    pairs = pd.DataFrame({"case_id": list("abcdefg"),
                          "verdict": ["transfers", "unconservative", "failed_run", "unconservative",
                                      "conservative", "unconservative", "fails_on_both"],
                          "track_error_full": [0.1, 1.5, np.nan, 4.0, 0.2, np.nan, 3.0]})
    assert list(by_severity(pairs)["case_id"]) == ["c", "d", "b", "f", "g", "e", "a"]


def test_the_verdict_sentence_says_both_outcomes():
    pair = {"verdict": "unconservative", "outcome_simplified": "tracking", "track_error_simplified": 0.6213,
            "outcome_full": "lost", "t_lost_full": 23.44, "track_error_full": 1.8}
    assert verdict_sentence(pair) == ("unconservative: S tracks (0.62 of the tolerance), "
                                      "F lost at 23.4 s (1.80 tolerances)")
    pair = {"verdict": "fails_on_both", "outcome_simplified": "departed", "t_departed_simplified": 11.7017,
            "height_loss_simplified": 0.0, "outcome_full": "departed", "t_departed_full": 11.65,
            "height_loss_full": 420.4}
    assert verdict_sentence(pair) == ("fails_on_both: S departed at 11.7 s, "
                                      "F departed at 11.7 s, 420 m height lost")
    assert verdict_sentence({"verdict": "failed_run", "outcome_simplified": "failed",
                             "status_simplified": "solver_failed", "outcome_full": "tracking",
                             "track_error_full": 0.5}) == ("failed_run: S failed (solver_failed), "
                                                           "F tracks (0.50 of the tolerance)")


def test_a_grid_gets_no_binomial_interval_a_sample_does():
    pairs = pd.DataFrame({"verdict": ["transfers", "unconservative", "transfers"],
                          "transfer": ["both_track", "unconservative", "both_track"],
                          "adequate": [True, False, True],
                          "outcome_simplified": ["tracking"] * 3,
                          "outcome_full": ["tracking", "lost", "tracking"]})
    grid = "\n".join(answer_lines(pairs))
    assert "interval" not in grid and "[" not in grid.split("run outcomes")[0]
    sample = "\n".join(answer_lines(pairs, intervals=True))
    assert "95 % interval" in sample and "[" in sample
    # the lines list the classes worst first
    rows = [line.split()[0] for line in grid.splitlines()[2:9]]
    assert rows == list(SEVERITY_ORDER)


@pytest.fixture(scope="module")
def unconservative(tmp_path_factory, compiled_kernels):
    """Two thrusts over one period: 45 315 N, where S tracks and F loses tracking
    (``unconservative``), and the nominal 45 200 N."""
    study = study_from_mapping({"name": "uncons", "grid": {"engine.thrust": [45200.0, 45315.0]}})
    out = tmp_path_factory.mktemp("answer") / "uncons"
    summary = run_study(study, out, jobs=1, backend="serial")
    return out, summary


def test_the_worst_unconservative_case_page_opens_with_the_verdict(unconservative):
    out, summary = unconservative
    res = store.load(out)
    pairs = res.pairs.set_index("engine.thrust")
    assert pairs.loc[45315.0, "verdict"] == "unconservative"
    case_id = pairs.loc[45315.0, "case_id"]
    ctx = make_context(res)
    assert ctx.roles["worst_unconservative"] == case_id and "worst_conservative" not in ctx.roles
    paths = build_report(out, formats=("pdf",), strict=True)
    reader = pypdf.PdfReader(paths[0])
    pages = [p.extract_text() for p in reader.pages]
    page = next(t for t in pages if "worst unconservative" in t)
    t_lost = float(pairs.loc[45315.0, "t_lost_full"])
    sentence = (f"unconservative: S tracks ({float(pairs.loc[45315.0, 'track_error_simplified']):.2f} of "
                f"the tolerance), F lost at {t_lost:.1f} s")
    assert sentence in " ".join(page.split()), page[:400]
    # the time panels mark F's loss of tracking where it happened
    fig = fig_case(ctx, "worst_unconservative")
    lines = [a for ax in fig.axes for a in ax.get_lines() if a.get_gid() == "marker:lost"]
    assert lines and all(line.get_xdata()[0] == pytest.approx(t_lost) for line in lines)
    assert summary.verdicts == {**dict.fromkeys(SEVERITY_ORDER, 0), "unconservative": 1,
                                pairs.loc[45200.0, "verdict"]: 1}
    assert "verdicts: unconservative 1" in repr(res)


def test_rerun_states_its_verdict_against_the_stored_one(unconservative, monkeypatch, tmp_path):
    out, _ = unconservative
    monkeypatch.chdir(tmp_path)
    case_id = store.load(out).pairs.set_index("engine.thrust").loc[45315.0, "case_id"]
    result = CliRunner().invoke(main, ["rerun", str(out), case_id])
    assert result.exit_code == 0, result.output
    assert "verdict: unconservative: S tracks (" in result.output
    assert "stored verdict: unconservative: S tracks (" in result.output
    assert "(the same class)" in result.output


def test_a_departed_pair_has_its_page_and_severity(tmp_path, compiled_kernels):
    out = clfstudy.run_pair({"engine": {"schedule": [[0, 45200], [5, 22600]]}})
    assert out.verdict == "fails_on_both"
    sentence = verdict_sentence(out.pair)
    assert sentence.startswith("fails_on_both: S departed at 11.7 s") and "F departed at 11.7 s" in sentence
    assert all(math.isfinite(out.pair[f"t_departed_{m}"]) for m in ("simplified", "full"))
