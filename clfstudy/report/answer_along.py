"""The ``answer_along_<k>`` pages: the design question along one numeric axis.

Per value of the axis (aggregated over the other axes): the share of cases where S and where F
track with the Jaccard overlap of the two tracking sets, the share of each verdict class, and
the two figures behind a lost track, the speed's zero-dynamics eigenvalue (``zero_dynamics_max``)
and the time tracking is lost (``t_lost``), for both models.
"""
from __future__ import annotations

from matplotlib.figure import Figure
import numpy as np
import pandas as pd

from ..trajectory import MODELS
from .along import axis_page
from .context import ReportContext
from .format import MODEL_COLORS, PAGE_SIZE, fmt_num, hashable, input_label, is_number, unit_label
from .verdictmap import OTHER_COLOR, VERDICT_COLORS
from .verdicts import VERDICT_ORDER, jaccard

__all__ = ["along_values", "fig_answer_along"]

LINE_STYLES = {"simplified": "o-", "full": "s--"}
"""S solid with filled dots, F dashed with open squares: equal values stay visible."""


def along_values(pairs: pd.DataFrame, column: str) -> pd.DataFrame:
    """Per value of ``column``: tracking shares of S and F, their Jaccard overlap, the pairs.

    Returns
    -------
    pandas.DataFrame
        Columns ``value``, ``n``, ``track_simplified``, ``track_full`` (fractions), ``jaccard``
        (NaN where neither model tracks), sorted by value.
    """
    x = np.array([float(v) if is_number(v) else np.nan for v in pairs[column].map(hashable)])
    rows = []
    for value in sorted({v for v in x if np.isfinite(v)}):
        sub = pairs[x == value]
        j, n_s, n_f = jaccard(sub)
        rows.append((value, len(sub), n_s / len(sub), n_f / len(sub), j))
    return pd.DataFrame(rows, columns=["value", "n", "track_simplified", "track_full", "jaccard"])


def _quantiles(pairs: pd.DataFrame, x: np.ndarray, values: np.ndarray, column: str) -> np.ndarray:
    """(3, n_values): min, median, max of ``column`` at each value (NaN where none is known)."""
    data = pd.to_numeric(pairs[column], errors="coerce").to_numpy(dtype=float) if column in pairs \
        else np.full(len(pairs), np.nan)
    out = np.full((3, len(values)), np.nan)
    for i, v in enumerate(values):
        known = data[(x == v) & np.isfinite(data)]
        if known.size:
            out[:, i] = (known.min(), np.median(known), known.max())
    return out


def fig_answer_along(ctx: ReportContext, index: int = 0) -> Figure | None:
    """Tracking sets, verdict shares, zero dynamics and loss times along one numeric axis."""
    page = axis_page(ctx, index) if ctx.has_pairs and "verdict" in ctx.pairs else None
    if page is None:
        return None
    axis, col, x = page
    p = ctx.pairs
    table = along_values(p, col)
    values = table["value"].to_numpy()
    label = f"{input_label(col)} [{unit_label(col)}]"
    overall, n_s, n_f = jaccard(p)

    fig = Figure(figsize=PAGE_SIZE, layout="constrained")
    axs = fig.subplots(2, 2)
    ax = axs[0, 0]
    for model in MODELS:
        ax.plot(values, table[f"track_{model}"], LINE_STYLES[model], color=MODEL_COLORS[model], label=f"{model} tracks",
                mfc="none" if model == "full" else None, ms=8 if model == "full" else 5)
    ax.plot(values, table["jaccard"], "s--", color="k", label="Jaccard overlap of the tracking sets")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(label)
    ax.set_ylabel("fraction [-]")
    ax.set_title(f"tracking sets: S {n_s}, F {n_f} cases; overall Jaccard {fmt_num(overall, 3)}")
    ax.legend(loc="best", fontsize=8)

    ax = axs[0, 1]
    verdicts = p["verdict"].astype(object).astype(str).to_numpy()
    classes = [v for v in VERDICT_ORDER if v in set(verdicts)] + sorted(set(verdicts) - set(VERDICT_ORDER))
    positions = np.arange(len(values))
    bottom = np.zeros(len(values))
    for cls in classes:
        share = np.array([np.mean(verdicts[x == v] == cls) for v in values])
        ax.bar(positions, share, bottom=bottom, color=VERDICT_COLORS.get(cls, OTHER_COLOR), edgecolor="0.3",
               linewidth=0.4, label=cls)
        bottom += share
    step = max(1, int(np.ceil(len(values) / 12)))
    ax.set_xticks(positions[::step])
    ax.set_xticklabels([fmt_num(v) for v in values[::step]], rotation=45 if len(values) > 8 else 0)
    ax.set_xlabel(label)
    ax.set_ylabel("share of pairs [-]")
    ax.set_title("verdict classes per value")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)

    for ax, figure_name, ylabel in ((axs[1, 0], "zero_dynamics_max", "max λ_zd [1/s]"),
                                    (axs[1, 1], "t_lost", "t_lost [s]")):
        drawn = False
        for model in MODELS:
            q = _quantiles(p, x, values, f"{figure_name}_{model}")
            if np.isfinite(q[1]).any():
                drawn = True
                ax.fill_between(values, q[0], q[2], color=MODEL_COLORS[model], alpha=0.2, lw=0)
                ax.plot(values, q[1], LINE_STYLES[model], color=MODEL_COLORS[model],
                        label=f"{model} (median, min-max)", mfc="none" if model == "full" else None,
                        ms=8 if model == "full" else 5)
        ax.set_xlabel(label)
        ax.set_ylabel(ylabel)
        ax.set_xlim(*axs[0, 0].get_xlim())
        if figure_name == "t_lost":
            ax.set_title("time tracking is lost (none drawn where every run tracks)")
        else:
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_title("speed's zero-dynamics eigenvalue on the tracking manifold (> 0: unstable)")
        if drawn:
            ax.legend(loc="best", fontsize=8)
        else:
            ax.text(0.5, 0.5, "no value in any pair", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"Does the design hold along {axis.label}? S and F tracking, verdicts, zero dynamics")
    return fig
