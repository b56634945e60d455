"""``clfstudy validate`` and ``clfstudy schema``: check a study file; print the study file's JSON Schema."""
from __future__ import annotations

from pathlib import Path

import click

from .base import AXES_SHOWN, BadInput, echo_json, global_options, read_study_file, printable, main


def override_paths() -> list[str]:
    """Every PATH of ``PATH=VALUE``: the case tree's leaves and groups, ``engine.failure``, the study's
    top-level keys and the keys of its sections (from the tables the validator reads)."""
    from ..study import CASE_SCHEMA, SECTIONS

    paths = [g for g in CASE_SCHEMA] + [f"{g}.{k}" for g, sub in CASE_SCHEMA.items() for k in sub]
    paths.append("engine.failure")
    for section in SECTIONS:
        if section.key not in ("base", "grid", "zip") and section.key not in CASE_SCHEMA:
            paths.append(section.key)
            paths += [f"{section.key}.{k}" for k in section.keys]
    return sorted(set(paths))


def complete_override(ctx, param, incomplete: str) -> list:
    """Shell completion of ``PATH=VALUE``: the paths that start with what is typed, each with its ``=``."""
    from click.shell_completion import CompletionItem

    return [CompletionItem(f"{p}=") for p in override_paths() if p.startswith(incomplete)]


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.argument("overrides", nargs=-1, metavar="[PATH=VALUE]...", shell_complete=complete_override)
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (name, counts, hash, axes) on stdout.")
@click.option("--show", is_flag=True, help="Print the resolved study (overrides applied) as YAML.")
@click.option("--cases", "list_cases", is_flag=True,
              help="Print one line per case: its id and the inputs that vary.")
@global_options
def validate(study: str, overrides: tuple[str, ...], as_json: bool, show: bool, list_cases: bool) -> None:
    """Check and expand STUDY (every case's trim too, as run does); print its cases, runs and axes.

    PATH=VALUE overrides the study as in clfstudy run. Warnings (inputs that do nothing) go to
    stderr; they do not change the exit status.
    """
    from ..run.runner import check_study
    from ..study import StudyError, load_study, resolved_study, varying_inputs

    if as_json:
        try:
            s = load_study(study, overrides=list(overrides), overrides_from="the command line")
            check_study(s)
        except StudyError as exc:  # still one JSON object on stdout, and the message on stderr
            echo_json({"path": study, "valid": False, "error": str(exc), "errors": list(exc.messages)})
            raise BadInput(str(exc)) from None
        _warn(s)
        payload = {"study": s.name, "description": s.description, "path": study, "valid": True,
                   "n_cases": len(s.cases), "models": list(s.models),
                   "n_runs": len(s.cases) * len(s.models), "study_hash": s.study_hash,
                   "axes": {name: {"n_values": len(list(v)), "values": list(v)}
                            for name, v in s.axes.items()},
                   "warnings": list(s.warnings),
                   **({"refine": s.refine.as_dict()} if s.refine is not None else {}),
                   **({"sensitivity": {**s.sensitivity.as_dict(), "inputs": list(s.sensitivity.names)}}
                      if s.sensitivity is not None else {})}
        if show:
            payload["resolved"] = resolved_study(s)
        if list_cases:
            varying = varying_inputs(s)
            payload["cases"] = [{"case_id": c.case_id, "index": c.index,
                                 "inputs": {k: c.inputs[k] for k in varying}} for c in s.cases]
        echo_json(payload)
        return
    s = read_study_file(study, overrides)
    try:
        check_study(s)
    except StudyError as exc:
        raise BadInput(str(exc)) from None
    _warn(s)
    if show:
        from ..study import dump_yaml

        click.echo(dump_yaml(resolved_study(s)), nl=False)
        return
    if list_cases:
        varying = varying_inputs(s)
        for c in s.cases:
            shown = ", ".join(f"{k}={_short(c.inputs[k])}" for k in varying)
            click.echo(printable(f"{c.case_id}  {c.index:>{len(str(len(s.cases)))}}  {shown}".rstrip()))
        return
    click.echo(f"study: {s.name}" + (f" - {printable(s.description)}" if s.description else ""))
    click.echo(f"cases: {len(s.cases)}")
    click.echo(f"models: {', '.join(s.models)}")
    click.echo(f"runs: {len(s.cases) * len(s.models)}")
    click.echo(f"study hash: {s.study_hash}")
    click.echo(f"axes: {len(s.axes)}" + ("" if s.axes else " (the base case only)"))
    for name, values in s.axes.items():
        values = list(values)
        shown = printable(", ".join(str(v) for v in values[:AXES_SHOWN]))
        more = f", ... ({len(values) - AXES_SHOWN} more)" if len(values) > AXES_SHOWN else ""
        click.echo(f"  {name} ({len(values)}): {shown}{more}")
    if s.refine is not None:
        tol = ", ".join(f"{a} to {t:g}" for a, t in s.refine.tolerance.items())
        click.echo(f"refine: {', '.join(s.refine.targets)} along {tol}; then up to "
                   f"{s.refine.max_cases} refinement cases")
    if s.sensitivity is not None:
        click.echo(f"sensitivity ({s.sensitivity.method}): {', '.join(s.sensitivity.outputs)} over "
                   f"{', '.join(s.sensitivity.names)}")


def _warn(s) -> None:
    for warning in s.warnings:
        click.echo(f"warning: {printable(warning)}", err=True)


def _short(value) -> str:
    """An input value for one line: numbers with 6 significant digits, lists of them alike."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)


@main.command()
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the schema to this file instead of stdout.")
@global_options
def schema(out: Path | None) -> None:
    """Print the JSON Schema of a study file (for editors: validation and completion)."""
    from ..docgen import schema_text

    text = schema_text()
    if out is None:
        click.echo(text, nl=False)
    else:
        out.write_text(text, encoding="utf-8")
        click.echo(printable(str(out)))
