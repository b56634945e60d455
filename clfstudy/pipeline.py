"""One case, end to end and in memory: both runs, the T3/T4 figures, the adequacy row.

:func:`run_case` is what a worker executes for every case of a study.  It never
raises: a failure inside a run becomes a row with status ``error`` and its message.
It touches no disk (the runner's workers write what it returns).
"""
from __future__ import annotations

import math
import traceback
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from . import adequacy as metrics
from .aircraft import CaseParams, resolve
from .control import TrimError, initial_state
from .diagnostics import closed_loop_jacobians, ftle
from .engine import MAX_STEP, MAX_STEPS, simulate
from .inputs import resolve_initial
from .trajectory import MODELS, TRAJECTORY_COLUMNS, RunResult

STATE_COLUMNS = ("v", "theta", "alpha", "q", "h", "dP")
RUN_FIGURES = {
    # column -> unit; the per-run summary figures of runs.parquet
    "t_final": "s", "n_rhs": "1", "n_steps": "1", "n_rejected": "1", "wall_s": "s",
    "max_abs_e_theta": "rad", "final_abs_e_theta": "rad",
    "max_abs_e_pitch": "rad", "final_abs_e_pitch": "rad",
    "frac_dm_limited": "1", "frac_dP_limited": "1", "frac_infeasible": "1",
    "ftle": "1/s",
}


@dataclass(frozen=True)
class CaseOutcome:
    """What one case produced.

    Attributes
    ----------
    case_id : str
    runs : list of dict
        One row of runs.parquet per model.
    pair : dict or None
        The row of pairs.parquet (None when the study runs one model only).
    trajectories : dict of str to RunResult
        model -> the run (an ``error`` run has an empty trajectory).
    """

    case_id: str
    runs: list
    pair: dict | None
    trajectories: dict


def _failed_run(model: str, error: BaseException) -> RunResult:
    columns = {name: np.empty(0, dtype=bool if unit == "bool" else float)
               for name, unit in TRAJECTORY_COLUMNS.items()}
    message = f"{type(error).__name__}: {error}"
    frames = traceback.extract_tb(error.__traceback__)
    if frames and not isinstance(error, TrimError):  # where an unexpected error came from
        message += f" (at {frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno})"
    return RunResult(model=model, status="error", message=message, t_final=math.nan, n_rhs=0,
                     n_steps=0, n_rejected=0, wall_s=0.0, columns=columns)


def _states(run: RunResult) -> np.ndarray:
    return np.column_stack([run[name] for name in STATE_COLUMNS])


def topology_figures(params: CaseParams, run: RunResult, *, h_max: float = MAX_STEP,
                     max_steps: int = MAX_STEPS) -> tuple[np.ndarray | None, float]:
    """Jacobians at the T3 times that the run reached, and the FTLE (NaN unless completed)."""
    if len(run) == 0:
        return None, math.nan
    t = run["t"]
    wanted = metrics.jacobian_times(params.t_end)
    wanted = wanted[wanted <= t[-1]]
    index = np.clip(np.rint(wanted / params.dt_out).astype(int), 0, len(t) - 1)
    Y = _states(run)
    jac = closed_loop_jacobians(params, run.model, t[index], Y[index])
    if run.status != "completed":
        return jac, math.nan
    exponent = ftle(params, run.model, Y[0], Y[-1], float(t[-1]), rtol=params.rtol, atol=params.atol,
                    h_max=h_max, max_steps=max_steps)
    return jac, exponent


def run_summary(run: RunResult) -> dict:
    """The per-run figures of runs.parquet (tracking errors, fractions of time limited)."""
    n = len(run)

    def stat(values, fn):
        return float(fn(values)) if n else math.nan

    return {
        "status": run.status, "message": run.message, "t_final": run.t_final, "n_rhs": run.n_rhs,
        "n_steps": run.n_steps, "n_rejected": run.n_rejected, "wall_s": run.wall_s,
        "max_abs_e_theta": stat(np.abs(run["e_theta"]), np.max),
        "final_abs_e_theta": stat(np.abs(run["e_theta"]), lambda x: x[-1]),
        "max_abs_e_pitch": stat(np.abs(run["e_pitch"]), np.max),
        "final_abs_e_pitch": stat(np.abs(run["e_pitch"]), lambda x: x[-1]),
        "frac_dm_limited": stat(run["dm_limited"], np.mean),
        "frac_dP_limited": stat(run["dP_limited"], np.mean),
        "frac_infeasible": stat(run["infeasible"], np.mean),
    }


def run_case(case, *, models: Sequence[str] = MODELS, tolerances: Mapping | None = None,
             channels: Sequence[str] | None = None, adequacy: bool = True) -> CaseOutcome:
    """Run one case on each model and compare the pair.

    Parameters
    ----------
    case : clfstudy.study.Case
        Needs ``case_id``, ``tree`` (the full case tree) and ``inputs`` (flat inputs).
    models : sequence of str
        Models to run; the adequacy row needs both.
    tolerances, channels
        Adequacy settings (see :func:`clfstudy.adequacy.compare_pair`).
    adequacy : bool
        False skips the T3/T4 figures and the pair row (runs only; used to measure the
        cost of the metrics).
    """
    runs: dict[str, RunResult] = {}
    figures: dict[str, tuple] = {}
    inputs = dict(case.inputs)
    try:
        params = resolve(case.tree)
        # the initial values given as words (ref, trim) are stored as the numbers used
        inputs = resolve_initial(inputs, initial_state(params))
    except Exception as error:  # noqa: BLE001 - re-raised inside each model's run below
        params = error
    for model in models:
        try:
            if isinstance(params, Exception):
                raise params
            run = simulate(params, model)
            figures[model] = topology_figures(params, run) if adequacy else (None, math.nan)
        except Exception as error:  # failure isolation: the error becomes data
            run = _failed_run(model, error)
            figures[model] = (None, math.nan)
        runs[model] = run

    rows = []
    for model, run in runs.items():
        row = {"case_id": case.case_id, "model": model, **inputs, **run_summary(run),
               "ftle": figures[model][1]}
        rows.append(row)
    pair = None
    if adequacy and all(m in runs for m in MODELS):
        s, f = runs[MODELS[0]], runs[MODELS[1]]
        row = metrics.compare_pair(
            s.columns, f.columns, status_s=s.status, status_f=f.status, message_s=s.message,
            message_f=f.message, jacobians_s=figures[MODELS[0]][0], jacobians_f=figures[MODELS[1]][0],
            ftle_s=figures[MODELS[0]][1], ftle_f=figures[MODELS[1]][1],
            tolerances=tolerances, channels=channels)
        pair = {"case_id": case.case_id, **inputs, **row}
    return CaseOutcome(case_id=case.case_id, runs=rows, pair=pair, trajectories=runs)


def check_initial_states(cases) -> None:
    """Resolve every case's initial state before the first simulation.

    Raises
    ------
    ValueError
        Naming the first case (index, id, its varying inputs) whose ``dP: trim`` has no solution.
    """
    for case in cases:
        try:
            initial_state(resolve(case.tree))
        except TrimError as error:
            raise ValueError(f"case {case.index} ({case.case_id}): {error}") from None
