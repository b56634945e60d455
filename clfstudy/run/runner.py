"""The study loop: batches on one backend, resume, progress events, the manifest.

The cases are cut, in case order, into batches on a fixed grid (batch ``k``
holds the cases ``k*batch_size .. (k+1)*batch_size - 1`` that are not finished
yet, split where a finished case interrupts them).  The batches are planned on the
case ids alone and a batch's cases are built when it is sent (a study's cases are
rebuilt from its axes, :class:`clfstudy.study.caselist.CaseList`), so the parent
never holds every case.  One batch is one task: a loky worker runs the case
function on each case and writes the batch's part files itself
(:class:`clfstudy.store.BatchWriter`) and the parent only receives the statuses;
a dask worker sends the batch's rows back and the parent writes them, so the
workers need no shared disk.  What a batch writes
depends on its cases alone, never on which worker ran it or when, so every
backend and every number of jobs gives the same tables.

Exit codes: 0 when every run completed, 1 when any run is
``solver_failed`` or ``error`` (a ``departed`` run is a result), 130 when interrupted (finished batches are kept;
run the same command again to resume).  A run that cannot be carried out raises
instead: :class:`clfstudy.store.ResultsError` / :class:`RunOptionError` for bad
input (exit 2 in the CLI), ``OSError`` or :class:`EnvironmentFailure` when the
machine failed (exit 3).

Resume is verified: every finished batch's parts are checked before they are
trusted, and again before consolidation (:meth:`clfstudy.store.ResultsDir.prune_and_scan`);
a damaged batch runs again.  The manifest always says how the run ended
(complete, interrupted, failed; a run killed without a word is recorded as
killed by the next one).
"""
from __future__ import annotations

import functools
import itertools
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from .. import store
from ..adequacy import format_verdict_counts, verdict_counts
from .budget import DISK_MARGIN, check_disk_space, disk_need  # noqa: F401 - part of this API
from .batches import (BATCHES_PER_WORKER, MAX_BATCH_SIZE, ROUND_BATCHES_PER_WORKER,  # noqa: F401
                      TAPER_BATCHES, TAPER_FACTOR, Tasks, batch_count, batch_starts, case_ids,
                      default_batch_size, plan_batches, plan_ranges, round_batch_size)
from .. import interrupts
from ..shortrepr import clip
from .executors import (BACKENDS, MAIN_GUARD_HELP, WORKER_TIMEOUT, Backend, BatchTask, make_backend,
                        unguarded_main_call)
from ..trajectory import MODELS

__all__ = ["run_study", "StudySummary", "Progress", "RunOptionError", "default_batch_size",
           "plan_batches", "plan_ranges", "case_ids", "batch_starts",
           "EnvironmentFailure", "check_study", "check_disk_space", "disk_need",
           "stores_trajectories"]

log = logging.getLogger("clfstudy")

RUN_FAILURES = ("solver_failed", "error")
"""Run statuses that make the exit code 1; a ``departed`` run is a result (exit code 0)."""
FAILED_STATUSES = RUN_FAILURES
"""The statuses counted as failed (``n_failed``, the progress's ``failed``): "failed" means
``solver_failed`` or ``error`` only, never a run that departed."""
EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130

class RunOptionError(ValueError):
    """An option of :func:`run_study` is invalid (raised before anything runs)."""


# --------------------------------------------------------------------------- progress
@dataclass(frozen=True)
class Progress:
    """Where a study stands, given to ``run_study(on_batch=...)`` at the start, after each
    batch and when a round of boundary refinement adds cases.

    Attributes
    ----------
    name : str
        The study's name.
    done : int
        Cases finished, those resumed from an earlier run included.
    total : int
        Cases of the study (grows with each refinement round).
    initial : int
        Cases already finished by an earlier run when this one started.
    failed : int
        Runs of this call that failed (solver_failed, error; a departed run is a result).
    batch_cases : int
        Cases of the batch just finished (0 at the start and when the total grows).
    elapsed_s : float
        Seconds since the batches started [s].
    """

    name: str
    done: int
    total: int
    initial: int
    failed: int
    batch_cases: int
    elapsed_s: float


