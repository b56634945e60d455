"""The pages of boundary refinement and sensitivity: ``boundary_map``, ``boundary_axes``, ``sensitivity``.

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

import math
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np
import pandas as pd

from .. import store
from .context import ReportContext
from .format import (figure, note, unit_label, NEUTRAL_COLOR)


TARGET_COLORS = {True: "#4daf4a", False: "#ffb000"}
"""Colour of a case whose target holds / does not."""
CROSSING_COLOR = "k"
MAX_SENSITIVITY_PANELS = 6
"""At most this many outputs on the sensitivity page (the table has them all)."""


def _table(ctx: ReportContext, name: str) -> pd.DataFrame | None:
    path = Path(ctx.results.path) / name
    if not path.exists():
        return None
    return pd.read_parquet(path, page_checksum_verification=True)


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
    from ..run.refine import TARGETS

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
    fig.suptitle(f"Boundary map: where the refine targets change, over {x}" + (f" x {y}" if y else "")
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
    fig.suptitle("The located boundary along each refine axis (midpoint, bracket as bar)")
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
    fig.suptitle(f"Sensitivity: the inputs ranked per output, {method}, {len(study.cases)} cases")
    return fig
