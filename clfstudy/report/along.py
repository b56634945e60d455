"""The ``along_axis_<k>`` pages: the checks and the closed-loop spectra along one numeric axis.

One page per numeric axis (at most :data:`MAX_AXIS_PAGES`, the maps' axes first): on the
left each check's pass fraction at every value of the axis (aggregated over the other
axes), on the right the real parts of the eigenvalues of the frozen closed loop A_cl of S and
of F at T3's compared times (the largest one is the speed mode; T3 and T4 judge these).  A check that passes in every pair of the study is
named "did not discriminate here": its passes say nothing about this study.
"""
from __future__ import annotations

from typing import Any

from matplotlib import colors as mcolors
from matplotlib.figure import Figure
import numpy as np
import pandas as pd

from .. import adequacy
from ..trajectory import MODELS
from .context import ReportContext
from .format import (input_label, MODEL_COLORS, figure, flag_value, fmt_num, PAGE_SIZE, note,
                     hashable, is_number, unit_label, non_discriminating, RC,
                     LABEL_LINE_IN, TICK_LINE_IN, TICK_PAD_IN, TITLE_IN,
                     grid_margins, text_width_in)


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


def axis_page(ctx: ReportContext, index: int) -> tuple[Any, str, np.ndarray] | None:
    """``(axis, its column, the axis value of every pair)`` of the ``index``-th numeric axis
    page (NaN where a pair has no number); None without pairs or without such an axis."""
    if not ctx.has_pairs:
        return None
    axes = numeric_axes(ctx)[:MAX_AXIS_PAGES]
    if index >= len(axes):
        return None
    axis = axes[index]
    col = axis.columns[0]
    x = np.array([float(v) if is_number(v) else np.nan for v in ctx.pairs[col].map(hashable)])
    return axis, col, x


N_EIG = 6
"""Eigenvalues of A_cl per compared time (the six states)."""


def _spectra(cell: Any, k: int = N_EIG) -> np.ndarray:
    """A stored list of per-time eigenvalue lists -> array (n_times, k)."""
    if cell is None or (isinstance(cell, float) and np.isnan(cell)):
        return np.empty((0, k))
    rows = [np.asarray(r, dtype=float) for r in cell]
    rows = [r for r in rows if r.shape == (k,)]
    return np.stack(rows) if rows else np.empty((0, k))


def _pass_fractions(p: pd.DataFrame, x: np.ndarray, values: np.ndarray, flags: list[str]) -> dict:
    out = {}
    for flag in flags:
        f = flag_value(p, flag).to_numpy()
        out[flag] = np.array([f[x == v].mean() if (x == v).any() else np.nan for v in values])
    return out


def _eigen_panel(ax, p: pd.DataFrame, x: np.ndarray, values: np.ndarray, model: str,
                 label: str) -> None:
    spectra = [_spectra(c) for c in p.get(f"T3_eig_re_{model}", pd.Series([None] * len(p)))]
    med = np.full((len(values), N_EIG), np.nan)
    lo = np.full((len(values), N_EIG), np.nan)
    hi = np.full((len(values), N_EIG), np.nan)
    for i, v in enumerate(values):
        chunks = [s for s, xv in zip(spectra, x) if xv == v and len(s)]
        if not chunks:
            continue
        block = np.concatenate(chunks)  # (pairs x compared times, 6)
        med[i] = np.median(block, axis=0)
        lo[i], hi[i] = np.quantile(block, EIG_QUANTILES, axis=0)
    color = MODEL_COLORS[model]
    if not np.isfinite(med).any():
        note(ax, f"no compared time: no closed-loop spectrum of the {model} model")
    top = N_EIG - 1
    for k in range(N_EIG):
        ax.fill_between(values, np.clip(lo[:, k], *EIG_YLIM), np.clip(hi[:, k], *EIG_YLIM),
                        color=color, alpha=0.12, lw=0)
        ax.plot(values, np.clip(med[:, k], *EIG_YLIM), color=color, marker=".",
                lw=2.0 if k == top else 1.2, ls="-" if k == top else "--",
                label="largest (the speed mode)" if k == top else ("the other five" if k == 0 else None))
    ax.axhspan(-adequacy.ETA, adequacy.ETA, color="0.6", alpha=0.3, lw=0)
    ax.axhline(0.0, color="#b22222", lw=1.0)
    ax.set_ylim(*EIG_YLIM)
    # ticks at the study's values (at most MAX_TICKS): the locator's would crowd a narrow range
    step = max(1, int(np.ceil(len(values) / MAX_TICKS)))
    ax.set_xticks(values[::step], [fmt_num(v) for v in values[::step]],
                  rotation=45 if len(values) > 12 else 0)
    ax.set_xlabel(label)
    ax.set_ylabel("Re λ of A_cl [1/s]")
    ax.set_title(f"{model} model: Re λ of A_cl at T3's compared times\n"
                 f"(median, {int(EIG_QUANTILES[0] * 100)}-{int(EIG_QUANTILES[1] * 100)} % band)")
    ax.legend(loc="best")  # the bands can reach any corner


def fig_along_axis(ctx: ReportContext, index: int = 0) -> Figure | None:
    """Pass fraction of each check, and the closed-loop eigenvalues of S and F, along one axis."""
    page = axis_page(ctx, index)
    if page is None:
        return None
    axis, col, x = page
    p = ctx.pairs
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
                       interpolation="none")  # the cells as they are: a tiny image in a PDF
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
                 f"{', '.join(ctx.channels)}), and the closed-loop spectra A_cl",
                 y=1.0 - 0.08 / PAGE_SIZE[1], va="top")
    return fig
