"""The executors of a study's batches: one batch in a worker, and the backends that run them.

:func:`run_batch` runs one :class:`BatchTask` where it lands (a loky worker, a dask worker
or this process) and writes the batch's part files itself; the backends of
:data:`EXECUTORS` (serial, loky, dask) take the tasks and yield a :class:`BatchReport` per
batch as it finishes.  What a batch writes depends on its cases alone, never on which
worker ran it.  :mod:`clfstudy.runner` plans the batches, drives an executor and keeps
the manifest and the progress.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import math
import os
import queue as _queue
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from . import store
from .trajectory import MODELS

__all__ = ["BACKENDS", "EXECUTORS", "THREAD_ENV", "WORKER_TIMEOUT", "BatchTask", "BatchReport",
           "WorkersUnavailable", "run_batch", "start_workers", "warm_parent"]

log = logging.getLogger("clfstudy")

BACKENDS = ("loky", "dask", "serial")
"""Registry of execution backends (the CLI's ``--backend`` choices)."""
THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}
"""One thread per worker process: the parallelism is across processes."""


@dataclass(frozen=True)
class BatchTask:
    """Everything a worker needs for one batch (small and picklable)."""

    root: str
    bid: str
    session: str
    cases: tuple
    models: tuple
    tolerances: dict
    channels: tuple
    case_fn: Callable | None
    input_types: dict
    limit_threads: bool = True
    adequacy: bool = True


@dataclass(frozen=True)
class BatchReport:
    """What a worker sends back: ``(case_id, model, status)`` per run."""

    bid: str
    statuses: tuple
    committed: bool
    wall_s: float


def _limit_threads() -> None:
    # For a scheduler we did not start; before numba / BLAS start their pools.
    for key, value in THREAD_ENV.items():
        os.environ.setdefault(key, value)


def _error_outcome(case: Any, models: Sequence[str], exc: BaseException, wall: float, adequacy: bool):
    from .version import kernel_hash, metric_hash

    message = f"{type(exc).__name__}: {exc}"
    runs = [{"case_id": case.case_id, "model": m, **case.inputs, "status": "error",
             "message": message, "t_final": math.nan, "n_rhs": 0, "n_steps": 0,
             "wall_s": wall, "outcome": "failed", "kernel_hash": kernel_hash(),
             "metric_hash": metric_hash()} for m in models]
    pair = None
    if adequacy and set(MODELS) <= set(models):
        pair = {"case_id": case.case_id, **case.inputs,
                **{f"status_{m}": "error" for m in MODELS}, "reason": message,
                "bounded": False, "equivalent": False, "adequate": False,
                **{f"outcome_{m}": "failed" for m in MODELS}, "transfer": "failed", "verdict": "failed_run"}
    return runs, pair, {}


def _run_case(case_fn: Callable, case: Any, task: BatchTask):
    start = time.perf_counter()
    try:
        # adequacy: {enabled: false} is passed on; a case function without the keyword
        # keeps working for studies that leave the metrics on
        extra = {} if task.adequacy else {"adequacy": False}
        outcome = case_fn(case, models=task.models, tolerances=task.tolerances,
                          channels=task.channels, **extra)
        runs = [dict(r) for r in outcome.runs]
        for r in runs:
            r.setdefault("case_id", case.case_id)
        pair = None if outcome.pair is None or not task.adequacy else dict(outcome.pair)
        trajectories = dict(outcome.trajectories or {})
        if {r.get("model") for r in runs} != set(task.models):
            raise ValueError(f"the case function returned runs for {[r.get('model') for r in runs]}, "
                             f"expected one per model of {list(task.models)}")
        return runs, pair, trajectories
    except Exception as exc:  # noqa: BLE001 - a failed case is data (style rule 5)
        return _error_outcome(case, task.models, exc, time.perf_counter() - start, task.adequacy)


