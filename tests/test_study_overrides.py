"""Overrides (PATH=VALUE), linspace, engine.failure sweeps, all problems at once and the warnings of a study."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

import _cases
from clfstudy.cli import main
from clfstudy.study import StudyError, load_study, parse_study, resolved_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
QUICK = STUDIES / "quick.yaml"


def inputs(study, path):
    return [c.inputs[path] for c in study.cases]


# ---------------------------------------------------------------- overrides
def test_a_scalar_override_sets_every_case_and_removes_its_axis():
    s = load_study(QUICK, overrides=["aircraft.CY_dm=0.5"])
    assert len(s.cases) == 2
    assert inputs(s, "aircraft.CY_dm") == [0.5, 0.5]
    assert inputs(s, "engine.thrust") == [45200.0, 45652.0]
    assert list(s.axes) == ["engine.thrust"]
    # the mapping form of the Python API is the same code path
    assert load_study(QUICK, overrides={"aircraft.CY_dm": 0.5}).study_hash == s.study_hash
    assert load_study(QUICK, overrides={"aircraft": {"CY_dm": 0.5}}).study_hash == s.study_hash


def test_a_list_override_replaces_an_axis_in_place_and_linspace_makes_one():
    s = load_study(QUICK, overrides=["aircraft.CY_dm=[0.1, 0.2, 0.4]"])
    assert list(s.axes) == ["aircraft.CY_dm", "engine.thrust"] and len(s.cases) == 6
    assert sorted(set(inputs(s, "aircraft.CY_dm"))) == [0.1, 0.2, 0.4]
    lin = load_study(QUICK, overrides=["aircraft.mass={linspace: [9200, 9400, 7]}"])
    assert list(lin.axes) == ["aircraft.CY_dm", "engine.thrust", "aircraft.mass"]
    assert lin.axes["aircraft.mass"] == list(np.linspace(9200, 9400, 7))
    assert len(lin.cases) == 4 * 7


def test_linspace_in_a_file_equals_numpy_and_its_num_is_checked():
    s = parse_study("name: l\ngrid:\n  aircraft.mass: {linspace: [9000, 9500, 11]}\n"
                    "zip:\n  engine.thrust: {linspace: [45000, 45600, 3]}\n  aircraft.CY_dm: [0, 0.1, 0.2]\n")
    assert s.axes["aircraft.mass"] == np.linspace(9000, 9500, 11).tolist()
    assert [v[0] for v in s.axes["zip(engine.thrust, aircraft.CY_dm)"]] == np.linspace(45000, 45600, 3).tolist()
    one = parse_study("name: l\ngrid: {aircraft.mass: {linspace: [9000, 9500, 1]}}\n")
    assert one.axes["aircraft.mass"] == [9000.0]  # numpy: num = 1 gives the start
    for bad, said in (("0", "got 0"), ("2.5", "got 2.5"), ("x", "got the string 'x'")):
        with pytest.raises(StudyError, match=r"grid\.aircraft\.mass\.linspace\[2\] \(line 2\): num must be a "
                                             r"whole number >= 1 .*" + said):
            parse_study(f"name: l\ngrid: {{aircraft.mass: {{linspace: [9000, 9500, {bad}]}}}}\n", source="s")
    with pytest.raises(StudyError, match=r"expected \[start, stop, num\]"):
        parse_study("name: l\ngrid: {aircraft.mass: {linspace: [9000, 9500]}}\n")


def test_yaml_1_2_numbers_in_files_and_values():
    s = load_study(QUICK, overrides=["simulation.rtol=1e-9", "simulation.atol=1e-11"])
    assert {c.tree["simulation"]["rtol"] for c in s.cases} == {1e-9}
    text = "name: y\nbase: {initial: {h: 0100}}\n"  # YAML 1.2: a decimal 100, not octal 64
    assert parse_study(text).cases[0].tree["initial"]["h"] == 100.0
    with pytest.raises(StudyError, match=r"adequacy\.enabled \(line 2\): expected true or false, got the "
                                         r"string 'yes'"):
        parse_study("name: y\nadequacy: {enabled: yes}\n")


def test_top_level_settings_are_set_not_swept():
    s = load_study(QUICK, overrides=["models=[full]", "adequacy.channels=[theta, q]", "name=q2"])
    assert s.models == ("full",) and s.channels == ("theta", "q") and s.name == "q2"
    assert len(s.cases) == 4
    # any section's key is set the same way (a section a later version adds included)
    assert load_study(QUICK, overrides=["adequacy.enabled=false"]).adequacy is False
    with pytest.raises(StudyError, match=r"outputs\.every=2 \(from the command line\): unknown key 'outputs'"):
        load_study(QUICK, overrides=["outputs.every=2"], overrides_from="the command line")


def test_a_schedule_override_is_one_value_and_a_list_of_schedules_an_axis():
    one = load_study(QUICK, overrides=["engine.schedule=[[0, 45200], [10, 30000]]"])
    assert len(one.cases) == 2 and "engine.thrust" not in one.axes  # the alternative's axis went
    assert {str(c.tree["engine"]) for c in one.cases} == {"{'schedule': [[0.0, 45200.0], [10.0, 30000.0]]}"}
    two = load_study(QUICK, overrides=["engine.schedule=[[[0, 45200], [10, 30000]], [[0, 45200], [12, 30000]]]"])
    assert len(two.cases) == 4 and len(two.axes["engine.schedule"]) == 2


def test_a_group_override_removes_the_group_axis():
    s = load_study(STUDIES / "gains.yaml", overrides=["gains={a1: -2, a2: -4, a3: -8, a4: -2}"])
    assert {tuple(c.tree["gains"].values()) for c in s.cases} == {(-2.0, -4.0, -8.0, -2.0)}
    assert not any(name.startswith("gains") for name in s.axes)


def test_errors_in_overrides_name_the_override():
    with pytest.raises(StudyError, match=r"aircraft\.CY_dm=x \(from the command line\): expected a finite "
                                         r"number"):
        load_study(QUICK, overrides=["aircraft.CY_dm=x"], overrides_from="the command line")
    with pytest.raises(StudyError, match=r"engine\.thrust=\[1, -2\] \(from the command line\), at \[1\]: got "
                                         r"-2"):
        load_study(QUICK, overrides=["engine.thrust=[1, -2]"], overrides_from="the command line")
    with pytest.raises(StudyError, match=r"'aircraft\.CY_dm' \(from overrides\): expected PATH=VALUE"):
        load_study(QUICK, overrides=["aircraft.CY_dm"])
    with pytest.raises(StudyError, match=r"aircraft\.mas \(from overrides\): unknown key 'mas'; did you mean "
                                         r"'mass'\?"):
        load_study(QUICK, overrides={"aircraft.mas": 9000})


def test_the_merged_study_reads_back_to_the_same_study():
    s = load_study(QUICK, overrides=["aircraft.CY_dm=0.5", "engine.thrust={linspace: [45000, 45400, 3]}",
                                     "description='1e5'"])
    again = parse_study(s.source_text)
    assert again.study_hash == s.study_hash and again.description == "1e5"
    assert s.source_text.startswith(f"# {QUICK}, with these overrides applied:\n#   aircraft.CY_dm=0.5")
    shown = resolved_study(s)
    assert shown["grid"]["engine.thrust"] == [45000.0, 45200.0, 45400.0]
    assert shown["base"] == {"aircraft": {"CY_dm": 0.5}}


# ---------------------------------------------------------------- engine.failure
FAILURE_GRID = """\
name: f
grid:
  engine.thrust: [44748, 45200]
  engine.failure: {t: [8, 16], fraction: [0.75, 0.5]}
