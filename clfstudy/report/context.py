"""What the figures draw from, loaded once: the study's axes, the cases of the case pages and
:class:`ReportContext`.

An axis (:class:`Axis`, :func:`find_axes`) is an input the study varies (a leaf, a whole group,
or a zip of either), with its distinct values in display order and a short label per value. The
axes are named by the study (:attr:`clfstudy.study.Study.axes`) or, when the study file cannot
be used, discovered from the data (:func:`_discover_axes`).

The case pages show one case per role of :data:`ROLES` (:func:`select_cases`): the nominal case
(:func:`nominal_case`: the varying inputs all equal :data:`clfstudy.sim.aircraft.NOMINAL_CASE`),
the worst adequate and worst inadequate pairs by B1, and the first case with a run that did not
complete.

:class:`ReportContext` (:func:`make_context`) holds the stored tables, one row per case, the
study's axes and the axes of the maps, the case of each role, the manifest and the re-parsed
study file, and caches the trajectories of the case pages.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import logging
import math
from pathlib import Path
import re
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from .. import adequacy, store
from ..trajectory import MODELS
from .format import hashable, is_number, input_label, unit_label, value_text, FLAT_NOMINAL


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
    """One code per distinct value (missing values one more), in order of appearance."""
    if series.dtype != object:  # numbers and strings group as they are (NaN / NA together)
        return pd.factorize(series, use_na_sentinel=False)[0]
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


ROLES: dict[str, str] = {
    "nominal": "the nominal case",
    "worst_unconservative": "the worst unconservative case (S tracks, F does not; largest F track error)",
    "worst_conservative": "the worst conservative case (F tracks, S does not; largest S track error)",
    "first_departed": "the first case with a run that departed",
    "first_failed": "the first case with a failed run (solver_failed or error)",
}
"""Roles of the case pages, in page order; a role no case fills has no page."""


def _same(a: Any, b: Any) -> bool:
    a, b = hashable(a), hashable(b)
    if is_number(a) and is_number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def case_table(runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.DataFrame:
    """One row per case in case order (first appearance in runs, then pairs)."""
    frames = [f for f in (runs, pairs) if f is not None and len(f)]
    if not frames:
        return pd.DataFrame({"case_id": pd.Series([], dtype=object)})
    table = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return table.drop_duplicates("case_id", keep="first").reset_index(drop=True)


def varying_columns(cases: pd.DataFrame) -> list[str]:
    return [c for c in cases.columns if "." in c and len(set(axis_codes(cases[c]).tolist())) > 1]


def is_nominal(column: str, value: Any) -> bool:
    """Whether an input value is the nominal one (a constant schedule = the nominal thrust)."""
    if column == "engine.schedule":
        value = hashable(value)
        if value is None:  # the case has a thrust instead
            return True
        try:
            steps = json.loads(value) if isinstance(value, str) else value
            return len(steps) == 1 and _same(steps[0][1], FLAT_NOMINAL["engine.thrust"])
        except (TypeError, ValueError, IndexError):
            return False
    if column == "engine.thrust" and hashable(value) is None:
        return True  # the case has a schedule instead; judged by that column
    return column in FLAT_NOMINAL and _same(value, FLAT_NOMINAL[column])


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
    varying = varying_columns(cases) if varying is None else list(varying)
    for row in cases[["case_id", *[c for c in varying if c in cases and c != "case_id"]]].to_dict("records"):
        if all(is_nominal(c, row.get(c)) for c in varying):
            return row["case_id"], True
    return cases["case_id"].iloc[0], False


def _worst(frame: pd.DataFrame, mask: pd.Series, column: str) -> str | None:
    chosen = frame[mask]
    if not len(chosen):
        return None
    value = pd.to_numeric(chosen.get(column, pd.Series(np.nan, index=chosen.index)), errors="coerce")
    value = value.fillna(-np.inf).to_numpy()
    return str(chosen["case_id"].iloc[int(np.argmax(value))])  # argmax: the first of ties


def _first_with(runs: pd.DataFrame | None, pairs: pd.DataFrame | None, statuses: Sequence[str]) -> str | None:
    """The first case with a run whose status is one of ``statuses`` (from runs, else pairs)."""
    if runs is not None and len(runs) and "status" in runs:
        bad = runs[runs["status"].astype(object).isin(statuses)]
        return str(bad["case_id"].iloc[0]) if len(bad) else None
    if pairs is not None and len(pairs):
        bad = pd.Series(False, index=pairs.index)
        for model in MODELS:
            if f"status_{model}" in pairs:
                bad |= pairs[f"status_{model}"].astype(object).isin(statuses)
        return str(pairs["case_id"][bad].iloc[0]) if bad.any() else None
    return None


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
          (:data:`clfstudy.sim.aircraft.NOMINAL_CASE`), else the first case;
        * ``worst_unconservative``: the ``unconservative`` pair of largest ``track_error_full``;
        * ``worst_conservative``: the ``conservative`` pair of largest ``track_error_simplified``;
        * ``first_departed``: the first case with a run whose status is ``departed``;
        * ``first_failed``: the first case with a failed run (``solver_failed`` or ``error``).

        A NaN track error ranks below every number; ties go to the first case.
    """
    cases = case_table(runs, pairs)
    out: dict[str, str] = {}
    nominal, _ = nominal_case(cases, varying)
    if nominal is not None:
        out["nominal"] = str(nominal)
    if pairs is not None and len(pairs) and "verdict" in pairs:
        verdict = pairs["verdict"].astype(object)
        for role, cls, column in (("worst_unconservative", "unconservative", "track_error_full"),
                                  ("worst_conservative", "conservative", "track_error_simplified")):
            case = _worst(pairs, verdict.eq(cls), column)
            if case is not None:
                out[role] = case
    for role, statuses in (("first_departed", ("departed",)), ("first_failed", ("solver_failed", "error"))):
        case = _first_with(runs, pairs, statuses)
        if case is not None:
            out[role] = case
    return {role: out[role] for role in ROLES if role in out}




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

    def preload(self, case_ids: Sequence[str]) -> None:
        """Read the trajectories of ``case_ids`` in one pass (cached as :meth:`trajectories`).

        One scan of the dataset instead of one per case page; forked drawers inherit them.
        A read that fails leaves each case to :meth:`trajectories` (which logs why).
        """
        wanted = [c for c in dict.fromkeys(case_ids) if c not in self._trajectories]
        if len(wanted) < 2:
            return
        try:
            frame = self.results.trajectories(case_id=wanted)
        except Exception:  # noqa: BLE001 - read again case by case, with the reason logged
            return
        frame.attrs = {}
        ids = frame["case_id"].astype(object).to_numpy()
        for cid in wanted:
            one = frame[ids == cid].reset_index(drop=True)
            self._trajectories[cid] = one.sort_values(["model", "t"], kind="stable")

    def trajectories(self, case_id: str) -> pd.DataFrame:
        """Both models' trajectories of one case, sorted by model and time (cached)."""
        if case_id not in self._trajectories:
            try:
                frame = self.results.trajectories(case_id=case_id)
                frame.attrs = {}
            except Exception as exc:  # noqa: BLE001 - a missing dataset is a note, not a crash
                log.warning("no trajectories for case %s: %s", case_id, exc)
                frame = pd.DataFrame(columns=["case_id", "model", "t"])
            self._trajectories[case_id] = frame.sort_values(["model", "t"], kind="stable")
        return self._trajectories[case_id]


