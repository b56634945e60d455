"""rerun and show: one stored case again and its page; unknown ids are exit 2 with a hint."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from clfstudy.casework import CaseNotFound, rerun_case, show_case  # noqa: E402
from clfstudy.cli import main  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import parse_study  # noqa: E402

STUDY = """name: edge
grid: {engine.thrust: [42000, 44000]}
simulation: {t_end: 10.0, dt_out: 0.05}
refine: {target: tracking_simplified, axes: [engine.thrust], tolerance: {engine.thrust: 500}, max_cases: 4}
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("cw") / "edge"
    run_study(parse_study(STUDY), out, backend="serial")
    return out


def test_rerun_in_memory_at_a_finer_output_step_matches_the_stored_run(results):
    runs = pd.read_parquet(results / "runs.parquet")
    case_id = runs["case_id"].iloc[0]
    outcome = rerun_case(results, case_id, dt_out=0.01)
    stored = pd.read_parquet(results / "trajectories", filters=[("case_id", "==", case_id)])
    for model, run in outcome.trajectories.items():
        assert len(run) == 1001  # 10 s at 0.01 s
        mine = stored[stored["model"].astype(str) == model].sort_values("t")
        # every fifth sample of the rerun is a stored sample (the same integration, dense output)
        assert abs(run["theta"][::5] - mine["theta"].to_numpy()).max() < 1e-9


def test_rerun_into_a_directory_and_show_through_the_cli(results, tmp_path):
    case_id = pd.read_parquet(results / "runs.parquet")["case_id"].iloc[0]
    cli = CliRunner()
    got = cli.invoke(main, ["rerun", str(results), case_id, "--rtol", "1e-10", "--out", str(tmp_path / "again")])
    assert got.exit_code == 0, got.output
    again = pd.read_parquet(tmp_path / "again" / "runs.parquet")
    assert (again["simulation.rtol"] == 1e-10).all() and len(again) == 2
    got = cli.invoke(main, ["show", str(results), case_id])
    assert got.exit_code == 0, got.output
    png = Path(got.output.strip().splitlines()[-1])
    assert png.exists() and png.stat().st_size > 10_000 and png.parent.name == "report"


def test_an_unknown_case_is_exit_2_with_the_nearest_id(results):
    case_id = pd.read_parquet(results / "runs.parquet")["case_id"].iloc[0]
    wrong = case_id[:-1] + ("0" if case_id[-1] != "0" else "1")
    for command in ("rerun", "show"):
        got = CliRunner().invoke(main, [command, str(results), wrong])
        assert got.exit_code == 2
        assert f"no case '{wrong}'; did you mean '{case_id}'?" in got.output
    with pytest.raises(CaseNotFound, match="no case 'nope'"):
        show_case(results, "nope")


def test_a_refinement_case_can_be_rerun(results):
    runs = pd.read_parquet(results / "runs.parquet")
    refined = runs.loc[runs["refine_round"] > 0, "case_id"].iloc[-1]
    outcome = rerun_case(results, refined)
    assert {r["model"] for r in outcome.runs} == {"simplified", "full"}
    assert outcome.runs[0]["engine.thrust"] == runs.loc[runs["case_id"] == refined, "engine.thrust"].iloc[0]


def test_a_bad_dt_out_is_refused_with_the_fix(results):
    case_id = pd.read_parquet(results / "runs.parquet")["case_id"].iloc[0]
    got = CliRunner().invoke(main, ["rerun", str(results), case_id, "--dt-out", "0.03"])
    assert got.exit_code == 2 and "not a whole number of dt_out" in got.output


def test_a_stored_row_gives_back_the_case_tree_and_id(results):
    """What rerun falls back on for a case stored by another version of the code."""
    from clfstudy.casework import tree_from_inputs, study_cases
    from clfstudy.study import check_case, make_case

    _, cases = study_cases(results)
    runs = pd.read_parquet(results / "runs.parquet")
    for case in cases:
        row = runs[runs["case_id"] == case.case_id].iloc[0].to_dict()
        assert make_case(check_case(tree_from_inputs(row)), 0).case_id == case.case_id
