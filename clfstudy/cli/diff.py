"""``clfstudy diff``: compare two results directories case by case (prints :func:`clfstudy.diff.diff`)."""
from __future__ import annotations

import math
from pathlib import Path

import click

from .base import BadInput, echo, echo_json, global_options, main, split_axes

ROWS_SHOWN = 40
"""The table lists at most this many cases (the largest differences first); ``--json`` has all."""


@main.command("diff")
@click.argument("a", type=click.Path(file_okay=False, path_type=Path))
@click.argument("b", type=click.Path(file_okay=False, path_type=Path))
@click.option("--by", "by", multiple=True, metavar="PATH,PATH",
              help="Match the cases by the values of these inputs instead of by case id.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@global_options
def diff_command(a: Path, b: Path, by: tuple[str, ...], as_json: bool) -> None:
    """Compare results directories A and B case by case: per case and channel the largest
    difference in tolerance units on the common output times, and the verdicts that changed."""
    from ..diff import diff
    from ..store import ResultsError

    try:
        result = diff(a, b, by=split_axes(by))
    except (ResultsError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    if as_json:
        echo_json(result.to_dict())
        return
    for line in _lines(result):
        echo(line)


def _lines(result) -> list[str]:
    """The printed comparison: the matching, the largest difference, the verdicts, a table."""
    matched = f"by {', '.join(result.by)}" if result.by else "by case id"
    lines = [f"A: {result.a}", f"B: {result.b}",
             f"{len(result.cases)} cases matched {matched}; {len(result.only_a)} only in A, "
             f"{len(result.only_b)} only in B"]
    if not result.cases:
        return lines + ["nothing to compare" + ("" if result.by else
                                                 " (other case ids: match with --by PATH,PATH)")]
    largest = result.largest
    tol = ", ".join(f"{c} {v:.3g}" for c, v in result.tolerances.items())
    lines.append(f"largest difference: {largest:.3g} tolerance units (tolerances, SI: {tol})"
                 if not math.isnan(largest) else "largest difference: none (no common samples)")
    if result.times_differ:
        lines.append(f"the output times differ in {result.times_differ} cases: compared on the "
                     f"times both have")
    changed = result.changed
    lines.append(f"verdicts changed: {len(changed)}" + "".join(
        f"\n  {c.case_a}: {c.verdict_a} -> {c.verdict_b}" for c in changed[:ROWS_SHOWN]))
    frame = result.to_pandas()
    shown = frame.sort_values("largest", ascending=False, na_position="first").head(ROWS_SHOWN)
    columns = ["case_id_a"] + (list(result.by) if result.by else []) + [
        f"{ch}_{m}" for m in result.models for ch in result.channels] + ["verdict_a", "verdict_b"]
    lines.append("largest |A - B| / tolerance per channel and model"
                 + (f" ({ROWS_SHOWN} of {len(frame)} cases, the largest first)"
                    if len(frame) > ROWS_SHOWN else "") + ":")
    lines += shown[columns].to_string(index=False, float_format=lambda x: f"{x:.3g}").splitlines()
    return lines
