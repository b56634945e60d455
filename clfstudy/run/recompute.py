"""The trajectories a study did not store, computed again on demand by the study's own pipeline call once the running code is known to compute the same bits.

A study with ``output: {trajectories: none}`` stores its runs and pairs only.  Its samples
come back bit for bit as an ``all`` study would have stored them, because the engine is
deterministic and the call is the one the study's workers made
(:func:`clfstudy.run.pipeline.run_case` with the stored models, tolerances, channels and
``adequacy``).  That holds only for the same code: before anything is computed,
:func:`code_difference` compares what the manifest recorded (the kernel and metric code,
the versions of :data:`COMPUTE_VERSIONS`) and each run's stored ``method`` with the running
code, and a difference refuses the recomputation (:class:`RecomputeRefused`) with a message
that names it.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import pyarrow as pa

from ..trajectory import MODELS
from ..store.durable import ResultsError
from ..store.manifest import other_code, versions
from ..store.tables import TRAJECTORY_SCHEMA, trajectories_table

__all__ = ["COMPUTE_VERSIONS", "RecomputeRefused", "code_difference", "tree_from_inputs",
           "case_of_row", "recompute_trajectories", "load_results"]

COMPUTE_VERSIONS = ("clfstudy", "numpy", "scipy", "numba", "python")
"""The recorded versions that take part in computing a run (pandas and pyarrow only store it)."""


class RecomputeRefused(ResultsError):
    """The running code would not compute the stored runs' bits (another kernel, version or
    method), so the samples a study did not store are not computed again."""


def code_difference(manifest: Mapping[str, Any] | None) -> str:
    """How the running code differs from the one recorded in ``manifest`` ("" when it does
    not): the changed kernel or metric modules and the versions of :data:`COMPUTE_VERSIONS`,
    e.g. ``"kernel code (changed: engine.py); numba 0.60.0 here, 0.59.1 recorded"``."""
    parts = []
    changed = other_code(manifest)
    if changed:
        parts.append(changed)
    recorded = (manifest or {}).get("versions") or {}
    now = versions()
    for name in COMPUTE_VERSIONS:
        if recorded.get(name) != now.get(name):
            parts.append(f"{name} {now.get(name)} here, {recorded.get(name, 'none')} recorded")
    return "; ".join(parts)


def tree_from_inputs(row: Mapping[str, Any]) -> dict:
    """The case tree of a stored row's flat inputs (a word-given leaf from its ``_mode``;
    a thrust schedule replaces the thrust)."""
    from ..inputs import GIVEN, MODE_SUFFIX, leaves
    from ..study import LEAVES

    tree: dict = {}
    for path, leaf in leaves(LEAVES):
        name = ".".join(path)
        value, mode = row.get(name), row.get(name + MODE_SUFFIX)
        if isinstance(mode, str) and mode != GIVEN:
            value = mode
        if value is None or (isinstance(value, float) and math.isnan(value)):
            continue
        if hasattr(value, "tolist"):
            value = value.tolist()
        node = tree
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = [list(step) for step in value] if getattr(leaf, "rule", "") == "schedule" else value
    if tree.get("engine", {}).get("schedule"):
        tree["engine"].pop("thrust", None)
    return tree


def case_of_row(row: Mapping[str, Any]) -> Any:
    """The :class:`clfstudy.study.Case` of a stored runs row (its tree from the flat inputs,
    its id by the study's rule); None when the id it gets is not the row's ``case_id``."""
    import pandas as pd

    from ..study import StudyError, check_case, make_case

    clean = {k: (None if v is pd.NA else v) for k, v in row.items()}
    try:
        case = make_case(check_case(tree_from_inputs(clean), source="stored case"), 0)
    except StudyError:
        return None
    return case if case.case_id == row.get("case_id") else None


def recompute_trajectories(manifest: Mapping[str, Any], runs: Any, case_ids: Sequence[str],
                           models: Sequence[str] | None = None, *,
                           cases: Callable[[], Mapping[str, Any]] | None = None,
                           where: str = "") -> pa.Table:
    """The trajectories of ``case_ids`` computed again, as the study would have stored them.

    Parameters
    ----------
    manifest : mapping
        The results directory's manifest (its code, versions, models, tolerances, channels,
        ``adequacy``).
    runs : pandas.DataFrame
        The stored runs rows (at least those of ``case_ids``, with their inputs and ``method``).
    case_ids : sequence of str
        The cases, stored ones.
    models : sequence of str, optional
        The models to return (default: the study's).
    cases : callable, optional
        ``cases()`` -> mapping case_id -> :class:`clfstudy.study.Case` (e.g. the study file's
        cases), called only for a case whose tree :func:`case_of_row` cannot give back.
    where : str
        The results directory, for messages.

    Returns
    -------
    pyarrow.Table
        In :data:`clfstudy.store.TRAJECTORY_SCHEMA`, per model (registry order) then case (as
        given), every sample of each run.

    Raises
    ------
    RecomputeRefused
        When the running code differs from the recorded one (:func:`code_difference`), a
        run's stored method is not the one the running code would take, or a case's tree
        cannot be rebuilt.
    """
    from ..sim.aircraft import resolve
    from ..sim.engine import resolved_method
    from .pipeline import run_case

    study_models = [m for m in MODELS if m in (manifest.get("models") or MODELS)]
    wanted = [m for m in MODELS if m in (models or study_models) and m in study_models]
    difference = code_difference(manifest)
    if difference:
        raise RecomputeRefused(
            f"{where}: the trajectories of this study were not stored (output: {{trajectories: none}}) "
            f"and cannot be computed again here, because the running code differs from the one that "
            f"made the results ({difference}); the bits would not be the same: install the recorded "
            f"versions (manifest.json) or run the study again")
    tables: dict[str, list] = {m: [] for m in wanted}
    for case_id in case_ids:
        rows = runs[runs["case_id"] == case_id]
        case = case_of_row(rows.iloc[0].to_dict()) if len(rows) else None
        if case is None and cases is not None:
            case = cases().get(case_id)
        if case is None:
            raise RecomputeRefused(f"{where}: case {case_id}: its case tree cannot be rebuilt from the "
                                   f"stored inputs, so its trajectories cannot be computed again")
        stored = dict(zip(rows["model"], rows["method"])) if "method" in rows else {}
        try:
            method = resolved_method(resolve(case.tree))
        except Exception:  # noqa: BLE001 - a case that never started: its runs are errors
            method = None
        for model, was in stored.items():
            if isinstance(was, str) and method is not None and was != method:
                raise RecomputeRefused(
                    f"{where}: case {case_id}, model {model}: the run used method {was}, the running "
                    f"code would take {method}; the bits would not be the same, so its trajectories "
                    f"are not computed again")
        # the call the study's workers made for the case (clfstudy.run.executors.run_batch)
        outcome = run_case(case, models=tuple(study_models),
                           tolerances=dict(manifest.get("tolerances") or {}) or None,
                           channels=tuple(manifest.get("channels") or ()) or None,
                           adequacy=bool(manifest.get("adequacy", True)))
        for model in wanted:
            result = outcome.trajectories.get(model)
            if result is not None and len(result.columns.get("t", ())):
                tables[model].append((case_id, result))
    parts = [trajectories_table(tables[m], model=m) for m in wanted if tables[m]]
    return pa.concat_tables(parts) if parts else TRAJECTORY_SCHEMA.empty_table()


def load_results(path: Any) -> Any:
    """:func:`clfstudy.store.load` with this module's recomputation handed in: the results
    directory at ``path``, whose :meth:`~clfstudy.store.Results.trajectories` computes again the
    samples a study did not store (the store itself knows nothing of the simulation)."""
    from ..store import load

    return load(path, recompute=recompute_trajectories)
