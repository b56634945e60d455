"""Figures of a study's stored results, and the PDF report.

:func:`build_report` opens a results directory (:func:`clfstudy.store.load`), builds one
:class:`ReportContext` (the tables, the study's axes, the cases of the case pages) and
draws the figures of the registry :data:`FIGURES` in order: one page of
``report/report.pdf`` and one ``report/<name>.png`` per figure.  A figure function takes
the context and returns a :class:`matplotlib.figure.Figure`, or None when it does not
apply (no pairs in a single-model study, no axes in a one-case study, a case role no case
fills); it never writes anything.

The figures, in page order:

* ``summary`` — counts by status and verdict, each check's passes, the worst pairs, the axes;
* ``adequacy_map`` — B1 (colour, diverging at the limit 1) and the verdict (hatching) over
  two axes, small multiples over a third, aggregated over the others;
* ``outcome_map`` — per model: tracking / lost / diverged / failed over the same axes;
* ``case_<role>`` — S against F over time for the nominal, worst adequate, worst
  inadequate and first failed cases (:data:`ROLES`, :func:`select_cases`);
* ``distributions`` — histograms of B1..B4 with their pass limits;
* ``topology`` — T4 exponents of S against F, T3 agreement per case and Jacobian time;
* ``provenance`` — the study file, versions, hashes, times.

Figures are plain ``Figure`` objects rendered by Agg: no pyplot, no global backend; the
fonts are set by a :func:`matplotlib.rc_context` around the drawing only.  The stored
tables are SI with angles in radians (``spec/study-and-results.md``); every figure shows
angles in degrees and names the unit on every axis.  The two models have the same colour
everywhere (:data:`MODEL_COLORS`).
"""
from __future__ import annotations

import json
import logging
import math
import numbers
import os
import re
import shutil
import tempfile
import textwrap
import warnings
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import matplotlib
import numpy as np
import pandas as pd
from matplotlib import colors as mcolors
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import LogFormatter, MaxNLocator

from . import adequacy, store
from .aircraft import NOMINAL_CASE
from .trajectory import MODELS, STATUSES
from .version import __version__

__all__ = [
    "FIGURES", "FORMATS", "MODEL_COLORS", "ROLES", "Axis", "ReportContext", "build_report",
    "find_axes", "make_context", "select_cases",
]

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------- #
# Appearance and tuning constants
# --------------------------------------------------------------------------- #
FORMATS = ("pdf", "png")
"""Output formats of :func:`build_report`."""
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
}
"""Matplotlib settings of every figure (nothing smaller than 9 pt)."""
TEXT_SIZE = 9.5
"""Font size of the text pages [pt]."""
_LINE_IN = 0.165 * TEXT_SIZE / 9.5  # height of a monospace text line at linespacing 1.25 [in]
_CHAR_IN = 0.08 * TEXT_SIZE / 9.5   # width of a DejaVu Sans Mono character [in]
_MARGIN_IN = 0.3

MODEL_COLORS: dict[str, str] = {"simplified": "C0", "full": "C1"}
"""The colour of each model, in every figure."""
MODEL_STYLES: dict[str, dict] = {"simplified": {"ls": "-", "lw": 1.8}, "full": {"ls": "--", "lw": 1.6}}
"""Line styles: the full model dashed, so that it does not hide an identical simplified run."""
REFERENCE_STYLE = {"color": "k", "ls": ":", "lw": 1.5, "zorder": 4}
NEUTRAL_COLOR = "#5a6b7b"
"""Colour of study-wide histograms (neither model's colour)."""

OUTCOMES = ("tracking", "not_tracking", "diverged", "solver_failed", "error")
"""Outcome classes of a run, from best to worst (the aggregate of a cell is the worst)."""
OUTCOME_LABELS = {"tracking": "tracking", "not_tracking": "lost (not tracking)",
                  "diverged": "diverged", "solver_failed": "solver failed", "error": "error"}
OUTCOME_COLORS = {"tracking": "#4daf4a", "not_tracking": "#ffb000", "diverged": "#d62728",
                  "solver_failed": "#9467bd", "error": "#404040"}
MISSING_COLOR = "#d9d9d9"
"""Cells and T3 times without data."""
assert set(STATUSES) - {"completed"} <= set(OUTCOMES)

ROLES: dict[str, str] = {
    "nominal": "the nominal case",
    "worst_adequate": "the worst adequate case (largest B1)",
    "worst_inadequate": "the worst inadequate case with both runs completed (largest B1)",
    "first_failed": "the first case with a run that did not complete",
}
"""Roles of the case pages, in page order; a role no case fills has no page."""

LIMITS = {"B1": adequacy.B1_LIMIT, "B2": adequacy.B2_LIMIT, "B3": adequacy.B3_LIMIT,
          "B4": adequacy.B4_LIMIT}
"""Pass limits of the bounded-difference metrics [-]."""
B1_FLOOR = 1e-3
"""B1 below this is drawn with the colour of this value (the scale is logarithmic) [-]."""
HIST_FLOOR = 1e-6
"""Histogram values below this (identical runs) are counted, not drawn [-]."""
HIST_BINS = 30
LOG_PANEL_DECADES = 8
"""Log-scale trajectory panels show at most this many decades below their maximum."""
MAX_CATEGORIES = 15
"""A numeric axis with more distinct values is drawn as continuous (scatter, no cells)."""
MAX_FACETS = 6
"""Most small multiples per map; a third axis with more values is aggregated instead."""
MAX_ANNOTATED_CELLS = 48
"""Cells of one map panel up to which the values are written into the cells."""
SUMMARY_WORST = 8
"""Rows of the worst-pairs table of the summary."""
TEXT_WIDTH = 72
"""Characters per line of a half-page text block."""
TEXT_LINES = 46
"""Lines of a text block on a page before it is truncated."""
LONG_TICK = 9
"""Tick labels longer than this [characters] on an x axis are rotated."""

_DEG = 180.0 / math.pi
_FLAT_NOMINAL = {f"{g}.{k}": v for g, sub in NOMINAL_CASE.items() for k, v in sub.items()}


# --------------------------------------------------------------------------- #
# Values and labels
# --------------------------------------------------------------------------- #
def _hashable(value: Any) -> Any:
    """A value usable as a dict key: NaN / NA -> None, numpy scalars -> Python."""
    if value is None or value is pd.NA:
        return None
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _num(x: Any, digits: int = 4) -> str:
    """A compact number: ``45200``, ``0.3``, ``1.11``, ``1e-07``, ``n/a`` for NaN."""
    if x is None:
        return "n/a"
    if not _is_number(x):
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "n/a" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == int(x) and abs(x) < 1e7:
        return str(int(x))
    return f"{x:.{digits}g}"


def _unit(column: str) -> str:
    """The unit of an input or pair column for a label (``-`` for dimensionless)."""
    if column.startswith("gains."):
        return "1/s"  # the error dynamics e' = a e: a rate (the store says "1")
    if column == "engine.schedule":
        return "kN, step time s"
    unit = store.unit_of(column)
    return "-" if unit in (None, "1") else unit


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


def _value_text(column: str, value: Any) -> str:
    value = _hashable(value)
    if value is None:
        return "n/a"
    if column == "engine.schedule" and isinstance(value, str):
        return _schedule_text(value)
    return _num(value)


def _wrap(text: str, width: int = TEXT_WIDTH, indent: str = "") -> list[str]:
    return textwrap.wrap(text, width=width, initial_indent=indent, subsequent_indent=indent) or [indent]


def _clip(lines: list[str], n: int = TEXT_LINES, width: int = 2 * TEXT_WIDTH) -> list[str]:
    """At most ``n`` lines of at most ``width`` characters, saying what was left out."""
    lines = [ln if len(ln) <= width else ln[: width - 1] + "…" for ln in lines]
    if len(lines) > n:
        lines = lines[: n - 1] + [f"… ({len(lines) - n + 1} more lines)"]
    return lines


