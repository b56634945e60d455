"""The registry of figures, drawing them to PNG in parallel, the PDF of the same pages, and
``report/index.html`` (:func:`.build.build_report` calls them).

A PDF whose pages are PNG images, written without decoding them.

A PNG's image data (its IDAT chunks) is a zlib stream of filtered rows; PDF's
``FlateDecode`` filter with the PNG predictors (``/Predictor 15``) reads exactly that.
So each page is the PNG's own bytes, placed at its drawing size: writing the PDF of a
report costs no rendering and no compression.  Only 8-bit, non-interlaced RGB or
grayscale PNGs are passed through; anything else is decoded and recompressed.

Drawing the registry's figures to PNG, in parallel, and the PDF made of the same pages.

Each figure is drawn once: rendered by Agg to ``<name>.png``, and the PDF page is that
rendering (one image per page, at :data:`.format.PNG_DPI`), so a page costs one drawing,
not one for each format.  With ``jobs > 1`` the figures are shared between this process
and forked children (they inherit the loaded context, so they start in milliseconds),
each taking the next figure, longest first, from one queue; who draws a figure does not
change it.

``report/index.html``: one static, self-contained page of the report.

The summary tables, every figure (the PNG drawings, embedded as data URIs so the page is
one file that needs no network) and a per-case table a reader sorts by clicking a column
heading.  A few lines of plain JavaScript sort the table and flag an image that did not
load (``data-images`` on the page root says how many loaded); no framework, no request.
"""
from __future__ import annotations

import base64
from functools import partial
import gc
import html
import json
import logging
import math
import os
from pathlib import Path
import struct
import time
import traceback
from typing import Mapping, Sequence, Any, Callable
import zlib

import matplotlib
from matplotlib.figure import Figure
import numpy as np

from .. import adequacy
from ..trajectory import STATUSES
from ..version import __version__
from .cases import fig_case, fig_seed_envelopes, fig_seed_pass
from .context import ROLES, ReportContext
from .format import (PAGE_SIZE, PNG_DPI, RC, figure, note, numeric_column, flag_value, fmt_num,
                     verdict_text)
from .maps import (fig_adequacy_map, MAX_AXIS_PAGES, fig_along_axis, fig_outcome_map,
                   fig_boundary_axes, fig_boundary_map, fig_sensitivity)
from .pages import fig_provenance, fig_summary, fig_distributions, fig_topology
from .render import PNG_SIGNATURE, save_png

__all__ = ["write_pdf", "png_image", "draw_pngs", "pdf_from_pngs", "FIGURE_COST", "MAX_JOBS",
           "write_index", "FIGURES"]


_COLOR_SPACES = {0: ("/DeviceGray", 1), 2: ("/DeviceRGB", 3)}


def png_image(data: bytes) -> tuple[int, int, str, int, bytes, bool]:
    """``(width, height, colour space, colours, data, predicted)`` of a PNG for a PDF image.

    ``predicted`` is True when ``data`` is the PNG's own IDAT stream (PNG predictors).
    """
    if data[:8] != PNG_SIGNATURE:
        raise ValueError("not a PNG file")
    pos, idat, header = 8, [], None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None:
        raise ValueError("PNG without a header")
    width, height, depth, color, _, _, interlace = header
    if depth == 8 and interlace == 0 and color in _COLOR_SPACES:
        space, colours = _COLOR_SPACES[color]
        return width, height, space, colours, b"".join(idat), True
    import io

    import numpy as np
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        pixels = np.ascontiguousarray(np.asarray(im.convert("RGB")))
    return width, height, "/DeviceRGB", 3, zlib.compress(pixels.tobytes(), 6), False


def _text(value: str) -> bytes:
    """A PDF text string (UTF-16BE with a byte-order mark, as hex)."""
    return b"<FEFF" + value.encode("utf-16-be").hex().upper().encode() + b">"


