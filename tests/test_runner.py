"""Study execution: backends agree bit for bit, resume after SIGKILL, refusals, failure isolation."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.run.runner import (TAPER_BATCHES, RunOptionError, batch_starts,  # noqa: E402
                             default_batch_size, plan_batches,
                             run_study)
from clfstudy.study import load_study  # noqa: E402

pytestmark = pytest.mark.usefixtures("compiled_kernels")  # they run kernels in workers or subprocesses

ROOT = HERE.parent
HELPER_PROCESSES = ("multiprocessing.forkserver", "resource_tracker")
"""Command-line marks of the processes multiprocessing and loky keep for a process's pools."""
SUBPROCESS_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(HERE)])}


def _assert_same_results(a: Path, b: Path) -> None:
    for x, y in zip(_cases.tables(a), _cases.tables(b)):
        if x is None:
            assert y is None
        else:
            assert_frame_equal(x, y, check_exact=True)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study")))


@pytest.fixture(scope="module")
def reference(quick, tmp_path_factory):
    """The uninterrupted serial run that every other run must reproduce."""
    out = tmp_path_factory.mktemp("ref") / "quick"
    summary = run_study(quick, out, backend="serial", case_fn=_cases.fake_case)
    return out, summary


def test_default_batch_size():
    assert default_batch_size(1000, 2) == 64
    assert default_batch_size(10_000, 2) == 64
    assert default_batch_size(100, 2) == 12
    assert default_batch_size(5, 4) == 1


