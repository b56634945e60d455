"""The report context: everything the figures read, loaded once (:func:`make_context`).

:class:`ReportContext` holds the stored tables, one row per case, the study's axes and the
axes of the maps, the case of each role, the manifest and the re-parsed study file, and
caches the trajectories of the case pages.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import pandas as pd

from .. import adequacy, store
from ..trajectory import MODELS
from .axes import find_axes
from .roles import case_table, varying_columns, nominal_case, select_cases

log = logging.getLogger(__name__)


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


def _parse_stored_study(text: str) -> Any:
    if not text.strip():
        return None
    from ..study import parse_study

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
        study = stored_study(manifest) or _parse_stored_study(text)
    cases = case_table(runs, pairs)
    found = find_axes(cases, list(study.axes) if study is not None else None)
    plot_axes = _choose_axes(found, axes)
    moving = set(varying_columns(cases))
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