class _Tally:
    """Counts the finished cases and failed runs; calls the caller's ``on_batch``."""

    def __init__(self, name: str, total: int, initial: int, on_batch: Callable | None):
        self.name, self.total, self.initial, self.done, self.failed = name, total, initial, initial, 0
        self.on_batch = on_batch
        self.start = time.perf_counter()
        self._emit(0)

    def _emit(self, batch_cases: int) -> None:
        if self.on_batch is not None:
            self.on_batch(Progress(name=self.name, done=self.done, total=self.total,
                                   initial=self.initial, failed=self.failed,
                                   batch_cases=batch_cases,
                                   elapsed_s=time.perf_counter() - self.start))

    def update(self, n_cases: int, n_failed: int) -> None:
        self.done += n_cases
        self.failed += n_failed
        self._emit(n_cases)

    def grow(self, n_cases: int) -> None:
        self.total += n_cases
        self._emit(0)


# --------------------------------------------------------------------------- summary
@dataclass
class StudySummary:
    """The outcome of :func:`run_study`.

    Attributes
    ----------
    counts : dict
        Runs by status over the whole study (resumed runs included).
    verdicts : dict or None
        Pairs per verdict class (:func:`clfstudy.adequacy.verdict_counts`, in severity order)
        over the whole study; None without pairs (a single-model study, adequacy off, or
        interrupted).
    n_skipped : int
        Cases already finished by an earlier run, not run again.
    wall_s : float
        Wall-clock time of this call [s].
    exit_code : int
        130 interrupted, 1 when some run failed (:data:`RUN_FAILURES`: ``solver_failed`` or
        ``error``), else 0 (``departed`` runs included); derived from ``counts`` and
        ``interrupted`` when the summary is made.
    """

    name: str
    out_dir: Path
    n_cases: int
    n_runs: int
    n_skipped: int
    counts: dict
    wall_s: float
    exit_code: int
    interrupted: bool = False
    backend: str = "loky"
    jobs: int = 1
    batch_size: int = 1
    n_orphans: int = 0
    n_damaged: int = 0
    verdicts: dict | None = None
    phases: dict | None = None
    """Seconds of this call by phase: ``prepare_s`` (checks, resume scan, manifest),
    ``compute_s`` (loading the kernels, starting the workers, the batches, the final check
    of the parts) and ``finish_s`` (runs.parquet, pairs.parquet, compaction)."""

    def __post_init__(self) -> None:  # one definition of the exit code, whatever the caller passed
        failed = sum(self.counts.get(s, 0) for s in RUN_FAILURES)
        self.exit_code = EXIT_INTERRUPTED if self.interrupted else EXIT_FAILED if failed else EXIT_OK

    @property
    def n_failed(self) -> int:
        return sum(self.counts.get(s, 0) for s in FAILED_STATUSES)

    def format(self, *, wall_s: float | None = None, report_s: float | None = None,
               report: Sequence[Any] = (), brief: bool = False) -> str:
        """A human-readable summary (what the CLI prints): ``wall_s`` the time to say (the
        caller's whole command; default this call's) [s], ``report_s`` the report's share of it
        [s], ``report`` its files (a line each), ``brief`` the first line alone (``run -q``)."""
        counts = ", ".join(f"{s} {n}" for s, n in self.counts.items() if n) or "no runs"
        state = "interrupted" if self.interrupted else "done"
        seconds = self.wall_s if wall_s is None else wall_s
        share = f", the report {report_s:.1f} s" if report_s is not None else ""
        lines = [f"study {self.name!r} {state}: {self.n_cases} cases, {self.n_runs} runs "
                 f"({self.n_skipped} cases resumed) in {seconds:.1f} s{share} "
                 f"[{self.backend}, {self.jobs} jobs]; runs by status: {counts}"
                 + (f"; verdicts: {format_verdict_counts(self.verdicts)}" if self.verdicts is not None else "")]
        if brief:
            return lines[0]
        lines += [f"  results: {self.out_dir}"] + [f"  report: {path}" for path in report]
        if not self.interrupted:
            lines += ["  read them with:",
                      f"    import clfstudy; r = clfstudy.load({str(self.out_dir)!r})",
                      "    r.runs, r.pairs, r.trajectories(case_id=..., model=...)",
                      f"    pandas.read_parquet({str(self.out_dir / 'runs.parquet')!r})",
                      f"    pandas.read_parquet({str(self.out_dir / 'trajectories')!r})"]
        return "\n".join(lines)

    def __repr__(self) -> str:
        counts = ", ".join(f"{s} {n}" for s, n in self.counts.items() if n) or "no runs"
        return clip(f"<StudySummary {self.name!r} {'interrupted' if self.interrupted else 'done'}: "
                    f"{self.n_cases} cases, {counts}"
                    + (f"; verdicts: {format_verdict_counts(self.verdicts)}" if self.verdicts is not None else "")
                    + f", {self.wall_s:.1f} s, exit code "
                    f"{self.exit_code}, in {str(self.out_dir)!r}>")


