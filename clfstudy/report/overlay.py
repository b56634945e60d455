"""The ``overlay_<k>`` pages: theta, pitch, dP and dm over time, one line per value of one numeric axis.

One page per numeric axis (:func:`~.along.numeric_axes`, at most :data:`~.along.MAX_AXIS_PAGES`):
a row per model (S above F), a column per quantity, one line per value of the axis coloured
by a colour map over the values (the colour bar names them).  The other axes are held at
their nominal value (:func:`~.context.is_nominal`) when the study has it, else at their first
value (:func:`overlay_cases`), so a page draws one case per value (at most :data:`MAX_LINES`) and
reads only those cases' trajectories (:meth:`~.context.ReportContext.trajectories`).  A run that did not complete ends
in a cross.
"""
from __future__ import annotations

import math
from typing import Any

from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
import numpy as np

from .. import adequacy
from ..trajectory import MODELS
from .along import MAX_AXIS_PAGES, numeric_axes
from .context import Axis, ReportContext, is_nominal
from .format import (COMMAND_STYLE, MODEL_STYLES, PAGE_SIZE, fit_title, fixed_figure, fmt_num, hashable,
                     is_number)

__all__ = ["OVERLAY_QUANTITIES", "OVERLAY_CMAP", "MAX_LINES", "fixed_keys", "overlay_cases", "fig_overlay"]

_DEG = 180.0 / math.pi

OVERLAY_QUANTITIES = (("theta", "θ [deg]", "pitch attitude θ"), ("pitch", "pitch angle [deg]", "pitch angle"),
                      ("dP", "δP [deg]", "nozzle δP"), ("dm", "δm [deg]", "stabilizer δm"))
"""(column, axis label, panel title) of each column of the page; all angles, drawn in degrees."""
OVERLAY_CMAP = "viridis"
"""Colour map over the values of the axis (low values dark)."""
LIMIT_KEYS = {"dP": "limits.dP_max_deg", "dm": "limits.dm_max_deg"}
MAX_LINES = 12
"""Values of an axis drawn at most (evenly spread over its values, both ends included): a page
reads and draws at most this many cases, however many values the axis has."""


def fixed_keys(ctx: ReportContext, axis: Axis) -> dict[str, Any]:
    """The value each *other* axis is held at: its nominal value when it has one, else its first.

    Returns
    -------
    dict of str to key
        Axis name -> key (as :attr:`Axis.keys`).
    """
    out = {}
    for name, other in ctx.axes.items():
        if name == axis.name:
            continue
        chosen = other.keys[0] if other.keys else None
        for key in other.keys:
            values = (key,) if len(other.columns) == 1 else key
            if all(is_nominal(c, v) for c, v in zip(other.columns, values)):
                chosen = key
                break
        out[name] = chosen
    return out


def overlay_cases(ctx: ReportContext, axis: Axis) -> list[tuple[Any, str]]:
    """``(key, case id)`` per value of ``axis`` with the other axes at :func:`fixed_keys`.

    The first such case of each value, in the axis's order; values no such case has are
    left out (e.g. a sample, whose other inputs differ from case to case).
    """
    fixed = fixed_keys(ctx, axis)
    others = [ctx.axes[n] for n in fixed]
    columns = ["case_id", *dict.fromkeys(c for a in (axis, *others) for c in a.columns)]
    chosen: dict[Any, str] = {}
    for row in ctx.cases[[c for c in columns if c in ctx.cases]].to_dict("records"):
        if all(o.key_of(row) == fixed[o.name] for o in others):
            chosen.setdefault(axis.key_of(row), str(row["case_id"]))
    return [(k, chosen[k]) for k in axis.keys if k in chosen]


def _statuses(ctx: ReportContext, case_ids: list[str]) -> dict[tuple[str, str], str]:
    runs = ctx.runs[ctx.runs["case_id"].isin(case_ids)]
    return {(str(c), str(m)): str(s) for c, m, s in zip(runs["case_id"].astype(object),
                                                        runs["model"].astype(object),
                                                        runs["status"].astype(object))}


def _common_limit(ctx: ReportContext, case_ids: list[str], column: str) -> float | None:
    values = {hashable(ctx.case_row(c).get(column)) for c in case_ids}
    if len(values) == 1:
        (value,) = values
        return float(value) if is_number(value) else None
    return None