def write_pdf(pngs: Sequence[Path], path: Path, *, dpi: float,
              metadata: Mapping[str, str] | None = None) -> None:
    """Write ``path``: one page per PNG, each ``width / dpi`` by ``height / dpi`` inches."""
    objects: list[bytes] = []  # object k + 1 is objects[k]

    def add(body: bytes) -> int:
        objects.append(body)
        return len(objects)

    catalog = add(b"")  # filled in below, once the page tree exists
    tree = add(b"")
    kids = []
    for png in pngs:
        width, height, space, colours, stream, predicted = png_image(Path(png).read_bytes())
        parms = (f"/DecodeParms << /Predictor 15 /Colors {colours} /BitsPerComponent 8 "
                 f"/Columns {width} >> " if predicted else "")
        image = add(f"<< /Type /XObject /Subtype /Image /Width {width} /Height {height} "
                    f"/ColorSpace {space} /BitsPerComponent 8 /Filter /FlateDecode {parms}"
                    f"/Length {len(stream)} >>\nstream\n".encode() + stream + b"\nendstream")
        w_pt, h_pt = width * 72.0 / dpi, height * 72.0 / dpi
        content = f"q {w_pt:.4f} 0 0 {h_pt:.4f} 0 0 cm /Im0 Do Q".encode()
        contents = add(f"<< /Length {len(content)} >>\nstream\n".encode() + content + b"\nendstream")
        kids.append(add(f"<< /Type /Page /Parent {tree} 0 R /MediaBox [0 0 {w_pt:.4f} {h_pt:.4f}] "
                        f"/Resources << /XObject << /Im0 {image} 0 R >> >> "
                        f"/Contents {contents} 0 R >>".encode()))
    objects[catalog - 1] = f"<< /Type /Catalog /Pages {tree} 0 R >>".encode()
    objects[tree - 1] = (f"<< /Type /Pages /Kids [{' '.join(f'{k} 0 R' for k in kids)}] "
                         f"/Count {len(kids)} >>").encode()
    info = add(b"<< " + b" ".join(b"/" + key.encode() + b" " + _text(str(value))
                                  for key, value in (metadata or {}).items()) + b" >>")
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for number, body in enumerate(objects, 1):
        offsets.append(len(out))
        out += f"{number} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{offset:010d} 00000 n \n".encode() for offset in offsets)
    out += (f"trailer\n<< /Size {len(objects) + 1} /Root {catalog} 0 R /Info {info} 0 R >>\n"
            f"startxref\n{xref}\n%%EOF\n").encode()
    Path(path).write_bytes(bytes(out))


log = logging.getLogger(__name__)


MAX_JOBS = 2
"""Processes that draw the figures by default (this one and a forked child): the report is
drawn right after a study, on the same cores."""
FIGURE_COST = {"case_": 3.0, "topology": 2.5, "summary": 2.0, "distributions": 2.0,
               "outcome_map": 2.0, "adequacy_map": 1.5, "along_axis_": 1.3, "provenance": 1.0}
"""Relative drawing cost of a figure (by name prefix; 1 otherwise), measured on the robust
study: the drawers take the figures longest first, so that none is left with a long one at
the end."""


def _cost(name: str) -> float:
    return next((c for prefix, c in FIGURE_COST.items() if name.startswith(prefix)), 1.0)


def _error_page(name: str, exc: BaseException) -> Figure:
    fig = figure(PAGE_SIZE)
    ax = fig.add_subplot()
    ax.set_axis_off()
    note(ax, f"figure {name!r} could not be drawn:\n{type(exc).__name__}: {exc}", color="#b22222")
    return fig


