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
* ``boundary_map``, ``boundary_axes``, ``sensitivity`` — a study with ``refine`` or
  ``sensitivity`` (:mod:`.refinement`): the cases and the located crossings over the refine
  plane, the boundary along each refine axis, the inputs ranked per output;
* ``case_<role>`` — S against F over time for the nominal, worst adequate, worst
  inadequate and first failed cases (:data:`ROLES`, :func:`select_cases`);
* ``distributions`` — histograms of B1..B4 with their pass limits;
* ``topology`` — T4 (largest Re of the canonical spectrum) of S against F, T3 margins and
  spectral shift, the internal (v, h) dynamics;
* ``along_axis_<k>`` — for each numeric axis (at most four): each check's pass fraction
  along it, and the canonical eigenvalues of S and F against it;
* ``seed_envelopes``, ``seed_pass`` — Monte Carlo over turbulence seeds: per model the
  5/50/95 % envelopes over time, and tracking / adequacy fractions with Wilson intervals;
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
  :mod:`.along_axis`, :mod:`.pages` — the figures;
* :mod:`.render` — drawing the figures to PNG in parallel, the PDF of the same pages;
* :mod:`.html` — ``report/index.html``, a static page of the tables and figures;
* this package — the registry :data:`FIGURES` and :func:`build_report`.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from functools import partial
from pathlib import Path
from typing import Any, Callable, Sequence

from matplotlib.figure import Figure

# The names the registry and the entry point use, and the package's API (``__all__``); the
# other names live in their modules (no re-exports of the former single module).
from .. import store
from ..version import __version__
from .adequacy_map import fig_adequacy_map
from .along_axis import MAX_AXIS_PAGES, fig_along_axis
from .axes import Axis, find_axes
from .cases import fig_case
from .context import ReportContext, make_context
from .outcome_map import fig_outcome_map
from .pages import fig_provenance, fig_summary
from .refinement import fig_boundary_axes, fig_boundary_map, fig_sensitivity
from .roles import ROLES, select_cases
from .seeds import fig_seed_envelopes, fig_seed_pass
from .statistics import fig_distributions, fig_topology
from .style import MODEL_COLORS

__all__ = [
    "FIGURES", "FORMATS", "MODEL_COLORS", "ROLES", "Axis", "ReportContext", "build_report",
    "find_axes", "make_context", "select_cases",
]

log = logging.getLogger(__name__)

FORMATS = ("pdf", "png", "html")
"""Output formats of :func:`build_report` (``html``: ``report/index.html``)."""


FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    "boundary_map": fig_boundary_map,
    "boundary_axes": fig_boundary_axes,
    "sensitivity": fig_sensitivity,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    "distributions": fig_distributions,
    "topology": fig_topology,
    **{f"along_axis_{k + 1}": partial(fig_along_axis, index=k) for k in range(MAX_AXIS_PAGES)},
    "seed_envelopes": fig_seed_envelopes,
    "seed_pass": fig_seed_pass,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""

