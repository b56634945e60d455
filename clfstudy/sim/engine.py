"""The compiled engine: adaptive Runge-Kutta pairs with dense output, and the run loop.

The integrator is written once, in numba, around :func:`clfstudy.sim.control.closed_loop_rhs`,
with two methods (:data:`METHODS`): Hairer's DOP853 (8th order, :mod:`clfstudy.sim.dop853`; the
default) and Dormand-Prince 5(4) (``dp5``).  Both step with the higher-order solution (local
extrapolation) and sample the output grid ``t_k = k dt_out`` with their continuous extension
(DOP853: 7th order; DP5: the quartic of Dormand and Prince, Shampine 1986, the coefficients of
scipy's ``RK45.P``).  DP5 controls its 4th-order estimate in the norm of scipy's ``RK45`` (RMS
of ``err / (atol + rtol max(|y|, |y_new|))``), DOP853 Hairer's combined 5th/3rd-order norm.

The limits of the controller (nozzle rate and position, stabilizer, the clamp of phi) put kinks
into the right-hand side; each switch is located on the dense output and the step taken again to
end there (:func:`switch_mode`, :func:`locate_switch`), so that no step straddles one.  A DOP853
step that fails its error test across a switch is cut at the switch predicted on the previous
step's dense output continued past its end (:func:`switch_ahead`) instead of being shrunk by
the error control until it passes.

Thrust is piecewise constant: each constant segment is integrated on its own,
starting and ending a step exactly on the step times, so a thrust step costs no
accuracy.  A run stops with status ``departed`` when the state leaves the flight
envelope (the study's departure limits of alpha and v, then the numerical guards; the
crossing time is located by bisection on the dense output) and with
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
from .control import (C_DM_CMD, C_DP_RATE_CMD, C_INFEASIBLE, N_CONTROL, closed_loop_rhs, closed_loop_rhs_wind,
                      control_law, initial_state)
from .dop853 import ERROR_EXPONENT as DOP853_ERROR_EXPONENT
from .dop853 import INTERPOLATOR_POWER as DOP853_POWER
from .dop853 import N_STAGES as DOP853_STAGES
from .dop853 import N_STAGES_EXTENDED as DOP853_STAGES_EXTENDED
from .dop853 import dop853_dense, dop853_prepare_dense, dop853_step
from .dp5 import ERROR_EXPONENT, dp5_dense, dp5_step, rms_scaled
from .model import (DEPART_ALPHA, DEPART_V, DM_MAX, DP_MAX, DP_RATE_MAX, MODEL_CY_DM, N_STATE, param_vector,
                    set_thrust)
from .columns import N_COLUMNS, STATE_COLUMNS, columns_of, fill_columns, fill_states
from ..trajectory import OUTPUTS, RunResult, SolverOptions
from .wind import turbulence_settings, wind_at, wind_table

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
MAX_STEP = 1.0
"""Max-step guard [s]: no step is longer, whatever the error estimate says."""
MAX_STEPS = 200_000
"""Step budget of one run (accepted plus rejected)."""
BISECTION_ITERATIONS = 60
"""Bisections of the dense output that locate an envelope crossing (and at most a limit switch)."""
EVENT_TIME_TOL = 1e-12
"""Width [s] of the bracket that locates a limit switch (the step is retaken to its far end)."""
AHEAD_SWITCH_TOL = 1e-7
"""Width [s] of the bracket that predicts a switch inside a step that failed its error test,
on the previous step's dense output continued past its end; the step is taken to the far end,
and the switch is then located to :data:`EVENT_TIME_TOL` in that step if it is accepted."""
MAX_SWITCH_LOCATES = 3
"""Locations of a switch within one step (a retaken step that still changes mode twice is kept)."""

# Methods.
DP5, DOP853 = 0, 1
METHODS = {"dop853": DOP853, "dp5": DP5}
"""The registry of integration methods: ``simulation.method`` name -> kernel code."""
AUTO_RULE = "dop853 in still air and gusts, dp5 in turbulence"
"""What ``simulation.method: auto`` (the default) takes, by the work-precision measurement of
``bench/peers.py``: DOP853 is the faster at equal accuracy where the right-hand side is smooth
between the segment boundaries; the turbulence's cubic spline has a jump of its third derivative
at every knot, where the 8th-order pair rejects steps and Dormand-Prince 5(4) is the faster."""

# The flight envelope: leaving it ends a run as departed.  The physical limits are the study's (in
# the parameter vector); the numerical guards below stay behind them.
V_MIN = 10.0
Q_MAX = 5.0
H_MIN = 0.0

# Integrator return codes.
OK, DEPARTED, STEP_COLLAPSE, STEP_BUDGET = 0, 1, 2, 3
# Envelope codes.
INSIDE, LOW_SPEED, HIGH_ALPHA, LOW_ALTITUDE, HIGH_RATE, NON_FINITE, GUARD_SPEED = range(7)
GUARD_MESSAGES = {LOW_ALTITUDE: "h < 0 m", HIGH_RATE: "|q| > 5 rad/s", NON_FINITE: "a non-finite state",
                  GUARD_SPEED: "v < 10 m/s"}
"""The numerical guards (each ends a run as departed, named in its message)."""


@njit(**KERNEL_OPTIONS)
def envelope_code(t, y, p, wind):
    """Which envelope limit the state ``y`` at time ``t`` [s] violates (INSIDE when none).

    The physical limits first: ``|alpha_a| > p[DEPART_ALPHA]`` (``alpha_a = alpha +
    atan2(w_g, v + u_g)``, the air-relative angle of attack; ``alpha`` in still air,
    ``wind`` None) and ``v < p[DEPART_V]``; then the numerical guards.
    """
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return NON_FINITE
    alpha = y[2]
    if wind is not None:
        u_g, w_g = wind_at(t, wind)
        alpha += math.atan2(w_g, y[0] + u_g)
    if abs(alpha) > p[DEPART_ALPHA]:
        return HIGH_ALPHA
    if y[0] < p[DEPART_V]:
        return LOW_SPEED
    if y[4] < H_MIN:
        return LOW_ALTITUDE
    if abs(y[3]) > Q_MAX:
        return HIGH_RATE
    if y[0] < V_MIN:
        return GUARD_SPEED
    return INSIDE


@njit(**KERNEL_OPTIONS)
def _initial_step(t, y, f, p, wind, rtol, atol, work, tmp_y, tmp_f):
    # Hairer, Norsett & Wanner, II.4 (as scipy's select_initial_step).
    n = y.shape[0]
    scale = np.empty(n)
    for i in range(n):
        scale[i] = atol + abs(y[i]) * rtol
    d0 = rms_scaled(y, scale)
    d1 = rms_scaled(f, scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    for i in range(n):
        tmp_y[i] = y[i] + h0 * f[i]
    if wind is None:
        closed_loop_rhs(t + h0, tmp_y, p, tmp_f, work)
    else:
        closed_loop_rhs_wind(t + h0, tmp_y, p, wind, tmp_f, work)
    for i in range(n):
        tmp_y[i] = tmp_f[i] - f[i]
    d2 = rms_scaled(tmp_y, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    return min(100.0 * h0, h1)


class Integration(NamedTuple):
    """The fields of :func:`integrate`'s plain tuple, named here (numba boxes a named tuple by
    calling its class: Python code, where a raising signal handler made it call null)."""

    code: int
    """How the integration ended: ``OK``, ``DEPARTED``, ``STEP_COLLAPSE`` or ``STEP_BUDGET``."""
    n_filled: int
    """Output samples filled (rows ``Y[:n_filled]``)."""
    t_final: float
    """Time reached [s]: the envelope crossing for ``DEPARTED``."""
    n_rhs: int
    """Right-hand-side evaluations."""
    n_steps: int
    """Accepted steps."""
    n_rejected: int
    """Rejected steps."""
    envelope: int
    """The envelope code of the state that ended a ``DEPARTED`` run (``INSIDE`` otherwise)."""
    h_last: float
    """The last step size [s] (the collapsed one for ``STEP_COLLAPSE``)."""


@njit(inline="always", **KERNEL_OPTIONS)
def step_factor(err, rejected, exponent):
    """The factor of the next step size after an error estimate ``err`` (scipy's rule).

    ``exponent`` is the method's ``-1 / (estimator order + 1)``.  Accepted (``err < 1``):
    grow by at most ``MAX_FACTOR``, not at all right after a rejection; rejected: shrink
    by at least ``MIN_FACTOR`` (at once for a non-finite error).
    """
    if err < 1.0:
        if err == 0.0:
            factor = MAX_FACTOR
        else:
            factor = min(MAX_FACTOR, SAFETY * err ** exponent)
        if rejected:
            factor = min(1.0, factor)
        return factor
    if not math.isfinite(err):
        return MIN_FACTOR
    return max(MIN_FACTOR, SAFETY * err ** exponent)


@njit(inline="always", **KERNEL_OPTIONS)
def switch_mode(y, p, rec, hold):
    """Which branch of each limit the controller record ``rec`` at the state ``y`` is on.

    The right-hand side is smooth inside one mode and has a kink (or, for the nozzle's
    position limit, a jump of the rate) where the mode changes: the nozzle rate limit
    (law (10) above +max, inside, below -max), the nozzle position limit (holding at
    +dP_max, free, holding at -dP_max), the stabilizer limit and the clamp of phi.
    Returns ``rate + 3 position + 9 stabilizer + 27 clamp`` (0 when no limit acts).

    ``hold`` (:func:`position_hold`): the position limit the run holds the nozzle at (+1, -1)
    or 0.  While it holds, dP stays exactly on the limit and only the sign of the commanded
    rate ends the hold; a dense output's dP, which the stages past the end of the hold move
    by rounding-level amounts, is not looked at.
    """
    rate_cmd, rate_max = rec[C_DP_RATE_CMD], p[DP_RATE_MAX]
    rate = 0 if -rate_max <= rate_cmd <= rate_max else (1 if rate_cmd > rate_max else 2)
    applied = min(max(rate_cmd, -rate_max), rate_max)
    dP_max = p[DP_MAX]
    if hold == 1:
        position = 1 if applied > 0.0 else 0
    elif hold == -1:
        position = 2 if applied < 0.0 else 0
    else:
        position = 1 if (y[5] >= dP_max and applied > 0.0) else (2 if (y[5] <= -dP_max and applied < 0.0) else 0)
    dm_cmd, dm_max = rec[C_DM_CMD], p[DM_MAX]
    stab = 0 if -dm_max <= dm_cmd <= dm_max else (1 if dm_cmd > dm_max else 2)
    clamp = 1 if rec[C_INFEASIBLE] > 0.5 else 0
    return rate + 3 * position + 9 * stab + 27 * clamp


@njit(inline="always", **KERNEL_OPTIONS)
def position_hold(mode):
    """The nozzle position limit a mode holds: +1 (at +dP_max), -1 (at -dP_max) or 0."""
    position = (mode // 3) % 3
    return 1 if position == 1 else (-1 if position == 2 else 0)


@njit(inline="always", **KERNEL_OPTIONS)
def prepare_dense(method, t, y, h, y_new, f_new, p, wind, K, F, y_stage, tmp, work, hold):
    """Make the dense output of the step just taken ready; returns the evaluations it took.

    ``hold`` (:func:`position_hold`) of the step's mode: dP is held on that limit.
    """
    if method == DOP853:
        dop853_prepare_dense(t, y, h, y_new, f_new, p, wind, K, F, y_stage, tmp, work, 5 if hold != 0 else -1,
                             hold * p[DP_MAX])
        return 3
    return 0


@njit(inline="always", **KERNEL_OPTIONS)
def dense_at(method, y, K, F, h, x, out, hold, dP_max):
    """The dense output of the step ``(y, K or F, h)`` at the step fraction ``x``.

    ``hold`` (:func:`position_hold`) of the step's mode: while the nozzle holds at a position
    limit, dP is that limit (``hold * dP_max`` [rad]) exactly.  The continuous extension's dP
    is not: DOP853's extra stages put dP a rounding error past the limit, where the rate is
    the commanded one instead of 0 (the jump of the position limit).
    """
    if method == DOP853:
        dop853_dense(y, F, x, out)
    else:
        dp5_dense(y, K, h, x, out)
    if hold != 0:
        out[5] = hold * dP_max


@njit(inline="always", **KERNEL_OPTIONS)
def emit_samples(method, y, K, F, t, h, t_stop, t_out, k, Y, tmp, hold, dP_max):
    """Fill the output rows ``Y[k:]`` with ``t_out <= t_stop`` from the dense output of the step
    ``(t, y, K, h)`` alone (the samples before an envelope crossing).  Returns the next row to fill.
    """
    n_out = t_out.shape[0]
    while k < n_out and t_out[k] <= t_stop:
        dense_at(method, y, K, F, h, (t_out[k] - t) / h, tmp, hold, dP_max)
        Y[k, :] = tmp
        k += 1
    return k


@njit(inline="always", **KERNEL_OPTIONS)
def locate_crossing(method, y, K, F, t, h, env, tmp, hold, p, wind):
    """The time [s] the dense output of the step ``(t, y, K, h)`` leaves the envelope.

    Bisection (``BISECTION_ITERATIONS``) on the step fraction for the last inside point;
    a non-finite end state (``env == NON_FINITE``) has no trustworthy dense output, so
    the crossing is the step's start.
    """
    lo, hi = 0.0, 1.0
    if env != NON_FINITE:
        for _ in range(BISECTION_ITERATIONS):
            mid = 0.5 * (lo + hi)
            dense_at(method, y, K, F, h, mid, tmp, hold, p[DP_MAX])
            if envelope_code(t + mid * h, tmp, p, wind) == INSIDE:
                lo = mid
            else:
                hi = mid
    return t + lo * h


@njit(inline="always", **KERNEL_OPTIONS)
def locate_switch(method, y, K, F, t, h, p, mode, mode_end, tmp, rec, time_tol):
    """The first step fraction at which the dense output of the step leaves ``mode``.

    Bisection on the step fraction until the bracket is shorter than ``time_tol`` [s];
    returns ``(fraction, mode after the switch, evaluations)``, the fraction on the far
    side of the switch.
    """
    lo, hi = 0.0, 1.0
    after = mode_end
    n_eval = 0
    for _ in range(BISECTION_ITERATIONS):
        if (hi - lo) * h <= time_tol:
            break
        mid = 0.5 * (lo + hi)
        dense_at(method, y, K, F, h, mid, tmp, position_hold(mode), p[DP_MAX])
        control_law(t + mid * h, tmp, p, rec)
        n_eval += 1
        m = switch_mode(tmp, p, rec, position_hold(mode))
        if m == mode:
            lo = mid
        else:
            hi = mid
            after = m
    return hi, after, n_eval


@njit(inline="always", **KERNEL_OPTIONS)
def switch_ahead(method, y, K, F, t, h, t_end, p, mode, tmp, rec):
    """The time [s] of the first switch out of ``mode`` before ``t_end``, on the dense output of
    the step ``(t, y, K or F, h)`` continued past its end (which is in ``mode``).

    Bisection on the step fraction in ``[1, (t_end - t) / h]`` to a bracket of
    :data:`AHEAD_SWITCH_TOL`; returns ``(time on the far side, evaluations)``, the time
    ``inf`` when the continued output stays in ``mode``.
    """
    lo, hi = 1.0, (t_end - t) / h
    dense_at(method, y, K, F, h, hi, tmp, position_hold(mode), p[DP_MAX])
    control_law(t_end, tmp, p, rec)
    n_eval = 1
    if switch_mode(tmp, p, rec, position_hold(mode)) == mode:
        return math.inf, n_eval
    for _ in range(BISECTION_ITERATIONS):
        if (hi - lo) * h <= AHEAD_SWITCH_TOL:
            break
        mid = 0.5 * (lo + hi)
        dense_at(method, y, K, F, h, mid, tmp, position_hold(mode), p[DP_MAX])
        control_law(t + mid * h, tmp, p, rec)
        n_eval += 1
        if switch_mode(tmp, p, rec, position_hold(mode)) == mode:
            lo = mid
        else:
            hi = mid
    return t + hi * h, n_eval


@njit(**KERNEL_OPTIONS)
def integrate(p0, seg_t, seg_P, y0, t_out, rtol, atol, h_max, max_steps, first_step, Y, wind=None,
              method=DOP853):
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
        Step budget (accepted plus rejected, the retaken steps of the limit switches included).
    first_step : float
        First step of each thrust segment [s]; 0 selects it automatically (Hairer's rule).
    Y : ndarray (n_out, 6)
        Output: states at the output times (filled up to the returned count).
    wind : ndarray or None, optional
        Wind table (:func:`clfstudy.sim.wind.wind_table`); None (default) is still air.  Every
        right-hand side call branches on ``wind is None``, which numba decides when it
        compiles: the still-air specialisation is the still-air closed loop alone (a wrapper
        function around the two calls cost 20 % per run, measured).
    method : int, optional
        ``DOP853`` (default) or ``DP5`` (:data:`METHODS`).

    Returns
    -------
    tuple
        The fields of :class:`Integration`, plain: ``Integration(*out)`` names them.

    Notes
    -----
    A limit switch (:func:`switch_mode`) inside an accepted step is located on the step's
    dense output, and the step is taken again, ending just past the switch, so that no step
    straddles a kink of the right-hand side; a DOP853 step whose error test fails with a switch
    inside is first cut at the switch predicted by :func:`switch_ahead`.  A step that puts the
    nozzle onto its position
    limit ends with ``dP`` set exactly to the limit (the located point, within
    :data:`EVENT_TIME_TOL`, is past it) and a fresh right-hand side there.
    """
    n = y0.shape[0]
    n_out = t_out.shape[0]
    t_end = t_out[n_out - 1]
    exponent = DOP853_ERROR_EXPONENT if method == DOP853 else ERROR_EXPONENT
    stage_evals = DOP853_STAGES if method == DOP853 else 6
    p = p0.copy()
    y = y0.copy()
    y_new = np.empty(n)
    y_stage = np.empty(n)
    f = np.empty(n)
    f_new = np.empty(n)
    K = np.zeros((DOP853_STAGES_EXTENDED, n))
    F = np.zeros((DOP853_POWER, n))
    work = np.empty(N_CONTROL)
    rec = np.empty(N_CONTROL)
    tmp = np.empty(n)
    y_old = np.empty(n)
    h_old = 0.0
    prev_dense = False
    scale = np.empty(n)
    err_vec = np.empty(n)
    n_rhs = 0
    n_steps = 0
    n_rej = 0
    t = 0.0
    h = 0.0
    k = 0

    env = envelope_code(t, y, p, wind)
    if env != INSIDE:
        return (DEPARTED, 0, 0.0, n_rhs, n_steps, n_rej, env, h)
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
        mode = switch_mode(y, p, work, 0)
        prev_dense = False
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
            switching = False  # the step is being taken again, to end just past a switch
            mode_after = mode
            locates = 0
            while True:
                if h < min_step:
                    return (STEP_COLLAPSE, k, t, n_rhs, n_steps, n_rej, INSIDE, h)
                if n_steps + n_rej >= max_steps:
                    return (STEP_BUDGET, k, t, n_rhs, n_steps, n_rej, INSIDE, h)
                t_new = t_seg_end if last else t + h
                if method == DOP853:
                    err = dop853_step(t, y, f, h, t_new, p, wind, rtol, atol, K, y_stage, y_new,
                                      f_new, tmp, work, scale)
                else:
                    err = dp5_step(t, y, f, h, t_new, p, wind, rtol, atol, K, y_stage, y_new,
                                   f_new, tmp, work, err_vec, scale)
                n_rhs += stage_evals
                dense_ready = False
                factor = step_factor(err, rejected, exponent)
                if err >= 1.0:
                    # A step across a limit switch fails its error test at the kink, again and again
                    # as it shrinks towards it: locate the switch on this step's dense output at once
                    # and take the step to it instead (the retaken step is error-tested as any).
                    # This step's own dense output is spoilt by the kink; the previous step's, on the
                    # smooth side, is continued past its end (the first switch is ahead).
                    if (prev_dense and locates < MAX_SWITCH_LOCATES
                            and switch_mode(y_new, p, work, position_hold(mode)) != mode):
                        t_switch, n_eval = switch_ahead(method, y_old, K, F, t - h_old, h_old, t + h, p,
                                                        mode, tmp, rec)
                        n_rhs += n_eval
                        locates += 1
                        if t_switch < t + h and t_switch - t >= min_step:
                            h = t_switch - t
                            last = False
                            rejected = True
                            switching = False
                            n_rej += 1
                            continue
                    h *= factor
                    last = False
                    if t + h >= t_seg_end:
                        h = t_seg_end - t
                        last = True
                    rejected = True
                    switching = False
                    n_rej += 1
                    continue
                env = envelope_code(t_new, y_new, p, wind)
                if env != INSIDE:
                    break
                # work holds the controller record at (t_new, y_new): the step's last evaluation
                mode_end = switch_mode(y_new, p, work, position_hold(mode))
                if mode_end == mode or (switching and mode_end == mode_after) or locates >= MAX_SWITCH_LOCATES:
                    break
                n_rhs += prepare_dense(method, t, y, h, y_new, f_new, p, wind, K, F, y_stage, tmp, work,
                                       position_hold(mode))
                dense_ready = True
                x_switch, after, n_eval = locate_switch(method, y, K, F, t, h, p, mode, mode_end, tmp, rec,
                                                        EVENT_TIME_TOL)
                n_rhs += n_eval
                locates += 1
                if x_switch >= 1.0 or x_switch * h < min_step:
                    mode_end = after
                    break
                h *= x_switch
                last = False
                switching = True
                mode_after = after
                n_rej += 1
            n_steps += 1

            if env != INSIDE:
                # Keep the samples before the crossing (all from the dense output).
                if not dense_ready:
                    n_rhs += prepare_dense(method, t, y, h, y_new, f_new, p, wind, K, F, y_stage, tmp, work,
                                       position_hold(mode))
                t_cross = locate_crossing(method, y, K, F, t, h, env, tmp, position_hold(mode), p, wind)
                k = emit_samples(method, y, K, F, t, h, t_cross, t_out, k, Y, tmp, position_hold(mode), p[DP_MAX])
                return (DEPARTED, k, t_cross, n_rhs, n_steps, n_rej, env, h)

            # The samples of an accepted step, written out here rather than by emit_samples:
            # the helper cost 4 % per run here, measured (the sample at the step's end is y_new).
            while k < n_out and t_out[k] <= t_new:
                if t_out[k] == t_new:
                    Y[k, :] = y_new
                else:
                    if not dense_ready:
                        n_rhs += prepare_dense(method, t, y, h, y_new, f_new, p, wind, K, F, y_stage, tmp,
                                               work, position_hold(mode))
                        dense_ready = True
                    dense_at(method, y, K, F, h, (t_out[k] - t) / h, tmp, position_hold(mode), p[DP_MAX])
                    Y[k, :] = tmp
                k += 1
            new_mode = mode_after if switching and mode_end == mode else mode_end
            at_switch = new_mode != mode
            # keep this step's dense output, to look past its end for a switch if the next step fails
            # (DP5's quartic continued past the step predicts a switch too poorly to cut a step there)
            prev_dense = dense_ready and method == DOP853 and not at_switch
            if prev_dense:
                h_old = h
                for i in range(n):
                    y_old[i] = y[i]
            t = t_new
            for i in range(n):
                y[i] = y_new[i]
                f[i] = f_new[i]
            hold = position_hold(new_mode)
            if hold != 0 and position_hold(mode) == 0:
                # onto the nozzle's position limit: the rate jumps to 0 there; start on it exactly
                y[5] = hold * p[DP_MAX]
                if wind is None:
                    closed_loop_rhs(t, y, p, f, work)
                else:
                    closed_loop_rhs_wind(t, y, p, wind, f, work)
                n_rhs += 1
                new_mode = switch_mode(y, p, work, 0)
            mode = new_mode
            h *= factor
    return (OK, k, t, n_rhs, n_steps, n_rej, INSIDE, h)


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


def case_times(case: Mapping | CaseParams | None, model: str,
               times) -> tuple[CaseParams, np.ndarray]:
    """The resolved case and ``times`` as a float array, checked for a function evaluated along
    one run (the canonical spectrum, the zero dynamics).

    Raises
    ------
    ValueError
        For an unknown model, or a time that is not finite or outside ``[0, t_end]``.
    """
    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    params = as_params(case)
    t = np.asarray(times, dtype=float).reshape(-1)
    bad = ~np.isfinite(t) | (t < 0.0) | (t > params.t_end)
    if bad.any():
        raise ValueError(f"times must be finite and within [0, t_end = {params.t_end:g}] s; "
                         f"got {float(t[bad][0]):g}")
    return params, t


def segment_arrays(params: CaseParams) -> tuple[np.ndarray, np.ndarray]:
    """The integration segments: the thrust schedule with the gust's start and end added.

    The 1 - cos gust has a kink in its rate at both ends; a segment boundary there keeps the
    high-order method's accuracy (the thrust holds across an added boundary).
    """
    seg_t, seg_P = schedule_arrays(params)
    g = params.gust
    if (g.w_max == 0.0 and g.u_max == 0.0) or g.duration <= 0.0:
        return seg_t, seg_P
    times = [t for t in (g.t_start, g.t_start + g.duration) if 0.0 < t < params.t_end and t not in seg_t]
    if not times:
        return seg_t, seg_P
    new_t = np.sort(np.concatenate([seg_t, times]))
    index = np.searchsorted(seg_t, new_t, side="right") - 1
    return new_t, seg_P[index]


def resolved_method(params: CaseParams, method: str | None = None) -> str:
    """The method a run uses: ``method``, else the case's ``simulation.method``, with ``auto``
    resolved (:data:`AUTO_RULE`).  ValueError names the choices for an unknown name."""
    name = params.method if method is None else method
    if name == "auto":
        tb = params.turbulence
        sigma_u, sigma_w, _, _ = turbulence_settings(h=params.h0, sigma_u=tb.sigma_u, sigma_w=tb.sigma_w,
                                                     intensity=tb.intensity, L_u=tb.L_u, L_w=tb.L_w)
        return "dp5" if sigma_u > 0.0 or sigma_w > 0.0 else "dop853"
    if name not in METHODS:
        raise ValueError(f"simulation.method: unknown method {name!r}; expected one of "
                         f"auto, {', '.join(METHODS)}")
    return name


class Flow(NamedTuple):
    """What :func:`flow` returns: the sampled states and the integrator's record."""

    Y: np.ndarray
    """States at the output times, shape (n_out, 6); rows from ``result.n_filled`` on are NaN."""
    result: Integration
    """How the integration went (:class:`Integration`)."""


def flow(params: CaseParams, model: str, y0: np.ndarray, t_out: np.ndarray, *,
         rtol: float, atol: float, h_max: float = MAX_STEP, max_steps: int = MAX_STEPS,
         first_step: float = 0.0, wind: np.ndarray | None = None, method: str | None = None) -> Flow:
    """Integrate from ``y0`` and sample at ``t_out``: a :class:`Flow` ``(Y, result)``.

    ``wind``: the case's wind table (default: :func:`clfstudy.sim.wind.wind_table` of ``params``);
    ``method``: ``auto`` or a name of :data:`METHODS` (default: the case's ``simulation.method``).
    """
    p = param_vector(params, model)
    seg_t, seg_P = segment_arrays(params)
    wind = wind_table(params) if wind is None else wind
    Y = np.full((len(t_out), N_STATE), np.nan)
    out = integrate(p, seg_t, seg_P, np.asarray(y0, dtype=float), np.asarray(t_out, dtype=float),
                    float(rtol), float(atol), float(h_max), int(max_steps), float(first_step), Y,
                    wind if wind.shape[0] else None, METHODS[resolved_method(params, method)])
    return Flow(Y, Integration(*out))


def simulate(case: Mapping | CaseParams | None = None, model: str = "full", *,
             rtol: float | None = None, atol: float | None = None,
             h_max: float = MAX_STEP, max_steps: int = MAX_STEPS, first_step: float = 0.0,
             wind: np.ndarray | None = None, method: str | None = None,
             outputs: str = "all") -> RunResult:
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
        The case's wind table (:func:`clfstudy.sim.wind.wind_table`), to share one series
        between the two models of a case; default: built from the case.
    method : {"auto", "dop853", "dp5"}, optional
        Override the case's ``simulation.method`` (:data:`METHODS`; ``auto``: :data:`AUTO_RULE`).
    outputs : {"all", "states"}
        ``"all"`` (default): every column of :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`
        (the controller evaluated again at each sample); ``"states"``: ``t`` and the six
        states only.

    Returns
    -------
    RunResult
        Status ``completed``, ``departed`` (trajectory kept up to the envelope
        crossing) or ``solver_failed``; the trajectory columns.
    """
    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    if outputs not in OUTPUTS:
        raise ValueError(f"outputs: unknown value {outputs!r}; expected one of {', '.join(OUTPUTS)}")
    params = as_params(case)
    method = resolved_method(params, method)
    code = METHODS[method]
    solver = SolverOptions(rtol=params.rtol if rtol is None else float(rtol),
                           atol=params.atol if atol is None else float(atol),
                           h_max=float(h_max), max_steps=int(max_steps), first_step=float(first_step),
                           method=method)
    start = time.perf_counter()
    t_out = output_times(params.t_end, params.dt_out)
    y0 = initial_state(params)
    wind = wind_table(params) if wind is None else wind
    p = param_vector(params, model)
    seg_t, seg_P = segment_arrays(params)
    n_out = t_out.shape[0]
    Y = np.empty((n_out, N_STATE))
    out = integrate(p, seg_t, seg_P, y0, t_out, solver.rtol, solver.atol, solver.h_max, solver.max_steps,
                    solver.first_step, Y, wind if wind.shape[0] else None, code)
    wall = time.perf_counter() - start
    n_filled = out[1]
    if outputs == "states":
        M = np.empty((len(STATE_COLUMNS), n_filled))
        fill_states(t_out, Y, n_filled, M)
    else:
        M = np.empty((N_COLUMNS, n_filled))
        fill_columns(p, seg_t, seg_P, t_out, Y, n_filled, wind, M)
    columns = columns_of(M, n_filled, outputs=outputs)
    status, message = run_status(Integration(*out), max_steps, params, windy=bool(wind.shape[0]))
    return RunResult(model=model, status=status, message=message, t_final=float(out[2]),
                     n_rhs=int(out[3]), n_steps=int(out[4]), n_rejected=int(out[5]),
                     wall_s=wall, columns=columns, params=params, solver=solver)


def envelope_message(env: int, params: CaseParams | None = None, *, windy: bool = False) -> str:
    """What the envelope code ``env`` of a departed run says: the physical limit with its value
    (``params``: the case; None: the defaults), or the numerical guard."""
    if env in GUARD_MESSAGES:
        return f"numerical guard {GUARD_MESSAGES[env]}"
    params = params if params is not None else as_params(None)
    if env == HIGH_ALPHA:
        return f"{'|alpha_a| (air-relative)' if windy else '|alpha|'} > {math.degrees(params.departure_alpha):g} deg"
    return f"v < {params.departure_v_ratio:g} initial.v = {params.departure_v_ratio * params.v0:.4g} m/s"


def run_status(out: Integration, max_steps: int, params: CaseParams | None = None, *,
               windy: bool = False) -> tuple[str, str]:
    """The status and message of a run from its integration record (``params``: the case, for
    the departure limits in the message; ``windy``: the case has wind)."""
    code, t_final, env, h_last = out.code, out.t_final, out.envelope, out.h_last
    if code == OK:
        return "completed", ""
    if code == DEPARTED:
        what = envelope_message(env, params, windy=windy)
        verb = "stopped by the" if env in GUARD_MESSAGES else "left the envelope:"
        return "departed", f"{verb} {what} at t = {t_final:.4f} s"
    if code == STEP_COLLAPSE:
        return "solver_failed", f"step size collapsed to {h_last:.3g} s at t = {t_final:.4f} s"
    return "solver_failed", f"step budget of {max_steps} steps spent at t = {t_final:.4f} s"


def trajectory_columns(params: CaseParams, model: str, t: np.ndarray, Y: np.ndarray, *,
                       wind: np.ndarray | None = None) -> dict:
    """All trajectory columns from the sampled states (controller re-evaluated per sample).

    ``wind``: the case's wind table (default: built from ``params``).
    """
    p = param_vector(params, model)
    seg_t, seg_P = schedule_arrays(params)
    wind = wind_table(params) if wind is None else wind
    n = len(t)
    M = np.empty((N_COLUMNS, n))
    fill_columns(p, seg_t, seg_P, np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(Y, dtype=float),
                 n, np.ascontiguousarray(wind, dtype=float), M)
    return columns_of(M, n)


def warm_up() -> float:
    """Compile (or load from the on-disk cache) every kernel; returns the seconds it took."""
    start = time.perf_counter()
    simulate({"simulation": {"t_end": 0.1, "dt_out": 0.05}}, "full")
    simulate({"simulation": {"t_end": 0.1, "dt_out": 0.05},
              "atmosphere": {"turbulence": {"sigma_u": 1.0, "sigma_w": 1.0}}}, "full")
    return time.perf_counter() - start