def _draw_names(ctx: Any, figures: Mapping[str, Callable], names: Any, out: Path,
                strict: bool) -> dict[str, str]:
    """Draw ``names`` (an iterable, taken one at a time) to ``out/<name>.png``; name ->
    "drawn", "none" or "error: <traceback>"."""
    status: dict[str, str] = {}
    with matplotlib.rc_context(RC):
        for name in names:
            start = time.perf_counter()
            try:
                fig = figures[name](ctx)
            except Exception as exc:  # noqa: BLE001 - one broken figure keeps the others
                if strict:
                    status[name] = "error: " + traceback.format_exc()
                    break
                log.exception("figure %s failed", name)
                fig = _error_page(name, exc)
            if fig is None:
                status[name] = "none"
                continue
            built = time.perf_counter()
            save_png(fig, out / f"{name}.png")
            status[name] = "drawn"
            log.debug("figure %s: built in %.3f s, drawn in %.3f s (process %d)", name,
                      built - start, time.perf_counter() - built, os.getpid())
            del fig
            gc.collect()  # the page's reference cycles, once (automatic collection is off)
    return status


def _taken(read: int, names: Sequence[str]):
    """The names whose index this process reads from the shared pipe ``read``, one at a time.

    A read of one byte from a pipe is atomic: each index goes to exactly one of the
    processes reading it, whichever is free first.
    """
    while True:
        byte = os.read(read, 1)
        if not byte:
            return
        yield names[byte[0]]


def draw_pngs(ctx: Any, figures: Mapping[str, Callable], out: Path, *, strict: bool = False,
              jobs: int | None = None) -> list[str]:
    """Draw every figure of ``figures`` to ``out/<name>.png``; return the drawn names in order.

    With ``jobs > 1`` this process and ``jobs - 1`` forked children take the figures from one
    queue, longest first (:data:`FIGURE_COST`), each the next one when it is free.

    Raises
    ------
    RuntimeError
        With ``strict``, the first figure that failed (its traceback in the message).
    """
    names = list(figures)
    jobs = min(MAX_JOBS if jobs is None else max(1, int(jobs)), len(names), os.cpu_count() or 1)
    # The loaded modules and tables outlive the drawing: frozen, the collector does not walk
    # them again; and a page's garbage is collected once when it is written, not by the
    # hundreds of automatic collections its artists would trigger (together a tenth of
    # the drawing time).
    enabled, freeze = gc.isenabled(), gc.get_freeze_count() == 0  # a caller's freeze stays as it is
    if freeze:
        gc.freeze()
    gc.disable()
    try:
        status = _draw_all(ctx, figures, names, out, strict, jobs)
    finally:
        if freeze:
            gc.unfreeze()
        if enabled:
            gc.enable()
    for name, state in status.items():
        if state.startswith("error: "):
            raise RuntimeError(f"figure {name or '?'} failed:\n{state[len('error: '):]}")
    return [n for n in names if status.get(n) == "drawn"]


def _draw_all(ctx: Any, figures: Mapping[str, Callable], names: list[str], out: Path, strict: bool,
              jobs: int) -> dict[str, str]:
    if jobs <= 1 or not hasattr(os, "fork") or len(names) > QUEUE_LIMIT:
        status = _draw_names(ctx, figures, names, out, strict)
    else:
        order = sorted(range(len(names)), key=lambda i: -_cost(names[i]))  # stable: page order
        queue, feed = os.pipe()
        os.write(feed, bytes(order))  # a few bytes: within the pipe's buffer
        os.close(feed)
        children = []
        for _ in range(jobs - 1):
            read, write = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: draw what it takes, report, leave without cleanup handlers
                code = 0
                try:
                    os.close(read)
                    payload = _draw_names(ctx, figures, _taken(queue, names), out, strict)
                except BaseException:  # noqa: BLE001 - reported to the parent
                    payload, code = {"": "error: " + traceback.format_exc()}, 1
                try:
                    with os.fdopen(write, "w") as fh:
                        json.dump(payload, fh)
                finally:
                    os._exit(code)
            os.close(write)
            children.append((pid, read))
        try:
            status = _draw_names(ctx, figures, _taken(queue, names), out, strict)
        finally:
            os.close(queue)
        for pid, read in children:
            with os.fdopen(read) as fh:
                text = fh.read()
            os.waitpid(pid, 0)
            status.update(json.loads(text) if text else {"": "error: a drawing process died"})
    return status


QUEUE_LIMIT = 255
"""Figures the shared queue holds at most (one byte per index)."""


