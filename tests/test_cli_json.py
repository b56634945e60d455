"""The command line as scripts use it: flags anywhere, --json, completion, resume hints, dask timeout."""
from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

import _cases  # noqa: E402

from clfstudy.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cli(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return CliRunner()


def _fake_pipeline(monkeypatch, run_case=_cases.fake_case):
    monkeypatch.setattr("clfstudy.run.pipeline.run_case", run_case)
    monkeypatch.setattr("clfstudy.run.pipeline.check_initial_states", lambda cases: None)


def test_global_flags_after_the_subcommand(cli, tmp_path, monkeypatch):
    _fake_pipeline(monkeypatch)
    path = _cases.write_study(tmp_path, masses=(9200,))
    result = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report", "-q"])
    assert result.exit_code == 0, result.output + result.stderr
    assert result.stderr == ""  # quiet: no progress lines
    loud = cli.invoke(main, ["validate", str(path), "-v"])
    assert loud.exit_code == 0 and "cases: 2" in loud.output
    both = cli.invoke(main, ["-q", "report", "results/quick", "-q", "--help"])
    assert both.exit_code == 0 and "--quiet" in both.output


def test_validate_json_is_one_object(cli, tmp_path):
    path = _cases.write_study(tmp_path)
    result = cli.invoke(main, ["validate", str(path), "--json"])
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert data["valid"] is True
    assert (data["n_cases"], data["n_runs"], data["models"]) == (6, 12, ["simplified", "full"])
    assert data["axes"]["aircraft.mass"] == {"n_values": 3, "values": [9200.0, 9300.0, 9400.0]}
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ngrid: {aircraft.mas: [1]}\n")
    result = cli.invoke(main, ["validate", str(bad), "--json"])
    assert result.exit_code == 2
    data = json.loads(result.stdout)
    assert data["valid"] is False and "did you mean 'mass'?" in data["error"]


def test_run_json_has_counts_paths_timings_and_verdicts(cli, tmp_path, monkeypatch):
    _fake_pipeline(monkeypatch)
    path = _cases.write_study(tmp_path)
    result = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report", "--json"])
    assert result.exit_code == 0  # the fake departs for mass 9400: results, not failures
    data = json.loads(result.stdout)  # nothing else on stdout
    assert data["counts"] == {"completed": 10, "departed": 2, "solver_failed": 0, "error": 0}
    # n_failed counts solver_failed and error only: the departed runs are results
    assert (data["n_cases"], data["n_runs"], data["n_failed"], data["exit_code"]) == (6, 12, 0, 0)
    # verdicts: pairs per class, worst first, every class; the adequacy counts under adequacy
    assert list(data["verdicts"]) == ["failed_run", "unconservative", "fails_on_both", "conservative",
                                      "transfers_differs", "transfers_unchecked", "transfers"]
    assert data["verdicts"]["unconservative"] == 2 and sum(data["verdicts"].values()) == 6
    assert data["adequacy"]["pairs"] == 6 and 0 <= data["adequacy"]["adequate"] <= 6
    for key in ("runs", "pairs", "manifest", "units", "trajectories"):
        assert Path(data["files"][key]).exists(), key
    assert data["timings"]["run_s"] > 0 and data["report"] == []
    phases = [data["timings"][k] for k in ("prepare_s", "compute_s", "finish_s")]
    assert all(x >= 0 for x in phases) and sum(phases) == pytest.approx(data["timings"]["run_s"], abs=2e-3)
    bad = cli.invoke(main, ["run", "missing.yaml", "--json"])
    assert bad.exit_code == 2
    failed = json.loads(bad.stdout)
    assert failed["status"] == "failed" and failed["exit_code"] == 2 and "missing.yaml" in failed["error"]


def _interrupting_case(case, *, models, tolerances, channels):
    if case.index == 3:
        raise KeyboardInterrupt
    return _cases.fake_case(case, models=models, tolerances=tolerances, channels=channels)


def test_interrupt_hint_is_a_complete_command(cli, tmp_path, monkeypatch):
    _fake_pipeline(monkeypatch, _interrupting_case)
    path = _cases.write_study(tmp_path)
    args = ["run", str(path), "--backend", "serial", "--out", "somewhere", "--no-report"]
    result = cli.invoke(main, args)
    assert result.exit_code == 130
    hint = result.stderr.split("resume with: ", 1)[1].strip()
    assert shlex.split(hint) == ["clfstudy", *args[:2], "--out", "somewhere", "--backend", "serial",
                                 "--no-report"]
    _fake_pipeline(monkeypatch)
    again = cli.invoke(main, shlex.split(hint)[1:])  # the hint, as given, resumes
    assert again.exit_code == 0 and "(3 cases resumed)" in again.output


def test_shell_completion_is_available_and_documented(cli):
    for shell, marker in (("bash", "complete -o nosort -F"), ("zsh", "compdef"), ("fish", "complete")):
        result = cli.invoke(main, [], prog_name="clfstudy",
                            env={"_CLFSTUDY_COMPLETE": f"{shell}_source"})
        assert marker in result.output, shell
    readme = (ROOT / "README.md").read_text()
    for shell in ("bash", "zsh", "fish"):
        assert f"_CLFSTUDY_COMPLETE={shell}_source" in readme


def test_dask_without_workers_exits_3_after_the_timeout(cli, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    _fake_pipeline(monkeypatch)
    path = _cases.write_study(tmp_path, masses=(9200,))
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=":0",
                                  processes=True) as cluster:  # a scheduler, no worker
        result = cli.invoke(main, ["run", str(path), "--backend", "dask", "--scheduler",
                                   cluster.scheduler_address, "--worker-timeout", "2",
                                   "--no-report"])
    assert result.exit_code == 3, result.output + result.stderr
    assert "has had no worker for" in result.stderr
    assert "waiting for dask workers" in result.stderr  # progress lines meanwhile
    assert "run the same command again to resume" in result.stderr
