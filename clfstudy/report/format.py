"""How a page of the report looks and how the tables' values read on it.

The appearance: the matplotlib settings :data:`RC` applied around the drawing, the colour of
each model (:data:`MODEL_COLORS`), empty :class:`~matplotlib.figure.Figure` pages, notes, and
monospace text blocks and pages (:func:`text_page`) placed by line counts.

The values, without drawing: helpers that turn cells of runs / pairs into keys, compact numbers
and labels with units (:func:`fmt_num`, :func:`unit_label`, :func:`value_text`), numeric
columns (:func:`numeric_column`, :func:`b3_max`), flags (:func:`flag_value`, :func:`truthy`)
and the text of a pair's verdict.
"""
from __future__ import annotations

import json
import math
import numbers
import textwrap
from typing import Sequence, Any, Mapping
import warnings

from matplotlib.figure import Figure
import numpy as np
import pandas as pd

from .. import adequacy, store
from ..sim.aircraft import NOMINAL_CASE


# --------------------------------------------------------------------------- #
# Pages and fonts
# --------------------------------------------------------------------------- #
PNG_DPI = 110
"""Resolution of the PNGs [dots per inch]: a 15 in page is 1650 px wide, readable at 100 %."""
PAGE_SIZE = (15.0, 10.0)
"""Size of a page [in] (PDF, PNG and SVG): room for the twelve panels of a case page; a
figure is larger only when its content needs it (a long text page, many small multiples)."""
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
    # Titles at the top of their axes: the automatic placement measures every tick label of
    # the y axis for each title at each drawing (a sixth of a case page); no panel has tick
    # labels above it, and the one with an offset text above it pads its title.
    "axes.titley": 1.0,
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


TITLE_LINE_IN = 0.24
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
    top = 1.0 - (0.45 + TITLE_LINE_IN * title_lines) / height  # and the panels' own titles
    bottom = (bottom_in + (0.4 if legend else 0.0)) / height
    fig.subplots_adjust(left=left, right=right, top=top, bottom=bottom, wspace=wspace, hspace=hspace)
    return fig


def text_width_in(texts: Sequence[str], size: float, *, bold: bool = False) -> float:
    """Width [in] of the widest of ``texts`` (each line) in the default font at ``size`` pt.

    Measured by matplotlib's :class:`~matplotlib.textpath.TextToPath` on the font the figures
    use (unhinted, as :data:`RC` draws them; no renderer, no figure): the fixed margins of a
    page leave exactly the room its tick labels need.
    """
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextToPath

    lines = [line for t in texts if t for line in str(t).split("\n") if line]
    if not lines:
        return 0.0
    prop = FontProperties(weight="bold" if bold else "normal", size=size)
    measure = TextToPath().get_text_width_height_descent
    return max(measure(line, prop, ismath=False)[0] for line in lines) / 72.0  # [pt] -> [in]


def grid_margins(fig: Figure, nrows: int, ncols: int, *, left_in: float, right_in: float,
                 top_in: float, bottom_in: float, wgap_in: float, hgap_in: float,
                 width_ratios: Sequence[float] | None = None) -> dict[str, float]:
    """The ``subplots_adjust`` / ``add_gridspec`` parameters of a grid placed by inches.

    ``left_in`` .. ``bottom_in`` are the figure's margins around the panels, ``wgap_in`` and
    ``hgap_in`` the gaps between neighbouring panels (their tick labels, titles): a page laid
    out once by its own label sizes, not by a layout engine that measures every artist.
    """
    width, height = fig.get_size_inches()
    inner_w = max(width - left_in - right_in, 0.2 * width)
    inner_h = max(height - top_in - bottom_in, 0.2 * height)
    panel_w = max((inner_w - (ncols - 1) * wgap_in) / ncols, 0.05 * width)  # the mean width
    panel_h = max((inner_h - (nrows - 1) * hgap_in) / nrows, 0.05 * height)
    return dict(left=left_in / width, right=1.0 - right_in / width, bottom=bottom_in / height,
                top=1.0 - top_in / height, wspace=wgap_in / panel_w, hspace=hgap_in / panel_h)


TICK_PAD_IN = 0.1
"""Room of a tick mark and its label's pad [in] (3.5 + 3.5 pt)."""
LABEL_LINE_IN = 0.22
"""Room of an axis label line [in] (10 pt with its pad)."""
TICK_LINE_IN = 0.19
"""Height of a line of tick labels [in] (9.5 pt with descent)."""
TITLE_IN = 0.26
"""Room of one line of a panel title above its axes [in] (10.5 pt with its pad)."""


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


LIMITS = {"B1": adequacy.B1_LIMIT, "B2": adequacy.B2_LIMIT, "B3": adequacy.B3_LIMIT,
          "B4": adequacy.B4_LIMIT}
"""Pass limits of the bounded-difference metrics [-]."""

FLAT_NOMINAL = {f"{g}.{k}": v for g, sub in NOMINAL_CASE.items() for k, v in sub.items()}


