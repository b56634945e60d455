"""Appearance of the report: page sizes, fonts, colours, and the figure and text-page helpers.

Everything here is about how a page looks, not what it shows: the matplotlib settings
:data:`RC` applied around the drawing, the colour of each model (:data:`MODEL_COLORS`),
empty :class:`~matplotlib.figure.Figure` pages, notes, and monospace text blocks and
pages (:func:`text_page`) placed by line counts.
"""
from __future__ import annotations

import textwrap
from typing import Sequence

from matplotlib.figure import Figure


# --------------------------------------------------------------------------- #
# Pages and fonts
# --------------------------------------------------------------------------- #
PNG_DPI = 110
"""Resolution of the PNGs [dots per inch]: a 13 in page is ~1430 px wide, readable at 100 %."""
PAGE_SIZE = (13.0, 8.5)
"""Size of a page [in] (PDF and PNG)."""
CASE_PAGE_SIZE = (15.0, 10.0)
"""Size of a case page [in]: twelve panels."""
RC = {
    "font.size": 10.0,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10.0,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "legend.fontsize": 9.0,
    "figure.titlesize": 12.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "hatch.linewidth": 0.8,
    # Unhinted glyphs: the default autohints every glyph, a third of the time of a text page.
    "text.hinting": "none",
}
"""Matplotlib settings of every figure (nothing smaller than 9 pt)."""
TEXT_SIZE = 9.5
"""Font size of the text pages [pt]."""
_LINE_IN = 0.165 * TEXT_SIZE / 9.5  # height of a monospace text line at linespacing 1.25 [in]
_CHAR_IN = 0.08 * TEXT_SIZE / 9.5   # width of a DejaVu Sans Mono character [in]
_MARGIN_IN = 0.3


# --------------------------------------------------------------------------- #
# Colours and line styles
# --------------------------------------------------------------------------- #
MODEL_COLORS: dict[str, str] = {"simplified": "C0", "full": "C1"}
"""The colour of each model, in every figure."""
MODEL_STYLES: dict[str, dict] = {"simplified": {"ls": "-", "lw": 1.8}, "full": {"ls": "--", "lw": 1.6}}
"""Line styles: the full model dashed, so that it does not hide an identical simplified run."""
COMMAND_STYLE = {"color": "k", "ls": ":", "lw": 1.5, "zorder": 4}
NEUTRAL_COLOR = "#5a6b7b"
"""Colour of study-wide histograms (neither model's colour)."""
MISSING_COLOR = "#d9d9d9"
"""Cells without data."""


# --------------------------------------------------------------------------- #
# Text blocks
# --------------------------------------------------------------------------- #
TEXT_WIDTH = 72
"""Characters per line of a half-page text block."""
TEXT_LINES = 46
"""Lines of a text block on a page before it is truncated."""


def wrap_text(text: str, width: int = TEXT_WIDTH, indent: str = "") -> list[str]:
    return textwrap.wrap(text, width=width, initial_indent=indent, subsequent_indent=indent) or [indent]


def clip(lines: list[str], n: int = TEXT_LINES, width: int = 2 * TEXT_WIDTH) -> list[str]:
    """At most ``n`` lines of at most ``width`` characters, saying what was left out."""
    lines = [ln if len(ln) <= width else ln[: width - 1] + "…" for ln in lines]
    if len(lines) > n:
        lines = lines[: n - 1] + [f"… ({len(lines) - n + 1} more lines)"]
    return lines


# --------------------------------------------------------------------------- #
# Figures and text pages
# --------------------------------------------------------------------------- #
def figure(size: tuple[float, float] = PAGE_SIZE) -> Figure:
    return Figure(figsize=size, layout="constrained")


_TITLE_LINE_IN = 0.24
"""Height of a line of a figure's suptitle [in] (12 pt with spacing)."""


def fixed_figure(size: tuple[float, float], *, title_lines: int = 1, legend: bool = False,
                  left: float = 0.06, right: float = 0.985, wspace: float = 0.35,
                  hspace: float = 0.45, bottom_in: float = 0.55) -> Figure:
    """A page laid out by fixed margins, not by a layout engine.

    Constrained layout measures every tick label of every panel several times; on a
    twelve-panel page that is most of the drawing time.  The margins here leave room for
    ``title_lines`` lines of suptitle and, with ``legend``, a legend row at the bottom
    (place it with ``loc="lower center"``).
    """
    fig = Figure(figsize=size)
    height = size[1]
    top = 1.0 - (0.45 + _TITLE_LINE_IN * title_lines) / height  # and the panels' own titles
    bottom = (bottom_in + (0.4 if legend else 0.0)) / height
    fig.subplots_adjust(left=left, right=right, top=top, bottom=bottom, wspace=wspace, hspace=hspace)
    return fig


def fit_title(fig: Figure, text: str) -> str:
    """``text`` with each line wrapped to the figure's width (a narrow map page cuts no title)."""
    chars = max(40, int(fig.get_figwidth() * 72 / (0.56 * RC["figure.titlesize"])))
    return "\n".join("\n".join(textwrap.wrap(line, chars) or [""]) for line in text.split("\n"))


def note(ax, text: str, **kw) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, wrap=True,
            fontsize=kw.pop("fontsize", 10.5), color=kw.pop("color", "0.3"), in_layout=False, **kw)


def text_block(ax, lines: Sequence[str], title: str | None = None) -> None:
    ax.set_axis_off()
    if title:
        ax.set_title(title, loc="left", fontweight="bold")
    # Out of the layout: the block is sized by its line count, not squeezed by the engine.
    ax.text(0.0, 1.0, "\n".join(lines), ha="left", va="top", transform=ax.transAxes,
            family="monospace", fontsize=TEXT_SIZE, linespacing=1.25, in_layout=False)


def text_color(rgba) -> str:
    r, g, b = rgba[:3]
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def text_page(title: str, columns: Sequence[tuple[str, list[str]]],
               bottom: tuple[str, list[str]] | None = None) -> Figure:
    """A page of monospace text: one or two columns, then an optional full-width block.

    Placed by line counts (no layout engine): the page grows taller when the text needs it.
    """
    width = PAGE_SIZE[0]
    top_lines = max((len(lines) for _, lines in columns), default=0)
    bottom_lines = len(bottom[1]) if bottom else 0
    need = 0.55 + _LINE_IN * (top_lines + 2 + (bottom_lines + 3 if bottom else 0)) + _MARGIN_IN
    height = max(PAGE_SIZE[1], need)
    fig = Figure(figsize=(width, height))
    fig.suptitle(title, y=1.0 - 0.15 / height, va="top")

    def block(x_in: float, y_in: float, heading: str, lines: list[str]) -> None:
        if heading:
            fig.text(x_in / width, 1.0 - y_in / height, heading, fontweight="bold", va="top",
                     fontsize=10.5)
        fig.text(x_in / width, 1.0 - (y_in + 1.3 * _LINE_IN) / height, "\n".join(lines), va="top",
                 family="monospace", fontsize=TEXT_SIZE, linespacing=1.25)

    y = 0.55
    for i, (heading, lines) in enumerate(columns):
        block(_MARGIN_IN + i * width / len(columns), y, heading, lines)
    if bottom:
        block(_MARGIN_IN, y + _LINE_IN * (top_lines + 3), bottom[0], bottom[1])
    return fig


HALF_CHARS = int((PAGE_SIZE[0] / 2 - 1.5 * _MARGIN_IN) / _CHAR_IN)
FULL_CHARS = int((PAGE_SIZE[0] - 2 * _MARGIN_IN) / _CHAR_IN)
