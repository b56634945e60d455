"""Where every case sits on the maps' axes, and the cells, ticks and margins the maps draw with.

:func:`layout` places each case on the x / y / facet axes of :attr:`ReportContext.plot_axes`
(categorical positions, or values for a continuous axis); the helpers size the figure,
set the categorical ticks, compute fixed margins from the labels' sizes, aggregate the
cases of a cell (:func:`cell_table`), draw coloured cells and frame the panels.  Shared by
the adequacy and outcome maps.
"""
from __future__ import annotations

from dataclasses import dataclass
import logging
import math
from typing import Callable, Mapping, Sequence

from matplotlib import colors as mcolors
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
import numpy as np
import pandas as pd

from .context import MAX_CATEGORIES, Axis, ReportContext
from .format import (PAGE_SIZE, text_color, input_label, RC, LABEL_LINE_IN, TICK_LINE_IN, TICK_PAD_IN,
                     TITLE_IN, grid_margins, text_width_in, TITLE_LINE_IN)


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
class MapLayout:
    """Positions of every case on the map axes (x, y, facet)."""

    x: Axis | None
    y: Axis | None
    facet: Axis | None
    others: tuple[str, ...]   # axes aggregated over
    positions: pd.DataFrame   # case_id, x, y, facet (ints; y / facet 0 when absent)


def layout(ctx: ReportContext) -> MapLayout | None:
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
    columns = ["case_id"] + [c for a in (x, y, facet) if a is not None for c in a.columns
                             if c in ctx.cases and c != "case_id"]
    rows = ctx.cases[list(dict.fromkeys(columns))].to_dict("records")
    pos = pd.DataFrame({
        "case_id": [r["case_id"] for r in rows],
        "x": [_position(x, r) for r in rows],
        "y": [_position(y, r) for r in rows],
        "facet": [_position(facet, r) for r in rows],
    })
    return MapLayout(x=x, y=y, facet=facet, others=tuple(n for n in ctx.axes if n not in used),
                      positions=pos)


def _position(axis: Axis | None, row: Mapping) -> float:
    """Index of the case's key (a categorical axis), or its value (a continuous one)."""
    if axis is None:
        return 0
    key = axis.key_of(row)
    if axis.continuous:
        return float(key) if key is not None else np.nan
    return axis.keys.index(key) if key in axis.keys else np.nan


def aggregation_note(lay: MapLayout, what: str) -> str:
    if not lay.others:
        return "one case per cell"
    return f"{what} over the other axes ({', '.join(input_label(o) for o in lay.others)})"


def cell_size(lay: MapLayout) -> tuple[int, int]:
    nx = len(lay.x.keys) if lay.x is not None and not lay.x.continuous else 0
    ny = len(lay.y.keys) if lay.y is not None and not lay.y.continuous else (1 if lay.y is None else 0)
    return nx, ny


MAX_MAP_SIZE = (16.0, 12.0)
"""Largest map figure [in] (many small multiples); smaller maps are drawn on a page."""


def map_figure_size(n_panels_x: int, n_panels_y: int, *, flat: bool = False) -> tuple[float, float]:
    """Figure size [in] for a grid of map panels (``flat``: one row of cells per panel).

    :data:`.format.PAGE_SIZE` when the panels fit it (about 3.6 in by 3.4 in each, or 1.9 in
    tall when flat), else larger, up to :data:`MAX_MAP_SIZE`.
    """
    need = (4.5 + 3.6 * n_panels_x, 2.6 + (1.9 if flat else 3.4) * n_panels_y)
    return tuple(page if want <= 1.05 * page else min(top, want)
                 for want, page, top in zip(need, PAGE_SIZE, MAX_MAP_SIZE))


CONTINUOUS_TICK = "\N{MINUS SIGN}0.0000"
"""A stand-in for the widest tick label of a continuous map axis (the locator's numbers)."""
LEGEND_ROW_IN = 0.4
"""Room of the legend row at the bottom of a map [in]."""


def _tick_texts(axis: Axis | None) -> list[str]:
    if axis is None:
        return ["all cases"]
    if axis.continuous:
        return [CONTINUOUS_TICK]
    step = max(1, math.ceil(len(axis.keys) / MAX_CATEGORIES))
    return list(axis.labels[::step])


