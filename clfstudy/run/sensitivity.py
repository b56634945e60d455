"""Global sensitivity: the designs (SALib) and the indices of a study's outputs.

``sample: {method: sobol | morris, n, seed, ranges}`` builds the design with SALib:

* ``sobol``: Saltelli's scheme on a scrambled Sobol' sequence, first-order and total indices
  (no second order): ``n`` base points, a power of 2, give ``n (d + 2)`` cases for ``d``
  ranges;
* ``morris``: ``n`` trajectories (at least 2) of ``d + 1`` points on a 4-level grid (a point
  that two trajectories share is one case).

``sensitivity: {outputs: [...]}`` names the outputs whose indices go to
``sensitivity.parquet``: a run figure with the model as suffix (``max_abs_e_theta_full``)
or a numeric column of ``pairs.parquet`` (``B1``; a verdict counts as 0 / 1, and a null one,
unknown, makes the output's indices null).  The continuous v3 figures (``track_error_full``,
``rms_error_simplified``, ``zero_dynamics_max_full``, ``nozzle_margin_full`` ...) are the
outputs to rank inputs by.
:func:`indices` computes them from a design and the outputs on it; :func:`analyze_tables`
is the same from a study's stored tables.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from ..study.sensitivity_block import (  # noqa: F401 (re-exported)
    METHODS, MORRIS_LEVELS, RUN_OUTPUTS, SENSITIVITY_KEYS, SensitivitySpec, check_design_size,
    check_sensitivity, design, output_names, salib_problem)
from ..trajectory import MODELS

__all__ = ["METHODS", "SensitivitySpec", "check_design_size", "design", "indices", "analyze_tables",
           "output_names", "check_sensitivity", "CONF_LEVEL", "NUM_RESAMPLES", "MORRIS_LEVELS"]

CONF_LEVEL = 0.95
"""Confidence level of the bootstrap intervals of the indices."""
NUM_RESAMPLES = 200
"""Bootstrap resamples of the confidence intervals."""


def indices(method: str, names: Sequence[str], bounds: Sequence[tuple[float, float]],
            X: np.ndarray, outputs: Mapping[str, np.ndarray], *, seed: int = 0) -> pd.DataFrame:
    """Sensitivity indices of each output on the design ``X``.

    Parameters
    ----------
    method : {"sobol", "morris"}
    names : sequence of str
        The inputs, one per column of ``X``.
    bounds : sequence of (float, float)
    X : ndarray, shape (rows, d)
        The design (:func:`design`), rows in its order.
    outputs : mapping of str to ndarray, shape (rows,)
        Output name -> its value on each row of ``X``.
    seed : int
        Of the bootstrap of the confidence intervals.

    Returns
    -------
    pandas.DataFrame
        One row per (output, input): ``sobol``: ``S1, S1_conf, ST, ST_conf`` (the
        half-widths of the :data:`CONF_LEVEL` intervals); ``morris``: ``mu, mu_star,
        mu_star_conf, sigma`` (elementary effects: the output's change per whole range of the
        input, in the output's unit; a linear output's ``mu_star`` is slope x range).
        ``n_rows``, ``n_missing`` (rows whose output is not finite: the indices are then
        null, since the scheme needs every row).
    """
    problem = salib_problem(bounds, names)
    rows = []
    for output, y in outputs.items():
        y = np.asarray(y, dtype=float)
        missing = int(np.count_nonzero(~np.isfinite(y)))
        base = {"output": output, "method": method, "n_rows": int(len(y)), "n_missing": missing}
        result = None
        if missing == 0:
            if method == "sobol":
                from SALib.analyze import sobol

                result = sobol.analyze(problem, y, calc_second_order=False, num_resamples=NUM_RESAMPLES,
                                       conf_level=CONF_LEVEL, seed=seed)
            else:
                from SALib.analyze import morris

                result = morris.analyze(problem, np.asarray(X), y, num_resamples=NUM_RESAMPLES,
                                        conf_level=CONF_LEVEL, num_levels=MORRIS_LEVELS, seed=seed)
        keys = ("S1", "S1_conf", "ST", "ST_conf") if method == "sobol" else \
            ("mu", "mu_star", "mu_star_conf", "sigma")
        for j, name in enumerate(names):
            row = {**base, "input": name}
            for key in keys:
                row[key] = float(np.asarray(result[key])[j]) if result is not None else math.nan
            rows.append(row)
    return pd.DataFrame(rows)


def _output(runs: pd.DataFrame, pairs: pd.DataFrame | None, name: str, case_ids: Sequence[str]) -> np.ndarray:
    for model in MODELS:
        suffix = f"_{model}"
        if name.endswith(suffix) and name[:-len(suffix)] in RUN_OUTPUTS:
            mine = runs[runs["model"] == model].set_index("case_id")[name[:-len(suffix)]]
            return pd.to_numeric(mine.reindex(case_ids), errors="coerce").astype(float).to_numpy()
    column = pairs.set_index("case_id")[name].reindex(case_ids)
    if column.dtype == object or str(column.dtype) == "boolean":
        column = column.astype("float64")
    return column.astype(float).to_numpy()


def analyze_tables(study: Any, runs: pd.DataFrame, pairs: pd.DataFrame | None) -> pd.DataFrame:
    """:func:`indices` of ``study.sensitivity``'s outputs from a study's tables.

    The design rows are matched to the cases by their input values (a case may stand for
    several rows of a Morris design); each output is read from ``runs`` (a run figure with
    the model as suffix) or ``pairs``.
    """
    spec = study.sensitivity
    X = spec.design()
    cases = runs.drop_duplicates("case_id")
    by_point = {tuple(float(v) for v in row): cid
                for cid, row in zip(cases["case_id"], cases[list(spec.names)].to_numpy())}
    missing = [i for i, row in enumerate(X) if tuple(float(v) for v in row) not in by_point]
    if missing:
        raise ValueError(f"design row {missing[0]} ({X[missing[0]].tolist()}) has no case in the tables "
                         f"({len(missing)} rows without one); run the study to completion")
    case_ids = [by_point[tuple(float(v) for v in row)] for row in X]
    outputs = {name: _output(runs, pairs, name, case_ids) for name in spec.outputs}
    return indices(spec.method, spec.names, spec.bounds, X, outputs, seed=spec.seed)
