"""The executors of a study's batches: one batch in a worker, and the backends that run them.

:func:`run_batch` runs one :class:`BatchTask` in this process and writes the batch's part
files; on loky and dask a worker only computes the batch (:func:`compute_batch`) and this
process writes it (:func:`write_batch`).  A backend of :data:`EXECUTORS`
(serial, loky, dask) is a context manager held for a whole study: its workers (a loky pool,
a dask cluster) start at its first batches and serve every later call of
:meth:`Backend.run` (the rounds of boundary refinement), which yields a
:class:`BatchReport` per batch as it finishes.  What a batch writes depends on its cases
alone, never on which worker ran it.  :mod:`clfstudy.run.runner` plans the batches, holds a
backend and keeps the manifest.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from .. import interrupts, store
from ..trajectory import MODELS

__all__ = [
    "BACKENDS",
    "EXECUTORS",
    "THREAD_ENV",
    "WORKER_TIMEOUT",
    "Backend",
    "BatchOutcome",
    "BatchReport",
    "BatchTask",
    "DaskBackend",
    "LokyBackend",
    "MAIN_GUARD_HELP",
    "SerialBackend",
    "WorkersUnavailable",
    "compute_batch",
    "load_kernels",
    "make_backend",
    "run_batch",
    "unguarded_main_call",
    "write_batch",
]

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
    output: Any = None  # the study's output block: which samples the writer keeps
    trajectories: bool = True
    """False: the study stores no trajectories (``output: {trajectories: none}``), so a batch
    sends none back from a dask worker."""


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
    from ..version import kernel_hash, metric_hash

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


@dataclass(frozen=True)
class BatchOutcome:
    """What a batch computed, not yet written: ``(case_id, runs, pair, trajectories)`` per
    case, in the batch's order (what a dask worker sends back to the client)."""

    bid: str
    cases: tuple
    wall_s: float


def compute_batch(task: BatchTask) -> BatchOutcome:
    """Run the case function on every case of one batch; nothing is written (executed where
    the batch lands: a dask worker opens no file of the results directory)."""
    if task.limit_threads:
        _limit_threads()
    start = time.perf_counter()
    case_fn = task.case_fn
    if case_fn is None:
        from .pipeline import run_case as case_fn
    cases = []
    for case in task.cases:
        runs, pair, trajectories = _run_case(case_fn, case, task)
        cases.append((case.case_id, runs, pair, trajectories if task.trajectories else {}))
    return BatchOutcome(bid=task.bid, cases=tuple(cases), wall_s=time.perf_counter() - start)


def write_batch(task: BatchTask, outcome: BatchOutcome) -> BatchReport:
    """Write and commit the parts of one computed batch (:class:`clfstudy.store.BatchWriter`).

    Ctrl-C and SIGTERM are held meanwhile (:func:`clfstudy.interrupts.held`): an interruption
    comes before or after the batch's commit, never inside it."""
    with interrupts.held():
        return _write_batch(task, outcome)


def _write_batch(task: BatchTask, outcome: BatchOutcome) -> BatchReport:
    start = time.perf_counter()
    writer = store.BatchWriter(task.root, task.bid, task.session, input_types=task.input_types,
                               output=task.output)
    statuses = []
    try:
        for case_id, runs, pair, trajectories in outcome.cases:
            writer.add(case_id, runs, pair, trajectories)
            statuses.extend((case_id, r.get("model"), r.get("status")) for r in runs)
        committed = writer.commit()
    finally:
        writer.abort()
    return BatchReport(bid=task.bid, statuses=tuple(statuses), committed=committed,
                       wall_s=outcome.wall_s + time.perf_counter() - start)


def run_batch(task: BatchTask) -> BatchReport:
    """Run one batch in this process and write its parts."""
    if task.case_fn is None:
        load_kernels()
    return write_batch(task, compute_batch(task))


