"""The text pages: ``summary`` (counts, checks, worst pairs, axes) and ``provenance``.

Both are monospace text laid out by :func:`.style.text_page`: the summary of the study and
its verdicts, and where the results came from (the study file, versions, hashes, times).
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .. import adequacy
from ..trajectory import STATUSES
from ..version import __version__
from .context import ReportContext
from .style import FULL_CHARS, HALF_CHARS, TEXT_WIDTH, clip, text_page, wrap_text
from .values import b3_max, numeric_column, flag_value, fmt_num, verdict_text, worst_channel, non_discriminating


SUMMARY_WORST = 8
"""Rows of the worst-pairs table of the summary."""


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
            lines.append(f"  case_{role:<17} {cid}")
    return lines


def _summary_worst(ctx: ReportContext) -> list[str]:
    if not ctx.has_pairs:
        return []
    p = ctx.pairs.copy()
    p["_b1"] = numeric_column(p, "B1")
    p["_b3"] = b3_max(p, ctx.channels)
    worst = p.sort_values("_b1", ascending=False, na_position="last", kind="stable")
    lines = [f"{'#':>2}  {'case id':<18}{'B1 (channel)':<16}{'B2':>7}{'B3':>7}   verdict"]
    for i, row in enumerate(worst.head(SUMMARY_WORST).to_dict("records"), 1):
        b1 = fmt_num(row["_b1"], 3)
        if np.isfinite(row["_b1"]) and row["_b1"] > 0:
            b1 += f" ({worst_channel(row, ctx.channels)})"
        lines.append(f"{i:>2}  {str(row['case_id']):<18}{b1:<16}{fmt_num(row.get('B2'), 3):>7}"
                     f"{fmt_num(row['_b3'], 2):>7}   {verdict_text(row)}")
        lines += wrap_text(ctx.inputs_text(row["case_id"], sep="; "), FULL_CHARS, indent=" " * 24)
    return lines


def fig_summary(ctx: ReportContext) -> Figure:
    """Study, counts by status and verdict, checks, the worst pairs and the axes."""
    worst = _summary_worst(ctx)
    bottom = None
    if worst:
        bottom = (f"worst pairs by B1 (top {min(SUMMARY_WORST, len(ctx.pairs))}), with their inputs",
                  clip(worst, n=3 * SUMMARY_WORST + 1, width=FULL_CHARS))
    columns = [("study", clip(_summary_study(ctx), width=HALF_CHARS))]
    checks = _summary_checks(ctx)
    if checks:
        columns.append(("checks" if ctx.has_pairs else "case pages", clip(checks, width=HALF_CHARS)))
    return text_page(f"clfstudy report: {ctx.name} — summary", columns, bottom)


# --------------------------------------------------------------------------- #
# Provenance
# --------------------------------------------------------------------------- #
def fig_provenance(ctx: ReportContext) -> Figure:
    """The study file, versions, hashes, times and counts."""
    from ..store.resultsdir import other_code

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
