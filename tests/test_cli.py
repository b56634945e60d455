"""The command line: exit codes 0 / 1 / 2, messages, nothing written on bad input."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import _cases  # noqa: E402

from clfstudy.cli import main  # noqa: E402
from clfstudy.version import __version__  # noqa: E402
from clfstudy.study import load_study  # noqa: E402



@pytest.fixture
def cli(tmp_path, monkeypatch):
    """A CliRunner in an empty current directory."""
    monkeypatch.chdir(tmp_path)
    return CliRunner()


@pytest.fixture
def fake_pipeline(monkeypatch):
    """``clfstudy.run.pipeline.run_case`` replaced by the fake case function (serial runs only)."""
    monkeypatch.setattr("clfstudy.run.pipeline.run_case", _cases.fake_case)
    monkeypatch.setattr("clfstudy.run.pipeline.check_initial_states", lambda cases: None)


def test_version(cli):
    result = cli.invoke(main, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"clfstudy, version {__version__}"


def test_validate_prints_cases_runs_and_axes(cli, tmp_path):
    path = _cases.write_study(tmp_path)
    result = cli.invoke(main, ["validate", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "study: quick - a tiny test study"
    assert "cases: 6" in lines
    assert "models: simplified, full" in lines
    assert "runs: 12" in lines
    assert "  aircraft.mass (3): 9200.0, 9300.0, 9400.0" in lines
    assert "  engine.thrust (2): 45000.0, 45200.0" in lines
    assert list(tmp_path.iterdir()) == [path]  # validate writes nothing


def test_missing_study_file_exit_2_nothing_written(cli, tmp_path):
    result = cli.invoke(main, ["run", "nope.yaml", "--no-report"])
    assert result.exit_code == 2
    assert "nope.yaml" in result.stderr
    assert result.stderr.count("\n") == 1  # one clear message
    assert list(tmp_path.iterdir()) == []
    result = cli.invoke(main, ["validate", "nope.yaml"])
    assert result.exit_code == 2 and "nope.yaml" in result.stderr


def test_invalid_study_exit_2_nothing_written(cli, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ngrid:\n  aircraft.mas: [9300]\n")
    result = cli.invoke(main, ["run", str(path), "--no-report"])
    assert result.exit_code == 2
    assert "aircraft.mas" in result.stderr and "mass" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


@pytest.mark.parametrize("args, message", [
    (["--backend", "threads"], "'threads' is not one of 'loky', 'dask', 'serial'"),
    (["--jobs", "0"], "0 is not in the range x>=1"),
    (["--axes", "aircraft.mas"], "--axes: ['aircraft.mas'] not among the study's axes"),
    (["--scheduler", "tcp://127.0.0.1:1"], "needs backend 'dask', not 'loky'"),
])
def test_bad_options_exit_2_nothing_written(cli, tmp_path, args, message):
    path = _cases.write_study(tmp_path)
    result = cli.invoke(main, ["run", str(path), "--no-report", *args])
    assert result.exit_code == 2
    assert message in result.stderr
    assert list(tmp_path.iterdir()) == [path]


def test_run_writes_results_and_prints_summary(cli, tmp_path, fake_pipeline):
    path = _cases.write_study(tmp_path, masses=(9200, 9300))
    result = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report"])
    assert result.exit_code == 0, result.output + result.stderr
    out = Path("results") / "quick"
    assert f"results: {out}" in result.output
    assert "runs by status: completed 8" in result.output
    assert "pandas.read_parquet('results/quick/runs.parquet')" in result.output
    assert "quick: 4/4 cases (100 %)" in result.stderr  # progress lines without a terminal
    assert len(pd.read_parquet(out / "runs.parquet")) == 8
    # again: everything is resumed, nothing recomputed
    again = cli.invoke(main, ["-q", "run", str(path), "--backend", "serial", "--no-report"])
    assert again.exit_code == 0
    assert "(4 cases resumed)" in again.output
    assert again.stderr == ""  # -q: no progress
    assert again.output.count("\n") == 1  # -q: one summary line, no "read them with"


def test_departed_runs_are_results_exit_0_strict_1(cli, tmp_path, fake_pipeline):
    path = _cases.write_study(tmp_path)  # mass 9400 departs in the fake
    args = ["run", str(path), "--backend", "serial", "--no-report", "--out", "elsewhere"]
    result = cli.invoke(main, args)
    assert result.exit_code == 0, result.output + result.stderr  # the physics studied
    assert "runs by status: completed 10, departed 2; verdicts: unconservative 2, " in result.output
    assert json.loads((tmp_path / "elsewhere" / "manifest.json").read_text())["counts"][
        "departed"] == 2
    strict = cli.invoke(main, args + ["--strict"])  # a no-op resume, held to --strict
    assert strict.exit_code == 1 and "(6 cases resumed)" in strict.output
    assert "verdicts: unconservative 2" in strict.output  # the no-op resume states them too
    # --strict says which runs made it exit 1: the two departed F runs (mass 9400)
    assert "--strict: exit status 1 for 2 runs that departed or lost tracking: " in strict.stderr
    heavy = [c.case_id for c in load_study(path).cases if c.inputs["aircraft.mass"] == 9400.0]
    assert all(f"{cid}/full: departed" in strict.stderr for cid in heavy) and "simplified:" not in strict.stderr
    assert cli.invoke(main, args).exit_code == 0  # and the no-op resume without it


def test_failed_runs_exit_1(cli, tmp_path, monkeypatch):
    monkeypatch.setattr("clfstudy.run.pipeline.run_case", _cases.flaky_case)  # one case raises
    monkeypatch.setattr("clfstudy.run.pipeline.check_initial_states", lambda cases: None)
    path = _cases.write_study(tmp_path)
    result = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report"])
    assert result.exit_code == 1, result.output + result.stderr
    assert "error 2" in result.output


def test_other_study_in_out_dir_exit_2_unchanged(cli, tmp_path, fake_pipeline):
    first = _cases.write_study(tmp_path, masses=(9200,))
    assert cli.invoke(main, ["run", str(first), "--backend", "serial", "--no-report"]).exit_code == 0
    manifest = (tmp_path / "results" / "quick" / "manifest.json").read_text()
    (tmp_path / "b").mkdir()
    second = _cases.write_study(tmp_path / "b", masses=(9250,))
    result = cli.invoke(main, ["run", str(second), "--backend", "serial", "--no-report"])
    assert result.exit_code == 2
    assert "results/quick was made by a different study" in result.stderr
    assert "use --force to start over or --out to write elsewhere" in result.stderr
    assert (tmp_path / "results" / "quick" / "manifest.json").read_text() == manifest
    forced = cli.invoke(main, ["run", str(second), "--backend", "serial", "--no-report", "--force"])
    assert forced.exit_code == 0


def test_report_of_a_missing_results_dir_exit_2(cli):
    result = cli.invoke(main, ["report", "results/none"])
    assert result.exit_code == 2
    assert "results/none: no such results directory" in result.stderr


def test_run_end_to_end_with_the_report(cli, tmp_path):
    path = _cases.write_study(tmp_path, "real", masses=(9300,), thrusts=(45200, 44000))
    result = cli.invoke(main, ["run", str(path), "--jobs", "2"])
    assert result.exit_code == 0, result.output + result.stderr
    assert "  report: results/real/report/report.pdf" in result.output.splitlines()
    assert "drawing the report (2 cases) ..." in result.stderr.splitlines()  # said as it starts
    # the summary's time is the command's: the report's share is in it, and said
    head = next(line for line in result.output.splitlines() if line.startswith("study 'real' done"))
    total, share = (float(x) for x in re.search(r" in ([\d.]+) s, the report ([\d.]+) s", head).groups())
    assert 0 < share <= total
    assert (tmp_path / "results" / "real" / "report" / "report.pdf").stat().st_size > 0
    bad = cli.invoke(main, ["report", "results/real", "--axes", "aircraft.mas"])
    assert bad.exit_code == 2
    assert "aircraft.mas" in bad.stderr


def test_run_with_the_real_pipeline(cli, tmp_path):
    path = _cases.write_study(tmp_path, "real", masses=(9300,), thrusts=(45200, 44000))
    result = cli.invoke(main, ["run", str(path), "--jobs", "2", "--no-report"])
    assert result.exit_code == 0, result.output + result.stderr
    assert "runs by status: completed 4" in result.output
    runs = pd.read_parquet(tmp_path / "results" / "real" / "runs.parquet")
    assert runs["status"].tolist() == ["completed"] * 4


def test_run_refuses_a_case_without_trim_exit_2(cli, tmp_path):
    path = _cases.write_study(tmp_path, "weak", masses=(9300,), thrusts=(1000,))
    result = cli.invoke(main, ["run", str(path), "--no-report"])
    assert result.exit_code == 2
    assert "initial.dP: trim has no solution" in result.stderr
    assert list(tmp_path.iterdir()) == [path]


def test_validate_checks_the_trim_of_every_case_as_run_does(cli, tmp_path):
    path = _cases.write_study(tmp_path, "weak", masses=(9300,), thrusts=(45200, 1000))
    result = cli.invoke(main, ["validate", str(path)])
    assert result.exit_code == 2
    assert "case 1 (" in result.stderr and "initial.dP: trim has no solution" in result.stderr


@pytest.mark.parametrize("text, message", [
    ("name: a\nbase: " + "[" * 600 + "]" * 600 + "\n", "nested more than 32 levels deep"),
    ("name: a\nbase: {aircraft: {mass: " + "9" * 400 + "}}\n", "a whole number of 400 digits"),
    ("name: a\nsimulation: {t_end: 1.0, dt_out: 1.0e-9}\n", "gives 1000000001 output samples per run"),
    ("name: " + "n" * 300 + "\n", "the name has 300 characters, more than 100"),
])
def test_hostile_studies_exit_2_without_a_traceback(cli, tmp_path, text, message):
    path = tmp_path / "hostile.yaml"
    path.write_text(text)
    for command in ("validate", "run"):
        result = cli.invoke(main, [command, str(path), "--no-report"][: 2 if command == "validate" else 3])
        assert result.exit_code == 2, result.output + result.stderr
        assert message in result.stderr
        assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hostile.yaml"]


def test_special_files_exit_2_at_once(cli, tmp_path):
    result = cli.invoke(main, ["validate", "/dev/zero"])
    assert result.exit_code == 2
    assert result.stderr == "Error: /dev/zero: is a character device, not a regular file; give the path of a .yaml file\n"


def test_terminal_escapes_in_the_description_are_not_echoed_raw(cli, tmp_path):
    path = tmp_path / "esc.yaml"
    path.write_text('name: esc\ndescription: "red \\e[31m alert \\a\\u202e done"\n')
    result = cli.invoke(main, ["validate", str(path)])
    assert result.exit_code == 0, result.stderr
    first = result.output.splitlines()[0]
    assert first == "study: esc - red \\x1b[31m alert \\x07\\u202e done"
    assert "\x1b" not in result.output and "\x07" not in result.output


def test_sigterm_is_an_interrupt_exit_130(tmp_path):
    """SIGTERM is handled as Ctrl-C: the finished batches are kept, the manifest says
    interrupted, exit 130 (run in a subprocess: a real signal, the real pipeline)."""
    import os
    import signal
    import subprocess
    import time

    path = _cases.write_study(tmp_path, "term", masses=list(range(9200, 9400, 10)),
                              thrusts=(45000, 45100, 45200))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]),
                                                        str(Path(__file__).parent)])}
    proc = subprocess.Popen([sys.executable, "-m", "clfstudy", "run", str(path), "--out",
                             str(tmp_path / "o"), "--backend", "serial", "--no-report"],
                            env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list((tmp_path / "o" / "parts").glob("runs-*.parquet")):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: the finished batches are kept" in err
    assert "Traceback" not in err
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["status"] == "interrupted"


class _Terminal:
    """A stream that says it is a terminal (for the progress bar)."""

    def __init__(self):
        self.text = ""

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self.text += text
        return len(text)

    def flush(self) -> None:
        pass


def test_the_progress_bar_on_a_terminal_follows_the_run(tmp_path):
    from clfstudy.cli import ProgressView
    from clfstudy.run.runner import run_study
    from clfstudy.study import load_study

    terminal = _Terminal()
    view = ProgressView(quiet=False, verbose=False, stream=terminal)
    run_study(load_study(_cases.write_study(tmp_path)), tmp_path / "bar", backend="serial",
              case_fn=_cases.fake_case, on_batch=view)
    view.close()
    # the two departed runs of the fake are results, not failures: "failed" is solver_failed or error
    assert "quick: 100%" in terminal.text and "6/6" in terminal.text and "failed=0" in terminal.text


def test_quiet_draws_nothing_and_verbose_a_line_per_batch(tmp_path):
    from clfstudy.cli import ProgressView
    from clfstudy.run.runner import run_study
    from clfstudy.study import load_study

    study = load_study(_cases.write_study(tmp_path))
    quiet, verbose = _Terminal(), _Terminal()
    verbose.isatty = lambda: False
    run_study(study, tmp_path / "q", backend="serial", batch_size=1, case_fn=_cases.fake_case,
              on_batch=ProgressView(quiet=True, verbose=False, stream=quiet))
    run_study(study, tmp_path / "v", backend="serial", batch_size=1, case_fn=_cases.fake_case,
              on_batch=ProgressView(quiet=False, verbose=True, stream=verbose))
    assert quiet.text == ""
    lines = verbose.text.splitlines()
    assert [line.split(" cases")[0] for line in lines] == [f"quick: {k}/6" for k in range(1, 7)]
    assert lines[-1].startswith("quick: 6/6 cases (100 %), 0 failed runs")  # departed: results


def test_first_use_says_the_kernels_compile_before_it_starts(cli, tmp_path, fake_pipeline, monkeypatch):
    monkeypatch.setattr("clfstudy.sim._numba_cache.cache_is_cold", lambda: True)
    path = _cases.write_study(tmp_path, masses=(9200,))
    result = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report"])
    assert result.exit_code == 0, result.output + result.stderr
    first = result.stderr.splitlines()[0]  # before the progress of the first case
    assert first.startswith("compiling the simulation kernels (once per installed version; about ")
    quiet = cli.invoke(main, ["run", str(path), "--backend", "serial", "--no-report", "-q",
                              "--out", "other"])
    assert quiet.exit_code == 0 and quiet.stderr == ""