def map_margins(fig: Figure, lay: MapLayout, nrows: int, ncols: int, *, title: str,
                titles: Sequence[str] = (), bold_titles: bool = False, ylabel_every: bool,
                xlabels_every: bool, right_in: float = 0.3, log_y: bool = False) -> dict[str, float]:
    """Fixed margins of a grid of map panels, from the sizes of the map's own labels.

    The y tick labels (and the y label) fit left of every panel that shows them, the
    x tick labels (rotated when long, as :func:`set_map_ticks` draws them) below, the
    ``title`` (its lines) and the panel ``titles`` above (a title wider than its panel
    widens the gaps and the right margin), the legend row at the bottom.
    """
    size = RC["ytick.labelsize"]
    ywide = text_width_in(_tick_texts(lay.y) if not log_y else ["1e-05"], size)
    ylab = LABEL_LINE_IN if (lay.y is not None or log_y) else 0.0
    xticks = _tick_texts(lay.x)
    xwide = text_width_in(xticks, size)
    rotated = lay.x is not None and not lay.x.continuous and max(map(len, xticks)) > LONG_TICK
    xtall = (xwide * math.sin(math.radians(25)) + TICK_LINE_IN) if rotated else TICK_LINE_IN
    below = xtall + TICK_PAD_IN + LABEL_LINE_IN
    above = TITLE_IN if titles else 0.1
    left = 0.12 + ylab + ywide + TICK_PAD_IN
    wgap = left + (0.0 if ylabel_every else -ylab) + 0.15
    # A panel title wider than its panel needs the gap to its neighbour's and the right margin:
    # the widest panel p whose row of panels, gaps and margins fits the page (each term grows
    # with p, so bisection finds it).
    title_w = text_width_in(titles, RC["axes.titlesize"], bold=bold_titles) + 0.1
    room = fig.get_figwidth() - left

    def gap_of(p: float) -> float:
        return max(wgap, title_w - p)

    def right_of(p: float) -> float:
        return max(right_in, (title_w - p) / 2)

    lo, hi = 0.0, room
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if ncols * mid + (ncols - 1) * gap_of(mid) + right_of(mid) > room:
            hi = mid
        else:
            lo = mid
    wgap, right_in = gap_of(lo), right_of(lo)
    return grid_margins(
        fig, nrows, ncols, left_in=left, right_in=right_in,
        top_in=0.2 + TITLE_LINE_IN * (title.count("\n") + 1) + above,
        bottom_in=below + LEGEND_ROW_IN, wgap_in=wgap,
        hgap_in=(below if xlabels_every else 0.15) + above + 0.1)


def cell_table(frame: pd.DataFrame, **aggregates: tuple[str, str]) -> pd.DataFrame:
    """The rows of ``frame`` grouped by their cell (``x``, ``y``), in (x, y) order.

    ``aggregates`` are ``name=(column, how)`` with ``how`` one of ``"max"`` (ignoring NaN;
    NaN when all are), ``"sum"``, ``"mean"``, ``"size"``: ``DataFrame.groupby(...).agg`` on a
    few hundred rows, without its fixed cost (most of a map's building time).  Rows whose
    cell is not known (NaN position) are left out, as ``groupby`` does.
    """
    keys = frame[["x", "y"]].to_numpy(dtype=float)
    known = np.isfinite(keys).all(axis=1)
    keys = keys[known]
    cells, index = np.unique(keys, axis=0, return_inverse=True)
    index = index.ravel()
    counts = np.bincount(index, minlength=len(cells))
    out = {"x": cells[:, 0], "y": cells[:, 1]}
    for name, (column, how) in aggregates.items():
        values = frame[column].to_numpy(dtype=float)[known]
        if how == "size":
            out[name] = counts
        elif how == "sum":
            out[name] = np.bincount(index, weights=values, minlength=len(cells))
        elif how == "mean":
            out[name] = np.bincount(index, weights=values, minlength=len(cells)) / counts
        elif how == "max":
            top = np.full(len(cells), np.nan)
            np.fmax.at(top, index, values)
            out[name] = top
        else:
            raise ValueError(f"cell_table: unknown aggregate {how!r} for {name!r}")
    return pd.DataFrame(out)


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


def frame_map_axes(ax, lay: MapLayout) -> None:
    nx, ny = cell_size(lay)
    if nx:
        ax.set_xlim(-0.5, nx - 0.5)
    if ny:
        ax.set_ylim(-0.5, ny - 0.5)
    ax.grid(False)


def map_facets(lay: MapLayout) -> list[int]:
    """Positions of the small multiples (one panel without a facet axis)."""
    return list(range(len(lay.facet.keys))) if lay.facet is not None else [0]
