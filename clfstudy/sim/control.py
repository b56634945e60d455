"""The controller: phi (the solution of (5)), its derivatives, laws (10) and (12), the limits.

The controller always uses the simplified model (CY_dm = 0) and never reads the
plant's CY_dm entry of the parameter vector.  It reads the *beliefs* of the parameter
vector (``B_*`` entries, :mod:`clfstudy.sim.model`), never the plant's aircraft, thrust or
density entries, and it does not see the wind.

Numerical guards (also in README, "Numerical guards"):

* Law (10) is evaluated multiplied through by ``F_alpha``:
  ``dP_dot = -(F_a (a4 pitch_bar - a2 alpha_bar - A2s) + F_t + F_v A1s + F_h v sin(theta)
  + F_theta A2s) / F_dP``.  This is algebraically identical to
  ``(a4 pitch_bar - a2 alpha_bar - A2s - W0) / phi_dP`` with the implicit-function
  derivatives ``phi_x = -F_x / F_a``, but stays finite at the fold ``F_a = 0``
  (``phi`` clamped to ``a_star``), where the quotient form is 0/0.
* ``F_dP = P cos(phi + dP) / (m v)`` is kept at least :data:`FDP_MIN` in magnitude
  (sign kept); it vanishes only for zero thrust or ``phi + dP = 90 deg``, where
  the commanded rate saturates at the rate limit anyway.
* The dynamic-pressure divisor of law (12) is kept at least :data:`QSL_MIN`.
* Airspeed divisors use ``max(v, V_GUARD)`` as in the plant.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS
from .aircraft import G, CaseParams
from .model import (A1, A2, A3, A4, B_CHORD, B_CM_A, B_CM_DM, B_CM_Q, B_CX0, B_CY_A, B_IZZ, B_K, B_MASS,
                    B_RHO_SCALE, B_S, B_THRUST, B_XP, B_YP, DM_MAX, DP_MAX, DP_RATE_MAX, OMEGA, PITCH_REF,
                    RHO_SCALE, THETA_M, V_GUARD, density, density_and_slope, param_vector, path_rates,
                    plant_rhs, plant_rhs_wind)
from .wind import wind_at

ALPHA_BRANCH_MIN = -math.pi / 4
"""Left end of the front-side branch of (5) [rad]."""
ALPHA_FOLD_SEARCH_MIN = math.pi / 4
"""Left end of the interval searched for the fold a_star [rad]."""
ROOT_XTOL = 1e-15
"""Absolute tolerance on the root of (5) and on a_star [rad]."""
ROOT_MAXITER = 100
"""Iteration cap of the safeguarded Newton solvers."""
NEWTON_FAST_ITER = 8
"""Iterations of the unbracketed fast path for phi before the bracketed solver takes over."""
NEWTON_FAST_STEP = 1e-10
"""A step this small [rad] ends the fast path: the remaining error is below 1e-20 rad."""
FDP_MIN = 1e-9
"""Smallest |F_dP| used as a divisor in law (10) [1/s per rad]."""
QSL_MIN = 1e-6
"""Smallest dynamic-pressure product 0.5 rho v^2 S l used as a divisor in law (12) [N m]."""

# Indices of the controller's output record (see :func:`control_law`).
(C_DM, C_DM_CMD, C_DP_RATE, C_DP_RATE_CMD, C_PHI, C_INFEASIBLE, C_DM_LIMITED, C_DP_LIMITED,
 C_DP_POS_LIMITED) = range(9)
N_CONTROL = 9


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def theta_ref(t, p):
    """The theta reference theta_r(t) = theta_m (1 + sin(omega t)) and its first two
    derivatives [rad, rad/s, rad/s^2]."""
    w, tm = p[OMEGA], p[THETA_M]
    s, c = math.sin(w * t), math.cos(w * t)
    return tm * (1.0 + s), tm * w * c, -tm * w * w * s


@njit(**KERNEL_OPTIONS)
def safeguarded_step(x, f, df, newton_ok, lo, hi):
    """One step of safeguarded Newton inside the bracket ``[lo, hi]`` (already updated by the
    caller with the sign of ``f`` at ``x``): Newton's ``x - f / df`` when ``newton_ok`` and it
    stays in the bracket, else the bisection point.  Returns the new point and whether the
    iteration has converged (a step or a bracket of at most :data:`ROOT_XTOL`)."""
    x_new = x - f / df if newton_ok else 0.5 * (lo + hi)
    if not (lo <= x_new <= hi):
        x_new = 0.5 * (lo + hi)
    return x_new, abs(x_new - x) <= ROOT_XTOL or hi - lo <= ROOT_XTOL


@njit(**KERNEL_OPTIONS)
def _f_alpha(a, c1, c2, dP):
    # dF/da with F(a) = c1 sin(a + dP) + c2 sin(2a) + c0.
    return c1 * math.cos(a + dP) + 2.0 * c2 * math.cos(2.0 * a)


@njit(**KERNEL_OPTIONS)
def fold_angle(c1, c2, dP):
    """a_star: the zero of dF/da in [pi/4, min(pi/2, pi/2 - dP)], or the right end.

    dF/da decreases strictly on that interval (its derivative is negative there),
    so safeguarded Newton from the right end converges monotonically.
    """
    lo = ALPHA_FOLD_SEARCH_MIN
    hi = min(0.5 * math.pi, 0.5 * math.pi - dP)
    if hi <= lo:
        return hi
    f_hi = _f_alpha(hi, c1, c2, dP)
    if f_hi >= 0.0:
        return hi
    if _f_alpha(lo, c1, c2, dP) <= 0.0:
        return lo
    a = hi
    for _ in range(ROOT_MAXITER):
        f = _f_alpha(a, c1, c2, dP)
        if f > 0.0:
            lo = a
        else:
            hi = a
        df = -c1 * math.sin(a + dP) - 4.0 * c2 * math.sin(2.0 * a)
        a_new, done = safeguarded_step(a, f, df, df < 0.0, lo, hi)
        if done:
            return a_new
        a = a_new
    return a


@njit(**KERNEL_OPTIONS)
def solve_phi(c0, c1, c2, dP, guess):
    """Solve (5), ``c1 sin(a + dP) + c2 sin(2a) + c0 = 0``, on the front-side branch.

    Fast path: Halley's method (Newton with the curvature term) from ``guess`` (the
    current alpha, close to phi on the attracting manifold).  A root it converges to with ``dF/da > 0`` inside
    ``[-pi/4, min(pi/2, pi/2 - dP)]`` lies left of the fold (dF/da decreases right of
    pi/4), so it is the branch's unique root and a_star is not needed.  Otherwise the
    bracketed solver on ``[-pi/4, a_star]`` decides, and clamps when there is no root.

    Returns
    -------
    phi : float
        The root, or the nearer branch end when (5) has no root on the branch.
    infeasible : bool
        True when phi was clamped.
    """
    right = min(0.5 * math.pi, 0.5 * math.pi - dP)
    a = min(max(guess, ALPHA_BRANCH_MIN), right)
    s_dP, c_dP = math.sin(dP), math.cos(dP)
    for _ in range(NEWTON_FAST_ITER):
        # sin/cos of a + dP and 2a from sin a, cos a: two transcendental calls an iteration
        s_a, c_a = math.sin(a), math.cos(a)
        s_ad = s_a * c_dP + c_a * s_dP
        c_ad = c_a * c_dP - s_a * s_dP
        s_2a = 2.0 * s_a * c_a
        c_2a = (c_a - s_a) * (c_a + s_a)
        f = c1 * s_ad + c2 * s_2a + c0
        df = c1 * c_ad + 2.0 * c2 * c_2a
        if not df > 0.0:
            break
        d2f = -c1 * s_ad - 4.0 * c2 * s_2a
        # Halley's step (cubic convergence), Newton's when the correction term misbehaves
        denom = 2.0 * df * df - f * d2f
        step = 2.0 * f * df / denom if denom > df * df else f / df
        a -= step
        if abs(step) <= NEWTON_FAST_STEP:
            if ALPHA_BRANCH_MIN <= a <= right:
                return a, False
            break
        if a < ALPHA_BRANCH_MIN or a > right:
            break
    return solve_phi_bracketed(c0, c1, c2, dP, guess)


@njit(**KERNEL_OPTIONS)
def solve_phi_bracketed(c0, c1, c2, dP, guess):
    """(5) on ``[-pi/4, a_star]`` by safeguarded Newton; clamps and flags when there is no root."""
    a_star = fold_angle(c1, c2, dP)
    lo, hi = ALPHA_BRANCH_MIN, a_star
    f_lo = c1 * math.sin(lo + dP) + c2 * math.sin(2.0 * lo) + c0
    if f_lo >= 0.0:
        return lo, f_lo > 0.0
    f_hi = c1 * math.sin(hi + dP) + c2 * math.sin(2.0 * hi) + c0
    if f_hi <= 0.0:
        return hi, f_hi < 0.0
    a = min(max(guess, lo), hi)
    for _ in range(ROOT_MAXITER):
        f = c1 * math.sin(a + dP) + c2 * math.sin(2.0 * a) + c0
        if f < 0.0:
            lo = a
        else:
            hi = a
        df = _f_alpha(a, c1, c2, dP)
        a_new, done = safeguarded_step(a, f, df, df > 0.0, lo, hi)
        if done:
            return a_new, False
        a = a_new
    return a, False


@njit(**KERNEL_OPTIONS)
def simplified_rates(y, p):
    """A1s and A2s, the simplified model's dv/dt and dtheta/dt at the current state."""
    return _simplified_rates(y, p, density(y[4], p[B_RHO_SCALE]))


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def _simplified_rates(y, p, rho):
    # The plant's force law with the beliefs and CY_dm = 0: the simplified model (3).
    return path_rates(y[0], y[1], y[2], y[5], rho, p[B_MASS], p[B_THRUST], p[B_S], p[B_CY_A], 0.0, 0.0,
                      math.sin(2.0 * y[2]), p[B_CX0], p[B_K])


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def phi_terms(t, y, p, rho, drho):
    """phi and the partial derivatives of F at (t, state, phi).

    ``rho``, ``drho``: density and its altitude slope at the current altitude.
    Returns ``(phi, infeasible, F_a, F_t, F_theta, F_dP, F_v, F_h)``.
    """
    v, theta, alpha, dP = y[0], y[1], y[2], y[5]
    vs = max(v, V_GUARD)
    m, P = p[B_MASS], p[B_THRUST]
    th_r, th_r1, th_r2 = theta_ref(t, p)
    a1 = p[A1]
    c1 = P / (m * vs)
    c2 = 0.5 * rho * v * p[B_S] * p[B_CY_A] / m
    c0 = -G * math.cos(theta) / vs - th_r1 - a1 * (theta - th_r)
    phi, infeasible = solve_phi(c0, c1, c2, dP, alpha)
    s_p, c_p, s_dP, c_dP = math.sin(phi), math.cos(phi), math.sin(dP), math.cos(dP)
    s_pd = s_p * c_dP + c_p * s_dP  # sin(phi + dP)
    c_pd = c_p * c_dP - s_p * s_dP  # cos(phi + dP)
    s2p = 2.0 * s_p * c_p
    F_a = c1 * c_pd + 2.0 * c2 * (c_p - s_p) * (c_p + s_p)
    F_t = -th_r2 + a1 * th_r1
    F_theta = G * math.sin(theta) / vs - a1
    F_dP = c1 * c_pd
    F_v = -P * s_pd / (m * vs * vs) + 0.5 * rho * p[B_S] * p[B_CY_A] * s2p / m \
        + G * math.cos(theta) / (vs * vs)
    F_h = 0.5 * drho * v * p[B_S] * p[B_CY_A] * s2p / m
    return phi, infeasible, F_a, F_t, F_theta, F_dP, F_v, F_h