# --------------------------------------------------------------------------- entry point
def _check_options(study: Any, jobs: int | None, backend: str, scheduler: str | None,
                   case_fn: Callable | None, batch_size: int | None) -> int:
    if backend not in BACKENDS:
        raise RunOptionError(f"backend {backend!r} is unknown; expected one of {list(BACKENDS)}")
    if scheduler is not None and backend != "dask":
        raise RunOptionError(f"a scheduler address ({scheduler!r}) needs backend 'dask', "
                             f"not {backend!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise RunOptionError(f"jobs must be a positive integer or None (all cores), got {jobs!r}")
    if jobs is not None and jobs > MAX_JOBS:
        raise RunOptionError(f"jobs: {jobs} processes is more than {MAX_JOBS}; give at most the "
                             f"number of cores (or omit --jobs for all of them)")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int)
                                   or batch_size < 1):
        raise RunOptionError(f"batch_size must be a positive integer or None, got {batch_size!r}")
    if case_fn is not None and not callable(case_fn):
        raise RunOptionError(f"case_fn must be callable, got {type(case_fn).__name__}")
    unknown = [m for m in study.models if m not in MODELS]
    if unknown or not study.models:
        raise RunOptionError(f"study models {list(study.models)}: expected some of {list(MODELS)}")
    if backend == "serial":
        return 1
    if (where := unguarded_main_call() if jobs != 1 and scheduler is None else None) is not None:
        raise RunOptionError(f"{where}: {MAIN_GUARD_HELP} (each worker would start the study again)")
    if jobs is not None:
        return jobs
    if backend == "dask" and scheduler is not None:
        return 0  # the cluster's size, known once connected
    import joblib

    return max(1, joblib.cpu_count())


MAX_JOBS = 4096
"""The most processes a run starts (``jobs``)."""
SCHEDULER_TIMEOUT = 30
"""Seconds to wait for a dask scheduler to answer."""


def _cluster_size(scheduler: str) -> int:
    from distributed import Client

    try:
        with Client(scheduler, timeout=SCHEDULER_TIMEOUT) as probe:
            return max(1, sum(probe.nthreads().values()))
    except Exception as exc:  # noqa: BLE001 - any failure to connect is the same problem
        raise RunOptionError(f"cannot reach the dask scheduler {scheduler!r} ({exc}); check "
                             f"--scheduler or drop it for a local cluster") from None


REPAIR_ROUNDS = 2
"""Times a run recomputes batches whose parts it finds damaged after writing them."""


class EnvironmentFailure(RuntimeError):
    """The machine failed the run (a worker process died, parts keep getting damaged); not the
    study's fault.  Finished batches are kept: run the same command again to resume."""


def _one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".splitlines()
    return text[0] if text else type(exc).__name__


def _write_final(results: Any, manifest: dict, status: str, session: dict, *,
                 counts: dict | None = None, reason: str | None = None) -> None:
    """Record how the run ended; a failure to write (the disk that failed) is logged, not raised:
    the next run tells a stale "running" from the lock."""
    try:
        if counts is None:
            counts = results.part_counts()
        extra = {"reason": reason} if reason else {}
        results.write_manifest(store.finish_manifest(manifest, status=status, counts=counts,
                                                     **session, **extra))
    except Exception as exc:  # noqa: BLE001 - the original error is the one to report
        log.debug("could not record the end of the run in the manifest: %s", exc)


def _previous_manifest(results: Any) -> dict | None:
    """The manifest of the results being resumed; a damaged one is replaced (with a warning),
    and a run that ended without a word (still "running", while we hold the lock) is noted."""
    try:
        previous = results.read_manifest()
    except store.ResultsError as exc:
        log.warning("%s; a new manifest is written", exc)
        return None
    if previous and previous.get("status") == "running":
        last = (previous.get("sessions") or [{}])[-1]
        log.warning("the previous run of %s (pid %s, started %s) ended without recording its end "
                    "(killed?); its finished batches are kept", results.root, last.get("pid", "?"),
                    last.get("started", "?"))
        if previous.get("sessions"):
            previous["sessions"][-1] = {**last, "ended": store.STATUS_KILLED}
        previous["status"] = store.STATUS_KILLED
    return previous