# --------------------------------------------------------------------------- #
# Axes of the study
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Axis:
    """One input the study varies, as the report sees it.

    Attributes
    ----------
    name : str
        As in :attr:`clfstudy.study.Study.axes`: ``"aircraft.mass"``, a group ``"gains"``,
        ``"zip(aircraft.mass, engine.thrust)"``.
    columns : tuple of str
        The flat input columns (runs / pairs) that carry it.
    keys : tuple
        Its distinct values over the cases in display order (numbers ascending, others in
        case order); a scalar per case for one column, a tuple for several.
    labels : tuple of str
        A short text per key (tick labels), without units.
    continuous : bool
        A numeric axis with more than :data:`MAX_CATEGORIES` values (drawn as a scatter).
    """

    name: str
    columns: tuple[str, ...]
    keys: tuple
    labels: tuple[str, ...]
    continuous: bool = False

    @property
    def title(self) -> str:
        """The axis label with its unit(s)."""
        if len(self.columns) == 1:
            return f"{self.columns[0]} [{_unit(self.columns[0])}]"
        if self.name.startswith("zip("):
            return "zip(" + ", ".join(f"{c} [{_unit(c)}]" for c in self.columns) + ")"
        units = sorted({_unit(c) for c in self.columns})
        subs = ", ".join(c.split(".", 1)[-1] for c in self.columns)
        return f"{self.name} ({subs}) [{', '.join(units)}]"

    def key_of(self, row: Mapping[str, Any]) -> Any:
        """The key of a case (a row with the input columns)."""
        values = tuple(_hashable(row.get(c)) for c in self.columns)
        return values[0] if len(values) == 1 else values

    def describe(self, key: Any) -> str:
        """``name = value unit`` of one key, for titles and tables."""
        label = self.labels[self.keys.index(key)] if key in self.keys else "n/a"
        if len(self.columns) == 1 and _unit(self.columns[0]) not in ("-", "kN, step time s"):
            return f"{self.name} = {label} {_unit(self.columns[0])}"
        return f"{self.name} = {label}"


def _axis_columns(name: str, inputs: Sequence[str]) -> tuple[str, ...]:
    """The input columns of one axis name (leaf, group or zip of either)."""
    m = re.fullmatch(r"\s*zip\((.*)\)\s*", name)
    if m:
        out: list[str] = []
        for part in m.group(1).split(","):
            out.extend(c for c in _axis_columns(part.strip(), inputs) if c not in out)
        return tuple(out)
    if name in inputs:
        return (name,)
    return tuple(c for c in inputs if c.startswith(name + "."))


def _codes(series: pd.Series) -> np.ndarray:
    return pd.factorize(series.map(_hashable), use_na_sentinel=False)[0]