def run_batch(task: BatchTask) -> BatchReport:
    """Run one batch and write its parts (executed in a worker)."""
    if task.limit_threads:
        _limit_threads()
    start = time.perf_counter()
    case_fn = task.case_fn
    if case_fn is None:
        from .pipeline import run_case as case_fn
    writer = store.BatchWriter(task.root, task.bid, task.session, input_types=task.input_types)
    statuses = []
    try:
        for case in task.cases:
            runs, pair, trajectories = _run_case(case_fn, case, task)
            writer.add(case.case_id, runs, pair, trajectories)
            statuses.extend((case.case_id, r.get("model"), r.get("status")) for r in runs)
        committed = writer.commit()
    finally:
        writer.abort()
    return BatchReport(bid=task.bid, statuses=tuple(statuses), committed=committed,
                       wall_s=time.perf_counter() - start)


# --------------------------------------------------------------------------- backends
def _serial(tasks: Sequence[BatchTask], jobs: int, scheduler: str | None) -> Iterator[BatchReport]:
    for task in tasks:
        yield run_batch(task)


def _loky(tasks: Sequence[BatchTask], jobs: int, scheduler: str | None) -> Iterator[BatchReport]:
    """``jobs`` processes: ``jobs - 1`` loky workers and the parent itself take batches from
    the front of the queue, in case order (the last ones are the small ones of the taper).

    The parent loads every kernel first (:func:`warm_parent`); on Linux the workers are then
    forked from it (:func:`start_workers`), so they start in milliseconds with the kernels
    loaded, instead of spending about a second each importing and loading them.  Who runs a
    batch does not change its parts (they are named by batch), so the results are the same as
    with any other backend.
    """
    queue = collections.deque(tasks)
    if jobs <= 1:
        while queue:
            yield run_batch(dataclasses.replace(queue.popleft(), limit_threads=False))
        return
    warm_parent(tasks)
    executor = start_workers(jobs - 1)
    # the workers' first batches are sent from here, before this process starts computing:
    # the feeding thread would wait for the interpreter lock meanwhile
    first = {executor.submit(run_batch, queue.popleft()) for _ in range(min(jobs - 1, len(queue)))}
    reports: _queue.Queue = _queue.Queue()
    stop = threading.Event()
    worker_thread = threading.Thread(target=_loky_workers,
                                     args=(queue, executor, jobs - 1, reports, stop, first),
                                     name="clfstudy-loky", daemon=True)
    worker_thread.start()
    workers_done = False
    try:
        while queue:
            try:
                task = queue.popleft()  # in order, as the workers: the small batches come last
            except IndexError:  # the workers took the last one
                break
            yield run_batch(dataclasses.replace(task, limit_threads=False))
            while not workers_done and not reports.empty():
                workers_done = (yield from _forward(reports.get()))
        while not workers_done:
            workers_done = (yield from _forward(reports.get()))
    finally:
        if not workers_done:  # interrupted or failed: stop feeding, stop the workers
            stop.set()
            queue.clear()
            executor.shutdown(wait=False, kill_workers=True)
        else:
            executor.shutdown(wait=True)


def warm_parent(tasks: Sequence[BatchTask]) -> None:
    """Load, in this process, what every batch needs before workers are forked from it: the
    kernels of the default case function (not for a custom one), and pyarrow's pandas shim
    (the first ``pa.array`` of a batch's tables imports pandas, about 0.3 s per process)."""
    import pyarrow as pa

    pa.array([0.0])
    if any(t.case_fn is None for t in tasks):
        from .pipeline import warm_up

        warm_up(adequacy=any(t.adequacy for t in tasks if t.case_fn is None))