"""


def test_a_failure_sweep_has_the_ids_of_the_same_schedules_written_by_hand():
    swept = parse_study(FAILURE_GRID)
    assert len(swept.cases) == 8
    assert list(swept.axes) == ["engine.thrust", "engine.failure.t", "engine.failure.fraction"]
    schedules = [[[0, p], [t, f * p]] for p in (44748, 45200) for t in (8, 16) for f in (0.75, 0.5)]
    by_hand = parse_study(yaml.safe_dump({"name": "h", "grid": {"engine.schedule": schedules}}))
    assert [c.case_id for c in swept.cases] == [c.case_id for c in by_hand.cases]
    assert [c.tree for c in swept.cases] == [c.tree for c in by_hand.cases]
    assert [c.inputs["engine.failure.t"] for c in swept.cases[:4]] == [8.0, 8.0, 16.0, 16.0]
    # one failure in base, and on the command line
    base = parse_study("name: b\nbase: {engine: {thrust: 45200, failure: {t: 12, fraction: 0.5}}}\n")
    assert base.cases[0].tree["engine"] == {"schedule": [[0.0, 45200.0], [12.0, 22600.0]]}
    cli = load_study(QUICK, overrides=["engine.failure={t: [8, 16], fraction: 0.5}"])
    assert len(cli.cases) == 8 and list(cli.axes)[-1] == "engine.failure.t"
    assert {c.tree["engine"]["schedule"][1][1] / c.tree["engine"]["schedule"][0][1] for c in cli.cases} == {0.5}


def test_the_shipped_failure_sweep_meets_the_hand_written_schedules():
    sweep = load_study(STUDIES / "failure_sweep.yaml")
    by_hand = load_study(STUDIES / "engine_failure.yaml")  # its CY_dm 0.3 is the nominal one
    nominal = [c.case_id for c in sweep.cases if c.inputs["engine.thrust"] == 45200.0]
    assert len(nominal) == 8
    assert set(nominal) == {c.case_id for c in by_hand.cases if c.inputs["aircraft.CY_dm"] == 0.3}


def test_a_failure_beside_a_schedule_is_refused():
    with pytest.raises(StudyError, match=r"grid\.engine\.failure \(line 4\): engine\.failure makes the thrust "
                                         r"schedule of every case, so it cannot go beside engine\.schedule"):
        parse_study("name: f\nbase: {engine: {schedule: [[0, 45200], [5, 30000]]}}\ngrid:\n"
                    "  engine.failure: {t: [8], fraction: [0.5]}\n")
    with pytest.raises(StudyError, match=r"expected a fraction of the case's thrust in \(0, 1\]"):
        parse_study("name: f\ngrid: {engine.failure: {t: [8], fraction: [1.5]}}\n")
    with pytest.raises(StudyError, match=r"missing key 'fraction'"):
        parse_study("name: f\ngrid: {engine.failure: {t: [8]}}\n")


# ---------------------------------------------------------------- all problems at once
def test_three_problems_are_said_at_once_in_file_order():
    text = ("name: bad\n"
            "models: [ful]\n"
            "base:\n  aircraft: {mas: 9000}\n"
            "grid:\n  engine.thrust: [45200, -1]\n")
    with pytest.raises(StudyError) as info:
        parse_study(text, source="bad.yaml")
    assert [m.split(":")[1].strip() for m in info.value.messages] == [
        "models[0] (line 2)", "base.aircraft.mas (line 4)", "grid.engine.thrust[1] (line 6)"]
    assert str(info.value).startswith("bad.yaml: 3 problems, in file order:\nbad.yaml: models[0] (line 2)")


def test_the_nested_grid_suggests_the_dotted_path():
    with pytest.raises(StudyError, match=r"grid\.aircraft \(line 3\): a grid key is the dotted path of the "
                                         r"input that varies, not a group of them; write grid: "
                                         r"\{aircraft\.mass: \[9207, 9300\]\}"):
        parse_study("name: n\ngrid:\n  aircraft: {mass: [9207, 9300]}\n")


# ---------------------------------------------------------------- warnings
@pytest.mark.parametrize("text, said", [
    ("base: {engine: {schedule: [[0, 45200], [40, 30000]]}}",
     r"base\.engine\.schedule \(line 2\): in every case, a thrust step at t = 40 s, at or after "
     r"simulation\.t_end = 31\.4 s, does nothing"),
    ("grid: {atmosphere.gust.t_start: [5, 35]}\nbase: {atmosphere: {gust: {w_max: 3}}}",
     r"grid\.atmosphere\.gust\.t_start \(line 2\): in 1 of 2 cases, the gust starts at t = 35 s"),
    ("seeds: 3", r"seeds \(line 2\): in every case, the turbulence seed does nothing without turbulence"),
    ("base: {engine: {schedule: [[0, 45200], [10, 0.75]]}}",
     r"the thrust steps to 0\.75 N at t = 10 s, less than 1 % of the initial 45200 N: if 0\.75 is meant as "
     r"a fraction of the thrust, write engine\.failure: \{t: 10, fraction: 0\.75\}"),
])
def test_inputs_that_do_nothing_are_warned_about(text, said):
    s = parse_study(f"name: w\n{text}\n", source="w.yaml")
    assert len(s.warnings) == 1
    assert s.warnings[0].startswith("w.yaml: ")
    assert __import__("re").search(said, s.warnings[0]), s.warnings[0]


def test_a_study_that_does_something_has_no_warning():
    assert parse_study("name: ok\nseeds: 2\nbase: {atmosphere: {turbulence: {intensity: light}}}\n").warnings == ()
    assert load_study(STUDIES / "engine_failure.yaml").warnings == ()


# ---------------------------------------------------------------- the CLI
@pytest.fixture
def cli(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return CliRunner()


def test_validate_with_overrides_show_and_cases(cli):
    result = cli.invoke(main, ["validate", str(QUICK), "aircraft.CY_dm=0.5"])
    assert result.exit_code == 0, result.output
    assert "cases: 2" in result.output
    cases = cli.invoke(main, ["validate", str(QUICK), "aircraft.CY_dm=0.5", "--cases"])
    lines = cases.output.splitlines()
    assert len(lines) == 2 and lines[0].endswith("engine.thrust=45200") and lines[1].endswith("45652")
    ids = [c.case_id for c in load_study(QUICK, overrides=["aircraft.CY_dm=0.5"]).cases]
    assert [line.split()[0] for line in lines] == ids
    shown = cli.invoke(main, ["validate", str(QUICK), "engine.thrust={linspace: [45000, 45400, 3]}", "--show"])
    assert yaml.safe_load(shown.output)["grid"]["engine.thrust"] == [45000.0, 45200.0, 45400.0]
    bad = cli.invoke(main, ["validate", str(QUICK), "aircraft.CY_dm=x"])
    assert bad.exit_code == 2
    assert "aircraft.CY_dm=x (from the command line): expected a finite number" in bad.stderr


def test_validate_prints_warnings_on_stderr_and_exits_0(cli, tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text("name: w\nseeds: 2\n")
    result = cli.invoke(main, ["validate", str(path)])
    assert result.exit_code == 0
    assert "warning: " in result.stderr and "seed does nothing" in result.stderr
    assert "warning" not in result.stdout


def test_run_with_an_override_then_its_stored_study_resumes_with_nothing_to_do(cli, tmp_path, monkeypatch):
    monkeypatch.setattr("clfstudy.run.pipeline.run_case", _cases.fake_case)
    monkeypatch.setattr("clfstudy.run.pipeline.check_initial_states", lambda cases: None)
    path = _cases.write_study(tmp_path, masses=(9200, 9300))
    first = cli.invoke(main, ["run", str(path), "aircraft.mass=9250", "engine.thrust=[45000, 45100, 45300]",
                              "--out", "res", "--backend", "serial", "--no-report"])
    assert first.exit_code == 0, first.output + first.stderr
    runs = __import__("pandas").read_parquet("res/runs.parquet")
    assert set(runs["aircraft.mass"]) == {9250.0} and len(set(runs["case_id"])) == 3
    again = cli.invoke(main, ["-q", "run", "res/study.yaml", "--out", "res", "--backend", "serial",
                              "--no-report"])
    assert again.exit_code == 0, again.output + again.stderr
    assert "(3 cases resumed)" in again.output


def test_validate_json_carries_the_cases_the_resolved_study_and_every_error(cli, tmp_path):
    import json

    result = cli.invoke(main, ["validate", str(QUICK), "aircraft.CY_dm=0.5", "--json", "--cases", "--show"])
    payload = json.loads(result.stdout)
    assert payload["n_cases"] == 2 and payload["resolved"]["base"] == {"aircraft": {"CY_dm": 0.5}}
    assert [c["inputs"] for c in payload["cases"]] == [{"engine.thrust": 45200.0}, {"engine.thrust": 45652.0}]
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nmodels: [ful]\ngrid: {engine.thrust: [-1]}\n")
    failed = cli.invoke(main, ["validate", str(bad), "--json"])
    assert failed.exit_code == 2
    assert len(json.loads(failed.stdout)["errors"]) == 2


def test_completion_offers_the_paths_of_overrides(cli):
    def complete(words):
        env = {"_CLFSTUDY_COMPLETE": "bash_complete", "COMP_WORDS": words, "COMP_CWORD": "3"}
        return cli.invoke(main, [], prog_name="clfstudy", env=env).output.split()

    assert complete("clfstudy run s.yaml engine.fa") == ["plain,engine.failure="]
    assert "plain,aircraft.CY_dm=" in complete("clfstudy validate s.yaml aircraft.C")
    assert "plain,adequacy.channels=" in complete("clfstudy run s.yaml adequacy.")
