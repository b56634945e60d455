"""Monte Carlo over turbulence seeds: ``seed_envelopes`` and ``seed_pass``.

Both apply when the study varies ``atmosphere.turbulence.seed`` (a ``seeds`` axis or a
grid of seeds).  The cases are grouped by every *other* input that varies (e.g. the
intensity); within a group the seeds are the Monte Carlo samples.

* ``seed_envelopes`` — per group in turbulence (the first :data:`MAX_GROUPS`; in still air
  every seed gives the same run) and model, the 5 / 50 / 95 % percentiles over the seeds,
  at each output time, of e_theta, e_pitch, alpha and dP (a run that ended early counts
  while it lasts; the panel says how many runs reach the end).
* ``seed_pass`` — per group: the fraction of seeds for which each model is tracking
  (:func:`~clfstudy.report.outcome_map.run_outcomes`) and the fraction of adequate pairs,
  with 95 % Wilson score intervals.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..trajectory import MODELS
from .axes import axis_codes
from .context import ReportContext
from .outcome_map import run_outcomes
from .style import CASE_PAGE_SIZE, MODEL_COLORS, PAGE_SIZE, figure, note
from .values import flag_value, hashable, input_label, value_text

SEED_COLUMN = "atmosphere.turbulence.seed"
PERCENTILES = (5.0, 50.0, 95.0)
"""The envelope: lower, middle, upper percentile over the seeds [%]."""
WILSON_Z = 1.959963984540054
"""Normal quantile of the 95 % Wilson score interval."""
MAX_GROUPS = 3
"""Groups in turbulence drawn on the envelope page (rows); the pass page shows every group."""
ENVELOPE_QUANTITIES = (("e_theta", "e_theta = θ - θ_ref [deg]"), ("e_pitch", "e_pitch = pitch - pitch_ref [deg]"),
                       ("alpha", "α [deg]"), ("dP", "δP [deg]"))


def wilson_interval(k: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (0..1; (nan, nan) for n = 0)."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _turbulent(ctx: ReportContext, case_ids: list[str]) -> bool:
    """Whether the seed matters in these cases (some turbulence intensity or sigma)."""
    rows = ctx.cases[ctx.cases["case_id"].isin(case_ids)]
    intensity = rows.get("atmosphere.turbulence.intensity")
    sigmas = [rows[c] for c in ("atmosphere.turbulence.sigma_u", "atmosphere.turbulence.sigma_w") if c in rows]
    if intensity is not None and (intensity.astype(object) != "none").any():
        return True
    return any((pd.to_numeric(s, errors="coerce").fillna(0.0) > 0).any() for s in sigmas)


def seed_groups(ctx: ReportContext) -> list[tuple[str, list[str]]] | None:
    """``[(group label, case ids)]`` over the other varying inputs; None without a seed axis."""
    cases = ctx.cases
    if SEED_COLUMN not in cases or len(set(axis_codes(cases[SEED_COLUMN]).tolist())) < 2:
        return None
    others = [c for a in ctx.axes.values() for c in a.columns if c != SEED_COLUMN and c in cases]
    others = [c for c in dict.fromkeys(others) if len(set(axis_codes(cases[c]).tolist())) > 1]
    if not others:
        return [("all cases", cases["case_id"].astype(str).tolist())]
    groups: dict[Any, list[str]] = {}
    labels: dict[Any, str] = {}
    for _, row in cases.iterrows():
        key = tuple(hashable(row[c]) for c in others)
        groups.setdefault(key, []).append(str(row["case_id"]))
        labels[key] = ", ".join(f"{input_label(c).split('.')[-1]} {value_text(c, row[c])}" for c in others)
    return [(labels[k], ids) for k, ids in groups.items()]


def _envelope(frame: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Time, percentiles (3, n_t) of ``column`` over the runs in ``frame``, runs, runs reaching the end."""
    pivot = frame.pivot_table(index="t", columns="case_id", values=column, aggfunc="first", dropna=False)
    values = pivot.to_numpy(dtype=float)
    t = pivot.index.to_numpy(dtype=float)
    with np.errstate(all="ignore"):
        pct = np.nanpercentile(values, PERCENTILES, axis=1) if values.size else np.empty((3, 0))
    n_end = int(np.isfinite(values[-1]).sum()) if values.size else 0
    return t, pct, values.shape[1], n_end


