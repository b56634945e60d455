"""The ``sensitivity`` block of a study file and the SALib designs its ``sample`` section draws.

``sample: {method: sobol | morris, n, seed, ranges}`` builds the design with SALib
(:func:`design`); ``sensitivity: {outputs: [...]}`` is checked by :func:`check_sensitivity`
against the outputs a study can name (:func:`output_names`).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from clfstudy.adequacy import PAIR_COLUMNS
from clfstudy.trajectory import MODELS

from .messages import Context, describe

__all__ = ["METHODS", "MORRIS_LEVELS", "SENSITIVITY_KEYS", "RUN_OUTPUTS", "SensitivitySpec", "output_names",
           "check_design_size", "salib_problem", "design", "check_sensitivity"]

METHODS = ("sobol", "morris")
"""The sample methods whose designs have sensitivity indices."""
MORRIS_LEVELS = 4
"""Grid levels of a Morris design (SALib's default; the step is 2/3 of the range)."""
SENSITIVITY_KEYS = ("outputs",)

# Per-run figures that are outputs (wall_s measures the machine, not the case).
# The v3 figures (adequacy.md) are continuous; t_lost and t_first_limit are null on the cases
# that keep tracking or never reach a limit, so they have no indices and are not offered.
RUN_OUTPUTS = ("t_final", "n_rhs", "n_steps", "n_rejected", "max_abs_e_theta", "final_abs_e_theta",
               "max_abs_e_pitch", "final_abs_e_pitch", "frac_dm_limited", "frac_dP_limited",
               "frac_infeasible", "track_error", "rms_error", "nozzle_margin", "stabilizer_margin",
               "fold_margin", "zero_dynamics_max", "zero_dynamics_growth", "zero_dynamics_coverage")
_TEXT_PAIR_COLUMNS = ("status_", "reason", "outcome_", "transfer", "verdict", "T3_times", "T3_eig_",
                      "canonical_times", "canonical_eig_", "T2_first_limit_")


def output_names(models: Sequence[str], pairs: bool = True) -> list[str]:
    """The outputs a study of ``models`` can name: run figures with a model suffix and the
    numeric pair columns (with both models and the adequacy metrics enabled)."""
    names = [f"{fig}_{m}" for m in models for fig in RUN_OUTPUTS]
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


def salib_problem(bounds: Sequence[tuple[float, float]], names: Sequence[str] | None = None) -> dict:
    """The SALib problem of ``bounds`` (names default to ``x0, x1, ...``)."""
    names = list(names) if names is not None else [f"x{j}" for j in range(len(bounds))]
    return {"num_vars": len(bounds), "names": names, "bounds": [list(map(float, b)) for b in bounds]}


def design(method: str, n: int, seed: int, bounds: Sequence[tuple[float, float]]) -> np.ndarray:
    """The design of ``method`` over ``bounds`` (low, high per input), shape (rows, d).

    ``sobol``: ``n (d + 2)`` rows (Saltelli, first and total order, scrambled with ``seed``);
    ``morris``: ``n (d + 1)`` rows (``n`` trajectories on :data:`MORRIS_LEVELS` levels).
    """
    problem = salib_problem(bounds)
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


def check_sensitivity(ctx: Context, value: Any, *, sample: Any, others: bool,
                      models: Sequence[str], pairs: bool = True) -> SensitivitySpec:
    """Validate a ``sensitivity`` block (``ctx``: the study's message context)."""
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
