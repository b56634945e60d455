"""Figures of a study's stored results, and the report's files (PDF, PNG, SVG, HTML).

:func:`build_report` opens a results directory (:func:`clfstudy.store.load`), builds one
:class:`ReportContext` (the tables, the study's axes, the cases of the case pages) and
draws the figures of the registry :data:`FIGURES` in order: one page of
``report/report.pdf``, one ``report/<name>.png`` (and ``.svg`` when asked) per figure, and
``report/index.html`` (or the same files in another directory, ``out=``).  A figure function takes the context and returns a
:class:`matplotlib.figure.Figure`, or None when it does not apply (no pairs in a
single-model study, no axes in a one-case study, a case role no case fills); it never
writes anything.

The figures, in page order:

* ``summary`` — counts by status and verdict, each check's passes, the worst pairs, the axes;
* ``adequacy_map`` — B1 (colour, diverging at the limit 1) and the verdict (hatching) over
  two axes, small multiples over a third, aggregated over the others;
* ``outcome_map`` — per model: tracking / lost / departed / failed over the same axes;
* ``boundary_map``, ``boundary_axes``, ``sensitivity`` — a study with ``refine`` or
  ``sensitivity`` (:mod:`.refinement`): the cases and the located crossings over the refine
  plane, the boundary along each refine axis, the inputs ranked per output;
* ``search``, ``case_search_best`` — a study with ``search`` (:mod:`.searchpage`): the
  convergence, the evaluated cases over the box (infeasible ones marked), the best case's page;
* ``case_<role>`` — S against F over time for the nominal, worst unconservative, worst
  conservative, first departed and first failed cases (:data:`ROLES`, :func:`select_cases`),
  opening with the verdict in words, with a thrust P(t) panel for a scheduled thrust, wind
  panels for a gust or turbulence, and markers of the thrust steps, the gust window, the first
  limit onset, the loss of tracking and the departure;
* ``overlay_<k>`` — for each numeric axis (at most four): theta, pitch, dP and dm of S and F
  over time, one line per value of the axis, the other axes at their nominal or first value;
* ``distributions`` — histograms of B1..B4 with their pass limits;
* ``topology`` — T4 (largest Re of the canonical spectrum) of S against F, T3 margins and
  spectral shift, the internal (v, h) dynamics;
* ``along_axis_<k>`` — for each numeric axis (at most four): each check's pass fraction
  along it, and the canonical eigenvalues of S and F against it;
* ``seed_envelopes``, ``seed_pass`` — Monte Carlo over turbulence seeds: per model the
  5/50/95 % envelopes over time, and tracking / adequacy fractions with Clopper-Pearson intervals;
* ``provenance`` — the study file, versions, hashes, times.

Figures are plain ``Figure`` objects saved by :meth:`~matplotlib.figure.Figure.savefig`: no
pyplot, no global backend; the fonts are set by a :func:`matplotlib.rc_context` around the
drawing only.  The stored tables are SI with angles in radians; every figure shows angles in
degrees and names the unit on every axis.  The two models have the same colour everywhere
(:data:`MODEL_COLORS`).

The modules, each importing only those above it:

* :mod:`.format` — page sizes, fonts (:data:`~.format.RC`), colours, figure and text-page
  helpers; values of the tables as text and numbers, metric columns, verdict text;
* :mod:`.context` — the study's axes (:class:`Axis`, :func:`find_axes`), the cases of the case
  pages (:data:`ROLES`, :func:`select_cases`), :class:`ReportContext`, :func:`make_context`;
* :mod:`.mapgrid` — where every case sits on the maps' axes, the cells, ticks and margins;
* :mod:`.refinement` — the boundary and sensitivity pages;
* :mod:`.maps` — the adequacy and outcome maps;
* :mod:`.along` — the checks and spectra along a numeric axis;
* :mod:`.casemarks` — the events of a case (thrust steps, gust window, first limit onset) as
  markers, and the thrust and wind panels;
* :mod:`.cases` — the case pages and the seed Monte Carlo pages;
* :mod:`.searchpage` — the search's convergence and evaluated cases, and its best case's page;
* :mod:`.overlay` — the trajectories of one case per value of a numeric axis;
* :mod:`.pages` — the text and statistics pages (summary, provenance, distributions, topology);
* :mod:`.registry` — the registry :data:`FIGURES` and each figure's caption in words;
* :mod:`.output` — each figure saved as a PDF page, PNG and SVG by matplotlib, serially;
* :mod:`.html` — ``report/index.html``;
* :mod:`.build` — :func:`build_report`: the unchanged-report short cut (the store only), then
  the drawing (importing the modules above);
* this package — the names of ``__all__``, each imported from its module when first used, so
  that ``from clfstudy.report import build_report`` costs no plotting library until a
  report is drawn.
"""
from __future__ import annotations

import importlib
from typing import Any

# The package's API (``__all__``) and the module of each name; the other names live in their
# modules (no re-exports of the former single module).
_HOMES = {
    "FIGURES": "registry", "FORMATS": "build", "MODEL_COLORS": "format", "ROLES": "context",
    "Axis": "context", "ReportContext": "context", "build_report": "build",
    "find_axes": "context", "make_context": "context", "select_cases": "context",
}

__all__ = [
    "FIGURES", "FORMATS", "MODEL_COLORS", "ROLES", "Axis", "ReportContext", "build_report",
    "find_axes", "make_context", "select_cases",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{home}", __name__), name)
    globals()[name] = value  # once: later uses are plain lookups
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
