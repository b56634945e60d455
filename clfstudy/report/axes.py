"""The axes of a study as the report sees them: :class:`Axis` and :func:`find_axes`.

An axis is an input the study varies (a leaf, a whole group, or a zip of either), with
its distinct values in display order and a short label per value.  The axes are named by
the study (:attr:`clfstudy.study.Study.axes`) or, when the study file cannot be used,
discovered from the data (:func:`_discover_axes`).
"""
from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from .values import hashable, is_number, input_label, unit_label, value_text

log = logging.getLogger(__name__)


MAX_CATEGORIES = 15
"""A numeric axis with more distinct values is drawn as continuous (scatter, no cells)."""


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
    def label(self) -> str:
        """The axis name for titles (a controller belief reads ``belief: <key>``)."""
        return input_label(self.name)

    @property
    def title(self) -> str:
        """The axis label with its unit(s)."""
        if len(self.columns) == 1:
            return f"{input_label(self.columns[0])} [{unit_label(self.columns[0])}]"
        if self.name.startswith("zip("):
            return "zip(" + ", ".join(f"{input_label(c)} [{unit_label(c)}]" for c in self.columns) + ")"
        units = sorted({unit_label(c) for c in self.columns})
        subs = ", ".join(c.split(".", 1)[-1] for c in self.columns)
        return f"{self.name} ({subs}) [{', '.join(units)}]"

    def key_of(self, row: Mapping[str, Any]) -> Any:
        """The key of a case (a row with the input columns)."""
        values = tuple(hashable(row.get(c)) for c in self.columns)
        return values[0] if len(values) == 1 else values

    def describe(self, key: Any) -> str:
        """``name = value unit`` of one key, for titles and tables."""
        label = self.labels[self.keys.index(key)] if key in self.keys else "n/a"
        name = input_label(self.name)
        if len(self.columns) == 1 and unit_label(self.columns[0]) not in ("-", "kN, step time s"):
            return f"{name} = {label} {unit_label(self.columns[0])}"
        return f"{name} = {label}"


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


def axis_codes(series: pd.Series) -> np.ndarray:
    return pd.factorize(series.map(hashable), use_na_sentinel=False)[0]


def _discover_axes(cases: pd.DataFrame, inputs: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """Axes from the data alone: varying input columns, joined when they vary together.

    Columns whose values determine each other one to one (a group axis such as
    ``gains``, or a zip) form one axis; columns of one group always do, columns of
    different groups only when they take fewer values than there are cases (so that the
    ranges of a sample stay separate axes).
    """
    n = len(cases)
    codes = {c: axis_codes(cases[c]) for c in inputs}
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
    numeric = len(columns) == 1 and all(k is None or is_number(k) for k in keys)
    if numeric:
        keys.sort(key=lambda k: (k is None, 0.0 if k is None else float(k)))
    shown = [c for c in columns if len({hashable(r.get(c)) for r in rows}) > 1] or list(columns)
    labels = []
    for key in keys:
        values = (key,) if len(columns) == 1 else key
        parts = {c: value_text(c, v) for c, v in zip(columns, values)}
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