def pdf_from_pngs(pngs: Sequence[Path], path: Path, *, metadata: Mapping[str, str]) -> None:
    """A PDF with one page per PNG, each page the image at :data:`PNG_DPI` (its drawn size)."""

    write_pdf(pngs, path, dpi=PNG_DPI, metadata=metadata)


_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1500px;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:right}th{background:#f3f3f3}td.t,th.t{text-align:left}
table.sortable th{cursor:pointer}table.sortable th:after{content:" \\2195";color:#999}
figure{margin:1em 0 2em}figure img{max-width:100%;border:1px solid #ddd}
.broken{outline:3px solid #b22222}#warn{color:#b22222;font-weight:bold}
nav a{margin-right:1em}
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
            cells.append(f'<td class="t"{attr}>{_e(text)}</td>' if i < left
                         else f"<td{attr}>{_e(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table{cls}><thead><tr>{ths}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _summary(ctx: Any) -> str:
    runs = ctx.runs
    parts = []
    rows = []
    for model in ctx.models:
        status = runs.loc[runs["model"].astype(object) == model, "status"].astype(object)
        rows.append([model] + [int((status == s).sum()) for s in STATUSES])
    parts.append("<h3>Runs by status</h3>" + _table(["model", *STATUSES], rows))
    if ctx.has_pairs:
        p = ctx.pairs
        verdicts = [[v, int(flag_value(p, v).sum()), len(p)] for v in ("bounded", "equivalent", "adequate")]
        parts.append("<h3>Verdicts</h3>" + _table(["verdict", "pairs", "of"], verdicts))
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


def _cases(ctx: Any) -> str:
    axes = list(ctx.axes.values())
    status = {(c, m): s for c, m, s in zip(ctx.runs["case_id"].astype(object),
                                           ctx.runs["model"].astype(object),
                                           ctx.runs["status"].astype(object))}
    pairs = {}
    if ctx.has_pairs:
        p = ctx.pairs
        b1, b2 = numeric_column(p, "B1"), numeric_column(p, "B2")
        wanted = ["case_id", "adequate"] + [f"{c}_pass" for c in adequacy.CHECKS]
        for i, rec in enumerate(p[[c for c in wanted if c in p]].to_dict("records")):
            pairs[rec["case_id"]] = (b1[i], b2[i], verdict_text(rec))
    head = ["#", "case id"] + [ax.name for ax in axes] + [f"status {m}" for m in ctx.models]
    if pairs:
        head += ["B1", "B2", "verdict"]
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
        row += [status.get((cid, m), "") for m in ctx.models]
        if pairs:
            b1, b2, verdict = pairs.get(cid, (np.nan, np.nan, "no pair"))
            row += [_number(b1), _number(b2), verdict]
        rows.append(row)
    return _table(head, rows, sortable=True, left=2 + len(axes))


def write_index(ctx: Any, pngs: Sequence[Path], path: Path) -> None:
    """Write the page: summary tables, every figure in ``pngs`` (embedded), the case table."""
    figures = []
    for png in pngs:
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        figures.append(f'<figure id="{_e(png.stem)}"><img alt="{_e(png.stem)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>{_e(png.stem)}'
                       f"</figcaption></figure>")
    nav = " ".join(f'<a href="#{_e(p.stem)}">{_e(p.stem)}</a>' for p in pngs)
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
<p>Click a column heading to sort.</p>
{_cases(ctx)}
<script>{_SCRIPT}</script>
</body></html>
"""
    path.write_text(page, encoding="utf-8")


FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    "boundary_map": fig_boundary_map,
    "boundary_axes": fig_boundary_axes,
    "sensitivity": fig_sensitivity,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    "distributions": fig_distributions,
    "topology": fig_topology,
    **{f"along_axis_{k + 1}": partial(fig_along_axis, index=k) for k in range(MAX_AXIS_PAGES)},
    "seed_envelopes": fig_seed_envelopes,
    "seed_pass": fig_seed_pass,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""