@njit(**KERNEL_OPTIONS)
def control_law(t, y, p, out):
    """Laws (10) and (12) with the limits; writes the record ``out`` (N_CONTROL,).

    See :func:`_control_law`."""
    rho, drho = density_and_slope(y[4], p[B_RHO_SCALE])
    _control_law(t, y, p, rho, drho, out)


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def _control_law(t, y, p, rho, drho, out):
    """Laws (10) and (12) with the limits, given the density and its slope.

    ``out[C_DM]`` applied stabilizer deflection [rad], ``out[C_DM_CMD]`` law (12)
    before the limit, ``out[C_DP_RATE]`` applied nozzle rate [rad/s],
    ``out[C_DP_RATE_CMD]`` law (10) before the limits, ``out[C_PHI]`` phi [rad],
    then the flags (1.0 / 0.0) infeasible, dm_limited, dP_limited (either nozzle limit),
    dP_pos_limited (the nozzle held at its position limit; the rate limit alone is
    ``dP_limited and not dP_pos_limited``).
    """
    v, theta, alpha, q, dP = y[0], y[1], y[2], y[3], y[5]
    vs = max(v, V_GUARD)
    P = p[B_THRUST]
    A1s, A2s = _simplified_rates(y, p, rho)
    phi, infeasible, F_a, F_t, F_theta, F_dP, F_v, F_h = phi_terms(t, y, p, rho, drho)
    pitch_bar = theta + alpha - p[PITCH_REF]
    a2, a3, a4 = p[A2], p[A3], p[A4]

    # Law (10), multiplied through by F_a (see the module docstring).
    numer = F_a * (a4 * pitch_bar - a2 * (alpha - phi) - A2s) + F_t + F_v * A1s \
        + F_h * v * math.sin(theta) + F_theta * A2s
    if abs(F_dP) < FDP_MIN:
        F_dP = FDP_MIN if F_dP >= 0.0 else -FDP_MIN
    rate_cmd = -numer / F_dP
    rate_max = p[DP_RATE_MAX]
    rate = min(max(rate_cmd, -rate_max), rate_max)
    dP_limited = rate != rate_cmd
    dP_pos_limited = (dP >= p[DP_MAX] and rate > 0.0) or (dP <= -p[DP_MAX] and rate < 0.0)
    if dP_pos_limited:
        rate = 0.0
        dP_limited = True

    # Law (12) with W2 = a3 (q - a4 pitch_bar), W3 = a4 q (the exact reduction).
    qsl = max(0.5 * rho * v * v * p[B_S] * p[B_CHORD], QSL_MIN)
    w23 = a3 * (q - a4 * pitch_bar) + a4 * q
    dm_cmd = ((p[B_IZZ] * w23 - P * (p[B_YP] + p[B_XP] * math.sin(dP))) / qsl
              - p[B_CM_A] * math.sin(2.0 * alpha) - p[B_CM_Q] * p[B_CHORD] * q / vs) / p[B_CM_DM]
    dm_max = p[DM_MAX]
    dm = min(max(dm_cmd, -dm_max), dm_max)

    out[C_DM] = dm
    out[C_DM_CMD] = dm_cmd
    out[C_DP_RATE] = rate
    out[C_DP_RATE_CMD] = rate_cmd
    out[C_PHI] = phi
    out[C_INFEASIBLE] = 1.0 if infeasible else 0.0
    out[C_DM_LIMITED] = 1.0 if dm != dm_cmd else 0.0
    out[C_DP_LIMITED] = 1.0 if dP_limited else 0.0
    out[C_DP_POS_LIMITED] = 1.0 if dP_pos_limited else 0.0


