"""One case, end to end and in memory: both runs, their canonical spectra, the adequacy row.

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
from .canonical import spectra_at
from .engine import simulate
from .inputs import resolve_initial
from .trajectory import MODELS, STATE_NAMES, TRAJECTORY_COLUMNS, RunResult
from .version import kernel_hash, metric_hash
from .wind import wind_table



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


def limit_onsets(run: RunResult) -> np.ndarray:
    """Output samples just before the laws stop being in force: the last valid sample before
    each onset of a limit (dm, dP position or rate) or of phi's infeasibility.

    At most :data:`clfstudy.adequacy.ONSET_TIMES`, the first ones.  Where a run's cascade
    turns repelling, it is there, right before the nozzle saturates; evenly spaced times alone
    can miss it (the limit is active at the next one).
    """
    if len(run) < 2:
        return np.empty(0, dtype=int)
    bad = run["infeasible"] | run["dm_limited"] | run["dP_limited"]
    return np.flatnonzero(~bad[:-1] & bad[1:])[:metrics.ONSET_TIMES]


def spectrum_index(params: CaseParams, runs: Sequence[RunResult]) -> np.ndarray:
    """Output samples of a pair's canonical spectra: the planned times
    (:func:`clfstudy.adequacy.canonical_times`, each at the nearest sample) and the limit
    onsets of every run (:func:`limit_onsets`), sorted, without repeats."""
    planned = np.rint(metrics.canonical_times(params.t_end) / params.dt_out).astype(int)
    return np.unique(np.concatenate([planned, *(limit_onsets(r) for r in runs)]))


def run_spectrum(params: CaseParams, run: RunResult,
                 index: np.ndarray | None = None) -> metrics.RunSpectrum | None:
    """The run's canonical spectrum at the output samples ``index`` (default: the planned times).

    The spectrum is evaluated on the states the run already computed; a sample the run did
    not reach is not valid.  None for a run without samples (an ``error`` run).
    """
    if len(run) == 0:
        return None
    if index is None:
        index = spectrum_index(params, ())
    times = index * params.dt_out
    reached = index < len(run)
    eig = np.full((len(index), 4), np.nan + 0j, dtype=complex)
    internal = np.full(len(index), np.nan)
    valid = np.zeros(len(index), dtype=bool)
    if reached.any():
        k = index[reached]
        states = np.column_stack([run[name][k] for name in STATE_NAMES])
        eig[reached], internal[reached], valid[reached] = spectra_at(params, run.model, run["t"][k],
                                                                     states)
    return metrics.RunSpectrum(times=times, eigenvalues=eig, internal_max_re=internal, valid=valid)


STOPPED = "stopped"
"""Outcome of a run that did not complete (its ``status`` says how it stopped)."""
OUTCOMES = (metrics.TRACKING, metrics.NOT_TRACKING, STOPPED)
"""The values of runs' ``outcome`` column."""


def run_outcome(run: RunResult, tolerances: Mapping | None = None) -> str:
    """The outcome class of one run: ``tracking`` / ``not_tracking`` (a completed run, by
    :func:`clfstudy.adequacy.tracking_outcome` over its own horizon, as T1 classifies it) or
    ``stopped``.

    Parameters
    ----------
    run : RunResult
    tolerances : mapping, optional
        Overrides of :data:`clfstudy.adequacy.DEFAULT_TOLERANCES` (user units).
    """
    if run.status != "completed":
        return STOPPED
    t = run["t"]
    tol = metrics.si_tolerances(tolerances)
    return metrics.tracking_outcome(run.columns, status=run.status, t_start=float(t[0]) if len(t) else 0.0,
                                    t_end=float(t[-1]) if len(t) else 0.0, tol_theta=tol["theta"],
                                    tol_pitch=tol["pitch"])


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
        False skips the canonical spectra and the pair row (the study's
        ``adequacy: {enabled: false}``; also used to measure the cost of the metrics).
    """
    runs: dict[str, RunResult] = {}
    spectra: dict[str, metrics.RunSpectrum | None] = {}
    inputs = dict(case.inputs)
    try:
        params = resolve(case.tree)
        wind = wind_table(params)  # one series per case: both models fly through the same air
        # the initial values given as words (ref, trim) are stored as the numbers used
        inputs = resolve_initial(inputs, initial_state(params))
    except Exception as error:  # noqa: BLE001 - re-raised inside each model's run below
        params = error
    for model in models:
        try:
            if isinstance(params, Exception):
                raise params
            run = simulate(params, model, wind=wind)
        except Exception as error:  # failure isolation: the error becomes data
            run = _failed_run(model, error)
        runs[model] = run
    if adequacy and not isinstance(params, Exception):
        index = spectrum_index(params, list(runs.values()))
        for model, run in runs.items():
            try:
                spectra[model] = run_spectrum(params, run, index)
            except Exception as error:  # noqa: BLE001 - as a failed simulation
                runs[model] = _failed_run(model, error)
                spectra[model] = None

    rows = []
    code = {"kernel_hash": kernel_hash(), "metric_hash": metric_hash()}  # the code that ran here
    for model, run in runs.items():
        row = {"case_id": case.case_id, "model": model, **inputs, **run_summary(run),
               "outcome": run_outcome(run, tolerances), **code}
        rows.append(row)
    pair = None
    if adequacy and all(m in runs for m in MODELS):
        s, f = runs[MODELS[0]], runs[MODELS[1]]
        row = metrics.compare_pair(
            s.columns, f.columns, status_s=s.status, status_f=f.status, message_s=s.message,
            message_f=f.message, spectrum_s=spectra.get(MODELS[0]), spectrum_f=spectra.get(MODELS[1]),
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
