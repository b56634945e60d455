"""dask: the workers compute, the client writes (no shared disk), on a LocalCluster and on a
scheduler and workers started as separate processes; the tables equal the serial run's."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
import _cases  # noqa: E402

from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

ROOT = HERE.parent
GUARD_ENV = "CLFSTUDY_TEST_GUARDED_OUT"
"""The results directory a worker process must not touch (set by the test)."""
PARENT_ENV = "CLFSTUDY_TEST_CLIENT_PID"
"""The client's pid: the guard is not installed there."""
GUARDED_EVENTS = ("open", "os.rename", "os.mkdir", "os.remove", "os.rmdir", "os.truncate")
"""Audit events (:func:`sys.addaudithook`) whose first arguments are paths a write needs."""
_installed: list = []


def _guard(event: str, args: tuple) -> None:
    if event not in GUARDED_EVENTS:
        return
    guarded = os.environ.get(GUARD_ENV)
    for arg in args[:2]:
        if isinstance(arg, (str, bytes, os.PathLike)):
            path = os.path.abspath(os.fsdecode(arg))
            if guarded and (path == guarded or path.startswith(guarded + os.sep)):
                raise PermissionError(f"worker {os.getpid()} touched {path} ({event})")


def guarded_case(case, *, models, tolerances, channels):
    """:func:`_cases.fake_case`, in a process whose every open, rename, mkdir or remove under
    ``$CLFSTUDY_TEST_GUARDED_OUT`` raises (installed in a worker, not in the client)."""
    if not _installed and str(os.getpid()) != os.environ.get(PARENT_ENV):
        sys.addaudithook(_guard)
        _installed.append(True)
    return _cases.fake_case(case, models=models, tolerances=tolerances, channels=channels)


def _assert_same(a: Path, b: Path) -> None:
    for x, y in zip(_cases.tables(a), _cases.tables(b)):
        if x is None:
            assert y is None
        else:
            assert_frame_equal(x, y, check_exact=True)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study"),
                                         masses=(9200, 9250, 9300, 9350, 9400)))


@pytest.fixture(scope="module")
def reference(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "serial"
    run_study(study, out, backend="serial", case_fn=_cases.fake_case)
    return out


@pytest.fixture
def guarded(tmp_path, monkeypatch):
    out = (tmp_path / "out").resolve()
    monkeypatch.setenv(GUARD_ENV, str(out))
    monkeypatch.setenv(PARENT_ENV, str(os.getpid()))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), str(HERE)]))
    return out


def test_the_guard_refuses_a_worker_that_writes_under_out(guarded):
    # the check itself: in a process that is not the client, a write under --out raises
    code = (f"import os, test_dask as t; os.environ[t.PARENT_ENV] = '0'; import sys; "
            f"sys.addaudithook(t._guard); open(os.path.join({str(guarded)!r}, 'x'), 'w')")
    guarded.mkdir()
    done = subprocess.run([sys.executable, "-c", code], cwd=HERE, capture_output=True, text=True,
                          env=os.environ, timeout=60)
    assert done.returncode != 0 and "touched" in done.stderr and not (guarded / "x").exists()


def test_local_cluster_workers_write_nothing_and_match_serial(study, reference, guarded):
    summary = run_study(study, guarded, backend="dask", jobs=2, batch_size=2, case_fn=guarded_case)
    assert summary.exit_code in (0, 1) and summary.counts.get("error", 0) == 0
    _assert_same(reference, guarded)


def _start(args: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen(args, env=env, cwd=HERE, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)  # its own session: the workers it started
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


EXTERNAL_TIMEOUT_S = 60
"""Seconds to wait for the separately started workers to connect (each external-cluster test
takes 30-70 s on a shared 2-core machine, the start of the scheduler and workers included)."""


@contextlib.contextmanager
def _external_cluster(tmp_path: Path, n_workers: int = 2):
    """``dask scheduler`` and ``dask worker --nworkers n_workers`` as separate processes;
    yields the scheduler's address and the workers' pids once every worker is connected."""
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = _start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(scheduler_file)], dict(os.environ))
    worker = None
    try:
        for _ in range(300):
            if scheduler_file.exists() and scheduler_file.stat().st_size:
                break
            time.sleep(0.1)
        worker = _start([dask, "worker", "--scheduler-file", str(scheduler_file), "--nworkers",
                         str(n_workers), "--nthreads", "1", "--no-dashboard", "--local-directory",
                         str(tmp_path / "workers")], dict(os.environ))
        with Client(scheduler_file=str(scheduler_file), timeout=30) as client:
            client.wait_for_workers(n_workers, timeout=EXTERNAL_TIMEOUT_S)
            address = client.scheduler.address
            pids = sorted(client.run(os.getpid).values())
        yield address, pids  # (the probe's client is closed: the run opens its own)
    finally:
        if worker is not None:
            _stop(worker)
        _stop(scheduler)


def test_external_scheduler_and_workers_write_nothing_and_match_serial(study, reference, guarded,
                                                                       tmp_path):
    with _external_cluster(tmp_path) as (address, _):
        summary = run_study(study, guarded, backend="dask", scheduler=address, batch_size=2,
                            case_fn=guarded_case)
    assert summary.jobs == 2 and summary.counts.get("error", 0) == 0
    _assert_same(reference, guarded)


def test_a_worker_killed_mid_study_loses_nothing(study, reference, guarded, tmp_path, monkeypatch):
    monkeypatch.setenv(_cases.SLEEP_ENV, "0.3")
    killed: list = []
    with _external_cluster(tmp_path) as (address, pids):  # (their nannies restart them)

        def kill_one(progress) -> None:
            if progress.batch_cases and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(progress.done)

        summary = run_study(study, guarded, backend="dask", scheduler=address, batch_size=1,
                            case_fn=_cases.slow_case, on_batch=kill_one)
    assert killed and killed[0] < summary.n_cases  # killed while batches were left
    assert summary.exit_code in (0, 1) and summary.counts.get("error", 0) == 0
    _assert_same(reference, guarded)