@njit(**KERNEL_OPTIONS)
def closed_loop_rhs(t, y, p, dy, work):
    """The closed loop f(t, y, p) in still air: controller then plant; writes ``dy`` (6,).

    ``work`` (N_CONTROL,) receives the controller record.  The controller gets the density
    of its belief ``rho_scale`` (and the state only), the plant the true density.
    """
    rho, drho = density_and_slope(y[4], p[B_RHO_SCALE])
    _control_law(t, y, p, rho, drho, work)
    if p[RHO_SCALE] != p[B_RHO_SCALE]:
        rho = density_and_slope(y[4], p[RHO_SCALE])[0]
    plant_rhs(y, p, rho, work[C_DM], work[C_DP_RATE], dy)


@njit(**KERNEL_OPTIONS)
def closed_loop_rhs_wind(t, y, p, wind, dy, work):
    """The closed loop in the wind of the table ``wind`` (:func:`clfstudy.sim.wind.wind_table`).

    The controller does not see the wind.  An empty ``wind`` is still air, with the
    still-air arithmetic (:func:`clfstudy.sim.model.plant_rhs_wind` takes it for zero wind).
    """
    rho, drho = density_and_slope(y[4], p[B_RHO_SCALE])
    _control_law(t, y, p, rho, drho, work)
    if p[RHO_SCALE] != p[B_RHO_SCALE]:
        rho = density_and_slope(y[4], p[RHO_SCALE])[0]
    u_g, w_g = wind_at(t, wind)
    plant_rhs_wind(y, p, rho, work[C_DM], work[C_DP_RATE], dy, u_g, w_g)