_WORKER_DEATHS = ("TerminatedWorkerError", "BrokenProcessPool", "KilledWorker")


def _execute(tasks: Sequence[BatchTask], backend: Backend, results: Any, tally: _Tally) -> None:
    """Run ``tasks`` on ``backend``; a dead worker process becomes :class:`EnvironmentFailure`."""
    try:
        for report in backend.run(tasks):
            if not report.committed:
                raise store.ResultsError(
                    f"{results.root}: batch {report.bid} was refused (another run took "
                    f"over the directory)")
            failed = sum(s in FAILED_STATUSES for _, _, s in report.statuses)
            log.debug("batch %s: %d runs, %d failed, %.2f s", report.bid,
                      len(report.statuses), failed, report.wall_s)
            tally.update(len({c for c, _, _ in report.statuses}), failed)
    except Exception as exc:
        if type(exc).__name__ in _WORKER_DEATHS:
            raise EnvironmentFailure(
                f"a worker process died ({type(exc).__name__}: killed, or out of memory); the "
                f"finished batches are kept in {results.root}: run the same command again to "
                f"resume") from exc
        raise


def stores_trajectories(study: Any) -> bool:
    """Whether ``study`` stores its trajectories (False for ``output: {trajectories: none}``)."""
    output = getattr(study, "output", None)
    choice = output.get("trajectories") if isinstance(output, dict) else \
        getattr(output, "trajectories", None)
    return choice != "none"


def _run_pending(cases, done, size, study, state, results, case_fn, types, backend: Backend,
                 tally: _Tally, session, case_order) -> set:
    """Run the cases not in ``done`` (rerunning batches found damaged, up to
    :data:`REPAIR_ROUNDS` times); return the finished case ids."""
    damaged: list = []
    root = str(results.root.resolve())
    adequacy = bool(getattr(study, "adequacy", True))
    trajectories = stores_trajectories(study)
    if not getattr(study, "margins", True):  # adequacy: {margins: false}, passed on as a keyword
        if case_fn is None:
            from .pipeline import run_case as case_fn
        case_fn = functools.partial(case_fn, margins=False)

    def make(positions: range) -> BatchTask:
        return BatchTask(root=root, bid=store.batch_id(positions.start), session=state.session,
                         cases=tuple(cases[p] for p in positions), models=tuple(study.models),
                         tolerances=dict(study.tolerances), channels=tuple(study.channels),
                         case_fn=case_fn, input_types=types,
                         limit_threads=backend.name != "serial", adequacy=adequacy,
                         trajectories=trajectories, output=getattr(study, "output", None))

    for attempt in range(REPAIR_ROUNDS + 1):
        tasks = Tasks(plan_ranges(case_order, done, size), make)
        if not tasks:
            return done
        if attempt:
            log.warning("running %d batch(es) again whose parts were damaged during the run",
                        len(tasks))
        workers = max(1, min(backend.jobs, len(tasks)))
        session["jobs"] = max(session.get("jobs") or 0, workers) if attempt else workers
        _execute(tasks, backend, results, tally)
        done, damaged = results.rescan(case_order, study.models)
    # every round had work: unless the last one completed the study, give up
    if plan_ranges(case_order, done, size):
        raise EnvironmentFailure(
            f"{results.root}: parts written by this run were damaged again after "
            f"{REPAIR_ROUNDS} repairs ({damaged[0] if damaged else '?'}); check the disk")
    return done


def grow_refinement(study: Any, results: Any, cases: Sequence[Any], *,
                    one_round: bool = False) -> tuple:
    """``cases`` followed by the rounds of boundary refinement that the finished cases
    determine (:func:`clfstudy.run.refine.next_round`): a round is added while every case
    before it is finished (all of them, or one round with ``one_round``).  A function of
    the finished cases only, so a resumed run finds the same rounds again."""
    from .refine import TARGET_PAIRS_COLUMNS, TARGET_RUNS_COLUMNS, next_round, target_values
    from ..study import REFINE_ROUND, make_case

    runs, pairs = results.read_finished(TARGET_RUNS_COLUMNS, TARGET_PAIRS_COLUMNS)
    cases = list(cases)
    if runs is None or len(runs) == 0:
        return tuple(cases)
    try:
        targets = target_values(study.refine, runs, pairs)
    except (KeyError, TypeError):  # a table without the target's columns: nothing finished
        return tuple(cases)
    last = max(c.inputs.get(REFINE_ROUND, 0) for c in cases)
    while all(c.case_id in known for known in targets.values() for c in cases):
        trees = next_round(cases, targets, study.refine)
        if not trees:
            break
        last += 1
        start = len(cases)
        cases += [make_case(tree, start + i, extra={REFINE_ROUND: last}) for i, tree in enumerate(trees)]
        if one_round:
            break
    return tuple(cases)


