"""An independent reference path: the same equations in plain Python through scipy's solve_ivp.

For tests and benchmarks only.  It shares nothing with the compiled engine but the
resolved case record and the initial state: phi is found with ``scipy.optimize.brentq``
on the front-side branch (a_star with ``brentq`` too), law (10) is evaluated in the
paper's quotient form with the implicit-function derivatives ``phi_x = -F_x / F_a``,
and each thrust segment is one ``solve_ivp`` call with dense output and a terminal
envelope event.

The controller's beliefs enter as a second record (the case with the believed values
substituted, :func:`controller_params`); the wind as a function of time: the gust's
formula written out here, the turbulence from the case's series
(:func:`clfstudy.sim.wind.evaluate`).  The plant in wind is written in vector form (the
air-relative velocity, drag along it, lift normal to it), not with the angle eps.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable, Mapping

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .aircraft import BELIEF_KEYS, G, RHO0, RHO_EXPONENT, RHO_LAPSE, CaseParams, Gust, resolve
from .control import initial_state
from .wind import evaluate, wind_table

FA_FLOOR = 1e-12
"""Smallest dF/dalpha used as a divisor in the implicit-function derivatives [1/s]."""
GUARDS = {"v_min": 10.0, "h_min": 0.0, "q_max": 5.0}
"""The numerical guards (the departure limits are the case's: ``departure_alpha``, ``departure_v_ratio``)."""


def _rho(pr: CaseParams, h: float) -> tuple[float, float]:
    base = max(1.0 - RHO_LAPSE * h, 0.0)
    rho = pr.rho_scale * RHO0 * base ** RHO_EXPONENT
    drho = -pr.rho_scale * RHO0 * RHO_EXPONENT * RHO_LAPSE * base ** (RHO_EXPONENT - 1.0)
    return rho, drho


def reference_control(t: float, y: np.ndarray, pr: CaseParams, thrust: float) -> dict:
    """Laws (10) and (12) with the limits, evaluated directly from the paper's formulas."""
    v, theta, alpha, q, h, dP = (float(x) for x in y)
    m, S, CYa = pr.mass, pr.wing_area, pr.CY_alpha
    rho, drho = _rho(pr, h)
    w, tm = pr.omega, pr.theta_m
    th_r, th_r1, th_r2 = tm * (1 + math.sin(w * t)), tm * w * math.cos(w * t), -tm * w * w * math.sin(w * t)

    def A2s(a: float) -> float:
        return thrust / (m * v) * math.sin(a + dP) + 0.5 * rho * v * S * CYa * math.sin(2 * a) / m \
            - G * math.cos(theta) / v

    A1s = thrust / m * math.cos(alpha + dP) \
        - 0.5 * rho * v * v * S * (pr.CX0 + pr.k * (CYa * math.sin(2 * alpha)) ** 2) / m - G * math.sin(theta)

    def F(a: float) -> float:
        return A2s(a) - th_r1 - pr.a1 * (theta - th_r)

    def F_a(a: float) -> float:
        return thrust * math.cos(a + dP) / (m * v) + rho * v * S * CYa * math.cos(2 * a) / m

    right = min(math.pi / 2, math.pi / 2 - dP)
    if F_a(right) >= 0:
        a_star = right
    else:
        a_star = brentq(F_a, math.pi / 4, right, xtol=1e-15, rtol=8.9e-16)
    lo = -math.pi / 4
    f_lo, f_hi = F(lo), F(a_star)
    infeasible = False
    if f_lo > 0:
        phi, infeasible = lo, True
    elif f_hi < 0:
        phi, infeasible = a_star, True
    else:
        phi = brentq(F, lo, a_star, xtol=1e-15, rtol=8.9e-16)
    # At the fold (phi clamped to a_star) F_a = 0 and the quotient form is 0/0; a floor
    # keeps its limit, -(F_a X + M) / F_dP with F_a -> 0.
    Fa = max(F_a(phi), FA_FLOOR)
    phi_t = -(-th_r2 + pr.a1 * th_r1) / Fa
    phi_theta = -(G * math.sin(theta) / v - pr.a1) / Fa
    phi_dP = -(thrust * math.cos(phi + dP) / (m * v)) / Fa
    phi_v = -(-thrust * math.sin(phi + dP) / (m * v * v) + 0.5 * rho * S * CYa * math.sin(2 * phi) / m
              + G * math.cos(theta) / (v * v)) / Fa
    phi_h = -(0.5 * drho * v * S * CYa * math.sin(2 * phi) / m) / Fa
    W0 = phi_t + phi_v * A1s + phi_h * v * math.sin(theta) + phi_theta * A2s(alpha)
    pitch_bar = theta + alpha - pr.pitch_ref
    rate_cmd = (pr.a4 * pitch_bar - pr.a2 * (alpha - phi) - A2s(alpha) - W0) / phi_dP
    rate = float(np.clip(rate_cmd, -pr.dP_rate_max, pr.dP_rate_max))
    if (dP >= pr.dP_max and rate > 0) or (dP <= -pr.dP_max and rate < 0):
        rate = 0.0
    W2 = pr.a3 * (q - pr.a4 * pitch_bar)
    W3 = pr.a4 * q
    qsl = 0.5 * rho * v * v * S * pr.chord
    dm_cmd = ((pr.Izz * (W2 + W3) - thrust * (pr.y_P + pr.x_P * math.sin(dP))) / qsl
              - pr.Cm_alpha * math.sin(2 * alpha) - pr.Cm_q * pr.chord * q / v) / pr.Cm_dm
    dm = float(np.clip(dm_cmd, -pr.dm_max, pr.dm_max))
    return {"dm": dm, "dm_cmd": dm_cmd, "dP_rate": rate, "dP_rate_cmd": rate_cmd, "phi": phi,
            "infeasible": infeasible, "a_star": a_star, "A1s": A1s, "A2s": A2s(alpha)}


def controller_params(pr: CaseParams) -> CaseParams:
    """The case as the controller believes it: the believed values substituted."""
    b = pr.controller
    if b is None:
        return pr
    return replace(pr, rho_scale=b.rho_scale, **{key: getattr(b, key) for key in BELIEF_KEYS})


def reference_wind(pr: CaseParams) -> Callable[[float], tuple[float, float]]:
    """``t -> (u_g, w_g)`` [m/s]: the 1 - cos gust by its formula plus the case's turbulence."""
    g = pr.gust
    turbulence = wind_table(replace(pr, gust=Gust(w_max=0.0, u_max=0.0)))

    def wind(t: float) -> tuple[float, float]:
        u = w = 0.0
        if g.t_start <= t <= g.t_start + g.duration:
            shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - g.t_start) / g.duration))
            u, w = g.u_max * shape, g.w_max * shape
        if turbulence.size:
            tu, tw = evaluate(turbulence, np.array([t]))
            u, w = u + float(tu[0]), w + float(tw[0])
        return u, w

    return wind