# --------------------------------------------------------------------------- #
# Values and labels
# --------------------------------------------------------------------------- #
def _plain(value: Any) -> Any:
    """Arrays (a list column read by pandas: arrays of arrays) -> nested Python lists."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.dtype == object else value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def hashable(value: Any) -> Any:
    """A value usable as a dict key: NaN / NA -> None, numpy scalars -> Python, lists -> JSON."""
    if isinstance(value, (np.ndarray, list, tuple)):
        return json.dumps(_plain(value), sort_keys=True)
    if value is None or value is pd.NA:
        return None
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.ndarray):  # a list column read back through pandas
        value = value.tolist()
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True, default=lambda v: v.tolist())
    return value


def is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def fmt_num(x: Any, digits: int = 4) -> str:
    """A compact number: ``45200``, ``0.3``, ``1.11``, ``1e-07``, ``n/a`` for NaN."""
    if x is None:
        return "n/a"
    if not is_number(x):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "n/a" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.{digits}g}"


def unit_label(column: str) -> str:
    """The unit of an input or pair column for a label (``-`` for dimensionless)."""
    if column == "engine.schedule":
        return "kN, step time s"
    unit = store.unit_of(column)
    return "-" if unit in (None, "1") else unit


BELIEF_PREFIX = "controller."
"""Inputs under this prefix are the controller's beliefs, not the plant's values."""


def input_label(column: str) -> str:
    """The name of an input in labels: ``belief: mass`` for ``controller.aircraft.mass``."""
    if column.startswith(BELIEF_PREFIX):
        return "belief: " + column[len(BELIEF_PREFIX):].split(".", 1)[-1]
    return column


def _schedule_text(text: str) -> str:
    """``[[0, 45200], [5, 33900]]`` -> ``45.2→33.9 kN @5 s``."""
    try:
        steps = json.loads(text)
        thrust = [f"{float(p) / 1e3:.4g}" for _, p in steps]
        times = [f"{float(t):.4g}" for t, _ in steps]
    except (TypeError, ValueError):
        return str(text)
    if len(steps) == 1:
        return f"{thrust[0]} kN"
    parts = [thrust[0]] + [f"{p}@{t}" for p, t in zip(thrust[1:], times[1:])]
    if len(steps) == 2:
        return f"{thrust[0]}→{thrust[1]} kN @{times[1]} s"
    return "→".join(parts) + " kN@s"


def value_text(column: str, value: Any) -> str:
    value = hashable(value)
    if value is None:
        return "n/a"
    if column == "engine.schedule" and isinstance(value, str):
        return _schedule_text(value)
    return fmt_num(value)


# --------------------------------------------------------------------------- #
# Numeric columns and flags
# --------------------------------------------------------------------------- #
def _finite(values: Any) -> np.ndarray:
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)
    return arr[np.isfinite(arr)]


def numeric_column(frame: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric column as float (NaN where missing or not a number)."""
    if name not in frame:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)


def b3_max(pairs: pd.DataFrame, channels: Sequence[str]) -> np.ndarray:
    cols = [f"B3_{ch}" for ch in channels if f"B3_{ch}" in pairs]
    if not cols:
        return np.full(len(pairs), np.nan)
    block = np.column_stack([numeric_column(pairs, c) for c in cols])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(block, axis=1)


def flag_value(frame: pd.DataFrame, column: str) -> pd.Series:
    """A flag column as bool (missing: False)."""
    if column not in frame:
        return pd.Series(False, index=frame.index)
    values = frame[column]
    if values.dtype == bool:  # the stored flags: no per-value conversion
        return values.astype(bool)
    return values.map(lambda v: bool(v) if hashable(v) is not None else False).astype(bool)


def non_discriminating(pairs: pd.DataFrame) -> list[str]:
    """The checks that pass in every pair: in this study they did not discriminate."""
    if pairs is None or not len(pairs):
        return []
    return [c for c in adequacy.CHECKS if f"{c}_pass" in pairs and bool(flag_value(pairs, f"{c}_pass").all())]


# --------------------------------------------------------------------------- #
# Verdicts
# --------------------------------------------------------------------------- #
def adequacy_text(pair: Mapping) -> str:
    """The pair's adequacy in words (adequate / not adequate / unknown, with the failed checks)."""
    if not pair:
        return "no pair"
    failed = [c for c in adequacy.CHECKS if f"{c}_pass" in pair and hashable(pair[f"{c}_pass"]) is not None
              and not truthy(pair[f"{c}_pass"])]
    if "adequate" in pair and hashable(pair["adequate"]) is None and not failed:
        return "adequacy unknown (" + (pair.get("reason") or "too few valid times") + ")"
    if truthy(pair.get("adequate")):
        return "adequate" + (f" (fails {', '.join(failed)}, outside the verdict)" if failed else "")
    return "not adequate" + (f" (fails {', '.join(failed)})" if failed else "")


def truthy(value: Any) -> bool:
    value = hashable(value)
    return bool(value) if value is not None else False


def worst_channel(pair: Mapping, channels: Sequence[str]) -> str:
    best, name = -np.inf, ""
    for ch in channels:
        v = pair.get(f"B1_{ch}")
        v = float(v) if is_number(hashable(v)) else np.nan
        if np.isfinite(v) and v > max(best, 0.0):  # no worst channel when all are 0
            best, name = v, ch
    return name
