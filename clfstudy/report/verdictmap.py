"""The verdict map: each cell of the map axes split into the fractions of its pairs' verdict classes.

A cell that aggregates several cases (the axes not drawn, or seeds) is drawn as stacked bands,
one per class present, each as tall as that class's share of the cell's pairs, and the `unconservative`
share is written into the cell: a cell where 5 of 12 pairs transfer never looks like one where
none do.  On a continuous axis every case is a point coloured by its class.
"""
from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
import pandas as pd

from .context import ReportContext
from .format import fit_title
from .mapgrid import (MAX_ANNOTATED_CELLS, aggregation_note, cell_size, frame_map_axes, layout,
                      map_facets, map_figure_size, map_margins, set_map_ticks)
from .verdicts import VERDICT_MEANINGS, VERDICT_ORDER

VERDICT_COLORS = {
    "unconservative": "#d62728",
    "transfers": "#2ca02c",
    "transfers_differs": "#bcbd22",
    "transfers_unchecked": "#98df8a",
    "conservative": "#1f77b4",
    "fails_on_both": "#7f7f7f",
    "failed_run": "#3b0f4f",
}
"""One colour per verdict class (categorical; unconservative in red)."""
OTHER_COLOR = "#ffffff"
"""Colour of a class the report does not know (drawn, never hidden)."""


def cell_fractions(frame: pd.DataFrame) -> pd.DataFrame:
    """Per cell (``x``, ``y``) and class: ``k`` pairs of ``n`` in the cell, in class order.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per pair with ``x``, ``y`` (cell positions) and ``verdict``.

    Returns
    -------
    pandas.DataFrame
        Columns ``x``, ``y``, ``verdict``, ``k``, ``n``, ``fraction``; only classes present.
    """
    known = frame.dropna(subset=["x", "y"])
    if known.empty:
        return pd.DataFrame(columns=["x", "y", "verdict", "k", "n", "fraction"])
    counts = known.groupby(["x", "y", "verdict"], sort=False).size().rename("k").reset_index()
    totals = known.groupby(["x", "y"]).size().rename("n").reset_index()
    out = counts.merge(totals, on=["x", "y"])
    order = {v: i for i, v in enumerate(VERDICT_ORDER)}
    out["rank"] = out["verdict"].map(lambda v: order.get(v, len(order)))
    out = out.sort_values(["x", "y", "rank", "verdict"], kind="stable").drop(columns="rank")
    out["fraction"] = out["k"] / out["n"]
    return out.reset_index(drop=True)


def _draw_cells(ax, fractions: pd.DataFrame, annotate: bool) -> None:
    for (x, y), cell in fractions.groupby(["x", "y"], sort=False):
        bottom = y - 0.5
        for rec in cell.itertuples(index=False):
            ax.add_patch(Rectangle((x - 0.5, bottom), 1.0, rec.fraction,
                                   facecolor=VERDICT_COLORS.get(rec.verdict, OTHER_COLOR),
                                   edgecolor="none"))
            bottom += rec.fraction
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1.0, 1.0, fill=False, edgecolor="0.25", linewidth=0.6))
        n = int(cell["n"].iloc[0])
        if annotate and n > 1:
            unconservative = int(cell.loc[cell["verdict"] == "unconservative", "k"].sum())
            transfers = int(cell.loc[cell["verdict"] == "transfers", "k"].sum())
            ax.text(x, y, f"{unconservative}/{n} unconservative\n{transfers}/{n} transfers", ha="center", va="center",
                    fontsize=8, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))


def fig_verdict_map(ctx: ReportContext) -> Figure | None:
    """The headline verdict over the map axes, as class fractions per cell."""
    if not ctx.has_pairs or "verdict" not in ctx.pairs:
        return None
    lay = layout(ctx)
    if lay is None:
        return None
    pairs = ctx.pairs[["case_id", "verdict"]].assign(verdict=lambda d: d["verdict"].astype(object).astype(str))
    df = lay.positions.merge(pairs, on="case_id", how="inner")
    facets = map_facets(lay)
    ncols = min(len(facets), 3)
    nrows = -(-len(facets) // ncols)
    flat = lay.y is None and not lay.x.continuous
    fig = Figure(figsize=map_figure_size(ncols, nrows, flat=flat))
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    over = lay.x.label + (f" × {lay.y.label}" if lay.y is not None else "")
    note = ("one point per case" if continuous else
            aggregation_note(lay, "cells: the share of each verdict class (stacked bands)"))
    page_title = fit_title(fig, f"Verdict map over {over}" + (f", by {lay.facet.label}" if lay.facet else "")
                           + f"\n{note}")
    titles = [lay.facet.describe(lay.facet.keys[f]) for f in facets] if lay.facet is not None else []
    fig.subplots_adjust(**map_margins(fig, lay, nrows, ncols, title=page_title, titles=titles,
                                      ylabel_every=True, xlabels_every=True))
    axs = fig.subplots(nrows, ncols, squeeze=False)
    nx, ny = cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 6
    for i, f in enumerate(facets):
        ax = axs.flat[i]
        sub = df[df["facet"] == f]
        if continuous:
            ys = sub["y"] if lay.y is not None else [0.0] * len(sub)
            ax.scatter(sub["x"], ys, c=[VERDICT_COLORS.get(v, OTHER_COLOR) for v in sub["verdict"]],
                       s=46, edgecolors="k", linewidths=0.5)
            ax.set_xlabel(lay.x.title)
            if lay.y is not None and lay.y.continuous:
                ax.set_ylabel(lay.y.title)
        else:
            _draw_cells(ax, cell_fractions(sub), annotate)
            frame_map_axes(ax, lay)
        if not lay.x.continuous:
            set_map_ticks(ax, lay.x, "x")
        if lay.y is None:
            set_map_ticks(ax, None, "y")
        elif not lay.y.continuous:
            set_map_ticks(ax, lay.y, "y")
        if lay.facet is not None:
            ax.set_title(titles[i])
    for ax in list(axs.flat)[len(facets):]:
        ax.set_visible(False)
    present = list(dict.fromkeys(df["verdict"]))
    classes = [v for v in VERDICT_ORDER if v in present] + sorted(set(present) - set(VERDICT_ORDER))
    handles = [Patch(fc=VERDICT_COLORS.get(v, OTHER_COLOR), ec="0.25", label=v) for v in classes]
    fig.legend(handles=handles, loc="lower center", ncols=max(1, len(handles)), frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(page_title, y=1.0 - 0.08 / fig.get_figheight(), va="top")
    return fig


__all__ = ["VERDICT_COLORS", "VERDICT_MEANINGS", "cell_fractions", "fig_verdict_map"]
