"""The zero dynamics of the speed: how the speed moves while the design holds the tracking manifold.

The design controls theta and pitch, not the speed.  On the tracking manifold ``{e = 0}``
the state at ``(t, v, h)`` is fixed: ``theta = theta_r(t)``, ``alpha* = pitch_ref -
theta_r(t)``, ``q = 0``, and the two controls that keep the manifold invariant solve two
equations of the model being judged (its plant parameters, still air):

* its theta equation with ``theta' = theta_r'(t)``:
  ``A2(t, v, theta_r, alpha*, dP, h, dm) = theta_r'(t)`` (the simplified model has no
  ``dm`` term in A2);
* ``q' = 0``: the pitching moment is zero (its ``Cm_q`` term is zero since ``q = 0``), which
  is linear in ``dm``: ``dm*(dP) = -(P (y_P + x_P sin dP) / (0.5 rho v^2 S l)
  + Cm_alpha sin 2 alpha*) / Cm_dm``.

Substituting ``dm*(dP)`` leaves one equation in ``dP``, solved by bracketing (first near a
guess, the run's own ``dP``; else the sign change on ``[-dP_max, dP_max]`` nearest it) and
Illinois' regula falsi to round-off.  The speed then obeys ``v' = A1(t, v, theta_r, alpha*, dP*, h, dm*)``, and the
zero-dynamics eigenvalue is ``lambda_zd = d v' / d v`` along the manifold (``dP*`` and
``dm*`` re-solved at ``v +- dv``; central difference, :data:`SPEED_STEP`).  It is NaN where
the manifold controls have no solution within the limits (``|dP*| <= dP_max``,
``|dm*| <= dm_max``).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS  # keys the kernel cache by code version; before any @njit
from .aircraft import CaseParams
from .control import theta_ref
from .model import (CHORD, CM_A, CM_DM, DM_MAX, DP_MAX, MASS, MODEL_CY_DM, PITCH_REF, RHO_SCALE, S,
                    CY_A, CY_DM_PLANT, CX0, K, THRUST, XP, YP, density, param_vector, path_rates,
                    set_thrust, thrust_at)

__all__ = ["zero_dynamics", "zero_dynamics_at", "manifold_zero_dynamics", "SPEED_STEP", "SCAN_POINTS",
           "MANIFOLD_STEP"]

SPEED_STEP = 1e-3
"""Central-difference step of ``d v' / d v`` [m/s].  The manifold controls are solved to
round-off (about 1e-16 rad), so the difference quotient's round-off is about 1e-12 1/s; its
truncation error is of order ``SPEED_STEP^2`` times the third derivative, far below that."""
SCAN_POINTS = 64
"""Sub-intervals of ``[-dP_max, dP_max]`` scanned for a sign change of the theta equation when
none lies within the window around the guess."""
GUESS_WINDOW = 0.05
"""Half-width of the first bracket around the run's own dP [rad]."""
NEIGHBOUR_WINDOW = 1e-3
"""Half-width of the bracket around dP* when the controls are re-solved at v +- dv [rad]."""
MANIFOLD_STEP = 0.2
"""Largest step [s] of the classical Runge-Kutta integration of the manifold's own speed
(:func:`manifold_zero_dynamics`).  The speed's rate changes on the reference's time scale (1/omega,
5 s on the nominal case): against steps of 0.01 s, the speed's error over one nominal period is
6e-9 m/s at 0.05 s, 8e-7 m/s at 0.2 s and 1e-5 m/s at 0.35 s (lambda_zd's 1e-10, 2e-8, 3e-7 1/s),
at 5.2, 1.8 and 1.5 ms per run."""
ROOT_TOL = 1e-15
"""The bracket width at which the root of the theta equation is taken [rad]."""
_ITERATIONS = 100