def fig_seed_envelopes(ctx: ReportContext) -> Figure | None:
    """5 / 50 / 95 % envelopes over the seeds, per group and model."""
    groups = seed_groups(ctx)
    if groups is None:
        return None
    groups = [g for g in groups if _turbulent(ctx, g[1])]  # in still air every seed gives the same run
    if not groups:
        return None
    shown = groups[:MAX_GROUPS]
    ids = [cid for _, g in shown for cid in g]
    frame = ctx.results.trajectories(case_id=ids, columns=["t"] + [q for q, _ in ENVELOPE_QUANTITIES])
    frame = frame.assign(model=frame["model"].astype(object), case_id=frame["case_id"].astype(object))
    rows = len(shown)
    fig = figure((CASE_PAGE_SIZE[0], max(PAGE_SIZE[1], 3.0 * rows + 1.2)))
    axs = np.atleast_2d(fig.subplots(rows, len(ENVELOPE_QUANTITIES), squeeze=False))
    for r, (label, case_ids) in enumerate(shown):
        sub = frame[frame["case_id"].isin(case_ids)]
        for c, (quantity, ylabel) in enumerate(ENVELOPE_QUANTITIES):
            ax = axs[r, c]
            counts = []
            for model in MODELS:
                runs = sub[sub["model"] == model]
                if runs.empty:
                    continue
                t, pct, n_runs, n_end = _envelope(runs, quantity)
                pct = np.degrees(pct)
                color = MODEL_COLORS[model]
                ax.fill_between(t, pct[0], pct[2], color=color, alpha=0.22, lw=0,
                                label=f"{model} 5–95 %")
                ax.plot(t, pct[1], color=color, lw=1.6, ls="-" if model == "simplified" else "--",
                        label=f"{model} median")
                counts.append(f"{model[0].upper()} {n_end}/{n_runs}")
            if not counts:
                note(ax, "no trajectories")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{label}\nruns reaching t_end: {', '.join(counts)}", fontsize=9.5)
            if r == 0 and c == 0:
                ax.legend(loc="best", fontsize=9)
    n_seeds = max(len(g) for _, g in groups)
    more = (f" (first {MAX_GROUPS} of {len(groups)} groups in turbulence; all on the seed_pass page)"
            if len(groups) > MAX_GROUPS else "")
    fig.suptitle(f"{ctx.name}: percentiles over {n_seeds} turbulence seeds per group, "
                 f"per model{more}; shaded 5–95 %, line the median")
    return fig


def pass_fractions(ctx: ReportContext) -> pd.DataFrame | None:
    """Per group: tracking fractions per model and the adequate fraction, with Wilson intervals.

    Returns
    -------
    pandas.DataFrame or None
        Columns ``group``, ``what`` (``tracking (<model>)`` or ``adequate pair``), ``k``, ``n``,
        ``fraction``, ``low``, ``high``; None without a seed axis.
    """
    groups = seed_groups(ctx)
    if groups is None:
        return None
    outcomes = run_outcomes(ctx)
    rows = []
    for label, ids in groups:
        chosen = outcomes[outcomes["case_id"].isin(ids)]
        for model in MODELS:
            runs = chosen[chosen["model"] == model]
            if len(runs):
                k, n = int((runs["outcome"] == "tracking").sum()), len(runs)
                rows.append((label, f"tracking ({model})", k, n))
        if ctx.has_pairs:
            pairs = ctx.pairs[ctx.pairs["case_id"].isin(ids)]
            if len(pairs):
                rows.append((label, "adequate pair", int(flag_value(pairs, "adequate").sum()), len(pairs)))
    out = pd.DataFrame(rows, columns=["group", "what", "k", "n"])
    bounds = [wilson_interval(k, n) for k, n in zip(out["k"], out["n"])]
    out["fraction"] = out["k"] / out["n"]
    out["low"] = [b[0] for b in bounds]
    out["high"] = [b[1] for b in bounds]
    return out


_PASS_COLORS = {"tracking (simplified)": MODEL_COLORS["simplified"], "tracking (full)": MODEL_COLORS["full"],
                "adequate pair": "#5a6b7b"}


def fig_seed_pass(ctx: ReportContext) -> Figure | None:
    """Pass fractions over the seeds per group, with 95 % Wilson intervals."""
    table = pass_fractions(ctx)
    if table is None or table.empty:
        return None
    groups = list(dict.fromkeys(table["group"]))
    whats = list(dict.fromkeys(table["what"]))
    fig = figure((PAGE_SIZE[0], max(5.0, 0.9 + 0.55 * len(groups) * len(whats) / 2)))
    ax = fig.add_subplot()
    height = 0.8 / len(whats)
    for j, what in enumerate(whats):
        sub = table[table["what"] == what].set_index("group").reindex(groups)
        y = np.arange(len(groups)) + (j - (len(whats) - 1) / 2) * height
        frac = sub["fraction"].to_numpy(dtype=float)
        err = np.clip(np.vstack([frac - sub["low"].to_numpy(dtype=float),
                                 sub["high"].to_numpy(dtype=float) - frac]), 0.0, None)
        ax.barh(y, frac, height=height * 0.9, color=_PASS_COLORS.get(what, "0.5"), label=what,
                xerr=err, error_kw={"ecolor": "k", "capsize": 3, "lw": 1.0})
        for yi, (k, n, lo, hi) in zip(y, sub[["k", "n", "low", "high"]].itertuples(index=False)):
            if isinstance(n, (int, np.integer, float)) and n == n:
                ax.text(1.02, yi, f"{int(k)}/{int(n)}  [{lo:.2f}, {hi:.2f}]", va="center", fontsize=9,
                        transform=ax.get_yaxis_transform())
    ax.set_yticks(np.arange(len(groups)), groups)
    ax.invert_yaxis()
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("fraction of seeds [-]; bars 95 % Wilson score interval")
    ax.legend(loc="lower right", fontsize=9)
    fig.suptitle(f"{ctx.name}: tracking and adequacy over the turbulence seeds "
                 f"(k/n [95 % Wilson interval])")
    return fig