class TrimError(ValueError):
    """The ``dP: trim`` initial condition has no solution in the nozzle range."""


@njit(**KERNEL_OPTIONS)
def trim_nozzle(y, p, target, lo, hi):
    """The dP in [lo, hi] with ``A2s(y with dP) = target``, by safeguarded Newton.

    A2s increases with dP while alpha + dP stays below 90 deg (its slope is
    P cos(alpha + dP) / (m v)), so the root is unique when the ends bracket it.

    Returns
    -------
    dP : float
        The root (NaN when [lo, hi] does not bracket one).
    r_lo, r_hi : float
        Residuals at the ends [rad/s], for the error message.
    """
    x = y.copy()
    x[5] = lo
    r_lo = simplified_rates(x, p)[1] - target
    x[5] = hi
    r_hi = simplified_rates(x, p)[1] - target
    if r_lo * r_hi > 0.0:
        return math.nan, r_lo, r_hi
    if r_lo == 0.0:
        return lo, r_lo, r_hi
    if r_hi == 0.0:
        return hi, r_lo, r_hi
    rising = r_hi > r_lo
    d = 0.5 * (lo + hi)
    slope_scale = p[B_THRUST] / (p[B_MASS] * max(x[0], V_GUARD))
    for _ in range(ROOT_MAXITER):
        x[5] = d
        r = simplified_rates(x, p)[1] - target
        if (r < 0.0) == rising:
            lo = d
        else:
            hi = d
        slope = slope_scale * math.cos(x[2] + d)
        d_new, done = safeguarded_step(d, r, slope, slope != 0.0, lo, hi)
        if done:
            return d_new, r_lo, r_hi
        d = d_new
    return d, r_lo, r_hi


