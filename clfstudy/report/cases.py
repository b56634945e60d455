"""The case pages: S against F over time for one case, and the seed Monte Carlo pages.

A ``case_<role>`` page (:func:`fig_case`) has twelve panels: the tracked and other states, the
actuators with their limits shaded, the tracking errors and the Lyapunov function on log
scales, two phase plots, and a block of the runs' statuses and the pair's metrics and verdict;
a fourth row shows the thrust P(t) of a scheduled thrust and the wind of a gust or turbulence,
and every time panel marks the thrust steps, the gust window and the first limit onset
(:mod:`.casemarks`).

The Monte Carlo pages over turbulence seeds, ``seed_envelopes`` and ``seed_pass``, apply when
the study varies ``atmosphere.turbulence.seed`` (a ``seeds`` axis or a grid of seeds). The
cases are grouped by every *other* input that varies (e.g. the intensity); within a group the
seeds are the Monte Carlo samples.

* ``seed_envelopes`` — per group in turbulence (the first :data:`MAX_GROUPS`; in still air
  every seed gives the same run) and model, the 5 / 50 / 95 % percentiles over the seeds,
  at each output time, of e_theta, e_pitch, alpha and dP (a run that ended early counts
  while it lasts; the panel says how many runs reach the end).
* ``seed_pass`` — per group: the fraction of seeds for which each model is tracking
  (:func:`~clfstudy.report.maps.run_outcomes`) and the fraction of adequate pairs,
  with exact (Clopper-Pearson) 95 % intervals.
"""
from __future__ import annotations

import math
from typing import Mapping, Any

from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, NullFormatter
import numpy as np
import pandas as pd

from .. import adequacy
from ..trajectory import MODELS
from .context import ReportContext, ROLES, axis_codes
from .format import (MODEL_COLORS, MODEL_STYLES, COMMAND_STYLE, clip, fixed_figure,
                     note, text_block, text_page, wrap_text, FLAT_NOMINAL, b3_max, numeric_column,
                     hashable, is_number, fmt_num, truthy, adequacy_text, worst_channel, PAGE_SIZE,
                     figure, flag_value, input_label, value_text)
from .casemarks import MARKER_STYLES, alpha_a_panel, case_events, draw_markers, thrust_panel, wind_panel
from .maps import run_outcomes
from ..probability import exact_interval
from .verdicts import outcome_phrase, verdict_sentence


LOG_PANEL_DECADES = 8
"""Log-scale trajectory panels show at most this many decades below their maximum."""

_DEG = 180.0 / math.pi

_CASE_MOSAIC = [["theta", "pitch", "alpha", "v", "h"],
                ["dm", "dP", "e_theta", "e_pitch", "V_clf"],
                ["phase_e", "phase_aq", "info", "info", "info"]]
_TIME_PANELS = ("theta", "pitch", "alpha", "v", "h", "dm", "dP", "e_theta", "e_pitch", "V_clf")
EVENT_ROW_HEIGHT = 1.3
"""A case page with a thrust or wind row is this many times :data:`PAGE_SIZE`'s height."""


