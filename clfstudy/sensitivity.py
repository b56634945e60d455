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

import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from .trajectory import MODELS

__all__ = ["METHODS", "SensitivitySpec", "check_design_size", "design", "indices", "analyze_tables",
           "output_names", "check_sensitivity", "CONF_LEVEL", "NUM_RESAMPLES", "MORRIS_LEVELS"]

METHODS = ("sobol", "morris")
"""The sample methods whose designs have sensitivity indices."""
CONF_LEVEL = 0.95
"""Confidence level of the bootstrap intervals of the indices."""
NUM_RESAMPLES = 200
"""Bootstrap resamples of the confidence intervals."""
MORRIS_LEVELS = 4
"""Grid levels of a Morris design (SALib's default; the step is 2/3 of the range)."""
SENSITIVITY_KEYS = ("outputs",)

# Per-run figures that are outputs (wall_s measures the machine, not the case).
# The v3 figures (adequacy.md) are continuous; t_lost and t_first_limit are null on the cases
# that keep tracking or never reach a limit, so they have no indices and are not offered.
_RUN_OUTPUTS = ("t_final", "n_rhs", "n_steps", "n_rejected", "max_abs_e_theta", "final_abs_e_theta",
                "max_abs_e_pitch", "final_abs_e_pitch", "frac_dm_limited", "frac_dP_limited",
                "frac_infeasible", "track_error", "rms_error", "nozzle_margin", "stabilizer_margin",
                "fold_margin", "zero_dynamics_max", "zero_dynamics_growth", "zero_dynamics_coverage")
_TEXT_PAIR_COLUMNS = ("status_", "reason", "outcome_", "transfer", "verdict", "T3_times", "T3_eig_")


def output_names(models: Sequence[str], pairs: bool = True) -> list[str]:
    """The outputs a study of ``models`` can name: run figures with a model suffix and the
    numeric pair columns (with both models and the adequacy metrics enabled)."""
    from .adequacy import PAIR_COLUMNS

    names = [f"{fig}_{m}" for m in models for fig in _RUN_OUTPUTS]
    if pairs and set(MODELS) <= set(models):
        names += [c for c in PAIR_COLUMNS if not c.startswith(_TEXT_PAIR_COLUMNS) and c not in names]
    return names


def check_design_size(method: str, n: int, d: int) -> str | None:
    """What is wrong with ``n`` for ``method`` on ``d`` ranges (a message with the fix), or None."""
    if method == "sobol":
        if n < 2 or n & (n - 1):
            lower = 2 ** max(1, int(math.floor(math.log2(max(n, 2)))))
            return (f"a Sobol' design needs n a power of 2 (the base points of Saltelli's scheme; "
                    f"the study gets n x (d + 2) = n x {d + 2} cases), got {n}; write e.g. n: {lower} "
                    f"or n: {2 * lower}")
    elif method == "morris":
        if n < 2:
            return (f"a Morris design needs at least 2 trajectories (n; the study gets up to n x "
                    f"(d + 1) = n x {d + 1} cases), got {n}; write e.g. n: 20")
    if d < 2 and method in METHODS:
        return f"a {method} design needs at least 2 ranges (inputs), got {d}; add a range"
    return None


def _problem(bounds: Sequence[tuple[float, float]], names: Sequence[str] | None = None) -> dict:
    names = list(names) if names is not None else [f"x{j}" for j in range(len(bounds))]
    return {"num_vars": len(bounds), "names": names, "bounds": [list(map(float, b)) for b in bounds]}


def design(method: str, n: int, seed: int, bounds: Sequence[tuple[float, float]]) -> np.ndarray:
    """The design of ``method`` over ``bounds`` (low, high per input), shape (rows, d).

    ``sobol``: ``n (d + 2)`` rows (Saltelli, first and total order, scrambled with ``seed``);
    ``morris``: ``n (d + 1)`` rows (``n`` trajectories on :data:`MORRIS_LEVELS` levels).
    """
    problem = _problem(bounds)
    if method == "sobol":
        from SALib.sample import sobol

        return np.asarray(sobol.sample(problem, n, calc_second_order=False, scramble=True, seed=seed))
    if method == "morris":
        from SALib.sample import morris

        return np.asarray(morris.sample(problem, n, num_levels=MORRIS_LEVELS, seed=seed))
    raise ValueError(f"method {method!r} has no sensitivity design; expected one of {list(METHODS)}")


@dataclass(frozen=True)
class SensitivitySpec:
    """A validated ``sensitivity`` block with its design.

    Attributes
    ----------
    outputs : tuple of str
    method : {"sobol", "morris"}
    names : tuple of str
        The sampled inputs (dotted leaf paths), in the order of the design's columns.
    bounds : tuple of (float, float)
    n, seed : int
    """

    outputs: tuple
    method: str
    names: tuple
    bounds: tuple
    n: int
    seed: int

    def as_dict(self) -> dict:
        return {"outputs": list(self.outputs), "method": self.method}

    def design(self) -> np.ndarray:
        """The design rows (the cases are its distinct rows)."""
        return design(self.method, self.n, self.seed, self.bounds)


def check_sensitivity(ctx: Any, value: Any, *, sample: Any, others: bool,
                      models: Sequence[str], pairs: bool = True) -> SensitivitySpec:
    """Validate a ``sensitivity`` block (``ctx``: the study's message context)."""
    from .study import describe

    ypath = ("sensitivity",)
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping, got {describe(value)}; write e.g. sensitivity: "
                        f"{{outputs: [B1, max_abs_e_theta_full]}}")
    for key in value:
        if key not in SENSITIVITY_KEYS:
            ctx.unknown(ypath + (key,), key, SENSITIVITY_KEYS)
    method = sample.get("method") if isinstance(sample, Mapping) else None
    if method not in METHODS:
        ctx.fail(ypath, f"sensitivity indices need a sample of method sobol or morris (got "
                        f"{'no sample' if sample is None else describe(method)}); write e.g. sample: "
                        f"{{method: sobol, n: 256, seed: 1, ranges: {{aircraft.mass: [9200, 9400], ...}}}}")
    if others:
        ctx.fail(ypath, "sensitivity indices need the sample alone: remove grid and zip (every "
                        "other input is held at its base value)")
    outputs = value.get("outputs")
    opath = ypath + ("outputs",)
    allowed = output_names(models, pairs)
    if not isinstance(outputs, (list, tuple)) or not outputs:
        ctx.fail(opath, f"expected a non-empty list of outputs, got {describe(outputs)}; write e.g. "
                        f"outputs: [{', '.join(allowed[:2])}]")
    for i, name in enumerate(outputs):
        if name not in allowed:
            near = difflib.get_close_matches(str(name), allowed, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            ctx.fail(opath + (i,), f"unknown output {describe(name)}; {hint}outputs are run figures with "
                                   f"the model as suffix (e.g. max_abs_e_theta_full) or numeric columns of "
                                   f"pairs.parquet (e.g. B1); allowed: {', '.join(allowed)}")
        if name in outputs[:i]:
            ctx.fail(opath + (i,), f"output {name!r} is listed twice; list each output once")
    ranges = sample["ranges"]
    names = tuple(ranges)
    bounds = tuple((float(ranges[k][0]), float(ranges[k][1])) for k in names)
    return SensitivitySpec(outputs=tuple(outputs), method=method, names=names, bounds=bounds,
                           n=int(sample["n"]), seed=int(sample["seed"]))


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
    problem = _problem(bounds, names)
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
        if name.endswith(suffix) and name[:-len(suffix)] in _RUN_OUTPUTS:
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