@njit(**KERNEL_OPTIONS)
def _manifold_residual(dP, t, v, h, p, rho):
    # theta' - theta_r' on the manifold with dm = dm*(dP); returns (residual, dm*, v')
    th_r, th_r1, _ = theta_ref(t, p)
    alpha = p[PITCH_REF] - th_r
    P = p[THRUST]
    s2a = math.sin(2.0 * alpha)
    qsl = 0.5 * rho * v * v * p[S] * p[CHORD]
    dm = -(P * (p[YP] + p[XP] * math.sin(dP)) / qsl + p[CM_A] * s2a) / p[CM_DM]
    dv, dtheta = path_rates(v, th_r, alpha, dP, rho, p[MASS], P, p[S], p[CY_A], p[CY_DM_PLANT], dm, s2a,
                            p[CX0], p[K])
    return dtheta - th_r1, dm, dv


@njit(**KERNEL_OPTIONS)
def _root_in(lo, hi, f_lo, f_hi, t, v, h, p, rho):
    # the root of the theta equation in [lo, hi] (a sign change): Illinois' regula falsi,
    # which keeps a bracket and converges superlinearly
    a, fa, b, fb = lo, f_lo, hi, f_hi
    for _ in range(_ITERATIONS):
        c = b - fb * (b - a) / (fb - fa)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        fc = _manifold_residual(c, t, v, h, p, rho)[0]
        if fc == 0.0:
            return c
        if (fc < 0.0) != (fb < 0.0):
            a, fa = b, fb
        else:
            fa *= 0.5
        b, fb = c, fc
        if abs(b - a) <= ROOT_TOL:
            break
    return b


@njit(**KERNEL_OPTIONS)
def _manifold_speed_rate(t, v, h, p, guess, window):
    # v' on the manifold at (t, v, h) and dP*; NaN when the controls leave the limits.  The root
    # is sought first within ``window`` of ``guess``, then over the whole range (the sign change
    # nearest the guess).
    rho = density(h, p[RHO_SCALE])
    lo_end, hi_end = -p[DP_MAX], p[DP_MAX]
    lo, hi = max(lo_end, guess - window), min(hi_end, guess + window)
    f_lo = _manifold_residual(lo, t, v, h, p, rho)[0] if lo < hi else math.nan
    f_hi = _manifold_residual(hi, t, v, h, p, rho)[0] if lo < hi else math.nan
    if not (f_lo * f_hi <= 0.0):
        best_dist = math.inf
        step = (hi_end - lo_end) / SCAN_POINTS
        a = lo_end
        fa = _manifold_residual(a, t, v, h, p, rho)[0]
        for k in range(1, SCAN_POINTS + 1):
            b = lo_end + k * step
            fb = _manifold_residual(b, t, v, h, p, rho)[0]
            if fa * fb <= 0.0:
                dist = abs(0.5 * (a + b) - guess)
                if dist < best_dist:
                    lo, hi, f_lo, f_hi, best_dist = a, b, fa, fb, dist
            a, fa = b, fb
        if not math.isfinite(best_dist):
            return math.nan, math.nan
    if f_lo == 0.0:
        dP = lo
    elif f_hi == 0.0:
        dP = hi
    else:
        dP = _root_in(lo, hi, f_lo, f_hi, t, v, h, p, rho)
    _, dm, dv = _manifold_residual(dP, t, v, h, p, rho)
    if abs(dm) > p[DM_MAX]:
        return math.nan, dP
    return dv, dP


@njit(**KERNEL_OPTIONS)
def _zero_dynamics_kernel(p0, seg_t, seg_P, t, v, h, guess, dv_step, out):
    p = p0.copy()
    for k in range(t.shape[0]):
        out[k] = math.nan
        if not (math.isfinite(t[k]) and math.isfinite(v[k]) and math.isfinite(h[k])):
            continue
        set_thrust(p, thrust_at(t[k], seg_t, seg_P))
        g = guess[k] if math.isfinite(guess[k]) else 0.0
        base, dP = _manifold_speed_rate(t[k], v[k], h[k], p, g, GUESS_WINDOW)
        if not math.isfinite(base):
            continue
        up, _ = _manifold_speed_rate(t[k], v[k] + dv_step, h[k], p, dP, NEIGHBOUR_WINDOW)
        down, _ = _manifold_speed_rate(t[k], v[k] - dv_step, h[k], p, dP, NEIGHBOUR_WINDOW)
        out[k] = (up - down) / (2.0 * dv_step)


