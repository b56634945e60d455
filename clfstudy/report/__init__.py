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
  ``sensitivity`` (:mod:`.maps`): the cases and the located crossings over the refine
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

* :mod:`.format` — page sizes, fonts (:data:`~.format.RC`), colours, figure and text-page
  helpers; values of the tables as text and numbers, metric columns, verdict text;
* :mod:`.context` — the study's axes (:class:`Axis`, :func:`find_axes`), the cases of the case
  pages (:data:`ROLES`, :func:`select_cases`), :class:`ReportContext`, :func:`make_context`;
* :mod:`.maps` — the grid of the maps and the cell drawing, the adequacy and outcome maps, the
  checks along an axis, the boundary and sensitivity pages;
* :mod:`.cases` — the case pages and the seed Monte Carlo pages;
* :mod:`.pages` — the text and statistics pages (summary, provenance, distributions, topology);
* :mod:`.render` — a figure drawn once by Agg (a leaner text loop, same pixels) to PNG bytes;
* :mod:`.registry` — the registry :data:`FIGURES` and :func:`build_report`, drawing the figures
  to PNG in parallel, the PDF of the same pages, ``report/index.html``;
* this package — the names of ``__all__``, imported from those modules.
"""
from __future__ import annotations

# The package's API (``__all__``); the other names live in their modules (no re-exports of
# the former single module).
from .context import ROLES, Axis, ReportContext, find_axes, make_context, select_cases
from .format import MODEL_COLORS
from .registry import FIGURES, FORMATS, build_report

__all__ = [
    "FIGURES", "FORMATS", "MODEL_COLORS", "ROLES", "Axis", "ReportContext", "build_report",
    "find_axes", "make_context", "select_cases",
]