def _discover_axes(cases: pd.DataFrame, inputs: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """Axes from the data alone: varying input columns, joined when they vary together.

    Columns whose values determine each other one to one (a group axis such as
    ``gains``, or a zip) form one axis; columns of one group always do, columns of
    different groups only when they take fewer values than there are cases (so that the
    ranges of a sample stay separate axes).
    """
    n = len(cases)
    codes = {c: _codes(cases[c]) for c in inputs}
    varying = [c for c in inputs if len(set(codes[c].tolist())) > 1]
    parent = {c: c for c in varying}

    def root(c: str) -> str:
        while parent[c] != c:
            c = parent[c]
        return c

    for i, a in enumerate(varying):
        for b in varying[i + 1:]:
            na, nb = codes[a].max() + 1, codes[b].max() + 1
            joint = len(set(zip(codes[a].tolist(), codes[b].tolist())))
            same_group = a.split(".")[0] == b.split(".")[0]
            if joint == na == nb and (same_group or na < n):
                parent[root(b)] = root(a)
    groups: dict[str, list[str]] = {}
    for c in varying:
        groups.setdefault(root(c), []).append(c)
    out = []
    for cols in groups.values():
        prefixes = {c.split(".")[0] for c in cols}
        if len(cols) == 1:
            name = cols[0]
        elif len(prefixes) == 1:
            name = next(iter(prefixes))
        else:
            name = "zip(" + ", ".join(cols) + ")"
        out.append((name, tuple(cols)))
    return out


def _make_axis(name: str, columns: tuple[str, ...], cases: pd.DataFrame) -> Axis:
    rows = cases[list(columns)].to_dict("records")
    probe = Axis(name, columns, (), ())
    keys: list = []
    for row in rows:
        key = probe.key_of(row)
        if key not in keys:
            keys.append(key)
    numeric = len(columns) == 1 and all(k is None or _is_number(k) for k in keys)
    if numeric:
        keys.sort(key=lambda k: (k is None, 0.0 if k is None else float(k)))
    shown = [c for c in columns if len({_hashable(r.get(c)) for r in rows}) > 1] or list(columns)
    labels = []
    for key in keys:
        values = (key,) if len(columns) == 1 else key
        parts = {c: _value_text(c, v) for c, v in zip(columns, values)}
        if len(columns) == 1:
            labels.append(parts[columns[0]])
        elif name.startswith("zip("):
            labels.append(", ".join(parts[c] for c in shown))
        else:
            labels.append(", ".join(f"{c.split('.', 1)[-1]} {parts[c]}" for c in shown))
    return Axis(name=name, columns=columns, keys=tuple(keys), labels=tuple(labels),
                continuous=bool(numeric and len(keys) > MAX_CATEGORIES))


def find_axes(cases: pd.DataFrame, names: Sequence[str] | None = None) -> dict[str, Axis]:
    """The study's axes over a table of cases.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case with the flat input columns (dotted names, as in runs.parquet).
    names : sequence of str, optional
        Axis names from the study (:attr:`clfstudy.study.Study.axes`), in order.  Names
        without columns in ``cases`` are dropped.  None (or nothing usable): the axes are
        found from the data (:func:`_discover_axes`).

    Returns
    -------
    dict of str to Axis
        In study order; empty when nothing varies.
    """
    inputs = [c for c in cases.columns if "." in c]
    pairs = []
    for name in names or ():
        cols = _axis_columns(name, inputs)
        if cols:
            pairs.append((name, cols))
        else:
            log.warning("study axis %r has no column in the runs table; left out", name)
    if not pairs:
        pairs = _discover_axes(cases, inputs)
    return {name: _make_axis(name, cols, cases) for name, cols in pairs}


# --------------------------------------------------------------------------- #
# The cases of the case pages
# --------------------------------------------------------------------------- #
def _same(a: Any, b: Any) -> bool:
    a, b = _hashable(a), _hashable(b)
    if _is_number(a) and _is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def _case_table(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.DataFrame:
    """One row per case in case order (first appearance in runs, then pairs)."""
    frames = [f for f in (runs, pairs) if f is not None and len(f)]
    if not frames:
        return pd.DataFrame({"case_id": pd.Series([], dtype=object)})
    table = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return table.drop_duplicates("case_id", keep="first").reset_index(drop=True)


def _varying_columns(cases: pd.DataFrame) -> list[str]:
    return [c for c in cases.columns if "." in c and len(set(_codes(cases[c]).tolist())) > 1]


def _is_nominal(column: str, value: Any) -> bool:
    """Whether an input value is the nominal one (a constant schedule = the nominal thrust)."""
    if column == "engine.schedule":
        value = _hashable(value)
        if value is None:  # the case has a thrust instead
            return True
        try:
            steps = json.loads(value) if isinstance(value, str) else value
            return len(steps) == 1 and _same(steps[0][1], _FLAT_NOMINAL["engine.thrust"])
        except (TypeError, ValueError, IndexError):
            return False
    if column == "engine.thrust" and _hashable(value) is None:
        return True  # the case has a schedule instead; judged by that column
    return column in _FLAT_NOMINAL and _same(value, _FLAT_NOMINAL[column])


def nominal_case(cases: pd.DataFrame, varying: Sequence[str] | None = None) -> tuple[str | None, bool]:
    """The case whose varying inputs all equal the nominal data set.

    Parameters
    ----------
    cases : pandas.DataFrame
        One row per case (``case_id`` and flat inputs), in case order.
    varying : sequence of str, optional
        The inputs to compare (default: every input column that varies over ``cases``).

    Returns
    -------
    case_id : str or None
        The first such case, else the first case (None for no cases).
    exact : bool
        Whether it is nominal in every varying input.
    """
    if not len(cases):
        return None, False
    varying = _varying_columns(cases) if varying is None else list(varying)
    for row in cases.to_dict("records"):
        if all(_is_nominal(c, row.get(c)) for c in varying):
            return row["case_id"], True
    return cases["case_id"].iloc[0], False


def _flag(frame: pd.DataFrame, column: str) -> pd.Series:
    if column not in frame:
        return pd.Series(False, index=frame.index)
    return frame[column].map(lambda v: bool(v) if _hashable(v) is not None else False).astype(bool)


def _worst(frame: pd.DataFrame, mask: pd.Series) -> str | None:
    chosen = frame[mask]
    if not len(chosen):
        return None
    b1 = pd.to_numeric(chosen.get("B1", pd.Series(np.nan, index=chosen.index)), errors="coerce")
    b1 = b1.fillna(-np.inf).to_numpy()
    return str(chosen["case_id"].iloc[int(np.argmax(b1))])  # argmax: the first of ties


def select_cases(runs: pd.DataFrame, pairs: pd.DataFrame | None = None, *,
                 varying: Sequence[str] | None = None) -> dict[str, str]:
    """The case of each role of :data:`ROLES` that some case fills.

    Parameters
    ----------
    runs : pandas.DataFrame
        runs.parquet (``case_id``, ``model``, ``status``, flat inputs), in case order.
    pairs : pandas.DataFrame, optional
        pairs.parquet (``case_id``, ``B1``, ``adequate``, ``status_simplified``,
        ``status_full``); None for a single-model study.
    varying : sequence of str, optional
        Inputs compared with the nominal data set (default: those that vary).

    Returns
    -------
    dict of str to str
        Role -> case id, in :data:`ROLES` order:

        * ``nominal``: the first case whose varying inputs are all nominal
          (:data:`clfstudy.aircraft.NOMINAL_CASE`), else the first case;
        * ``worst_adequate``: the adequate pair of largest B1;
        * ``worst_inadequate``: the pair of largest B1 that is not adequate and whose
          runs both completed;
        * ``first_failed``: the first case with a run whose status is not ``completed``.

        A NaN B1 ranks below every number; ties go to the first case.
    """
    cases = _case_table(runs, pairs)
    out: dict[str, str] = {}
    nominal, _ = nominal_case(cases, varying)
    if nominal is not None:
        out["nominal"] = str(nominal)
    if pairs is not None and len(pairs):
        adequate = _flag(pairs, "adequate")
        both = pd.Series(True, index=pairs.index)
        for model in MODELS:
            col = f"status_{model}"
            if col in pairs:
                both &= pairs[col].astype(object).eq("completed")
        for role, mask in (("worst_adequate", adequate), ("worst_inadequate", ~adequate & both)):
            case = _worst(pairs, mask)
            if case is not None:
                out[role] = case
    failed = None
    if runs is not None and len(runs) and "status" in runs:
        bad = runs[~runs["status"].astype(object).eq("completed")]
        failed = str(bad["case_id"].iloc[0]) if len(bad) else None
    elif pairs is not None and len(pairs):
        bad = pd.Series(False, index=pairs.index)
        for model in MODELS:
            if f"status_{model}" in pairs:
                bad |= ~pairs[f"status_{model}"].astype(object).eq("completed")
        failed = str(pairs["case_id"][bad].iloc[0]) if bad.any() else None
    if failed is not None:
        out["first_failed"] = failed
    return {role: out[role] for role in ROLES if role in out}


# --------------------------------------------------------------------------- #
# The context
# --------------------------------------------------------------------------- #
@dataclass
class ReportContext:
    """Everything the figures read, loaded once.

    Attributes
    ----------
    results : clfstudy.store.Results
    runs : pandas.DataFrame
    pairs : pandas.DataFrame or None
        None (or empty) for a single-model study.
    cases : pandas.DataFrame
        One row per case, in case order, with the flat inputs.
    axes : dict of str to Axis
        The study's axes (:func:`find_axes`).
    plot_axes : tuple of str
        The axes of the maps: x, y (optional), facets (optional).
    roles : dict of str to str
        Case of each role (:func:`select_cases`).
    study : clfstudy.study.Study or None
        ``study.yaml`` re-parsed, when that works.
    """

    results: Any
    runs: pd.DataFrame
    pairs: pd.DataFrame | None
    cases: pd.DataFrame
    axes: dict
    plot_axes: tuple
    roles: dict
    manifest: dict
    study: Any
    study_text: str
    name: str
    description: str
    models: tuple
    tolerances: dict
    channels: tuple
    nominal_exact: bool = True
    _trajectories: dict = field(default_factory=dict, repr=False)

    @property
    def has_pairs(self) -> bool:
        return self.pairs is not None and len(self.pairs) > 0

    def case_row(self, case_id: str) -> dict:
        rows = self.cases[self.cases["case_id"] == case_id]
        return rows.iloc[0].to_dict() if len(rows) else {}

    def pair_row(self, case_id: str) -> dict:
        if not self.has_pairs:
            return {}
        rows = self.pairs[self.pairs["case_id"] == case_id]
        return rows.iloc[0].to_dict() if len(rows) else {}

    def inputs_text(self, case_id: str, sep: str = ", ") -> str:
        """The case's value of every axis (``the base case`` when nothing varies)."""
        row = self.case_row(case_id)
        if not self.axes:
            return "the base case (no varying inputs)"
        return sep.join(ax.describe(ax.key_of(row)) for ax in self.axes.values())

    def trajectories(self, case_id: str) -> pd.DataFrame:
        """Both models' trajectories of one case, sorted by model and time (cached)."""
        if case_id not in self._trajectories:
            try:
                frame = self.results.trajectories(case_id=case_id)
            except Exception as exc:  # noqa: BLE001 - a missing dataset is a note, not a crash
                log.warning("no trajectories for case %s: %s", case_id, exc)
                frame = pd.DataFrame(columns=["case_id", "model", "t"])
            self._trajectories[case_id] = frame.sort_values(["model", "t"], kind="stable")
        return self._trajectories[case_id]


def _parse_stored_study(text: str) -> Any:
    if not text.strip():
        return None
    from .study import parse_study

    try:
        return parse_study(text, source="study.yaml")
    except Exception as exc:  # noqa: BLE001 - the data still say what varied
        log.warning("study.yaml could not be re-parsed (%s); axes are taken from the runs", exc)
        return None


def _choose_axes(axes: dict, wanted: Sequence[str] | None) -> tuple[str, ...]:
    if not wanted:
        return tuple(axes)[:3]  # x, y and facets; a third axis with many values is aggregated
    wanted = [w for w in wanted if w]
    chosen = []
    for w in wanted:
        name = w if w in axes else next((n for n, a in axes.items() if w in a.columns), None)
        if name is None:
            raise ValueError(f"axes: {w!r} is not an axis of the study; expected some of "
                             f"{list(axes) or '(none: nothing varies)'}")
        if name in chosen:
            raise ValueError(f"axes: {w!r} is given twice; give two or three different axes")
        chosen.append(name)
    if len(chosen) > 3:
        raise ValueError(f"axes: at most three (x, y, facets), got {len(chosen)}: {chosen}")
    return tuple(chosen)


def make_context(results: Any, *, axes: Sequence[str] | None = None) -> ReportContext:
    """Load what the figures need from a :class:`clfstudy.store.Results`.

    Raises
    ------
    ValueError
        For ``axes`` that are not axes of the study (the message lists them).
    clfstudy.store.ResultsError
        When no runs are stored.
    """
    runs = results.runs
    pairs = results.pairs
    manifest = dict(results.manifest or {})
    study_path = Path(results.path) / store.STUDY_FILE
    text = study_path.read_text(encoding="utf-8") if study_path.exists() else ""
    study = _parse_stored_study(text)
    cases = _case_table(runs, pairs)
    found = find_axes(cases, list(study.axes) if study is not None else None)
    plot_axes = _choose_axes(found, axes)
    moving = set(_varying_columns(cases))
    varying = [c for a in found.values() for c in a.columns if c in moving] if found else None
    roles = select_cases(runs, pairs, varying=varying)
    _, exact = nominal_case(cases, varying)
    models = tuple(m for m in MODELS if "model" in runs and (runs["model"].astype(object) == m).any())
    return ReportContext(
        results=results, runs=runs, pairs=pairs, cases=cases, axes=found, plot_axes=plot_axes,
        roles=roles, manifest=manifest, study=study, study_text=text,
        name=str(getattr(study, "name", None) or manifest.get("study") or Path(results.path).name),
        description=str(getattr(study, "description", "") or ""),
        models=models or tuple(manifest.get("models", MODELS)),
        tolerances=dict(getattr(study, "tolerances", None) or adequacy.DEFAULT_TOLERANCES),
        channels=tuple(getattr(study, "channels", None) or adequacy.DEFAULT_CHANNELS),
        nominal_exact=exact,
    )


# --------------------------------------------------------------------------- #
# Drawing helpers
# --------------------------------------------------------------------------- #
def _figure(size: tuple[float, float] = PAGE_SIZE) -> Figure:
    return Figure(figsize=size, layout="constrained")


def _note(ax, text: str, **kw) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, wrap=True,
            fontsize=kw.pop("fontsize", 10.5), color=kw.pop("color", "0.3"), in_layout=False, **kw)


def _text_block(ax, lines: Sequence[str], title: str | None = None) -> None:
    ax.set_axis_off()
    if title:
        ax.set_title(title, loc="left", fontweight="bold")
    # Out of the layout: the block is sized by its line count, not squeezed by the engine.
    ax.text(0.0, 1.0, "\n".join(lines), ha="left", va="top", transform=ax.transAxes,
            family="monospace", fontsize=TEXT_SIZE, linespacing=1.25, in_layout=False)


def _finite(values: Any) -> np.ndarray:
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)
    return arr[np.isfinite(arr)]


