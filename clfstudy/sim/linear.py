"""Frozen-time linearisation of a closed loop at its own state (the eigenvalue criterion's matrices).

At a time t and a state ``x = (v, theta, alpha, q, h, dP)`` of a run, with t held (thrust and
wind at their values at t), the closed loop ``x' = f_cl(t, x) = f(t, x, u(t, x))`` of the plant
``f`` (:func:`clfstudy.model.plant_rhs_wind`) under the controls ``u = (dm, dP_rate)`` of laws
(12) and (10) (:func:`clfstudy.control.control_law`) is linearised by central differences:

* ``A_cl = d f_cl / d x`` (6 x 6), the closed loop's own right-hand side
  (:func:`clfstudy.control.closed_loop_rhs_wind`, the function the engine integrates) differenced;
* ``A_plant = d f / d x`` with the controls held at ``u(t, x)``, ``B = d f / d u`` (6 x 2, columns
  ``dm``, ``dP_rate``) and the law's gains ``K = d u / d x`` (2 x 6, the commanded controls
  before the limits), so that ``A_cl = A_plant + B K`` wherever no limit is active.

The difference step of each state is :data:`LINEAR_STEP` times ``max(|x_i|, STATE_SCALE[i])``
(scaled per state: metres of altitude and radians of angle differ by four orders of magnitude).

A time is *valid* when phi is feasible and no limit is active (stabilizer position, nozzle
position or rate) at that state, and the matrices are finite: only there is ``f_cl`` smooth
and the law's linearisation the loop's.  :func:`eigenvalues_at` and :func:`run_eigenvalues`
give the spectra of a run's stored samples without simulating again (the per-run figures,
the adequacy checks T3 and T4); :func:`linearize` and :func:`closed_loop_eigenvalues`
simulate the case first.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..trajectory import STATE_NAMES, RunResult
from ._numba_cache import (
    KERNEL_OPTIONS,  # keys the kernel cache by code version; before any @njit
)
from .aircraft import CaseParams
from .canonical import sorted_eigenvalues  # one sort of a stack's eigenvalues for J_e and A_cl
from .control import (
    C_DM,
    C_DM_CMD,
    C_DM_LIMITED,
    C_DP_LIMITED,
    C_DP_RATE,
    C_DP_RATE_CMD,
    C_INFEASIBLE,
    N_CONTROL,
    closed_loop_rhs_wind,
)
from .model import (
    MODEL_CY_DM,
    N_STATE,
    RHO_SCALE,
    density,
    param_vector,
    plant_rhs_wind,
    set_thrust,
    thrust_at,
)
from .wind import wind_at

__all__ = [
    "CONTROL_NAMES",
    "CONTROL_STEP",
    "LINEAR_STEP",
    "STATE_SCALE",
    "Linearization",
    "LinearizedRun",
    "closed_loop_eigenvalues",
    "eigenvalues_at",
    "linearize",
    "linearize_at",
    "run_eigenvalues",
    "sorted_eigenvalues",
]

CONTROL_NAMES = ("dm", "dP_rate")
"""The controls, the columns of ``B`` and the rows of ``K``: stabilizer deflection [rad], nozzle
rate [rad/s]."""
LINEAR_STEP = 2e-7
"""Relative central-difference step.  The closed loop's third derivatives are large near
alpha = 45 deg (phi_x = -F_x / F_alpha with F_alpha about 0.06 1/s): on F with CY_dm = 1 at
t = 3.6 s the law's gain d dP_rate / d theta moves by 4.9e-6 from step 1e-6 to 1e-7 and by 4e-10
from 3e-7 to 1e-7 (truncation error about 5 step^2 relative), the largest eigenvalue by 4e-8 and
4e-11 1/s; the round-off error is about 1e-16 / step relative."""
STATE_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 1000.0, 1.0])
"""Floor of each state's step scale (v [m/s], theta, alpha [rad], q [rad/s], h [m], dP [rad]):
the step of state i is ``LINEAR_STEP * max(|x_i|, STATE_SCALE[i])``."""
CONTROL_STEP = np.array([1e-6, 1e-6])
"""Central-difference steps of the controls in ``B``: dm [rad], dP_rate [rad/s]."""


@njit(**KERNEL_OPTIONS)
def _plant(t, y, p, wind, dm, rate, dy):
    u_g, w_g = wind_at(t, wind)
    plant_rhs_wind(y, p, density(y[4], p[RHO_SCALE]), dm, rate, dy, u_g, w_g)


@njit(**KERNEL_OPTIONS)
def linear_kernel(p0, seg_t, seg_P, wind, t, Y, steps, u_steps, pieces, A_cl, A_plant, B, K, U, valid):
    """The closed loop's and the open loop's Jacobians at each ``(t[k], Y[k])``.

    Parameters
    ----------
    p0 : ndarray (N_PARAMS,)
        Parameter vector of the model; its thrust entry is set from the schedule.
    seg_t, seg_P : ndarray (n_seg,)
        Thrust schedule (segment start times [s], thrust [N]).
    wind : ndarray
        The case's wind table (:func:`clfstudy.wind.wind_table`; empty: still air).
    t : ndarray (n,)
        Times [s].
    Y : ndarray (n, 6)
        States.
    steps : ndarray (n, 6)
        Central-difference step of each state at each time.
    u_steps : ndarray (2,)
        Central-difference steps of dm [rad] and dP_rate [rad/s].
    pieces : ndarray of bool (n,)
        Where the open-loop pieces ``A_plant`` and ``B`` are wanted (elsewhere left as they are:
        the eigenvalues need ``A_cl`` only).
    A_cl, A_plant : ndarray (n, 6, 6)
        Output: ``d f_cl / d x`` and ``d f / d x`` (controls held).
    B : ndarray (n, 6, 2)
        Output: ``d f / d u``.
    K : ndarray (n, 2, 6)
        Output: ``d u_cmd / d x`` (the laws before their limits).
    U : ndarray (n, 2)
        Output: the applied controls (dm [rad], dP_rate [rad/s]) at the state.
    valid : ndarray of bool (n,)
        Output: phi feasible and no limit active at the state and at every differenced
        neighbour, every matrix finite.
    """
    p = p0.copy()
    y = np.empty(N_STATE)
    f_p = np.empty(N_STATE)
    f_m = np.empty(N_STATE)
    work = np.empty(N_CONTROL)
    w_p = np.empty(N_CONTROL)
    w_m = np.empty(N_CONTROL)
    for k in range(t.shape[0]):
        set_thrust(p, thrust_at(t[k], seg_t, seg_P))
        ok = True
        for i in range(N_STATE):
            y[i] = Y[k, i]
            if not math.isfinite(y[i]):
                ok = False
        if not ok:  # not reached (NaN state): nothing to difference
            valid[k] = False
            continue
        closed_loop_rhs_wind(t[k], y, p, wind, f_p, work)  # the base point: its record
        dm0, rate0 = work[C_DM], work[C_DP_RATE]
        U[k, 0], U[k, 1] = dm0, rate0
        ok = ok and work[C_INFEASIBLE] == 0.0 and work[C_DM_LIMITED] == 0.0 and work[C_DP_LIMITED] == 0.0
        for j in range(N_STATE):
            h = steps[k, j]
            y[j] = Y[k, j] + h
            closed_loop_rhs_wind(t[k], y, p, wind, f_p, w_p)
            y[j] = Y[k, j] - h
            closed_loop_rhs_wind(t[k], y, p, wind, f_m, w_m)
            for i in range(N_STATE):
                A_cl[k, i, j] = (f_p[i] - f_m[i]) / (2.0 * h)
            for rec in (w_p, w_m):  # a difference across a limit or the fold's clamp is no derivative
                if rec[C_INFEASIBLE] != 0.0 or rec[C_DM_LIMITED] != 0.0 or rec[C_DP_LIMITED] != 0.0:
                    ok = False
            K[k, 0, j] = (w_p[C_DM_CMD] - w_m[C_DM_CMD]) / (2.0 * h)
            K[k, 1, j] = (w_p[C_DP_RATE_CMD] - w_m[C_DP_RATE_CMD]) / (2.0 * h)
            if not pieces[k]:
                y[j] = Y[k, j]
                continue
            y[j] = Y[k, j] + h
            _plant(t[k], y, p, wind, dm0, rate0, f_p)
            y[j] = Y[k, j] - h
            _plant(t[k], y, p, wind, dm0, rate0, f_m)
            y[j] = Y[k, j]
            for i in range(N_STATE):
                A_plant[k, i, j] = (f_p[i] - f_m[i]) / (2.0 * h)
        for c in range(2 if pieces[k] else 0):
            du = u_steps[c]
            if c == 0:
                _plant(t[k], y, p, wind, dm0 + du, rate0, f_p)
                _plant(t[k], y, p, wind, dm0 - du, rate0, f_m)
            else:
                _plant(t[k], y, p, wind, dm0, rate0 + du, f_p)
                _plant(t[k], y, p, wind, dm0, rate0 - du, f_m)
            for i in range(N_STATE):
                B[k, i, c] = (f_p[i] - f_m[i]) / (2.0 * du)
        for i in range(N_STATE):
            for j in range(N_STATE):
                if not math.isfinite(A_cl[k, i, j]) or (pieces[k] and not math.isfinite(A_plant[k, i, j])):
                    ok = False
            for c in range(2):
                if not math.isfinite(K[k, c, i]) or (pieces[k] and not math.isfinite(B[k, i, c])):
                    ok = False
        valid[k] = ok


@dataclass(frozen=True)
class LinearizedRun:
    """The linearisations of one closed loop at several times (what :func:`linearize_at` returns).

    Attributes
    ----------
    model : str
    t : ndarray (n,)
        Times [s].
    states : ndarray (n, 6)
        The states linearised at (SI, radians), in :data:`state_names` order.
    A : ndarray (n, 6, 6)
        Closed-loop matrices ``d f_cl / d x`` [1/s and the ratios of the states' units].
    A_plant : ndarray (n, 6, 6)
        Open-loop matrices ``d f / d x`` with the controls held.
    B : ndarray (n, 6, 2)
        ``d f / d u``, columns :data:`control_names`.
    K : ndarray (n, 2, 6)
        The law's gains ``d u / d x`` (before the limits).
    controls : ndarray (n, 2)
        The applied controls: dm [rad], dP_rate [rad/s].
    valid : ndarray of bool (n,)
        phi feasible, no limit active and the matrices finite.
    """

    model: str
    t: np.ndarray
    states: np.ndarray
    A: np.ndarray
    A_plant: np.ndarray
    B: np.ndarray
    K: np.ndarray
    controls: np.ndarray
    valid: np.ndarray
    state_names: tuple = STATE_NAMES
    control_names: tuple = CONTROL_NAMES

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, k: int) -> Linearization:
        """The linearisation at the ``k``-th time."""
        return Linearization(model=self.model, t=float(self.t[k]), state=self.states[k], A=self.A[k],
                             A_plant=self.A_plant[k], B=self.B[k], K=self.K[k],
                             controls=self.controls[k], valid=bool(self.valid[k]))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` [1/s], shape (n, 6), sorted by real part; NaN rows where not valid."""
        eig = np.full((len(self.t), N_STATE), np.nan + 0j, dtype=complex)
        if self.valid.any():
            eig[self.valid] = sorted_eigenvalues(self.A[self.valid])
        return eig

    def __repr__(self) -> str:
        return f"<LinearizedRun {self.model}: {len(self.t)} times, {int(self.valid.sum())} valid>"


@dataclass(frozen=True)
class Linearization:
    """One closed loop linearised at one time (what :func:`clfstudy.linearize` returns).

    Attributes
    ----------
    model : str
        ``simplified`` or ``full``.
    t : float
        The time [s] (held).
    state : ndarray (6,)
        The run's state at t: v [m/s], theta [rad], alpha [rad], q [rad/s], h [m], dP [rad];
        NaN when the run did not reach t.
    A : ndarray (6, 6)
        The closed-loop matrix ``d f_cl / d x`` (rows and columns :attr:`state_names`).
    A_plant : ndarray (6, 6)
        The plant's ``d f / d x`` with the controls held at their values.
    B : ndarray (6, 2)
        The plant's ``d f / d u``, columns :attr:`control_names` (dm [rad], dP_rate [rad/s]).
    K : ndarray (2, 6)
        The law's gains ``d u / d x`` (laws (12) and (10) before their limits);
        ``A = A_plant + B K`` where :attr:`valid`.
    controls : ndarray (2,)
        The applied dm [rad] and dP_rate [rad/s].
    valid : bool
        phi feasible, no limit active, matrices finite: the laws are in force and ``A`` is the
        loop's linearisation.
    state_names, control_names : tuple of str
    """

    model: str
    t: float
    state: np.ndarray
    A: np.ndarray
    A_plant: np.ndarray
    B: np.ndarray
    K: np.ndarray
    controls: np.ndarray
    valid: bool
    state_names: tuple = STATE_NAMES
    control_names: tuple = CONTROL_NAMES

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of :attr:`A` [1/s], sorted by real part (NaN when not valid)."""
        if not self.valid:
            return np.full(N_STATE, np.nan + 0j, dtype=complex)
        return sorted_eigenvalues(self.A[None])[0]

    def __repr__(self) -> str:
        top = float(np.max(self.eigenvalues.real)) if self.valid else math.nan
        return (f"<Linearization {self.model} at t = {self.t:g} s: "
                f"{'valid' if self.valid else 'not valid'}, max Re {top:.4g} 1/s>")


def _steps(states: np.ndarray) -> np.ndarray:
    scale = np.maximum(np.abs(np.nan_to_num(states, nan=0.0)), STATE_SCALE)
    return np.ascontiguousarray(LINEAR_STEP * scale)


def linearize_at(params: CaseParams, model: str, t: np.ndarray, states: np.ndarray, *,
                 wind: np.ndarray | None = None, pieces: np.ndarray | None = None) -> LinearizedRun:
    """Linearise one closed loop at given times and states (a run's own samples; no simulation).

    Parameters
    ----------
    params : CaseParams
        The resolved case.
    model : {"simplified", "full"}
    t : ndarray (n,)
        Times [s] (held: thrust and wind at their values at t).
    states : ndarray (n, 6)
        The states at those times, in :data:`clfstudy.trajectory.STATE_NAMES` order; a row
        with a NaN is not valid.
    wind : ndarray, optional
        The case's wind table (default :func:`clfstudy.wind.wind_table` of ``params``).
    pieces : ndarray of bool (n,), optional
        Where the open-loop pieces ``A_plant`` and ``B`` are computed (default everywhere; NaN
        elsewhere: the eigenvalues need only ``A``, the margins the pieces).

    Returns
    -------
    LinearizedRun
    """
    from .engine import schedule_arrays  # the engine imports nothing from here
    from .wind import wind_table

    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    n = len(t)
    states = np.ascontiguousarray(states, dtype=float).reshape(n, N_STATE)
    A_cl = np.full((n, N_STATE, N_STATE), np.nan)
    A_plant = np.full((n, N_STATE, N_STATE), np.nan)
    B = np.full((n, N_STATE, 2), np.nan)
    K = np.full((n, 2, N_STATE), np.nan)
    U = np.full((n, 2), np.nan)
    valid = np.zeros(n, dtype=bool)
    if n:
        seg_t, seg_P = schedule_arrays(params)
        table = wind_table(params) if wind is None else np.ascontiguousarray(wind, dtype=float)
        want = np.ones(n, dtype=bool) if pieces is None else np.ascontiguousarray(pieces, dtype=bool)
        linear_kernel(param_vector(params, model), seg_t, seg_P, table, t, states, _steps(states),
                      CONTROL_STEP, want, A_cl, A_plant, B, K, U, valid)
    return LinearizedRun(model=model, t=t, states=states, A=A_cl, A_plant=A_plant, B=B, K=K,
                         controls=U, valid=valid)


def eigenvalues_at(params: CaseParams, model: str, t: np.ndarray, states: np.ndarray, *,
                   wind: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop eigenvalues at given times and states (a run's own samples; no simulation).

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
    t : ndarray (n,)
        Times [s].
    states : ndarray (n, 6)
        The run's states at those times.
    wind : ndarray, optional
        The case's wind table (default: built from ``params``).

    Returns
    -------
    eigenvalues : ndarray of complex (n, 6)
        Eigenvalues of ``A_cl`` [1/s], each row sorted by real part (then imaginary part);
        a row of NaN where the time is not valid (a limit active, phi infeasible, a state
        not finite).
    valid : ndarray of bool (n,)
    """
    n = len(np.asarray(t).reshape(-1))
    lin = linearize_at(params, model, t, states, wind=wind, pieces=np.zeros(n, dtype=bool))  # A only
    return lin.eigenvalues(), lin.valid


def run_eigenvalues(params: CaseParams, run: RunResult, index: np.ndarray, *,
                    wind: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop eigenvalues of a run at its own output samples (no simulation).

    Parameters
    ----------
    params : CaseParams
        The run's resolved case.
    run : RunResult
        The run (its ``t`` and state columns are read).
    index : ndarray of int
        Output samples ``k`` (time ``k dt_out``), e.g. the 24 candidate times of T3
        (:func:`clfstudy.run.pipeline.candidate_index`).
    wind : ndarray, optional
        The case's wind table (default: built from ``params``).

    Returns
    -------
    times : ndarray (n,)
        ``index * dt_out`` [s].
    eigenvalues : ndarray of complex (n, 6)
        Sorted by real part [1/s]; NaN rows at samples not valid or not reached.
    valid : ndarray of bool (n,)
    """
    index = np.asarray(index, dtype=int).reshape(-1)
    times = index * params.dt_out
    eig = np.full((len(index), N_STATE), np.nan + 0j, dtype=complex)
    valid = np.zeros(len(index), dtype=bool)
    reached = index < len(run)
    if reached.any():
        k = index[reached]
        states = np.column_stack([run[name][k] for name in STATE_NAMES])
        eig[reached], valid[reached] = eigenvalues_at(params, run.model, run["t"][k], states, wind=wind)
    return times, eig, valid


def _states_at(params: CaseParams, model: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # the run's own states at the (unique, sorted) times t, simulated once; NaN rows not reached
    from .control import initial_state
    from .engine import flow

    t_out = t if t[0] == 0.0 else np.concatenate([[0.0], t])
    Y, result = flow(params, model, initial_state(params), t_out, rtol=params.rtol, atol=params.atol)
    first = len(t_out) - len(t)
    states = Y[first:].copy()
    states[np.arange(len(t)) + first >= result.n_filled] = np.nan
    return states, t


def linearize(case: Mapping | CaseParams | None, model: str, t: float) -> Linearization:
    """Linearise one closed loop at its own state at time ``t`` (simulating the case up to t).

    Parameters
    ----------
    case : mapping or CaseParams or None
        A (partial) case tree merged over the nominal case, or a resolved :class:`CaseParams`.
    model : {"simplified", "full"}
    t : float
        Time [s] in ``[0, t_end]``.

    Returns
    -------
    Linearization
        Not valid (and its state NaN) when the run stopped before t.
    """
    from .engine import case_times

    params, times = case_times(case, model, [t])
    states, _ = _states_at(params, model, times)
    return linearize_at(params, model, times, states)[0]


def closed_loop_eigenvalues(case: Mapping | CaseParams | None, model: str,
                            times: Sequence[float] | np.ndarray) -> np.ndarray:
    """Eigenvalues of the frozen closed-loop matrix ``A_cl`` along one simulated run.

    Parameters
    ----------
    case : mapping or CaseParams or None
        A (partial) case tree merged over the nominal case, or a resolved :class:`CaseParams`.
    model : {"simplified", "full"}
    times : sequence of float
        Times [s] in ``[0, t_end]``; any order, repeats allowed.

    Returns
    -------
    ndarray of complex, shape (len(times), 6)
        Sorted by real part [1/s]; a row of NaN where the time is not valid (a limit active,
        phi infeasible) or not reached.
    """
    from .engine import case_times

    params, t = case_times(case, model, times)
    out = np.full((len(t), N_STATE), np.nan + 0j, dtype=complex)
    if not len(t):
        return out
    grid, inverse = np.unique(t, return_inverse=True)
    states, _ = _states_at(params, model, grid)
    eig, _ = eigenvalues_at(params, model, grid, states)
    out[:] = eig[inverse]
    return out