def load_kernels() -> None:
    """Load (or compile) the kernels of :func:`clfstudy.run.pipeline.run_case` in this process,
    Ctrl-C held meanwhile: numba's compiler calls back into Python from compiled code (llvmlite's
    object cache), where a ``KeyboardInterrupt`` would be swallowed and the interruption lost.
    Once per process."""
    if _LOADED:
        return
    from .pipeline import warm_up

    with interrupts.held():
        try:
            warm_up()
        except Exception as exc:  # noqa: BLE001 - an optimisation: a case loads what it needs
            log.debug("the kernels were not loaded ahead: %s", exc)
    _LOADED.append(True)


_LOADED: list = []
"""Non-empty once :func:`load_kernels` has loaded the kernels in this process."""


# --------------------------------------------------------------------------- backends
class Backend:
    """A way to run batches, held (``with``) for a whole study.

    :meth:`run` may be called many times (the grid, then each round of boundary refinement);
    the workers started by the first call serve the later ones.  Leaving the ``with`` block
    stops them: politely after a normal end, at once (the batches in flight are lost, their
    parts are never committed) after an exception or an interrupt.

    Parameters
    ----------
    jobs : int
        Processes that compute batches (loky and dask: workers; this process writes them).
    """

    name = ""

    def __init__(self, *, jobs: int = 1) -> None:
        self.jobs = max(1, int(jobs))

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(abort=exc_type is not None)

    def run(self, tasks: Sequence[BatchTask]) -> Iterator[BatchReport]:
        """Run ``tasks``; a :class:`BatchReport` per batch as it finishes."""
        raise NotImplementedError

    def close(self, *, abort: bool = False) -> None:
        """Stop the workers (killed when ``abort``); the backend can not run batches after it."""


class SerialBackend(Backend):
    """Every batch in this process, in order."""

    name = "serial"

    def run(self, tasks: Sequence[BatchTask]) -> Iterator[BatchReport]:
        for task in tasks:
            yield run_batch(task)


ORPHAN_POLL = 0.2
"""Seconds between two looks of a loky worker at its parent (an orphan stops within this)."""
EXIT_ORPHAN = 70
"""Exit status of a loky worker that outlived its parent."""


def _watch_parent(parent_pid: int) -> None:
    # a worker's parent is the fork server, which outlives the run: watch the run itself
    while True:
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(EXIT_ORPHAN)  # it computes for nobody: the next run redoes the batch
        except PermissionError:  # the pid is another user's process now: ours is gone
            os._exit(EXIT_ORPHAN)
        time.sleep(ORPHAN_POLL)


@contextmanager
def _children_hold_stop_signals() -> Iterator[None]:
    """Block :data:`~clfstudy.interrupts.STOP_SIGNALS` in this thread for the block: a process
    started meanwhile (the fork server, loky's resource tracker, a worker) inherits the block
    and keeps it until :func:`_worker_init` ignores them, so a process that is starting never
    sees Ctrl-C.  This process's own answer is :func:`clfstudy.interrupts.held`'s."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, interrupts.STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _start_fork_server(context: Any) -> None:
    """Start the fork server of ``context`` (if it is ``forkserver`` and not running yet) with
    the stop signals blocked (:func:`_children_hold_stop_signals`): every worker it forks
    inherits the block.  multiprocessing's resource tracker is started first: its start unblocks
    them in the thread that starts it (it starts with them blocked, then ignores them)."""
    if context.get_start_method() != "forkserver":
        return
    from multiprocessing import forkserver, resource_tracker

    resource_tracker.ensure_running()
    with _children_hold_stop_signals():
        forkserver.ensure_running()


def _worker_init(parent_pid: int, environ: dict) -> None:
    """First thing in a loky worker: take the run's environment ``environ`` (the fork server
    was started with the environment of the first pool of this process, not this one's), ignore
    Ctrl-C and SIGTERM (the parent answers them and stops the pool), then drop the block it was
    started with (:func:`_children_hold_stop_signals`), and stop when the run's process
    ``parent_pid`` is gone (an orphan must not compute on)."""
    os.environ.update(environ)
    os.environ.update(THREAD_ENV)  # (the fork server has them already; a spawned worker not)
    for signum in interrupts.STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, interrupts.STOP_SIGNALS)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="clfstudy-orphan-watch",
                     daemon=True).start()


PRELOAD_MODULE = "clfstudy.run.preload"
"""What the fork server imports before it forks a worker (:mod:`clfstudy.run.preload`)."""


def _worker_context() -> Any:
    """The multiprocessing context of the loky backend's workers: ``forkserver`` where there
    is one (a fork of a single-threaded server that has the kernels loaded), else ``spawn``."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # (once the server runs, it keeps what it loaded)
    context.set_forkserver_preload(["joblib.externals.loky.process_executor", PRELOAD_MODULE])
    return context


