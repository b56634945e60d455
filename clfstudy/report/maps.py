"""The two map pages: ``outcome_map`` (per model, the worst run outcome of each cell) and
``adequacy_map`` (B1 in colour, the adequate fraction as hatching).

:func:`run_outcomes` classifies every run (:data:`OUTCOMES`): its status when it did not
complete, else T1's tracking verdict from the pairs, or one computed from its trajectory
in a single-model study.  The adequacy map's colour is the largest B1 of the cell on a
logarithmic scale centred on the pass limit; the hatching says how many of its pairs are
adequate.  Both are drawn over the layout of :mod:`.mapgrid`, small multiples over a third
axis, aggregated over the others.
"""
from __future__ import annotations

import logging
import math
from typing import Any

import matplotlib
from matplotlib import colors as mcolors
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
import numpy as np
import pandas as pd

from .. import adequacy
from ..trajectory import MODELS, STATUSES
from .context import ReportContext
from .format import (MODEL_COLORS, fit_title, numeric_column, MISSING_COLOR, LIMITS, flag_value,
                     fmt_num, note, RC, LABEL_LINE_IN, TICK_PAD_IN,
                     text_width_in)
from .refinement import crossing_points
from .mapgrid import (set_map_ticks, layout, aggregation_note, cell_size, map_figure_size,
                      map_margins, cell_table, draw_cells, frame_map_axes,
                      map_facets, MAX_ANNOTATED_CELLS)


log = logging.getLogger(__name__)


OUTCOMES = ("tracking", "not_tracking", "departed", "solver_failed", "error")
"""Outcome classes of a run, from best to worst (the aggregate of a cell is the worst)."""
OUTCOME_LABELS = {"tracking": "tracking", "not_tracking": "lost (not tracking)",
                  "departed": "departed", "solver_failed": "solver failed", "error": "error"}
OUTCOME_COLORS = {"tracking": "#4daf4a", "not_tracking": "#ffb000", "departed": "#d62728",
                  "solver_failed": "#9467bd", "error": "#404040"}
assert set(STATUSES) - {"completed"} <= set(OUTCOMES)


def run_outcomes(ctx: ReportContext) -> pd.DataFrame:
    """The outcome class of every run (:data:`OUTCOMES`).

    A run that did not complete has its status as outcome.  A completed run is
    ``tracking`` / ``not_tracking`` as the runs' ``outcome`` column records it (``lost`` is
    ``not_tracking`` here); for results stored without that column, as the pairs record it
    (``outcome_<model>``) or by :func:`clfstudy.adequacy.tracking_outcome` on its
    trajectory.

    Returns
    -------
    pandas.DataFrame
        ``case_id``, ``model``, ``outcome``, in the order of ``ctx.runs``.
    """
    runs = ctx.runs
    out = pd.DataFrame({"case_id": runs["case_id"].astype(object).to_numpy(),
                        "model": runs["model"].astype(object).to_numpy(),
                        "status": runs["status"].astype(object).to_numpy()})
    outcome = [s if s in OUTCOMES else "error" for s in out["status"]]
    if "outcome" in runs:
        stored = runs["outcome"].astype(object).to_numpy()
        out["outcome"] = [(v if v in ("tracking", "not_tracking") else "not_tracking")
                          if s == "completed" else o for s, v, o in zip(out["status"], stored, outcome)]
        return out.drop(columns="status")
    known: dict[tuple[str, str], str] = {}
    if ctx.has_pairs:
        for model in MODELS:
            col = f"outcome_{model}"
            if col in ctx.pairs:
                for cid, v in zip(ctx.pairs["case_id"], ctx.pairs[col].astype(object)):
                    if v in ("tracking", "lost"):
                        known[(cid, model)] = "tracking" if v == "tracking" else "not_tracking"
    missing = [i for i, s in enumerate(out["status"])
               if s == "completed" and (out["case_id"][i], out["model"][i]) not in known]
    if missing:
        known.update(_tracking_from_trajectories(ctx, {(out["case_id"][i], out["model"][i])
                                                       for i in missing}))
    for i, s in enumerate(out["status"]):
        if s == "completed":
            outcome[i] = known.get((out["case_id"][i], out["model"][i]), "not_tracking")
    out["outcome"] = outcome
    return out.drop(columns="status")


