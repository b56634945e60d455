"""The ``clfstudy`` command line: click commands, each a thin adapter over one library call.

Exit status: 0 success, 1 when some run did not complete (diverged,
solver_failed or error), 2 on bad input (study file, results directory,
options; nothing is written), 130 when interrupted (run the same command again
to resume).
"""
from __future__ import annotations

import logging
import shlex
import sys
from pathlib import Path

import click

from .version import __version__

EXIT_BAD_INPUT = 2
AXES_SHOWN = 10
"""``validate`` lists at most this many values per axis."""


class BadInput(click.ClickException):
    """One clear message on stderr, exit status 2."""

    exit_code = EXIT_BAD_INPUT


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


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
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
@click.pass_obj
def run(obj: dict, study: str, out: Path | None, jobs: int | None, backend: str,
        scheduler: str | None, force: bool, no_report: bool, axes: tuple[str, ...]) -> None:
    """Run every case of STUDY (resuming finished ones), store the results, draw the report."""
    from .runner import BACKENDS, RunOptionError, run_study
    from .store import ResultsError
    from .study import StudyError

    assert backend in BACKENDS
    the_study = _load_study(study)
    axes_list = _split_axes(axes)
    unknown = [a for a in axes_list or [] if a not in the_study.axes]
    if unknown:
        raise BadInput(f"--axes: {unknown} not among the study's axes {list(the_study.axes)}")
    out = out if out is not None else Path("results") / the_study.name
    try:
        summary = run_study(the_study, out, jobs=jobs, backend=backend, scheduler=scheduler,
                            force=force, progress=False if obj["quiet"] else None,
                            verbose=bool(obj["verbose"]))
    except (StudyError, ResultsError, RunOptionError) as exc:
        raise BadInput(str(exc)) from None
    click.echo(summary.format())
    if summary.interrupted:
        click.echo(f"interrupted: the finished batches are kept in {out}; resume with the same "
                   f"command (clfstudy run {shlex.quote(study)} ...)", err=True)
        sys.exit(summary.exit_code)
    if not no_report:
        from .report import build_report

        for path in build_report(out, axes=axes_list):
            click.echo(f"  report: {path}")
    sys.exit(summary.exit_code)


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
def validate(study: str) -> None:
    """Check and expand STUDY; print its cases, runs and axes."""
    s = _load_study(study)
    click.echo(f"study: {s.name}" + (f" - {s.description}" if s.description else ""))
    click.echo(f"cases: {len(s.cases)}")
    click.echo(f"models: {', '.join(s.models)}")
    click.echo(f"runs: {len(s.cases) * len(s.models)}")
    click.echo(f"study hash: {s.study_hash}")
    click.echo(f"axes: {len(s.axes)}" + ("" if s.axes else " (the base case only)"))
    for name, values in s.axes.items():
        values = list(values)
        shown = ", ".join(str(v) for v in values[:AXES_SHOWN])
        more = f", ... ({len(values) - AXES_SHOWN} more)" if len(values) > AXES_SHOWN else ""
        click.echo(f"  {name} ({len(values)}): {shown}{more}")


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--axes", multiple=True, metavar="A,B", help="Axes of the report's figures.")
def report(results_dir: Path, axes: tuple[str, ...]) -> None:
    """(Re)draw the report of RESULTS_DIR from the stored results."""
    from .report import build_report
    from .store import ResultsError, load

    try:
        load(results_dir)
        paths = build_report(results_dir, axes=_split_axes(axes))
    except (ResultsError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    for path in paths:
        click.echo(str(path))


if __name__ == "__main__":
    main()
