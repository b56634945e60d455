"""The ``outcome_map`` figure: per model, tracking / lost / diverged / failed over the map axes.

:func:`run_outcomes` classifies every run (:data:`OUTCOMES`): its status when it did not
complete, else T1's tracking verdict from the pairs, or one computed from its trajectory
in a single-model study.  The map shows the worst outcome of each cell.
"""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .. import adequacy
from ..trajectory import MODELS, STATUSES
from .context import ReportContext
from .layout import (MAX_ANNOTATED_CELLS, aggregation_note, cell_size, draw_cells, map_facets,
                     frame_map_axes, layout, map_figure_size, set_map_ticks)
from .style import MODEL_COLORS, figure, fit_title
from .values import numeric_column

log = logging.getLogger(__name__)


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
    ``tracking`` / ``not_tracking`` as the runs' ``outcome`` column records it (the pipeline
    classifies it as T1 does); for results stored without that column, as T1 classified it
    (pairs' ``T1_outcome_<model>``) or by :func:`clfstudy.adequacy.tracking_outcome` on its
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
            col = f"T1_outcome_{model}"
            if col in ctx.pairs:
                for cid, v in zip(ctx.pairs["case_id"], ctx.pairs[col].astype(object)):
                    if v in ("tracking", "not_tracking"):
                        known[(cid, model)] = v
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
    df = lay.positions.merge(outcomes, on="case_id", how="inner")
    facets = map_facets(lay)
    models = list(ctx.models)
    fig = figure(map_figure_size(len(facets), len(models), flat=lay.y is None))
    axs = fig.subplots(len(models), len(facets), squeeze=False)
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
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
                    from .refinement import crossing_points

                    xs, ys = crossing_points(ctx, f"tracking_{model}", lay.x.columns[0],
                                             lay.y.columns[0] if lay.y is not None else None)
                    if len(xs):
                        ax.plot(xs, ys, "kx", ms=8, mew=1.8, zorder=5, label="located crossing")
                        ax.legend(loc="upper left", fontsize=8)
            else:
                cells = sub.groupby(["x", "y"], as_index=False).agg(
                    rank=("rank", "max"), n=("rank", "size"),
                    n_track=("outcome", lambda s: int((s == "tracking").sum())))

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
            title = f"{model} model"
            if lay.facet is not None:
                title += f" — {lay.facet.describe(lay.facet.keys[f])}"
            ax.set_title(title, color=MODEL_COLORS.get(model, "k"), fontweight="bold")
            if r < len(models) - 1:
                ax.set_xlabel("")
                ax.tick_params(labelbottom=False)
            if c > 0:
                ax.set_ylabel("")
    present = set(outcomes["outcome"])
    handles = [Patch(fc=OUTCOME_COLORS[o], ec="0.25", label=OUTCOME_LABELS[o])
               for o in OUTCOMES if o in present or o in ("tracking", "not_tracking", "diverged")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
    over = lay.x.label + (f" × {lay.y.label}" if lay.y is not None else "")
    what = "cells: the worst outcome (and cases tracking / cases)"
    note = aggregation_note(lay, what) if not continuous else "one point per run"
    source = "T1 classification (|e_theta|, |e_pitch| within tolerance after the first 10 %)"
    fig.suptitle(fit_title(fig, f"Outcome map over {over}" + (f", by {lay.facet.label}" if lay.facet else "")
                            + f"\n{note}; tracking = {source}"))
    return fig