@dataclass(frozen=True)
class StoredStudy:
    """What the report needs of a study, as the manifest records it (no case expansion)."""

    name: str
    description: str
    axes: tuple
    tolerances: dict
    channels: tuple
    adequacy: bool
    study_hash: str
    refine: Any = None
    sensitivity: Any = None


def stored_study(manifest: Mapping[str, Any]) -> StoredStudy | None:
    """The study as recorded in ``manifest``; None for a manifest that does not record it, or
    for a study with a ``refine`` or ``sensitivity`` section (whose figures read its specs and
    cases: study.yaml is parsed for them)."""
    if not all(k in manifest for k in ("axes", "tolerances", "channels", "adequacy", "sections")) \
            or manifest["sections"]:
        return None
    return StoredStudy(name=str(manifest.get("study") or ""), description=str(manifest.get("description") or ""),
                       axes=tuple(manifest["axes"]), tolerances=dict(manifest["tolerances"]),
                       channels=tuple(manifest["channels"]), adequacy=bool(manifest["adequacy"]),
                       study_hash=str(manifest.get("study_hash") or ""))


def _parse_stored_study(results: Any) -> Any:
    try:
        return results.study()
    except store.ResultsError as exc:  # the data still say what varied
        log.warning("%s; axes are taken from the runs", exc)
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


def make_context(results: Any, *, axes: Sequence[str] | None = None,
                 study: Any = None) -> ReportContext:
    """Load what the figures need from a :class:`clfstudy.store.Results`.

    ``study`` is the :class:`clfstudy.study.Study` of the results when the caller has it
    (``clfstudy run``); otherwise ``study.yaml`` is parsed again (expanding every case).

    Raises
    ------
    ValueError
        For ``axes`` that are not axes of the study (the message lists them).
    clfstudy.store.ResultsError
        When no runs are stored.
    """
    # the figures work on views without attrs: pandas deep-copies attrs (the units) into
    # every derived frame, which costs more than the operations themselves
    runs = results.runs.copy(deep=False)
    runs.attrs = {}
    pairs = results.pairs
    if pairs is not None:
        pairs = pairs.copy(deep=False)
        pairs.attrs = {}
    manifest = dict(results.manifest or {})
    study_path = Path(results.path) / store.STUDY_FILE
    text = study_path.read_text(encoding="utf-8") if study_path.exists() else ""
    if study is None or getattr(study, "study_hash", None) != manifest.get("study_hash"):
        # the manifest records the axes, tolerances and channels; study.yaml is parsed (every
        # case expanded) only for results written before it did
        study = stored_study(manifest) or _parse_stored_study(results)
    cases = case_table(runs, pairs)
    found = find_axes(cases, list(study.axes) if study is not None else None)
    plot_axes = _choose_axes(found, axes)
    moving = set(varying_columns(cases))
    varying = [c for a in found.values() for c in a.columns if c in moving] if found else None
    roles = select_cases(runs, pairs, varying=varying)
    # the nominal role is the first all-nominal case, else the first case: check that one
    row = cases[cases["case_id"] == roles["nominal"]].iloc[0] if "nominal" in roles else {}
    exact = bool(len(row)) and all(is_nominal(c, row.get(c)) for c in
                                   (varying_columns(cases) if varying is None else varying))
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
