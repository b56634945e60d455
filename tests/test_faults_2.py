"""Fault injection, second pass: links planted at every file the report and ``show`` write,
writers beside a run (the lock), killed reports, damaged and foreign tables, bounded reading,
and the errors the CLI prints for them.

The study is the tiny one of ``tests/test_faults.py`` (6 cases, 2 models, the fake case
function of ``_cases``).  The report's figures are cut to one cheap page (``provenance``)
where a test is about where the report's files go, not what they show.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

HERE = Path(__file__).parent
import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.casework import show_case  # noqa: E402
from clfstudy.cli import main  # noqa: E402
from clfstudy.report import build_report, registry  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

BATCH = 2
SUBPROCESS_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)])}
VICTIM_TEXT = "someone else's file\n"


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
def finished(reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference, out, symlinks=True)
    return out


@pytest.fixture
def one_page(monkeypatch):
    """The report cut to its provenance page (where the files go is the question here)."""
    monkeypatch.setattr(registry, "FIGURES", {"provenance": registry.FIGURES["provenance"]})


def _case(out: Path) -> str:
    return pq.read_table(out / "runs.parquet", columns=["case_id"]).column("case_id")[0].as_py()


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim.txt"
    victim.write_text(VICTIM_TEXT)
    return victim


# --------------------------------------------------------------------------- links (D1)
REPORT_NAMES = ("report.pdf", "provenance.png", "index.html", ".report-key")


def test_links_at_the_report_files_are_replaced_never_their_targets(finished, tmp_path, one_page):
    (finished / "report").mkdir()
    victim = _victim(tmp_path)
    for name in REPORT_NAMES:
        (finished / "report" / name).symlink_to(victim)
    paths = build_report(finished, force=True)
    assert victim.read_text() == VICTIM_TEXT
    assert [n for n in REPORT_NAMES if (finished / "report" / n).is_symlink()] == []
    assert {p.name for p in paths} == {"report.pdf", "provenance.png", "index.html"}


def test_a_report_directory_that_is_a_link_is_refused_by_report_and_show(finished, tmp_path, one_page):
    elsewhere = tmp_path / "home"
    elsewhere.mkdir()
    (finished / "report").symlink_to(elsewhere)
    with pytest.raises(store.ResultsError, match=r"report is a symbolic link"):
        build_report(finished)
    with pytest.raises(store.ResultsError, match=r"report is a symbolic link"):
        show_case(finished, _case(finished))
    assert list(elsewhere.iterdir()) == []  # nothing written where the link points


def test_show_replaces_a_link_at_its_file_never_the_target(finished, tmp_path):
    case = _case(finished)
    (finished / "report").mkdir()
    victim = _victim(tmp_path)
    planted = finished / "report" / f"case-{case}.png"
    planted.symlink_to(victim)
    user = tmp_path / "mine.png"
    user.symlink_to(victim)
    assert show_case(finished, case) == planted
    assert show_case(finished, case, out=user) == user
    assert victim.read_text() == VICTIM_TEXT
    for path in (planted, user):
        assert not path.is_symlink() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    manifest = json.loads((finished / "manifest.json").read_text())
    assert f"case-{case}.png" in manifest["report_files"]


def test_check_inside_refuses_a_path_outside_or_through_a_link(tmp_path):
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    (root / "link").symlink_to(tmp_path)
    (tmp_path / "user-link").symlink_to(root)
    store.check_inside(root / "sub" / "f.png", root)  # inside, no link: accepted
    store.check_inside(root / "new" / "f.png", root)  # a directory still to be made
    store.check_inside(tmp_path / "user-link" / "f.png", tmp_path / "user-link")  # root: the user's
    with pytest.raises(store.ResultsError, match="outside"):
        store.check_inside(tmp_path / "f.png", root)
    with pytest.raises(store.ResultsError, match="outside"):
        store.check_inside(root / ".." / "f.png", root)
    with pytest.raises(store.ResultsError, match="link is a symbolic link"):
        store.write_bytes_atomic(b"x", root / "link" / "f.png", root=root)
    assert not (tmp_path / "f.png").exists()


# --------------------------------------------------------------------------- the lock (D3)
def test_a_report_or_show_beside_a_run_is_refused_and_the_manifest_untouched(finished, one_page):
    before = (finished / "manifest.json").read_bytes()
    with store.RunLock(finished):
        with pytest.raises(store.ResultsError, match="in use by a clfstudy run"):
            build_report(finished)
        with pytest.raises(store.ResultsError, match="in use by a clfstudy run"):
            show_case(finished, _case(finished))
    assert (finished / "manifest.json").read_bytes() == before
    assert not (finished / "report").exists()


def test_reports_share_the_lock_and_a_run_waits_for_them(study, finished):
    order = []
    with store.RunLock(finished, shared=True), store.RunLock(finished, shared=True):
        def later():
            time.sleep(0.3)
            order.append("reports done")
        waiter = threading.Thread(target=later)
        waiter.start()
        with pytest.raises(store.ResultsError, match="in use"):  # no wait asked: refused
            store.RunLock(finished, wait_s=0).acquire()
        waiter.join()
    with store.RunLock(finished, wait_s=5):
        order.append("run")
    assert order == ["reports done", "run"]
    assert not (finished / ".lock").exists()  # the last holder removed it


def test_a_report_is_never_recorded_in_the_results_of_another_study(finished):
    (finished / "report").mkdir()
    with pytest.raises(store.ResultsError, match="another study"):
        store.ResultsDir(finished).record_report([finished / "report" / "x.png"], study_hash="0" * 16)


@pytest.fixture(scope="module")
def interrupted_ref(study, tmp_path_factory):
    """Results interrupted (Ctrl-C) at case 4: two batches committed, the third to run."""
    out = tmp_path_factory.mktemp("interrupted") / "quick"

    def stop_at_4(case, **kw):
        if case.index == 4:
            raise KeyboardInterrupt
        return _cases.fake_case(case, **kw)

    assert run_study(study, out, backend="serial", batch_size=BATCH, case_fn=stop_at_4).interrupted
    return out


def test_run_and_show_side_by_side_end_complete(study, interrupted_ref, tmp_path):
    """A stress loop: what ``report`` and ``show`` do to the manifest (take the lock shared, list
    their files) again and again while a run resumes and writes its manifest; the run's final
    ``complete`` survives every time; then a real ``show`` lists its page."""
    case = pq.read_table(interrupted_ref / "parts" / "runs-00000000.parquet").column("case_id")[0].as_py()
    for attempt in range(6):
        out = tmp_path / f"out{attempt}"
        shutil.copytree(interrupted_ref, out, symlinks=True)
        stop = threading.Event()
        outcomes = []

        def shows():
            rd = store.ResultsDir(out)
            (out / "report").mkdir(exist_ok=True)
            n = 0
            while not stop.is_set():
                try:
                    with rd.reporting() as study_hash:
                        n += 1
                        rd.record_report([rd.report / f"page-{n}.png"], study_hash=study_hash)
                    outcomes.append(n)
                except store.ResultsError as exc:
                    assert "in use by a clfstudy run" in str(exc)

        thread = threading.Thread(target=shows)
        thread.start()
        try:
            time.sleep(0.02 * attempt)
            _run(study, out)
        finally:
            stop.set()
            thread.join()
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["status"] == "complete" and store.load(out).complete
        assert {f"page-{n}.png" for n in outcomes} <= set(manifest["report_files"])  # none lost
    show_case(out, case)
    assert f"case-{case}.png" in json.loads((out / "manifest.json").read_text())["report_files"]


# --------------------------------------------------------------------------- killed reports (D6)
def test_a_killed_reports_temp_directory_is_removed_and_report_key_is_ours(study, finished, caplog):
    report = finished / "report"
    report.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = report / f".report-{dead.pid}-abcd_123"  # tempfile.mkdtemp's eight characters
    stale.mkdir()
    (stale / "summary.png").write_bytes(b"half")
    users = report / ".report-k9q2"  # not the tool's name (issue 32, R3): kept
    users.mkdir()
    live = report / f".report-{os.getpid()}-live5678"  # a report of a live process: kept
    live.mkdir()
    store.ResultsDir(finished).remove_report_temps()
    assert not stale.exists() and users.exists() and live.exists()
    live.rmdir()
    users.rmdir()
    (report / ".report-key").write_text("{}")
    stale.mkdir()
    with caplog.at_level("WARNING", logger="clfstudy"):
        _run(study, finished, force=True)
    assert not report.exists()  # --force: report/ held only the tool's own files
    assert "foreign" not in caplog.text and "did not write" not in caplog.text


# --------------------------------------------------------------------------- states and tables (D7, D9, D10, D11)
@pytest.fixture(scope="module")
def uncompacted_ref(study, interrupted_ref, tmp_path_factory, ):
    """Killed after the tables and the ``complete`` manifest, before ``parts/`` went."""
    import clfstudy.run.runner as runner

    out = tmp_path_factory.mktemp("uncompacted") / "quick"
    shutil.copytree(interrupted_ref, out, symlinks=True)
    mp = pytest.MonkeyPatch()
    mp.setattr(runner.store, "compact", _cases.tables_only)
    try:
        _run(study, out)
    finally:
        mp.undo()
    assert (out / "parts").is_dir() and (out / "runs.parquet").exists()
    return out


@pytest.mark.parametrize("state", ["complete, parts kept", "tables written, manifest running",
                                   "runs table written, no pairs table", "removing parts"])
def test_every_state_the_end_phase_leaves_reads_as_the_finished_results(
        reference, uncompacted_ref, tmp_path, state):
    out = tmp_path / "out"
    shutil.copytree(uncompacted_ref, out, symlinks=True)
    manifest = json.loads((out / "manifest.json").read_text())
    if state != "complete, parts kept":
        manifest["status"] = "running"  # killed before the manifest said complete
    if state == "runs table written, no pairs table":
        (out / "pairs.parquet").unlink()
    if state == "removing parts":
        manifest["status"] = "complete"
        (out / "parts").rename(out / ".parts-old")
    (out / "manifest.json").write_text(json.dumps(manifest))
    got, want = store.load(out), store.load(reference)
    assert got.manifest["status"] == ("complete" if "complete" in state or state == "removing parts"
                                      else "killed")
    cols = ["case_id", "model", "status", "t_final"]
    assert got.runs[cols].equals(want.runs[cols])
    assert got.pairs["case_id"].tolist() == want.pairs["case_id"].tolist()
    for case in want.case_ids()[::2]:
        assert got.trajectories(case_id=case).equals(want.trajectories(case_id=case))


def test_the_report_key_covers_the_trajectories(finished, monkeypatch):
    drawn = []

    page_fn = registry.FIGURES["provenance"]
    monkeypatch.setattr(registry, "FIGURES", {"provenance": lambda ctx: (drawn.append(1), page_fn(ctx))[1]})
    build_report(finished, formats=["png"])
    build_report(finished, formats=["png"])
    assert len(drawn) == 1  # unchanged: not redrawn
    part = next((finished / "trajectories" / "full").iterdir())
    data = part.read_bytes()
    part.unlink()
    part.write_bytes(data)  # a trajectory file replaced (e.g. a directory repaired by a run)
    os.utime(part, ns=(time.time_ns(), time.time_ns() + 10**9))
    build_report(finished, formats=["png"])
    assert len(drawn) == 2


def _no_samples(case, **kw):
    outcome = _cases.fake_case(case, **kw)
    return _cases.Outcome(outcome.case_id, outcome.runs, outcome.pair, {})


def test_a_study_without_samples_reads_as_empty_frames(study, tmp_path):
    out = tmp_path / "empty"
    run_study(study, out, backend="serial", batch_size=BATCH, case_fn=_no_samples)
    results = store.load(out)
    case = results.case_ids()[0]
    for frame in (results.trajectories(case_id=case), results.trajectories(),
                  results.trajectories(case_id=[case], model="full", columns=["t", "theta"])):
        assert len(frame) == 0 and "t" in frame.columns


def _foreign(path: Path) -> None:
    pq.write_table(pa.table({"x": [1, 2, 3]}), path)


@pytest.mark.parametrize("name, fault", [("runs.parquet", "garbage"), ("pairs.parquet", "garbage"),
                                         ("pairs.parquet", "foreign"), ("runs.parquet", "foreign"),
                                         ("pairs.parquet", "runs table"), ("runs.parquet", "fewer rows")])
def test_damaged_or_foreign_tables_are_the_tools_own_error(finished, name, fault):
    path = finished / name
    if fault == "garbage":
        path.write_bytes(b"PAR1" + os.urandom(300) + b"PAR1")
    elif fault == "foreign":
        _foreign(path)
    elif fault == "runs table":
        shutil.copy(finished / "runs.parquet", path)
    else:
        pq.write_table(pq.read_table(path).slice(0, 3), path)
    results = store.load(finished)
    with pytest.raises(store.ResultsError, match=rf"{name} is damaged .*run the same command again"):
        results.runs if name == "runs.parquet" else results.pairs


def test_the_cli_says_damaged_exit_2_for_a_foreign_table(finished):
    _foreign(finished / "pairs.parquet")
    for args in (["report", str(finished)], ["show", str(finished), _case(finished)]):
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert "pairs.parquet is damaged" in result.stderr and "internal error" not in result.stderr
        assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_a_trajectory_file_declaring_more_rows_than_stored_is_refused(finished):
    results = store.load(finished)
    case = results.case_ids()[0]
    part = finished / "trajectories" / "full" / "part-00000000.parquet"  # the first case's
    n = 200_000  # a small file (constant columns) that would decode to many rows
    pq.write_table(pa.table({f.name: pa.repeat(pa.scalar(case if f.name == "case_id" else "full"
                                                          if f.name == "model" else None, f.type), n)
                             for f in store.TRAJECTORY_SCHEMA}), part)
    assert part.stat().st_size < 2 * 1024 * 1024
    with pytest.raises(store.ResultsError, match=r"declares 200000 rows; .* at most \d+ here"):
        store.load(finished).trajectories(case_id=case)
    with pytest.raises(store.ResultsError, match="declares 200000 rows"):
        store.load(finished).trajectories()


# --------------------------------------------------------------------------- errors (D5, D8)
def test_a_message_only_oserror_keeps_its_message(study, tmp_path, monkeypatch):
    import clfstudy.run.runner as runner

    def boom(*args, **kwargs):
        raise OSError("R")  # a library's OSError: a message, no errno, no file

    monkeypatch.setattr(runner, "_run_pending", boom)
    result = CliRunner().invoke(main, ["run", study.path, "--out", str(tmp_path / "o"), "--backend",
                                       "serial", "--no-report"])
    assert result.exit_code == 3
    assert result.stderr.startswith("Error: R; ") and "Errno" not in result.stderr


@pytest.mark.parametrize("jobs", [[], ["--jobs", "2"]])
def test_an_unreachable_scheduler_is_a_bad_option_and_nothing_is_written(study, tmp_path, monkeypatch,
                                                                          jobs):
    import clfstudy.run.runner as runner

    monkeypatch.setattr(runner, "SCHEDULER_TIMEOUT", 0.5)
    out = tmp_path / "o"
    result = CliRunner().invoke(main, ["run", study.path, "--out", str(out), "--backend", "dask",
                                       "--scheduler", "tcp://127.0.0.1:1", "--no-report", *jobs])
    assert result.exit_code == 2, result.output
    assert "cannot reach the dask scheduler 'tcp://127.0.0.1:1'" in result.stderr
    assert not out.exists()


def test_jobs_beyond_any_machine_are_refused(study, tmp_path):
    out = tmp_path / "o"
    result = CliRunner().invoke(main, ["run", study.path, "--out", str(out), "--backend", "serial",
                                       "--jobs", str(10**22), "--no-report"])
    assert result.exit_code == 2
    assert "is more than 4096" in result.stderr and not out.exists()


@pytest.mark.skipif(not os.environ.get("CLFSTUDY_SLOW_TESTS"), reason="about 45 s (the dask client's "
                    "reconnection attempts); set CLFSTUDY_SLOW_TESTS=1 to run it")
def test_a_scheduler_lost_mid_run_is_an_environment_failure(study, tmp_path, monkeypatch):
    """The CLI prints a :class:`WorkersUnavailable` as one line, exit 3 (as for no worker)."""
    from distributed import LocalCluster

    from clfstudy.run.executors import WorkersUnavailable

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    monkeypatch.setenv(_cases.SLEEP_ENV, "0.3")
    out = tmp_path / "o"

    def close_when_started():
        deadline = time.monotonic() + 60
        while not list(out.glob("parts/runs-*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.05)
        cluster.scheduler.loop.add_callback(cluster.scheduler.close)

    killer = threading.Thread(target=close_when_started, daemon=True)
    killer.start()
    try:
        with pytest.raises(WorkersUnavailable) as info:
            run_study(study, out, backend="dask", scheduler=cluster.scheduler_address,
                      batch_size=1, case_fn=_cases.slow_case, worker_timeout=30)
    finally:
        killer.join()
        cluster.close()
    line = str(info.value)
    assert "lost the run" in line and "run the same command again" in line and "\n" not in line
    assert json.loads((out / "manifest.json").read_text())["status"] == "failed"


# --------------------------------------------------------------------------- interrupted (D12)
@pytest.mark.parametrize("where", ["consolidate", "trajectory_rows", "write_table", "compact"])
def test_an_interrupt_in_the_end_phase_leaves_interrupted_then_resumes(study, reference, interrupted_ref,
                                                                     tmp_path, monkeypatch, where):
    """Ctrl-C or SIGTERM (the CLI's handler raises KeyboardInterrupt) at each step of the end phase."""
    import clfstudy.run.runner as runner

    out = tmp_path / "out"
    shutil.copytree(interrupted_ref, out, symlinks=True)

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    if where == "compact":
        monkeypatch.setattr(runner.store, "compact", lambda rd, concurrently=None: (
            concurrently(), interrupt()) if concurrently else interrupt())
    elif where == "write_table":  # the derived tables: the first thing written after the parts
        monkeypatch.setattr(runner, "write_derived", interrupt)
    else:
        monkeypatch.setattr(store.ResultsDir, where, interrupt)
    summary = _run(study, out)
    assert summary.interrupted and summary.exit_code == 130
    status = json.loads((out / "manifest.json").read_text())["status"]
    assert status == ("complete" if where == "compact" else "interrupted")
    monkeypatch.undo()
    assert not _run(study, out).interrupted
    for x, y in zip(_cases.tables(out), _cases.tables(reference)):
        assert (x is None and y is None) or x.equals(y)


# --------------------------------------------------------------------------- cosmetic
def test_a_write_error_names_the_file_not_its_temp(tmp_path):
    final = tmp_path / ("x" * 240)  # its temp name (".<name>.<pid>-<hex>.tmp") is over 255 bytes
    with pytest.raises(OSError) as info:
        store.write_bytes_atomic(b"data", final, root=tmp_path)
    assert info.value.filename == str(final)
    assert list(tmp_path.iterdir()) == []


def test_drawing_warnings_are_logged_not_printed(finished, tmp_path, caplog):
    import warnings

    from matplotlib.figure import Figure

    from clfstudy.report.output import draw_figures

    def warns(ctx):
        warnings.warn("a drawing warning from /some/source/path.py", UserWarning)
        return Figure()

    with warnings.catch_warnings(record=True) as escaped, caplog.at_level("DEBUG", logger="clfstudy"):
        warnings.simplefilter("always")
        drawn = draw_figures(None, {"w": warns}, tmp_path, formats=["png"])
    assert drawn.names == ["w"] and (tmp_path / "w.png").exists()
    assert escaped == []
    assert "UserWarning: a drawing warning" in caplog.text
