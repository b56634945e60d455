"""The ``adequacy_map`` figure: B1 (colour, diverging at the limit 1) and the verdict over two axes.

Cells (or points, for a continuous axis) over the map layout (:mod:`.layout`), small
multiples over a third axis, aggregated over the others: the colour is the largest B1 of
the cell on a logarithmic scale centred on the pass limit, the hatching says how many of
its pairs are adequate.
"""
from __future__ import annotations

import math
from typing import Any

import matplotlib
import numpy as np
from matplotlib import colors as mcolors
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .context import ReportContext
from .layout import (MAX_ANNOTATED_CELLS, aggregation_note, cell_size, draw_cells, map_facets,
                     frame_map_axes, layout, map_figure_size, set_map_ticks)
from .style import MISSING_COLOR, figure, fit_title
from .values import LIMITS, numeric_column, flag_value, fmt_num


B1_FLOOR = 1e-3
"""B1 below this is drawn with the colour of this value (the scale is logarithmic) [-]."""


def _b1_scale(values: np.ndarray) -> tuple[mcolors.Normalize, Any]:
    """A diverging norm on log10(B1), centred on the pass limit 1."""
    finite = values[np.isfinite(values)]
    logs = np.log10(np.clip(finite, B1_FLOOR, None)) if finite.size else np.array([0.0])
    vmin = max(math.log10(B1_FLOOR), min(-1.0, math.floor(logs.min())))
    vmax = max(1.0, float(logs.max()) + 0.05)
    return mcolors.TwoSlopeNorm(vmin=vmin, vcenter=0.0, vmax=vmax), matplotlib.colormaps["RdBu_r"]


def _b1_log(b1: Any) -> float:
    b1 = float(b1)
    return math.log10(max(b1, B1_FLOOR)) if math.isfinite(b1) else math.nan


def _b1_colorbar(fig: Figure, axs, norm, cmap) -> None:
    sm = ScalarMappable(norm=norm, cmap=cmap)
    cbar = fig.colorbar(sm, ax=axs, shrink=0.85, pad=0.02, aspect=30)
    ticks = list(range(math.ceil(norm.vmin), math.floor(norm.vmax) + 1))
    cbar.set_ticks(ticks)
    cbar.set_ticklabels([("≤" if t == math.log10(B1_FLOOR) else "") + fmt_num(10.0 ** t)
                         + (" = limit" if t == 0 else "") for t in ticks])
    cbar.ax.axhline(0.0, color="k", lw=2)
    cbar.set_label("max B1 [tolerance units], log scale; > 1 fails B1")


def _hatch(frac: float) -> str | None:
    if not math.isfinite(frac) or frac >= 1.0:
        return None
    return "xx" if frac <= 0.0 else "//"


def fig_adequacy_map(ctx: ReportContext) -> Figure | None:
    """B1 (colour, diverging at 1) and the verdict (hatching / marker) over two axes."""
    if not ctx.has_pairs:
        return None
    lay = layout(ctx)
    if lay is None:
        return None
    p = ctx.pairs[["case_id"]].copy()
    p["b1"] = numeric_column(ctx.pairs, "B1")
    p["ok"] = flag_value(ctx.pairs, "adequate").to_numpy()
    df = lay.positions.merge(p, on="case_id", how="inner")
    norm, cmap = _b1_scale(df["b1"].to_numpy())
    facets = map_facets(lay)
    ncols = min(len(facets), 3)
    nrows = math.ceil(len(facets) / ncols)
    flat = lay.y is None and not lay.x.continuous
    fig = figure(map_figure_size(ncols, nrows, flat=flat))
    axs = fig.subplots(nrows, ncols, squeeze=False)
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    nx, ny = cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 6
    for i, f in enumerate(facets):
        ax = axs.flat[i]
        sub = df[df["facet"] == f]
        if continuous:
            yv = sub["y"] if lay.y is not None else sub["b1"].clip(lower=B1_FLOOR)
            for ok, marker, label in ((True, "o", "adequate"), (False, "X", "not adequate")):
                s = sub[sub["ok"] == ok]
                ys = yv[sub["ok"] == ok]
                col = [cmap(norm(_b1_log(b))) if math.isfinite(b) else MISSING_COLOR for b in s["b1"]]
                ax.scatter(s["x"], ys, c=col, marker=marker, s=46, edgecolors="k", linewidths=0.5,
                           label=label)
            if lay.y is None:
                ax.set_yscale("log")
                ax.axhline(LIMITS["B1"], color="k", lw=1, ls="--")
                ax.set_ylabel("B1 [tolerance units]")
        else:
            cells = sub.groupby(["x", "y"], as_index=False).agg(
                b1=("b1", "max"), frac=("ok", "mean"), n=("ok", "size"), n_ok=("ok", "sum"))

            def color(rec):
                return cmap(norm(_b1_log(rec["b1"]))) if math.isfinite(rec["b1"]) else MISSING_COLOR

            def text(rec):
                if not annotate:
                    return ""
                b1 = fmt_num(rec["b1"], 2)
                return b1 if rec["n"] == 1 else f"{b1}\n{int(rec['n_ok'])}/{int(rec['n'])} ok"

            draw_cells(ax, cells, color, text, lambda rec: _hatch(rec["frac"]))
            frame_map_axes(ax, lay)
        if not lay.x.continuous:
            set_map_ticks(ax, lay.x, "x")
        else:
            ax.set_xlabel(lay.x.title)
        if lay.y is None and not continuous:
            set_map_ticks(ax, None, "y")
        elif lay.y is not None and not lay.y.continuous:
            set_map_ticks(ax, lay.y, "y")
        elif lay.y is not None:
            ax.set_ylabel(lay.y.title)
        if lay.facet is not None:
            ax.set_title(lay.facet.describe(lay.facet.keys[f]))
    for ax in list(axs.flat)[len(facets):]:
        ax.set_visible(False)
    used = list(axs.flat)[: len(facets)]
    _b1_colorbar(fig, used, norm, cmap)
    if continuous:
        handles = [Line2D([], [], ls="", marker="o", mfc="w", mec="k", label="adequate"),
                   Line2D([], [], ls="", marker="X", mfc="w", mec="k", label="not adequate")]
    else:
        handles = [Patch(fc="w", ec="0.25", label="all adequate"),
                   Patch(fc="w", ec="0.25", hatch="//", label="some not adequate"),
                   Patch(fc="w", ec="0.25", hatch="xx", label="none adequate"),
                   Patch(fc=MISSING_COLOR, ec="0.25", label="no B1 (no pair / NaN)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
    what = ("cells: max B1 and adequate / cases" if not continuous else "one point per case")
    note = aggregation_note(lay, what) if not continuous else (
        "one point per case" + (f"; other axes not shown: {', '.join(lay.others)}" if lay.others else ""))
    over = lay.x.label + (f" × {lay.y.label}" if lay.y is not None else "")
    fig.suptitle(fit_title(fig, f"Adequacy map over {over}" + (f", by {lay.facet.label}" if lay.facet else "")
                            + f"\n{note}"))
    return fig
