"""The maps: the grid and cell drawing, the outcome and adequacy maps, the checks along an
axis, and the pages of boundary refinement and sensitivity.

The grid of the maps: where every case sits on the map axes, and the cell drawing.

:func:`layout` places each case on the x / y / facet axes of :attr:`ReportContext.plot_axes`
(categorical positions, or values for a continuous axis); the helpers size the figure,
set the categorical ticks, draw coloured cells and frame the panels.  Shared by the
adequacy and outcome maps.

The ``outcome_map`` figure: per model, tracking / lost / diverged / failed over the map axes.

:func:`run_outcomes` classifies every run (:data:`OUTCOMES`): its status when it did not
complete, else T1's tracking verdict from the pairs, or one computed from its trajectory
in a single-model study.  The map shows the worst outcome of each cell.

The ``adequacy_map`` figure: B1 (colour, diverging at the limit 1) and the verdict over two axes.

Cells (or points, for a continuous axis) over the map layout (above), small
multiples over a third axis, aggregated over the others: the colour is the largest B1 of
the cell on a logarithmic scale centred on the pass limit, the hatching says how many of
its pairs are adequate.

``along_axis_<k>``: the checks and the canonical spectra along one numeric axis of the study.

One page per numeric axis (at most :data:`MAX_AXIS_PAGES`, the maps' axes first): on the
left each check's pass fraction at every value of the axis (aggregated over the other
axes), on the right the real parts of the canonical eigenvalues of S and of F (the
weakest one is the theta attractor).  A check that passes in every pair of the study is
named "did not discriminate here": its passes say nothing about this study.

The figures of boundary refinement and sensitivity.

* ``boundary_map`` — per refine target, every case over the first two refine axes (or the
  first refine axis and the next input the study varies), coloured by the target (grid
  cases as squares, refinement cases as dots), and each located crossing as its bracket
  and midpoint;
* ``boundary_axes`` — per refine axis, where the boundary lies along it (bracket midpoint,
  the bracket as error bar) against the input that fixes the line;
* ``sensitivity`` — per output, the inputs ranked by their total Sobol' index (with the
  first-order index and both confidence intervals), or by Morris' mu* (with sigma).

Each returns None when the study has no ``refine`` / ``sensitivity`` block.
"""
from __future__ import annotations

from dataclasses import dataclass
import logging
import math
from pathlib import Path
from typing import Callable, Mapping, Any, Sequence

from matplotlib import colors as mcolors
import matplotlib
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle, Patch
import numpy as np
import pandas as pd

from .. import adequacy, store
from ..trajectory import MODELS, STATUSES
from .context import MAX_CATEGORIES, Axis, ReportContext
from .format import (text_color, input_label, MODEL_COLORS, figure, fit_title, numeric_column,
                     MISSING_COLOR, LIMITS, flag_value, fmt_num, PAGE_SIZE, note, hashable,
                     is_number, unit_label, non_discriminating, NEUTRAL_COLOR, RC, LABEL_LINE_IN,
                     TICK_LINE_IN, TICK_PAD_IN, TITLE_IN, grid_margins, text_width_in, TITLE_LINE_IN)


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
    columns = ["case_id"] + [c for a in (x, y, facet) if a is not None for c in a.columns
                             if c in ctx.cases and c != "case_id"]
    rows = ctx.cases[list(dict.fromkeys(columns))].to_dict("records")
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


