"""Study-wide figures: ``distributions`` (histograms of B1..B4) and ``topology`` (T3, T4).

Both need pairs (None in a single-model study).  The histograms are on log scales with
the pass limits; the topology page plots the T4 exponents of S against F, and the T3
agreement of the eigenvalue sign counts per case and Jacobian time.
"""
from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd
from matplotlib import colors as mcolors
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import LogFormatter, MaxNLocator

from .. import adequacy
from ..trajectory import MODELS
from .context import ReportContext
from .style import MISSING_COLOR, MODEL_COLORS, NEUTRAL_COLOR, PAGE_SIZE, _figure, _fixed_figure, _note
from .values import LIMITS, _b3_max, _column, _finite, _flag, _hashable, _num


HIST_FLOOR = 1e-6
"""Histogram values below this (identical runs) are counted, not drawn [-]."""
HIST_BINS = 30

_DISTRIBUTIONS = (
    ("B1", "B1 = max over verdict channels of max_t |ΔX|/tol [tolerance units]"),
    ("B2", "B2 = tolerance-weighted RMS of ΔX [tolerance units]"),
    ("B3", "B3 = max over verdict channels of Theil's U [-]"),
    ("B4", "B4 = Fréchet distance, scaled (θ, pitch) plane [tolerance units]"),
)


class _PlainLogFormatter(LogFormatter):
    """Log-axis labels as plain numbers (``0.6``, ``2``, ``1e-05``), no mathtext."""

    def _num_to_string(self, x, vmin, vmax):  # noqa: ARG002 - matplotlib's hook
        return _num(x, 3)


