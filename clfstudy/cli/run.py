"""``clfstudy run``: run a study with a progress view, then draw its report."""
from __future__ import annotations

import errno
import math
import shlex
import sys
import time
from pathlib import Path

import click

from .check import complete_override
from .base import (EXIT_INTERRUPTED, BadInput, EnvironmentFailure, closed_pipe, drop_stream, echo,
                   echo_json, global_options, read_study_file, split_axes, main)


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.argument("overrides", nargs=-1, metavar="[PATH=VALUE]...", shell_complete=complete_override)
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              help="Results directory [default: results/<name>/].")
@click.option("--jobs", "-j", type=click.IntRange(min=1), help="Processes that run cases (loky: N workers; this one writes) [default: all cores].")
@click.option("--backend", type=click.Choice(["loky", "dask", "serial"]), default="loky",
              show_default=True)
@click.option("--scheduler", metavar="ADDRESS", help="A running dask scheduler (with --backend dask).")
@click.option("--force", is_flag=True, help="Delete results of another study in --out and start over.")
@click.option("--no-report", is_flag=True, help="Do not draw the report.")
@click.option("--axes", multiple=True, metavar="A,B", help="Axes of the report's figures.")
@click.option("--worker-timeout", type=click.FloatRange(min=0, min_open=True), default=60.0,
              show_default=True, metavar="SECONDS",
              help="With dask: give up (exit 3) when the cluster has no worker this long.")
@click.option("--strict", is_flag=True,
              help="Exit 1 also when a run departed or lost tracking (by default those are results, exit 0).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (counts, paths, timings, verdicts) on stdout.")
@global_options
@click.pass_obj
def run(obj: dict, study: str, overrides: tuple[str, ...], out: Path | None, jobs: int | None,
        backend: str, scheduler: str | None, force: bool, no_report: bool, axes: tuple[str, ...],
        worker_timeout: float, strict: bool, as_json: bool) -> None:
    """Run every case of STUDY (resuming finished ones), store the results, draw the report.

    PATH=VALUE overrides the study (VALUE is YAML): a number or mapping sets that input for every
    case (aircraft.CY_dm=0.5), a list makes its grid axis (engine.thrust=[44748, 45652]).

    Exit status 0 when every run completed or ended as a result of the physics (departed, lost
    tracking; with --strict those give 1 too), 1 when some run failed (solver_failed, error).
    """
    obj = {**obj, "overrides": overrides, "strict": strict}
    try:
        _run(obj, study, out, jobs, backend, scheduler, force, no_report, axes, worker_timeout,
             as_json)
    except click.ClickException as exc:
        if as_json:  # still one JSON object on stdout (the message goes to stderr too)
            echo_json({"study_file": study, "status": "failed", "exit_code": exc.exit_code,
                        "error": exc.format_message()})
        raise


PROGRESS_EVERY_FRACTION = 0.1
"""Without a terminal, a progress line every this fraction of the cases."""