PDF_NAME = "report.pdf"
HTML_NAME = "index.html"
KEY_FILE = ".report-key"
"""Hidden file of the report directory: what the report was drawn from.  A report whose key
matches (same results, axes, formats and report code) is not drawn again."""


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    out = tuple(dict.fromkeys(formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ValueError(f"formats: {bad or 'nothing'} given; expected some of {list(FORMATS)}")
    return out


def _report_key(results_dir: Path, axes: Sequence[str] | None, formats: Sequence[str]) -> str:
    from .render import source_hash

    parts: dict = {"version": __version__, "code": source_hash(), "axes": list(axes or []),
                   "formats": list(formats)}
    try:  # what the results are; not the manifest's other entries (e.g. the report's files)
        manifest = json.loads((results_dir / store.MANIFEST_FILE).read_text(encoding="utf-8"))
        parts["results"] = {k: manifest.get(k) for k in
                            ("study_hash", "code", "status", "finished", "counts", "sessions")}
    except (OSError, ValueError):
        parts["results"] = None
    for name in (store.RUNS_FILE, store.PAIRS_FILE, store.STUDY_FILE, store.BOUNDARY_FILE,
                 store.SENSITIVITY_FILE):
        path = results_dir / name
        if path.exists():
            st = path.stat()
            parts[name] = [st.st_size, st.st_mtime_ns]
    return json.dumps(parts, sort_keys=True, default=str)


def _unchanged(out_dir: Path, key: str) -> list[Path] | None:
    """The files of a report drawn from the same key, if they are all there."""
    try:
        stored = json.loads((out_dir / KEY_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if stored.get("key") != key:
        return None
    paths = [out_dir / f for f in stored.get("files", [])]
    return paths if paths and all(p.exists() for p in paths) else None


def build_report(results_dir: str | os.PathLike, *, axes: Sequence[str] | None = None,
                 formats: Sequence[str] = FORMATS, strict: bool = False,
                 jobs: int | None = None, force: bool = False, study: Any = None) -> list[Path]:
    """Draw the report of a results directory.

    Parameters
    ----------
    results_dir : path
        A results directory (:func:`clfstudy.store.load`).
    axes : sequence of str, optional
        The axes of the maps: x, then y and facets (one to three names of the study's
        axes, e.g. ``["aircraft.mass", "engine.thrust"]``); default the first two.
    formats : sequence of {"pdf", "png", "html"}
        What to write (the PDF's pages and the HTML page's images are the PNG drawings).
    strict : bool
        Raise when a figure fails instead of drawing a page that says so.
    jobs : int, optional
        Processes that draw (this one and forked children); default
        :data:`.render.MAX_JOBS`.
    force : bool
        Draw even when the report was drawn from the same results, axes and formats
        already (otherwise those files are returned as they are).
    study : clfstudy.study.Study, optional
        The study of the results, when the caller has it (spares parsing ``study.yaml``
        again); ignored unless its hash is the one of the results.

    Returns
    -------
    list of Path
        ``report/report.pdf`` (one page per drawn figure, in :data:`FIGURES` order),
        ``report/<name>.png`` per drawn figure, then ``report/index.html``.  Files are
        written into a temporary directory and moved into place one by one (each
        replace is atomic); PNGs of registry figures not drawn this time are removed.

    Raises
    ------
    ValueError
        Unknown ``axes`` or ``formats``.
    clfstudy.store.ResultsError
        ``results_dir`` is not a results directory or holds no runs.
    """
    from .html import write_index
    from .render import draw_pngs, pdf_from_pngs

    formats = _check_formats(formats)
    results = store.load(results_dir)
    out_dir = Path(results.path) / store.REPORT_DIR
    key = _report_key(Path(results.path), axes, formats)
    if not force and (same := _unchanged(out_dir, key)) is not None:
        # the same results, axes and formats were drawn (and the axes validated) already
        log.info("report of %s unchanged: not redrawn", results.path)
        return same
    ctx = make_context(results, axes=axes, study=study)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / KEY_FILE).unlink(missing_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    try:
        drawn = draw_pngs(ctx, FIGURES, tmp, strict=strict, jobs=jobs)
        pngs = [tmp / f"{n}.png" for n in drawn]
        produced: list[str] = []
        if "pdf" in formats:
            pdf_from_pngs(pngs, tmp / PDF_NAME, metadata={
                "Title": f"clfstudy report: {ctx.name}", "Creator": f"clfstudy {__version__}"})
            produced.append(PDF_NAME)
        if "png" in formats:
            produced += [p.name for p in pngs]
        if "html" in formats:
            write_index(ctx, pngs, tmp / HTML_NAME)
            produced.append(HTML_NAME)
        for fname in produced:
            os.replace(tmp / fname, out_dir / fname)
        if "png" in formats:
            for name in FIGURES:
                if name not in drawn:
                    (out_dir / f"{name}.png").unlink(missing_ok=True)
        (out_dir / KEY_FILE).write_text(json.dumps({"key": key, "files": produced}),
                                        encoding="utf-8")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out_dir / f for f in produced]