def _event_row(names: list[str]) -> list[str]:
    """The mosaic row of the event panels: the five columns shared out, wider panels first."""
    n, width = len(names), len(_CASE_MOSAIC[0])
    return [name for i, name in enumerate(names) for _ in range(width // n + (i < width % n))]


def _model_frames(traj: pd.DataFrame) -> dict[str, pd.DataFrame]:
    out = {}
    for model in MODELS:
        g = traj[traj["model"].astype(object) == model] if "model" in traj else traj.iloc[0:0]
        if len(g):
            g = g.copy()
            num = g.select_dtypes(include="number").columns
            g[num] = g[num].replace([np.inf, -np.inf], np.nan)
            out[model] = g
    return out


def _plot_models(ax, frames: Mapping[str, pd.DataFrame], x: str, y: str, *, xs: float = 1.0,
                 ys: float = 1.0, absolute: bool = False, start: bool = False) -> None:
    for model, g in frames.items():
        if x not in g or y not in g:
            continue
        yv = g[y].to_numpy(dtype=float) * ys
        if absolute:
            yv = np.abs(yv)
        xv = g[x].to_numpy(dtype=float) * xs
        ax.plot(xv, yv, color=MODEL_COLORS.get(model, "k"), **MODEL_STYLES.get(model, {}))
        if start and len(xv):
            ax.plot(xv[:1], yv[:1], "o", color=MODEL_COLORS.get(model, "k"), ms=6, mfc="w", mew=1.5)


def _min_span(ax, which: str, span: float) -> None:
    """Widen a linear axis to at least ``span`` around its centre; no offset notation."""
    lo, hi = ax.get_ylim() if which == "y" else ax.get_xlim()
    if np.isfinite(span) and span > 0 and hi - lo < span:
        mid = 0.5 * (lo + hi)
        (ax.set_ylim if which == "y" else ax.set_xlim)(mid - span / 2.0, mid + span / 2.0)
    ax.ticklabel_format(axis=which, useOffset=False, style="plain")


def _shade_limits(ax, limit: float, data_lo: float, data_hi: float) -> None:
    lo = min(-1.12 * limit, data_lo) if math.isfinite(data_lo) else -1.12 * limit
    hi = max(1.12 * limit, data_hi) if math.isfinite(data_hi) else 1.12 * limit
    ax.axhspan(limit, hi, color="#f3c9c9", lw=0, zorder=0)
    ax.axhspan(lo, -limit, color="#f3c9c9", lw=0, zorder=0)
    for s in (1, -1):
        ax.axhline(s * limit, color="#b22222", lw=1.0, ls="-.")
    ax.set_ylim(lo, hi)


def _log_panel(ax, frames: Mapping[str, pd.DataFrame], column: str, scale: float, *,
               tolerance: float | None = None) -> None:
    """|column| * scale of every model on a log scale, with an optional tolerance line.

    The range spans the largest value (and the tolerance) down at most
    :data:`LOG_PANEL_DECADES` decades; a model entirely below is named in a note.
    """
    peaks, floors = [], []
    for g in frames.values():
        if column in g:
            v = np.abs(g[column].to_numpy(dtype=float)) * scale
            v = v[np.isfinite(v)]
            if v.size:
                peaks.append(v.max())
                pos = v[v > 0]
                if pos.size:
                    floors.append(pos.min())
    top = max(peaks + ([tolerance] if tolerance else []), default=0.0)
    if not top > 0:
        note(ax, "identically 0 (nothing on a log scale)")
        return
    _plot_models(ax, frames, "t", column, ys=scale, absolute=True)
    ax.set_yscale("log")
    # plain labels (1e-06): the default's mathtext costs more than the rest of the panel
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}" if v < 0.01 or v >= 1e3
                                               else f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    bottom = max(min(floors, default=top), top * 10.0 ** -LOG_PANEL_DECADES)
    ax.set_ylim(bottom / 2.0, top * 3.0)
    if tolerance:
        ax.axhline(tolerance, color="0.3", ls="--", lw=1.0)
        ax.text(0.98, tolerance / 1.3, f"tolerance {fmt_num(tolerance)} deg", transform=ax.get_yaxis_transform(),
                ha="right", va="top", fontsize=9, color="0.3", in_layout=False)
    hidden = [m for m, g in frames.items() if column in g
              and not np.any(np.abs(g[column].to_numpy(dtype=float)) * scale >= bottom)]
    if hidden:
        ax.text(0.02, 0.03, f"all below {bottom:.0e}, not shown:\n{', '.join(hidden)}", transform=ax.transAxes,
                fontsize=9, color="0.3", in_layout=False)


def _case_info(ctx: ReportContext, case_id: str, role: str) -> list[str]:
    runs = ctx.runs[ctx.runs["case_id"] == case_id]
    pair = ctx.pair_row(case_id)
    width = 104  # characters across the three-panel info block
    lines = []
    also = [r for r, c in ctx.roles.items() if c == case_id and r != role]
    if also:
        lines.append("also the page of " + ", ".join(ROLES[r] for r in also if r in ROLES))
    for rec in runs.to_dict("records"):
        model, status = rec.get("model"), rec.get("status")
        t_final = hashable(rec.get("t_final"))
        text = f"{model}: {status}" + (f", t_final {fmt_num(t_final, 4)} s" if is_number(t_final) else "")
        frac = rec.get("frac_dP_limited")
        if is_number(hashable(frac)):
            text += f", dP limited {100 * float(frac):.0f} %"
        frac = rec.get("frac_dm_limited")
        if is_number(hashable(frac)):
            text += f", dm limited {100 * float(frac):.0f} % of the time"
        lines += wrap_text(text, width)
        message = str(hashable(rec.get("message")) or "").strip()  # null: no message
        if message:
            lines += wrap_text(message, width, indent="    ")
    if pair:
        b3 = b3_max(pd.DataFrame([pair]), ctx.channels)[0]
        worst = worst_channel(pair, ctx.channels)
        lines.append(f"B1 {fmt_num(pair.get('B1'), 3)}" + (f" (worst channel {worst})" if worst else "")
                     + f", B2 {fmt_num(pair.get('B2'), 3)}, B3 {fmt_num(b3, 3)} (max over verdict "
                     f"channels), B4 {fmt_num(pair.get('B4'), 3)}")
        passed = [c for c in adequacy.CHECKS if truthy(pair.get(f"{c}_pass"))]
        failed = [c for c in adequacy.CHECKS if f"{c}_pass" in pair and c not in passed]
        lines.append(f"passes: {', '.join(passed) or '-'};  fails: {', '.join(failed) or '-'}")
        lines.append(f"adequacy: {adequacy_text(pair)}")
        reason = str(hashable(pair.get("reason")) or "").strip()
        if reason:
            lines += wrap_text(f"reason: {reason}", width)
    elif ctx.has_pairs:
        lines.append("no pair row for this case")
    return clip(lines, n=12, width=width)


PAGE_ROLES = {"search_best": "the search's best case (the worst case found in the box)"}
"""Case pages drawn for a case other pages choose (not a role of :data:`ROLES`), by name."""


def _case_answer(ctx: ReportContext, case_id: str) -> str:
    """The line a case page opens with: the pair's verdict and both outcomes in words
    (:func:`verdict_sentence`), or each run's outcome in a single-model study."""
    pair = ctx.pair_row(case_id)
    if pair:
        return verdict_sentence(pair)
    runs = ctx.runs[ctx.runs["case_id"] == case_id]
    words = []
    for rec in runs.to_dict("records"):
        model = str(rec.get("model"))
        words.append(f"{model}: {outcome_phrase({f'{k}_{model}': v for k, v in rec.items()}, model)}")
    return "; ".join(words) or "no run"


def fig_case(ctx: ReportContext, role: str, case_id: str | None = None) -> Figure | None:
    """S against F over time for the case of ``role`` (:data:`ROLES`), or of ``case_id``
    (``clfstudy show``); None if no such case."""
    case_id = case_id or ctx.roles.get(role)
    if case_id is None:
        return None
    row = ctx.case_row(case_id)
    frames = _model_frames(ctx.trajectories(case_id))
    title = f"Case page: {ROLES.get(role) or PAGE_ROLES.get(role, 'the case asked for')}"
    if role == "nominal" and not ctx.nominal_exact:
        title += " (no case has all-nominal inputs: the first case)"
    answer = _case_answer(ctx, case_id)
    title = (f"{title} — case {case_id}\n{answer}\n"
             + "\n".join(wrap_text(ctx.inputs_text(case_id, sep="; "), 160)))
    if not frames:
        return text_page(title, [("no trajectory stored for this case: runs and metrics",
                                   _case_info(ctx, case_id, role))])
    events = case_events(row, ctx.runs[ctx.runs["case_id"] == case_id])
    extra = (["thrust"] if events.scheduled else []) + (["wind", "alpha_a"] if events.windy else [])
    size = (PAGE_SIZE[0], PAGE_SIZE[1] * (EVENT_ROW_HEIGHT if extra else 1.0))
    fig = fixed_figure(size, title_lines=title.count("\n") + 1, legend=True,
                        left=0.05, wspace=0.42, hspace=0.5)
    axd = fig.subplot_mosaic(_CASE_MOSAIC + ([_event_row(extra)] if extra else []))
    fig.suptitle(title, y=1.0 - 0.12 / size[1], va="top")
    text_block(axd["info"], _case_info(ctx, case_id, role), "runs and metrics")

    t_end = numeric_column(pd.DataFrame([row]), "simulation.t_end")[0] if row else np.nan
    ref = max(frames.values(), key=len)  # the longer run carries the reference further
    tol = adequacy.si_tolerances(ctx.tolerances)
    # A channel the controller holds (pitch, q) is round-off around a constant: the
    # axes span at least two tolerances so that noise does not look like a signal.
    span = {"theta": tol["theta"] * _DEG, "pitch": tol["pitch"] * _DEG, "alpha": tol["alpha"] * _DEG,
            "v": tol["v"], "h": tol["h"], "q": tol["q"] * _DEG}
    series = [("theta", "θ [deg]", _DEG), ("pitch", "pitch angle [deg]", _DEG),
              ("alpha", "α [deg]", _DEG), ("v", "v [m/s]", 1.0), ("h", "h [m]", 1.0)]
    if "theta_ref" in ref:
        axd["theta"].plot(ref["t"], ref["theta_ref"] * _DEG, **COMMAND_STYLE)
    pitch_ref = row.get("maneuver.pitch_ref_deg")
    if is_number(hashable(pitch_ref)):
        axd["pitch"].axhline(float(pitch_ref), **COMMAND_STYLE)
    for col, label, scale in series:
        ax = axd[col]
        _plot_models(ax, frames, "t", col, ys=scale)
        ax.set_ylabel(label)
        ax.set_title(label.split(" [")[0])
        _min_span(ax, "y", 2.0 * span[col])
    # The limits are shaded so that saturation is visible at a glance.
    for col, key in (("dm", "limits.dm_max_deg"), ("dP", "limits.dP_max_deg")):
        ax = axd[col]
        _plot_models(ax, frames, "t", col, ys=_DEG)
        limit = row.get(key, FLAT_NOMINAL[key])
        values = np.concatenate([g[col].to_numpy(dtype=float) * _DEG for g in frames.values()
                                 if col in g] or [np.array([np.nan])])
        finite = values[np.isfinite(values)]
        what = "stabilizer dm" if col == "dm" else "nozzle dP"
        if is_number(hashable(limit)):
            _shade_limits(ax, float(limit), finite.min() if finite.size else np.nan,
                          finite.max() if finite.size else np.nan)
            what += f" (limit ±{fmt_num(limit)} deg)"
        ax.set_ylabel(f"{col} [deg]")
        ax.set_title(what)
    for col, ch in (("e_theta", "theta"), ("e_pitch", "pitch")):
        ax = axd[col]
        _log_panel(ax, frames, col, _DEG, tolerance=tol[ch] * _DEG)
        ax.set_ylabel(f"|{col}| [deg]")
        ax.set_title(f"|{col}| (log)")
    _log_panel(axd["V_clf"], frames, "V_clf", 1.0)
    axd["V_clf"].set_ylabel("V = e_θ² + e_pitch² [rad²]")
    axd["V_clf"].set_title("Lyapunov function V (log)")
    if "thrust" in axd:
        thrust_panel(axd["thrust"], events, float(t_end))
    if "wind" in axd:
        wind_panel(axd["wind"], frames)
        alpha_a_panel(axd["alpha_a"], frames)
    labelled = next((n for n in ("thrust", "wind") if n in axd), "theta")
    for name in (*_TIME_PANELS, *extra):
        axd[name].set_xlabel("t [s]")
        if np.isfinite(t_end):
            axd[name].set_xlim(0.0, float(t_end))
        draw_markers(axd[name], events, labels=name == labelled)
    ax = axd["phase_e"]
    _plot_models(ax, frames, "e_theta", "e_pitch", xs=_DEG, ys=_DEG, start=True)
    ax.plot([0], [0], "+", color="k", ms=12, mew=2)
    _min_span(ax, "x", 2.0 * span["theta"])
    _min_span(ax, "y", 2.0 * span["pitch"])
    ax.set_xlabel("e_θ [deg]")
    ax.set_ylabel("e_pitch [deg]")
    ax.set_title("phase: (e_θ, e_pitch)")
    ax = axd["phase_aq"]
    _plot_models(ax, frames, "alpha", "q", xs=_DEG, ys=_DEG, start=True)
    _min_span(ax, "x", 2.0 * span["alpha"])
    _min_span(ax, "y", 2.0 * span["q"])
    ax.set_xlabel("α [deg]")
    ax.set_ylabel("q [deg/s]")
    ax.set_title("phase: (α, q)")
    handles = [Line2D([], [], color=MODEL_COLORS[m], label=f"{m} model", **MODEL_STYLES[m])
               for m in MODELS if m in frames]
    handles += [Line2D([], [], label="reference (θ_ref, pitch_ref)", **COMMAND_STYLE),
                Line2D([], [], ls="", marker="o", mfc="w", mec="0.3", label="start (phase plots)"),
                Patch(fc="#f3c9c9", label="beyond the actuator limit")]
    if events.steps:
        handles.append(Line2D([], [], label="thrust step", **MARKER_STYLES["thrust step"]))
    if events.gust is not None:
        handles.append(Patch(fc=MARKER_STYLES["gust window"]["color"], alpha=0.25, label="gust window"))
    if events.first_limit:
        handles.append(Line2D([], [], label="first limit onset", **{**MARKER_STYLES["first limit"], "color": "0.3"}))
    for kind, when, label in (("lost", events.lost, "tracking lost (t_lost)"),
                              ("departed", events.departed, "departed (t_departed)")):
        if when:
            handles.append(Line2D([], [], label=label, **{**MARKER_STYLES[kind], "color": "0.3"}))
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    return fig


# --------------------------------------------------------------------------- distributions


SEED_COLUMN = "atmosphere.turbulence.seed"
PERCENTILES = (5.0, 50.0, 95.0)
"""The envelope: lower, middle, upper percentile over the seeds [%]."""
MAX_GROUPS = 3
"""Groups in turbulence drawn on the envelope page (rows); the pass page shows every group."""
ENVELOPE_QUANTITIES = (("e_theta", "e_theta = θ - θ_ref [deg]"), ("e_pitch", "e_pitch = pitch - pitch_ref [deg]"),
                       ("alpha", "α [deg]"), ("dP", "δP [deg]"))


def _turbulent(ctx: ReportContext, case_ids: list[str]) -> bool:
    """Whether the seed matters in these cases (some turbulence intensity or sigma)."""
    rows = ctx.cases[ctx.cases["case_id"].isin(case_ids)]
    intensity = rows.get("atmosphere.turbulence.intensity")
    sigmas = [rows[c] for c in ("atmosphere.turbulence.sigma_u", "atmosphere.turbulence.sigma_w") if c in rows]
    if intensity is not None and (intensity.astype(object) != "none").any():
        return True
    return any((pd.to_numeric(s, errors="coerce").fillna(0.0) > 0).any() for s in sigmas)


def study_design(ctx: ReportContext) -> str | None:
    """How the study's cases are chosen (:func:`clfstudy.probability.design_of`): ``"sample"``,
    ``"seeds"`` or None (a grid, a search, one case), from study.yaml."""
    from ..probability import design_of
    from ..study import StudyError
    from ..study.yamlread import load_yaml

    try:
        data, _ = load_yaml(ctx.study_text, "study.yaml") if ctx.study_text.strip() else ({}, {})
    except (StudyError, ValueError):
        return None
    return design_of(data)


def event_probabilities(ctx: ReportContext) -> pd.DataFrame | None:
    """The probability of each loss event with its exact interval, for a sampled study (None
    otherwise, or without pairs): :func:`clfstudy.probability.event_probabilities`."""
    from ..probability import event_probabilities as probabilities
    from ..study.yamlread import load_yaml

    if study_design(ctx) != "sample" or not ctx.has_pairs or "verdict" not in ctx.pairs:
        return None
    data, _ = load_yaml(ctx.study_text, "study.yaml")
    return probabilities(ctx.pairs, data)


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
    fig = figure((PAGE_SIZE[0], max(PAGE_SIZE[1], 3.0 * rows + 1.2)))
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
    """Per group: tracking fractions per model and the adequate fraction, with exact intervals.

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
    bounds = [exact_interval(k, n) for k, n in zip(out["k"], out["n"])]
    out["fraction"] = out["k"] / out["n"]
    out["low"] = [b[0] for b in bounds]
    out["high"] = [b[1] for b in bounds]
    return out


_PASS_COLORS = {"tracking (simplified)": MODEL_COLORS["simplified"], "tracking (full)": MODEL_COLORS["full"],
                "adequate pair": "#5a6b7b"}


def fig_seed_pass(ctx: ReportContext) -> Figure | None:
    """Pass fractions over the seeds per group, with exact (Clopper-Pearson) 95 % intervals."""
    table = pass_fractions(ctx)
    if table is None or table.empty:
        return None
    groups = list(dict.fromkeys(table["group"]))
    whats = list(dict.fromkeys(table["what"]))
    fig = figure((PAGE_SIZE[0], max(PAGE_SIZE[1], 0.9 + 0.55 * len(groups) * len(whats) / 2)))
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
    ax.set_xlabel("fraction of seeds [-]; bars 95 % Clopper-Pearson interval")
    ax.legend(loc="lower right", fontsize=9)
    fig.suptitle(f"{ctx.name}: tracking and adequacy over the turbulence seeds "
                 f"(k/n [95 % Clopper-Pearson interval])")
    return fig