def test_plan_batches_on_a_fixed_grid_split_at_finished_cases():
    class C:
        def __init__(self, i):
            self.case_id = f"c{i}"

    cases = [C(i) for i in range(10)]
    batches = plan_batches(cases, {"c1", "c5", "c6"}, 4)
    assert [[pos for pos, _ in b] for b in batches] == [[0], [2, 3], [4], [7], [8, 9]]
    assert [[pos for pos, _ in b] for b in plan_batches(cases, set(), 4)] == [
        [0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]


@pytest.mark.parametrize("n, size", [(1000, 62), (1000, 64), (130, 16), (17, 8), (7, 8), (100, 6)])
def test_the_batch_grid_tapers_to_quarter_batches_at_the_end(n, size):
    starts = sorted(batch_starts(n, size))
    assert starts[0] == 0 and starts[-1] < n and len(set(starts)) == len(starts)
    sizes = [b - a for a, b in zip(starts, starts[1:] + [n])]
    small = size // 4
    if small < 2:  # no taper: the plain grid
        assert starts == list(range(0, n, size))
        return
    full = [k for k, x in enumerate(sizes) if x == size]
    assert full == list(range(len(full)))  # full batches first, each exactly batch_size
    tail = sizes[len(full):]
    assert all(x <= small for x in tail) and sum(tail) <= (TAPER_BATCHES + 1) * size
    assert sum(tail) >= min(n, TAPER_BATCHES * size)


def test_summary_counts_and_exit_code(reference, quick):
    out, summary = reference
    assert summary.n_cases == 6 and summary.n_runs == 12 and summary.n_skipped == 0
    assert summary.counts == {"completed": 10, "departed": 2, "solver_failed": 0, "error": 0}
    assert summary.exit_code == 0  # departed runs are results, not failures
    assert summary.n_failed == 0  # failed means solver_failed or error: departed runs are results
    assert "runs by status: completed 10, departed 2" in summary.format()
    assert summary.verdicts["unconservative"] == 2 and list(summary.verdicts)[:2] == ["failed_run",
                                                                                       "unconservative"]
    assert "; verdicts: unconservative 2, " in summary.format() and "verdicts: unconservative 2" in repr(summary)


def test_all_completed_exit_code_zero(tmp_path):
    study = load_study(_cases.write_study(tmp_path, "light", masses=(9200, 9300)))
    summary = run_study(study, tmp_path / "out", backend="serial", case_fn=_cases.fake_case)
    assert summary.exit_code == 0
    assert summary.counts["completed"] == 8


def test_loky_equals_serial_in_case_order(reference, quick, tmp_path):
    ref, _ = reference
    loky = run_study(quick, tmp_path / "loky", backend="loky", jobs=2, batch_size=2,
                     case_fn=_cases.fake_case)
    assert loky.counts == reference[1].counts
    _assert_same_results(ref, tmp_path / "loky")
    # the stored order is the case order too, not the order in which batches finished
    runs = pd.read_parquet(tmp_path / "loky" / "runs.parquet")
    assert runs["case_id"].tolist()[::2] == [c.case_id for c in quick.cases]


def test_real_pipeline_serial_loky_dask_are_bit_identical(tmp_path, dask_scheduler):
    """The one proof that the backends agree: the same tables, bit for bit, from each."""
    study = load_study(_cases.write_study(tmp_path, "real", masses=(9300,), thrusts=(45200, 44000)))
    a = run_study(study, tmp_path / "a", backend="serial")
    b = run_study(study, tmp_path / "b", backend="loky", jobs=2, batch_size=1)
    c = run_study(study, tmp_path / "c", backend="dask", scheduler=dask_scheduler)  # the session's cluster
    assert a.counts == b.counts == c.counts
    assert a.counts["completed"] == 4
    _assert_same_results(tmp_path / "a", tmp_path / "b")
    _assert_same_results(tmp_path / "a", tmp_path / "c")
    res = store.load(tmp_path / "a")
    assert len(res.pairs) == 2 and {"B1", "adequate", "reason"} <= set(res.pairs.columns)
    assert len(res.trajectories(model="full")) == 2 * 41


def test_unresolvable_trim_is_refused_before_anything_is_written(tmp_path):
    from clfstudy.study import StudyError

    study = load_study(_cases.write_study(tmp_path, "weak", masses=(9300,), thrusts=(1000,)))
    with pytest.raises(StudyError, match=r"weak.yaml: case 0 \(\w+\): initial.dP: trim has no solution"):
        run_study(study, tmp_path / "never", backend="serial")
    assert not (tmp_path / "never").exists()


def test_exception_in_a_case_becomes_error_rows(quick, tmp_path):
    summary = run_study(quick, tmp_path / "x", backend="loky", jobs=2,
                        case_fn=_cases.flaky_case)
    assert summary.exit_code == 1
    assert summary.counts == {"completed": 8, "departed": 2, "solver_failed": 0, "error": 2}
    res = store.load(tmp_path / "x")
    err = res.runs[res.runs["status"] == "error"]
    assert sorted(err["model"]) == ["full", "simplified"]
    assert set(err["message"]) == {"RuntimeError: boom in the case function"}
    assert set(err["aircraft.mass"]) == {_cases.FAIL_MASS}
    assert len(res.pairs) == 6
    bad = res.pairs[res.pairs["status_full"] == "error"]
    assert len(bad) == 1 and not bad["adequate"].iloc[0]
    # the study went on: every other case has its trajectories
    assert len(res.trajectories()) == 5 * 2 * 41


def test_resume_recomputes_only_unfinished_batches(reference, quick, tmp_path):
    out = tmp_path / "r"
    with pytest.MonkeyPatch.context() as mp:  # the parts as they are before the compaction
        mp.setattr(store, "compact", _cases.tables_only)
        run_study(quick, out, backend="serial", batch_size=2, case_fn=_cases.fake_case)
    # a crash after batch 2's trajectory parts, before its runs part (the done marker)
    (out / "parts" / "runs-00000002.parquet").unlink()
    (out / "runs.parquet").unlink()
    again = run_study(quick, out, backend="serial", batch_size=3, case_fn=_cases.fake_case)
    assert again.n_skipped == 4
    assert again.n_orphans == 3
    _assert_same_results(reference[0], out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["sessions"]) == 2
    # everything done: a third run computes nothing
    third = run_study(quick, out, backend="serial", case_fn=_cases.flaky_case)
    assert third.n_skipped == 6 and third.counts == again.counts


@pytest.mark.slow  # SIGKILL of a run in a subprocess
def test_resume_after_sigkill_gives_the_uninterrupted_results(tmp_path):
    path = _cases.write_study(tmp_path, "kill", masses=list(range(9200, 9400, 25)),
                              thrusts=(45000, 45100, 45200, 45300, 45400))
    study = load_study(path)
    out = tmp_path / "kill"
    code = ("import sys; from clfstudy.study import load_study; from clfstudy.run.runner import "
            "run_study; import _cases; "
            f"run_study(load_study({str(path)!r}), {str(out)!r}, backend='loky', jobs=2, "
            "batch_size=2, case_fn=_cases.slow_case)")
    proc = subprocess.Popen([sys.executable, "-c", code], env={**SUBPROCESS_ENV,
                            _cases.SLEEP_ENV: "0.05"}, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(list((out / "parts").glob("runs-*.parquet"))) < 3:
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        n_done = len(list((out / "parts").glob("runs-*.parquet")))
        assert 3 <= n_done < 20
        assert not (out / "runs.parquet").exists()
        # again, at once: the killed run's workers may still be busy
        summary = run_study(study, out, backend="loky", jobs=2, batch_size=2,
                            case_fn=_cases.fake_case)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the killed run's leftover workers
        except ProcessLookupError:
            pass
    assert summary.n_skipped >= 2 * 3
    assert summary.n_cases == 40
    ref = tmp_path / "ref"
    run_study(study, ref, backend="serial", case_fn=_cases.fake_case)
    _assert_same_results(ref, out)
    traj = pd.read_parquet(out / "trajectories")
    assert not traj.duplicated(["case_id", "model", "t"]).any()
    assert len(traj) == 40 * 2 * 41


def test_interrupt_keeps_finished_batches(reference, quick, tmp_path):
    calls = []

    def interrupted_case(case, **kw):
        calls.append(case.case_id)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return _cases.fake_case(case, **kw)

    out = tmp_path / "i"
    summary = run_study(quick, out, backend="serial", batch_size=2, case_fn=interrupted_case)
    assert summary.interrupted and summary.exit_code == 130
    assert summary.counts["completed"] == 4  # the first batch of two cases
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    again = run_study(quick, out, backend="serial", case_fn=_cases.fake_case)
    assert again.n_skipped == 2 and not again.interrupted
    _assert_same_results(reference[0], out)


def test_loky_ctrl_c_in_the_parent_stops_the_workers_too(tmp_path, monkeypatch):
    """With loky the workers compute and the parent writes; a Ctrl-C sent to the parent (by a
    worker, mid-run) stops the workers as well, keeps what was committed, and the resumed study
    equals the uninterrupted one."""
    import psutil

    before = {p.pid for p in psutil.Process().children(recursive=True)}
    monkeypatch.setenv(_cases.PARENT_ENV, str(os.getpid()))
    monkeypatch.setenv(_cases.MARKER_ENV, str(tmp_path / "worker-ran"))
    monkeypatch.setenv(_cases.SLEEP_ENV, "0.2")
    study = load_study(_cases.write_study(tmp_path, "pw", masses=list(range(9200, 9400, 25)),
                                          thrusts=(45000, 45200)))  # 16 cases, >= 3 s for one process
    out = tmp_path / "p"
    summary = run_study(study, out, backend="loky", jobs=2, batch_size=1,
                        case_fn=_cases.parent_interrupting_case)
    assert (tmp_path / "worker-ran").exists()  # a worker was busy when the parent stopped
    assert summary.interrupted and summary.exit_code == 130
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    # the worker was stopped too: no process of this run outlives it (multiprocessing's fork
    # server and resource trackers stay, by design, for the next pool of this process)

    def workers() -> list:  # (a worker is a child of the fork server, which is our child)
        helpers = {p.pid for p in psutil.Process().children()
                   if any(helper in " ".join(p.cmdline()) for helper in HELPER_PROCESSES)}
        return [p for p in psutil.Process().children(recursive=True)
                if p.pid not in before and p.pid not in helpers]

    psutil.wait_procs(workers(), timeout=10)
    assert [p.pid for p in workers() if p.is_running() and p.status() != psutil.STATUS_ZOMBIE] == []
    monkeypatch.delenv(_cases.PARENT_ENV)
    monkeypatch.setenv(_cases.SLEEP_ENV, "0")
    again = run_study(study, out, backend="loky", jobs=2, batch_size=1, case_fn=_cases.slow_case)
    assert not again.interrupted and again.n_skipped >= 1 and again.n_cases == 16
    ref = tmp_path / "ref"
    run_study(study, ref, backend="serial", case_fn=_cases.fake_case)
    _assert_same_results(ref, out)


def test_other_study_is_refused_and_force_starts_over(reference, tmp_path):
    out = tmp_path / "quick"
    first = load_study(_cases.write_study(tmp_path, "quick"))
    run_study(first, out, backend="serial", case_fn=_cases.fake_case)
    before = (out / "manifest.json").read_text()
    (tmp_path / "b").mkdir()
    other = load_study(_cases.write_study(tmp_path / "b", "quick", masses=(9250,)))
    with pytest.raises(store.ResultsError,
                       match=rf"{re.escape(str(out))} was made by a different study \(hash {first.study_hash}"
                             r".*use --force to start over or --out to write elsewhere"):
        run_study(other, out, backend="serial", case_fn=_cases.fake_case)
    assert (out / "manifest.json").read_text() == before
    summary = run_study(other, out, backend="serial", force=True, case_fn=_cases.fake_case)
    assert summary.n_cases == 2 and summary.n_skipped == 0
    assert json.loads((out / "manifest.json").read_text())["study_hash"] == other.study_hash
    assert len(pd.read_parquet(out / "runs.parquet")) == 4
    assert len(pd.read_parquet(out / "trajectories")) == 4 * 41


def test_not_a_results_dir_is_refused(quick, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    for force in (False, True):  # --force never makes a foreign directory ours
        with pytest.raises(store.ResultsError, match=r"is not empty and is not a clfstudy results "
                                                     r"directory \(it holds notes\.txt\); .*choose another --out$"):
            run_study(quick, tmp_path, backend="serial", case_fn=_cases.fake_case,
                      force=force)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_lock_refuses_a_concurrent_run_and_dies_with_its_holder(quick, tmp_path):
    out = tmp_path / "busy"
    code = (f"from clfstudy.store import RunLock; import sys, time; RunLock({str(out)!r}).acquire(); "
            "print('locked', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], env=SUBPROCESS_ENV,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        busy = rf"{re.escape(str(out))} is in use by another clfstudy run \(pid {holder.pid}\)"
        with pytest.raises(store.ResultsError, match=busy):
            run_study(quick, out, backend="serial", case_fn=_cases.fake_case)
    finally:
        holder.kill()
        holder.wait()
    summary = run_study(quick, out, backend="serial", case_fn=_cases.fake_case)
    assert summary.n_cases == 6
    assert not (out / ".lock").exists()


@pytest.mark.parametrize("kwargs, message", [
    ({"backend": "threads"}, r"backend 'threads' is unknown; expected one of \['loky', 'dask', 'serial'\]"),
    ({"jobs": 0}, r"jobs must be a positive integer or None \(all cores\), got 0"),
    ({"scheduler": "tcp://127.0.0.1:8786"}, r"needs backend 'dask', not 'loky'"),
    ({"batch_size": -1}, r"batch_size must be a positive integer or None, got -1"),
    ({"case_fn": 3}, r"case_fn must be callable, got int"),
])
def test_bad_options_are_refused_before_anything_is_written(quick, tmp_path, kwargs, message):
    with pytest.raises(RunOptionError, match=message):
        run_study(quick, tmp_path / "never", **kwargs)
    assert not (tmp_path / "never").exists()


def test_progress_events_count_every_case_and_failed_run(quick, tmp_path, capsys):
    events = []
    summary = run_study(quick, tmp_path / "p", backend="serial", batch_size=2,
                        case_fn=_cases.fake_case, on_batch=events.append)
    assert [e.done for e in events] == [0, 2, 4, 6]
    assert [e.batch_cases for e in events] == [0, 2, 2, 2]
    assert {e.total for e in events} == {6} and {e.name for e in events} == {"quick"}
    assert events[-1].failed == summary.n_failed == 0  # the fake's two departed runs are results
    assert all(b.elapsed_s >= a.elapsed_s for a, b in zip(events, events[1:]))
    out, err = capsys.readouterr()
    assert out == "" and err == ""  # the library prints nothing


def test_progress_of_a_resumed_run_starts_at_the_finished_cases(reference, quick, tmp_path):
    out = tmp_path / "r"
    calls = []

    def stop_in_batch_3(case, **kw):
        calls.append(case)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return _cases.fake_case(case, **kw)

    assert run_study(quick, out, backend="serial", batch_size=2, case_fn=stop_in_batch_3).interrupted
    events = []
    run_study(quick, out, backend="serial", batch_size=2, case_fn=_cases.fake_case,
              on_batch=events.append)
    assert events[0].done == events[0].initial == 4 and events[-1].done == 6


def test_dask_with_a_scheduler_address(reference, quick, tmp_path, dask_scheduler):
    summary = run_study(quick, tmp_path / "remote", backend="dask",  # the session's cluster
                        scheduler=dask_scheduler, case_fn=_cases.fake_case)
    assert summary.jobs == 2  # the cluster's threads
    _assert_same_results(reference[0], tmp_path / "remote")


def test_preload_runs_in_a_thread_after_the_batches_and_its_errors_are_not_raised(quick, tmp_path):
    import threading

    seen = []

    def preload():
        seen.append(threading.current_thread() is threading.main_thread())
        raise RuntimeError("an optimisation that failed")

    summary = run_study(quick, tmp_path / "p", backend="serial", case_fn=_cases.fake_case, preload=preload)
    assert seen == [False]  # called once, in a thread
    assert summary.exit_code == 0 and not summary.interrupted  # (departed runs are results)
    assert summary.counts["completed"] + summary.counts["departed"] == summary.n_runs