class ProgressView:
    """Draws :class:`clfstudy.run.runner.Progress` events: a tqdm bar on a terminal, plain lines
    otherwise (every :data:`PROGRESS_EVERY_FRACTION` of the cases, every batch with ``-v``),
    nothing with ``-q``."""

    def __init__(self, *, quiet: bool, verbose: bool, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.kind = None if quiet else ("bar" if tty else "lines")
        self.verbose = verbose
        self.bar = None
        self.next_line = 0
        self.step = 1

    def __call__(self, event) -> None:
        try:
            if self.kind == "bar":
                self._draw_bar(event)
            elif self.kind == "lines":
                self._write_line(event)
        except OSError as exc:
            if not closed_pipe(exc):
                raise
            self.kind = None  # the reader has gone: progress is not worth a study
            if self.stream is sys.stderr:
                drop_stream("stderr")

    def _draw_bar(self, event) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=event.total, initial=event.done, unit="case", desc=event.name,
                            file=self.stream, dynamic_ncols=True, smoothing=0.1)
        if self.bar.total != event.total:
            self.bar.total = event.total
            self.bar.refresh()
        self.bar.set_postfix(failed=event.failed, refresh=False)
        self.bar.update(event.done - self.bar.n)

    def _write_line(self, event) -> None:
        if event.batch_cases == 0:  # the start, or a refinement round: the step follows the total
            self.step = max(1, math.ceil(event.total * PROGRESS_EVERY_FRACTION))
            self.next_line = max(self.next_line, event.done + self.step)
            return
        if not (self.verbose or event.done >= self.next_line or event.done == event.total):
            return
        while self.next_line <= event.done:
            self.next_line += self.step
        rate = (event.done - event.initial) / event.elapsed_s if event.elapsed_s > 0 else math.nan
        eta = (event.total - event.done) / rate if rate > 0 else math.nan
        print(f"{event.name}: {event.done}/{event.total} cases "
              f"({100 * event.done / max(1, event.total):.0f} %), {event.failed} failed runs, "
              f"{rate:.1f} cases/s, ETA {eta:.0f} s", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            try:
                self.bar.close()
            except OSError as exc:
                if not closed_pipe(exc):
                    raise
            self.bar = None


COMPILE_S = 20
"""Rough time to compile the kernels once on a quiet machine [s] (what the first use says)."""


def _resume_command(study: str, out: Path | None, jobs: int | None, backend: str, scheduler: str | None,
                    no_report: bool, axes: tuple[str, ...], overrides: tuple[str, ...] = (),
                    strict: bool = False) -> str:
    """The ``clfstudy run`` command that resumes an interrupted run (the same options)."""
    again = ["clfstudy", "run", study, *overrides] + (["--out", str(out)] if out is not None else [])
    for flag, value in (("--jobs", jobs), ("--backend", backend if backend != "loky" else None),
                        ("--scheduler", scheduler)):
        if value is not None:
            again += [flag, str(value)]
    again += ["--no-report"] * no_report + [a for v in axes for a in ("--axes", v)]
    again += ["--strict"] * strict
    return shlex.join(again)


def _run(obj: dict, study: str, out: Path | None, jobs: int | None, backend: str,
         scheduler: str | None, force: bool, no_report: bool, axes: tuple[str, ...],
         worker_timeout: float, as_json: bool) -> None:
    summary, name, paths, report_s = None, None, [], 0.0
    try:
        the_study = read_study_file(study, obj.get("overrides", ()))
        name = the_study.name
        if not obj["quiet"]:
            for warning in the_study.warnings:
                echo(f"warning: {warning}", err=True)
        axes_list = split_axes(axes)
        unknown = [a for a in axes_list or [] if a not in the_study.axes]
        if unknown:
            raise BadInput(f"--axes: {unknown} not among the study's axes {list(the_study.axes)}")
        out = out if out is not None else Path("results") / the_study.name
        summary, paths, report_s = _run_and_report(obj, the_study, out, jobs=jobs, backend=backend,
                                                   scheduler=scheduler, force=force,
                                                   no_report=no_report, axes=axes_list,
                                                   worker_timeout=worker_timeout, as_json=as_json)
    except KeyboardInterrupt:  # before the run held its directory, or in the report
        summary = None
    total_s = time.perf_counter() - obj.get("t0", time.perf_counter())
    if summary is not None and not summary.interrupted:
        code, why = _exit_code(summary, strict=obj.get("strict", False))
        if as_json:
            payload = _run_json(summary, paths, report_s, total_s=total_s, exit_code=code)
            if why:
                payload["strict_runs"] = why
            echo_json(payload)
        else:
            echo(summary.format(wall_s=total_s, report_s=report_s if paths else None,
                                report=paths, brief=bool(obj["quiet"])))
            _say_strict(why)
        sys.exit(code)
    resume = _resume_command(study, out, jobs, backend, scheduler, no_report, axes,
                             obj.get("overrides", ()), strict=obj.get("strict", False))
    if summary is not None and not as_json:
        echo(summary.format(wall_s=total_s, brief=bool(obj["quiet"])))
    # nothing is imported here: the interrupt may have cut an import (numpy's, pyarrow's) short,
    # and the store is loaded only once the run has started
    manifest_file = getattr(sys.modules.get("clfstudy.store"), "MANIFEST_FILE", None)
    root = Path(summary.out_dir) if summary is not None else out
    # what is on disk decides the words: a run stopped while it validated returns a summary too,
    # before it has written anything
    if root is not None and manifest_file is not None and (root / manifest_file).exists():
        echo(f"interrupted: the finished batches are kept in {out}; resume with: {resume}",
             err=True)
    else:
        echo(f"interrupted before the run started (nothing written); resume with: {resume}",
             err=True)
    if as_json:
        payload = (_run_json(summary, [], 0.0, total_s=total_s, resume=resume)
                   if summary is not None else
                   {"study": name, "study_file": study, "status": "interrupted",
                    "exit_code": EXIT_INTERRUPTED, "out_dir": str(out) if out else None,
                    "resume": resume})
        echo_json(payload)
    sys.exit(EXIT_INTERRUPTED)


STRICT_SHOWN = 10
"""Runs ``--strict`` names when it makes the exit status 1 (the rest are counted)."""


def _strict_runs(summary) -> list[str]:
    """The runs that make ``--strict`` exit 1: ``"<case_id>/<model>: <outcome>"`` for each run
    that departed or lost tracking (the ``status`` and ``outcome`` columns of runs.parquet)."""
    from .. import store

    runs = Path(summary.out_dir) / store.RUNS_FILE
    if not runs.exists():
        return []
    import pyarrow.parquet as pq

    names = pq.read_schema(runs).names
    cols = [c for c in ("case_id", "model", "status", "outcome") if c in names]
    table = pq.read_table(runs, columns=cols, page_checksum_verification=True).to_pydict()
    n = len(table.get("case_id", []))
    outcomes, statuses = table.get("outcome", [None] * n), table.get("status", [None] * n)
    out = []
    for case_id, model, outcome, status in zip(table.get("case_id", []), table.get("model", [None] * n),
                                               outcomes, statuses):
        what = outcome if outcome in ("lost", "departed") else ("departed" if status == "departed" else None)
        if what is not None:
            out.append(f"{case_id}/{model}: {what}")
    return out


def _exit_code(summary, *, strict: bool) -> tuple[int, list[str]]:
    """The summary's exit code and, when ``--strict`` made it 1, the runs that did so (a run that
    departed or lost tracking); otherwise the runs list is empty."""
    if summary.exit_code or not strict:
        return summary.exit_code, []
    why = _strict_runs(summary)
    return (1 if why else 0), why


def _say_strict(why: list[str]) -> None:
    """On stderr: which runs made ``--strict`` exit 1."""
    if why:
        shown = "; ".join(why[:STRICT_SHOWN]) + (f"; and {len(why) - STRICT_SHOWN} more" if len(why) > STRICT_SHOWN
                                                  else "")
        echo(f"--strict: exit status 1 for {len(why)} runs that departed or lost tracking: {shown}", err=True)


def _say_compiling(quiet: bool) -> None:
    """Before the first run of a code version: the kernels compile once (else a long silence)."""
    if quiet:
        return
    from ..sim._numba_cache import cache_is_cold

    if cache_is_cold():
        echo(f"compiling the simulation kernels (once per installed version; about {COMPILE_S} s on "
             f"a quiet machine, longer on a busy one; later runs load them in about a second) ...",
             err=True)


def _run_and_report(obj: dict, the_study, out: Path, *, jobs: int | None, backend: str,
                    scheduler: str | None, force: bool, no_report: bool, axes: list | None,
                    worker_timeout: float, as_json: bool):
    """Run the study with a progress view, then draw the report: (summary, report paths,
    report seconds); an interrupted run returns at once (no report)."""
    from ..run.executors import WorkersUnavailable
    from ..run.runner import RunOptionError, run_study
    from ..store import ResultsError
    from ..study import StudyError

    quiet = bool(obj["quiet"])
    view = ProgressView(quiet=quiet, verbose=bool(obj["verbose"]))
    try:
        preload = None
        if not no_report:  # the plotting libraries are imported while the results are written
            from ..report.build import preload
        _say_compiling(quiet or as_json)
        summary = run_study(the_study, out, jobs=jobs, backend=backend, scheduler=scheduler,
                            force=force, on_batch=view, worker_timeout=worker_timeout,
                            preload=preload)
    except (StudyError, ResultsError, RunOptionError) as exc:
        raise BadInput(str(exc)) from None
    except WorkersUnavailable as exc:
        raise EnvironmentFailure(str(exc)) from None
    finally:
        view.close()
    if summary.interrupted or no_report:
        return summary, [], 0.0
    from ..report import build_report
    from ..store import ResultsDir

    if not (quiet or as_json):
        echo(f"drawing the report ({summary.n_cases} cases) ...", err=True)
    start = time.perf_counter()
    try:
        paths = build_report(out, axes=axes, study=the_study)
        ResultsDir(out).record_report(paths)
    except (ResultsError, ValueError) as exc:  # the report's own refusal: bad input, exit 2
        raise BadInput(f"{exc} (the study's results are stored in {out}; the "
                       f"report was not drawn)") from None
    except OSError as exc:
        where = exc.filename if exc.filename is not None else out / "report"
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise EnvironmentFailure(
                f"{where}: no space left on the device (disk full) while drawing the report; the "
                f"study's results are complete in {out}: free some space and draw the report with "
                f"clfstudy report {shlex.quote(str(out))}") from None
        if exc.filename is None:
            exc.filename = str(where)  # say where, when the system did not
        raise
    report_s = time.perf_counter() - start
    return summary, paths, report_s


def _run_json(summary, report_paths: list[Path], report_s: float, *, total_s: float,
              exit_code: int | None = None, resume: str | None = None) -> dict:
    """What ``run --json`` prints: counts, paths, timings, the verdict counts (``verdicts``: pairs
    per headline class, in severity order) and the adequacy counts (``adequacy``)."""
    from .. import store

    root = Path(summary.out_dir)
    adequacy = None
    pairs = root / store.PAIRS_FILE
    if pairs.exists() and not summary.interrupted:
        import pyarrow.parquet as pq

        names = [n for n in ("bounded", "equivalent", "adequate")
                 if n in pq.read_schema(pairs).names]
        table = pq.read_table(pairs, columns=names, page_checksum_verification=True)
        adequacy = {"pairs": table.num_rows,
                    **{n: sum(bool(v) for v in table.column(n).to_pylist()) for n in names}}
    files = {"study": root / store.STUDY_FILE, "manifest": root / store.MANIFEST_FILE,
             "runs": root / store.RUNS_FILE, "pairs": pairs, "units": root / store.UNITS_FILE,
             "trajectories": root / store.TRAJECTORIES_DIR, "boundary": root / store.BOUNDARY_FILE,
             "sensitivity": root / store.SENSITIVITY_FILE}
    return {
        "study": summary.name, "status": "interrupted" if summary.interrupted else "complete",
        "exit_code": summary.exit_code if exit_code is None else exit_code, "out_dir": str(root),
        "n_cases": summary.n_cases, "n_runs": summary.n_runs, "n_cases_resumed": summary.n_skipped,
        "counts": dict(summary.counts), "n_failed": summary.n_failed, "verdicts": summary.verdicts,
        "adequacy": adequacy,
        "files": {k: str(v) for k, v in files.items() if v.exists()},
        "report": [str(p) for p in report_paths],
        "timings": {"total_s": round(total_s, 3), "run_s": round(summary.wall_s, 3),
                    "report_s": round(report_s, 3),
                    **{k: round(v, 3) for k, v in (summary.phases or {}).items()}},
        "backend": summary.backend, "jobs": summary.jobs, "batch_size": summary.batch_size,
        **({"resume": resume} if resume else {}),
    }
