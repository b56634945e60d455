"""The registry of the report's figures: name -> function(ctx) -> Figure or None, in page order."""
from __future__ import annotations

from functools import partial
from typing import Callable

from matplotlib.figure import Figure

from .along import MAX_AXIS_PAGES, fig_along_axis
from .cases import fig_case, fig_seed_envelopes, fig_seed_pass
from .context import ROLES, ReportContext
from .answer_along import fig_answer_along
from .maps import fig_adequacy_map, fig_outcome_map
from .pages import fig_provenance, fig_summary, fig_distributions, fig_topology
from .refinement import fig_boundary_axes, fig_boundary_map, fig_sensitivity
from .verdictmap import fig_verdict_map

__all__ = ["FIGURES"]


FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "verdict_map": fig_verdict_map,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    "boundary_map": fig_boundary_map,
    "boundary_axes": fig_boundary_axes,
    "sensitivity": fig_sensitivity,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    "distributions": fig_distributions,
    "topology": fig_topology,
    **{f"answer_along_{k + 1}": partial(fig_answer_along, index=k) for k in range(MAX_AXIS_PAGES)},
    **{f"along_axis_{k + 1}": partial(fig_along_axis, index=k) for k in range(MAX_AXIS_PAGES)},
    "seed_envelopes": fig_seed_envelopes,
    "seed_pass": fig_seed_pass,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""
