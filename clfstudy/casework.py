"""One stored case of a study, looked at closely: find it, run it again, draw its page.

:func:`study_cases` gives every case of a results directory (the grid's, and the rounds
of boundary refinement found again from the stored tables); :func:`rerun_case` runs one
of them again, e.g. at a finer output step or a tighter tolerance, in memory or into a
new results directory of its own; :func:`show_case` draws its case page (the report's
page for one case) to a PNG, PDF or SVG file.  The CLI's ``rerun`` and ``show`` call these.
A study that stores no trajectories (``output: {trajectories: none}``) is shown and run again
the same way: the samples of the case are computed again (:mod:`clfstudy.run.recompute`).
"""
from __future__ import annotations

import difflib
import os
from pathlib import Path
from typing import Any

from .run.recompute import tree_from_inputs  # noqa: F401 - part of this module's API

__all__ = ["study_cases", "find_case", "rerun_case", "stored_pair", "show_case", "CaseNotFound", "tree_from_inputs"]


class CaseNotFound(ValueError):
    """A case id that the results directory does not hold."""


def _stored_study(results_dir: Path) -> Any:
    from .store import load

    return load(results_dir).study()  # a results directory with its study, or ResultsError


def study_cases(results_dir: str | os.PathLike) -> tuple:
    """Every case of the study stored in ``results_dir`` (:class:`clfstudy.study.Case`)."""
    from .run.runner import grow_refinement
    from .store import ResultsDir

    study = _stored_study(Path(results_dir))
    cases = tuple(study.cases)
    if study.refine is not None:
        cases = grow_refinement(study, ResultsDir(results_dir), cases)
    return study, cases


def _without_nulls(tree: dict) -> dict:
    """A full tree as a partial one: the leaves that are null (defaults that mean "none") left
    out, so that it validates as a ``base`` (the nominal case puts them back)."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            value = _without_nulls(value)
            if not value:
                continue
        elif value is None:
            continue
        out[key] = value
    return out


def find_case(results_dir: str | os.PathLike, case_id: str) -> tuple:
    """``(study, case)`` of ``case_id``; :class:`CaseNotFound` (with the nearest ids) if absent.

    The case is rebuilt from the stored study (its id must match); a case stored by another
    version of the code (whose ids differ) is rebuilt from its row of ``runs.parquet``.
    """
    import pandas as pd

    from .store import RUNS_FILE
    from .study import check_case, make_case

    study, cases = study_cases(results_dir)
    for case in cases:
        if case.case_id == case_id:
            return study, case
    runs_path = Path(results_dir) / RUNS_FILE
    if runs_path.exists():
        runs = pd.read_parquet(runs_path, filters=[("case_id", "==", str(case_id))],
                               page_checksum_verification=True)
        if len(runs):
            row = {k: (None if v is pd.NA else v) for k, v in runs.iloc[0].to_dict().items()}
            return study, make_case(check_case(tree_from_inputs(row), source="stored case"), 0)
    ids = [c.case_id for c in cases]
    near = difflib.get_close_matches(str(case_id), ids, n=1, cutoff=0.5)
    hint = f"did you mean {near[0]!r}? " if near else ""
    raise CaseNotFound(f"{results_dir}: no case {case_id!r}; {hint}the study has {len(ids)} cases "
                       f"(their ids are the case_id column of runs.parquet)")


def stored_pair(results_dir: str | os.PathLike, case_id: str) -> dict | None:
    """The stored row of pairs.parquet of ``case_id`` (None for a single-model study or a case
    without a pair), to compare a rerun's verdict with."""
    from .store import load

    pairs = load(results_dir).pairs
    if pairs is None or "case_id" not in pairs:
        return None
    rows = pairs[pairs["case_id"].astype(str) == str(case_id)]
    return rows.iloc[0].to_dict() if len(rows) else None