def map_margins(fig: Figure, lay: _MapLayout, nrows: int, ncols: int, *, title: str,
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




OUTCOMES = ("tracking", "not_tracking", "diverged", "solver_failed", "error")
"""Outcome classes of a run, from best to worst (the aggregate of a cell is the worst)."""
OUTCOME_LABELS = {"tracking": "tracking", "not_tracking": "lost (not tracking)",
                  "diverged": "diverged", "solver_failed": "solver failed", "error": "error"}
OUTCOME_COLORS = {"tracking": "#4daf4a", "not_tracking": "#ffb000", "diverged": "#d62728",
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
    """Per model: tracking / lost / diverged / failed over the map axes (worst per cell)."""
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
               for o in OUTCOMES if o in present or o in ("tracking", "not_tracking", "diverged")]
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


MAX_AXIS_PAGES = 4
"""Pages of this figure at most (numeric axes beyond are not drawn)."""
MIN_AXIS_VALUES = 2
"""A numeric axis needs this many values for a page."""
EIG_QUANTILES = (0.25, 0.75)
"""Band of the eigenvalue panels: these quantiles over the pairs and compared times of a value."""
EIG_YLIM = (-5.0, 1.5)
"""y range of the eigenvalue panels [1/s]: the gains and the crossing of 0; values outside
(a spectrum near a fold just before a limit) are drawn at the edge."""
INTERNAL_FLAGS = tuple(f"B1_{ch}_pass" for ch in adequacy.INTERNAL_CHANNELS)
PASS_CMAP = mcolors.LinearSegmentedColormap.from_list("pass", ["#c62828", "#fdd835", "#2e7d32"])
"""Pass fraction 0 (red) .. 1 (green)."""
MAX_TICKS = 16
"""Tick labels of the axis at most (every k-th value beyond)."""
MAX_ANNOTATED = 120
"""Cells of the pass-fraction chart annotated with their value at most."""


def numeric_axes(ctx: ReportContext) -> list:
    """The study's numeric single-column axes with at least two values, the maps' axes first."""
    names = list(ctx.plot_axes) + [n for n in ctx.axes if n not in ctx.plot_axes]
    out = []
    for name in names:
        ax = ctx.axes.get(name)
        if ax is None or len(ax.columns) != 1:
            continue
        keys = [k for k in ax.keys if k is not None]
        if len(keys) >= MIN_AXIS_VALUES and all(is_number(k) for k in keys):
            out.append(ax)
    return out


def _spectra(cell: Any) -> np.ndarray:
    """A stored list of per-time eigenvalue lists -> array (n_times, 4)."""
    if cell is None or (isinstance(cell, float) and np.isnan(cell)):
        return np.empty((0, 4))
    rows = [np.asarray(r, dtype=float) for r in cell]
    rows = [r for r in rows if r.shape == (4,)]
    return np.stack(rows) if rows else np.empty((0, 4))


def _pass_fractions(p: pd.DataFrame, x: np.ndarray, values: np.ndarray, flags: list[str]) -> dict:
    out = {}
    for flag in flags:
        f = flag_value(p, flag).to_numpy()
        out[flag] = np.array([f[x == v].mean() if (x == v).any() else np.nan for v in values])
    return out


def _eigen_panel(ax, p: pd.DataFrame, x: np.ndarray, values: np.ndarray, model: str,
                 label: str) -> None:
    spectra = [_spectra(c) for c in p.get(f"T3_eig_re_{model}", pd.Series([None] * len(p)))]
    med = np.full((len(values), 4), np.nan)
    lo = np.full((len(values), 4), np.nan)
    hi = np.full((len(values), 4), np.nan)
    for i, v in enumerate(values):
        chunks = [s for s, xv in zip(spectra, x) if xv == v and len(s)]
        if not chunks:
            continue
        block = np.concatenate(chunks)  # (pairs x compared times, 4)
        med[i] = np.median(block, axis=0)
        lo[i], hi[i] = np.quantile(block, EIG_QUANTILES, axis=0)
    color = MODEL_COLORS[model]
    if not np.isfinite(med).any():
        note(ax, f"no compared time: no canonical spectrum of the {model} model")
    for k in range(4):
        ax.fill_between(values, np.clip(lo[:, k], *EIG_YLIM), np.clip(hi[:, k], *EIG_YLIM),
                        color=color, alpha=0.12, lw=0)
        ax.plot(values, np.clip(med[:, k], *EIG_YLIM), color=color, marker=".",
                lw=2.0 if k == 3 else 1.2, ls="-" if k == 3 else "--",
                label="weakest (theta attractor)" if k == 3 else ("the other three" if k == 0 else None))
    ax.axhline(0.0, color="#b22222", lw=1.0)
    ax.set_ylim(*EIG_YLIM)
    # ticks at the study's values (at most MAX_TICKS): the locator's would crowd a narrow range
    step = max(1, int(np.ceil(len(values) / MAX_TICKS)))
    ax.set_xticks(values[::step], [fmt_num(v) for v in values[::step]],
                  rotation=45 if len(values) > 12 else 0)
    ax.set_xlabel(label)
    ax.set_ylabel("Re λ of J_e [1/s]")
    ax.set_title(f"{model} model: Re λ of J_e at the compared times\n"
                 f"(median, {int(EIG_QUANTILES[0] * 100)}-{int(EIG_QUANTILES[1] * 100)} % band)")
    ax.legend(loc="best")  # the bands can reach any corner


def fig_along_axis(ctx: ReportContext, index: int = 0) -> Figure | None:
    """Pass fraction of each check, and the canonical eigenvalues of S and F, along one axis."""
    if not ctx.has_pairs:
        return None
    axes = numeric_axes(ctx)[:MAX_AXIS_PAGES]
    if index >= len(axes):
        return None
    axis = axes[index]
    col = axis.columns[0]
    p = ctx.pairs
    x = p[col].map(hashable).to_numpy(dtype=object)
    x = np.array([float(v) if is_number(v) else np.nan for v in x])
    values = np.array(sorted({v for v in x if np.isfinite(v)}))
    label = f"{input_label(col)} [{unit_label(col)}]"
    quiet = set(non_discriminating(p))

    flags = [f"{c}_pass" for c in adequacy.CHECKS] + [f for f in INTERNAL_FLAGS if f in p]
    frac = _pass_fractions(p, x, values, flags)
    names = []
    for flag in flags:
        check = flag[: -len("_pass")]
        below = np.flatnonzero(frac[flag] < 1.0)
        where = f"< 1 from {fmt_num(values[below[0]])}" if len(below) else "all pass"
        if check in adequacy.CHECKS:
            names.append(f"{check}: " + ("did not discriminate here" if check in quiet else where))
        else:
            names.append(f"{check} (internal): {where}")

    fig = Figure(figsize=PAGE_SIZE)
    # fixed margins: the check names on the left, the spectra's labels in the gap
    gap = LABEL_LINE_IN + text_width_in(["\N{MINUS SIGN}5"], RC["ytick.labelsize"]) + TICK_PAD_IN + 0.3
    gs = fig.add_gridspec(2, 2, width_ratios=[1.2, 1.0], **grid_margins(
        fig, 2, 2, left_in=text_width_in(names, RC["ytick.labelsize"]) + TICK_PAD_IN + 0.15,
        right_in=0.3, top_in=0.3 + 2 * TITLE_IN + 0.1,
        bottom_in=2 * TICK_LINE_IN + TICK_PAD_IN + LABEL_LINE_IN + 0.1, wgap_in=gap + 0.75,
        hgap_in=TICK_LINE_IN + TICK_PAD_IN + LABEL_LINE_IN + 2 * TITLE_IN + 0.2))
    axp = fig.add_subplot(gs[:, 0])
    grid = np.array([frac[f] for f in flags])  # (checks, values)
    image = axp.imshow(grid, aspect="auto", cmap=PASS_CMAP, vmin=0.0, vmax=1.0,
                       interpolation="nearest")
    axp.grid(False)
    axp.set_yticks(range(len(flags)))
    axp.set_yticklabels(names)
    step = max(1, int(np.ceil(len(values) / MAX_TICKS)))
    axp.set_xticks(range(0, len(values), step))
    axp.set_xticklabels([fmt_num(v) for v in values[::step]], rotation=45 if len(values) > 12 else 0)
    axp.set_xlabel(label)
    if grid.size <= MAX_ANNOTATED:
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                axp.text(j, i, fmt_num(v, 2), ha="center", va="center", fontsize=9,
                         color="k" if 0.25 < v < 0.85 else "w")
    for i, flag in enumerate(flags):  # where each check first stops passing everywhere
        below = np.flatnonzero(grid[i] < 1.0)
        if len(below):
            axp.plot([below[0] - 0.5] * 2, [i - 0.5, i + 0.5], color="k", lw=2.2)
    n_per = [int((x == v).sum()) for v in values]
    per = f"{n_per[0]} pair{'s' * (n_per[0] != 1)}" if len(set(n_per)) == 1 else \
        f"{min(n_per)}-{max(n_per)} pairs"
    axp.set_title(f"fraction of pairs passing ({per} per value)")
    bar = fig.colorbar(image, ax=axp, fraction=0.04, pad=0.02)
    bar.set_label("pairs passing [fraction]")
    for row, model in enumerate(MODELS):
        _eigen_panel(fig.add_subplot(gs[row, 1]), p, x, values, model, label)
    fig.suptitle(f"Adequacy along {axis.label}: where each check flips (verdict channels: "
                 f"{', '.join(ctx.channels)}), and the canonical spectra",
                 y=1.0 - 0.08 / PAGE_SIZE[1], va="top")
    return fig


TARGET_COLORS = {True: "#4daf4a", False: "#ffb000"}
"""Colour of a case whose target holds / does not."""
CROSSING_COLOR = "k"
MAX_SENSITIVITY_PANELS = 6
"""At most this many outputs on the sensitivity page (the table has them all)."""


def _table(ctx: ReportContext, name: str) -> pd.DataFrame | None:
    path = Path(ctx.results.path) / name
    if not path.exists():
        return None
    return pd.read_parquet(path)


def _title(column: str) -> str:
    return f"{column} [{unit_label(column)}]"


def _plane(ctx: ReportContext) -> tuple[str, str | None]:
    """x: the first refine axis; y: the second, else the next grid axis that varies."""
    refine = ctx.study.refine
    x = refine.axes[0]
    if len(refine.axes) > 1:
        return x, refine.axes[1]
    for name in ctx.axes:
        if name != x and name in ctx.cases.columns and ctx.cases[name].nunique() > 1:
            return x, name
    return x, None


def crossing_points(ctx: ReportContext, target: str, x: str, y: str | None) -> tuple:
    """``(xs, ys)`` of the located crossings of ``target`` in a map over the input columns
    ``x`` and ``y`` (the bracket's midpoint on its axis, the line's fixed value on the other);
    empty without ``boundary.parquet`` or when the map is not over the line's inputs."""
    boundary = _table(ctx, store.BOUNDARY_FILE)
    if boundary is None or x not in boundary.columns or (y is not None and y not in boundary.columns):
        return np.empty(0), np.empty(0)
    rows = boundary[(boundary["target"] == target) & boundary["axis"].isin([x, y])]
    mid = 0.5 * (rows["lo"] + rows["hi"]).to_numpy()
    xs = np.where(rows["axis"] == x, mid, rows[x].to_numpy(dtype=float))
    ys = (np.where(rows["axis"] == y, mid, rows[y].to_numpy(dtype=float)) if y is not None
          else np.zeros(len(rows)))
    return xs, ys


def fig_boundary_map(ctx: ReportContext) -> Figure | None:
    """The cases and the located crossings over the refine plane, one panel per target."""
    from ..refine import TARGETS

    study = ctx.study
    boundary = _table(ctx, store.BOUNDARY_FILE)
    if study is None or study.refine is None or boundary is None:
        return None
    x, y = _plane(ctx)
    targets = study.refine.targets
    fig = figure()
    axs = fig.subplots(1, len(targets), squeeze=False)[0]
    cases = ctx.runs.drop_duplicates("case_id").set_index("case_id")
    rounds = cases["refine_round"] if "refine_round" in cases else pd.Series(0, index=cases.index)
    for ax, target in zip(axs, targets):
        values = TARGETS[target].read(ctx.runs, ctx.pairs)
        xs = cases[x].reindex(values.index).to_numpy(dtype=float)
        ys = cases[y].reindex(values.index).to_numpy(dtype=float) if y else np.zeros(len(xs))
        grid = (rounds.reindex(values.index) == 0).to_numpy()
        for holds in (True, False):
            sel = values.to_numpy() == holds
            ax.scatter(xs[sel & grid], ys[sel & grid], marker="s", s=46, c=TARGET_COLORS[holds],
                       edgecolors="0.3", linewidths=0.5, zorder=3,
                       label=f"grid case, {target} {'yes' if holds else 'no'}")
            ax.scatter(xs[sel & ~grid], ys[sel & ~grid], marker="o", s=9, c=TARGET_COLORS[holds],
                       zorder=3, label=f"refinement case, {'yes' if holds else 'no'}")
        mine = boundary[boundary["target"] == target]
        for _, row in mine.iterrows():
            mid = 0.5 * (row["lo"] + row["hi"])
            if row["axis"] == x:
                at = row[y] if y else 0.0
                ax.plot([row["lo"], row["hi"]], [at, at], color=CROSSING_COLOR, lw=2.0, zorder=4)
                ax.plot([mid], [at], marker="x", color=CROSSING_COLOR, ms=8, mew=1.8, zorder=5)
            elif y and row["axis"] == y:
                ax.plot([row[x], row[x]], [row["lo"], row["hi"]], color=CROSSING_COLOR, lw=2.0, zorder=4)
                ax.plot([row[x]], [mid], marker="x", color=CROSSING_COLOR, ms=8, mew=1.8, zorder=5)
        ax.plot([], [], marker="x", color=CROSSING_COLOR, ls="-", label="located crossing (bracket)")
        ax.set_xlabel(_title(x))
        if y:
            ax.set_ylabel(_title(y))
        else:
            ax.set_yticks([])
        ax.set_title(f"{target}: {len(mine)} crossings, {int((~grid).sum())} refinement cases")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="best", fontsize=8, framealpha=0.85)
    others = [a for a in ctx.axes if a not in (x, y)]
    note = f" (other inputs overlaid: {', '.join(others)})" if others else ""
    fig.suptitle(f"boundary_map: where the refine targets change, over {x}" + (f" x {y}" if y else "")
                 + note)
    return fig