def _column(frame: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric column as float (NaN where missing or not a number)."""
    if name not in frame:
        return np.full(len(frame), np.nan)
    return pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)


def _b3_max(pairs: pd.DataFrame, channels: Sequence[str]) -> np.ndarray:
    cols = [f"B3_{ch}" for ch in channels if f"B3_{ch}" in pairs]
    if not cols:
        return np.full(len(pairs), np.nan)
    block = np.column_stack([_column(pairs, c) for c in cols])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(block, axis=1)


def _text_color(rgba) -> str:
    r, g, b = rgba[:3]
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def _set_ticks(ax, axis: Axis | None, which: str) -> None:
    """Categorical ticks of a map axis."""
    setter = ax.set_xticks if which == "x" else ax.set_yticks
    if axis is None:
        setter([0])
        (ax.set_xticklabels if which == "x" else ax.set_yticklabels)(["all cases"])
        (ax.set_xlabel if which == "x" else ax.set_ylabel)("")
        return
    step = max(1, math.ceil(len(axis.keys) / MAX_CATEGORIES))
    positions = list(range(0, len(axis.keys), step))
    labels = [axis.labels[i] for i in positions]
    setter(positions)
    if which == "x":
        long = max((len(s) for s in labels), default=0) > LONG_TICK
        ax.set_xticklabels(labels, rotation=25 if long else 0, ha="right" if long else "center")
        ax.set_xlabel(axis.title)
    else:
        ax.set_yticklabels(labels)
        ax.set_ylabel(axis.title)


@dataclass(frozen=True)
class _MapLayout:
    """Positions of every case on the map axes (x, y, facet)."""

    x: Axis | None
    y: Axis | None
    facet: Axis | None
    others: tuple[str, ...]   # axes aggregated over
    positions: pd.DataFrame   # case_id, x, y, facet (ints; y / facet 0 when absent)


def _layout(ctx: ReportContext) -> _MapLayout | None:
    if not ctx.axes or not ctx.plot_axes:
        return None
    chosen = [ctx.axes[n] for n in ctx.plot_axes]
    x = chosen[0]
    y = chosen[1] if len(chosen) > 1 else None
    facet = chosen[2] if len(chosen) > 2 else None
    if facet is not None and (facet.continuous or len(facet.keys) > MAX_FACETS):
        log.info("facet axis %s has %d values (> %d): aggregated instead", facet.name,
                 len(facet.keys), MAX_FACETS)
        facet = None
    used = {a.name for a in (x, y, facet) if a is not None}
    rows = ctx.cases.to_dict("records")
    pos = pd.DataFrame({
        "case_id": [r["case_id"] for r in rows],
        "x": [_position(x, r) for r in rows],
        "y": [_position(y, r) for r in rows],
        "facet": [_position(facet, r) for r in rows],
    })
    return _MapLayout(x=x, y=y, facet=facet, others=tuple(n for n in ctx.axes if n not in used),
                      positions=pos)


def _position(axis: Axis | None, row: Mapping) -> float:
    """Index of the case's key (a categorical axis), or its value (a continuous one)."""
    if axis is None:
        return 0
    key = axis.key_of(row)
    if axis.continuous:
        return float(key) if key is not None else np.nan
    return axis.keys.index(key) if key in axis.keys else np.nan


def _aggregation_note(lay: _MapLayout, what: str) -> str:
    if not lay.others:
        return "one case per cell"
    return f"{what} over the other axes ({', '.join(lay.others)})"


def _cell_size(lay: _MapLayout) -> tuple[int, int]:
    nx = len(lay.x.keys) if lay.x is not None and not lay.x.continuous else 0
    ny = len(lay.y.keys) if lay.y is not None and not lay.y.continuous else (1 if lay.y is None else 0)
    return nx, ny


def _map_figure_size(n_panels_x: int, n_panels_y: int, *, flat: bool = False) -> tuple[float, float]:
    """Figure size [in] for a grid of map panels (``flat``: one row of cells per panel)."""
    w = min(16.0, 4.5 + 3.6 * n_panels_x)
    h = min(12.0, 2.6 + (1.9 if flat else 3.4) * n_panels_y)
    return (max(w, 9.0), max(h, 4.0 if flat else 6.0))


def _draw_cells(ax, cells: pd.DataFrame, color_of: Callable, text_of: Callable | None,
                hatch_of: Callable | None = None) -> None:
    """Rectangles at integer (x, y) with a colour, optional hatching and text."""
    for rec in cells.to_dict("records"):
        face = color_of(rec)
        hatch = hatch_of(rec) if hatch_of else None
        ax.add_patch(Rectangle((rec["x"] - 0.5, rec["y"] - 0.5), 1, 1, facecolor=face,
                               edgecolor="0.25", linewidth=0.6, hatch=hatch))
        if text_of is not None:
            txt = text_of(rec)
            if txt:
                ax.text(rec["x"], rec["y"], txt, ha="center", va="center", fontsize=9,
                        color=_text_color(mcolors.to_rgba(face)),
                        bbox=dict(boxstyle="round,pad=0.15", fc=face, ec="none", alpha=0.85)
                        if hatch else None)


def _frame_map_axes(ax, lay: _MapLayout) -> None:
    nx, ny = _cell_size(lay)
    if nx:
        ax.set_xlim(-0.5, nx - 0.5)
    if ny:
        ax.set_ylim(-0.5, ny - 0.5)
    ax.grid(False)


# --------------------------------------------------------------------------- #
# Figures
# --------------------------------------------------------------------------- #
def _verdict_text(pair: Mapping) -> str:
    if not pair:
        return "no pair"
    failed = [c for c in adequacy.CHECKS if f"{c}_pass" in pair and not _truthy(pair[f"{c}_pass"])]
    if _truthy(pair.get("adequate")):
        return "adequate" + (f" (fails {', '.join(failed)}, outside the verdict)" if failed else "")
    return "not adequate" + (f" (fails {', '.join(failed)})" if failed else "")


def _truthy(value: Any) -> bool:
    value = _hashable(value)
    return bool(value) if value is not None else False


def _worst_channel(pair: Mapping, channels: Sequence[str]) -> str:
    best, name = -np.inf, ""
    for ch in channels:
        v = pair.get(f"B1_{ch}")
        v = float(v) if _is_number(_hashable(v)) else np.nan
        if np.isfinite(v) and v > max(best, 0.0):  # no worst channel when all are 0
            best, name = v, ch
    return name


def _summary_study(ctx: ReportContext) -> list[str]:
    lines = _wrap(f"{ctx.name}: {ctx.description}" if ctx.description else ctx.name)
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
            f"{v} {int(_flag(p, v).sum())}" for v in ("bounded", "equivalent", "adequate")))
        lines.append("  bounded = B1, B2, B3; equivalent = T1..T5; adequate = both")
    else:
        lines.append("single-model study: no pairs, no adequacy verdicts")
    lines.append("")
    lines.append("axes:" if ctx.axes else "axes: none (the study is its base case)")
    for ax in ctx.axes.values():
        lines += _wrap(f"{ax.title}: {len(ax.keys)} values", TEXT_WIDTH, indent="  ")
        shown = "; ".join(ax.labels[:12]) + ("; …" if len(ax.labels) > 12 else "")
        lines += _wrap(shown, TEXT_WIDTH, indent="      ")
    if ctx.plot_axes:
        lines.append(f"maps over: {', '.join(ctx.plot_axes)}")
    return lines


def _summary_checks(ctx: ReportContext) -> list[str]:
    lines: list[str] = []
    if ctx.has_pairs:
        p = ctx.pairs
        lines.append(f"{'check':<6}{'passes':>10}   what")
        for check in adequacy.CHECKS:
            k = int(_flag(p, f"{check}_pass").sum())
            body = _wrap(adequacy.CHECK_DESCRIPTIONS.get(check, ""), TEXT_WIDTH - 19)
            lines.append(f"{check:<6}{f'{k}/{len(p)}':>10}   {body[0]}")
            lines.extend(" " * 19 + ln for ln in body[1:])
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
    p["_b1"] = _column(p, "B1")
    p["_b3"] = _b3_max(p, ctx.channels)
    worst = p.sort_values("_b1", ascending=False, na_position="last", kind="stable")
    lines = [f"{'#':>2}  {'case id':<18}{'B1 (channel)':<16}{'B2':>7}{'B3':>7}   verdict"]
    for i, row in enumerate(worst.head(SUMMARY_WORST).to_dict("records"), 1):
        b1 = _num(row["_b1"], 3)
        if np.isfinite(row["_b1"]) and row["_b1"] > 0:
            b1 += f" ({_worst_channel(row, ctx.channels)})"
        lines.append(f"{i:>2}  {str(row['case_id']):<18}{b1:<16}{_num(row.get('B2'), 3):>7}"
                     f"{_num(row['_b3'], 2):>7}   {_verdict_text(row)}")
        lines += _wrap(ctx.inputs_text(row["case_id"], sep="; "), _FULL_CHARS, indent=" " * 24)
    return lines


