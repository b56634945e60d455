"""Figures of a study's stored results, and the PDF report.

:func:`build_report` opens a results directory (:func:`clfstudy.store.load`), builds one
:class:`ReportContext` (the tables, the study's axes, the cases of the case pages) and
draws the figures of the registry :data:`FIGURES` in order: one page of
``report/report.pdf`` and one ``report/<name>.png`` per figure.  A figure function takes
the context and returns a :class:`matplotlib.figure.Figure`, or None when it does not
apply (no pairs in a single-model study, no axes in a one-case study, a case role no case
fills); it never writes anything.

The figures, in page order:

* ``summary`` — counts by status and verdict, each check's passes, the worst pairs, the axes;
* ``adequacy_map`` — B1 (colour, diverging at the limit 1) and the verdict (hatching) over
  two axes, small multiples over a third, aggregated over the others;
* ``outcome_map`` — per model: tracking / lost / diverged / failed over the same axes;
* ``case_<role>`` — S against F over time for the nominal, worst adequate, worst
  inadequate and first failed cases (:data:`ROLES`, :func:`select_cases`);
* ``distributions`` — histograms of B1..B4 with their pass limits;
* ``topology`` — T4 exponents of S against F, T3 agreement per case and Jacobian time;
* ``provenance`` — the study file, versions, hashes, times.

Figures are plain ``Figure`` objects rendered by Agg: no pyplot, no global backend; the
fonts are set by a :func:`matplotlib.rc_context` around the drawing only.  The stored
tables are SI with angles in radians (``spec/study-and-results.md``); every figure shows
angles in degrees and names the unit on every axis.  The two models have the same colour
everywhere (:data:`MODEL_COLORS`).

The modules, each importing only those above it:

* :mod:`.style` — page sizes, fonts (:data:`RC`), colours, figure and text-page helpers;
* :mod:`.values` — values of the tables as text and numbers, metric columns, verdict text;
* :mod:`.axes` — the study's axes (:class:`Axis`, :func:`find_axes`);
* :mod:`.roles` — the cases of the case pages (:data:`ROLES`, :func:`select_cases`);
* :mod:`.context` — :class:`ReportContext`, :func:`make_context`;
* :mod:`.layout` — the grid of the maps and the cell drawing;
* :mod:`.adequacy_map`, :mod:`.outcome_map`, :mod:`.cases`, :mod:`.statistics`,
  :mod:`.pages` — the figures;
* this package — the registry :data:`FIGURES` and :func:`build_report`.
"""
from __future__ import annotations

import logging
import os
import shutil
import tempfile
from functools import partial
from pathlib import Path
from typing import Callable, Sequence

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

# Besides the names the registry and the entry point use, every public name of the former
# single module ``clfstudy/report.py`` is re-exported here (``__all__`` is unchanged).
from .. import store
from ..version import __version__
from .adequacy_map import B1_FLOOR, fig_adequacy_map
from .axes import MAX_CATEGORIES, Axis, find_axes
from .cases import LOG_PANEL_DECADES, fig_case
from .context import ReportContext, make_context
from .layout import LONG_TICK, MAX_ANNOTATED_CELLS, MAX_FACETS
from .outcome_map import OUTCOME_COLORS, OUTCOME_LABELS, OUTCOMES, fig_outcome_map, run_outcomes
from .pages import SUMMARY_WORST, fig_provenance, fig_summary
from .roles import ROLES, nominal_case, select_cases
from .statistics import HIST_BINS, HIST_FLOOR, fig_distributions, fig_topology
from .style import (CASE_PAGE_SIZE, MISSING_COLOR, MODEL_COLORS, MODEL_STYLES, NEUTRAL_COLOR, PAGE_SIZE,
                    PNG_DPI, RC, REFERENCE_STYLE, TEXT_LINES, TEXT_SIZE, TEXT_WIDTH, _figure, _note)
from .values import LIMITS

__all__ = [
    "FIGURES", "FORMATS", "MODEL_COLORS", "ROLES", "Axis", "ReportContext", "build_report",
    "find_axes", "make_context", "select_cases",
]

log = logging.getLogger(__name__)

FORMATS = ("pdf", "png")
"""Output formats of :func:`build_report`."""


FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    "distributions": fig_distributions,
    "topology": fig_topology,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""

PDF_NAME = "report.pdf"


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    out = tuple(dict.fromkeys(formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ValueError(f"formats: {bad or 'nothing'} given; expected some of {list(FORMATS)}")
    return out


def _error_page(name: str, exc: Exception) -> Figure:
    fig = _figure(PAGE_SIZE)
    ax = fig.add_subplot()
    ax.set_axis_off()
    _note(ax, f"figure {name!r} could not be drawn:\n{type(exc).__name__}: {exc}", color="#b22222")
    return fig


def build_report(results_dir: str | os.PathLike, *, axes: Sequence[str] | None = None,
                 formats: Sequence[str] = FORMATS, strict: bool = False) -> list[Path]:
    """Draw the report of a results directory.

    Parameters
    ----------
    results_dir : path
        A results directory (:func:`clfstudy.store.load`).
    axes : sequence of str, optional
        The axes of the maps: x, then y and facets (one to three names of the study's
        axes, e.g. ``["aircraft.mass", "engine.thrust"]``); default the first two.
    formats : sequence of {"pdf", "png"}
        What to write.
    strict : bool
        Raise when a figure fails instead of drawing a page that says so.

    Returns
    -------
    list of Path
        ``report/report.pdf`` (one page per drawn figure, in :data:`FIGURES` order), then
        ``report/<name>.png`` per drawn figure.  Files are written into a temporary
        directory and moved into place one by one (each replace is atomic); PNGs of
        registry figures not drawn this time are removed.

    Raises
    ------
    ValueError
        Unknown ``axes`` or ``formats``.
    clfstudy.store.ResultsError
        ``results_dir`` is not a results directory or holds no runs.
    """
    formats = _check_formats(formats)
    results = store.load(results_dir)
    ctx = make_context(results, axes=axes)
    out_dir = Path(results.path) / store.REPORT_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    drawn: list[str] = []
    try:
        with matplotlib.rc_context(RC):
            pdf = (PdfPages(tmp / PDF_NAME, metadata={"Title": f"clfstudy report: {ctx.name}",
                                                      "Creator": f"clfstudy {__version__}"})
                   if "pdf" in formats else None)
            try:
                for name, draw in FIGURES.items():
                    try:
                        fig = draw(ctx)
                    except Exception as exc:  # noqa: BLE001 - one broken figure keeps the others
                        if strict:
                            raise
                        log.exception("figure %s failed", name)
                        fig = _error_page(name, exc)
                    if fig is None:
                        continue
                    if "png" in formats:
                        fig.savefig(tmp / f"{name}.png", dpi=PNG_DPI)
                        fig.set_layout_engine("none")  # laid out once: the PDF page is the same
                    if pdf is not None:
                        pdf.savefig(fig)
                    drawn.append(name)
            finally:
                if pdf is not None:
                    pdf.close()
        produced = ([PDF_NAME] if "pdf" in formats else []) + (
            [f"{n}.png" for n in drawn] if "png" in formats else [])
        for fname in produced:
            os.replace(tmp / fname, out_dir / fname)
        if "png" in formats:
            for name in FIGURES:
                if name not in drawn:
                    (out_dir / f"{name}.png").unlink(missing_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out_dir / f for f in produced]