def initial_state(params: CaseParams) -> np.ndarray:
    """Initial state (6,) of a case, resolving ``ref`` and ``trim`` entries.

    ``theta: ref`` -> theta_r(0); ``alpha: ref`` -> pitch_ref - theta0;
    ``dP: trim`` -> the dP in [-dP_max, dP_max] with
    ``A2s(alpha0, dP) = theta_r'(0) + a1 (theta0 - theta_r(0))``, so that
    phi(0) = alpha0.  Raises :class:`TrimError` when there is no such dP.
    """
    theta_r0 = params.theta_m
    theta_r1 = params.theta_m * params.omega
    theta0 = theta_r0 if params.theta0 is None else params.theta0
    alpha0 = params.pitch_ref - theta0 if params.alpha0 is None else params.alpha0
    y = np.array([params.v0, theta0, alpha0, params.q0, params.h0, 0.0])
    if params.dP0 is not None:
        y[5] = params.dP0
        return y
    p = param_vector(params, "simplified")
    target = theta_r1 + params.a1 * (theta0 - theta_r0)
    dP, r_lo, r_hi = trim_nozzle(y, p, target, -params.dP_max, params.dP_max)
    if not math.isfinite(dP):
        limit = math.degrees(params.dP_max)
        raise TrimError(
            f"initial.dP: trim has no solution in [-{limit:g}, {limit:g}] deg "
            f"(theta_dot error {math.degrees(r_lo):.4g}..{math.degrees(r_hi):.4g} deg/s at the ends); "
            "give initial.dP as a number (rad) or change the initial state or thrust")
    y[5] = dP
    return y
