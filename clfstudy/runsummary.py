"""The per-run summary figures of runs.parquet (tracking errors, fractions of time limited, the
linear analysis along the manoeuvre) and the unit of every numeric run column."""
from __future__ import annotations

import math

import numpy as np

from .adequacy import RUN_FIGURE_UNITS
from .sim.aircraft import CaseParams
from .sim.linear import LinearizedRun, linearize_at
from .sim.margins import LOOPS, batch_margins
from .trajectory import MODELS, STATE_NAMES, RunResult

LINEAR_FIGURE_UNITS: dict[str, str] = {
    "unstable_mode_max": "1/s", "time_to_double": "s", "eigen_criterion": "bool",
    "phase_margin_dm": "deg", "phase_margin_dP_rate": "deg",
    "gain_margin_dm": "dB", "gain_margin_dP_rate": "dB",
    "delay_margin_dm": "s", "delay_margin_dP_rate": "s",
}
"""The linear analysis of one run (:func:`linear_figures`; runs.parquet, and ``<name>_simplified`` /
``<name>_full`` in pairs.parquet) and their units (the margins in degrees and decibels, as the
field states them)."""
LINEAR_PAIR_UNITS: dict[str, str] = {f"{name}_{model}": unit for name, unit in LINEAR_FIGURE_UNITS.items()
                                     for model in MODELS}
"""The units of the linear figures mirrored per model in pairs.parquet."""
LEVEL3_TIME_TO_DOUBLE = 55.0
"""MIL-F-8785C 3.2.1.2's Level 3 floor on the time to double amplitude of an unstable mode [s]:
``eigen_criterion`` is true when no valid time has an unstable mode doubling faster."""
MARGIN_TIMES = 6
"""The margins are evaluated at this many of the candidate times, evenly spaced among them."""

RUN_SUMMARY_UNITS: dict[str, str] = {
    "t_final": "s", "n_rhs": "1", "n_steps": "1", "n_rejected": "1", "wall_s": "s",
    "max_abs_e_theta": "rad", "final_abs_e_theta": "rad", "max_abs_e_pitch": "rad",
    "final_abs_e_pitch": "rad", "frac_dm_limited": "1", "frac_dP_limited": "1", "frac_infeasible": "1",
    **{name: unit for name, unit in RUN_FIGURE_UNITS.items() if unit},
    **LINEAR_FIGURE_UNITS,
}
"""Unit of every numeric column :func:`clfstudy.run.pipeline.run_case` writes to runs.parquet."""


def margin_positions(n: int) -> np.ndarray:
    """Positions among ``n`` candidate times of the :data:`MARGIN_TIMES` where the margins are
    evaluated: evenly spaced, the first and the last included."""
    return np.unique(np.rint(np.linspace(0, n - 1, min(MARGIN_TIMES, n))).astype(int)) if n else \
        np.empty(0, dtype=int)


def linear_figures(params: CaseParams, run: RunResult, index: np.ndarray, *, margins: bool = True,
                   wind: np.ndarray | None = None) -> dict:
    """The linear analysis of one run at its own output samples (no second simulation).

    Parameters
    ----------
    params : CaseParams
        The run's resolved case.
    run : RunResult
        The run (its state columns are read at ``index``).
    index : ndarray of int
        Output samples of the eigenvalues (the candidate times,
        :func:`clfstudy.run.pipeline.candidate_index`); the margins at :func:`margin_positions` of them.
    margins : bool
        False leaves the margin figures null (``adequacy.margins: false``).
    wind : ndarray, optional
        The case's wind table (default: built from ``params``).

    Returns
    -------
    dict
        Keys :data:`LINEAR_FIGURE_UNITS`, each the worst over the valid samples (no limit active,
        phi feasible, reached): ``unstable_mode_max`` the largest real part of ``A_cl`` [1/s];
        ``time_to_double`` = ln 2 / it [s] (NaN when <= 0); ``eigen_criterion`` true when no
        unstable mode doubles in less than :data:`LEVEL3_TIME_TO_DOUBLE` (None without a valid
        sample); per loop the smallest phase margin [deg], the gain margin smallest in magnitude
        [dB] and the smallest delay margin [s] (inf where a loop has no crossover).
    """
    index = np.asarray(index, dtype=int).reshape(-1)
    at = margin_positions(len(index))
    pieces = np.zeros(len(index), dtype=bool)
    pieces[at] = margins
    lin = _linearized(params, run, index, wind, pieces)
    eig = lin.eigenvalues()
    top = eig.real.max(axis=1) if len(index) else np.empty(0)
    top = top[lin.valid]
    out: dict = dict.fromkeys(LINEAR_FIGURE_UNITS, math.nan)
    out["eigen_criterion"] = None
    if len(top):
        worst = float(np.max(top))
        out["unstable_mode_max"] = worst
        out["time_to_double"] = math.log(2.0) / worst if worst > 0.0 else math.nan
        out["eigen_criterion"] = bool(not worst > 0.0 or out["time_to_double"] >= LEVEL3_TIME_TO_DOUBLE)
    if not margins:
        return out
    computed = batch_margins(lin, at, eig)
    for loop in LOOPS:
        found = [m for m in computed[loop] if m.valid]
        if not found:
            continue
        out[f"phase_margin_{loop}"] = min(m.phase_margin_deg for m in found)
        out[f"gain_margin_{loop}"] = min((m.gain_margin_db for m in found), key=abs)
        out[f"delay_margin_{loop}"] = min(m.delay_margin_s for m in found)
    return out


def _linearized(params: CaseParams, run: RunResult, index: np.ndarray, wind,
                pieces: np.ndarray | None = None) -> LinearizedRun:
    # the run's states at index (NaN rows past its end: not valid)
    n = len(run)
    states = np.full((len(index), len(STATE_NAMES)), np.nan)
    reached = index < n
    if reached.any():
        states[reached] = np.column_stack([run[name][index[reached]] for name in STATE_NAMES])
    return linearize_at(params, run.model, index * params.dt_out, states, wind=wind, pieces=pieces)


def run_summary(run: RunResult) -> dict:
    """The per-run figures of runs.parquet (tracking errors, fractions of time limited)."""
    n = len(run)

    def stat(values, fn):
        return float(fn(values)) if n else math.nan

    return {
        "status": run.status, "message": run.message,
        # the integration method used (auto resolved; checked before samples are computed again)
        "method": run.solver.method if run.solver is not None else None,
        "t_final": run.t_final, "n_rhs": run.n_rhs,
        "n_steps": run.n_steps, "n_rejected": run.n_rejected, "wall_s": run.wall_s,
        "max_abs_e_theta": stat(np.abs(run["e_theta"]), np.max),
        "final_abs_e_theta": stat(np.abs(run["e_theta"]), lambda x: x[-1]),
        "max_abs_e_pitch": stat(np.abs(run["e_pitch"]), np.max),
        "final_abs_e_pitch": stat(np.abs(run["e_pitch"]), lambda x: x[-1]),
        "frac_dm_limited": stat(run["dm_limited"], np.mean),
        "frac_dP_limited": stat(run["dP_limited"], np.mean),
        "frac_infeasible": stat(run["infeasible"], np.mean),
    }
