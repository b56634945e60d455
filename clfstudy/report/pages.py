"""The text and statistics pages: summary, provenance, distributions, topology.

``summary`` (counts, checks, worst pairs, axes) and ``provenance`` are monospace text laid out
by :func:`.format.text_page`: the summary of the study and its verdicts, and where the results
came from (the study file, versions, hashes, times).

The study-wide figures ``distributions`` (histograms of B1..B4) and ``topology`` (T3, T4) need
pairs (None in a single-model study or with the adequacy metrics off). The histograms are on
log scales with the pass limits; the topology page plots T4's shift of the largest real part of
the closed-loop spectrum A_cl against S's with its threshold, T3's spectral shift, the canonical
spectrum J_e as a labelled diagnostic outside the verdict (with ``near_fold``), and the speed's
zero dynamics.
"""
from __future__ import annotations

import math

from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import LogFormatter, MaxNLocator
import numpy as np

from .. import adequacy
from ..trajectory import STATUSES, MODELS
from ..version import __version__
from .cases import event_probabilities, seed_groups, study_design
from .context import ReportContext
from .verdicts import answer_lines, by_severity, group_verdicts, verdict_sentence
from .format import (FULL_CHARS, HALF_CHARS, TEXT_WIDTH, clip, text_page, wrap_text, b3_max,
                     numeric_column, flag_value, fmt_num, adequacy_text, worst_channel,
                     non_discriminating, MODEL_COLORS, NEUTRAL_COLOR, PAGE_SIZE, RC,
                     fixed_figure, note, LIMITS, LABEL_LINE_IN, TICK_LINE_IN, TICK_PAD_IN, TITLE_IN,
                     grid_margins, text_width_in)


SUMMARY_WORST = 8
"""Rows of the worst-pairs table of the summary (the pairs in severity order)."""
SUMMARY_GROUPS = 4
"""Groups of seeds whose verdict classes the summary page lists (more: index.html)."""


# --------------------------------------------------------------------------- #
# Summary
# --------------------------------------------------------------------------- #
def _summary_study(ctx: ReportContext) -> list[str]:
    lines = wrap_text(f"{ctx.name}: {ctx.description}" if ctx.description else ctx.name)
    planned = ctx.manifest.get("n_cases")
    lines.append("")
    lines.append(f"cases {len(ctx.cases)}"
                 + (f" of {planned} planned" if planned not in (None, len(ctx.cases)) else "")
                 + f", runs {len(ctx.runs)}, models {', '.join(ctx.models)}")
    lines.append(f"results status: {ctx.manifest.get('status', 'unknown')}")
    lines.append("")
    seen = set(ctx.runs["status"].astype(object)) if "status" in ctx.runs else set()
    statuses = list(STATUSES) + sorted(str(s) for s in seen - set(STATUSES) - {None})
    widths = [max(len(s), 5) + 2 for s in statuses]
    lines.append(f"{'runs by status':<16}" + "".join(f"{s:>{w}}" for s, w in zip(statuses, widths)))
    for model in ctx.models:
        sel = ctx.runs[ctx.runs["model"].astype(object) == model]["status"].astype(object)
        lines.append(f"  {model:<14}" + "".join(f"{int((sel == s).sum()):>{w}}"
                                              for s, w in zip(statuses, widths)))
    lines.append("")
    if ctx.has_pairs:
        p = ctx.pairs
        lines.append(f"verdicts of {len(p)} pairs: " + ", ".join(
            f"{v} {int(flag_value(p, v).sum())}" for v in ("bounded", "equivalent", "adequate")))
        lines.append("  bounded = B1, B2, B3; equivalent = T1..T5; adequate = both")
        lines += wrap_text(f"  verdict channels: {', '.join(ctx.channels)}", TEXT_WIDTH)
    elif len(ctx.models) > 1 and not getattr(ctx.study, "adequacy", True):
        lines.append("adequacy: {enabled: false}: no pairs, no adequacy verdicts")
    else:
        lines.append("single-model study: no pairs, no adequacy verdicts")
    lines.append("")
    lines.append("axes:" if ctx.axes else "axes: none (the study is its base case)")
    for ax in ctx.axes.values():
        lines += wrap_text(f"{ax.title}: {len(ax.keys)} values", TEXT_WIDTH, indent="  ")
        shown = "; ".join(ax.labels[:12]) + ("; …" if len(ax.labels) > 12 else "")
        lines += wrap_text(shown, TEXT_WIDTH, indent="      ")
    if ctx.plot_axes:
        lines.append(f"maps over: {', '.join(ctx.plot_axes)}")
    return lines


