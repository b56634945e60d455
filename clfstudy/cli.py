"""The ``clfstudy`` command line: click commands, each a thin adapter over one library call.

Exit status, one meaning each: 0 success, 1 when some run did not complete
(diverged, solver_failed or error), 2 on bad input (study file, options,
results directory; nothing is written), 3 when the environment failed (disk
full, read-only, permission denied, a worker process died, no dask worker, out
of memory: one line saying what and where), 130 when interrupted (Ctrl-C or
SIGTERM; run the same command again to resume).  No traceback reaches the
user; ``-v`` adds it.

The global options ``-v`` / ``-q`` are accepted before and after the subcommand;
``--json`` makes ``validate`` and ``run`` print one JSON object on stdout (and
nothing else there).  Shell completion: ``eval "$(_CLFSTUDY_COMPLETE=bash_source
clfstudy)"`` (``zsh_source`` for zsh; ``_CLFSTUDY_COMPLETE=fish_source clfstudy |
source`` for fish).
"""
from __future__ import annotations

import errno
import functools
import json
import logging
import math
import shlex
import signal
import sys
import time
import traceback
import unicodedata
from pathlib import Path

import click

from .version import __version__

EXIT_BAD_INPUT = 2
EXIT_ENVIRONMENT = 3
EXIT_INTERRUPTED = 130
_ENVIRONMENT_ERRNOS = {
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EIO: "input/output error",
}
_BAD_PATH_ERRNOS = {errno.ENAMETOOLONG, errno.ENOTDIR, errno.EEXIST, errno.ELOOP, errno.EISDIR}
"""Errors of a path the user gave (exit 2), not of the machine."""
AXES_SHOWN = 10
"""``validate`` lists at most this many values per axis."""


class BadInput(click.ClickException):
    """One clear message on stderr, exit status 2."""

    exit_code = EXIT_BAD_INPUT


class EnvironmentFailure(click.ClickException):
    """The environment failed (no dask worker): one message on stderr, exit status 3."""

    exit_code = EXIT_ENVIRONMENT


def _global_options(command):
    """``-v`` / ``-q`` on a subcommand too (``clfstudy run STUDY -q``), adding to the group's."""
    @click.option("-v", "--verbose", "sub_verbose", count=True, help="More detail (a line per batch).")
    @click.option("-q", "--quiet", "sub_quiet", is_flag=True, help="Only errors and the summary; no progress.")
    @functools.wraps(command)
    def wrapper(*args, sub_verbose: int = 0, sub_quiet: bool = False, **kwargs):
        ctx = click.get_current_context()
        obj = ctx.ensure_object(dict)
        obj["verbose"] = obj.get("verbose", 0) + sub_verbose
        obj["quiet"] = obj.get("quiet", False) or sub_quiet
        if sub_verbose or sub_quiet:
            _setup_logging(obj["verbose"], obj["quiet"])
        return command(*args, **kwargs)
    return wrapper


def _echo_json(payload: dict) -> None:
    click.echo(json.dumps(payload, indent=2, default=str))


