"""The registry of the report's figures: name -> function(ctx) -> Figure or None, in page order, and
each figure's caption in words (:func:`caption`)."""
from __future__ import annotations

from functools import partial
from typing import Callable

from matplotlib.figure import Figure

from .along import MAX_AXIS_PAGES, fig_along_axis, numeric_axes
from .cases import fig_case, fig_seed_envelopes, fig_seed_pass
from .context import ROLES, ReportContext
from .answer_along import fig_answer_along
from .linear import fig_linear_analysis
from .maps import fig_adequacy_map, fig_outcome_map
from .overlay import fig_overlay
from .pages import fig_provenance, fig_summary, fig_distributions, fig_topology
from .refinement import fig_boundary_axes, fig_boundary_map, fig_sensitivity
from .searchpage import fig_search, fig_search_case
from .verdictmap import fig_verdict_map

__all__ = ["FIGURES", "CAPTIONS", "caption"]


FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "verdict_map": fig_verdict_map,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    "boundary_map": fig_boundary_map,
    "boundary_axes": fig_boundary_axes,
    "sensitivity": fig_sensitivity,
    "search": fig_search,
    "case_search_best": fig_search_case,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    **{f"overlay_{k + 1}": partial(fig_overlay, index=k) for k in range(MAX_AXIS_PAGES)},
    "distributions": fig_distributions,
    "topology": fig_topology,
    "linear_analysis": fig_linear_analysis,
    **{f"answer_along_{k + 1}": partial(fig_answer_along, index=k) for k in range(MAX_AXIS_PAGES)},
    **{f"along_axis_{k + 1}": partial(fig_along_axis, index=k) for k in range(MAX_AXIS_PAGES)},
    "seed_envelopes": fig_seed_envelopes,
    "seed_pass": fig_seed_pass,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""

CAPTIONS: dict[str, str] = {
    "summary": "Summary: runs by status, the verdicts, each check's passes, the worst pairs and the axes",
    "verdict_map": "Verdict classes of the pairs over the study's axes",
    "adequacy_map": "Adequacy map: the tolerance-box figure B1 (colour) and the verdict (hatching) over the axes",
    "outcome_map": "Outcome map: tracking, lost, departed or failed runs of each model over the axes",
    "boundary_map": "Boundary map: where the refine targets change, with the located crossings",
    "boundary_axes": "The located boundary along each refine axis",
    "sensitivity": "Sensitivity: the inputs ranked per output",
    "search": "Search for the worst case: convergence, and the evaluated cases over the box",
    "case_search_best": "Case page: the best case of the search (the worst case found in the box)",
    "distributions": "Distributions of the bounded-difference figures B1 to B4 over the pairs, with their pass limits",
    "topology": "Topological equivalence: the closed-loop spectra A_cl of S and F (T3 shift, T4 growth), "
                "the canonical J_e as a diagnostic, and the internal dynamics",
    "linear_analysis": "Linear analysis along the manoeuvre: closed-loop eigenvalues of S and F with the "
                       "Level 3 line, the fastest mode's time to double and both loops' margins",
    "seed_envelopes": "Percentile envelopes over the turbulence seeds, per group and model",
    "seed_pass": "Tracking and adequacy fractions over the turbulence seeds, with 95 % Clopper-Pearson intervals",
    "provenance": "Provenance: the study file, versions, hashes and times",
}
"""The caption of each figure of fixed name; the case and per-axis pages are named by
:func:`caption` with their case or axis."""

_AXIS_CAPTIONS = {
    "overlay_": "Trajectories along {axis}: θ, pitch, δP and δm of S and F over time, one line per value",
    "answer_along_": "Does the design hold along {axis}? Tracking of S and F, the verdicts and the zero dynamics",
    "along_axis_": "Adequacy checks and closed-loop eigenvalues (A_cl) along {axis}",
}


def caption(ctx: ReportContext, name: str) -> str:
    """The caption in words of figure ``name`` (a key of :data:`FIGURES`) of this report.

    Case pages name their role and case id, per-axis pages their axis (the
    ``index``-th of :func:`~.along.numeric_axes`, as the figure draws it).
    """
    if name in CAPTIONS:
        return CAPTIONS[name]
    if name.startswith("case_") and name[len("case_"):] in ROLES:
        role = name[len("case_"):]
        words = ROLES[role]
        case_id = ctx.roles.get(role)
        return f"Case page: {words}" + (f" (case {case_id})" if case_id else "")
    for prefix, text in _AXIS_CAPTIONS.items():
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            index = int(name[len(prefix):]) - 1
            axes = numeric_axes(ctx)[:MAX_AXIS_PAGES]
            axis = axes[index].label if 0 <= index < len(axes) else "a numeric axis"
            return text.format(axis=axis)
    return name.replace("_", " ")