def _summary_checks(ctx: ReportContext) -> list[str]:
    lines: list[str] = []
    if ctx.has_pairs:
        p = ctx.pairs
        quiet = set(non_discriminating(p))
        lines.append(f"{'check':<6}{'passes':>10}   what")
        for check in adequacy.CHECKS:
            k = int(flag_value(p, f"{check}_pass").sum())
            text = adequacy.CHECK_DESCRIPTIONS.get(check, "")
            if check in quiet:
                text = "[did not discriminate here: passes in every pair] " + text
            body = wrap_text(text, TEXT_WIDTH - 19)
            lines.append(f"{check:<6}{f'{k}/{len(p)}':>10}   {body[0]}")
            lines.extend(" " * 19 + ln for ln in body[1:])
        internal = [ch for ch in adequacy.INTERNAL_CHANNELS if ch not in ctx.channels]
        if internal:
            lines.append("internal dynamics (not in the verdict unless listed):")
            for ch in internal:
                k1 = int(flag_value(p, f"B1_{ch}_pass").sum())
                k3 = int(flag_value(p, f"B3_{ch}_pass").sum())
                lines.append(f"  B1_{ch:<3}{f'{k1}/{len(p)}':>9}   B3_{ch} {k3}/{len(p)}")
        lines.append("")
    if ctx.roles:
        if ctx.has_pairs:
            lines.append("case pages:")
        for role, cid in ctx.roles.items():
            lines.append(f"  {role.replace('_', ' '):<21} {cid}")
    return lines


def _summary_worst(ctx: ReportContext) -> list[str]:
    if not ctx.has_pairs:
        return []
    p = ctx.pairs.copy()
    p["_b1"] = numeric_column(p, "B1")
    p["_b3"] = b3_max(p, ctx.channels)
    worst = by_severity(p)
    lines = [f"{'#':>2}  {'case id':<18}{'B1 (channel)':<16}{'B2':>7}{'B3':>7}   verdict (adequacy)"]
    for i, row in enumerate(worst.head(SUMMARY_WORST).to_dict("records"), 1):
        b1 = fmt_num(row["_b1"], 3)
        if np.isfinite(row["_b1"]) and row["_b1"] > 0:
            b1 += f" ({worst_channel(row, ctx.channels)})"
        lines.append(f"{i:>2}  {str(row['case_id']):<18}{b1:<16}{fmt_num(row.get('B2'), 3):>7}"
                     f"{fmt_num(row['_b3'], 2):>7}   {verdict_sentence(row)} ({adequacy_text(row)})")
        lines += wrap_text(ctx.inputs_text(row["case_id"], sep="; "), FULL_CHARS, indent=" " * 24)
    return lines


def _summary_answer(ctx: ReportContext) -> list[str]:
    """The verdict distribution, the S x F outcome table and, with seeds, the classes per group."""
    if not ctx.has_pairs or "verdict" not in ctx.pairs:
        return []
    lines = answer_lines(ctx.pairs, intervals=study_design(ctx) == "sample")
    events = event_probabilities(ctx)
    if events is not None:
        lines += ["", f"probability of loss over the {int(events['n'].iloc[0])} sampled cases "
                      f"[95 % Clopper-Pearson interval]"]
        for event, row in events.iterrows():
            lines.append(f"  {event:<21}{int(row.k):>5}/{int(row.n):<5} p = {row.p:.3f}  "
                         f"[{row.low:.3f}, {row.high:.3f}]")
    groups = seed_groups(ctx)
    if groups and len(groups) <= SUMMARY_GROUPS:
        table = group_verdicts(ctx.pairs, groups)
        lines += ["", "per group of seeds: share of each class [95 % Clopper-Pearson interval]"]
        for label, _ in groups:
            lines += wrap_text(label, HALF_CHARS - 2, indent="  ")
            sub = table[(table["group"] == label) & (table["k"] > 0)]
            for row in sub.itertuples(index=False):
                lines.append(f"    {row.verdict:<21}{row.k:>4}/{row.n:<4} "
                             f"[{100 * row.low:.0f}-{100 * row.high:.0f} %]")
    elif groups:
        lines += ["", f"{len(groups)} groups of seeds: the classes per group are in index.html"]
    return lines


