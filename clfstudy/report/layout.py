"""The grid of the maps: where every case sits on the map axes, and the cell drawing.

:func:`layout` places each case on the x / y / facet axes of :attr:`ReportContext.plot_axes`
(categorical positions, or values for a continuous axis); the helpers size the figure,
set the categorical ticks, draw coloured cells and frame the panels.  Shared by the
adequacy and outcome maps.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
import pandas as pd
from matplotlib import colors as mcolors
from matplotlib.patches import Rectangle

from .axes import MAX_CATEGORIES, Axis
from .context import ReportContext
from .style import text_color
from .values import input_label

log = logging.getLogger(__name__)


MAX_FACETS = 6
"""Most small multiples per map; a third axis with more values is aggregated instead."""
MAX_ANNOTATED_CELLS = 48
"""Cells of one map panel up to which the values are written into the cells."""
LONG_TICK = 9
"""Tick labels longer than this [characters] on an x axis are rotated."""


def set_map_ticks(ax, axis: Axis | None, which: str) -> None:
    """Categorical ticks of a map axis."""
    setter = ax.set_xticks if which == "x" else ax.set_yticks
    if axis is None:
        setter([0])
        (ax.set_xticklabels if which == "x" else ax.set_yticklabels)(["all cases"])
        (ax.set_xlabel if which == "x" else ax.set_ylabel)("")
        return
    step = max(1, math.ceil(len(axis.keys) / MAX_CATEGORIES))
    positions = list(range(0, len(axis.keys), step))
    labels = [axis.labels[i] for i in positions]
    setter(positions)
    if which == "x":
        long = max((len(s) for s in labels), default=0) > LONG_TICK
        ax.set_xticklabels(labels, rotation=25 if long else 0, ha="right" if long else "center")
        ax.set_xlabel(axis.title)
    else:
        ax.set_yticklabels(labels)
        ax.set_ylabel(axis.title)


@dataclass(frozen=True)
class _MapLayout:
    """Positions of every case on the map axes (x, y, facet)."""

    x: Axis | None
    y: Axis | None
    facet: Axis | None
    others: tuple[str, ...]   # axes aggregated over
    positions: pd.DataFrame   # case_id, x, y, facet (ints; y / facet 0 when absent)


def layout(ctx: ReportContext) -> _MapLayout | None:
    if not ctx.axes or not ctx.plot_axes:
        return None
    chosen = [ctx.axes[n] for n in ctx.plot_axes]
    x = chosen[0]
    y = chosen[1] if len(chosen) > 1 else None
    facet = chosen[2] if len(chosen) > 2 else None
    if facet is not None and (facet.continuous or len(facet.keys) > MAX_FACETS):
        log.info("facet axis %s has %d values (> %d): aggregated instead", facet.name,
                 len(facet.keys), MAX_FACETS)
        facet = None
    used = {a.name for a in (x, y, facet) if a is not None}
    rows = ctx.cases.to_dict("records")
    pos = pd.DataFrame({
        "case_id": [r["case_id"] for r in rows],
        "x": [_position(x, r) for r in rows],
        "y": [_position(y, r) for r in rows],
        "facet": [_position(facet, r) for r in rows],
    })
    return _MapLayout(x=x, y=y, facet=facet, others=tuple(n for n in ctx.axes if n not in used),
                      positions=pos)


def _position(axis: Axis | None, row: Mapping) -> float:
    """Index of the case's key (a categorical axis), or its value (a continuous one)."""
    if axis is None:
        return 0
    key = axis.key_of(row)
    if axis.continuous:
        return float(key) if key is not None else np.nan
    return axis.keys.index(key) if key in axis.keys else np.nan


def aggregation_note(lay: _MapLayout, what: str) -> str:
    if not lay.others:
        return "one case per cell"
    return f"{what} over the other axes ({', '.join(input_label(o) for o in lay.others)})"


def cell_size(lay: _MapLayout) -> tuple[int, int]:
    nx = len(lay.x.keys) if lay.x is not None and not lay.x.continuous else 0
    ny = len(lay.y.keys) if lay.y is not None and not lay.y.continuous else (1 if lay.y is None else 0)
    return nx, ny


def map_figure_size(n_panels_x: int, n_panels_y: int, *, flat: bool = False) -> tuple[float, float]:
    """Figure size [in] for a grid of map panels (``flat``: one row of cells per panel)."""
    w = min(16.0, 4.5 + 3.6 * n_panels_x)
    h = min(12.0, 2.6 + (1.9 if flat else 3.4) * n_panels_y)
    return (max(w, 9.0), max(h, 4.0 if flat else 6.0))


def draw_cells(ax, cells: pd.DataFrame, color_of: Callable, text_of: Callable | None,
                hatch_of: Callable | None = None) -> None:
    """Rectangles at integer (x, y) with a colour, optional hatching and text."""
    for rec in cells.to_dict("records"):
        face = color_of(rec)
        hatch = hatch_of(rec) if hatch_of else None
        ax.add_patch(Rectangle((rec["x"] - 0.5, rec["y"] - 0.5), 1, 1, facecolor=face,
                               edgecolor="0.25", linewidth=0.6, hatch=hatch))
        if text_of is not None:
            txt = text_of(rec)
            if txt:
                ax.text(rec["x"], rec["y"], txt, ha="center", va="center", fontsize=9,
                        color=text_color(mcolors.to_rgba(face)),
                        bbox=dict(boxstyle="round,pad=0.15", fc=face, ec="none", alpha=0.85)
                        if hatch else None)


def frame_map_axes(ax, lay: _MapLayout) -> None:
    nx, ny = cell_size(lay)
    if nx:
        ax.set_xlim(-0.5, nx - 0.5)
    if ny:
        ax.set_ylim(-0.5, ny - 0.5)
    ax.grid(False)


def map_facets(lay: _MapLayout) -> list[int]:
    """Positions of the small multiples (one panel without a facet axis)."""
    return list(range(len(lay.facet.keys))) if lay.facet is not None else [0]