IN_FLIGHT_PER_WORKER = 2
"""Batches submitted per worker ahead of this process's writes: one computing, one waiting, so
that no worker idles while this process writes; few enough that it holds little."""
POLL_S = 0.1
"""Seconds this process waits for a loky batch at a time, signals held (the delay of Ctrl-C)."""
ABORT_SETTLE_S = 0.05
"""Seconds an interrupted loky run pauses before it kills the workers, so that loky's manager
thread has taken every submitted batch off its queue (see :meth:`LokyBackend.close`)."""


class LokyBackend(Backend):
    """``jobs`` worker processes (a loky pool) compute the batches; this process submits them
    in case order, a bounded window ahead (:data:`IN_FLIGHT_PER_WORKER`), and writes each
    as it finishes (:func:`write_batch`).

    The pool starts at the first :meth:`run` with more than one batch and serves every later
    :meth:`run`.  Its workers are forked by multiprocessing's fork server
    (:func:`_worker_context`), never from the caller: the server is a fresh interpreter
    that has loaded the kernels once (:mod:`clfstudy.run.preload`), so a worker starts in
    milliseconds, with one thread (:data:`THREAD_ENV`).  A worker ignores Ctrl-C (the
    parent stops the pool) and stops within :data:`ORPHAN_POLL` seconds when the run's
    process is gone.  This process holds Ctrl-C while it submits, waits (:data:`POLL_S` at
    a time) and writes (:func:`clfstudy.interrupts.held`): the ``KeyboardInterrupt`` comes
    between those steps.  A single batch, or ``jobs`` 1, runs in this process.  Who runs a
    batch does not change its parts (they are named by batch).
    """

    name = "loky"

    def __init__(self, *, jobs: int = 1) -> None:
        super().__init__(jobs=jobs)
        self._executor: Any = None

    def _pool(self) -> Any:
        if self._executor is None:
            from joblib.externals.loky import ProcessPoolExecutor

            context = _worker_context()
            _start_fork_server(context)
            self._executor = ProcessPoolExecutor(max_workers=self.jobs, context=context,
                                                 initializer=_worker_init,
                                                 initargs=(os.getpid(), dict(os.environ)))
        return self._executor

    def run(self, tasks: Sequence[BatchTask]) -> Iterator[BatchReport]:
        from concurrent.futures import FIRST_COMPLETED, wait

        if self.jobs < 2 or len(tasks) < 2:
            for task in tasks:
                yield run_batch(dataclasses.replace(task, limit_threads=False))
            return
        queue = iter(tasks)  # (a lazy sequence: a task's cases are built when it is submitted)
        in_flight: dict = {}  # future -> its task, in submission order
        window = IN_FLIGHT_PER_WORKER * self.jobs
        finished = False
        try:
            while True:
                with interrupts.held():
                    while len(in_flight) < window:
                        task = next(queue, None)
                        if task is None:
                            break
                        executor = self._pool()
                        with _children_hold_stop_signals():  # (spawned workers inherit it)
                            in_flight[executor.submit(compute_batch, task)] = task
                    if not in_flight:
                        break
                    done, _ = wait(list(in_flight), timeout=POLL_S, return_when=FIRST_COMPLETED)
                for future in [f for f in in_flight if f in done]:  # in submission order
                    task = in_flight.pop(future)
                    yield write_batch(task, future.result())  # a worker's error is raised here
            finished = True
        finally:
            if not finished:  # interrupted or failed: the batches in flight are lost
                self.close(abort=True)

    def close(self, *, abort: bool = False) -> None:
        executor, self._executor = self._executor, None
        if executor is not None:
            if abort:
                # loky's manager thread moves a submitted batch from its id queue to the call
                # queue when it next wakes; a shutdown with kill_workers in that moment (a
                # Ctrl-C right after a submit) makes it look the id up after clearing the
                # pending items, and its thread dies with a KeyError traceback on stderr.
                # One settle pause lets it take the ids first; nothing else waits here.
                time.sleep(ABORT_SETTLE_S)
            executor.shutdown(wait=True, kill_workers=abort)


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