def rerun_case(results_dir: str | os.PathLike, case_id: str, *, dt_out: float | None = None,
               rtol: float | None = None, out: str | os.PathLike | None = None) -> Any:
    """Run one stored case again.

    Parameters
    ----------
    results_dir : path
        A results directory.
    case_id : str
        A case of it (``runs.parquet``'s ``case_id``).
    dt_out : float, optional
        Output step of the rerun [s] (``t_end`` must stay a whole number of it).
    rtol : float, optional
        Relative tolerance of the integrator (``atol`` is scaled by the same factor).
    out : path, optional
        A new results directory for the rerun (a one-case study, with its report tables);
        None runs it in memory.

    Returns
    -------
    clfstudy.run.pipeline.CaseOutcome or clfstudy.run.runner.StudySummary
        In memory: the runs, the pair and the trajectories; with ``out``: the summary.

    Raises
    ------
    CaseNotFound
        ``case_id`` is not a case of ``results_dir``.
    clfstudy.study.StudyError
        ``dt_out`` or ``rtol`` not accepted (the study file's rules).
    """
    from .run.pipeline import run_case
    from .study import check_case, make_case, study_from_mapping

    study, case = find_case(results_dir, case_id)
    sim = dict(case.tree["simulation"])
    if dt_out is not None:
        sim["dt_out"] = dt_out
    if rtol is not None:
        sim["atol"] = sim["atol"] * rtol / sim["rtol"]
        sim["rtol"] = rtol
    sim = check_case({"simulation": sim}, source="rerun")["simulation"]  # the study file's rules
    tree = {**case.tree, "simulation": sim}
    if out is None:
        return run_case(make_case(tree, 0), models=study.models, tolerances=study.tolerances,
                        channels=study.channels, adequacy=study.adequacy,
                        margins=getattr(study, "margins", True))
    from .run.runner import run_study

    one = study_from_mapping({
        "name": f"{study.name}-{case_id}", "description": f"case {case_id} of {study.name}, again",
        "base": _without_nulls(tree), "models": list(study.models),
        "adequacy": {"enabled": study.adequacy, "tolerances": dict(study.tolerances),
                     "channels": list(study.channels), "margins": getattr(study, "margins", True)}},
        source="rerun")
    return run_study(one, out, backend="serial")


def show_case(results_dir: str | os.PathLike, case_id: str, *,
              out: str | os.PathLike | None = None) -> Path:
    """Draw the case page of ``case_id`` to a file; return its path.

    Parameters
    ----------
    results_dir : path
        A results directory.
    case_id : str
        A case of it (``runs.parquet``'s ``case_id``).
    out : path, optional
        The file; its suffix names the format (``.png``, ``.pdf`` or ``.svg``, as
        :data:`clfstudy.report.output.FILE_FORMATS`); default
        ``RESULTS_DIR/report/case-<case_id>.png``.

    Raises
    ------
    ValueError
        ``out`` has another suffix (checked before anything is read or drawn).
    CaseNotFound
        ``case_id`` is not a case of ``results_dir``.
    clfstudy.run.recompute.RecomputeRefused
        A study that stores no trajectories (``output: {trajectories: none}``), whose case
        samples are computed again, read with other code than the recorded one.
    clfstudy.store.ResultsError
        The default file only: a run holds the directory's lock, or a link lies on the way
        (``report/`` or the directory itself).  A link at ``out`` is replaced, never its target.
    """
    from .report.output import FILE_FORMATS
    from .run.recompute import load_results

    if out is not None and Path(out).suffix.lower().lstrip(".") not in FILE_FORMATS:
        raise ValueError(f"out: {str(out)!r} has the suffix {Path(out).suffix or '(none)'!r}; the case "
                         f"page is written as {', '.join('.' + f for f in FILE_FORMATS)}: name the "
                         f"file with one of them")
    results = load_results(results_dir)
    ids = set(results.runs["case_id"])
    if case_id not in ids:
        near = difflib.get_close_matches(str(case_id), sorted(ids), n=1, cutoff=0.5)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise CaseNotFound(f"{results_dir}: no case {case_id!r}; {hint}the study has {len(ids)} "
                           f"cases (their ids are the case_id column of runs.parquet)")
    if results.output["trajectories"] == "none":
        # its samples are computed again to be drawn: refused here, with the reason, when the
        # running code would not give the same bits (the page would only say they are missing)
        results.trajectories(case_id=case_id, columns=["t"])
    if out is not None:  # a file of the user's: a link there is replaced, never its target
        return _draw_case(results, case_id, Path(out))
    # report/case-<id>.png: a file of the results directory, drawn under its lock (shared, as
    # a report) inside the directory, no link on the way, and listed in the manifest
    rd = results.dir
    with rd.reporting() as study_hash:
        path = _draw_case(results, case_id, rd.report / f"case-{case_id}.png", root=rd.root)
        rd.record_report([path], study_hash=study_hash)
    return path


def _draw_case(results: Any, case_id: str, path: Path, *, root: Path | None = None) -> Path:
    """Draw the case page of ``case_id`` to ``path`` (:func:`clfstudy.report.output.save_figure`)."""
    import matplotlib

    from .report import make_context
    from .report.cases import fig_case
    from .report.format import RC
    from .report.output import save_figure

    ctx = make_context(results)
    with matplotlib.rc_context(RC):
        fig = fig_case(ctx, "shown", case_id=case_id)
        return save_figure(fig, path, root=root)