def fig_boundary_axes(ctx: ReportContext) -> Figure | None:
    """Per refine axis: the boundary's location along it against the input fixing the line."""
    study = ctx.study
    boundary = _table(ctx, store.BOUNDARY_FILE)
    if study is None or study.refine is None or boundary is None:
        return None
    axes = study.refine.axes
    fig = figure()
    axs = fig.subplots(1, len(axes), squeeze=False)[0]
    colors = dict(zip(study.refine.targets, ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                             "#8c564b", "#e377c2")))
    for ax, axis in zip(axs, axes):
        rows = boundary[boundary["axis"] == axis]
        fixed = next((a for a in list(axes) + list(ctx.axes) if a != axis and a in boundary.columns
                      and rows[a].nunique() > 1), None)
        for target, color in colors.items():
            mine = rows[rows["target"] == target]
            if mine.empty:
                continue
            mid = 0.5 * (mine["lo"] + mine["hi"]).to_numpy()
            half = 0.5 * mine["width"].to_numpy()
            at = mine[fixed].to_numpy(dtype=float) if fixed else np.full(len(mine), list(colors).index(target))
            ax.errorbar(at, mid, yerr=half, fmt="o", color=color, ms=4, capsize=3,
                        label=f"{target} changes (bracket)")
        ax.set_ylabel(f"boundary along {_title(axis)}")
        if fixed:
            ax.set_xlabel(_title(fixed))
        else:
            ax.set_xticks(range(len(colors)), list(colors))
        tol = study.refine.tolerance[axis]
        ax.set_title(f"along {axis}: {len(rows)} crossings, tolerance {tol:g} {unit_label(axis)}")
        ax.grid(True, alpha=0.3)
        if len(rows):
            ax.legend(loc="best", fontsize=8)
        else:
            ax.text(0.5, 0.5, "no crossing found along this axis", transform=ax.transAxes,
                    ha="center", color=NEUTRAL_COLOR)
    fig.suptitle("boundary_axes: the located boundary along each refine axis (midpoint, bracket as bar)")
    return fig