def _text_page(title: str, columns: Sequence[tuple[str, list[str]]],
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


_HALF_CHARS = int((PAGE_SIZE[0] / 2 - 1.5 * _MARGIN_IN) / _CHAR_IN)
_FULL_CHARS = int((PAGE_SIZE[0] - 2 * _MARGIN_IN) / _CHAR_IN)


def fig_summary(ctx: ReportContext) -> Figure:
    """Study, counts by status and verdict, checks, the worst pairs and the axes."""
    worst = _summary_worst(ctx)
    bottom = None
    if worst:
        bottom = (f"worst pairs by B1 (top {min(SUMMARY_WORST, len(ctx.pairs))}), with their inputs",
                  _clip(worst, n=3 * SUMMARY_WORST + 1, width=_FULL_CHARS))
    columns = [("study", _clip(_summary_study(ctx), width=_HALF_CHARS))]
    checks = _summary_checks(ctx)
    if checks:
        columns.append(("checks" if ctx.has_pairs else "case pages", _clip(checks, width=_HALF_CHARS)))
    return _text_page(f"clfstudy report: {ctx.name} — summary", columns, bottom)


def _b1_scale(values: np.ndarray) -> tuple[mcolors.Normalize, Any]:
    """A diverging norm on log10(B1), centred on the pass limit 1."""
    finite = values[np.isfinite(values)]
    logs = np.log10(np.clip(finite, B1_FLOOR, None)) if finite.size else np.array([0.0])
    vmin = max(math.log10(B1_FLOOR), min(-1.0, math.floor(logs.min())))
    vmax = max(1.0, float(logs.max()) + 0.05)
    return mcolors.TwoSlopeNorm(vmin=vmin, vcenter=0.0, vmax=vmax), matplotlib.colormaps["RdBu_r"]


def _b1_log(b1: Any) -> float:
    b1 = float(b1)
    return math.log10(max(b1, B1_FLOOR)) if math.isfinite(b1) else math.nan


def _b1_colorbar(fig: Figure, axs, norm, cmap) -> None:
    sm = ScalarMappable(norm=norm, cmap=cmap)
    cbar = fig.colorbar(sm, ax=axs, shrink=0.85, pad=0.02, aspect=30)
    ticks = list(range(math.ceil(norm.vmin), math.floor(norm.vmax) + 1))
    cbar.set_ticks(ticks)
    cbar.set_ticklabels([("≤" if t == math.log10(B1_FLOOR) else "") + _num(10.0 ** t)
                         + (" = limit" if t == 0 else "") for t in ticks])
    cbar.ax.axhline(0.0, color="k", lw=2)
    cbar.set_label("max B1 [tolerance units], log scale; > 1 fails B1")


def _hatch(frac: float) -> str | None:
    if not math.isfinite(frac) or frac >= 1.0:
        return None
    return "xx" if frac <= 0.0 else "//"


def _facets(lay: _MapLayout) -> list[int]:
    """Positions of the small multiples (one panel without a facet axis)."""
    return list(range(len(lay.facet.keys))) if lay.facet is not None else [0]


def fig_adequacy_map(ctx: ReportContext) -> Figure | None:
    """B1 (colour, diverging at 1) and the verdict (hatching / marker) over two axes."""
    if not ctx.has_pairs:
        return None
    lay = _layout(ctx)
    if lay is None:
        return None
    p = ctx.pairs[["case_id"]].copy()
    p["b1"] = _column(ctx.pairs, "B1")
    p["ok"] = _flag(ctx.pairs, "adequate").to_numpy()
    df = lay.positions.merge(p, on="case_id", how="inner")
    norm, cmap = _b1_scale(df["b1"].to_numpy())
    facets = _facets(lay)
    ncols = min(len(facets), 3)
    nrows = math.ceil(len(facets) / ncols)
    flat = lay.y is None and not lay.x.continuous
    fig = _figure(_map_figure_size(ncols, nrows, flat=flat))
    axs = fig.subplots(nrows, ncols, squeeze=False)
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    nx, ny = _cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 6
    for i, f in enumerate(facets):
        ax = axs.flat[i]
        sub = df[df["facet"] == f]
        if continuous:
            yv = sub["y"] if lay.y is not None else sub["b1"].clip(lower=B1_FLOOR)
            for ok, marker, label in ((True, "o", "adequate"), (False, "X", "not adequate")):
                s = sub[sub["ok"] == ok]
                ys = yv[sub["ok"] == ok]
                col = [cmap(norm(_b1_log(b))) if math.isfinite(b) else MISSING_COLOR for b in s["b1"]]
                ax.scatter(s["x"], ys, c=col, marker=marker, s=46, edgecolors="k", linewidths=0.5,
                           label=label)
            if lay.y is None:
                ax.set_yscale("log")
                ax.axhline(LIMITS["B1"], color="k", lw=1, ls="--")
                ax.set_ylabel("B1 [tolerance units]")
        else:
            cells = sub.groupby(["x", "y"], as_index=False).agg(
                b1=("b1", "max"), frac=("ok", "mean"), n=("ok", "size"), n_ok=("ok", "sum"))

            def color(rec):
                return cmap(norm(_b1_log(rec["b1"]))) if math.isfinite(rec["b1"]) else MISSING_COLOR

            def text(rec):
                if not annotate:
                    return ""
                b1 = _num(rec["b1"], 2)
                return b1 if rec["n"] == 1 else f"{b1}\n{int(rec['n_ok'])}/{int(rec['n'])} ok"

            _draw_cells(ax, cells, color, text, lambda rec: _hatch(rec["frac"]))
            _frame_map_axes(ax, lay)
        if not lay.x.continuous:
            _set_ticks(ax, lay.x, "x")
        else:
            ax.set_xlabel(lay.x.title)
        if lay.y is None and not continuous:
            _set_ticks(ax, None, "y")
        elif lay.y is not None and not lay.y.continuous:
            _set_ticks(ax, lay.y, "y")
        elif lay.y is not None:
            ax.set_ylabel(lay.y.title)
        if lay.facet is not None:
            ax.set_title(lay.facet.describe(lay.facet.keys[f]))
    for ax in list(axs.flat)[len(facets):]:
        ax.set_visible(False)
    used = list(axs.flat)[: len(facets)]
    _b1_colorbar(fig, used, norm, cmap)
    if continuous:
        handles = [Line2D([], [], ls="", marker="o", mfc="w", mec="k", label="adequate"),
                   Line2D([], [], ls="", marker="X", mfc="w", mec="k", label="not adequate")]
    else:
        handles = [Patch(fc="w", ec="0.25", label="all adequate"),
                   Patch(fc="w", ec="0.25", hatch="//", label="some not adequate"),
                   Patch(fc="w", ec="0.25", hatch="xx", label="none adequate"),
                   Patch(fc=MISSING_COLOR, ec="0.25", label="no B1 (no pair / NaN)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
    what = ("cells: max B1 and adequate / cases" if not continuous else "one point per case")
    note = _aggregation_note(lay, what) if not continuous else (
        "one point per case" + (f"; other axes not shown: {', '.join(lay.others)}" if lay.others else ""))
    over = lay.x.name + (f" × {lay.y.name}" if lay.y is not None else "")
    fig.suptitle(f"Adequacy map over {over}" + (f", by {lay.facet.name}" if lay.facet else "")
                 + f"\n{note}")
    return fig


# --------------------------------------------------------------------------- outcome
def run_outcomes(ctx: ReportContext) -> pd.DataFrame:
    """The outcome class of every run (:data:`OUTCOMES`).

    A run that did not complete has its status as outcome.  A completed run is
    ``tracking`` / ``not_tracking`` as T1 classified it (pairs' ``T1_outcome_<model>``),
    or, without pairs, by :func:`clfstudy.adequacy.tracking_outcome` on its trajectory.

    Returns
    -------
    pandas.DataFrame
        ``case_id``, ``model``, ``outcome``, in the order of ``ctx.runs``.
    """
    runs = ctx.runs
    out = pd.DataFrame({"case_id": runs["case_id"].astype(object).to_numpy(),
                        "model": runs["model"].astype(object).to_numpy(),
                        "status": runs["status"].astype(object).to_numpy()})
    outcome = [s if s in OUTCOMES else "error" for s in out["status"]]
    known: dict[tuple[str, str], str] = {}
    if ctx.has_pairs:
        for model in MODELS:
            col = f"T1_outcome_{model}"
            if col in ctx.pairs:
                for cid, v in zip(ctx.pairs["case_id"], ctx.pairs[col].astype(object)):
                    if v in ("tracking", "not_tracking"):
                        known[(cid, model)] = v
    missing = [i for i, s in enumerate(out["status"])
               if s == "completed" and (out["case_id"][i], out["model"][i]) not in known]
    if missing:
        known.update(_tracking_from_trajectories(ctx, {(out["case_id"][i], out["model"][i])
                                                       for i in missing}))
    for i, s in enumerate(out["status"]):
        if s == "completed":
            outcome[i] = known.get((out["case_id"][i], out["model"][i]), "not_tracking")
    out["outcome"] = outcome
    return out.drop(columns="status")


def _tracking_from_trajectories(ctx: ReportContext, wanted: set) -> dict:
    tol = adequacy.si_tolerances(ctx.tolerances)
    try:
        traj = ctx.results.trajectories(case_id=sorted({c for c, _ in wanted}),
                                        columns=["t", "e_theta", "e_pitch"])
    except Exception as exc:  # noqa: BLE001
        log.warning("trajectories unreadable, outcomes of completed runs unknown: %s", exc)
        return {}
    t_end = dict(zip(ctx.cases["case_id"], _column(ctx.cases, "simulation.t_end")))
    out = {}
    for (cid, model), g in traj.groupby(["case_id", "model"], sort=False):
        if (cid, model) not in wanted:
            continue
        g = g.sort_values("t")
        cols = {c: g[c].to_numpy(dtype=float) for c in ("t", "e_theta", "e_pitch")}
        end = t_end.get(cid, np.nan)
        end = float(end) if np.isfinite(end) else float(cols["t"][-1]) if len(cols["t"]) else 0.0
        out[(cid, model)] = adequacy.tracking_outcome(
            cols, status="completed", t_start=0.0, t_end=end, tol_theta=tol["theta"],
            tol_pitch=tol["pitch"])
    return out


def fig_outcome_map(ctx: ReportContext) -> Figure | None:
    """Per model: tracking / lost / diverged / failed over the map axes (worst per cell)."""
    lay = _layout(ctx)
    if lay is None or not ctx.models:
        return None
    outcomes = run_outcomes(ctx)
    outcomes["rank"] = outcomes["outcome"].map(OUTCOMES.index)
    df = lay.positions.merge(outcomes, on="case_id", how="inner")
    facets = _facets(lay)
    models = list(ctx.models)
    fig = _figure(_map_figure_size(len(facets), len(models), flat=lay.y is None))
    axs = fig.subplots(len(models), len(facets), squeeze=False)
    continuous = lay.x.continuous or (lay.y is not None and lay.y.continuous)
    nx, ny = _cell_size(lay)
    annotate = not continuous and nx * ny <= MAX_ANNOTATED_CELLS and len(facets) <= 4
    for r, model in enumerate(models):
        for c, f in enumerate(facets):
            ax = axs[r, c]
            sub = df[(df["model"] == model) & (df["facet"] == f)]
            if continuous:
                for name in OUTCOMES:
                    s = sub[sub["outcome"] == name]
                    if len(s):
                        ax.scatter(s["x"], s["y"], color=OUTCOME_COLORS[name], s=40,
                                   edgecolors="k", linewidths=0.4)
            else:
                cells = sub.groupby(["x", "y"], as_index=False).agg(
                    rank=("rank", "max"), n=("rank", "size"),
                    n_track=("outcome", lambda s: int((s == "tracking").sum())))

                def text(rec):
                    if not annotate or rec["n"] == 1:
                        return ""
                    return f"{int(rec['n_track'])}/{int(rec['n'])}\ntracking"

                _draw_cells(ax, cells, lambda rec: OUTCOME_COLORS[OUTCOMES[int(rec["rank"])]], text)
                _frame_map_axes(ax, lay)
            if lay.x.continuous:
                ax.set_xlabel(lay.x.title)
            else:
                _set_ticks(ax, lay.x, "x")
            if lay.y is None:
                _set_ticks(ax, None, "y")
            elif lay.y.continuous:
                ax.set_ylabel(lay.y.title)
            else:
                _set_ticks(ax, lay.y, "y")
            title = f"{model} model"
            if lay.facet is not None:
                title += f" — {lay.facet.describe(lay.facet.keys[f])}"
            ax.set_title(title, color=MODEL_COLORS.get(model, "k"), fontweight="bold")
            if r < len(models) - 1:
                ax.set_xlabel("")
                ax.tick_params(labelbottom=False)
            if c > 0:
                ax.set_ylabel("")
    present = set(outcomes["outcome"])
    handles = [Patch(fc=OUTCOME_COLORS[o], ec="0.25", label=OUTCOME_LABELS[o])
               for o in OUTCOMES if o in present or o in ("tracking", "not_tracking", "diverged")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
    over = lay.x.name + (f" × {lay.y.name}" if lay.y is not None else "")
    what = "cells: the worst outcome (and cases tracking / cases)"
    note = _aggregation_note(lay, what) if not continuous else "one point per run"
    source = "T1 classification (|e_theta|, |e_pitch| within tolerance after the first 10 %)"
    fig.suptitle(f"Outcome map over {over}" + (f", by {lay.facet.name}" if lay.facet else "")
                 + f"\n{note}; tracking = {source}")
    return fig


# --------------------------------------------------------------------------- cases
_CASE_MOSAIC = [["theta", "pitch", "alpha", "v", "h"],
                ["dm", "dP", "e_theta", "e_pitch", "V"],
                ["phase_e", "phase_aq", "info", "info", "info"]]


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
        _note(ax, "identically 0 (nothing on a log scale)")
        return
    _plot_models(ax, frames, "t", column, ys=scale, absolute=True)
    ax.set_yscale("log")
    bottom = max(min(floors, default=top), top * 10.0 ** -LOG_PANEL_DECADES)
    ax.set_ylim(bottom / 2.0, top * 3.0)
    if tolerance:
        ax.axhline(tolerance, color="0.3", ls="--", lw=1.0)
        ax.text(0.98, tolerance / 1.3, f"tolerance {_num(tolerance)} deg", transform=ax.get_yaxis_transform(),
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
        lines.append("also: " + ", ".join(f"case_{r}" for r in also))
    for rec in runs.to_dict("records"):
        model, status = rec.get("model"), rec.get("status")
        t_final = _hashable(rec.get("t_final"))
        text = f"{model}: {status}" + (f", t_final {_num(t_final, 4)} s" if _is_number(t_final) else "")
        frac = rec.get("frac_dP_limited")
        if _is_number(_hashable(frac)):
            text += f", dP limited {100 * float(frac):.0f} %"
        frac = rec.get("frac_dm_limited")
        if _is_number(_hashable(frac)):
            text += f", dm limited {100 * float(frac):.0f} % of the time"
        lines += _wrap(text, width)
        message = str(rec.get("message") or "").strip()
        if message:
            lines += _wrap(message, width, indent="    ")
    if pair:
        b3 = _b3_max(pd.DataFrame([pair]), ctx.channels)[0]
        worst = _worst_channel(pair, ctx.channels)
        lines.append(f"B1 {_num(pair.get('B1'), 3)}" + (f" (worst channel {worst})" if worst else "")
                     + f", B2 {_num(pair.get('B2'), 3)}, B3 {_num(b3, 3)} (max over verdict "
                     f"channels), B4 {_num(pair.get('B4'), 3)}")
        passed = [c for c in adequacy.CHECKS if _truthy(pair.get(f"{c}_pass"))]
        failed = [c for c in adequacy.CHECKS if f"{c}_pass" in pair and c not in passed]
        lines.append(f"passes: {', '.join(passed) or '-'};  fails: {', '.join(failed) or '-'}")
        lines.append(f"verdict: {_verdict_text(pair)}")
        reason = str(pair.get("reason") or "").strip()
        if reason:
            lines += _wrap(f"reason: {reason}", width)
    elif ctx.has_pairs:
        lines.append("no pair row for this case")
    return _clip(lines, n=12, width=width)


def fig_case(ctx: ReportContext, role: str) -> Figure | None:
    """S against F over time for the case of ``role`` (:data:`ROLES`); None if no such case."""
    case_id = ctx.roles.get(role)
    if case_id is None:
        return None
    row = ctx.case_row(case_id)
    frames = _model_frames(ctx.trajectories(case_id))
    title = f"case_{role}: {ROLES[role]}"
    if role == "nominal" and not ctx.nominal_exact:
        title += " (no case has all-nominal inputs: the first case)"
    title = f"{title} — case {case_id}\n" + "\n".join(_wrap(ctx.inputs_text(case_id, sep="; "), 160))
    if not frames:
        return _text_page(title, [("no trajectory stored for this case: runs and metrics",
                                   _case_info(ctx, case_id, role))])
    fig = _figure(CASE_PAGE_SIZE)
    axd = fig.subplot_mosaic(_CASE_MOSAIC)
    fig.suptitle(title)
    _text_block(axd["info"], _case_info(ctx, case_id, role), "runs and metrics")

    t_end = _column(pd.DataFrame([row]), "simulation.t_end")[0] if row else np.nan
    ref = max(frames.values(), key=len)  # the longer run carries the reference further
    tol = adequacy.si_tolerances(ctx.tolerances)
    # A channel the controller holds (pitch, q) is round-off around a constant: the
    # axes span at least two tolerances so that noise does not look like a signal.
    span = {"theta": tol["theta"] * _DEG, "pitch": tol["pitch"] * _DEG, "alpha": tol["alpha"] * _DEG,
            "v": tol["v"], "h": tol["h"], "q": tol["q"] * _DEG}
    series = [("theta", "θ [deg]", _DEG), ("pitch", "pitch angle [deg]", _DEG),
              ("alpha", "α [deg]", _DEG), ("v", "v [m/s]", 1.0), ("h", "h [m]", 1.0)]
    if "theta_ref" in ref:
        axd["theta"].plot(ref["t"], ref["theta_ref"] * _DEG, **REFERENCE_STYLE)
    pitch_ref = row.get("maneuver.pitch_ref_deg")
    if _is_number(_hashable(pitch_ref)):
        axd["pitch"].axhline(float(pitch_ref), **REFERENCE_STYLE)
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
        limit = row.get(key, _FLAT_NOMINAL[key])
        values = np.concatenate([g[col].to_numpy(dtype=float) * _DEG for g in frames.values()
                                 if col in g] or [np.array([np.nan])])
        finite = values[np.isfinite(values)]
        what = "stabilizer dm" if col == "dm" else "nozzle dP"
        if _is_number(_hashable(limit)):
            _shade_limits(ax, float(limit), finite.min() if finite.size else np.nan,
                          finite.max() if finite.size else np.nan)
            what += f" (limit ±{_num(limit)} deg)"
        ax.set_ylabel(f"{col} [deg]")
        ax.set_title(what)
    for col, ch in (("e_theta", "theta"), ("e_pitch", "pitch")):
        ax = axd[col]
        _log_panel(ax, frames, col, _DEG, tolerance=tol[ch] * _DEG)
        ax.set_ylabel(f"|{col}| [deg]")
        ax.set_title(f"|{col}| (log)")
    _log_panel(axd["V"], frames, "V", 1.0)
    axd["V"].set_ylabel("V = e_θ² + e_pitch² [rad²]")
    axd["V"].set_title("Lyapunov function V (log)")
    for name in ("theta", "pitch", "alpha", "v", "h", "dm", "dP", "e_theta", "e_pitch", "V"):
        axd[name].set_xlabel("t [s]")
        if np.isfinite(t_end):
            axd[name].set_xlim(0.0, float(t_end))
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
    handles += [Line2D([], [], label="reference (θ_ref, pitch_ref)", **REFERENCE_STYLE),
                Line2D([], [], ls="", marker="o", mfc="w", mec="0.3", label="start (phase plots)"),
                Patch(fc="#f3c9c9", label="beyond the actuator limit")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
    return fig


# --------------------------------------------------------------------------- distributions
_DISTRIBUTIONS = (
    ("B1", "B1 = max over verdict channels of max_t |ΔX|/tol [tolerance units]"),
    ("B2", "B2 = tolerance-weighted RMS of ΔX [tolerance units]"),
    ("B3", "B3 = max over verdict channels of Theil's U [-]"),
    ("B4", "B4 = Fréchet distance, scaled (θ, pitch) plane [tolerance units]"),
)


class _PlainLogFormatter(LogFormatter):
    """Log-axis labels as plain numbers (``0.6``, ``2``, ``1e-05``), no mathtext."""

    def _num_to_string(self, x, vmin, vmax):  # noqa: ARG002 - matplotlib's hook
        return _num(x, 3)


def fig_distributions(ctx: ReportContext) -> Figure | None:
    """Histograms of B1..B4 over the study with the pass limits."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = _figure(PAGE_SIZE)
    axs = fig.subplots(2, 2)
    for ax, (name, label) in zip(axs.flat, _DISTRIBUTIONS):
        values = _b3_max(p, ctx.channels) if name == "B3" else _column(p, name)
        finite = values[np.isfinite(values)]
        limit = LIMITS[name]
        ax.set_xlabel(label)
        ax.set_ylabel("pairs [count]")
        if not finite.size:
            _note(ax, f"no finite {name} (no pair has two usable runs)")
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
        ax.xaxis.set_major_formatter(_PlainLogFormatter())
        ax.xaxis.set_minor_formatter(_PlainLogFormatter(labelOnlyBase=False, minor_thresholds=(1.2, 0.4)))
        n_pass = int((finite <= limit).sum())
        ax.axvline(limit, color="#b22222", ls="--", lw=1.6,
                   label=f"pass limit {_num(limit)}: {n_pass} of {len(finite)} pass")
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
                 f"(verdict channels: {', '.join(ctx.channels)})")
    return fig


# --------------------------------------------------------------------------- topology
def _signature(text: Any) -> np.ndarray:
    """``"4,0,1;nan;..."`` -> array (n_times, 3) of (stable, centre, unstable), NaN rows."""
    text = _hashable(text)
    if not isinstance(text, str) or not text.strip():
        return np.empty((0, 3))
    rows = []
    for part in text.split(";"):
        try:
            vals = [float(v) for v in part.split(",")]
            rows.append(vals if len(vals) == 3 else [np.nan] * 3)
        except ValueError:
            rows.append([np.nan] * 3)
    return np.asarray(rows, dtype=float)


def fig_topology(ctx: ReportContext) -> Figure | None:
    """T4 FTLE of S against F (sign quadrants), T3 agreement per case and time, unstable counts."""
    if not ctx.has_pairs:
        return None
    p = ctx.pairs
    fig = _figure(PAGE_SIZE)
    gs = fig.add_gridspec(2, 2, height_ratios=[1.25, 1.0])
    ax4, axb, axh = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, :])

    # T4
    fs, ff = _column(p, "T4_ftle_simplified"), _column(p, "T4_ftle_full")
    ok = np.isfinite(fs) & np.isfinite(ff)
    ax4.set_xlabel("largest FTLE, simplified model [1/s]")
    ax4.set_ylabel("largest FTLE, full model [1/s]")
    ax4.set_title(f"T4: same sign of the FTLE — {int(_flag(p, 'T4_pass').sum())} of {len(p)} pass")
    if ok.any():
        lim = 1.15 * max(np.abs(fs[ok]).max(), np.abs(ff[ok]).max(), 1e-6)
        for (x0, y0), same in (((0, 0), True), ((-lim, -lim), True), ((-lim, 0), False), ((0, -lim), False)):
            ax4.add_patch(Rectangle((x0, y0), lim, lim, color="#4daf4a" if same else "#d62728",
                                    alpha=0.12, lw=0, zorder=0))
        ax4.axhline(0, color="0.3", lw=0.8)
        ax4.axvline(0, color="0.3", lw=0.8)
        ax4.plot([-lim, lim], [-lim, lim], color="0.5", ls=":", lw=1)
        passed = _flag(p, "T4_pass").to_numpy()
        ax4.scatter(fs[ok & passed], ff[ok & passed], s=30, color="k", label="T4 passes")
        ax4.scatter(fs[ok & ~passed], ff[ok & ~passed], s=40, marker="X", color="#d62728",
                    label="T4 fails")
        ax4.set_xlim(-lim, lim)
        ax4.set_ylim(-lim, lim)
        ax4.set_aspect("equal", adjustable="box")
        if (~ok).any():
            ax4.plot([], [], " ", label=f"{int((~ok).sum())} pairs without FTLE (run failed)")
        ax4.text(0.03, 0.03, "same sign", transform=ax4.transAxes, ha="left", va="bottom",
                 fontsize=9, color="#2e7d32")
        ax4.text(0.03, 0.97, "opposite sign", transform=ax4.transAxes, ha="left", va="top",
                 fontsize=9, color="#b22222")
        ax4.legend(loc="lower right")
    else:
        _note(ax4, "no pair with finite FTLEs")

    # T3
    sig = {m: [_signature(v) for v in p.get(f"T3_signature_{m}", pd.Series([""] * len(p)))]
           for m in MODELS}
    n_times = max([len(s) for m in MODELS for s in sig[m]] or [0])
    t_ends = _finite(p.get("simulation.t_end", pd.Series(dtype=float)))
    if n_times and t_ends.size and np.allclose(t_ends, t_ends[0]) and n_times >= adequacy.MIN_JACOBIAN_TIMES:
        times = adequacy.jacobian_times(float(t_ends[0]), n=n_times)
        tick = [f"{t:.3g}" for t in times]
        tlabel = "Jacobian time [s]"
    else:
        tick = [str(k) for k in range(n_times)]
        tlabel = "Jacobian sample k [-] (times differ between cases)"
    if not n_times:
        _note(axb, "no T3 signatures stored")
        _note(axh, "no T3 signatures stored")
        axb.set_axis_off()
        axh.set_axis_off()
    else:
        agree = np.full((n_times, len(p)), 2.0)  # 0 agree, 1 differ, 2 missing
        unstable = {m: np.full((len(p), n_times), np.nan) for m in MODELS}
        for j in range(len(p)):
            a, b = sig[MODELS[0]][j], sig[MODELS[1]][j]
            for m, s in ((MODELS[0], a), (MODELS[1], b)):
                unstable[m][j, : len(s)] = s[:, 2]
            k = min(len(a), len(b))
            for i in range(k):
                if np.isfinite(a[i]).all() and np.isfinite(b[i]).all():
                    agree[i, j] = 0.0 if np.array_equal(a[i], b[i]) else 1.0
        cmap = mcolors.ListedColormap(["#4daf4a", "#d62728", MISSING_COLOR])
        axh.imshow(agree, aspect="auto", cmap=cmap, vmin=-0.5, vmax=2.5, interpolation="nearest",
                   origin="lower")
        axh.grid(False)
        axh.set_yticks(range(n_times))
        axh.set_yticklabels(tick)
        axh.set_ylabel(tlabel)
        ids = p["case_id"].astype(str).tolist()
        if len(ids) <= 30:
            axh.set_xticks(range(len(ids)))
            axh.set_xticklabels([i[:8] for i in ids], rotation=45, ha="right")
            axh.set_xlabel("case (id, first 8 digits; case order)")
        else:
            axh.set_xlabel("case number [-] (case order)")
        n3 = int(_flag(p, "T3_pass").sum())
        axh.set_title(f"T3: eigenvalue sign counts of S and F agree at each Jacobian time — "
                      f"{n3} of {len(p)} pairs pass")
        axh.legend(handles=[Patch(fc="#4daf4a", label="same counts"),
                            Patch(fc="#d62728", label="different counts"),
                            Patch(fc=MISSING_COLOR, label="no value (run stopped / non-finite)")],
                   loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        width = 0.4
        x = np.arange(n_times)
        for off, m in ((-width / 2, MODELS[0]), (width / 2, MODELS[1])):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(unstable[m], axis=0)
            axb.bar(x + off, np.nan_to_num(mean), width=width, color=MODEL_COLORS[m], label=f"{m} model")
        axb.set_xticks(x)
        axb.set_xticklabels(tick, rotation=45 if n_times > 8 else 0)
        axb.set_xlabel(tlabel)
        axb.set_ylabel(f"eigenvalues with Re > {adequacy.ETA:g} 1/s [count]")
        axb.set_title("T3: unstable eigenvalues, mean over the pairs")
        axb.legend(loc="upper right")
    fig.suptitle("Topological equivalence: finite-time Lyapunov exponents (T4) and local "
                 "stability structure (T3)")
    return fig


# --------------------------------------------------------------------------- provenance
def fig_provenance(ctx: ReportContext) -> Figure:
    """The study file, versions, hashes, times and counts."""
    from .version import code_hash

    m = ctx.manifest
    study_lines = ctx.study_text.splitlines() or ["(study.yaml is missing)"]
    right = [f"results: {ctx.results.path}", f"study: {m.get('study', ctx.name)}",
             f"status: {m.get('status', 'unknown')}", "",
             f"study hash: {m.get('study_hash', 'n/a')}",
             f"code hash:  {m.get('code_hash', 'n/a')}"]
    now = code_hash()
    if m.get("code_hash") and m.get("code_hash") != now:
        right.append(f"  (this installation's code hash is {now}: the results were")
        right.append("   computed by other simulation code)")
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
            right += _wrap(f"{i}. {s.get('started', '?')} → {s.get('finished', '?')}"
                           + (f", {extra}" if extra else ""), TEXT_WIDTH - 4, indent="  ")
    right += ["", f"report drawn by clfstudy {__version__}"]
    return _text_page(f"clfstudy report: {ctx.name} — provenance",
                      [("study.yaml (as given)", _clip(study_lines, width=_HALF_CHARS)),
                       ("provenance", _clip(right, width=_HALF_CHARS))])


# --------------------------------------------------------------------------- #
# Registry and entry point
# --------------------------------------------------------------------------- #
FIGURES: dict[str, Callable[[ReportContext], Figure | None]] = {
    "summary": fig_summary,
    "adequacy_map": fig_adequacy_map,
    "outcome_map": fig_outcome_map,
    **{f"case_{role}": partial(fig_case, role=role) for role in ROLES},
    "distributions": fig_distributions,
    "topology": fig_topology,
    "provenance": fig_provenance,
}
"""Registry of figures, in page order: name -> function(ctx) -> Figure or None (not
applicable).  The name is the PNG's (``report/<name>.png``)."""

PDF_NAME = "report.pdf"


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    out = tuple(dict.fromkeys(formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ValueError(f"formats: {bad or 'nothing'} given; expected some of {list(FORMATS)}")
    return out


def _error_page(name: str, exc: Exception) -> Figure:
    fig = _figure(PAGE_SIZE)
    ax = fig.add_subplot()
    ax.set_axis_off()
    _note(ax, f"figure {name!r} could not be drawn:\n{type(exc).__name__}: {exc}", color="#b22222")
    return fig


def build_report(results_dir: str | os.PathLike, *, axes: Sequence[str] | None = None,
                 formats: Sequence[str] = FORMATS, strict: bool = False) -> list[Path]:
    """Draw the report of a results directory.

    Parameters
    ----------
    results_dir : path
        A results directory (:func:`clfstudy.store.load`).
    axes : sequence of str, optional
        The axes of the maps: x, then y and facets (one to three names of the study's
        axes, e.g. ``["aircraft.mass", "engine.thrust"]``); default the first two.
    formats : sequence of {"pdf", "png"}
        What to write.
    strict : bool
        Raise when a figure fails instead of drawing a page that says so.

    Returns
    -------
    list of Path
        ``report/report.pdf`` (one page per drawn figure, in :data:`FIGURES` order), then
        ``report/<name>.png`` per drawn figure.  Files are written into a temporary
        directory and moved into place one by one (each replace is atomic); PNGs of
        registry figures not drawn this time are removed.

    Raises
    ------
    ValueError
        Unknown ``axes`` or ``formats``.
    clfstudy.store.ResultsError
        ``results_dir`` is not a results directory or holds no runs.
    """
    formats = _check_formats(formats)
    results = store.load(results_dir)
    ctx = make_context(results, axes=axes)
    out_dir = Path(results.path) / store.REPORT_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    drawn: list[str] = []
    try:
        with matplotlib.rc_context(RC):
            pdf = (PdfPages(tmp / PDF_NAME, metadata={"Title": f"clfstudy report: {ctx.name}",
                                                      "Creator": f"clfstudy {__version__}"})
                   if "pdf" in formats else None)
            try:
                for name, draw in FIGURES.items():
                    try:
                        fig = draw(ctx)
                    except Exception as exc:  # noqa: BLE001 - one broken figure keeps the others
                        if strict:
                            raise
                        log.exception("figure %s failed", name)
                        fig = _error_page(name, exc)
                    if fig is None:
                        continue
                    if "png" in formats:
                        fig.savefig(tmp / f"{name}.png", dpi=PNG_DPI)
                        fig.set_layout_engine("none")  # laid out once: the PDF page is the same
                    if pdf is not None:
                        pdf.savefig(fig)
                    drawn.append(name)
            finally:
                if pdf is not None:
                    pdf.close()
        produced = ([PDF_NAME] if "pdf" in formats else []) + (
            [f"{n}.png" for n in drawn] if "png" in formats else [])
        for fname in produced:
            os.replace(tmp / fname, out_dir / fname)
        if "png" in formats:
            for name in FIGURES:
                if name not in drawn:
                    (out_dir / f"{name}.png").unlink(missing_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out_dir / f for f in produced]