def _tracking_from_trajectories(ctx: ReportContext, wanted: set) -> dict:
    tol = adequacy.si_tolerances(ctx.tolerances)
    try:
        traj = ctx.results.trajectories(case_id=sorted({c for c, _ in wanted}),
                                        columns=["t", "e_theta", "e_pitch"])
    except Exception as exc:  # noqa: BLE001
        log.warning("trajectories unreadable, outcomes of completed runs unknown: %s", exc)
        return {}
    t_end = dict(zip(ctx.cases["case_id"], numeric_column(ctx.cases, "simulation.t_end")))
    out = {}
    for (cid, model), g in traj.groupby(["case_id", "model"], sort=False):
        if (cid, model) not in wanted:
            continue
        g = g.sort_values("t")
        cols = {c: g[c].to_numpy(dtype=float) for c in ("t", "e_theta", "e_pitch")}
        end = t_end.get(cid, np.nan)
        end = float(end) if np.isfinite(end) else float(cols["t"][-1]) if len(cols["t"]) else 0.0
        out[(cid, model)] = adequacy.tracking_outcome(
            cols, status="completed", t_start=0.0, t_end=end, tol_theta=tol["theta"],
            tol_pitch=tol["pitch"])
    return out


def fig_outcome_map(ctx: ReportContext) -> Figure | None:
    """Per model: tracking / lost / departed / failed over the map axes (worst per cell)."""
    lay = layout(ctx)
    if lay is None or not ctx.models:
        return None
    outcomes = run_outcomes(ctx)
    outcomes["rank"] = outcomes["outcome"].map(OUTCOMES.index)
    outcomes["track"] = (outcomes["outcome"] == "tracking").astype(int)
    df = lay.positions.merge(outcomes, on="case_id", how="inner")
    facets = map_facets(lay)
    models = list(ctx.models)
    fig = Figure(figsize=map_figure_size(len(facets), len(models), flat=lay.y is None))
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    over = lay.x.label + (f" × {lay.y.label}" if lay.y is not None else "")
    what = "cells: the worst outcome (and cases tracking / cases)"
    note = aggregation_note(lay, what) if not continuous else "one point per run"
    source = "T1 classification (|e_theta|, |e_pitch| within tolerance after the first 10 %)"
    page_title = fit_title(fig, f"Outcome map over {over}" + (f", by {lay.facet.label}" if lay.facet else "")
                      + f"\n{note}; tracking = {source}")
    titles = [f"{model} model" + (f" — {lay.facet.describe(lay.facet.keys[f])}" if lay.facet else "")
              for model in models for f in facets]
    fig.subplots_adjust(**map_margins(fig, lay, len(models), len(facets), title=page_title,
                                      titles=titles, bold_titles=True, ylabel_every=False,
                                      xlabels_every=False))
    axs = fig.subplots(len(models), len(facets), squeeze=False)
    nx, ny = cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 4
    for r, model in enumerate(models):
        for c, f in enumerate(facets):
            ax = axs[r, c]
            sub = df[(df["model"] == model) & (df["facet"] == f)]
            if continuous:
                for name in OUTCOMES:
                    s = sub[sub["outcome"] == name]
                    if len(s):
                        ax.scatter(s["x"], s["y"], color=OUTCOME_COLORS[name], s=40,
                                   edgecolors="k", linewidths=0.4)
                if lay.facet is None and len(lay.x.columns) == 1 and \
                        (lay.y is None or len(lay.y.columns) == 1):
                    # the boundary refinement's crossings of this model's tracking (refine)

                    xs, ys = crossing_points(ctx, f"tracking_{model}", lay.x.columns[0],
                                             lay.y.columns[0] if lay.y is not None else None)
                    if len(xs):
                        ax.plot(xs, ys, "kx", ms=8, mew=1.8, zorder=5, label="located crossing")
                        ax.legend(loc="upper left", fontsize=8)
            else:
                cells = cell_table(sub, rank=("rank", "max"), n=("rank", "size"),
                                   n_track=("track", "sum"))

                def text(rec):
                    if not annotate or rec["n"] == 1:
                        return ""
                    return f"{int(rec['n_track'])}/{int(rec['n'])}\ntracking"

                draw_cells(ax, cells, lambda rec: OUTCOME_COLORS[OUTCOMES[int(rec["rank"])]], text)
                frame_map_axes(ax, lay)
            if lay.x.continuous:
                ax.set_xlabel(lay.x.title)
            else:
                set_map_ticks(ax, lay.x, "x")
            if lay.y is None:
                set_map_ticks(ax, None, "y")
            elif lay.y.continuous:
                ax.set_ylabel(lay.y.title)
            else:
                set_map_ticks(ax, lay.y, "y")
            ax.set_title(titles[r * len(facets) + c], color=MODEL_COLORS.get(model, "k"),
                         fontweight="bold")
            if r < len(models) - 1:
                ax.set_xlabel("")
                ax.tick_params(labelbottom=False)
            if c > 0:
                ax.set_ylabel("")
    present = set(outcomes["outcome"])
    handles = [Patch(fc=OUTCOME_COLORS[o], ec="0.25", label=OUTCOME_LABELS[o])
               for o in OUTCOMES if o in present or o in ("tracking", "not_tracking", "departed")]
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(page_title, y=1.0 - 0.08 / fig.get_figheight(), va="top")
    return fig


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