def _printable(text: str) -> str:
    """``text`` with control characters (terminal escape sequences, line breaks...) escaped."""
    return "".join(ch.encode("unicode_escape").decode("ascii")
                   if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp") else ch for ch in str(text))


def _classify(exc: BaseException) -> tuple[int, str]:
    """(exit status, one line) for an exception that escaped a command."""
    from .runner import EnvironmentFailure as RunnerFailure

    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else ""
        what = _ENVIRONMENT_ERRNOS.get(exc.errno) or exc.strerror or str(exc)
        if exc.errno in _BAD_PATH_ERRNOS:
            return EXIT_BAD_INPUT, f"{where}: {what}; choose another path (--out)"
        return EXIT_ENVIRONMENT, (f"{where}: {what}" if where else what) + \
            "; fix it and run the same command again (a run resumes where it stopped)"
    if isinstance(exc, RunnerFailure):
        return EXIT_ENVIRONMENT, str(exc)
    if isinstance(exc, MemoryError):
        return EXIT_ENVIRONMENT, "out of memory; use fewer --jobs or a smaller study"
    if isinstance(exc, RecursionError):
        return EXIT_BAD_INPUT, "the input is nested too deeply"
    return EXIT_ENVIRONMENT, (f"internal error ({type(exc).__name__}: {exc}); rerun with -v for the "
                              f"traceback and please report it")


class _Main(click.Group):
    """The command group: maps what escapes a command to one line and an exit status."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[_ARGV] = list(args)  # the command line, for the resume hint of an early Ctrl-C
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context):
        previous = {}
        try:
            for signum in _INTERRUPTS:  # SIGTERM as Ctrl-C: keep what is finished
                previous[signum] = signal.signal(signum, _interrupt)
        except ValueError:  # not the main thread
            previous = {}
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except KeyboardInterrupt:  # before a command could say more (``run`` does)
            command_line = [a for a in ctx.meta.get(_ARGV, []) if a not in ("-v", "-q")]
            again = (f"; resume with: clfstudy {shlex.join(command_line)}"
                     if command_line[:1] == ["run"] else "")
            click.echo(f"clfstudy: interrupted{again}", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback
            code, message = _classify(exc)
            if (ctx.obj or {}).get("verbose"):
                traceback.print_exc(file=sys.stderr)
            click.echo(f"Error: {_printable(' '.join(message.split()))}", err=True)
            ctx.exit(code)
        finally:
            for signum, handler in previous.items():
                # the program (entry) is ending: a late signal must not kill it by the signal
                signal.signal(signum, signal.SIG_IGN if _AS_PROGRAM else handler)


_INTERRUPTS = (signal.SIGINT, signal.SIGTERM)
_ARGV = "clfstudy.argv"
_AS_PROGRAM = False
"""Set by :func:`entry`: this process is the ``clfstudy`` program, not a caller of :func:`main`."""


def _interrupt(signum, frame) -> None:
    """Ctrl-C or SIGTERM: a ``KeyboardInterrupt`` once; later signals are ignored while the
    run stops its workers and records the interruption (a few seconds at most), so that a
    second Ctrl-C cannot cut that short."""
    for other in _INTERRUPTS:
        signal.signal(other, signal.SIG_IGN)
    raise KeyboardInterrupt



def _setup_logging(verbose: int, quiet: bool) -> None:
    logger = logging.getLogger("clfstudy")
    for handler in [h for h in logger.handlers if getattr(h, "_clfstudy_cli", False)]:
        logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("clfstudy: %(message)s"))
    handler._clfstudy_cli = True
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def _load_study(path: str):
    from .study import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as exc:
        raise BadInput(str(exc)) from None


def _split_axes(values: tuple[str, ...]) -> list[str] | None:
    """``--axes A,B`` (repeatable); commas inside parentheses (``zip(a, b)``) do not split."""
    out: list[str] = []
    for value in values:
        depth, item = 0, ""
        for ch in value:
            depth += (ch == "(") - (ch == ")")
            if ch == "," and depth == 0:
                out.append(item.strip())
                item = ""
            else:
                item += ch
        out.append(item.strip())
    out = [a for a in out if a]
    return out or None


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="clfstudy")
@click.option("-v", "--verbose", count=True, help="More detail (a line per batch).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors and the summary; no progress.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Batch studies of the CLF tracking controller: simplified vs full model adequacy."""
    _setup_logging(verbose, quiet)
    ctx.obj = {"verbose": verbose, "quiet": quiet}


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              help="Results directory [default: results/<name>/].")
@click.option("--jobs", "-j", type=click.IntRange(min=1), help="Processes that run cases (loky: this one and N-1 workers) [default: all cores].")
@click.option("--backend", type=click.Choice(["loky", "dask", "serial"]), default="loky",
              show_default=True)
@click.option("--scheduler", metavar="ADDRESS", help="A running dask scheduler (with --backend dask).")
@click.option("--force", is_flag=True, help="Delete results of another study in --out and start over.")
@click.option("--no-report", is_flag=True, help="Do not draw the report.")
@click.option("--axes", multiple=True, metavar="A,B", help="Axes of the report's figures.")
@click.option("--worker-timeout", type=click.FloatRange(min=0, min_open=True), default=60.0,
              show_default=True, metavar="SECONDS",
              help="With dask: give up (exit 3) when the cluster has no worker this long.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (counts, paths, timings, verdicts) on stdout.")
@_global_options
@click.pass_obj
def run(obj: dict, study: str, out: Path | None, jobs: int | None, backend: str,
        scheduler: str | None, force: bool, no_report: bool, axes: tuple[str, ...],
        worker_timeout: float, as_json: bool) -> None:
    """Run every case of STUDY (resuming finished ones), store the results, draw the report."""
    try:
        _run(obj, study, out, jobs, backend, scheduler, force, no_report, axes, worker_timeout,
             as_json)
    except click.ClickException as exc:
        if as_json:  # still one JSON object on stdout (the message goes to stderr too)
            _echo_json({"study_file": study, "status": "failed", "exit_code": exc.exit_code,
                        "error": exc.format_message()})
        raise


