"""The compiled engine: adaptive Dormand-Prince 5(4) with dense output, and the run loop.

The integrator is written once, in numba, around :func:`clfstudy.control.closed_loop_rhs`.
It steps with the 5th-order solution (local extrapolation), controls the 4th-order
error estimate in the norm of scipy's ``RK45`` (RMS of ``err / (atol + rtol max(|y|, |y_new|))``),
and samples the output grid ``t_k = k dt_out`` with the quartic continuous extension
of Dormand and Prince (Shampine 1986; the coefficients of scipy's ``RK45.P``).

Thrust is piecewise constant: each constant segment is integrated on its own,
starting and ending a step exactly on the step times, so a thrust step costs no
accuracy.  A run stops with status ``diverged`` when the state leaves the flight
envelope (the crossing time is located by bisection on the dense output) and with
``solver_failed`` when the step size collapses or the step budget is spent.
"""
from __future__ import annotations

import math
import time
from typing import Mapping, NamedTuple

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS
from .aircraft import CaseParams, resolve
from .control import (C_DM, C_DM_CMD, C_DM_LIMITED, C_DP_LIMITED, C_DP_RATE, C_INFEASIBLE, C_PHI,
                      N_CONTROL, closed_loop_rhs, closed_loop_rhs_wind, control_law, initial_state)
from .model import MODEL_CY_DM, N_STATE, param_vector, set_thrust, thrust_at
from .trajectory import RunResult, SolverOptions
from .wind import wind_series, wind_table

# Dormand-Prince 5(4) tableau.
DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
])
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
DP_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])
ERROR_EXPONENT = -1.0 / 5.0
"""Step-size exponent, -1 / (error estimator order + 1)."""
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
MAX_STEP = 1.0
"""Max-step guard [s]: no step is longer, whatever the error estimate says."""
MAX_STEPS = 200_000
"""Step budget of one run (accepted plus rejected)."""
BISECTION_ITERATIONS = 60
"""Bisections of the dense output that locate an envelope crossing."""

# The flight envelope: leaving it ends a run as diverged.
V_MIN = 10.0
ALPHA_MAX = 0.5 * math.pi
Q_MAX = 5.0
H_MIN = 0.0

# Integrator return codes.
OK, DIVERGED, STEP_COLLAPSE, STEP_BUDGET = 0, 1, 2, 3
# Envelope codes.
INSIDE, LOW_SPEED, HIGH_ALPHA, LOW_ALTITUDE, HIGH_RATE, NON_FINITE = range(6)
ENVELOPE_MESSAGES = {
    LOW_SPEED: "v < 10 m/s",
    HIGH_ALPHA: "|alpha| > 90 deg",
    LOW_ALTITUDE: "h < 0 m",
    HIGH_RATE: "|q| > 5 rad/s",
    NON_FINITE: "a non-finite state",
}


@njit(**KERNEL_OPTIONS)
def envelope_code(y):
    """Which envelope limit the state violates (INSIDE when none)."""
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return NON_FINITE
    if y[0] < V_MIN:
        return LOW_SPEED
    if abs(y[2]) > ALPHA_MAX:
        return HIGH_ALPHA
    if y[4] < H_MIN:
        return LOW_ALTITUDE
    if abs(y[3]) > Q_MAX:
        return HIGH_RATE
    return INSIDE


@njit(**KERNEL_OPTIONS)
def _rms_scaled(x, scale):
    s = 0.0
    for i in range(x.shape[0]):
        r = x[i] / scale[i]
        s += r * r
    return math.sqrt(s / x.shape[0])


@njit(**KERNEL_OPTIONS)
def _dense(y_old, K, h, x, out):
    # y(t_old + x h) = y_old + h * K^T P [x, x^2, x^3, x^4]
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    for i in range(y_old.shape[0]):
        acc = 0.0
        for s in range(7):
            ks = K[s, i]
            if ks != 0.0:
                acc += ks * (DP_P[s, 0] * x + DP_P[s, 1] * x2 + DP_P[s, 2] * x3 + DP_P[s, 3] * x4)
        out[i] = y_old[i] + h * acc