def fig_distributions(ctx: ReportContext) -> Figure | None:
    """Histograms of B1..B4 over the study with the pass limits."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = _fixed_figure(PAGE_SIZE, title_lines=1, left=0.06, wspace=0.2, hspace=0.3, bottom_in=0.6)
    axs = fig.subplots(2, 2)
    for ax, (name, label) in zip(axs.flat, _DISTRIBUTIONS):
        values = _b3_max(p, ctx.channels) if name == "B3" else _column(p, name)
        finite = values[np.isfinite(values)]
        limit = LIMITS[name]
        ax.set_xlabel(label)
        ax.set_ylabel("pairs [count]")
        if not finite.size:
            _note(ax, f"no finite {name} (no pair has two usable runs)")
            continue
        # Pairs with S = F (e.g. CY_dm = 0) would stretch the log axis over decades of
        # nothing: they are counted in the legend instead.
        shown = finite[finite >= HIST_FLOOR]
        lo = min(shown.min() if shown.size else limit, limit) / 1.5
        hi = max(shown.max() if shown.size else limit, limit) * 1.5
        bins = np.logspace(math.log10(lo), math.log10(hi), HIST_BINS + 1)
        counts, _, _ = ax.hist(shown, bins=bins, color=NEUTRAL_COLOR, edgecolor="w", linewidth=0.5)
        ax.set_ylim(0, max(1.0, float(np.max(counts, initial=0.0))) * 1.35)  # room for the legend
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(_PlainLogFormatter())
        ax.xaxis.set_minor_formatter(_PlainLogFormatter(labelOnlyBase=False, minor_thresholds=(1.2, 0.4)))
        n_pass = int((finite <= limit).sum())
        ax.axvline(limit, color="#b22222", ls="--", lw=1.6,
                   label=f"pass limit {_num(limit)}: {n_pass} of {len(finite)} pass")
        tiny = int((finite < HIST_FLOOR).sum())
        if tiny:
            ax.plot([], [], " ", label=f"{tiny} below {HIST_FLOOR:.0e} (S = F), not shown")
        missing = len(values) - len(finite)
        if missing:
            ax.plot([], [], " ", label=f"{missing} without a value (NaN)")
        ax.legend(loc="best")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(name)
    fig.suptitle(f"Distributions of the bounded-difference metrics over {len(p)} pair{'s' * (len(p) != 1)} "
                 f"(verdict channels: {', '.join(ctx.channels)})", y=1.0 - 0.12 / PAGE_SIZE[1], va="top")
    return fig


# --------------------------------------------------------------------------- topology
def _signature(text: Any) -> np.ndarray:
    """``"4,0,1;nan;..."`` -> array (n_times, 3) of (stable, centre, unstable), NaN rows."""
    text = _hashable(text)
    if not isinstance(text, str) or not text.strip():
        return np.empty((0, 3))
    rows = []
    for part in text.split(";"):
        try:
            vals = [float(v) for v in part.split(",")]
            rows.append(vals if len(vals) == 3 else [np.nan] * 3)
        except ValueError:
            rows.append([np.nan] * 3)
    return np.asarray(rows, dtype=float)


def fig_topology(ctx: ReportContext) -> Figure | None:
    """T4 FTLE of S against F (sign quadrants), T3 agreement per case and time, unstable counts."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = _figure(PAGE_SIZE)
    gs = fig.add_gridspec(2, 2, height_ratios=[1.25, 1.0])
    ax4, axb, axh = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, :])

    # T4
    fs, ff = _column(p, "T4_ftle_simplified"), _column(p, "T4_ftle_full")
    ok = np.isfinite(fs) & np.isfinite(ff)
    ax4.set_xlabel("largest FTLE, simplified model [1/s]")
    ax4.set_ylabel("largest FTLE, full model [1/s]")
    ax4.set_title(f"T4: same sign of the FTLE — {int(_flag(p, 'T4_pass').sum())} of {len(p)} pass")
    if ok.any():
        lim = 1.15 * max(np.abs(fs[ok]).max(), np.abs(ff[ok]).max(), 1e-6)
        for (x0, y0), same in (((0, 0), True), ((-lim, -lim), True), ((-lim, 0), False), ((0, -lim), False)):
            ax4.add_patch(Rectangle((x0, y0), lim, lim, color="#4daf4a" if same else "#d62728",
                                    alpha=0.12, lw=0, zorder=0))
        ax4.axhline(0, color="0.3", lw=0.8)
        ax4.axvline(0, color="0.3", lw=0.8)
        ax4.plot([-lim, lim], [-lim, lim], color="0.5", ls=":", lw=1)
        passed = _flag(p, "T4_pass").to_numpy()
        ax4.scatter(fs[ok & passed], ff[ok & passed], s=30, color="k", label="T4 passes")
        ax4.scatter(fs[ok & ~passed], ff[ok & ~passed], s=40, marker="X", color="#d62728",
                    label="T4 fails")
        ax4.set_xlim(-lim, lim)
        ax4.set_ylim(-lim, lim)
        ax4.set_aspect("equal", adjustable="box")
        if (~ok).any():
            ax4.plot([], [], " ", label=f"{int((~ok).sum())} pairs without FTLE (run failed)")
        ax4.text(0.03, 0.03, "same sign", transform=ax4.transAxes, ha="left", va="bottom",
                 fontsize=9, color="#2e7d32")
        ax4.text(0.03, 0.97, "opposite sign", transform=ax4.transAxes, ha="left", va="top",
                 fontsize=9, color="#b22222")
        ax4.legend(loc="lower right")
    else:
        _note(ax4, "no pair with finite FTLEs")

    # T3
    sig = {m: [_signature(v) for v in p.get(f"T3_signature_{m}", pd.Series([""] * len(p)))]
           for m in MODELS}
    n_times = max([len(s) for m in MODELS for s in sig[m]] or [0])
    t_ends = _finite(p.get("simulation.t_end", pd.Series(dtype=float)))
    if n_times and t_ends.size and np.allclose(t_ends, t_ends[0]) and n_times >= adequacy.MIN_JACOBIAN_TIMES:
        times = adequacy.jacobian_times(float(t_ends[0]), n=n_times)
        tick = [f"{t:.3g}" for t in times]
        tlabel = "Jacobian time [s]"
    else:
        tick = [str(k) for k in range(n_times)]
        tlabel = "Jacobian sample k [-] (times differ between cases)"
    if not n_times:
        _note(axb, "no T3 signatures stored")
        _note(axh, "no T3 signatures stored")
        axb.set_axis_off()
        axh.set_axis_off()
    else:
        agree = np.full((n_times, len(p)), 2.0)  # 0 agree, 1 differ, 2 missing
        unstable = {m: np.full((len(p), n_times), np.nan) for m in MODELS}
        for j in range(len(p)):
            a, b = sig[MODELS[0]][j], sig[MODELS[1]][j]
            for m, s in ((MODELS[0], a), (MODELS[1], b)):
                unstable[m][j, : len(s)] = s[:, 2]
            k = min(len(a), len(b))
            for i in range(k):
                if np.isfinite(a[i]).all() and np.isfinite(b[i]).all():
                    agree[i, j] = 0.0 if np.array_equal(a[i], b[i]) else 1.0
        cmap = mcolors.ListedColormap(["#4daf4a", "#d62728", MISSING_COLOR])
        axh.imshow(agree, aspect="auto", cmap=cmap, vmin=-0.5, vmax=2.5, interpolation="nearest",
                   origin="lower")
        axh.grid(False)
        axh.set_yticks(range(n_times))
        axh.set_yticklabels(tick)
        axh.set_ylabel(tlabel)
        ids = p["case_id"].astype(str).tolist()
        if len(ids) <= 30:
            axh.set_xticks(range(len(ids)))
            axh.set_xticklabels([i[:8] for i in ids], rotation=45, ha="right")
            axh.set_xlabel("case (id, first 8 digits; case order)")
        else:
            axh.set_xlabel("case number [-] (case order)")
        n3 = int(_flag(p, "T3_pass").sum())
        axh.set_title(f"T3: eigenvalue sign counts of S and F agree at each Jacobian time — "
                      f"{n3} of {len(p)} pairs pass")
        axh.legend(handles=[Patch(fc="#4daf4a", label="same counts"),
                            Patch(fc="#d62728", label="different counts"),
                            Patch(fc=MISSING_COLOR, label="no value (run stopped / non-finite)")],
                   loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        width = 0.4
        x = np.arange(n_times)
        for off, m in ((-width / 2, MODELS[0]), (width / 2, MODELS[1])):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(unstable[m], axis=0)
            axb.bar(x + off, np.nan_to_num(mean), width=width, color=MODEL_COLORS[m], label=f"{m} model")
        axb.set_xticks(x)
        axb.set_xticklabels(tick, rotation=45 if n_times > 8 else 0)
        axb.set_xlabel(tlabel)
        axb.set_ylabel(f"eigenvalues with Re > {adequacy.ETA:g} 1/s [count]")
        axb.set_title("T3: unstable eigenvalues, mean over the pairs")
        axb.legend(loc="upper right")
    fig.suptitle("Topological equivalence: finite-time Lyapunov exponents (T4) and local "
                 "stability structure (T3)")
    return fig
