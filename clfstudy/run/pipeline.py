"""One case, end to end and in memory: both runs, their figures and spectra, the adequacy row.

:func:`run_case` is what a worker executes for every case of a study.  It never
raises: a failure inside a run becomes a row with status ``error`` and its message.
It touches no disk (the runner's workers write what it returns).
"""
from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .. import adequacy as metrics
from ..sim.aircraft import CaseParams, resolve
from ..sim.control import TrimError, initial_state
from ..sim.canonical import spectra_at
from ..sim.linear import run_eigenvalues
from ..sim.zerodyn import manifold_zero_dynamics, zero_dynamics_at
from ..sim.engine import simulate, warm_up as warm_up_engine
from ..inputs import resolve_initial
from ..shortrepr import clip
from ..runsummary import (LINEAR_FIGURE_UNITS, RUN_SUMMARY_UNITS, linear_figures,  # noqa: F401 - run_summary
                          run_summary)  # is part of this API
from ..trajectory import MODELS, STATE_NAMES, TRAJECTORY_COLUMNS, RunResult
from ..version import kernel_hash, metric_hash
from ..sim.wind import wind_table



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

    @property
    def verdict(self) -> str | None:
        """The pair's verdict (:data:`clfstudy.adequacy.VERDICTS`); None without a pair row."""
        return None if self.pair is None else self.pair.get("verdict")

    def __repr__(self) -> str:
        runs = ", ".join(f"{r.get('model')} {r.get('status')}" for r in self.runs)
        verdict = "" if self.pair is None else f"; verdict {self.verdict}"
        return clip(f"<CaseOutcome {self.case_id}: {runs}{verdict}>")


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


def candidate_index(params: CaseParams) -> np.ndarray:
    """Output samples of the eigenvalue criterion and of T3/T4 v4: the
    :data:`clfstudy.adequacy.CANONICAL_TIMES` candidate times evenly spaced in [5 %, 95 %] of the
    horizon (:func:`clfstudy.adequacy.canonical_times`), each at the nearest output sample.
    :func:`clfstudy.sim.linear.run_eigenvalues` takes them."""
    return np.rint(metrics.canonical_times(params.t_end) / params.dt_out).astype(int)


def run_spectrum(params: CaseParams, run: RunResult,
                 index: np.ndarray | None = None) -> metrics.RunSpectrum | None:
    """The run's canonical spectrum, fold figure and zero dynamics at the output samples
    ``index`` (default: the planned times).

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
    fold = np.full(len(index), np.nan)
    valid = np.zeros(len(index), dtype=bool)
    lam = np.full(len(index), np.nan)
    if reached.any():
        k = index[reached]
        states = np.column_stack([run[name][k] for name in STATE_NAMES])
        eig[reached], fold[reached], valid[reached] = spectra_at(params, run.model, run["t"][k], states)
        lam[reached] = zero_dynamics_at(params, run.model, run["t"][k], run["v"][k], run["h"][k],
                                        run["dP"][k])
    return metrics.RunSpectrum(times=times, eigenvalues=eig, fold=fold, valid=valid, zero_dynamics=lam)


def run_loop(params: CaseParams, run: RunResult, wind: np.ndarray | None = None) -> metrics.LoopSpectrum | None:
    """The run's frozen closed-loop spectrum (the eigenvalues of A_cl over the six states) at the
    candidate times of T3/T4 (:func:`candidate_index`), from its stored samples
    (:func:`clfstudy.sim.linear.run_eigenvalues`); None for a run without samples."""
    if len(run) == 0:
        return None
    times, eig, _ = run_eigenvalues(params, run, candidate_index(params), wind=wind)
    return metrics.LoopSpectrum(times=times, eigenvalues=eig)


def zero_dynamics_index(params: CaseParams) -> np.ndarray:
    """Output samples of the zero-dynamics growth integral: :data:`clfstudy.adequacy.
    ZERO_DYNAMICS_TIMES` evenly spaced over the horizon, each at the nearest sample."""
    n_out = int(round(params.t_end / params.dt_out)) + 1
    count = min(metrics.ZERO_DYNAMICS_TIMES, n_out)
    return np.unique(np.rint(np.linspace(0.0, n_out - 1, count)).astype(int))


def run_zero_dynamics(params: CaseParams, model: str) -> dict:
    """``zero_dynamics_growth`` and ``zero_dynamics_coverage`` of one model on its case.

    lambda_zd is integrated along the tracking manifold's own speed from the initial state
    (:func:`clfstudy.sim.zerodyn.manifold_zero_dynamics` at :func:`zero_dynamics_index`), whether
    or not the run itself saturates; the growth is null below
    :data:`clfstudy.adequacy.ZERO_DYNAMICS_COVERAGE` (:func:`clfstudy.adequacy.zero_dynamics_figures`).
    """
    times = zero_dynamics_index(params) * params.dt_out
    y0 = initial_state(params)
    _, _, lam = manifold_zero_dynamics(params, model, times, v0=y0[0], h0=y0[4], dP0=y0[5])
    return metrics.zero_dynamics_figures(times, lam, np.isfinite(lam), t_end=params.t_end)


OUTCOMES = metrics.OUTCOMES
"""The values of runs' ``outcome`` column (:data:`clfstudy.adequacy.OUTCOMES`)."""