def fig_overlay(ctx: ReportContext, index: int = 0) -> Figure | None:
    """Trajectories along the ``index``-th numeric axis; None without such an axis or with
    fewer than two of its values at the other axes' chosen values."""
    axes = numeric_axes(ctx)[:MAX_AXIS_PAGES]
    if index >= len(axes):
        return None
    axis = axes[index]
    drawn = [(k, cid) for k, cid in overlay_cases(ctx, axis) if is_number(k)]
    if len(drawn) < 2:
        return None
    if len(drawn) > MAX_LINES:
        drawn = [drawn[i] for i in np.unique(np.linspace(0, len(drawn) - 1, MAX_LINES).round().astype(int))]
    ids = [cid for _, cid in drawn]
    ctx.preload(ids)
    values = np.array([float(k) for k, _ in drawn])
    norm = Normalize(vmin=values.min(), vmax=values.max())
    cmap = colormaps[OVERLAY_CMAP]
    status = _statuses(ctx, ids)
    models = [m for m in MODELS if m in ctx.models]
    maneuver_axis = axis.columns[0].startswith("maneuver.")
    si = adequacy.si_tolerances(ctx.tolerances)
    tol = {c: si[c] * _DEG for c in ("theta", "pitch") if c in si}  # [deg]

    # fixed margins (a layout engine measures every tick label again and again): two title
    # lines, the legend row below, the colour bar at the right
    fig = fixed_figure(PAGE_SIZE, title_lines=2, legend=True, left=0.05, right=0.89, wspace=0.3, hspace=0.3)
    grid = np.atleast_2d(fig.subplots(len(models), len(OVERLAY_QUANTITIES), squeeze=False, sharex=True))
    box = fig.subplotpars
    for r, model in enumerate(models):
        for c, (col, ylabel, what) in enumerate(OVERLAY_QUANTITIES):
            ax = grid[r, c]
            ax.set_title(f"{what}, {model} model")
            ax.set_ylabel(ylabel)
            if r == len(models) - 1:
                ax.set_xlabel("t [s]")
            for n, ((key, cid), value) in enumerate(zip(drawn, values)):
                traj = ctx.trajectories(cid)
                g = traj[traj["model"].astype(object) == model] if "model" in traj else traj.iloc[0:0]
                if not len(g) or col not in g:
                    continue
                t = g["t"].to_numpy(dtype=float)
                y = g[col].to_numpy(dtype=float) * _DEG
                color = cmap(norm(value))
                ax.plot(t, y, color=color, lw=1.4, ls=MODEL_STYLES[model]["ls"], label=f"{axis.describe(key)}")
                if status.get((cid, model), "completed") != "completed" and len(t):
                    ax.plot(t[-1:], y[-1:], "x", color=color, ms=8, mew=2)
                if col == "theta" and "theta_ref" in g and (maneuver_axis or n == 0):
                    ax.plot(t, g["theta_ref"].to_numpy(dtype=float) * _DEG,
                            **{**COMMAND_STYLE, "color": color if maneuver_axis else "k", "lw": 1.0})
            if col in tol:  # a held channel is round-off around a constant: span two tolerances
                lo, hi = ax.get_ylim()
                if hi - lo < 2.0 * tol[col]:
                    mid = 0.5 * (lo + hi)
                    ax.set_ylim(mid - tol[col], mid + tol[col])
                ax.ticklabel_format(axis="y", useOffset=False, style="plain")
            limit = _common_limit(ctx, ids, LIMIT_KEYS[col]) if col in LIMIT_KEYS else None
            if limit is not None:
                for s in (1, -1):
                    ax.axhline(s * limit, color="#b22222", lw=1.0, ls="-.")
    cax = fig.add_axes((0.915, box.bottom, 0.012, box.top - box.bottom))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax)
    bar.set_label(axis.title)
    if len(values) <= 15:
        bar.set_ticks(values, labels=[axis.labels[axis.keys.index(k)] for k, _ in drawn])
    fixed = fixed_keys(ctx, axis)
    held = "; ".join(ctx.axes[n].describe(k) for n, k in fixed.items()) or "nothing else varies"
    handles = [Line2D([], [], color="0.3", ls=MODEL_STYLES[m]["ls"], label=f"{m} model") for m in models]
    handles += [Line2D([], [], label="θ_ref", **COMMAND_STYLE),
                Line2D([], [], color="#b22222", ls="-.", label="actuator limit"),
                Line2D([], [], ls="", marker="x", color="0.3", label="run ended early")]
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(fit_title(fig, f"Trajectories along {axis.label}: θ, pitch, δP and δm of S and F, "
                                f"one line per value ({len(drawn)} of {len(axis.keys)}, "
                                f"{fmt_num(values.min())} to {fmt_num(values.max())})\n"
                                f"the other axes held at: {held}"), y=1.0 - 0.12 / PAGE_SIZE[1], va="top")
    return fig