class DaskBackend(Backend):
    """Batches on a dask cluster: the one at ``scheduler``, or a local cluster of ``jobs``
    single-threaded worker processes on 127.0.0.1 started at the first :meth:`run` and
    kept until :meth:`close`.

    A worker computes a batch (:func:`compute_batch`) and sends its rows and trajectories
    back; this process (the client) writes and commits its parts (:func:`write_batch`), so
    the workers open nothing under the results directory and need no shared file system.
    A batch lost with its worker is computed again by dask on another one.

    A :meth:`run` stops with :class:`WorkersUnavailable` when the cluster has had no worker
    for ``worker_timeout`` seconds [s] (a line on the log meanwhile).
    """

    name = "dask"

    def __init__(self, *, jobs: int = 1, scheduler: str | None = None,
                 worker_timeout: float = WORKER_TIMEOUT) -> None:
        super().__init__(jobs=jobs)
        self.scheduler, self.worker_timeout = scheduler, worker_timeout
        self._client: Any = None
        self._cluster: Any = None

    def _connect(self) -> Any:
        if self._client is None:
            from distributed import Client, LocalCluster

            if self.scheduler is None:
                self._cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1,
                                             processes=True, host="127.0.0.1",
                                             dashboard_address=None, env=dict(THREAD_ENV))
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.scheduler)
        return self._client

    def run(self, tasks: Sequence[BatchTask]) -> Iterator[BatchReport]:
        from distributed import wait

        client = self._connect()
        queue = iter(tasks)
        in_flight: dict = {}  # future -> its task, in submission order
        window = IN_FLIGHT_PER_WORKER * self.jobs + 1

        def submit_more() -> None:
            # a bounded number of batches at the cluster: the client holds at most that many
            # computed batches and builds the cases of a batch when it sends it
            while len(in_flight) < window:
                task = next(queue, None)
                if task is None:
                    return
                future = client.submit(compute_batch, task, pure=False,
                                       key=f"clfstudy-batch-{task.session}-{task.bid}")
                in_flight[future] = task

        finished = False
        try:
            submit_more()
            idle_since: float | None = None
            while in_flight:
                try:
                    done, _ = wait(list(in_flight), timeout=WORKER_POLL,
                                   return_when="FIRST_COMPLETED")
                except TimeoutError:  # nothing finished within the poll
                    done = set()
                except _lost_types() as exc:
                    raise self._lost(exc) from None
                for future in [f for f in in_flight if f in done]:  # in submission order
                    task = in_flight.pop(future)
                    try:
                        outcome = future.result()
                    except _lost_types() as exc:  # the scheduler or a worker went away
                        raise self._lost(exc) from None
                    future.release()
                    yield write_batch(task, outcome)  # here, in the client: workers write nothing
                submit_more()
                if done or _worker_count(client):
                    idle_since = None
                    continue
                now = time.perf_counter()
                idle_since = now if idle_since is None else idle_since
                waited = now - idle_since
                if waited >= self.worker_timeout:
                    where = self.scheduler or "(local)"
                    raise WorkersUnavailable(
                        f"the dask cluster {where} has had no worker for {waited:.0f} s "
                        f"({len(in_flight)} batches not run); start workers (dask worker "
                        f"{self.scheduler or 'ADDRESS'}) or raise --worker-timeout, and run the "
                        f"same command again to resume")
                log.warning("waiting for dask workers: none connected to %s for %.0f s (giving "
                            "up after %.0f s)", self.scheduler or "the local cluster", waited,
                            self.worker_timeout)
            finished = True
        finally:
            if in_flight and not finished:
                try:
                    client.cancel(list(in_flight))
                except Exception as exc:  # noqa: BLE001 - a lost scheduler: nothing to cancel
                    log.debug("could not cancel the dask batches: %s", exc)

    def _lost(self, exc: BaseException) -> "WorkersUnavailable":
        where = self.scheduler or "(local)"
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
        return WorkersUnavailable(f"the dask cluster {where} lost the run ({detail}); check the "
                                  f"scheduler and its workers, then run the same command again to "
                                  f"resume (finished batches are kept)")

    def close(self, *, abort: bool = False) -> None:
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        try:
            if client is not None:
                try:
                    client.close(timeout=CLOSE_TIMEOUT)
                except Exception as exc:  # noqa: BLE001 - a lost scheduler: the run says so
                    log.debug("could not close the dask client: %s", exc)
        finally:
            if cluster is not None:
                cluster.close()


