"""``clfstudy report``, ``rerun`` and ``show``: work on a results directory."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from .base import BadInput, global_options, main, printable, split_axes


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--axes", multiple=True, metavar="A,B", help="Axes of the report's figures.")
@click.option("--format", "formats", multiple=True, metavar="F,G",
              help="What to write: any of pdf, png, svg, html, comma-separated or repeated "
                   "[default: pdf,png,html].")
@click.option("--force", is_flag=True, help="Redraw even if the results and options are unchanged.")
@click.option("--out", "out", type=click.Path(path_type=Path), metavar="OTHER",
              help="Draw into OTHER (new, empty or an earlier report's) instead of RESULTS_DIR/report; "
                   "RESULTS_DIR is read under its lock and left unchanged.")
@global_options
def report(results_dir: Path, axes: tuple[str, ...], formats: tuple[str, ...], force: bool,
           out: Path | None) -> None:
    """(Re)draw the report of RESULTS_DIR from the stored results."""
    from ..report import build_report
    from ..report.build import DEFAULT_FORMATS
    from ..store import ResultsDir, ResultsError, load

    chosen = [f.strip().lower() for v in formats for f in v.split(",") if f.strip()] or DEFAULT_FORMATS
    try:
        load(results_dir)
        ResultsDir(results_dir).check_entries()  # the report is never written through a link
        paths = build_report(results_dir, axes=split_axes(axes), formats=chosen, force=force, out=out)
    except (ResultsError, ValueError) as exc:
        message = str(exc)
        for word, option in (("formats: ", "--format: "), ("out: ", "--out: ")):
            if message.startswith(word):  # the library names its keyword; here it is the option
                message = option + message[len(word):]
        raise BadInput(message) from None
    for path in paths:  # (build_report listed them in the manifest; with --out, nothing there)
        click.echo(printable(str(path)))


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("case_id")
@click.option("--dt-out", type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Output step of the rerun [s] (t_end must stay a whole number of it).")
@click.option("--rtol", type=click.FloatRange(min=0, max=1, min_open=True, max_open=True), metavar="R",
              help="Relative tolerance of the rerun (atol scaled alike).")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              help="A new results directory for the rerun [default: in memory, a summary only].")
@global_options
def rerun(results_dir: Path, case_id: str, dt_out: float | None, rtol: float | None,
          out: Path | None) -> None:
    """Run case CASE_ID of RESULTS_DIR again (e.g. at a finer --dt-out or a tighter --rtol)."""
    from ..casework import CaseNotFound, rerun_case, stored_pair
    from ..store import ResultsError
    from ..study import StudyError

    try:
        outcome = rerun_case(results_dir, case_id, dt_out=dt_out, rtol=rtol, out=out)
        stored = stored_pair(results_dir, case_id)
    except (CaseNotFound, ResultsError, StudyError) as exc:
        raise BadInput(str(exc)) from None
    if out is not None:
        click.echo(printable(outcome.format(), lines=True))
        try:
            _say_verdicts(stored_pair(out, case_id) if outcome.verdicts else None, stored)
        except (CaseNotFound, ResultsError):
            pass  # (an interrupted rerun stores no pair: its summary said so)
        sys.exit(outcome.exit_code)
    for row in outcome.runs:
        click.echo(f"{printable(row['model'])}: {printable(row['status'])}, t_final {row['t_final']:.4g} s, "
                   f"max |e_theta| {row['max_abs_e_theta']:.4g} rad, {len(outcome.trajectories[row['model']])} "
                   f"samples")
    if outcome.pair is not None:
        click.echo("adequacy: " + ", ".join(f"{k} {outcome.pair.get(k)}" for k in ("bounded", "equivalent",
                                                                                  "adequate")))
    _say_verdicts(outcome.pair, stored)


def _say_verdicts(new: dict | None, stored: dict | None) -> None:
    """The rerun's verdict in words against the stored one (the same or changed)."""
    from ..report.verdicts import verdict_sentence

    if new is None:
        return
    click.echo(f"verdict: {verdict_sentence(new)}")
    if stored is not None:
        was, now = stored.get("verdict"), new.get("verdict")
        change = "the same class" if was == now else f"changed: {was} -> {now}"
        click.echo(f"stored verdict: {verdict_sentence(stored)} ({change})")


@main.command()
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("case_id")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="The file, .png, .pdf or .svg [default: RESULTS_DIR/report/case-CASE_ID.png].")
@global_options
def show(results_dir: Path, case_id: str, out: Path | None) -> None:
    """Draw the case page of CASE_ID of RESULTS_DIR to a PNG, PDF or SVG file (prints where)."""
    from ..casework import CaseNotFound, show_case
    from ..store import ResultsError

    try:
        path = show_case(results_dir, case_id, out=out)
    except (CaseNotFound, ResultsError) as exc:
        raise BadInput(str(exc)) from None
    except ValueError as exc:  # the suffix of --out (checked before anything is drawn)
        raise BadInput(f"--{exc}") from None
    click.echo(printable(str(path)))
