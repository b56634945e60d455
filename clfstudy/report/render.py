"""Drawing the registry's figures to PNG, in parallel, and the PDF made of the same pages.

Each figure is drawn once: rendered by Agg to ``<name>.png``, and the PDF page is that
rendering (one image per page, at :data:`.style.PNG_DPI`), so a page costs one drawing,
not one for each format.  With ``jobs > 1`` the figures are shared between this process
and forked children (they inherit the loaded context, so they start in milliseconds);
who draws a figure does not change it.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import traceback
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from .style import PAGE_SIZE, PNG_DPI, RC, figure, note

log = logging.getLogger(__name__)

__all__ = ["draw_pngs", "pdf_from_pngs", "FIGURE_COST", "MAX_JOBS"]

MAX_JOBS = 2
"""Processes that draw the figures by default (this one and a forked child): the report is
drawn right after a study, on the same cores."""
FIGURE_COST = {"case_": 3.0, "distributions": 2.0, "adequacy_map": 1.5, "outcome_map": 1.5,
               "topology": 1.5, "summary": 1.0, "provenance": 0.5}
"""Relative drawing cost of a figure (by name prefix), to share the figures evenly; 1 otherwise."""


def _cost(name: str) -> float:
    return next((c for prefix, c in FIGURE_COST.items() if name.startswith(prefix)), 1.0)


def _error_page(name: str, exc: BaseException) -> Figure:
    fig = figure(PAGE_SIZE)
    ax = fig.add_subplot()
    ax.set_axis_off()
    note(ax, f"figure {name!r} could not be drawn:\n{type(exc).__name__}: {exc}", color="#b22222")
    return fig


def _draw_share(ctx: Any, figures: Mapping[str, Callable], names: Sequence[str], out: Path,
                strict: bool) -> dict[str, str]:
    """Draw ``names`` to ``out/<name>.png``; name -> "drawn", "none" or "error: <traceback>"."""
    status: dict[str, str] = {}
    with matplotlib.rc_context(RC):
        for name in names:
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
            save_png(fig, out / f"{name}.png")
            status[name] = "drawn"
    return status


PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNGs: a fraction of the default level's encoding time; the plots are
mostly flat colour, so the files grow little."""


def save_png(fig: Figure, path: Path) -> None:
    """Render ``fig`` once (Agg) to an 8-bit RGB PNG (the PDF embeds these bytes as they are)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=PNG_DPI)
    width, height = (int(x * PNG_DPI) for x in fig.get_size_inches())
    raw = buf.getvalue()
    if width * height * 4 != len(raw):  # pragma: no cover - a renderer that rounds otherwise
        fig.savefig(path, dpi=PNG_DPI)
        return
    Image.frombuffer("RGBA", (width, height), raw, "raw", "RGBA", 0, 1).convert("RGB").save(
        path, "PNG", compress_level=PNG_COMPRESS_LEVEL)


def _shares(names: Sequence[str], jobs: int) -> list[list[str]]:
    """Names shared between ``jobs`` drawers, greedily by cost (largest first)."""
    shares: list[list[str]] = [[] for _ in range(jobs)]
    load = [0.0] * jobs
    for name in sorted(names, key=_cost, reverse=True):
        i = int(np.argmin(load))
        shares[i].append(name)
        load[i] += _cost(name)
    return shares


def draw_pngs(ctx: Any, figures: Mapping[str, Callable], out: Path, *, strict: bool = False,
              jobs: int | None = None) -> list[str]:
    """Draw every figure of ``figures`` to ``out/<name>.png``; return the drawn names in order.

    Raises
    ------
    RuntimeError
        With ``strict``, the first figure that failed (its traceback in the message).
    """
    names = list(figures)
    jobs = min(MAX_JOBS if jobs is None else max(1, int(jobs)), len(names), os.cpu_count() or 1)
    if jobs <= 1 or not hasattr(os, "fork"):
        status = _draw_share(ctx, figures, names, out, strict)
    else:
        shares = _shares(names, jobs)
        children = []
        for share in shares[1:]:
            read, write = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: draw its share, report, leave without cleanup handlers
                code = 0
                try:
                    os.close(read)
                    payload = _draw_share(ctx, figures, share, out, strict)
                except BaseException:  # noqa: BLE001 - reported to the parent
                    payload, code = {"": "error: " + traceback.format_exc()}, 1
                try:
                    with os.fdopen(write, "w") as fh:
                        json.dump(payload, fh)
                finally:
                    os._exit(code)
            os.close(write)
            children.append((pid, read))
        status = _draw_share(ctx, figures, shares[0], out, strict)
        for pid, read in children:
            with os.fdopen(read) as fh:
                text = fh.read()
            os.waitpid(pid, 0)
            status.update(json.loads(text) if text else {"": "error: a drawing process died"})
    for name, state in status.items():
        if state.startswith("error: "):
            raise RuntimeError(f"figure {name or '?'} failed:\n{state[len('error: '):]}")
    return [n for n in names if status.get(n) == "drawn"]


def pdf_from_pngs(pngs: Sequence[Path], path: Path, *, metadata: Mapping[str, str]) -> None:
    """A PDF with one page per PNG, each page the image at :data:`PNG_DPI` (its drawn size)."""
    from .pdf import write_pdf

    write_pdf(pngs, path, dpi=PNG_DPI, metadata=metadata)


def source_hash() -> str:
    """A hash of the report's code (a change redraws an unchanged study's report)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]