FORK = sys.platform.startswith("linux")
"""Whether loky workers are forked from the parent (Linux) rather than started afresh
(elsewhere: fork is unsafe on macOS and absent on Windows)."""
PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal a process gets when its parent (the forking thread) ends."""


def _worker_init() -> None:
    """First thing in a forked worker: drop the parent's lock descriptors, and die with the
    parent (a worker orphaned by a killed ``run`` must not compute on, or hold the lock)."""
    store.drop_inherited_locks()
    os.environ.update(THREAD_ENV)  # for a library that starts a thread pool in this worker
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() == 1:  # the parent died before the request took effect
            os._exit(1)
    except (OSError, AttributeError):  # no prctl: the worker stops when its queue breaks
        pass


def start_workers(n_workers: int) -> Any:
    """A loky process pool of ``n_workers`` started now, from this (the main) thread.

    On Linux the workers are forked (see :data:`FORK`); each one runs :func:`_worker_init`
    first.  One thread per worker (:data:`THREAD_ENV`).  The caller shuts the pool down.
    """
    import warnings

    from joblib.externals.loky import ProcessPoolExecutor
    from joblib.externals.loky.backend.context import get_context

    if not FORK:
        return ProcessPoolExecutor(max_workers=n_workers, env=dict(THREAD_ENV))
    with warnings.catch_warnings():  # loky warns that fork is unsafe in general; see FORK
        warnings.simplefilter("ignore")
        context = get_context("fork")
    executor = ProcessPoolExecutor(max_workers=n_workers, context=context, initializer=_worker_init,
                                   env=dict(THREAD_ENV))
    # the first submission forks every worker, here: a worker dies with the thread that forked it
    for future in [executor.submit(os.getpid) for _ in range(n_workers)]:
        future.result()
    return executor


_WORKERS_DONE = object()


def _forward(item: Any) -> Iterator[BatchReport]:
    """Yield a worker's report; re-raise a worker's error; True when the workers are done."""
    if item is _WORKERS_DONE:
        return True
    if isinstance(item, BaseException):
        raise item
    yield item
    return False


def _loky_workers(queue: collections.deque, executor: Any, n_workers: int, reports: _queue.Queue,
                  stop: threading.Event, pending: set) -> None:
    """Feed batches from the front of ``queue`` to the ``n_workers`` processes of ``executor``
    (a thread), after the batches already ``pending``.  One batch is in flight per worker, so
    that the parent can still take any batch not yet started."""
    from concurrent.futures import FIRST_COMPLETED, wait

    try:
        while True:
            while not stop.is_set() and len(pending) < n_workers:
                try:
                    task = queue.popleft()
                except IndexError:
                    break
                pending.add(executor.submit(run_batch, task))
            if not pending:
                return
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                reports.put(future.result())
    except BaseException as exc:  # noqa: BLE001 - handed to the main thread
        reports.put(exc)
    finally:
        reports.put(_WORKERS_DONE)


WORKER_TIMEOUT = 60.0
"""Default seconds a dask run waits while the cluster has no worker (at the start, or after
losing them all) before it stops with :class:`WorkersUnavailable`."""
WORKER_POLL = 2.0
"""Seconds between two looks at the dask cluster's workers while waiting."""


class WorkersUnavailable(RuntimeError):
    """The dask cluster had no worker for longer than the timeout (an environment failure)."""


def _worker_count(client: Any) -> int:
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - an unreachable scheduler has no workers for us
        return 0


def _dask(tasks: Sequence[BatchTask], jobs: int, scheduler: str | None, *,
          worker_timeout: float = WORKER_TIMEOUT) -> Iterator[BatchReport]:
    """Batches on a dask cluster; stops with :class:`WorkersUnavailable` when the cluster
    has no worker for ``worker_timeout`` seconds (a line on the log meanwhile)."""
    from distributed import Client, LocalCluster, wait

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, env=dict(THREAD_ENV))
        client = Client(cluster)
    else:
        client = Client(scheduler)
    futures = []
    try:
        futures = [client.submit(run_batch, t, key=f"clfstudy-batch-{t.session}-{t.bid}",
                                 pure=False) for t in tasks]
        pending = set(futures)
        idle_since: float | None = None
        while pending:
            try:
                done, pending = wait(pending, timeout=WORKER_POLL, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished within the poll
                done = set()
            for future in done:
                yield future.result()
                future.release()
            if done or _worker_count(client):
                idle_since = None
                continue
            now = time.perf_counter()
            idle_since = now if idle_since is None else idle_since
            waited = now - idle_since
            if waited >= worker_timeout:
                raise WorkersUnavailable(
                    f"the dask cluster {scheduler or '(local)'} has had no worker for "
                    f"{waited:.0f} s ({len(pending)} batches not run); start workers "
                    f"(dask worker {scheduler or 'ADDRESS'}) or raise --worker-timeout, and "
                    f"run the same command again to resume")
            log.warning("waiting for dask workers: none connected to %s for %.0f s (giving up "
                        "after %.0f s)", scheduler or "the local cluster", waited, worker_timeout)
    finally:
        if futures:
            client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()


EXECUTORS = {"serial": _serial, "loky": _loky, "dask": _dask}
