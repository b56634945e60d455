"""Fault injection: every file kind the tool writes, damaged in every way, and kills at several
points of a run.  Each case ends either in results identical to an uninterrupted run or in exit
status 2 / 3 with a message naming the file; never in silent loss.

The study is tiny (6 cases, 2 models, 41 samples, the fake case function of ``_cases``), so
the whole file runs in seconds.
"""
from __future__ import annotations

import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.cli import main  # noqa: E402
from clfstudy.run.runner import EnvironmentFailure, run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

SUBPROCESS_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)])}
BATCH = 2  # cases per batch: three batches (ids 00000000, 00000002, 00000004)


def _same(a: Path, b: Path) -> None:
    for x, y in zip(_cases.tables(a), _cases.tables(b)):
        if x is None:
            assert y is None
        else:
            assert_frame_equal(x, y, check_exact=True)


def _run(study, out, **kw):
    return run_study(study, out, backend="serial", batch_size=BATCH, case_fn=_cases.fake_case, **kw)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study")))


@pytest.fixture(scope="module")
def reference(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "quick"
    _run(study, out)
    return out


@pytest.fixture
def caplog(caplog):
    """pytest's caplog, also fed by the "clfstudy" logger (which the CLI stops propagating)."""
    logger = logging.getLogger("clfstudy")
    level, propagate = logger.level, logger.propagate
    logger.addHandler(caplog.handler)
    logger.propagate = False  # each record once
    yield caplog
    logger.removeHandler(caplog.handler)
    logger.setLevel(level)
    logger.propagate = propagate


@pytest.fixture
def finished(reference, tmp_path):
    """A copy of the finished reference results (compacted: no parts/ any more)."""
    out = tmp_path / "out"
    shutil.copytree(reference, out, symlinks=True)
    return out


@pytest.fixture(scope="module")
def interrupted_ref(study, tmp_path_factory):
    """Results interrupted (Ctrl-C) at case 4: batches 00000000 and 00000002 are committed."""
    out = tmp_path_factory.mktemp("interrupted") / "quick"

    def stop_at_4(case, **kw):
        if case.index == 4:
            raise KeyboardInterrupt
        return _cases.fake_case(case, **kw)

    summary = run_study(study, out, backend="serial", batch_size=BATCH, case_fn=stop_at_4)
    assert summary.interrupted
    return out


@pytest.fixture
def interrupted(interrupted_ref, tmp_path):
    """A copy of the interrupted results (parts of two batches, no tables yet)."""
    out = tmp_path / "interrupted"
    shutil.copytree(interrupted_ref, out, symlinks=True)
    return out


# --------------------------------------------------------------------------- damaged files
PART_FILES = {  # in an interrupted directory (the resume state)
    "runs part": "parts/runs-00000002.parquet",
    "pairs part": "parts/pairs-00000002.parquet",
    "trajectory part": "trajectories/full/part-00000002.parquet",
    "session marker": "parts/.session",
    "manifest (interrupted)": "manifest.json",
    "lock (interrupted)": ".lock",
}
DONE_FILES = {  # in a completed, compacted directory
    "runs table": "runs.parquet",
    "pairs table": "pairs.parquet",
    "trajectory file": "trajectories/full/part-00000000.parquet",
    "units": "units.json",
    "manifest": "manifest.json",
    "study file": "study.yaml",
    "lock": ".lock",
}
CONTENT_FAULTS = ("truncated", "zero bytes", "garbage", "deleted")
KIND_FAULTS = ("symlink", "directory")
PARTS = ("runs part", "pairs part", "trajectory part")


def _damage(path: Path, fault: str, victim: Path) -> None:
    if fault == "truncated":
        data = path.read_bytes() if path.exists() else b"clfstudy run lock, pid 1\n"
        path.write_bytes(data[: max(1, len(data) // 2)])
    elif fault == "zero bytes":
        path.write_bytes(b"")
    elif fault == "garbage":
        path.write_bytes(os.urandom(300))
    elif fault == "deleted":
        path.unlink(missing_ok=True)
    elif fault == "symlink":
        path.unlink(missing_ok=True)
        path.symlink_to(victim)
    elif fault == "directory":
        path.unlink(missing_ok=True)
        path.mkdir()
        (path / "inside").write_text("not clfstudy's")


def _check_complete(study, reference, out) -> None:
    _same(reference, out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert manifest["study_hash"] == study.study_hash
    assert (out / "study.yaml").read_text().endswith(f"study_hash: {study.study_hash}\n")
    assert json.loads((out / "units.json").read_text()) == json.loads(
        (reference / "units.json").read_text())
    assert store.is_compacted(store.ResultsDir(out))


@pytest.mark.parametrize("fault", CONTENT_FAULTS)
@pytest.mark.parametrize("kind", list(PART_FILES))
def test_a_damaged_resume_state_is_repaired_to_the_uninterrupted_results(
        study, reference, interrupted, kind, fault, caplog):
    _damage(interrupted / PART_FILES[kind], fault, victim=Path("/nonexistent"))
    summary = _run(study, interrupted)
    assert summary.exit_code == 0 and summary.n_cases == 6  # the fake departs two runs: results
    _check_complete(study, reference, interrupted)
    lines = [r.getMessage() for r in caplog.records if "runs again" in r.getMessage()]
    if kind in PARTS:
        # one warning line naming the file; that batch (and only it) ran again
        assert len(lines) == 1 and lines[0].startswith(str(interrupted / PART_FILES[kind]))
        assert re.search(r" (is damaged \(.*\)|is missing \(.*\)); its batch \((cases 2-3|from case 2)\) "
                         r"runs again$", lines[0])
        assert summary.n_skipped == 2
    else:
        assert lines == [] and summary.n_skipped == 4


@pytest.mark.parametrize("fault", CONTENT_FAULTS)
@pytest.mark.parametrize("kind", list(DONE_FILES))
def test_a_damaged_completed_directory_is_repaired_to_the_uninterrupted_results(
        study, reference, finished, kind, fault, caplog):
    _damage(finished / DONE_FILES[kind], fault, victim=Path("/nonexistent"))
    summary = _run(study, finished)
    assert summary.exit_code == 0 and summary.n_cases == 6
    _check_complete(study, reference, finished)
    if kind in ("runs table", "pairs table", "trajectory file"):
        # nothing to trust batch by batch in a compacted directory: the study runs again
        lines = [r.getMessage() for r in caplog.records if "runs again" in r.getMessage()]
        assert len(lines) == 1 and lines[0].startswith(str(finished / DONE_FILES[kind]).rsplit("/", 1)[0])
        assert lines[0].endswith("; the study runs again from its first case")
        assert summary.n_skipped == 0


@pytest.mark.parametrize("fault", KIND_FAULTS)
@pytest.mark.parametrize("kind", list(PART_FILES) + list(DONE_FILES))
def test_a_link_or_directory_in_place_of_a_file_is_refused_and_nothing_followed(
        study, finished, interrupted, tmp_path, kind, fault):
    out, name = (interrupted, PART_FILES[kind]) if kind in PART_FILES else (finished, DONE_FILES[kind])
    victim = tmp_path / "victim.txt"
    victim.write_text("someone else's file\n")
    _damage(out / name, fault, victim)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and not p.is_symlink()}
    what = "is a symbolic link" if fault == "symlink" else r"is (a directory|not a regular file)"
    with pytest.raises(store.ResultsError, match=rf"{name.split('/')[-1]} {what}.*remove it"):
        _run(study, out)
    with pytest.raises(store.ResultsError, match=what):
        _run(study, out, force=True)  # --force does not delete or follow it either
    assert victim.read_text() == "someone else's file\n"
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and not p.is_symlink()}
    assert after == before


def test_the_cli_says_exit_2_for_a_link(study, finished, tmp_path, monkeypatch):
    _use_fake_pipeline(monkeypatch)
    (finished / ".lock").symlink_to(tmp_path / "elsewhere")
    result = CliRunner().invoke(main, ["run", study.path, "--out", str(finished), "--backend",
                                       "serial", "--no-report"])
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"Error: {finished}/.lock is a symbolic link (clfstudy never follows "
                                     f"links in a results directory); remove it or choose another --out")
    assert not (tmp_path / "elsewhere").exists()


def test_a_damaged_part_found_at_the_end_of_the_run_is_repaired(study, reference, tmp_path, caplog):
    """A part damaged after it was written (another process, a failing disk) is found by the
    check before consolidation; its batch runs again and the tables are the uninterrupted ones."""
    out = tmp_path / "out"
    hits = []

    def saboteur(case, **kw):
        outcome = _cases.fake_case(case, **kw)
        if case.index == 4 and not hits:  # batch 00000002 was committed before this case ran
            hits.append(case.index)
            (out / "parts" / "pairs-00000002.parquet").write_bytes(b"PAR1 broken")
        return outcome

    with caplog.at_level(logging.WARNING, logger="clfstudy"):
        summary = run_study(study, out, backend="serial", batch_size=BATCH, case_fn=saboteur)
    assert hits == [4] and summary.exit_code == 0
    _same(reference, out)
    messages = [r.getMessage() for r in caplog.records]
    assert any("pairs-00000002.parquet is damaged" in m for m in messages)
    assert any("running 1 batch(es) again" in m for m in messages)


def test_overlapping_and_foreign_parts_are_dropped_not_duplicated(study, reference, interrupted,
                                                                  caplog):
    # a copy of batch 0's parts under another batch's name, and at a position past the study
    finished = interrupted
    parts = finished / "parts"
    shutil.copy(parts / "runs-00000000.parquet", parts / "runs-00000001.parquet")
    shutil.copy(parts / "runs-00000000.parquet", parts / "runs-00000006.parquet")
    with caplog.at_level(logging.WARNING, logger="clfstudy"):
        summary = _run(study, finished)
    _same(reference, finished)
    assert summary.exit_code == 0
    messages = [r.getMessage() for r in caplog.records]
    assert any("runs-00000001.parquet is damaged (overlaps the batch before it" in m for m in messages)
    assert any("runs-00000006.parquet is damaged (holds cases that are not the study's cases at its "
               "position)" in m for m in messages)


# --------------------------------------------------------------------------- ownership
def test_force_never_deletes_what_it_did_not_write(study, tmp_path):
    """Finding 1: a directory with the user's files is refused, with or without --force."""
    out = tmp_path / "X"
    (out / "report").mkdir(parents=True)
    (out / "report" / "thesis.txt").write_text("draft\n")
    (out / "study.yaml").write_text("mine\n")
    for force in (False, True):
        with pytest.raises(store.ResultsError, match=r"X is not empty and is not a clfstudy results "
                                                     r"directory \(it holds report, study\.yaml\); "
                                                     r".*choose another --out$"):
            _run(study, out, force=force)
    assert (out / "report" / "thesis.txt").read_text() == "draft\n"
    assert (out / "study.yaml").read_text() == "mine\n"
    assert sorted(p.name for p in out.iterdir()) == ["report", "study.yaml"]


def test_a_users_dot_files_make_a_directory_foreign(study, tmp_path):
    """Finding 3: only dot-files (a user's own .lock) is not an empty directory."""
    out = tmp_path / "dots"
    out.mkdir()
    (out / ".lock").write_text("mine\n")
    with pytest.raises(store.ResultsError, match=r"it holds \.lock\)"):
        _run(study, out)
    assert (out / ".lock").read_text() == "mine\n"


def test_force_on_results_keeps_foreign_files_and_restarts_the_same_study(study, reference, finished):
    (finished / "report").mkdir()
    (finished / "report" / "thesis.txt").write_text("draft\n")
    (finished / "notes.txt").write_text("mine\n")
    (finished / "trajectories" / "mine.csv").write_text("1,2\n")
    (finished / "trajectories" / "full" / "notes.txt").write_text("mine\n")
    summary = _run(study, finished, force=True)
    assert summary.n_skipped == 0  # --force on the same study restarts it
    assert (finished / "report" / "thesis.txt").read_text() == "draft\n"
    assert (finished / "notes.txt").read_text() == "mine\n"
    # compaction swaps trajectories/ and removes the old one: what is not ours stays in place
    kept = [p.relative_to(finished).as_posix() for p in finished.rglob("*")
            if p.name in ("mine.csv", "notes.txt")]
    assert sorted(kept) == ["notes.txt", "trajectories/full/notes.txt", "trajectories/mine.csv"]
    assert not (finished / ".trajectories-old").exists()
    assert len(json.loads((finished / "manifest.json").read_text())["sessions"]) == 1
    for name in ("trajectories/mine.csv", "trajectories/full/notes.txt"):  # pandas would read them
        (finished / name).unlink()
    _same(reference, finished)


def test_force_deletes_only_the_report_files_the_manifest_lists(study, finished):
    (finished / "report").mkdir()
    (finished / "report" / "fig.png").write_bytes(b"png")
    (finished / "report" / "mine.png").write_bytes(b"png")
    store.ResultsDir(finished).record_report([finished / "report" / "fig.png"])
    assert json.loads((finished / "manifest.json").read_text())["report_files"] == ["fig.png"]
    _run(study, finished, force=True)
    assert sorted(p.name for p in (finished / "report").iterdir()) == ["mine.png"]


def test_a_lock_left_by_a_killed_run_in_a_new_directory_is_ours(study, reference, tmp_path):
    out = tmp_path / "new"
    out.mkdir()
    (out / ".lock").write_text("clfstudy run lock, pid 99999\n")  # the run died before its manifest
    _run(study, out)
    _same(reference, out)


# --------------------------------------------------------------------------- kills
def _kill_case_code(path: Path, out: Path, backend: str = "serial", jobs: int = 1,
                    case_fn: str = "killing_case") -> str:
    return ("import sys; from clfstudy.study import load_study; from clfstudy.run.runner import run_study; "
            "import _cases, _faults_helpers as h; "
            f"run_study(load_study({str(path)!r}), {str(out)!r}, backend={backend!r}, jobs={jobs}, "
            f"batch_size={BATCH}, case_fn=h.{case_fn})")


@pytest.mark.parametrize("at_case", [0, 3, 5])
def test_sigkill_of_the_parent_at_several_points_then_resume(study, reference, tmp_path, at_case):
    """The parent killed before the first commit, mid-run and at the last case: the manifest is
    reported truthfully (killed, not running) and the resumed run equals the uninterrupted one."""
    out = tmp_path / "k"
    proc = subprocess.run([sys.executable, "-c", _kill_case_code(Path(study.path), out)],
                          env={**SUBPROCESS_ENV, "CLFSTUDY_TEST_KILL_AT": str(at_case)}, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "running"  # what the killed process left...
    assert store.load(out).manifest["status"] == "killed"  # ...and what a reader is told
    assert len(list((out / "parts").glob("runs-*.parquet"))) == at_case // BATCH
    summary = _run(study, out)
    assert summary.n_skipped == BATCH * (at_case // BATCH)
    _same(reference, out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete"
    assert manifest["sessions"][0]["ended"] == "killed"


def test_a_worker_dies_with_its_killed_parent_and_leaves_the_lock_free(study, reference, tmp_path):
    """SIGKILL of the parent while a (forked) worker is busy: the worker does not compute on
    as an orphan, the directory's lock is free at once, and the resumed run is identical."""
    import psutil

    out, pid_file = tmp_path / "orphan", tmp_path / "worker.pid"
    code = ("import os; os.environ['CLFSTUDY_TEST_PARENT_PID'] = str(os.getpid()); "
            + _kill_case_code(Path(study.path), out, backend="loky", jobs=2,
                              case_fn="parent_killing_case"))
    env = {**SUBPROCESS_ENV, "CLFSTUDY_TEST_WORKER_PID_FILE": str(pid_file), "CLFSTUDY_TEST_SLEEP": "20"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    worker = int(pid_file.read_text())
    deadline = time.monotonic() + 5  # an orphan would still be in its 20 s case
    while psutil.pid_exists(worker) and psutil.Process(worker).status() != psutil.STATUS_ZOMBIE \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not psutil.pid_exists(worker) or psutil.Process(worker).status() == psutil.STATUS_ZOMBIE
    assert not store.RunLock.held(out)
    _run(study, out)
    _same(reference, out)


def test_sigkill_of_a_worker_is_exit_3_then_resume(study, reference, tmp_path, monkeypatch):
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)  # fresh workers: they must see this test's env
    marker = tmp_path / "killed-once"
    monkeypatch.setenv("CLFSTUDY_TEST_KILL_WORKER", str(marker))
    monkeypatch.setenv("CLFSTUDY_TEST_PARENT_PID", str(os.getpid()))
    import _faults_helpers

    out = tmp_path / "w"
    with pytest.raises(EnvironmentFailure, match=r"a worker process died \(TerminatedWorkerError: killed, "
                                                 r"or out of memory\); the finished batches are kept"):
        run_study(study, out, backend="loky", jobs=2, batch_size=1,
                  case_fn=_faults_helpers.worker_killing_case)
    assert marker.exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "failed"
    assert "TerminatedWorkerError" in manifest["sessions"][-1]["reason"]
    summary = _run(study, out)
    _same(reference, out)
    assert summary.exit_code == 0


# --------------------------------------------------------------------------- the environment
def _use_fake_pipeline(monkeypatch):
    monkeypatch.setattr("clfstudy.run.pipeline.run_case", _cases.fake_case)
    monkeypatch.setattr("clfstudy.run.pipeline.check_initial_states", lambda cases: None)


def _mount(*args) -> None:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8) to make a small or read-only file system")
    proc = subprocess.run(["mount", *args], capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f"mount {' '.join(args)} is not available here: {proc.stderr.strip()}")


@pytest.fixture
def mounted(tmp_path):
    points = []
    yield points
    for point in reversed(points):
        subprocess.run(["umount", "-l", str(point)], capture_output=True)


def test_disk_full_is_exit_3_one_line_and_resumes_elsewhere(study, reference, tmp_path, mounted,
                                                           monkeypatch):
    _use_fake_pipeline(monkeypatch)
    import clfstudy.run.runner

    # the disk fills after the up-front free-space check (another process writes there): the
    # check itself is tested on its own (test_too_little_free_space_*, tests/test_scale.py), here the writes meet the full disk
    monkeypatch.setattr(clfstudy.run.runner, "check_disk_space", lambda *args, **kwargs: None)
    small = tmp_path / "small"
    small.mkdir()
    _mount("-t", "tmpfs", "-o", "size=150k", "tmpfs", str(small))
    mounted.append(small)
    result = CliRunner().invoke(main, ["-q", "run", study.path, "--out", str(small / "x"),
                                       "--backend", "serial", "--no-report"])
    assert result.exit_code == 3, result.output + result.stderr
    assert result.stderr == (f"Error: {small / 'x'}: no space left on the device (disk full); fix it and "
                             f"run the same command again (a run resumes where it stopped)\n")
    assert json.loads((small / "x" / "manifest.json").read_text())["status"] == "failed"
    moved = tmp_path / "moved"
    shutil.copytree(small / "x", moved)  # the user frees space (here: moves the results)
    run_study(study, moved, backend="serial", case_fn=_cases.fake_case)
    _same(reference, moved)


def test_too_little_free_space_is_refused_before_anything_runs(study, tmp_path, mounted):
    small = tmp_path / "tiny"
    small.mkdir()
    _mount("-t", "tmpfs", "-o", "size=64k", "tmpfs", str(small))
    mounted.append(small)
    with pytest.raises(store.ResultsError, match=r"x: the study needs about \d+\.\d MiB for its results "
                                                 r"\(6 cases to run: trajectories, tables and the end "
                                                 r"phase's copy of the tables, the report, x1\.1 margin\) but only "
                                                 r"\d+\.\d KiB is free"):
        _run(study, small / "x")
    assert list(small.iterdir()) == []


def test_read_only_out_and_report_are_exit_3(study, finished, tmp_path, mounted, monkeypatch):
    _use_fake_pipeline(monkeypatch)
    ro = tmp_path / "ro"
    ro.mkdir()
    _mount("--bind", str(ro), str(ro))
    mounted.append(ro)
    _mount("-o", "remount,ro,bind", str(ro))
    cli = CliRunner()
    result = cli.invoke(main, ["run", study.path, "--out", str(ro / "x"), "--backend", "serial",
                               "--no-report"])
    assert result.exit_code == 3
    assert result.stderr.startswith(f"Error: {ro / 'x'}: read-only file system; fix it")
    assert result.stderr.count("\n") == 1
    _mount("--bind", str(finished), str(finished))
    mounted.append(finished)
    _mount("-o", "remount,ro,bind", str(finished))
    result = cli.invoke(main, ["report", str(finished)])
    assert result.exit_code == 3
    assert result.stderr.startswith(f"Error: {finished / 'report'}: read-only file system")
    assert "Traceback" not in result.output + result.stderr


def test_out_below_a_file_and_an_overlong_name_are_exit_2(study, tmp_path, monkeypatch):
    _use_fake_pipeline(monkeypatch)
    (tmp_path / "afile").write_text("x")
    cli = CliRunner()
    result = cli.invoke(main, ["run", study.path, "--out", str(tmp_path / "afile" / "sub"), "--no-report"])
    assert result.exit_code == 2
    assert result.stderr == f"Error: {tmp_path}/afile/sub: {tmp_path}/afile is not a directory; choose another --out\n"
    long = tmp_path / ("b" * 300)
    result = cli.invoke(main, ["run", study.path, "--out", str(long), "--backend", "serial", "--no-report"])
    assert result.exit_code == 2
    assert result.stderr.endswith(": File name too long; choose another path (--out)\n")


def test_an_internal_error_has_no_traceback_unless_verbose(study, tmp_path, monkeypatch):
    import clfstudy.run.runner as runner

    def broken(*a, **k):
        raise TypeError("a bug")

    monkeypatch.setattr(runner, "run_study", broken)
    cli = CliRunner()
    result = cli.invoke(main, ["run", study.path, "--out", str(tmp_path / "o"), "--no-report"])
    assert result.exit_code == 3
    assert result.stderr == ("Error: internal error (TypeError: a bug); rerun with -v for the traceback "
                             "and please report it\n")
    verbose = cli.invoke(main, ["-v", "run", study.path, "--out", str(tmp_path / "o"), "--no-report"])
    assert verbose.exit_code == 3 and "Traceback (most recent call last)" in verbose.stderr


def test_a_file_in_place_of_an_owned_directory_is_refused(study, finished):
    shutil.rmtree(finished / "trajectories")
    (finished / "trajectories").write_text("not a directory\n")
    with pytest.raises(store.ResultsError, match=r"trajectories is not a directory \(clfstudy writes a "
                                                 r"directory there\); remove it or choose another --out"):
        _run(study, finished)
    assert (finished / "trajectories").read_text() == "not a directory\n"


def test_a_dead_worker_is_exit_3_in_the_cli(study, tmp_path, monkeypatch):
    import clfstudy.run.runner as runner

    def dies(*a, **k):
        raise EnvironmentFailure("a worker process died (TerminatedWorkerError: killed, or out of "
                                 "memory); the finished batches are kept in o: run the same command "
                                 "again to resume")

    monkeypatch.setattr(runner, "run_study", dies)
    result = CliRunner().invoke(main, ["run", study.path, "--out", str(tmp_path / "o"), "--no-report"])
    assert result.exit_code == 3
    assert result.stderr.startswith("Error: a worker process died (TerminatedWorkerError")
    assert result.stderr.count("\n") == 1


def test_parts_damaged_again_and_again_end_in_exit_3_not_a_loop(study, tmp_path, monkeypatch, caplog):
    """A disk that damages every write of one batch: the run repairs twice, then gives up with
    EnvironmentFailure (exit 3) naming the file, and the manifest says failed."""
    commit = store.BatchWriter.commit

    def commit_then_damage(self):
        ok = commit(self)
        if self.bid == "00000002":
            self.dir.pairs_part(self.bid).write_bytes(b"damaged")
        return ok

    monkeypatch.setattr(store.BatchWriter, "commit", commit_then_damage)
    out = tmp_path / "bad-disk"
    with pytest.raises(EnvironmentFailure, match=r"parts written by this run were damaged again after 2 "
                                                 r"repairs \(.*pairs-00000002\.parquet\); check the disk"):
        _run(study, out)
    assert json.loads((out / "manifest.json").read_text())["status"] == "failed"
    assert sum("running 1 batch(es) again" in r.getMessage() for r in caplog.records) == 2