@njit(**KERNEL_OPTIONS)
def _manifold_rates(t, v, h, p, seg_t, seg_P, guess):
    # (v', h', dP*) on the manifold at (t, v, h): NaN v' where the controls leave the limits
    set_thrust(p, thrust_at(t, seg_t, seg_P))
    dv, dP = _manifold_speed_rate(t, v, h, p, guess, GUESS_WINDOW)
    th_r = theta_ref(t, p)[0]
    return dv, v * math.sin(th_r), dP


@njit(**KERNEL_OPTIONS)
def _manifold_flow_kernel(p0, seg_t, seg_P, t_eval, v0, h0, dP0, step, dv_step, v_out, h_out, lam_out):
    # v' = A1 on the manifold and h' = v sin(theta_r) by the classical Runge-Kutta method from
    # (t_eval[0], v0, h0); lambda_zd at each t_eval.  Stops (NaN from there) where the manifold
    # controls leave the limits.
    p = p0.copy()
    n = t_eval.shape[0]
    for k in range(n):
        v_out[k] = h_out[k] = lam_out[k] = math.nan
    t, v, h, guess = t_eval[0], v0, h0, dP0
    for k in range(n):
        # advance to t_eval[k] in equal steps of at most ``step``
        span = t_eval[k] - t
        m = math.ceil(span / step - 1e-9) if span > 0.0 else 0
        ok = True
        for _ in range(m):
            dt = span / m
            k1v, k1h, g = _manifold_rates(t, v, h, p, seg_t, seg_P, guess)
            k2v, k2h, _ = _manifold_rates(t + 0.5 * dt, v + 0.5 * dt * k1v, h + 0.5 * dt * k1h, p,
                                          seg_t, seg_P, g)
            k3v, k3h, _ = _manifold_rates(t + 0.5 * dt, v + 0.5 * dt * k2v, h + 0.5 * dt * k2h, p,
                                          seg_t, seg_P, g)
            k4v, k4h, _ = _manifold_rates(t + dt, v + dt * k3v, h + dt * k3h, p, seg_t, seg_P, g)
            v += dt * (k1v + 2.0 * k2v + 2.0 * k3v + k4v) / 6.0
            h += dt * (k1h + 2.0 * k2h + 2.0 * k3h + k4h) / 6.0
            t += dt
            if not (math.isfinite(v) and math.isfinite(h) and v > 0.0):
                ok = False
                break
            guess = g
        if not ok:
            return
        t = t_eval[k]
        base, _, dP = _manifold_rates(t, v, h, p, seg_t, seg_P, guess)
        if not math.isfinite(base):
            return
        guess = dP
        v_out[k], h_out[k] = v, h
        up, _ = _manifold_speed_rate(t, v + dv_step, h, p, dP, NEIGHBOUR_WINDOW)
        down, _ = _manifold_speed_rate(t, v - dv_step, h, p, dP, NEIGHBOUR_WINDOW)
        lam_out[k] = (up - down) / (2.0 * dv_step)


def manifold_zero_dynamics(params: CaseParams, model: str, times: np.ndarray, *, v0: float, h0: float,
                           dP0: float = 0.0, step: float = MANIFOLD_STEP):
    """The speed along the tracking manifold's own flow, and lambda_zd along it.

    From ``(times[0], v0, h0)`` the speed obeys ``v' = A1(t, v, theta_r, alpha*, dP*, h, dm*)``
    and the altitude ``h' = v sin(theta_r)`` (classical Runge-Kutta, steps of at most
    ``step``), whether or not the run itself saturates: for S it is the run itself while it
    tracks.  At each time ``lambda_zd = d v' / d v`` is evaluated as :func:`zero_dynamics_at`.

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
    times : ndarray (n,)
        Increasing times [s]; the flow starts at ``times[0]``.
    v0, h0 : float
        The speed [m/s] and altitude [m] at ``times[0]``.
    dP0 : float, optional
        Nozzle deflection [rad] near which the first ``dP*`` is sought (the run's initial dP).
    step : float, optional
        Largest integration step [s].

    Returns
    -------
    v, h, lam : ndarray (n,)
        The manifold's speed [m/s], altitude [m] and lambda_zd [1/s]; NaN from the first time
        the manifold controls have no solution within the limits.
    """
    from .engine import schedule_arrays  # the engine imports nothing from here

    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    t = np.ascontiguousarray(times, dtype=float).reshape(-1)
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("times must be increasing")
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a finite positive time in s, got {step!r}")
    v, h, lam = (np.full(len(t), np.nan) for _ in range(3))
    if len(t):
        seg_t, seg_P = schedule_arrays(params)
        _manifold_flow_kernel(param_vector(params, model), seg_t, seg_P, t, float(v0), float(h0),
                              float(dP0), float(step), SPEED_STEP, v, h, lam)
    return v, h, lam