PROGRESS_EVERY_FRACTION = 0.1
"""Without a terminal, a progress line every this fraction of the cases."""


class ProgressView:
    """Draws :class:`clfstudy.runner.Progress` events: a tqdm bar on a terminal, plain lines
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
        if self.kind == "bar":
            self._draw_bar(event)
        elif self.kind == "lines":
            self._write_line(event)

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
            self.bar.close()
            self.bar = None


def _resume_command(study: str, out: Path | None, jobs: int | None, backend: str, scheduler: str | None,
                    no_report: bool, axes: tuple[str, ...]) -> str:
    """The ``clfstudy run`` command that resumes an interrupted run (the same options)."""
    again = ["clfstudy", "run", study] + (["--out", str(out)] if out is not None else [])
    for flag, value in (("--jobs", jobs), ("--backend", backend if backend != "loky" else None),
                        ("--scheduler", scheduler)):
        if value is not None:
            again += [flag, str(value)]
    again += ["--no-report"] * no_report + [a for v in axes for a in ("--axes", v)]
    return shlex.join(again)


def _run(obj: dict, study: str, out: Path | None, jobs: int | None, backend: str,
         scheduler: str | None, force: bool, no_report: bool, axes: tuple[str, ...],
         worker_timeout: float, as_json: bool) -> None:
    summary, name = None, None
    try:
        the_study = _load_study(study)
        name = the_study.name
        axes_list = _split_axes(axes)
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
    if summary is not None and not summary.interrupted:
        if as_json:
            _echo_json(_run_json(summary, paths, report_s))
        sys.exit(summary.exit_code)
    resume = _resume_command(study, out, jobs, backend, scheduler, no_report, axes)
    if summary is not None and not as_json:
        click.echo(summary.format())
    # nothing is imported here: the interrupt may have cut an import (numpy's, pyarrow's) short,
    # and the store is loaded only once the run has started
    manifest_file = getattr(sys.modules.get("clfstudy.store"), "MANIFEST_FILE", None)
    if summary is not None or (out is not None and manifest_file is not None
                               and (out / manifest_file).exists()):
        click.echo(f"interrupted: the finished batches are kept in {out}; resume with: {resume}",
                   err=True)
    else:
        click.echo(f"interrupted before the run started (nothing written); resume with: {resume}",
                   err=True)
    if as_json:
        payload = (_run_json(summary, [], 0.0, resume=resume) if summary is not None else
                   {"study": name, "study_file": study, "status": "interrupted",
                    "exit_code": EXIT_INTERRUPTED, "out_dir": str(out) if out else None,
                    "resume": resume})
        _echo_json(payload)
    sys.exit(EXIT_INTERRUPTED)


def _run_and_report(obj: dict, the_study, out: Path, *, jobs: int | None, backend: str,
                    scheduler: str | None, force: bool, no_report: bool, axes: list | None,
                    worker_timeout: float, as_json: bool):
    """Run the study with a progress view, then draw the report: (summary, report paths,
    report seconds); an interrupted run returns at once (no report)."""
    from .executors import WorkersUnavailable
    from .runner import RunOptionError, run_study
    from .store import ResultsError
    from .study import StudyError

    view = ProgressView(quiet=bool(obj["quiet"]), verbose=bool(obj["verbose"]))
    try:
        preload = None
        if not no_report:  # the plotting libraries are imported while the results are written
            from .report.build import preload
        summary = run_study(the_study, out, jobs=jobs, backend=backend, scheduler=scheduler,
                            force=force, on_batch=view, worker_timeout=worker_timeout,
                            preload=preload)
    except (StudyError, ResultsError, RunOptionError) as exc:
        raise BadInput(str(exc)) from None
    except WorkersUnavailable as exc:
        raise EnvironmentFailure(str(exc)) from None
    finally:
        view.close()
    if summary.interrupted:
        return summary, [], 0.0
    if not as_json:
        click.echo(summary.format())
    paths: list[Path] = []
    report_s = 0.0
    if not no_report:
        from .report import build_report
        from .store import ResultsDir

        start = time.perf_counter()
        paths = build_report(out, axes=axes, study=the_study)
        report_s = time.perf_counter() - start
        ResultsDir(out).record_report(paths)
        if not as_json:
            for path in paths:
                click.echo(f"  report: {path}")
    return summary, paths, report_s


def _run_json(summary, report_paths: list[Path], report_s: float, resume: str | None = None) -> dict:
    """What ``run --json`` prints: counts, paths, timings and the verdict summary."""
    from . import store

    root = Path(summary.out_dir)
    verdicts = None
    pairs = root / store.PAIRS_FILE
    if pairs.exists() and not summary.interrupted:
        import pyarrow.parquet as pq

        names = [n for n in ("bounded", "equivalent", "adequate")
                 if n in pq.read_schema(pairs).names]
        table = pq.read_table(pairs, columns=names)
        verdicts = {"pairs": table.num_rows,
                    **{n: sum(bool(v) for v in table.column(n).to_pylist()) for n in names}}
    files = {"study": root / store.STUDY_FILE, "manifest": root / store.MANIFEST_FILE,
             "runs": root / store.RUNS_FILE, "pairs": pairs, "units": root / store.UNITS_FILE,
             "trajectories": root / store.TRAJECTORIES_DIR, "boundary": root / store.BOUNDARY_FILE,
             "sensitivity": root / store.SENSITIVITY_FILE}
    return {
        "study": summary.name, "status": "interrupted" if summary.interrupted else "complete",
        "exit_code": summary.exit_code, "out_dir": str(root),
        "n_cases": summary.n_cases, "n_runs": summary.n_runs, "n_cases_resumed": summary.n_skipped,
        "counts": dict(summary.counts), "n_failed": summary.n_failed, "verdicts": verdicts,
        "files": {k: str(v) for k, v in files.items() if v.exists()},
        "report": [str(p) for p in report_paths],
        "timings": {"run_s": round(summary.wall_s, 3), "report_s": round(report_s, 3),
                    **{k: round(v, 3) for k, v in (summary.phases or {}).items()}},
        "backend": summary.backend, "jobs": summary.jobs, "batch_size": summary.batch_size,
        **({"resume": resume} if resume else {}),
    }


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (name, counts, hash, axes) on stdout.")
@_global_options
def validate(study: str, as_json: bool) -> None:
    """Check and expand STUDY (every case's trim too, as run does); print its cases, runs and axes."""
    from .runner import check_study
    from .study import StudyError, load_study

    if as_json:
        try:
            s = load_study(study)
            check_study(s)
        except StudyError as exc:  # still one JSON object on stdout, and the message on stderr
            _echo_json({"path": study, "valid": False, "error": str(exc)})
            raise BadInput(str(exc)) from None
        _echo_json({"study": s.name, "description": s.description, "path": study, "valid": True,
                    "n_cases": len(s.cases), "models": list(s.models),
                    "n_runs": len(s.cases) * len(s.models), "study_hash": s.study_hash,
                    "axes": {name: {"n_values": len(list(v)), "values": list(v)}
                             for name, v in s.axes.items()},
                    **({"refine": s.refine.as_dict()} if s.refine is not None else {}),
                    **({"sensitivity": {**s.sensitivity.as_dict(), "inputs": list(s.sensitivity.names)}}
                       if s.sensitivity is not None else {})})
        return
    s = _load_study(study)
    try:
        check_study(s)
    except StudyError as exc:
        raise BadInput(str(exc)) from None
    click.echo(f"study: {s.name}" + (f" - {_printable(s.description)}" if s.description else ""))
    click.echo(f"cases: {len(s.cases)}")
    click.echo(f"models: {', '.join(s.models)}")
    click.echo(f"runs: {len(s.cases) * len(s.models)}")
    click.echo(f"study hash: {s.study_hash}")
    click.echo(f"axes: {len(s.axes)}" + ("" if s.axes else " (the base case only)"))
    for name, values in s.axes.items():
        values = list(values)
        shown = _printable(", ".join(str(v) for v in values[:AXES_SHOWN]))
        more = f", ... ({len(values) - AXES_SHOWN} more)" if len(values) > AXES_SHOWN else ""
        click.echo(f"  {name} ({len(values)}): {shown}{more}")
    if s.refine is not None:
        tol = ", ".join(f"{a} to {t:g}" for a, t in s.refine.tolerance.items())
        click.echo(f"refine: {', '.join(s.refine.targets)} along {tol}; then up to "
                   f"{s.refine.max_cases} refinement cases")
    if s.sensitivity is not None:
        click.echo(f"sensitivity ({s.sensitivity.method}): {', '.join(s.sensitivity.outputs)} over "
                   f"{', '.join(s.sensitivity.names)}")


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--axes", multiple=True, metavar="A,B", help="Axes of the report's figures.")
@click.option("--format", "formats", multiple=True, metavar="F,G",
              help="What to write: any of pdf, png, svg, html, comma-separated or repeated "
                   "[default: pdf,png,html].")
@click.option("--force", is_flag=True, help="Redraw even if the results and options are unchanged.")
@_global_options
def report(results_dir: Path, axes: tuple[str, ...], formats: tuple[str, ...], force: bool) -> None:
    """(Re)draw the report of RESULTS_DIR from the stored results."""
    from .report import build_report
    from .report.build import DEFAULT_FORMATS
    from .store import ResultsDir, ResultsError, load

    chosen = [f.strip().lower() for v in formats for f in v.split(",") if f.strip()] or DEFAULT_FORMATS
    try:
        load(results_dir)
        ResultsDir(results_dir).check_entries()  # the report is never written through a link
        paths = build_report(results_dir, axes=_split_axes(axes), formats=chosen, force=force)
    except (ResultsError, ValueError) as exc:
        message = str(exc)
        if message.startswith("formats: "):  # the library names its keyword; here it is --format
            message = "--format: " + message[len("formats: "):]
        raise BadInput(message) from None
    ResultsDir(results_dir).record_report(paths)
    for path in paths:
        click.echo(str(path))


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("case_id")
@click.option("--dt-out", type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Output step of the rerun [s] (t_end must stay a whole number of it).")
@click.option("--rtol", type=click.FloatRange(min=0, max=1, min_open=True, max_open=True), metavar="R",
              help="Relative tolerance of the rerun (atol scaled alike).")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              help="A new results directory for the rerun [default: in memory, a summary only].")
@_global_options
def rerun(results_dir: Path, case_id: str, dt_out: float | None, rtol: float | None,
          out: Path | None) -> None:
    """Run case CASE_ID of RESULTS_DIR again (e.g. at a finer --dt-out or a tighter --rtol)."""
    from .casework import CaseNotFound, rerun_case
    from .store import ResultsError
    from .study import StudyError

    try:
        outcome = rerun_case(results_dir, case_id, dt_out=dt_out, rtol=rtol, out=out)
    except (CaseNotFound, ResultsError, StudyError) as exc:
        raise BadInput(str(exc)) from None
    if out is not None:
        click.echo(outcome.format())
        sys.exit(outcome.exit_code)
    for row in outcome.runs:
        click.echo(f"{row['model']}: {row['status']}, t_final {row['t_final']:.4g} s, "
                   f"max |e_theta| {row['max_abs_e_theta']:.4g} rad, {len(outcome.trajectories[row['model']])} "
                   f"samples")
    if outcome.pair is not None:
        click.echo("pair: " + ", ".join(f"{k} {outcome.pair.get(k)}" for k in ("bounded", "equivalent",
                                                                              "adequate")))


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("case_id")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="The file, .png, .pdf or .svg [default: RESULTS_DIR/report/case-CASE_ID.png].")
@_global_options
def show(results_dir: Path, case_id: str, out: Path | None) -> None:
    """Draw the case page of CASE_ID of RESULTS_DIR to a PNG, PDF or SVG file (prints where)."""
    from .casework import CaseNotFound, show_case
    from .store import ResultsDir, ResultsError

    try:
        if out is None:
            ResultsDir(results_dir).check_entries()  # never written through a link
        path = show_case(results_dir, case_id, out=out)
    except (CaseNotFound, ResultsError) as exc:
        raise BadInput(str(exc)) from None
    except ValueError as exc:  # the suffix of --out (checked before anything is drawn)
        raise BadInput(f"--{exc}") from None
    if out is None:
        ResultsDir(results_dir).record_report([path])
    click.echo(str(path))


@main.command()
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the schema to this file instead of stdout.")
@_global_options
def schema(out: Path | None) -> None:
    """Print the JSON Schema of a study file (for editors: validation and completion)."""
    from .docgen import schema_text

    text = schema_text()
    if out is None:
        click.echo(text, nl=False)
    else:
        out.write_text(text, encoding="utf-8")
        click.echo(str(out))


def entry() -> None:
    """The ``clfstudy`` program (the console script and ``python -m clfstudy``): :func:`main`,
    after which Ctrl-C and SIGTERM are ignored while the interpreter shuts down (the command has
    finished and said how; a late signal must not end the process by the signal instead)."""
    global _AS_PROGRAM
    _AS_PROGRAM = True
    main()


if __name__ == "__main__":
    entry()