def _next_round(study: Any, results: Any, cases: Sequence[Any]) -> Sequence[Any]:
    """``cases`` and the next round that the finished cases determine: of boundary refinement
    (``study.refine``) or of the search (``study.search``); ``cases`` when there is none."""
    if getattr(study, "search", None) is not None:
        from .search import SEARCH_ROUND, grow_search

        grown = grow_search(study, results, cases)
        key = SEARCH_ROUND
    elif study.refine is not None:
        grown = grow_refinement(study, results, cases, one_round=True)
        key = "refine_round"
    else:
        return cases
    if len(grown) > len(cases):
        log.info("%s %d: %d cases", key.replace("_", " "), grown[-1].inputs[key], len(grown) - len(cases))
    return grown


def write_derived(study: Any, results: Any, cases: Sequence[Any]) -> None:
    """``boundary.parquet`` (a study with ``refine``), ``sensitivity.parquet`` (with
    ``sensitivity``) and ``search.json`` (with ``search``) from the consolidated tables."""
    search = getattr(study, "search", None)
    if study.refine is None and study.sensitivity is None and search is None:
        return
    import pandas as pd

    runs = pd.read_parquet(results.runs_path, page_checksum_verification=True)
    pairs = pd.read_parquet(results.pairs_path, page_checksum_verification=True) \
        if results.pairs_path.exists() else None
    if search is not None:
        from .search import search_answer

        results.write_search(search_answer(search, cases, pairs))
    if study.refine is not None:
        from .refine import boundary_rows, target_values

        rows = boundary_rows(cases, target_values(study.refine, runs, pairs), study.refine)
        results.write_table(store.BOUNDARY_FILE, boundary_table(rows))
    if study.sensitivity is not None:
        from .sensitivity import analyze_tables

        frame = analyze_tables(study, runs, pairs)
        results.write_table(store.SENSITIVITY_FILE, store.rows_to_table(frame.to_dict("records"), table="sensitivity"))


def boundary_table(rows: Sequence[dict]) -> Any:
    """The rows of :func:`clfstudy.run.refine.boundary_rows` as an Arrow table of the declared
    columns of boundary.parquet (:mod:`clfstudy.store.schema`; every column when no crossing
    was found)."""
    import pyarrow as pa

    if not rows:
        declared = store.schema_of("boundary")
        return pa.Table.from_arrays([pa.array([], type=f.type) for f in declared], schema=declared)
    return store.rows_to_table(rows, table="boundary")


def _start_preload(preload: Callable[[], Any]) -> Any:
    import threading

    def run() -> None:
        try:
            preload()
        except Exception as exc:  # noqa: BLE001 - an optimisation: the caller imports again
            log.debug("preload failed: %s", exc)

    thread = threading.Thread(target=run, name="clfstudy-preload", daemon=True)
    thread.start()
    return thread


def check_study(study: Any) -> None:
    """What the pipeline can check before the first job (every trim has a solution);
    :class:`clfstudy.study.StudyError` naming the first case that fails."""
    from .pipeline import check_initial_states
    from ..study import StudyError

    cases = iter(study.cases)
    try:
        with interrupts.held():  # the first case loads (or compiles) the trim's kernels
            check_initial_states(itertools.islice(cases, 1))
        check_initial_states(cases)
    except StudyError:
        raise
    except ValueError as exc:
        raise StudyError(f"{study.path or study.name}: {exc}") from None