def fig_summary(ctx: ReportContext) -> Figure:
    """The answer first (verdicts, the S x F outcome table), then the study, checks and worst pairs."""
    answer = _summary_answer(ctx)
    left = answer + ([""] if answer else []) + _summary_study(ctx)
    heading = "the answer: does the design made on S hold on F?" if answer else "study"
    columns = [(heading, clip(left, n=len(left), width=HALF_CHARS))]
    checks = _summary_checks(ctx)
    if checks:
        columns.append(("checks" if ctx.has_pairs else "case pages", clip(checks, width=HALF_CHARS)))
    worst = _summary_worst(ctx)
    bottom = None
    if worst:
        bottom = (f"the worst pairs in severity order (top {min(SUMMARY_WORST, len(ctx.pairs))}: failed_run, "
                  f"unconservative by F's track error, fails_on_both, conservative, transfers_differs, ...), "
                  f"with their inputs",
                  clip(worst, n=3 * SUMMARY_WORST + 1, width=FULL_CHARS))
    return text_page(f"clfstudy report: {ctx.name} — summary", columns, bottom)


# --------------------------------------------------------------------------- #
# Provenance
# --------------------------------------------------------------------------- #
def fig_provenance(ctx: ReportContext) -> Figure:
    """The study file, versions, hashes, times and counts."""
    from ..store.directory import other_code

    m = ctx.manifest
    study_lines = ctx.study_text.splitlines() or ["(study.yaml is missing)"]
    code = m.get("code") if isinstance(m.get("code"), dict) else {}
    right = [f"results: {ctx.results.path}", f"study: {m.get('study', ctx.name)}",
             f"status: {m.get('status', 'unknown')}", "",
             f"study hash:  {m.get('study_hash', 'n/a')}"]
    right += [f"{group} hash: {(code.get(group) or {}).get('hash', 'n/a')}" for group in ("kernel", "metric")]
    changed = other_code(m) if code else ""
    if changed:
        right.append("  (computed by other code than this installation's:")
        right.append(f"   {changed})")
    right += ["", f"started:  {m.get('started', 'n/a')}", f"finished: {m.get('finished', 'n/a')}",
              f"cases {m.get('n_cases', 'n/a')}, runs {m.get('n_runs', 'n/a')}, "
              f"models {', '.join(m.get('models', ctx.models))}"]
    counts = m.get("counts") or {}
    right.append("runs by status: " + (", ".join(f"{k} {v}" for k, v in counts.items()) or "n/a"))
    right += ["", "versions:"]
    right += [f"  {k:<10} {v}" for k, v in (m.get("versions") or {}).items()]
    sessions = m.get("sessions") or []
    if sessions:
        right += ["", f"sessions: {len(sessions)}"]
        for i, s in enumerate(sessions[-6:], max(1, len(sessions) - 5)):
            extra = ", ".join(f"{k} {s[k]}" for k in ("backend", "jobs", "batch_size", "n_cases_resumed")
                              if k in s)
            right += wrap_text(f"{i}. {s.get('started', '?')} → {s.get('finished', '?')}"
                           + (f", {extra}" if extra else ""), TEXT_WIDTH - 4, indent="  ")
    right += ["", f"report drawn by clfstudy {__version__}"]
    return text_page(f"clfstudy report: {ctx.name} — provenance",
                      [("study.yaml (as given)", clip(study_lines, width=HALF_CHARS)),
                       ("provenance", clip(right, width=HALF_CHARS))])