@njit(**KERNEL_OPTIONS)
def _initial_step(t, y, f, p, wind, rtol, atol, work, tmp_y, tmp_f):
    # Hairer, Norsett & Wanner, II.4 (as scipy's select_initial_step).
    n = y.shape[0]
    scale = np.empty(n)
    for i in range(n):
        scale[i] = atol + abs(y[i]) * rtol
    d0 = _rms_scaled(y, scale)
    d1 = _rms_scaled(f, scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    for i in range(n):
        tmp_y[i] = y[i] + h0 * f[i]
    if wind is None:
        closed_loop_rhs(t + h0, tmp_y, p, tmp_f, work)
    else:
        closed_loop_rhs_wind(t + h0, tmp_y, p, wind, tmp_f, work)
    for i in range(n):
        tmp_y[i] = tmp_f[i] - f[i]
    d2 = _rms_scaled(tmp_y, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    return min(100.0 * h0, h1)


class Integration(NamedTuple):
    """What :func:`integrate` returns (a named record; numba builds it in nopython mode)."""

    code: int
    """How the integration ended: ``OK``, ``DIVERGED``, ``STEP_COLLAPSE`` or ``STEP_BUDGET``."""
    n_filled: int
    """Output samples filled (rows ``Y[:n_filled]``)."""
    t_final: float
    """Time reached [s]: the envelope crossing for ``DIVERGED``."""
    n_rhs: int
    """Right-hand-side evaluations."""
    n_steps: int
    """Accepted steps."""
    n_rejected: int
    """Rejected steps."""
    envelope: int
    """The envelope code of the state that ended a ``DIVERGED`` run (``INSIDE`` otherwise)."""
    h_last: float
    """The last step size [s] (the collapsed one for ``STEP_COLLAPSE``)."""


@njit(inline="always", **KERNEL_OPTIONS)
def attempt_step(t, y, f, h, t_new, p, wind, rtol, atol, K, y_stage, y_new, f_new, tmp, work,
                 err_vec, scale):
    """One Dormand-Prince 5(4) step of size ``h`` from ``(t, y)`` with ``f = rhs(t, y)``.

    Fills the stages ``K`` (row 6 is ``f_new = rhs(t_new, y_new)``, first same as last),
    the 5th-order solution ``y_new`` and returns the scaled RMS error estimate (accept
    when < 1).  Six right-hand-side evaluations; ``t_new`` [s] is the end of the step
    (passed in so that the last step of a segment ends exactly on its end time).
    """
    n = y.shape[0]
    for i in range(n):
        K[0, i] = f[i]
    for s in range(1, 6):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += DP_A[s, j] * K[j, i]
            y_stage[i] = y[i] + h * acc
        if wind is None:
            closed_loop_rhs(t + DP_C[s] * h, y_stage, p, tmp, work)
        else:
            closed_loop_rhs_wind(t + DP_C[s] * h, y_stage, p, wind, tmp, work)
        for i in range(n):
            K[s, i] = tmp[i]
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += DP_B[j] * K[j, i]
        y_new[i] = y[i] + h * acc
    if wind is None:
        closed_loop_rhs(t_new, y_new, p, f_new, work)
    else:
        closed_loop_rhs_wind(t_new, y_new, p, wind, f_new, work)
    for i in range(n):
        K[6, i] = f_new[i]
        acc = 0.0
        for j in range(7):
            acc += DP_E[j] * K[j, i]
        err_vec[i] = h * acc
        scale[i] = atol + max(abs(y[i]), abs(y_new[i])) * rtol
    return _rms_scaled(err_vec, scale)


@njit(inline="always", **KERNEL_OPTIONS)
def step_factor(err, rejected):
    """The factor of the next step size after an error estimate ``err`` (scipy's RK45 rule).

    Accepted (``err < 1``): grow by at most ``MAX_FACTOR``, not at all right after a
    rejection; rejected: shrink by at least ``MIN_FACTOR`` (at once for a non-finite error).
    """
    if err < 1.0:
        if err == 0.0:
            factor = MAX_FACTOR
        else:
            factor = min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
        if rejected:
            factor = min(1.0, factor)
        return factor
    if not math.isfinite(err):
        return MIN_FACTOR
    return max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT)


@njit(inline="always", **KERNEL_OPTIONS)
def emit_samples(y, K, t, h, t_stop, t_out, k, Y, tmp):
    """Fill the output rows ``Y[k:]`` with ``t_out <= t_stop`` from the dense output of the step
    ``(t, y, K, h)`` alone (the samples before an envelope crossing).  Returns the next row to fill.
    """
    n_out = t_out.shape[0]
    while k < n_out and t_out[k] <= t_stop:
        _dense(y, K, h, (t_out[k] - t) / h, tmp)
        Y[k, :] = tmp
        k += 1
    return k


@njit(inline="always", **KERNEL_OPTIONS)
def locate_crossing(y, K, t, h, env, tmp):
    """The time [s] the dense output of the step ``(t, y, K, h)`` leaves the envelope.

    Bisection (``BISECTION_ITERATIONS``) on the step fraction for the last inside point;
    a non-finite end state (``env == NON_FINITE``) has no trustworthy dense output, so
    the crossing is the step's start.
    """
    lo, hi = 0.0, 1.0
    if env != NON_FINITE:
        for _ in range(BISECTION_ITERATIONS):
            mid = 0.5 * (lo + hi)
            _dense(y, K, h, mid, tmp)
            if envelope_code(tmp) == INSIDE:
                lo = mid
            else:
                hi = mid
    return t + lo * h


@njit(**KERNEL_OPTIONS)
def integrate(p0, seg_t, seg_P, y0, t_out, rtol, atol, h_max, max_steps, first_step, Y, wind=None):
    """Integrate the closed loop over ``[0, t_out[-1]]`` and sample it at ``t_out``.

    Parameters
    ----------
    p0 : ndarray (N_PARAMS,)
        Parameter vector; its thrust entry is replaced segment by segment.
    seg_t, seg_P : ndarray (n_seg,)
        Thrust schedule: segment start times [s] (first 0, increasing) and thrust [N].
    y0 : ndarray (6,)
        Initial state.
    t_out : ndarray (n_out,)
        Output times [s], increasing, ``t_out[0] = 0``.
    rtol, atol : float
        Tolerances of the error control.
    h_max : float
        Max-step guard [s].
    max_steps : int
        Step budget (accepted plus rejected).
    first_step : float
        First step of each thrust segment [s]; 0 selects it automatically (Hairer's rule).
    Y : ndarray (n_out, 6)
        Output: states at the output times (filled up to the returned count).
    wind : ndarray or None, optional
        Wind table (:func:`clfstudy.wind.wind_table`); None (default) is still air.  Every
        right-hand side call branches on ``wind is None``, which numba decides when it
        compiles: the still-air specialisation is the still-air closed loop alone (a wrapper
        function around the two calls cost 20 % per run, measured).

    Returns
    -------
    Integration
        The named record (code, n_filled, t_final, n_rhs, n_steps, n_rejected, envelope, h_last).
    """
    n = y0.shape[0]
    n_out = t_out.shape[0]
    t_end = t_out[n_out - 1]
    p = p0.copy()
    y = y0.copy()
    y_new = np.empty(n)
    y_stage = np.empty(n)
    f = np.empty(n)
    f_new = np.empty(n)
    K = np.zeros((7, n))
    work = np.empty(N_CONTROL)
    tmp = np.empty(n)
    scale = np.empty(n)
    err_vec = np.empty(n)
    n_rhs = 0
    n_steps = 0
    n_rej = 0
    t = 0.0
    h = 0.0
    k = 0

    env = envelope_code(y)
    if env != INSIDE:
        return Integration(DIVERGED, 0, 0.0, n_rhs, n_steps, n_rej, env, h)
    while k < n_out and t_out[k] <= t:
        Y[k, :] = y
        k += 1

    n_seg = seg_t.shape[0]
    for seg in range(n_seg):
        t_seg_end = seg_t[seg + 1] if seg + 1 < n_seg else t_end
        if t_seg_end > t_end:
            t_seg_end = t_end
        if t_seg_end <= t:
            continue
        set_thrust(p, seg_P[seg])
        if wind is None:
            closed_loop_rhs(t, y, p, f, work)
        else:
            closed_loop_rhs_wind(t, y, p, wind, f, work)
        n_rhs += 1
        if first_step > 0.0:
            h = first_step
        else:
            h = _initial_step(t, y, f, p, wind, rtol, atol, work, tmp, f_new)
            n_rhs += 1
        while t < t_seg_end:
            min_step = 10.0 * (np.nextafter(abs(t), np.inf) - abs(t))
            h = min(h, h_max)
            last = False
            if t + h >= t_seg_end:
                h = t_seg_end - t
                last = True
            rejected = False
            while True:
                if h < min_step:
                    return Integration(STEP_COLLAPSE, k, t, n_rhs, n_steps, n_rej, INSIDE, h)
                if n_steps + n_rej >= max_steps:
                    return Integration(STEP_BUDGET, k, t, n_rhs, n_steps, n_rej, INSIDE, h)
                t_new = t_seg_end if last else t + h
                err = attempt_step(t, y, f, h, t_new, p, wind, rtol, atol, K, y_stage, y_new,
                                   f_new, tmp, work, err_vec, scale)
                n_rhs += 6
                factor = step_factor(err, rejected)
                if err < 1.0:
                    break
                h *= factor
                last = False
                if t + h >= t_seg_end:
                    h = t_seg_end - t
                    last = True
                rejected = True
                n_rej += 1
            n_steps += 1

            env = envelope_code(y_new)
            if env != INSIDE:
                # Keep the samples before the crossing (all from the dense output).
                t_cross = locate_crossing(y, K, t, h, env, tmp)
                k = emit_samples(y, K, t, h, t_cross, t_out, k, Y, tmp)
                return Integration(DIVERGED, k, t_cross, n_rhs, n_steps, n_rej, env, h)

            # The samples of an accepted step, written out here rather than by emit_samples:
            # the helper cost 4 % per run here, measured (the sample at the step's end is y_new).
            while k < n_out and t_out[k] <= t_new:
                if t_out[k] == t_new:
                    Y[k, :] = y_new
                else:
                    _dense(y, K, h, (t_out[k] - t) / h, tmp)
                    Y[k, :] = tmp
                k += 1
            t = t_new
            for i in range(n):
                y[i] = y_new[i]
                f[i] = f_new[i]
            h *= factor
    return Integration(OK, k, t, n_rhs, n_steps, n_rej, INSIDE, h)


@njit(**KERNEL_OPTIONS)
def controller_outputs(p0, seg_t, seg_P, t_out, Y, n_filled, A):
    """The controller record at each output sample (thrust right-continuous in t)."""
    p = p0.copy()
    for k in range(n_filled):
        set_thrust(p, thrust_at(t_out[k], seg_t, seg_P))
        control_law(t_out[k], Y[k], p, A[k])


def output_times(t_end: float, dt_out: float) -> np.ndarray:
    """The output grid ``t_k = k dt_out``, k = 0 .. round(t_end / dt_out)."""
    return np.arange(int(round(t_end / dt_out)) + 1) * dt_out


def schedule_arrays(params: CaseParams) -> tuple[np.ndarray, np.ndarray]:
    seg_t = np.array([t for t, _ in params.schedule], dtype=float)
    seg_P = np.array([thrust for _, thrust in params.schedule], dtype=float)
    return seg_t, seg_P


def as_params(case: Mapping | CaseParams | None) -> CaseParams:
    """A :class:`CaseParams` from a case tree (partial trees merged over the nominal)."""
    if isinstance(case, CaseParams):
        return case
    return resolve(case or {})


class Flow(NamedTuple):
    """What :func:`flow` returns: the sampled states and the integrator's record."""

    Y: np.ndarray
    """States at the output times, shape (n_out, 6); rows from ``result.n_filled`` on are NaN."""
    result: Integration
    """How the integration went (:class:`Integration`)."""


def flow(params: CaseParams, model: str, y0: np.ndarray, t_out: np.ndarray, *,
         rtol: float, atol: float, h_max: float = MAX_STEP, max_steps: int = MAX_STEPS,
         first_step: float = 0.0, wind: np.ndarray | None = None) -> Flow:
    """Integrate from ``y0`` and sample at ``t_out``: a :class:`Flow` ``(Y, result)``.

    ``wind``: the case's wind table (default: :func:`clfstudy.wind.wind_table` of ``params``).
    """
    p = param_vector(params, model)
    seg_t, seg_P = schedule_arrays(params)
    wind = wind_table(params) if wind is None else wind
    Y = np.full((len(t_out), N_STATE), np.nan)
    out = integrate(p, seg_t, seg_P, np.asarray(y0, dtype=float), np.asarray(t_out, dtype=float),
                    float(rtol), float(atol), float(h_max), int(max_steps), float(first_step), Y,
                    wind if wind.shape[0] else None)
    return Flow(Y, Integration(*out))


def simulate(case: Mapping | CaseParams | None = None, model: str = "full", *,
             rtol: float | None = None, atol: float | None = None,
             h_max: float = MAX_STEP, max_steps: int = MAX_STEPS, first_step: float = 0.0,
             wind: np.ndarray | None = None) -> RunResult:
    """Simulate one closed loop on the case's output grid.

    Parameters
    ----------
    case : mapping or CaseParams, optional
        The nested case tree of the study contract (partial trees are merged over
        the nominal case), or a resolved :class:`CaseParams`.  Default: nominal.
    model : {"simplified", "full"}
        The plant; the controller is the same for both.
    rtol, atol : float, optional
        Override the case's ``simulation.rtol`` / ``simulation.atol``.
    h_max : float
        Max-step guard [s].
    max_steps : int
        Step budget.
    first_step : float
        First step of each thrust segment [s]; 0 (default) chooses it automatically.
    wind : ndarray, optional
        The case's wind table (:func:`clfstudy.wind.wind_table`), to share one series
        between the two models of a case; default: built from the case.

    Returns
    -------
    RunResult
        Status ``completed``, ``diverged`` (trajectory kept up to the envelope
        crossing) or ``solver_failed``; the trajectory columns of
        :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.
    """
    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    params = as_params(case)
    rtol = params.rtol if rtol is None else float(rtol)
    atol = params.atol if atol is None else float(atol)
    t_out = output_times(params.t_end, params.dt_out)
    y0 = initial_state(params)
    start = time.perf_counter()
    wind = wind_table(params) if wind is None else wind
    solver = SolverOptions(rtol=rtol, atol=atol, h_max=float(h_max), max_steps=int(max_steps),
                           first_step=float(first_step))
    Y, out = flow(params, model, y0, t_out, rtol=solver.rtol, atol=solver.atol,
                  h_max=solver.h_max, max_steps=solver.max_steps, first_step=solver.first_step,
                  wind=wind)
    wall = time.perf_counter() - start
    code, n_filled, t_final, env, h_last = out.code, out.n_filled, out.t_final, out.envelope, out.h_last
    if code == OK:
        status, message = "completed", ""
    elif code == DIVERGED:
        status = "diverged"
        message = f"left the envelope ({ENVELOPE_MESSAGES[env]}) at t = {t_final:.4f} s"
    elif code == STEP_COLLAPSE:
        status = "solver_failed"
        message = f"step size collapsed to {h_last:.3g} s at t = {t_final:.4f} s"
    else:
        status = "solver_failed"
        message = f"step budget of {max_steps} steps spent at t = {t_final:.4f} s"
    columns = trajectory_columns(params, model, t_out[:n_filled], Y[:n_filled], wind=wind)
    return RunResult(model=model, status=status, message=message, t_final=float(t_final),
                     n_rhs=int(out.n_rhs), n_steps=int(out.n_steps), n_rejected=int(out.n_rejected),
                     wall_s=wall, columns=columns, params=params, solver=solver)


def trajectory_columns(params: CaseParams, model: str, t: np.ndarray, Y: np.ndarray, *,
                       wind: np.ndarray | None = None) -> dict:
    """All trajectory columns from the sampled states (controller re-evaluated per sample).

    ``wind``: the case's wind table (default: built from ``params``).
    """
    p = param_vector(params, model)
    seg_t, seg_P = schedule_arrays(params)
    A = np.empty((len(t), N_CONTROL))
    controller_outputs(p, seg_t, seg_P, np.ascontiguousarray(t), np.ascontiguousarray(Y), len(t), A)
    v, theta, alpha, q, h, dP = (Y[:, i].copy() for i in range(N_STATE))
    wind = wind_table(params) if wind is None else wind
    if wind.shape[0] == 0:  # still air: the air-relative values are the state's, exactly
        u_g, w_g, alpha_a, v_a = np.zeros(len(t)), np.zeros(len(t)), alpha.copy(), v.copy()
    else:
        W = np.empty((len(t), 2))
        wind_series(np.ascontiguousarray(t, dtype=float), wind, W)
        u_g, w_g = W[:, 0].copy(), W[:, 1].copy()
        alpha_a, v_a = _air_relative_columns(v, alpha, u_g, w_g)
    theta_ref = params.theta_m * (1.0 + np.sin(params.omega * t))
    pitch = theta + alpha
    e_theta = theta - theta_ref
    e_pitch = pitch - params.pitch_ref
    phi = A[:, C_PHI].copy()
    return {
        "t": np.asarray(t, dtype=float).copy(), "v": v, "theta": theta, "alpha": alpha, "q": q, "h": h,
        "pitch": pitch, "dP": dP, "dm": A[:, C_DM].copy(), "dm_cmd": A[:, C_DM_CMD].copy(),
        "dP_rate": A[:, C_DP_RATE].copy(), "theta_ref": theta_ref, "phi": phi,
        "e_theta": e_theta, "e_alpha": alpha - phi, "e_pitch": e_pitch,
        "e_q": q - params.a4 * e_pitch, "V_clf": e_theta ** 2 + e_pitch ** 2,
        "infeasible": A[:, C_INFEASIBLE] > 0.5, "dm_limited": A[:, C_DM_LIMITED] > 0.5,
        "dP_limited": A[:, C_DP_LIMITED] > 0.5,
        "u_g": u_g, "w_g": w_g, "alpha_a": alpha_a, "v_a": v_a,
    }


def _air_relative_columns(v, alpha, u_g, w_g):
    # as model.air_relative, vectorised; zero wind gives alpha + 0.0 and sqrt(v^2): alpha and v exactly
    vx = v + u_g
    return alpha + np.arctan2(w_g, vx), np.sqrt(vx * vx + w_g * w_g)


def warm_up() -> float:
    """Compile (or load from the on-disk cache) every kernel; returns the seconds it took."""
    start = time.perf_counter()
    simulate({"simulation": {"t_end": 0.1, "dt_out": 0.05}}, "full")
    simulate({"simulation": {"t_end": 0.1, "dt_out": 0.05},
              "atmosphere": {"turbulence": {"sigma_u": 1.0, "sigma_w": 1.0}}}, "full")
    return time.perf_counter() - start