def reference_rhs(t: float, y: np.ndarray, pr: CaseParams, thrust: float, model: str,
                  pc: CaseParams | None = None, thrust_c: float | None = None,
                  wind: Callable[[float], tuple[float, float]] | None = None) -> np.ndarray:
    """The closed-loop derivative, plain Python.

    ``pc``, ``thrust_c``: what the controller believes (default the plant's values);
    ``wind``: ``t -> (u_g, w_g)`` (default still air).
    """
    v, theta, alpha, q, h, dP = (float(x) for x in y)
    u = reference_control(t, y, pr if pc is None else pc, thrust if thrust_c is None else thrust_c)
    dm = u["dm"]
    rho, _ = _rho(pr, h)
    m, S = pr.mass, pr.wing_area
    u_g, w_g = (0.0, 0.0) if wind is None else wind(t)
    # air-relative velocity in the flight-path axes (x along the path, y up)
    ax, ay = v + u_g, -w_g
    v_a = math.hypot(ax, ay)
    alpha_a = alpha + math.atan(w_g / ax)
    CY = pr.CY_alpha * math.sin(2 * alpha_a) + (pr.CY_dm * dm if model == "full" else 0.0)
    CX = pr.CX0 + pr.k * CY * CY
    Cm = pr.Cm_alpha * math.sin(2 * alpha_a) + pr.Cm_dm * dm + pr.Cm_q * pr.chord / v_a * q
    qS = 0.5 * rho * v_a * v_a * S
    drag = (-qS * CX * ax / v_a, -qS * CX * ay / v_a)     # along -v_air
    lift = (qS * CY * -ay / v_a, qS * CY * ax / v_a)      # v_air turned +90 deg
    fx, fy = drag[0] + lift[0], drag[1] + lift[1]
    dtheta = thrust / (m * v) * math.sin(alpha + dP) + fy / (m * v) - G * math.cos(theta) / v
    return np.array([
        thrust / m * math.cos(alpha + dP) + fx / m - G * math.sin(theta),
        dtheta,
        q - dtheta,
        (qS * pr.chord * Cm + thrust * (pr.y_P + pr.x_P * math.sin(dP))) / pr.Izz,
        v * math.sin(theta),
        u["dP_rate"],
    ])