HIST_FLOOR = 1e-6
"""Histogram values below this (identical runs) are counted, not drawn [-]."""
HIST_BINS = 30

_DISTRIBUTIONS = (
    ("B1", "B1 = max over verdict channels of max_t |ΔX|/tol [tolerance units]"),
    ("B2", "B2 = tolerance-weighted RMS of ΔX [tolerance units]"),
    ("B3", "B3 = max over verdict channels of Theil's U [-]"),
    ("B4", "B4 = Fréchet distance, scaled (θ, pitch) plane [tolerance units]"),
)


class PlainLogFormatter(LogFormatter):
    """Log-axis labels as plain numbers (``0.6``, ``2``, ``1e-05``, ``−100``), no mathtext.

    The default's ``10^k`` labels are mathtext: parsing it costs more than the rest of a panel.
    """

    def _num_to_string(self, x, vmin, vmax):  # noqa: ARG002 - matplotlib's hook
        return fmt_num(x, 3)

    def __call__(self, x, pos=None):
        text = super().__call__(x, pos)  # of |x|: the base class drops the sign (symlog)
        return self.fix_minus("-" + text) if x < 0 and text else text


def fig_distributions(ctx: ReportContext) -> Figure | None:
    """Histograms of B1..B4 over the study with the pass limits."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = fixed_figure(PAGE_SIZE, title_lines=1, left=0.06, wspace=0.2, hspace=0.3, bottom_in=0.6)
    axs = fig.subplots(2, 2)
    for ax, (name, label) in zip(axs.flat, _DISTRIBUTIONS):
        values = b3_max(p, ctx.channels) if name == "B3" else numeric_column(p, name)
        finite = values[np.isfinite(values)]
        limit = LIMITS[name]
        ax.set_xlabel(label)
        ax.set_ylabel("pairs [count]")
        if not finite.size:
            note(ax, f"no finite {name} (no pair has two usable runs)")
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
        ax.xaxis.set_major_formatter(PlainLogFormatter())
        ax.xaxis.set_minor_formatter(PlainLogFormatter(labelOnlyBase=False, minor_thresholds=(1.2, 0.4)))
        n_pass = int((finite <= limit).sum())
        ax.axvline(limit, color="#b22222", ls="--", lw=1.6,
                   label=f"pass limit {fmt_num(limit)}: {n_pass} of {len(finite)} pass")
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
SYMLOG_LINTHRESH = 0.1
"""Linear range of the symmetric-log axes of the spectrum figures [1/s]."""
SHIFT_FLOOR = 1e-9
"""Spectral shifts below this (S = F) are drawn at it on the log axis [1/s]."""


OFFSET_TITLE_PAD = 20.0
"""Title pad above a panel with a scientific offset text (``1e-4``) over its y axis [pt]."""


def _sign_quadrants(ax, lim: float) -> None:
    for (x0, y0), same in (((0, 0), True), ((-lim, -lim), True), ((-lim, 0), False), ((0, -lim), False)):
        ax.add_patch(Rectangle((x0, y0), lim, lim, color="#4daf4a" if same else "#d62728",
                               alpha=0.12, lw=0, zorder=0))
    ax.axhline(0, color="0.3", lw=0.8)
    ax.axvline(0, color="0.3", lw=0.8)
    ax.plot([-lim, lim], [-lim, lim], color="0.5", ls=":", lw=1)
    ax.set_xscale("symlog", linthresh=SYMLOG_LINTHRESH)
    ax.set_yscale("symlog", linthresh=SYMLOG_LINTHRESH)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(PlainLogFormatter(linthresh=SYMLOG_LINTHRESH))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)


def _scatter_pass(ax, xs, ys, passed, check: str) -> None:
    ax.scatter(xs[passed], ys[passed], s=26, color="k", label=f"{check} passes")
    ax.scatter(xs[~passed], ys[~passed], s=36, marker="X", color="#d62728", label=f"{check} fails")


def fig_topology(ctx: ReportContext) -> Figure | None:
    """T4 growth of F against S, T3 spectral shift (A_cl), the J_e diagnostic, the internal dynamics."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = Figure(figsize=PAGE_SIZE)
    # the widest tick labels: the symlog decades up to the data's, the log axes' small values
    s4, f4 = numeric_column(p, "T4_max_re_simplified"), numeric_column(p, "T4_max_re_full")
    big = np.abs(np.concatenate([s4, f4]))
    big = float(np.max(big[np.isfinite(big)], initial=1.0)) * 1.5
    decades = range(0, max(1, math.ceil(math.log10(max(big, 1.0)))) + 1)
    ticks = text_width_in([fmt_num(-(10.0 ** k)).replace("-", "\N{MINUS SIGN}") for k in decades]
                          + ["1e\N{MINUS SIGN}05", "0.001"], RC["ytick.labelsize"])
    gap = LABEL_LINE_IN + ticks + TICK_PAD_IN + 0.35
    fig.subplots_adjust(**grid_margins(
        fig, 2, 2, left_in=gap - 0.2, right_in=0.35, top_in=0.3 + TITLE_IN + 0.1,
        bottom_in=TICK_LINE_IN + TICK_PAD_IN + LABEL_LINE_IN + 0.15, wgap_in=gap,
        hgap_in=TICK_LINE_IN + TICK_PAD_IN + LABEL_LINE_IN + TITLE_IN + 0.3))
    (ax4, ax3), (axs, axi) = fig.subplots(2, 2)

    # T4: the growth of F against S at the compared times, beside its threshold
    shift4 = numeric_column(p, "T4_shift")
    ok = np.isfinite(s4) & np.isfinite(shift4)
    passed = flag_value(p, "T4_pass").to_numpy()
    ax4.set_xlabel("T4: max Re λ of A_cl, simplified model [1/s]")
    ax4.set_ylabel("T4_shift: max |λ_max,F − λ_max,S| [1/s]")
    ax4.set_title(f"T4: the same unstable growth — {int(passed.sum())} of {len(p)} pass")
    if ok.any():
        _scatter_pass(ax4, s4[ok], shift4[ok], passed[ok], "T4")
        lim = 1.2 * max(np.abs(s4[ok]).max(), 0.05)
        grid = np.linspace(-lim, lim, 101)
        ax4.plot(grid, adequacy.T4_RELATIVE * np.abs(grid) + adequacy.T4_ABSOLUTE, color="#b22222",
                 ls="--", lw=1.0, label=f"threshold {adequacy.T4_RELATIVE:g} |λ_S| + "
                                        f"{adequacy.T4_ABSOLUTE:g} 1/s")
        ax4.axvline(0, color="0.3", lw=0.8)
        ax4.set_ylim(bottom=0)
        unknown = int((~ok).sum())
        if unknown:
            ax4.plot([], [], " ", label=f"{unknown} pairs without a compared time")
        ax4.legend(loc="upper left")
    else:
        note(ax4, "no pair with a time valid in both runs")

    # the canonical spectrum J_e: a diagnostic outside the verdict (singular next to the fold)
    cs, cf = numeric_column(p, "canonical_max_re_simplified"), numeric_column(p, "canonical_max_re_full")
    ok3 = np.isfinite(cs) & np.isfinite(cf)
    near = flag_value(p, "near_fold").to_numpy() if "near_fold" in p else np.zeros(len(p), dtype=bool)
    ax3.set_xlabel("diagnostic: max Re λ of J_e, simplified [1/s]")
    ax3.set_ylabel("diagnostic: max Re λ of J_e, full [1/s]")
    ax3.set_title(f"canonical J_e (not in the verdict) — {int(near.sum())} of {len(p)} near the fold")
    if ok3.any():
        lim = 1.5 * max(np.abs(cs[ok3]).max(), np.abs(cf[ok3]).max(), 1.0)
        _sign_quadrants(ax3, lim)
        far = ok3 & ~near
        ax3.scatter(cs[far], cf[far], s=26, color="k", label="fold margin >= "
                    f"{adequacy.NEAR_FOLD:g} 1/s")
        ax3.scatter(cs[ok3 & near], cf[ok3 & near], s=36, marker="D", color="#ef6c00",
                    label=f"near_fold (< {adequacy.NEAR_FOLD:g} 1/s): J_e is no spectrum there")
        ax3.legend(loc="lower right")
    else:
        note(ax3, "no pair with a canonical time valid in both runs")

    # T3: the shift of the spectrum and how many times were compared
    shift = numeric_column(p, "T3_shift")
    n_t, n_x = numeric_column(p, "T3_n_times"), numeric_column(p, "T3_excluded")
    fin = shift[np.isfinite(shift)]
    axs.set_xlabel("T3_shift: max |λ_F − λ_S| over compared times [1/s]")
    axs.set_ylabel("pairs [count]")
    passed3 = flag_value(p, "T3_pass").to_numpy()
    axs.set_title(f"T3: shift of the A_cl spectrum from S to F — same signature in "
                  f"{int(passed3.sum())} of {len(p)}")
    if fin.size:
        zero = int((fin < SHIFT_FLOOR).sum())
        shown = np.maximum(fin, SHIFT_FLOOR)
        bins = np.logspace(np.log10(shown.min()) - 0.1, np.log10(shown.max()) + 0.1, HIST_BINS + 1)
        axs.hist(shown, bins=bins, color=NEUTRAL_COLOR, edgecolor="w", linewidth=0.5)
        axs.set_xscale("log")
        axs.xaxis.set_major_formatter(PlainLogFormatter())
        axs.plot([], [], " ", label=f"compared times per pair: median {fmt_num(np.nanmedian(n_t))}, "
                                    f"excluded median {fmt_num(np.nanmedian(n_x))}")
        if zero:
            axs.plot([], [], " ", label=f"{zero} below {SHIFT_FLOOR:g} 1/s (S = F) drawn at it")
        axs.legend(loc="upper left")
        axs.yaxis.set_major_locator(MaxNLocator(integer=True))
    else:
        note(axs, "no compared time in any pair")

    # the internal dynamics: the speed's zero dynamics on the tracking manifold, not in the verdict
    si, fi = numeric_column(p, "zero_dynamics_max_simplified"), numeric_column(p, "zero_dynamics_max_full")
    oki = np.isfinite(si) & np.isfinite(fi)
    axi.set_xlabel("speed zero dynamics: max λ_zd, simplified [1/s]")
    axi.set_ylabel("speed zero dynamics: max λ_zd, full [1/s]")
    flags = ", ".join(f"B1_{ch} {int(flag_value(p, f'B1_{ch}_pass').sum())}/{len(p)}"
                      for ch in adequacy.INTERNAL_CHANNELS)
    listed = [ch for ch in adequacy.INTERNAL_CHANNELS if ch in ctx.channels]
    axi.set_title("internal dynamics " + ("(in the verdict: " + ", ".join(listed) + ")" if listed
                                          else "(not in the verdict)") + f" — pass {flags}",
                  pad=OFFSET_TITLE_PAD)
    if oki.any():
        axi.scatter(si[oki], fi[oki], s=22, color=MODEL_COLORS[MODELS[1]])
        lo = min(si[oki].min(), fi[oki].min())
        hi = max(si[oki].max(), fi[oki].max())
        pad = 0.05 * max(hi - lo, 1e-6)
        axi.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.5", ls=":", lw=1)
        axi.axhline(0, color="0.3", lw=0.8)
        axi.axvline(0, color="0.3", lw=0.8)
        axi.ticklabel_format(style="sci", scilimits=(-2, 3), useMathText=False)
        axi.plot([], [], " ", label="the speed the design leaves uncontrolled (> 0: unstable on the manifold)")
        axi.legend(loc="upper left")
    else:
        note(axi, "no valid time")
    fig.suptitle("Topological equivalence on the closed-loop spectrum A_cl: growth (T4), signature "
                 "(T3); J_e as a diagnostic; internal dynamics", y=1.0 - 0.08 / PAGE_SIZE[1], va="top")
    return fig