def run_case(case, *, models: Sequence[str] = MODELS, tolerances: Mapping | None = None,
             channels: Sequence[str] | None = None, adequacy: bool = True,
             margins: bool = True) -> CaseOutcome:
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
        False skips the spectra (A_cl and J_e), the zero dynamics and the pair row (the study's
        ``adequacy: {enabled: false}``; also used to measure the cost of the metrics).
    margins : bool
        False leaves the loop margins of the linear analysis null (``adequacy: {margins:
        false}``); its eigenvalues are computed either way
        (:func:`clfstudy.runsummary.linear_figures`).
    """
    runs: dict[str, RunResult] = {}
    spectra: dict[str, metrics.RunSpectrum | None] = {}
    loops: dict[str, metrics.LoopSpectrum | None] = {}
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
                loops[model] = run_loop(params, run, wind)
            except Exception as error:  # noqa: BLE001 - as a failed simulation
                runs[model] = _failed_run(model, error)
                spectra[model] = loops[model] = None

    linear: dict[str, dict] = {}
    for model, run in runs.items():
        blank = dict.fromkeys(LINEAR_FIGURE_UNITS, math.nan) | {"eigen_criterion": None}
        if isinstance(params, Exception) or len(run) == 0:
            linear[model] = blank
            continue
        try:
            linear[model] = linear_figures(params, run, candidate_index(params), margins=margins, wind=wind)
        except Exception as error:  # noqa: BLE001 - as a failed simulation
            runs[model] = _failed_run(model, error)
            spectra[model] = None
            linear[model] = blank

    rows = []
    figures = {}
    code = {"kernel_hash": kernel_hash(), "metric_hash": metric_hash()}  # the code that ran here
    for model, run in runs.items():
        if isinstance(params, Exception):
            t_end, dm_max, dP_max, zd = math.nan, math.nan, math.nan, None
        else:
            t_end, dm_max, dP_max = params.t_end, params.dm_max, params.dP_max
            zd = run_zero_dynamics(params, model) if adequacy and len(run) else None
        figures[model] = metrics.run_figures(run.columns, status=run.status, t_end=t_end,
                                             tolerances=tolerances, dm_max=dm_max, dP_max=dP_max,
                                             spectrum=spectra.get(model), zero_dynamics=zd,
                                             t_final=run.t_final)
        row = {"case_id": case.case_id, "model": model, **inputs, **run_summary(run),
               **figures[model], **linear[model], **code}
        rows.append(row)
    pair = None
    if adequacy and all(m in runs for m in MODELS):
        s, f = runs[MODELS[0]], runs[MODELS[1]]
        row = metrics.compare_pair(
            s.columns, f.columns, status_s=s.status, status_f=f.status, message_s=s.message,
            message_f=f.message, loop_s=loops.get(MODELS[0]), loop_f=loops.get(MODELS[1]),
            spectrum_s=spectra.get(MODELS[0]), spectrum_f=spectra.get(MODELS[1]),
            tolerances=tolerances, channels=channels, figures_s=figures[MODELS[0]],
            figures_f=figures[MODELS[1]])
        pair = {"case_id": case.case_id, **inputs, **row,
                **{f"{name}_{model}": linear[model][name] for name in LINEAR_FIGURE_UNITS for model in MODELS}}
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


@dataclass(frozen=True)
class _WarmUpCase:
    case_id: str
    tree: dict
    inputs: dict


WARM_UP_TREE = {"simulation": {"t_end": 1.0, "dt_out": 0.05}}
"""A short nominal case whose run loads every kernel of :func:`run_case`."""


def warm_up(adequacy: bool = True) -> float:
    """Load (from numba's cache, or compile) every kernel :func:`run_case` uses: the engine's
    (still air and turbulence), the canonical spectrum's and the metrics'.  Returns seconds.

    The loky backend's fork server runs it (:mod:`clfstudy.run.preload`), so that every worker
    starts with the kernels loaded.
    """
    start = time.perf_counter()
    warm_up_engine()
    run_case(_WarmUpCase("warm-up", WARM_UP_TREE, {}), adequacy=adequacy)
    return time.perf_counter() - start
