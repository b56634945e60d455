"""Writing figures to the report's files (PDF pages, PNG, SVG) with matplotlib's own writers.

Each figure of the registry is built once and saved by :meth:`Figure.savefig` in every
format asked for: a page of ``report.pdf`` (:class:`~matplotlib.backends.backend_pdf.PdfPages`,
vector, its text in embedded TrueType fonts, so it can be selected and searched),
``<name>.png`` (Agg at :data:`.format.PNG_DPI`) and ``<name>.svg``.  The figures are drawn
one after the other in the calling process: no child process, nothing forked.
"""
from __future__ import annotations

from contextlib import ExitStack
import io
import logging
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import matplotlib
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from ..store import atomic_file, check_inside, write_bytes_atomic
from .format import PAGE_SIZE, PNG_DPI, RC, figure, note

__all__ = ["FILE_FORMATS", "SAVE_RC", "DrawnFigures", "draw_figures", "save_figure"]

log = logging.getLogger(__name__)


FILE_FORMATS = ("png", "pdf", "svg")
"""Formats a figure is saved in (the suffix of its file)."""
SAVE_RC = {
    "pdf.fonttype": 42,  # TrueType, embedded (subset): text stays text in the PDF
    "svg.fonttype": "path",  # glyphs as outlines: the SVG looks the same without the fonts
    "svg.hashsalt": "clfstudy",  # the same figure gives the same SVG
}
"""Matplotlib settings of the writers, on top of :data:`.format.RC`."""


class DrawnFigures(NamedTuple):
    """What :func:`draw_figures` drew."""

    names: list[str]
    """The figures drawn, in page order."""
    png: dict[str, bytes]
    """Name -> PNG drawing (when asked for)."""


def _error_page(name: str, exc: BaseException) -> Figure:
    fig = figure(PAGE_SIZE)
    ax = fig.add_subplot()
    ax.set_axis_off()
    note(ax, f"figure {name!r} could not be drawn:\n{type(exc).__name__}: {exc}", color="#b22222")
    return fig


def _png_bytes(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=PNG_DPI)
    return buffer.getvalue()


def draw_figures(ctx: Any, figures: Mapping[str, Callable[[Any], Figure | None]], out: Path, *,
                 formats: Sequence[str], pdf_name: str = "report.pdf",
                 metadata: Mapping[str, str] | None = None, keep_png: bool = False,
                 strict: bool = False) -> DrawnFigures:
    """Build every figure of ``figures`` once and save it in each of ``formats`` under ``out``.

    Parameters
    ----------
    ctx : ReportContext
        Passed to each figure function.
    figures : mapping of str to callable
        Name -> function(ctx) returning a Figure, or None when it does not apply.
    out : Path
        An existing directory: ``out/<pdf_name>`` (one page per drawn figure, in order),
        ``out/<name>.png``, ``out/<name>.svg``.
    formats : sequence of {"pdf", "png", "svg"}
        What to write.
    pdf_name : str
        The PDF's file name.
    metadata : mapping, optional
        The PDF's document information (``Title``, ``Creator``, ...).
    keep_png : bool
        Also return each figure's PNG drawing (e.g. for ``index.html``), drawn even when
        ``"png"`` is not in ``formats``.
    strict : bool
        Raise when a figure fails instead of drawing a page that says so.

    Returns
    -------
    DrawnFigures
        The names drawn, in order, and name -> PNG bytes (empty unless ``keep_png``).

    Raises
    ------
    RuntimeError
        With ``strict``, the first figure that failed (its error chained).
    """
    bad = [f for f in formats if f not in FILE_FORMATS]
    if bad:
        raise ValueError(f"formats: {bad} given; expected some of {list(FILE_FORMATS)}")
    names: list[str] = []
    pngs: dict[str, bytes] = {}
    # The PDF's fonts are embedded when it is closed: inside the settings, as the drawing.
    # Warnings of the drawing are logged (one line each), never printed with source paths.
    with warnings.catch_warnings(record=True) as caught, matplotlib.rc_context({**RC, **SAVE_RC}), \
            ExitStack() as stack:
        warnings.simplefilter("always")
        pdf = (stack.enter_context(PdfPages(stack.enter_context(atomic_file(out / pdf_name)),
                                            metadata=dict(metadata or {})))
               if "pdf" in formats else None)
        for name, make in figures.items():
            try:
                fig = make(ctx)
            except Exception as exc:  # noqa: BLE001 - one broken figure keeps the others
                if strict:
                    raise RuntimeError(f"figure {name} failed: {type(exc).__name__}: {exc}") from exc
                # one line (the figure's page says it too); the traceback only with -v
                log.warning("figure %s could not be drawn: %s: %s", name, type(exc).__name__,
                            " ".join(str(exc).split())[:200])
                log.debug("figure %s failed", name, exc_info=True)
                fig = _error_page(name, exc)
            if fig is None:
                continue
            if pdf is not None:
                pdf.savefig(fig)
            if "png" in formats or keep_png:
                data = _png_bytes(fig)
                if "png" in formats:
                    write_bytes_atomic(data, out / f"{name}.png")
                if keep_png:
                    pngs[name] = data
            if "svg" in formats:
                with atomic_file(out / f"{name}.svg") as fh:
                    fig.savefig(fh, format="svg")
            names.append(name)
    _log_warnings(caught)
    return DrawnFigures(names, pngs)


def _log_warnings(caught: list) -> None:
    """The warnings of the drawing (matplotlib's, numpy's...) as one line each on the clfstudy
    logger (debug: they concern the drawing, not the results), without source paths."""
    seen = set()
    for w in caught:
        line = f"{w.category.__name__}: {' '.join(str(w.message).split())[:200]}"
        if line not in seen:
            seen.add(line)
            log.debug("while drawing the report: %s", line)


def save_figure(fig: Figure, path: str | os.PathLike, *, root: str | os.PathLike | None = None) -> Path:
    """Save one figure to ``path`` in the format its suffix names (:data:`FILE_FORMATS`).

    The file is written beside ``path`` under a new temporary name and moved into place
    (:func:`clfstudy.store.atomic_file`: an interrupted save leaves no half-written file, and a
    symbolic link at ``path`` is replaced, never written through).

    Parameters
    ----------
    fig : Figure
    path : path
        The file; its suffix names the format.
    root : path, optional
        The directory the file must lie in, with no link on the way (e.g. the results
        directory of ``report/case-<id>.png``).

    Raises
    ------
    ValueError
        The suffix is not one of ``.png``, ``.pdf``, ``.svg``.
    clfstudy.store.ResultsError
        ``path`` is not inside ``root`` or a link lies on the way.
    """
    path = Path(path)
    kind = path.suffix.lower().lstrip(".")
    if kind not in FILE_FORMATS:
        raise ValueError(f"{path}: cannot tell the format from the suffix "
                         f"{path.suffix or '(none)'!r}; name the file with one of "
                         f"{', '.join('.' + f for f in FILE_FORMATS)}")
    if root is not None:
        check_inside(path, root)  # before a directory is made
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, root=root) as fh, matplotlib.rc_context({**RC, **SAVE_RC}):
        fig.savefig(fh, format=kind, **({"dpi": PNG_DPI} if kind == "png" else {}))
    return path
