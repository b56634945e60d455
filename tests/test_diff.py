"""Two real results directories (studies/quick.yaml at two tolerances): clfstudy diff, matched by id
and by inputs, against the trajectories themselves; and a case's page as a Figure."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import _cases

import clfstudy
from clfstudy.adequacy import si_tolerances
from clfstudy.cli import main
from clfstudy.run.runner import run_study
from clfstudy.study import load_study

ROOT = Path(__file__).resolve().parents[1]
BY = ["aircraft.CY_dm", "engine.thrust"]


@pytest.fixture(scope="module")
def real_pair(tmp_path_factory):
    """studies/quick.yaml run as it is (rtol 1e-7) and at rtol 1e-9 (other case ids)."""
    root = tmp_path_factory.mktemp("pair")
    text = (ROOT / "studies" / "quick.yaml").read_text()
    tight = text.replace("rtol: 1.0e-7, atol: 1.0e-9", "rtol: 1.0e-9, atol: 1.0e-11")
    assert tight != text
    (root / "tight.yaml").write_text(tight)
    run_study(load_study(ROOT / "studies" / "quick.yaml"), root / "a", backend="serial")
    run_study(load_study(root / "tight.yaml"), root / "b", backend="serial")
    return root / "a", root / "b"


def test_a_directory_against_itself_differs_nowhere(real_pair):
    a, _ = real_pair
    same = clfstudy.diff(a, a)
    assert len(same.cases) == 4 and not same.only_a and not same.only_b
    assert same.largest == 0.0 and not same.changed and same.times_differ == 0


def test_other_tolerances_match_by_inputs_not_by_id(real_pair):
    a, b = real_pair
    by_id = clfstudy.diff(a, b)
    assert len(by_id.cases) == 0 and len(by_id.only_a) == len(by_id.only_b) == 4
    result = clfstudy.diff(a, b, by=BY)
    assert len(result.cases) == 4 and result.times_differ == 0
    assert result.channels == ("theta", "pitch", "alpha", "q", "v")
    # every figure is the largest |A - B| / tol over the samples, computed here again
    ra, rb = clfstudy.load(a), clfstudy.load(b)
    tol = si_tolerances(ra.manifest["tolerances"])
    for case in result.cases:
        for model in ("simplified", "full"):
            ta = ra.trajectories(case_id=case.case_a, model=model)
            tb = rb.trajectories(case_id=case.case_b, model=model)
            for ch in result.channels:
                n = min(len(ta), len(tb))
                expected = np.max(np.abs(ta[ch].to_numpy()[:n] - tb[ch].to_numpy()[:n])) / tol[ch]
                assert case.differences[(model, ch)] == pytest.approx(expected, rel=1e-12, abs=0)
    assert 0 < result.largest < 1  # a tighter tolerance moves the runs by less than a tolerance
    frame = result.to_pandas()
    assert list(frame[BY].itertuples(index=False, name=None)) == [
        (c.key[BY[0]], c.key[BY[1]]) for c in result.cases]
    assert frame["largest"].max() == result.largest
    assert frame.attrs["units"]["theta_full"] == "tolerance units"


def test_the_cli_prints_the_table_and_json(real_pair):
    a, b = real_pair
    cli = CliRunner()
    shown = cli.invoke(main, ["diff", str(a), str(b), "--by", ",".join(BY)])
    assert shown.exit_code == 0, shown.output + shown.stderr
    assert "4 cases matched by aircraft.CY_dm, engine.thrust; 0 only in A, 0 only in B" in shown.output
    assert "largest difference: " in shown.output and "theta_full" in shown.output
    data = json.loads(cli.invoke(main, ["diff", str(a), str(b), "--by", ",".join(BY),
                                        "--json"]).stdout)
    assert data["n_matched"] == 4 and len(data["cases"]) == 4
    assert data["largest"] == pytest.approx(clfstudy.diff(a, b, by=BY).largest)
    bad = cli.invoke(main, ["diff", str(a), str(b), "--by", "aircraft.CY_dmm"])
    assert bad.exit_code == 2 and "did you mean 'aircraft.CY_dm'?" in bad.stderr
    loose = cli.invoke(main, ["diff", str(a), str(b), "--by", "engine.thrust"])
    assert loose.exit_code == 2 and "does not tell the cases of A apart" in loose.stderr


def _verdict_by_rtol(case, *, models, tolerances, channels):
    """:func:`_cases.fake_case` whose pairs are adequate exactly when rtol < 1e-8 (both models track:
    ``transfers`` then, else ``transfers_differs``)."""
    out = _cases.fake_case(case, models=models, tolerances=tolerances, channels=channels)
    out.pair["adequate"] = case.inputs["simulation.rtol"] < 1e-8
    out.pair["verdict"] = "transfers" if out.pair["adequate"] else "transfers_differs"
    return out


def test_other_output_times_are_compared_where_both_have_samples(tmp_path):
    # the fake's trajectories depend on mass and thrust only: on the common times they agree
    coarse = _cases.study_yaml("coarse").replace("dt_out: 0.05", "dt_out: 0.1, rtol: 1.0e-9")
    fine = _cases.study_yaml("fine")
    for name, text in (("coarse", coarse), ("fine", fine)):
        (tmp_path / f"{name}.yaml").write_text(text)
        run_study(load_study(tmp_path / f"{name}.yaml"), tmp_path / name, backend="serial",
                  case_fn=_verdict_by_rtol)
    result = clfstudy.diff(tmp_path / "fine", tmp_path / "coarse", by=["aircraft.mass", "engine.thrust"])
    assert len(result.cases) == 6 and result.times_differ == 6
    assert result.largest == 0.0
    assert all(c.n_common == 2 * 21 for c in result.cases)  # t = 0, 0.1, ..., 2.0 per model
    assert len(result.changed) == 6  # adequate at rtol 1e-9, not at the default 1e-8
    assert {(c.verdict_a, c.verdict_b) for c in result.changed} == {("transfers_differs", "transfers")}
    text = CliRunner().invoke(main, ["diff", str(tmp_path / "fine"), str(tmp_path / "coarse"),
                                     "--by", "aircraft.mass,engine.thrust"]).output
    assert "the output times differ in 6 cases: compared on the times both have" in text
    assert "verdicts changed: 6" in text


def test_plot_case_is_the_case_page(real_pair):
    from matplotlib.figure import Figure

    a, _ = real_pair
    results = clfstudy.load(a)
    cid = results.case_ids()[1]
    fig = results.plot_case(cid)
    assert isinstance(fig, Figure) and len(fig.axes) >= 4
    assert cid in fig.get_suptitle()
    with pytest.raises(ValueError, match=r"no case 'nope'"):
        results.plot_case("nope")
