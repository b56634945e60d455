"""``report/index.html``: one static, self-contained page of the report.

The summary tables, every figure with its caption in words (the PNG drawings, embedded as
data URIs so the page is one file that needs no network) and a per-case table: the axes'
values, each model's outcome, the pair's verdict columns and links to the case's pages.  A
few lines of plain JavaScript sort the table by a click on a column heading, filter its rows
by the words typed into a box, and flag an image that did not load (``data-images`` on the
page root says how many loaded); no framework, no request.
"""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .. import adequacy
from ..trajectory import STATUSES
from ..store import write_bytes_atomic
from ..version import __version__
from .cases import event_probabilities, seed_groups, study_design
from .format import numeric_column, flag_value, fmt_num, hashable
from .registry import caption
from .verdicts import (VERDICT_MEANINGS, VERDICT_ORDER, adequacy_among_both_track, contingency,
                       group_verdicts, verdict_distribution)

__all__ = ["write_index"]


_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1500px;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:right}th{background:#f3f3f3}td.t,th.t{text-align:left}
table.sortable th{cursor:pointer}table.sortable th:after{content:" \\2195";color:#999}
figure{margin:1em 0 2em}figure img{max-width:100%;border:1px solid #ddd}
.broken{outline:3px solid #b22222}#warn{color:#b22222;font-weight:bold}
nav a{margin-right:1em}#filter{width:30em;padding:.3em;margin:.3em 0}td a{margin-right:.5em}
"""

_SCRIPT = """
(function () {
  function key(cell) {
    var v = cell.getAttribute("data-v"); if (v === null) v = cell.textContent;
    var x = parseFloat(v); return isNaN(x) ? v.toLowerCase() : x;
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    table.querySelectorAll("th").forEach(function (th, col) {
      th.addEventListener("click", function () {
        var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
        var up = th.getAttribute("data-dir") !== "up";
        rows.sort(function (a, b) {
          var x = key(a.cells[col]), y = key(b.cells[col]);
          if (typeof x !== typeof y) { x = String(x); y = String(y); }
          return (x < y ? -1 : x > y ? 1 : 0) * (up ? 1 : -1);
        });
        rows.forEach(function (r) { body.appendChild(r); });
        table.querySelectorAll("th").forEach(function (h) { h.removeAttribute("data-dir"); });
        th.setAttribute("data-dir", up ? "up" : "down");
      });
    });
  });
  var box = document.getElementById("filter");
  if (box) {
    box.addEventListener("input", function () {
      var words = box.value.toLowerCase().split(/\\s+/).filter(Boolean), shown = 0;
      var rows = document.querySelectorAll("#cases tbody tr");
      rows.forEach(function (row) {
        var text = row.textContent.toLowerCase();
        var keep = words.every(function (w) { return text.indexOf(w) >= 0; });
        row.style.display = keep ? "" : "none"; if (keep) shown += 1;
      });
      document.getElementById("shown").textContent = shown + " of " + rows.length + " cases shown";
    });
  }
  window.addEventListener("load", function () {
    var images = document.querySelectorAll("img"), ok = 0;
    images.forEach(function (img) {
      if (img.complete && img.naturalWidth > 0) { ok += 1; } else { img.classList.add("broken"); }
    });
    document.documentElement.setAttribute("data-images", ok + "/" + images.length);
    if (ok < images.length) {
      document.getElementById("warn").textContent = (images.length - ok) + " figure(s) did not load";
    }
  });
})();
"""


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


class _Markup(str):
    """A table cell that is HTML already (links), not text to escape."""


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]], *, sortable: bool = False,
           left: int = 1) -> str:
    cls = ' class="sortable"' if sortable else ""
    ths = "".join(f'<th class="t">{_e(h)}</th>' if i < left else f"<th>{_e(h)}</th>"
                  for i, h in enumerate(head))
    body = []
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text, sort = cell if isinstance(cell, tuple) else (cell, None)
            attr = f' data-v="{_e(sort)}"' if sort is not None else ""
            body_html = text if isinstance(text, _Markup) else _e(text)
            cells.append(f'<td class="t"{attr}>{body_html}</td>' if i < left
                         else f"<td{attr}>{body_html}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table{cls}><thead><tr>{ths}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} %"


def _answer(ctx: Any) -> str:
    """The verdict distribution, the S x F outcome table and the classes per group of seeds."""
    p = ctx.pairs
    drawn = study_design(ctx) == "sample"  # a grid's fractions are no probabilities: no interval
    dist = verdict_distribution(p, intervals=drawn)
    rows = [[r.verdict, r.count, _pct(r.fraction), *([f"{_pct(r.low)} – {_pct(r.high)}"] if drawn else []),
             VERDICT_MEANINGS.get(r.verdict, "")] for r in dist.itertuples(index=False)]
    k, judged, both = adequacy_among_both_track(p)
    head = ["verdict", "pairs", "fraction", *(["95 % Clopper-Pearson interval"] if drawn else []), "meaning"]
    parts = ["<h3>Verdicts: does the design made on S hold on F, and did S predict it?</h3>"
             + _table(head, rows),
             f"<p>adequate among the pairs where both models track: {k} of {judged} judged"
             + (f" ({both - judged} too few valid times to judge)" if both > judged else "") + "</p>"]
    table = contingency(p)
    parts.append("<h3>Run outcomes: simplified (rows) × full (columns)</h3>"
                 + _table(["S \\ F", *table.columns], [[idx, *map(int, row)] for idx, row in table.iterrows()]))
    events = event_probabilities(ctx)
    if events is not None:
        parts.append("<h3>Probability of loss over the sampled cases</h3>" + _table(
            ["event", "cases with it", "of", "p", "95 % Clopper-Pearson interval"],
            [[event, int(r.k), int(r.n), f"{r.p:.4f}", f"{r.low:.4f} – {r.high:.4f}"]
             for event, r in events.iterrows()], left=1))
    groups = seed_groups(ctx)
    if groups:
        g = group_verdicts(p, groups)
        g = g[g["k"] > 0]
        parts.append("<h3>Verdicts per group of seeds</h3>" + _table(
            ["group", "verdict", "pairs", "of", "fraction", "95 % Clopper-Pearson interval"],
            [[r.group, r.verdict, r.k, r.n, _pct(r.fraction), f"{_pct(r.low)} – {_pct(r.high)}"]
             for r in g.itertuples(index=False)], left=2))
    return "\n".join(parts)


def _summary(ctx: Any) -> str:
    runs = ctx.runs
    parts = []
    rows = []
    for model in ctx.models:
        status = runs.loc[runs["model"].astype(object) == model, "status"].astype(object)
        rows.append([model] + [int((status == s).sum()) for s in STATUSES])
    parts.append("<h3>Runs by status</h3>" + _table(["model", *STATUSES], rows))
    if ctx.has_pairs and "verdict" in ctx.pairs:
        parts.insert(0, _answer(ctx))
    if ctx.has_pairs:
        p = ctx.pairs
        verdicts = [[v, int(flag_value(p, v).sum()), len(p)] for v in ("bounded", "equivalent", "adequate")]
        parts.append("<h3>Adequacy</h3>" + _table(["adequacy figure", "pairs", "of"], verdicts))
        checks = [[c, int(flag_value(p, f"{c}_pass").sum()), adequacy.CHECK_DESCRIPTIONS.get(c, "")]
                  for c in adequacy.CHECKS]
        parts.append("<h3>Checks</h3>" + _table(["check", "passes", "what"], checks))
    if ctx.axes:
        axes = [[ax.title, len(ax.keys), "; ".join(ax.labels[:12]) + ("; …" if len(ax.labels) > 12 else "")]
                for ax in ctx.axes.values()]
        parts.append("<h3>Axes</h3>" + _table(["axis", "values", "labels"], axes, left=3))
    return "\n".join(parts)


def _number(value: Any) -> tuple[str, float | str]:
    x = float(value) if value is not None and not isinstance(value, str) else math.nan
    return (fmt_num(x, 3), x if math.isfinite(x) else "")


VERDICT_FLAGS = ("bounded", "equivalent", "adequate")
"""The pair's adequacy flags shown in the case table (yes / no)."""


def _flag(value: Any) -> str:
    value = hashable(value)
    return "n/a" if value is None else ("yes" if bool(value) else "no")


def _page_links(ctx: Any, drawn: Sequence[str], files: bool) -> dict[str, list[tuple[str, str]]]:
    """Case id -> ``(role, href)`` of each drawn case page it fills: the PNG file, else the figure."""
    out: dict[str, list[tuple[str, str]]] = {}
    for role, cid in ctx.roles.items():
        name = f"case_{role}"
        if name in drawn:
            out.setdefault(cid, []).append((role, f"{name}.png" if files else f"#{name}"))
    return out


LINEAR_SUMMARY = (("time_to_double", "t2"), ("phase_margin", "PM"))
"""The linear analysis in the case table, per model: the fastest mode's time to double [s] and the
smaller of the two loops' phase margins [deg]."""


def _linear_summary(ctx: Any) -> dict:
    # (case_id, model) -> (time_to_double, smallest phase margin) of each run
    runs = ctx.runs
    if "time_to_double" not in runs:
        return {}
    t2 = numeric_column(runs, "time_to_double")
    pm = np.fmin(numeric_column(runs, "phase_margin_dm"), numeric_column(runs, "phase_margin_dP_rate"))
    return {(c, m): (a, b) for c, m, a, b in zip(runs["case_id"].astype(object), runs["model"].astype(object),
                                                 t2, pm)}


def _severity_key(pair: Mapping) -> float:
    """The sort value of a pair's verdict cell: the severity order (:data:`VERDICT_ORDER`, then the
    larger F track error first), so that sorting the column lists the worst pairs first."""
    rank = VERDICT_ORDER.index(pair["verdict"]) if pair.get("verdict") in VERDICT_ORDER else len(VERDICT_ORDER)
    err = pair.get("track_error_full")
    err = float(err) if isinstance(err, (int, float)) and math.isfinite(err) else math.nan
    return rank + (1.0 / (1.0 + max(err, 0.0)) if math.isfinite(err) else 0.9999)


def _cases(ctx: Any, drawn: Sequence[str] = (), *, files: bool = False) -> str:
    axes = list(ctx.axes.values())
    status = {(c, m): s for c, m, s in zip(ctx.runs["case_id"].astype(object),
                                           ctx.runs["model"].astype(object),
                                           ctx.runs["status"].astype(object))}
    linear = _linear_summary(ctx)
    pairs: dict[str, dict] = {}
    outcomes = False
    if ctx.has_pairs:
        p = ctx.pairs
        b1, b2 = numeric_column(p, "B1"), numeric_column(p, "B2")
        outcomes = all(f"outcome_{m}" in p for m in ctx.models)
        wanted = ["case_id", "transfer", "verdict", "track_error_full", *VERDICT_FLAGS,
                  *[f"outcome_{m}" for m in ctx.models]]
        for i, rec in enumerate(p[[c for c in wanted if c in p]].to_dict("records")):
            pairs[rec["case_id"]] = {**rec, "B1": b1[i], "B2": b2[i]}
    per_model = [f"outcome {m}" if outcomes else f"status {m}" for m in ctx.models]
    if linear:
        per_model += [f"{short} {m} [{'s' if short == 't2' else 'deg'}]" for _, short in LINEAR_SUMMARY
                      for m in ctx.models]
    head = ["#", "case id"] + [ax.name for ax in axes] + per_model
    if pairs:
        head += ["transfer", "verdict", *VERDICT_FLAGS, "B1", "B2"]
    head.append("pages")
    links = _page_links(ctx, drawn, files)
    labels = [dict(zip(ax.keys, ax.labels)) for ax in axes]
    columns = ["case_id"] + list(dict.fromkeys(c for ax in axes for c in ax.columns if c != "case_id"))
    rows = []
    for i, rec in enumerate(ctx.cases[[c for c in columns if c in ctx.cases]].to_dict("records")):
        cid = rec["case_id"]
        row: list = [(str(i), i), cid]
        for ax, label_of in zip(axes, labels):
            key = ax.key_of(rec)
            label = label_of.get(key, "n/a")
            sort = key if isinstance(key, (int, float)) and not isinstance(key, bool) else label
            row.append((label, sort))
        pair = pairs.get(cid)
        if outcomes:
            row += [str((pair or {}).get(f"outcome_{m}") or "no pair") for m in ctx.models]
        else:
            row += [status.get((cid, m), "") for m in ctx.models]
        if linear:
            row += [_number(linear.get((cid, m), (np.nan, np.nan))[k]) for k in range(len(LINEAR_SUMMARY))
                    for m in ctx.models]
        if pairs:
            if pair is None:
                row += ["no pair", "no pair", *["n/a"] * len(VERDICT_FLAGS), _number(np.nan), _number(np.nan)]
            else:
                row += [str(pair.get("transfer") or "n/a"), (str(pair.get("verdict") or "n/a"), _severity_key(pair)),
                        *[_flag(pair.get(f)) for f in VERDICT_FLAGS], _number(pair["B1"]), _number(pair["B2"])]
        mine = links.get(cid, [])
        row.append((_Markup(" ".join(f'<a href="{_e(href)}">{_e(role.replace("_", " "))}</a>'
                                     for role, href in mine)), " ".join(r for r, _ in mine)))
        rows.append(row)
    return _table(head, rows, sortable=True, left=2 + len(axes))


def write_index(ctx: Any, images: Mapping[str, bytes], path: Path, *, png_files: bool = False) -> None:
    """Write the page ``path``.

    Parameters
    ----------
    ctx : ReportContext
        The study's tables (the summary tables and the case table).
    images : mapping of str to bytes
        Figure name -> its PNG drawing, in page order (each embedded as a data URI).
    path : Path
        The HTML file to write.
    png_files : bool
        Whether each figure is also a file ``<name>.png`` beside ``path`` (the case table then
        links to those files; otherwise to the figures on the page).
    """
    figures = []
    for name, png in images.items():
        data = base64.b64encode(png).decode("ascii")
        words = caption(ctx, name)
        figures.append(f'<figure id="{_e(name)}"><img alt="{_e(words)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>{_e(words)}'
                       f"</figcaption></figure>")
    nav = "<ol>" + "".join(f'<li><a href="#{_e(name)}">{_e(caption(ctx, name))}</a></li>'
                           for name in images) + "</ol>"
    title = f"clfstudy report: {ctx.name}"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{_STYLE}</style></head>
<body>
<h1>{_e(title)}</h1>
<p>{_e(ctx.description)}</p>
<p id="warn"></p>
<p>{len(ctx.cases)} cases, {len(ctx.runs)} runs, models {_e(', '.join(ctx.models))};
results status {_e(ctx.manifest.get('status', 'unknown'))}; drawn by clfstudy {_e(__version__)}.
The tables of the study are <code>runs.parquet</code> and <code>pairs.parquet</code> beside this
directory; <code>report.pdf</code> has the same pages.</p>
<h2>Summary</h2>
{_summary(ctx)}
<h2>Figures</h2>
<nav>{nav}</nav>
{''.join(figures)}
<h2>Cases</h2>
<p>Click a column heading to sort; type words to show only the cases whose row has them all.</p>
<input id="filter" type="search" placeholder="filter the cases, e.g. adequate 9300" aria-label="filter the cases">
<span id="shown">{len(ctx.cases)} of {len(ctx.cases)} cases shown</span>
<div id="cases">{_cases(ctx, list(images), files=png_files)}</div>
<script>{_SCRIPT}</script>
</body></html>
"""
    write_bytes_atomic(page.encode("utf-8"), path)  # a new file, never through a link