COLORBAR_PAD_IN = 0.2
"""Gap between the panels and the colour bar [in]."""
COLORBAR_WIDTH_IN = 0.18
COLORBAR_SHRINK = 0.85
"""Height of the colour bar as a fraction of the panels'."""


def _b1_colorbar(fig: Figure, axs, norm, cmap) -> None:
    """The colour bar right of the panels, in the margin left for it (the panels keep their size)."""
    sm = ScalarMappable(norm=norm, cmap=cmap)
    boxes = [ax.get_position() for ax in axs]
    x0, y0 = max(b.x1 for b in boxes), min(b.y0 for b in boxes)
    height = (max(b.y1 for b in boxes) - y0) * COLORBAR_SHRINK
    width_in = fig.get_figwidth()
    cax = fig.add_axes((x0 + COLORBAR_PAD_IN / width_in, y0 + height * (1 - COLORBAR_SHRINK) / 2 / COLORBAR_SHRINK,
                        COLORBAR_WIDTH_IN / width_in, height))
    cbar = fig.colorbar(sm, cax=cax)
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
    fig = Figure(figsize=map_figure_size(ncols, nrows, flat=flat))
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    what = ("cells: max B1 and adequate / cases" if not continuous else "one point per case")
    note = aggregation_note(lay, what) if not continuous else (
        "one point per case" + (f"; other axes not shown: {', '.join(lay.others)}" if lay.others else ""))
    over = lay.x.label + (f" × {lay.y.label}" if lay.y is not None else "")
    page_title = fit_title(fig, f"Adequacy map over {over}" + (f", by {lay.facet.label}" if lay.facet else "")
                      + f"\n{note}")
    titles = [lay.facet.describe(lay.facet.keys[f]) for f in facets] if lay.facet is not None else []
    cbar_in = (COLORBAR_PAD_IN + COLORBAR_WIDTH_IN + TICK_PAD_IN + LABEL_LINE_IN + 0.2
               + text_width_in(["≤0.001", "1 = limit"], RC["ytick.labelsize"]))
    fig.subplots_adjust(**map_margins(fig, lay, nrows, ncols, title=page_title, titles=titles,
                                      ylabel_every=True, xlabels_every=True, right_in=cbar_in,
                                      log_y=continuous and lay.y is None))
    axs = fig.subplots(nrows, ncols, squeeze=False)
    nx, ny = cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 6
    for i, f in enumerate(facets):
        ax = axs.flat[i]
        sub = df[df["facet"] == f]
        if continuous:
            yv = sub["y"] if lay.y is not None else sub["b1"].clip(lower=B1_FLOOR)
            for ok, marker, label in ((True, "o", "adequate"), (False, "X", "not adequate or unknown")):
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
            cells = cell_table(sub, b1=("b1", "max"), frac=("ok", "mean"), n=("ok", "size"),
                               n_ok=("ok", "sum"))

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
                   Line2D([], [], ls="", marker="X", mfc="w", mec="k", label="not adequate or unknown")]
    else:
        handles = [Patch(fc="w", ec="0.25", label="all adequate"),
                   Patch(fc="w", ec="0.25", hatch="//", label="some not adequate or unknown"),
                   Patch(fc="w", ec="0.25", hatch="xx", label="none adequate"),
                   Patch(fc=MISSING_COLOR, ec="0.25", label="no B1 (no pair / NaN)")]
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(page_title, y=1.0 - 0.08 / fig.get_figheight(), va="top")
    return fig