def run_study(study: Any, out_dir: str | os.PathLike, *, jobs: int | None = None,
              backend: str = "loky", scheduler: str | None = None, force: bool = False,
              on_batch: Callable[[Progress], Any] | None = None, case_fn: Callable | None = None,
              batch_size: int | None = None, worker_timeout: float = WORKER_TIMEOUT,
              preload: Callable[[], Any] | None = None) -> StudySummary:
    """Run every case of ``study`` and store the results in ``out_dir``.

    Parameters
    ----------
    study : clfstudy.study.Study
        A validated study (:func:`clfstudy.study.load_study`).
    out_dir : path
        The results directory (created).  If it holds results of the same study,
        finished cases are kept and skipped (resume).
    jobs : int, optional
        Processes that run cases; default all cores (``loky``: ``jobs`` worker processes,
        this one submits and writes the batches; ``jobs=1`` runs in this process;
        ``serial``: 1; ``dask`` with a scheduler: the cluster's threads).
    backend : {"loky", "dask", "serial"}
    scheduler : str, optional
        Address of a running dask scheduler (``backend="dask"``): the workers compute
        the batches and this process writes them, so the workers need no access to
        ``out_dir``.  Default: a local cluster on 127.0.0.1.
    force : bool
        Start over when ``out_dir`` holds results of another study (they are deleted).
    on_batch : callable, optional
        ``on_batch(progress)`` with a :class:`Progress` at the start, after every batch and
        when a refinement round adds cases (called in this thread; the CLI draws its bar
        with it).  Nothing is printed by the library itself.
    case_fn : callable, optional
        ``case_fn(case, *, models, tolerances, channels) -> CaseOutcome``;
        default :func:`clfstudy.run.pipeline.run_case`.  A study with ``adequacy: {enabled:
        false}`` also passes ``adequacy=False`` (and no pair is stored), one with ``adequacy:
        {margins: false}`` ``margins=False``.  Must be importable by the
        workers (a module-level function).
    batch_size : int, optional
        Cases per task; default :func:`default_batch_size`.
    worker_timeout : float
        ``dask``: seconds without any worker (at the start or after losing them all)
        before the run stops with :class:`WorkersUnavailable` [s].
    preload : callable, optional
        Called in a thread once the batches are done, while the results are consolidated and
        compacted (work that mostly waits for the disk and Arrow, with the workers gone): e.g.
        importing what the caller does next.  Its errors are logged, not raised.

    Returns
    -------
    StudySummary
        ``interrupted`` (exit code 130) after a ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM
        turned into one by the caller): the finished batches are kept and the manifest says
        ``interrupted`` (``complete`` when the study had finished); the same call resumes.

    Raises
    ------
    RunOptionError
        An invalid option (before anything is written).
    clfstudy.study.StudyError
        A case whose initial state cannot be resolved (default ``case_fn`` only;
        before anything is written).
    clfstudy.store.ResultsError
        ``out_dir`` holds another study's results (without ``force``), is not a
        results directory, or is in use by another run.
    clfstudy.run.executors.WorkersUnavailable
        ``dask``: no worker for ``worker_timeout`` seconds (finished batches are kept).
    """
    if isinstance(worker_timeout, bool) or not isinstance(worker_timeout, (int, float)) \
            or not worker_timeout > 0:
        raise RunOptionError(f"worker_timeout must be a positive number of seconds, got "
                             f"{worker_timeout!r}")
    jobs = _check_options(study, jobs, backend, scheduler, case_fn, batch_size)
    if case_fn is None:
        check_study(study)
    t0 = time.perf_counter()
    if scheduler is not None:  # unreachable: a bad option, before anything is written
        size = _cluster_size(scheduler)
        if jobs == 0:  # dask with a scheduler: the cluster's size sets the batch size
            jobs = size
    results = store.ResultsDir(out_dir)
    mode = results.check(study.study_hash, force=force,  # refuse before writing anything
                         output=getattr(study, "output", None))
    cases = study.cases  # (a study's cases are built when a batch is sent)
    if mode == "new":  # (a resumed or --force run is checked once the old parts are known)
        check_disk_space(results.root, cases, study.models,  # before anything is written
                         n_batches=batch_count(len(cases), batch_size or default_batch_size(len(cases), jobs)),
                         output=getattr(study, "output", None))
    record: dict = {"manifest": None, "complete": False}  # what this call has written
    outcome: dict = {}
    preloading = None
    try:
        with store.RunLock(results.root):
            try:
                noop = _locked_run(study, results, cases, record, outcome, t0=t0, force=force,
                                   jobs=jobs, backend=backend, scheduler=scheduler,
                                   case_fn=case_fn, batch_size=batch_size,
                                   worker_timeout=worker_timeout, on_batch=on_batch)
                if noop is not None:
                    return noop
                if preload is not None:
                    preloading = _start_preload(preload)
                _finish(study, results, outcome, record)
            except KeyboardInterrupt:
                outcome["interrupted"] = True
                if not outcome.get("counts"):
                    outcome["counts"] = _part_counts(results)
                _record_interrupt(results, record, outcome.get("session") or {},
                                  outcome["counts"])
    finally:
        if preloading is not None:
            preloading.join()
    t_end = time.perf_counter()
    interrupted = bool(outcome.get("interrupted"))
    counts = outcome.get("counts") or {}
    if interrupted:
        exit_code = EXIT_INTERRUPTED
    else:
        exit_code = EXIT_FAILED if sum(counts.get(s, 0) for s in FAILED_STATUSES) else EXIT_OK
    session = outcome.get("session") or {}
    t_compute = outcome.get("t_compute", t_end)
    t_finish = outcome.get("t_finish", t_end)
    phases = {"prepare_s": t_compute - t0, "compute_s": t_finish - t_compute, "finish_s": t_end - t_finish}
    state = outcome.get("state")
    final_cases = outcome.get("cases", cases)
    return StudySummary(name=study.name, out_dir=results.root, n_cases=len(final_cases),
                        n_runs=len(final_cases) * len(study.models),
                        n_skipped=outcome.get("n_skipped", 0), counts=counts, wall_s=t_end - t0,
                        exit_code=exit_code, interrupted=interrupted, backend=backend,
                        jobs=session.get("jobs", jobs), batch_size=session.get("batch_size", 1),
                        n_orphans=state.n_orphans if state is not None else 0,
                        n_damaged=len(state.damaged) if state is not None else 0, phases=phases,
                        verdicts=None if interrupted else stored_verdicts(results.root))


