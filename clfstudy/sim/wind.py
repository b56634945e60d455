"""Wind: the discrete 1 - cos gust and Dryden turbulence, as one table per case.

The wind of a case is fixed before the integration and shared by both models: a
*wind table* (:func:`wind_table`, a flat float array) holds the gust's four numbers and
the turbulence's spline coefficients; :func:`wind_at` evaluates it inside the compiled
right-hand side without Python.  An empty table is still air.

Components are in the flight-path axes: ``u_g`` along the path, positive as a headwind;
``w_g`` across it in the vertical plane, positive upward [m/s].

Dryden turbulence (MIL-F-8785C forms, frozen field passed at the initial airspeed ``V``):
``H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + T_u s)`` and
``H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) T_w s) / (1 + T_w s)^2`` with
``T = L / V``, driven by unit white noise (one-sided spectrum 1 per rad/s, so that
``int_0^inf |H|^2 d omega = sigma^2``).

The algorithm (:func:`dryden_knots`), which fixes every number of the series:

1. ``z = numpy.random.default_rng(seed).standard_normal((n, 3))``: one row per knot
   ``t_j = (j - 1) * KNOT_STEP``, j = 0 .. n - 1 (the first knot is one step before 0);
   column 0 drives u, columns 1 and 2 drive w.  A longer record keeps the same first rows.
2. Each filter is discretised *exactly* at the knots (the sampled process has exactly the
   Dryden covariance): u is the Ornstein-Uhlenbeck recursion
   ``u_j = a u_(j-1) + sigma_u sqrt(1 - a^2) z_j0`` with ``a = exp(-KNOT_STEP / T_u)``;
   w is the output of the two-state Jordan realisation ``x1' = -x1 / T + x2``,
   ``x2' = -x2 / T + eta``, ``w = sigma_w sqrt(T) / T^2 ((1 - sqrt 3) x1 + sqrt(3) T x2)``,
   stepped with its transition matrix and the Cholesky factor of its exact step covariance.
   Both start in their stationary distribution (no transient).
3. Between the knots the series is the uniform cubic B-spline whose coefficients are the
   knot values (:func:`wind_at`): C2 (no kinks for the step-size controller), local
   (four knots per time, so the value at a time does not depend on the record's length),
   cheap (a dozen operations), and it neither overshoots nor rings.  It smooths like a
   low-pass filter whose power response is ``(sin(x) / x)^8`` at ``x = omega KNOT_STEP / 2``
   (-1 % at ``omega = 0.17 / KNOT_STEP``); the content it removes lies far above the
   filters' corners ``V / L`` and the aircraft's bandwidth.

Presets (:data:`INTENSITY_EXCEEDANCE`, :data:`SIGMA_TABLE_FT`): the medium/high-altitude
intensities of MIL-HDBK-1797 at probability of exceedance 1e-2 (light), 1e-3 (moderate)
and 1e-5 (severe), interpolated linearly in altitude at the case's initial altitude,
``sigma_u = sigma_w``, scale lengths ``L_u = L_w = 533.4 m`` (1750 ft); defined above
2000 ft (609.6 m) only.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS

FT = 0.3048
"""One foot [m]."""
KNOT_STEP = 0.2
"""Spacing of the turbulence knots [s]: 1/45 of the filter time constant L / V (9.06 s at the
nominal 58.9 m/s); it sets the band of turbulence kept (see the module docstring)."""
SCALE_LENGTH = 1750.0 * FT
"""Dryden scale length of the presets above 2000 ft [m] (533.4 m)."""
PRESET_MIN_ALTITUDE = 2000.0 * FT
"""The presets are the medium/high-altitude model, defined above this altitude [m]."""
INTENSITIES = ("none", "light", "moderate", "severe")
INTENSITY_EXCEEDANCE = {"light": 1e-2, "moderate": 1e-3, "severe": 1e-5}
"""Probability of exceedance of each preset."""
ALTITUDES_FT = (500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0,
                65000.0, 75000.0, 80000.0)
"""Altitudes of the MIL-HDBK-1797 intensity table [ft]."""
SIGMA_TABLE_FT = {
    # rms turbulence intensity [ft/s] at ALTITUDES_FT, per probability of exceedance
    "light": (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),          # 1e-2
    "moderate": (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),     # 1e-3
    "severe": (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),  # 1e-5
}
SERIES_TERMS = 30
"""Most Taylor terms of the step-covariance integrals when the step is short against T."""
SERIES_TOL = 1e-18
"""The series stops when its next term is below this (relative to the first, which is 1)."""

# Layout of a wind table.
GUST_W, GUST_U, GUST_T0, GUST_DUR, TURB_DT = range(5)
HEADER = 5
"""Entries before the coefficients; then (u, w) per knot from t = -KNOT_STEP."""
STILL_AIR = np.zeros(0)
"""The wind table of still air."""


class WindError(ValueError):
    """Turbulence settings that do not define a series (the message says how to fix them)."""


# --------------------------------------------------------------------------- settings
def preset_sigma(intensity: str, h: float) -> float:
    """rms intensity [m/s] of a preset at altitude ``h`` [m] (``sigma_u = sigma_w``)."""
    if intensity == "none":
        return 0.0
    if intensity not in SIGMA_TABLE_FT:
        raise WindError(f"unknown turbulence intensity {intensity!r}; expected one of {', '.join(INTENSITIES)}")
    if h < PRESET_MIN_ALTITUDE:
        raise WindError(
            f"turbulence presets are the medium/high-altitude model, defined above 2000 ft "
            f"({PRESET_MIN_ALTITUDE:.1f} m); the case starts at {h:g} m: give sigma_u, sigma_w, L_u, L_w instead")
    h_ft = h / FT
    return float(np.interp(h_ft, ALTITUDES_FT, SIGMA_TABLE_FT[intensity])) * FT


def turbulence_settings(*, h: float, sigma_u: float | None = None, sigma_w: float | None = None,
                        intensity: str | None = None, L_u: float | None = None,
                        L_w: float | None = None) -> tuple[float, float, float, float]:
    """Resolved ``(sigma_u, sigma_w, L_u, L_w)`` [m/s, m/s, m, m].

    A preset ``intensity`` gives both sigmas; explicit sigmas may not be combined with one
    (other than ``none``).  Missing scale lengths are :data:`SCALE_LENGTH` (above 2000 ft).
    """
    preset = intensity not in (None, "none")
    if preset and (sigma_u is not None or sigma_w is not None):
        raise WindError(f"give either a turbulence intensity ({intensity!r}) or sigma_u / sigma_w, "
                        "not both; remove one of them")
    if preset:
        su = sw = preset_sigma(intensity, h)
    else:
        if intensity not in (None, "none"):  # pragma: no cover - preset handled above
            raise WindError(f"unknown turbulence intensity {intensity!r}")
        su = 0.0 if sigma_u is None else float(sigma_u)
        sw = 0.0 if sigma_w is None else float(sigma_w)
    if su < 0 or sw < 0:
        raise WindError(f"turbulence sigma_u / sigma_w must be >= 0, got {su!r} / {sw!r}")
    lengths = []
    for name, given in (("L_u", L_u), ("L_w", L_w)):
        if given is None:
            if (su > 0 or sw > 0) and h < PRESET_MIN_ALTITUDE:
                raise WindError(f"turbulence {name}: the default scale length 533.4 m holds above 2000 ft "
                                f"({PRESET_MIN_ALTITUDE:.1f} m); the case starts at {h:g} m: give {name}")
            given = SCALE_LENGTH
        if not given > 0:
            raise WindError(f"turbulence {name} must be a positive length [m], got {given!r}")
        lengths.append(float(given))
    return su, sw, lengths[0], lengths[1]


# --------------------------------------------------------------------------- the series
def _step_integrals(b: float, dt: float) -> tuple[float, float, float]:
    """``I_n = int_0^dt s^n exp(-b s) ds`` for n = 0, 1, 2 (Taylor series for short steps)."""
    x = b * dt
    if x < 1.0:
        i0 = i1 = i2 = 0.0
        term = 1.0  # (-x)^m / m!
        for m in range(SERIES_TERMS):
            i0 += term / (m + 1)
            i1 += term / (m + 2)
            i2 += term / (m + 3)
            term *= -x / (m + 1)
            if abs(term) < SERIES_TOL:
                break
        return i0 * dt, i1 * dt ** 2, i2 * dt ** 3
    e = math.exp(-x)
    i0 = (1.0 - e) / b
    i1 = (i0 - dt * e) / b
    i2 = (2.0 * i1 - dt * dt * e) / b
    return i0, i1, i2


@njit(**KERNEL_OPTIONS)
def _recur(z, a_u, s_u, su0, phi_d, phi_o, l11, l21, l22, p11, p21, p22, cw1, cw2, out):
    # u: exact OU recursion; w: the Jordan pair (x1, x2), stepped exactly; out[:, 0] = u, out[:, 1] = w.
    u = su0 * z[0, 0]
    x1 = p11 * z[0, 1]
    x2 = p21 * z[0, 1] + p22 * z[0, 2]
    out[0, 0] = u
    out[0, 1] = cw1 * x1 + cw2 * x2
    for j in range(1, z.shape[0]):
        u = a_u * u + s_u * z[j, 0]
        n1 = l11 * z[j, 1]
        n2 = l21 * z[j, 1] + l22 * z[j, 2]
        x1, x2 = phi_d * x1 + phi_o * x2 + n1, phi_d * x2 + n2
        out[j, 0] = u
        out[j, 1] = cw1 * x1 + cw2 * x2


def dryden_knots(n: int, *, V: float, sigma_u: float, sigma_w: float, L_u: float, L_w: float,
                 seed: int, dt: float) -> np.ndarray:
    """The exact Dryden samples at the knots ``t_j = (j - 1) dt``, j = 0 .. n - 1: shape (n, 2), (u, w).

    See the module docstring for the algorithm.
    """
    if not V > 0:
        raise WindError(f"the airspeed V of the frozen turbulence field must be positive, got {V!r}")
    z = np.random.default_rng(int(seed)).standard_normal((int(n), 3))
    T_u, T_w = L_u / V, L_w / V
    a_u = math.exp(-dt / T_u)
    s_u = sigma_u * math.sqrt(-math.expm1(-2.0 * dt / T_u))
    b = 2.0 / T_w
    i0, i1, i2 = _step_integrals(b, dt)
    l11 = math.sqrt(i2)
    l21 = i1 / l11
    l22 = math.sqrt(max(i0 - l21 * l21, 0.0))
    # stationary covariance of (x1, x2): [[2/b^3, 1/b^2], [1/b^2, 1/b]], its Cholesky factor
    p11 = math.sqrt(2.0 / b ** 3)
    p21 = (1.0 / b ** 2) / p11
    p22 = math.sqrt(max(1.0 / b - p21 * p21, 0.0))
    decay = math.exp(-dt / T_w)
    gain = sigma_w * math.sqrt(T_w) / T_w ** 2
    out = np.empty((int(n), 2))
    _recur(z, a_u, s_u, sigma_u, decay, decay * dt, l11, l21, l22, p11, p21, p22,
           gain * (1.0 - math.sqrt(3.0)), gain * math.sqrt(3.0) * T_w, out)
    return out


def knot_count(t_end: float, dt: float) -> int:
    """Knots that cover [0, t_end]: from -dt to at least t_end + 2 dt."""
    return int(math.floor(t_end / dt)) + 4


# --------------------------------------------------------------------------- the table
def wind_table(params: Any) -> np.ndarray:
    """The wind table of a resolved case (:class:`clfstudy.sim.aircraft.CaseParams`).

    Empty (still air) when the gust has zero amplitude and the turbulence zero intensity.

    Raises
    ------
    WindError
        Turbulence settings that define no series (e.g. a preset below 2000 ft).
    """
    g, tb = params.gust, params.turbulence
    su, sw, L_u, L_w = turbulence_settings(
        h=params.h0, sigma_u=tb.sigma_u, sigma_w=tb.sigma_w, intensity=tb.intensity, L_u=tb.L_u, L_w=tb.L_w)
    gusty = (g.w_max != 0.0 or g.u_max != 0.0) and g.duration > 0.0
    turbulent = su > 0.0 or sw > 0.0
    if not (gusty or turbulent):
        return STILL_AIR
    dt = KNOT_STEP
    n = knot_count(params.t_end, dt) if turbulent else 0
    table = np.zeros(HEADER + 2 * n)
    if gusty:
        table[GUST_W], table[GUST_U], table[GUST_T0], table[GUST_DUR] = g.w_max, g.u_max, g.t_start, g.duration
    if turbulent:
        table[TURB_DT] = dt
        table[HEADER:] = dryden_knots(n, V=params.v0, sigma_u=su, sigma_w=sw, L_u=L_u, L_w=L_w,
                                      seed=tb.seed, dt=dt).ravel()
    table.flags.writeable = False
    return table


@njit(**KERNEL_OPTIONS)
def wind_at(t, wind):
    """``(u_g, w_g)`` [m/s] of the wind table at time ``t`` [s]; (0, 0) for still air.

    The gust is exact; the turbulence is the cubic B-spline over the knots (clamped to
    the table's last interval beyond its end).
    """
    if wind.shape[0] == 0:
        return 0.0, 0.0
    u_g = 0.0
    w_g = 0.0
    dur = wind[GUST_DUR]
    t0 = wind[GUST_T0]
    if dur > 0.0 and t0 <= t <= t0 + dur:
        shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / dur))
        u_g = wind[GUST_U] * shape
        w_g = wind[GUST_W] * shape
    dt = wind[TURB_DT]
    if dt > 0.0:
        n = (wind.shape[0] - HEADER) // 2
        x = t / dt
        k = int(math.floor(x))
        k = min(max(k, 0), n - 4)
        f = x - k
        g = 1.0 - f
        f2 = f * f
        b0 = g * g * g / 6.0
        b1 = (3.0 * f2 * f - 6.0 * f2 + 4.0) / 6.0
        b2 = (-3.0 * f2 * f + 3.0 * f2 + 3.0 * f + 1.0) / 6.0
        b3 = f2 * f / 6.0
        i = HEADER + 2 * k  # knot k - 1 (the table starts at t = -dt)
        u_g += b0 * wind[i] + b1 * wind[i + 2] + b2 * wind[i + 4] + b3 * wind[i + 6]
        w_g += b0 * wind[i + 1] + b1 * wind[i + 3] + b2 * wind[i + 5] + b3 * wind[i + 7]
    return u_g, w_g


@njit(**KERNEL_OPTIONS)
def wind_series(t, wind, out):
    """:func:`wind_at` at each time of ``t``; writes ``out`` (n, 2)."""
    for k in range(t.shape[0]):
        out[k, 0], out[k, 1] = wind_at(t[k], wind)


def evaluate(wind: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(u_g, w_g)`` of a wind table on the times ``t`` [s]."""
    t = np.ascontiguousarray(t, dtype=float)
    out = np.empty((t.shape[0], 2))
    wind_series(t, np.ascontiguousarray(wind, dtype=float), out)
    return out[:, 0].copy(), out[:, 1].copy()


def dryden(t, *, V: float, h: float, sigma_u: float | None = None, sigma_w: float | None = None,
           intensity: str | None = None, L_u: float | None = None, L_w: float | None = None,
           seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Dryden turbulence on the times ``t``: the exact series a case with these settings uses.

    Parameters
    ----------
    t : array_like
        Times [s], >= 0.
    V : float
        Airspeed at which the frozen field is passed [m/s] (a case's ``initial.v``).
    h : float
        Altitude of the presets [m] (a case's ``initial.h``).
    sigma_u, sigma_w : float, optional
        rms intensities [m/s]; or give ``intensity``.
    intensity : {"none", "light", "moderate", "severe"}, optional
        A MIL-HDBK-1797 medium/high-altitude preset (see the module docstring).
    L_u, L_w : float, optional
        Scale lengths [m]; default 533.4 m.
    seed : int
        Seed of the white noise (``numpy.random.default_rng``).

    Returns
    -------
    u_g, w_g : ndarray
        Headwind and upward components [m/s] in the flight-path axes.

    Raises
    ------
    WindError
        Inconsistent settings (both an intensity and sigmas, a preset below 2000 ft, ...).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        t = t.ravel()
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0.0):
        raise WindError("dryden: the times t must be finite and >= 0 [s]")
    if intensity is None and sigma_u is None and sigma_w is None:
        raise WindError("dryden: give an intensity (light, moderate, severe) or sigma_u / sigma_w")
    su, sw, lu, lw = turbulence_settings(h=h, sigma_u=sigma_u, sigma_w=sigma_w, intensity=intensity,
                                         L_u=L_u, L_w=L_w)
    t_max = float(t.max()) if t.size else 0.0
    dt = KNOT_STEP
    n = knot_count(t_max, dt)
    table = np.zeros(HEADER + 2 * n)
    table[TURB_DT] = dt
    table[HEADER:] = dryden_knots(n, V=V, sigma_u=su, sigma_w=sw, L_u=lu, L_w=lw, seed=seed, dt=dt).ravel()
    u, w = evaluate(table, t)
    return u.reshape(np.shape(t)), w.reshape(np.shape(t))