def _envelope_events():
    # each event is called as the right-hand side: (t, y, pr, thrust, model, pc, thrust_c, wind)
    def low_speed(t, y, pr, *a):
        return y[0] - pr.departure_v_ratio * pr.v0

    def high_alpha(t, y, pr, thrust, model, pc, thrust_c, wind):
        u_g, w_g = (0.0, 0.0) if wind is None else wind(t)
        alpha_a = y[2] + math.atan2(w_g, y[0] + u_g)  # the air-relative angle of attack
        return pr.departure_alpha - abs(alpha_a)

    def guard_speed(t, y, *a):
        return y[0] - GUARDS["v_min"]

    def low_altitude(t, y, *a):
        return y[4] - GUARDS["h_min"]

    def high_rate(t, y, *a):
        return GUARDS["q_max"] - abs(y[3])

    events = [low_speed, high_alpha, guard_speed, low_altitude, high_rate]
    for e in events:
        e.terminal = True
    return events


def simulate_reference(case: Mapping | CaseParams | None = None, model: str = "full", *,
                       rtol: float | None = None, atol: float | None = None,
                       method: str = "DOP853") -> dict:
    """Integrate the closed loop with ``solve_ivp`` and sample it on the output grid.

    Returns
    -------
    dict
        ``t`` (n,), ``y`` (n, 6) states, ``status`` (``completed`` | ``departed`` |
        ``solver_failed``), ``t_final`` (the time reached [s]: the event's for ``departed``),
        ``nfev``, ``wall_s``.
    """
    pr = case if isinstance(case, CaseParams) else resolve(case or {})
    rtol = pr.rtol if rtol is None else rtol
    atol = pr.atol if atol is None else atol
    t_out = np.arange(int(round(pr.t_end / pr.dt_out)) + 1) * pr.dt_out
    t_end = t_out[-1]
    y = initial_state(pr)
    pc = controller_params(pr)
    wind = reference_wind(pr)
    starts = [t for t, _ in pr.schedule] + [t_end]
    ts, ys, nfev, status, t_final = [], [], 0, "completed", 0.0
    start = time.perf_counter()
    for (t0, thrust), t1 in zip(pr.schedule, starts[1:]):
        t1 = min(t1, t_end)
        if t1 <= t0:
            continue
        thrust_c = thrust if pr.controller is None or pr.controller.thrust is None else pr.controller.thrust
        sol = solve_ivp(reference_rhs, (t0, t1), y, method=method, rtol=rtol, atol=atol,
                        dense_output=True, events=_envelope_events(),
                        args=(pr, thrust, model, pc, thrust_c, wind))
        nfev += sol.nfev
        after_start = (t_out > t0) if ts else (t_out >= t0)
        mask = after_start & (t_out <= sol.t[-1])
        ts.append(t_out[mask])
        ys.append(sol.sol(t_out[mask]).T if mask.any() else np.empty((0, 6)))
        y = sol.y[:, -1]
        t_final = float(sol.t[-1])
        if sol.status == 1:
            status = "departed"
            break
        if sol.status < 0:
            status = "solver_failed"
            break
    return {"t": np.concatenate(ts), "y": np.vstack(ys), "status": status, "t_final": t_final, "nfev": nfev,
            "wall_s": time.perf_counter() - start}