def zero_dynamics_at(params: CaseParams, model: str, t: np.ndarray, v: np.ndarray, h: np.ndarray,
                     dP_guess: np.ndarray | None = None) -> np.ndarray:
    """``lambda_zd = d v' / d v`` on the tracking manifold at given ``(t, v, h)``.

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
        The model being judged (its plant parameters).
    t, v, h : ndarray (n,)
        Times [s], speeds [m/s] and altitudes [m] (a run's own, typically).
    dP_guess : ndarray (n,), optional
        Nozzle deflection [rad] near which the manifold's ``dP*`` is sought (a run's own
        ``dP``); default 0.

    Returns
    -------
    ndarray (n,)
        lambda_zd [1/s]; NaN where the manifold controls have no solution within the limits.
    """
    from .engine import schedule_arrays  # the engine imports nothing from here

    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    v = np.ascontiguousarray(v, dtype=float).reshape(-1)
    h = np.ascontiguousarray(h, dtype=float).reshape(-1)
    guess = (np.zeros(len(t)) if dP_guess is None
             else np.ascontiguousarray(dP_guess, dtype=float).reshape(-1))
    if not len(t) == len(v) == len(h) == len(guess):
        raise ValueError(f"t, v, h and dP_guess must have one length, got {len(t)}, {len(v)}, "
                         f"{len(h)}, {len(guess)}")
    out = np.full(len(t), np.nan)
    if len(t):
        seg_t, seg_P = schedule_arrays(params)
        _zero_dynamics_kernel(param_vector(params, model), seg_t, seg_P, t, v, h, guess,
                              SPEED_STEP, out)
    return out


def zero_dynamics(case: Mapping | CaseParams | None, model: str,
                  times: Sequence[float] | np.ndarray) -> np.ndarray:
    """The zero-dynamics eigenvalue of the speed along one simulated closed loop.

    The case is simulated (its own tolerances and thrust schedule) up to the last time
    asked for, and ``lambda_zd(t) = d v' / d v`` on the tracking manifold is evaluated at
    the run's own ``(t, v(t), h(t))`` (see the module docstring for the construction).
    ``exp(integral of lambda_zd dt)`` is the factor by which the design multiplies a speed
    error over that time.

    Parameters
    ----------
    case : mapping or CaseParams or None
        A (partial) case tree merged over the nominal case, or a resolved
        :class:`CaseParams`; None is the nominal case.
    model : {"simplified", "full"}
    times : sequence of float
        Times [s], each in ``[0, t_end]`` of the case; any order, repeats allowed.

    Returns
    -------
    ndarray of float, shape (len(times),)
        lambda_zd [1/s]; NaN where the manifold controls have no solution within the limits,
        or the run stopped before the time.

    Raises
    ------
    ValueError
        For an unknown model, or a time that is not finite or outside ``[0, t_end]``.
    """
    from .control import initial_state
    from .engine import case_times, flow

    params, t = case_times(case, model, times)
    out = np.full(len(t), np.nan)
    if not len(t):
        return out
    grid, inverse = np.unique(t, return_inverse=True)
    t_out = grid if grid[0] == 0.0 else np.concatenate([[0.0], grid])
    Y, result = flow(params, model, initial_state(params), t_out, rtol=params.rtol, atol=params.atol)
    first = len(t_out) - len(grid)
    reached = np.arange(len(grid)) + first < result.n_filled
    lam = np.full(len(grid), np.nan)
    if reached.any():
        rows = Y[np.flatnonzero(reached) + first]
        lam[reached] = zero_dynamics_at(params, model, grid[reached], rows[:, 0], rows[:, 4], rows[:, 5])
    out[:] = lam[inverse]
    return out
