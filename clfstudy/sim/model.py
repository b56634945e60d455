"""The plant: equations (1) with the aerodynamics (2) (full) or (3) (simplified).

All functions here are numba-compiled and take the parameter vector ``p`` built
by :func:`param_vector`.  The two models differ only in one entry of ``p``: the
stabilizer lift coefficient the *plant* sees (``p[CY_DM_PLANT]``), which is the
case's ``CY_dm`` for the full model and 0 for the simplified model.  The
controller never reads that entry, so both closed loops run the same law.

State vector ``y`` (6,): ``(v, theta, alpha, q, h, dP)``; see :data:`clfstudy.trajectory.STATE_NAMES`.

After the plant's entries ``p`` holds the controller's *beliefs* (``B_*``: the aircraft
parameters, thrust and density scale the laws assume).  The plant reads only the
plant's entries, the controller only the beliefs (and the shared limits, manoeuvre and
gains); with no ``controller`` group the beliefs are copies of the plant's values.
``p[B_THRUST_FOLLOWS]`` is 1 when the controller knows the plant's scheduled thrust
(:func:`set_thrust` then moves both thrust entries together).

Wind (``u_g`` headwind, ``w_g`` upward, in the flight-path axes) enters only the plant's
aerodynamics, through ``alpha_a = alpha + atan2(w_g, v + u_g)`` and
``v_a = sqrt((v + u_g)^2 + w_g^2)``; zero wind takes the still-air arithmetic unchanged.

Guards against division by zero (documented in README, "Numerical guards"):
divisions by the airspeed use ``max(v, V_GUARD)``; the density law is taken as
0 above the altitude where its base turns negative.  Both only matter far
outside the flight envelope, which stops a run at ``v < 0.6 initial.v`` (the default) long before.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS  # keys the kernel cache by code version; before any @njit
from .aircraft import G, RHO0, RHO_EXPONENT, RHO_LAPSE, CaseParams
from ..trajectory import MODEL_CY_DM, STATE_NAMES

N_STATE = len(STATE_NAMES)

# Layout of the parameter vector.
(MASS, S, CHORD, IZZ, CY_A, CY_DM_PLANT, CX0, K, CM_A, CM_DM, CM_Q, XP, YP, THRUST,
 RHO_SCALE, DM_MAX, DP_MAX, DP_RATE_MAX, THETA_M, OMEGA, PITCH_REF, A1, A2, A3, A4) = range(25)
# The controller's beliefs.
(B_MASS, B_S, B_CHORD, B_IZZ, B_CY_A, B_CX0, B_K, B_CM_A, B_CM_DM, B_CM_Q, B_XP, B_YP, B_THRUST,
 B_RHO_SCALE, B_THRUST_FOLLOWS) = range(25, 40)
# The departure limits (the envelope of clfstudy.engine): |alpha| [rad] and the speed [m/s].
DEPART_ALPHA, DEPART_V = 40, 41
N_PARAMS = 42


V_GUARD = 1.0
"""Smallest airspeed used as a divisor [m/s]; the envelope ends a run at 10 m/s."""


def param_vector(params: CaseParams, model: str, *, thrust: float | None = None) -> np.ndarray:
    """Flat parameter vector for the compiled functions.

    Parameters
    ----------
    params : CaseParams
        The resolved case.
    model : {"simplified", "full"}
        Which plant; selects the CY_dm the plant sees.
    thrust : float, optional
        Thrust [N] to store (default: the thrust in force at t = 0).

    Returns
    -------
    ndarray, shape (N_PARAMS,)
        A read-only vector.
    """
    if model not in MODEL_CY_DM:
        raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODEL_CY_DM)}")
    p = np.empty(N_PARAMS)
    p[MASS], p[S], p[CHORD], p[IZZ] = params.mass, params.wing_area, params.chord, params.Izz
    p[CY_A] = params.CY_alpha
    p[CY_DM_PLANT] = params.CY_dm if MODEL_CY_DM[model] else 0.0
    p[CX0], p[K] = params.CX0, params.k
    p[CM_A], p[CM_DM], p[CM_Q] = params.Cm_alpha, params.Cm_dm, params.Cm_q
    p[XP], p[YP] = params.x_P, params.y_P
    p[THRUST] = params.schedule[0][1] if thrust is None else thrust
    p[RHO_SCALE] = params.rho_scale
    p[DM_MAX], p[DP_MAX], p[DP_RATE_MAX] = params.dm_max, params.dP_max, params.dP_rate_max
    p[THETA_M], p[OMEGA], p[PITCH_REF] = params.theta_m, params.omega, params.pitch_ref
    p[A1], p[A2], p[A3], p[A4] = params.a1, params.a2, params.a3, params.a4
    b = params.controller
    if b is None:  # no beliefs given: the plant's values
        p[B_MASS], p[B_S], p[B_CHORD], p[B_IZZ] = p[MASS], p[S], p[CHORD], p[IZZ]
        p[B_CY_A], p[B_CX0], p[B_K] = p[CY_A], p[CX0], p[K]
        p[B_CM_A], p[B_CM_DM], p[B_CM_Q], p[B_XP], p[B_YP] = p[CM_A], p[CM_DM], p[CM_Q], p[XP], p[YP]
        p[B_RHO_SCALE] = p[RHO_SCALE]
        believed_thrust = None
    else:
        p[B_MASS], p[B_S], p[B_CHORD], p[B_IZZ] = b.mass, b.wing_area, b.chord, b.Izz
        p[B_CY_A], p[B_CX0], p[B_K] = b.CY_alpha, b.CX0, b.k
        p[B_CM_A], p[B_CM_DM], p[B_CM_Q], p[B_XP], p[B_YP] = b.Cm_alpha, b.Cm_dm, b.Cm_q, b.x_P, b.y_P
        p[B_RHO_SCALE] = b.rho_scale
        believed_thrust = b.thrust
    p[B_THRUST_FOLLOWS] = 1.0 if believed_thrust is None else 0.0
    p[B_THRUST] = p[THRUST] if believed_thrust is None else believed_thrust
    p[DEPART_ALPHA] = params.departure_alpha
    p[DEPART_V] = params.departure_v_ratio * params.v0
    p.flags.writeable = False
    return p


@njit(**KERNEL_OPTIONS)
def set_thrust(p, thrust):
    """Set the plant's thrust [N] in ``p``, and the controller's when it follows the schedule."""
    p[THRUST] = thrust
    if p[B_THRUST_FOLLOWS] != 0.0:
        p[B_THRUST] = thrust


@njit(**KERNEL_OPTIONS)
def thrust_at(t, seg_t, seg_P):
    """The thrust in force at ``t`` [N] of the schedule ``seg_t`` [s], ``seg_P`` [N] (steps are
    right-continuous: a step's thrust holds from its start time on)."""
    thrust = seg_P[0]
    for s in range(seg_t.shape[0]):
        if t >= seg_t[s]:
            thrust = seg_P[s]
    return thrust


@njit(**KERNEL_OPTIONS)
def density(h, rho_scale):
    """Air density rho(h) [kg/m^3]."""
    base = max(1.0 - RHO_LAPSE * h, 0.0)
    return rho_scale * RHO0 * base ** RHO_EXPONENT


@njit(**KERNEL_OPTIONS)
def density_and_slope(h, rho_scale):
    """rho(h) [kg/m^3] and d rho / d h [kg/m^4], with one power evaluation."""
    base = max(1.0 - RHO_LAPSE * h, 0.0)
    rho_over_base = rho_scale * RHO0 * base ** (RHO_EXPONENT - 1.0)
    return rho_over_base * base, -RHO_EXPONENT * RHO_LAPSE * rho_over_base


@njit(**KERNEL_OPTIONS)
def path_rates(v, theta, alpha, dP, rho, m, P, S, CY_a, CY_dm, dm, s2a, CX0, K):
    """dv/dt [m/s^2] and dtheta/dt [rad/s] of (1) in still air: the one force law.

    The plant calls it with its CY_dm (0 for the simplified model) and the applied
    stabilizer deflection ``dm``; the controller with its beliefs and ``CY_dm = 0``, so
    the simplified model the design assumes is the plant's law by construction.
    ``s2a`` is ``sin(2 alpha)`` (the caller needs it for the pitch moment too); the lift
    coefficient is ``CY = CY_a s2a + CY_dm dm`` and the drag ``CX = CX0 + K CY^2``.
    """
    vs = max(v, V_GUARD)
    CY = CY_a * s2a + CY_dm * dm
    CX = CX0 + K * CY * CY
    qdyn_S = 0.5 * rho * v * v * S
    dv = P / m * math.cos(alpha + dP) - qdyn_S * CX / m - G * math.sin(theta)
    dtheta = P / (m * vs) * math.sin(alpha + dP) + 0.5 * rho * v * S * CY / m - G * math.cos(theta) / vs
    return dv, dtheta


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def plant_rhs(y, p, rho, dm, dP_rate, dy):
    """Right-hand side of the plant (1) in still air for given controls; writes ``dy`` (6,).

    Parameters
    ----------
    y : ndarray (6,)
        State (v [m/s], theta [rad], alpha [rad], q [rad/s], h [m], dP [rad]).
    p : ndarray (N_PARAMS,)
        Parameter vector.
    rho : float
        Air density at the current altitude [kg/m^3] (:func:`density`, computed once by the caller).
    dm : float
        Stabilizer deflection actually applied [rad].
    dP_rate : float
        Nozzle deflection rate actually applied [rad/s].
    dy : ndarray (6,)
        Output: the state derivative.
    """
    v, theta, alpha, q, dP = y[0], y[1], y[2], y[3], y[5]
    vs = max(v, V_GUARD)
    P = p[THRUST]
    s2a = math.sin(2.0 * alpha)
    dv, dtheta = path_rates(v, theta, alpha, dP, rho, p[MASS], P, p[S], p[CY_A], p[CY_DM_PLANT], dm, s2a,
                            p[CX0], p[K])
    Cm = p[CM_A] * s2a + p[CM_DM] * dm + p[CM_Q] * (p[CHORD] / vs) * q
    qdyn_S = 0.5 * rho * v * v * p[S]
    dy[0] = dv
    dy[1] = dtheta
    dy[2] = q - dtheta
    dy[3] = (qdyn_S * p[CHORD] * Cm + P * (p[YP] + p[XP] * math.sin(dP))) / p[IZZ]
    dy[4] = v * math.sin(theta)
    dy[5] = dP_rate


@njit(inline="always", **KERNEL_OPTIONS)  # no array passed through a call: no refcounts
def plant_rhs_wind(y, p, rho, dm, dP_rate, dy, u_g, w_g):
    """:func:`plant_rhs` in the wind ``u_g`` (headwind), ``w_g`` (upward) [m/s], flight-path axes.

    The aerodynamic coefficients and the dynamic pressure use ``alpha_a = alpha + eps`` and
    ``v_a`` (:func:`air_relative`); lift and drag, which act in the air-relative axes, are rotated
    by ``eps = alpha_a - alpha`` into the flight-path axes, exactly.  Thrust acts as in
    still air; wind-rate terms are neglected.  Zero wind is :func:`plant_rhs` itself.
    """
    if u_g == 0.0 and w_g == 0.0:
        plant_rhs(y, p, rho, dm, dP_rate, dy)
        return
    v, theta, alpha, q, dP = y[0], y[1], y[2], y[3], y[5]
    vs = max(v, V_GUARD)
    v_a, c_eps, s_eps = air_relative(v, u_g, w_g)
    va_s = max(v_a, V_GUARD)
    m, P = p[MASS], p[THRUST]
    # sin(2 alpha_a) = sin(2 alpha + 2 eps), exactly, without atan2 (sin and cos of 2 alpha share one sincos)
    s2a = math.sin(2.0 * alpha) * (c_eps * c_eps - s_eps * s_eps) + math.cos(2.0 * alpha) * (2.0 * s_eps * c_eps)
    CY = p[CY_A] * s2a + p[CY_DM_PLANT] * dm
    CX = p[CX0] + p[K] * CY * CY
    Cm = p[CM_A] * s2a + p[CM_DM] * dm + p[CM_Q] * (p[CHORD] / va_s) * q
    qdyn_S = 0.5 * rho * v_a * v_a * p[S]
    lift, drag = qdyn_S * CY, qdyn_S * CX
    # lift is normal to the air-relative velocity, drag opposes it: rotated by eps
    force_x = lift * s_eps - drag * c_eps
    force_y = lift * c_eps + drag * s_eps
    dtheta = P / (m * vs) * math.sin(alpha + dP) + force_y / (m * vs) - G * math.cos(theta) / vs
    dy[0] = P / m * math.cos(alpha + dP) + force_x / m - G * math.sin(theta)
    dy[1] = dtheta
    dy[2] = q - dtheta
    dy[3] = (qdyn_S * p[CHORD] * Cm + P * (p[YP] + p[XP] * math.sin(dP))) / p[IZZ]
    dy[4] = v * math.sin(theta)
    dy[5] = dP_rate


@njit(**KERNEL_OPTIONS)
def air_relative(v, u_g, w_g):
    """``(v_a [m/s], cos eps, sin eps)`` of the air-relative velocity; ``eps = atan2(w_g, v + u_g)``."""
    vx = v + u_g
    v_a = math.sqrt(vx * vx + w_g * w_g)
    va_s = max(v_a, V_GUARD)
    return v_a, vx / va_s, w_g / va_s