def fig_sensitivity(ctx: ReportContext) -> Figure | None:
    """The inputs ranked per output (Sobol' ST and S1, or Morris mu* and sigma)."""
    study = ctx.study
    table = _table(ctx, store.SENSITIVITY_FILE)
    if study is None or study.sensitivity is None or table is None or table.empty:
        return None
    outputs = list(dict.fromkeys(table["output"]))[:MAX_SENSITIVITY_PANELS]
    n_cols = min(3, len(outputs))
    n_rows = math.ceil(len(outputs) / n_cols)
    fig = figure()
    axs = np.atleast_1d(fig.subplots(n_rows, n_cols, squeeze=False)).ravel()
    sobol = study.sensitivity.method == "sobol"
    for ax, output in zip(axs, outputs):
        rows = table[table["output"] == output]
        key = "ST" if sobol else "mu_star"
        rows = rows.sort_values(key, ascending=True, na_position="first")
        pos = np.arange(len(rows))
        if sobol:
            ax.barh(pos + 0.2, rows["ST"], height=0.4, xerr=rows["ST_conf"], color="#1f77b4",
                    label="total ST", capsize=2)
            ax.barh(pos - 0.2, rows["S1"], height=0.4, xerr=rows["S1_conf"], color="#aec7e8",
                    label="first order S1", capsize=2)
            ax.set_xlabel("Sobol' index (95 % interval)")
            ax.axvline(0.0, color="0.4", lw=0.8)
        else:
            ax.barh(pos, rows["mu_star"], height=0.5, xerr=rows["mu_star_conf"], color="#1f77b4",
                    label="mu*", capsize=2)
            ax.plot(rows["sigma"], pos, "kD", ms=4, label="sigma")
            ax.set_xlabel(f"elementary effect per range [{unit_label(output) or 'output unit'}]")
        ax.set_yticks(pos, rows["input"])
        missing = int(rows["n_missing"].max()) if "n_missing" in rows else 0
        ax.set_title(output + (f" ({missing} rows not finite: no indices)" if missing else ""))
        ax.grid(True, axis="x", alpha=0.3)
    for ax in axs[len(outputs):]:
        ax.set_axis_off()
    axs[0].legend(loc="lower right", fontsize=8)
    method = "Sobol' (Saltelli)" if sobol else "Morris"
    fig.suptitle(f"sensitivity: the inputs ranked per output, {method}, {len(study.cases)} cases")
    return fig