def stored_verdicts(root: Any) -> dict | None:
    """Pairs per verdict class of the study in ``root`` (its pairs.parquet), None without one."""
    path = Path(root) / store.PAIRS_FILE
    if not path.exists():
        return None
    import pyarrow.parquet as pq

    if "verdict" not in pq.read_schema(path).names:
        return None
    return verdict_counts(pq.read_table(path, columns=["verdict"]).column("verdict").to_pylist())


def _part_counts(results: Any) -> dict:
    try:
        return results.part_counts()
    except Exception as exc:  # noqa: BLE001 - the interrupt is the news, not this
        log.debug("could not count the finished runs: %s", exc)
        return {}


def _record_interrupt(results: Any, record: dict, session: dict, counts: dict) -> None:
    """The manifest after an interrupt: ``interrupted``, unless this call or an earlier one
    recorded the study ``complete`` (an interrupted compaction or report leaves it so)."""
    if record["complete"]:
        return
    manifest = record["manifest"]
    if manifest is None:  # interrupted before this call wrote its manifest
        try:
            manifest = results.read_manifest()
        except store.ResultsError:
            manifest = None
        if not manifest or manifest.get("status") in ("complete", "interrupted"):
            return
    _write_final(results, manifest, "interrupted", session, counts=counts)


def _locked_run(study: Any, results: Any, cases: Sequence[Any], record: dict, outcome: dict, *, t0: float,
                force: bool, jobs: int, backend: str, scheduler: str | None,
                case_fn: Callable | None, batch_size: int | None, worker_timeout: float,
                on_batch: Callable | None) -> StudySummary | None:
    """The run with the lock held, up to the consolidation; a summary when there is nothing
    to do (a completed study run again), else ``None`` with ``outcome`` filled in."""
    case_order = case_ids(cases)
    mode = results.check(study.study_hash, force=force,  # again, now that we hold the lock
                         output=getattr(study, "output", None))
    previous = _previous_manifest(results) if mode == "resume" else None
    if mode == "overwrite":
        log.info("removing the old results in %s (--force)", results.root)
        results.wipe()
    store.recover(results)  # an interrupted end step, before anything reads the parts
    if study.refine is not None:  # the refinement rounds already run (a resumed study)
        cases = grow_refinement(study, results, cases)
        case_order = case_ids(cases)
    if getattr(study, "search", None) is not None:  # the search's rounds already run
        from .search import grow_search

        cases = grow_search(study, results, cases)
        case_order = case_ids(cases)
    complete = bool(previous) and previous.get("status") == "complete"
    record["complete"] = complete
    if complete and store.is_compacted(results):
        problem = results.verify_complete(case_order, study.models, previous,
                                          pairs=bool(getattr(study, "adequacy", True)))
        if problem is None:
            # a completed study run again: nothing to do, nothing written (unless damaged)
            results.ensure_study_yaml(study)
            counts = dict(previous.get("counts") or {})
            failed = sum(counts.get(s, 0) for s in FAILED_STATUSES)
            return StudySummary(name=study.name, out_dir=results.root, n_cases=len(cases),
                                n_runs=len(cases) * len(study.models), n_skipped=len(cases),
                                counts=counts, wall_s=time.perf_counter() - t0,
                                exit_code=EXIT_FAILED if failed else EXIT_OK, backend=backend,
                                jobs=jobs, verdicts=stored_verdicts(results.root))
        # A completed study keeps no batches to re-run one by one: it runs again whole.
        log.warning("%s; the study runs again from its first case", problem)
        results.wipe()
        record["complete"] = False
    manifest = store.new_manifest(study, previous=previous)
    claimed = results.claim(manifest)  # a new directory is marked as ours first
    if claimed:
        record["manifest"] = manifest
    size = batch_size or (default_batch_size(len(cases), jobs))
    session = {"backend": backend, "jobs": jobs, "batch_size": size, "n_cases_resumed": 0}
    outcome.update(session=session, cases=cases, case_order=case_order)
    try:
        state = results.begin(study, case_order, study.models)
        outcome["state"] = state
        n_skipped = sum(c in state.done_case_ids for c in case_order)
        session["n_cases_resumed"] = outcome["n_skipped"] = n_skipped
        if n_skipped or state.n_orphans:
            log.info("resuming %s: %d of %d cases already done, %d orphan parts removed",
                     results.root, n_skipped, len(cases), state.n_orphans)
        pending = [p for p, c in enumerate(case_order) if c not in state.done_case_ids]
        check_disk_space(results.root, cases, study.models, positions=pending,
                         n_batches=batch_count(len(pending), size), output=getattr(study, "output", None))
        results.write_manifest(manifest)
        record["manifest"] = manifest
        # a study's lazy list: every case has the same input columns (the leaf table's, and
        # refine_round); other cases are typed over all of them
        types = store.input_types()
        done = set(state.done_case_ids)
        outcome["t_compute"] = time.perf_counter()
        tally = _Tally(study.name, len(cases), n_skipped, on_batch)
        # one backend (one pool, one cluster) for the grid and every refinement round
        with make_backend(backend, jobs=jobs, scheduler=scheduler,
                          worker_timeout=worker_timeout) as executor:
            while True:  # the grid, then each round of boundary refinement or of the search
                done = _run_pending(cases, done, size, study, state, results, case_fn, types,
                                    executor, tally, session, case_order)
                grown = _next_round(study, results, cases)
                if len(grown) == len(cases):
                    break
                check_disk_space(results.root, grown, study.models,
                                 positions=range(len(cases), len(grown)),
                                 n_batches=batch_count(len(grown) - len(cases), size),
                                 output=getattr(study, "output", None))
                tally.grow(len(grown) - len(cases))
                size = batch_size or round_batch_size(len(grown) - len(cases), jobs)
                cases = grown
                case_order[:] = [c.case_id for c in cases]
                outcome["cases"] = cases
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        # A worker died (e.g. killed), the disk is full...: keep what is finished, and
        # leave a manifest that says what happened (if it can still be written).
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            exc.filename = str(results.root)  # say where, when the system did not
        if record["manifest"] is not None:
            _write_final(results, manifest, "failed", session, reason=_one_line(exc))
        raise
    outcome["t_finish"] = time.perf_counter()
    return None


def _finish(study: Any, results: Any, outcome: dict, record: dict) -> None:
    """Consolidate the parts into the tables, write the derived tables and the ``complete``
    manifest, and compact the trajectories (the parts go once the tables are durable)."""
    manifest, session = record["manifest"], outcome["session"]
    cases, case_order = outcome["cases"], outcome["case_order"]
    finished: dict = {}

    def finish() -> None:
        try:
            finished.update(results.consolidate(case_order, model_order=MODELS))
            write_derived(study, results, cases)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            _write_final(results, manifest, "failed", session, reason=_one_line(exc))
            raise
        final = store.finish_manifest(manifest, status="complete", counts=finished, **session)
        final["trajectory_rows"] = results.trajectory_rows()  # checked on a rerun
        final["digests"] = results.digests()  # every byte of every file, checked on a rerun
        final["n_cases"] = len(cases)  # the grid's and the refinement's
        final["n_runs"] = len(cases) * len(study.models)  # (the readers check the tables' rows)
        results.write_manifest(final)
        record["complete"] = True

    # the resume state (parts/) goes only once the complete tables are durable
    store.compact(results, concurrently=finish)
    outcome["counts"] = finished