CLOSE_TIMEOUT = 10
"""Seconds to wait for the dask client to close (the scheduler may be gone)."""


def _lost_types() -> tuple:
    """The exceptions of a dask scheduler or worker that went away mid-run: the connection
    closed, a worker killed (``KilledWorker``), the batches cancelled by a restarted scheduler."""
    import asyncio
    import concurrent.futures

    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    return (KilledWorker, CommClosedError, asyncio.CancelledError, concurrent.futures.CancelledError)


def unguarded_main_call(stack: Sequence[Any] | None = None) -> str | None:
    """Where a script's top level starts this run without ``if __name__ == "__main__":``
    (``"FILE, line N"``), else None.

    The worker processes of the loky backend and of a local dask cluster are started by
    multiprocessing's fork server or afresh (spawn), which imports the main module again in
    every worker: a script whose top level calls :func:`clfstudy.run_study` unguarded would
    start the study again in each of them.  Found from the calling frames (``stack``, default
    :func:`inspect.stack`): the frame of ``__main__``'s module code that leads to this call,
    and whether its line lies inside a top-level ``if __name__ == "__main__":`` block of the
    script (read with :mod:`ast`).  A notebook or an interactive session has no main file:
    None.
    """
    import ast
    import inspect
    import sys

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    name = getattr(getattr(main, "__spec__", None), "name", None) or ""
    if not path or name == "__main__" or name.endswith(".__main__"):
        return None  # nothing to import again (multiprocessing skips a package's __main__)
    frames = stack if stack is not None else inspect.stack(context=0)
    line = next((f.lineno for f in frames if f.frame.f_code.co_name == "<module>"
                 and f.frame.f_globals is vars(main)), None)
    if line is None:
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError, ValueError):
        return None
    for node in tree.body:
        if isinstance(node, ast.If) and _is_main_test(node.test) \
                and node.lineno <= line <= (node.end_lineno or node.lineno):
            return None
    return f"{path}, line {line}"


def _is_main_test(test: Any) -> bool:
    """Whether ``test`` is ``__name__ == "__main__"`` (either way round)."""
    import ast

    if not (isinstance(test, ast.Compare) and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    return any(isinstance(a, ast.Name) and a.id == "__name__" for a in sides) and \
        any(isinstance(a, ast.Constant) and a.value == "__main__" for a in sides)


MAIN_GUARD_HELP = "run_study in a script needs `if __name__ == '__main__':`, see docs/python.md"
"""The message of a run started by a script's top level (:func:`unguarded_main_call`)."""


EXECUTORS = {"serial": SerialBackend, "loky": LokyBackend, "dask": DaskBackend}
"""Backend classes by name (:data:`BACKENDS`)."""


def make_backend(name: str, *, jobs: int, scheduler: str | None = None,
                 worker_timeout: float = WORKER_TIMEOUT) -> Backend:
    """The backend ``name`` of :data:`EXECUTORS` for ``jobs`` processes (not started yet)."""
    if name == "dask":
        return DaskBackend(jobs=jobs, scheduler=scheduler, worker_timeout=worker_timeout)
    return EXECUTORS[name](jobs=jobs)
