"""Model-adequacy metrics: the simplified run S against the full run F of one case.

Every function here is pure: it takes trajectories (mappings of column name to a
1-D array on the common output grid ``t_k = k * dt_out``, the ``columns`` of a
:class:`clfstudy.trajectory.RunResult`), run statuses, and the closed-loop
Jacobians and finite-time Lyapunov exponents computed by the engine, and returns
flat dicts of plain scalars.  :func:`compare_pair` joins all checks into one row
of ``pairs.parquet`` (keys :data:`PAIR_COLUMNS`).

Conventions (see ``spec/adequacy.md``):

* ``Delta = x_F - x_S`` sample by sample on the common prefix of the two grids
  (a run that stopped early is shorter).
* Tolerances are given in user units (:data:`DEFAULT_TOLERANCES`, degrees where
  the key says so) and converted to SI / radians by :func:`si_tolerances`.
* A metric that cannot be computed (fewer than :data:`MIN_SAMPLES` samples) is
  NaN, and its pass flag is False.  NaN inside a trajectory propagates to the
  metric, so a non-finite run never passes.  Nothing here raises for a short or
  failed run; malformed *input* (unknown keys, mismatched grids, bad shapes)
  raises ``ValueError`` / ``KeyError`` with a message saying what to fix.
"""
from __future__ import annotations

import difflib
import math
from typing import Any, Mapping, Sequence

import numpy as np
from numba import njit

from clfstudy import _numba_cache  # noqa: F401  (kernel cache keyed by code version; before any @njit)
from clfstudy.trajectory import MODELS, STATUSES

# --------------------------------------------------------------------------- #
# Registries and tuning constants
# --------------------------------------------------------------------------- #
DEFAULT_TOLERANCES: dict[str, float] = {
    "theta_deg": 1.5,
    "pitch_deg": 1.5,
    "alpha_deg": 1.5,
    "v": 1.54,
    "q_deg_s": 2.0,
    "h": 30.0,
    "dm_deg": 1.0,
    "dP_deg": 1.0,
}
"""Default tolerances in user units (deg, m/s, deg/s, m), after FAA 14 CFR Part 60."""

ALL_CHANNELS = ("theta", "pitch", "alpha", "v", "q", "h", "dm", "dP")
"""Every channel that gets B1/B3 figures; each is a trajectory column of the same name."""

DEFAULT_CHANNELS = ("theta", "pitch", "alpha", "v", "q", "h")
"""Channels entering the B1/B2/B3 verdicts unless the study lists others."""

CHECKS = ("B1", "B2", "B3", "B4", "T1", "T2", "T3", "T4", "T5")
"""Registry of checks, in report order; each has a ``<check>_pass`` column."""

CHECK_DESCRIPTIONS: dict[str, str] = {
    "B1": "tolerance box: max_t |Delta_i| / tol_i <= 1 per verdict channel",
    "B2": "tolerance-weighted RMS of Delta over verdict channels <= 0.5",
    "B3": "Theil inequality coefficient U <= 0.25 per verdict channel",
    "B4": "discrete Frechet distance in the scaled (theta, pitch) plane <= 1",
    "T1": "same outcome class (tracking or not) and same run status",
    "T2": "same ultimate bound of V = e_theta^2 + e_pitch^2 (tolerance units)",
    "T3": "same eigenvalue sign counts of the closed-loop Jacobian at matching times",
    "T4": "same sign of the largest finite-time Lyapunov exponent",
    "T5": "same number of significant overshoots of e_theta and e_pitch, within one",
}

# channel -> (tolerance key, factor from user unit to SI)
_DEG = math.pi / 180.0
_TOLERANCE_KEYS: dict[str, tuple[str, float]] = {
    "theta": ("theta_deg", _DEG),
    "pitch": ("pitch_deg", _DEG),
    "alpha": ("alpha_deg", _DEG),
    "v": ("v", 1.0),
    "q": ("q_deg_s", _DEG),
    "h": ("h", 1.0),
    "dm": ("dm_deg", _DEG),
    "dP": ("dP_deg", _DEG),
}

REDUCED_STATE = ("v", "theta", "alpha", "q", "dP")
"""Order of the reduced state on which the engine's Jacobians are taken."""

MIN_SAMPLES = 2
"""Fewest samples (per run and in common) for which any metric is defined."""

B1_LIMIT = 1.0
"""B1 passes when every verdict ratio max|Delta|/tol is at most this [-]."""
B2_LIMIT = 0.5
"""B2 passes when the weighted RMS is at most this [-]."""
B3_LIMIT = 0.25
"""B3 passes when every verdict Theil U is at most this [-]."""
B4_LIMIT = 1.0
"""B4 passes when the scaled Frechet distance is at most this [-]."""

TRACKING_SETTLE_FRACTION = 0.1
"""T1 ignores the first this fraction of the planned horizon (the initial transient)."""
FINAL_WINDOW_FRACTION = 0.1
"""T2 final window: the last this fraction of a run's samples (rounded up, at least 1)."""
V_BOUND = 1.0
"""T2 ultimate bound of the tolerance-scaled V [-]."""
V_FLOOR = 1e-12
"""Added to the scaled V before the logarithm of the T2 decay fit, so V = 0 is finite [-]."""

ETA = 1e-3
"""T3 dead band of the real parts separating stable / centre / unstable [1/s]."""
JACOBIAN_TIMES = 12
"""Default number of evenly spaced times at which the engine evaluates Jacobians for T3."""
MIN_JACOBIAN_TIMES = 10
"""The spec's minimum number of Jacobian times."""
JACOBIAN_SPAN = (0.05, 0.95)
"""First and last Jacobian time as fractions of the horizon (interior of the run)."""

OVERSHOOT_FRACTION = 0.05
"""T5: an overshoot is significant when its extreme |e| exceeds this fraction of the reference."""
OVERSHOOT_REFERENCE_FLOOR = 1e-3
"""T5: the reference is at least this fraction of the channel's tolerance, so that a zero
initial error does not make every numerical wiggle significant [-]."""
OVERSHOOT_SLACK = 1
"""T5 passes when the per-channel counts of S and F differ by at most this."""

_GRID_RTOL = 1e-9
_GRID_ATOL = 1e-9  # [s]; the two runs of a pair come from the same t_k = k * dt_out

_B3_SUFFIXES = ("", "_bias", "_variance", "_covariance")

PAIR_COLUMNS: tuple[str, ...] = (
    ("status_simplified", "status_full", "reason")
    + tuple(f"B1_{ch}" for ch in ALL_CHANNELS)
    + ("B1", "B2")
    + tuple(f"B3_{ch}{suffix}" for ch in ALL_CHANNELS for suffix in _B3_SUFFIXES)
    + ("B4",)
    + ("T1_outcome_simplified", "T1_outcome_full")
    + ("T2_V_final_simplified", "T2_V_final_full", "T2_decay_simplified", "T2_decay_full")
    + ("T3_signature_simplified", "T3_signature_full", "T3_compared", "T3_mismatches")
    + ("T4_ftle_simplified", "T4_ftle_full")
    + ("T5_overshoots_simplified", "T5_overshoots_full")
    + tuple(f"{check}_pass" for check in CHECKS)
    + ("bounded", "equivalent", "adequate")
)
"""The keys of :func:`compare_pair`'s row, in column order."""

TRACKING = "tracking"
NOT_TRACKING = "not_tracking"


# --------------------------------------------------------------------------- #
# Validation of the options
# --------------------------------------------------------------------------- #
def _unknown(kind: str, name: Any, valid: Sequence[str]) -> ValueError:
    close = difflib.get_close_matches(str(name), list(valid), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ValueError(f"unknown {kind} {name!r}{hint} (allowed: {', '.join(valid)})")


def si_tolerances(tolerances: Mapping[str, float] | None = None) -> dict[str, float]:
    """Tolerances per channel in SI units, angles in radians.

    Parameters
    ----------
    tolerances : mapping of str to float, optional
        Overrides of :data:`DEFAULT_TOLERANCES` in user units (``theta_deg`` [deg],
        ``v`` [m/s], ``q_deg_s`` [deg/s], ``h`` [m], ...).  Missing keys keep the
        defaults.

    Returns
    -------
    dict of str to float
        Channel name (:data:`ALL_CHANNELS`) to tolerance [rad, m/s, rad/s, m].

    Raises
    ------
    ValueError
        For an unknown key (the nearest valid one is named) or a value that is not
        a finite positive number.
    """
    merged = dict(DEFAULT_TOLERANCES)
    for key, value in (tolerances or {}).items():
        if key not in DEFAULT_TOLERANCES:
            raise _unknown("tolerance", key, tuple(DEFAULT_TOLERANCES))
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ValueError(f"tolerance {key!r} must be a positive number, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"tolerance {key!r} must be finite and > 0, got {value!r}")
        merged[key] = float(value)
    return {ch: merged[key] * factor for ch, (key, factor) in _TOLERANCE_KEYS.items()}


def _verdict_channels(channels: Sequence[str] | None) -> tuple[str, ...]:
    if channels is None:
        return DEFAULT_CHANNELS
    if isinstance(channels, str):
        raise ValueError(f"channels must be a list of names, got the string {channels!r}")
    chosen = tuple(channels)
    if not chosen:
        raise ValueError(f"channels must not be empty (allowed: {', '.join(ALL_CHANNELS)})")
    for ch in chosen:
        if ch not in ALL_CHANNELS:
            raise _unknown("channel", ch, ALL_CHANNELS)
    return tuple(dict.fromkeys(chosen))


def _check_status(status: str, model: str) -> None:
    if status not in STATUSES:
        raise _unknown(f"status of the {model} run", status, STATUSES)


# --------------------------------------------------------------------------- #
# Access to the trajectories
# --------------------------------------------------------------------------- #
def _columns(traj: Any, names: Sequence[str], model: str) -> dict[str, np.ndarray]:
    """The named columns (and ``t``) of one run as float arrays of equal length."""
    out = {}
    for name in ("t", *names):
        try:
            raw = traj[name]
        except KeyError:
            raise KeyError(f"the {model} trajectory has no column {name!r}") from None
        out[name] = np.asarray(raw, dtype=float).reshape(-1)
    n = len(out["t"])
    for name, values in out.items():
        if len(values) != n:
            raise ValueError(
                f"column {name!r} of the {model} trajectory has {len(values)} samples "
                f"but 't' has {n}; every column must be on the output grid"
            )
    return out


def _common_prefix(traj_s: Any, traj_f: Any, names: Sequence[str]):
    """Columns of both runs cut to their common prefix, after checking the shared grid."""
    cols_s = _columns(traj_s, names, MODELS[0])
    cols_f = _columns(traj_f, names, MODELS[1])
    n = min(len(cols_s["t"]), len(cols_f["t"]))
    if not np.allclose(cols_s["t"][:n], cols_f["t"][:n], rtol=_GRID_RTOL, atol=_GRID_ATOL):
        raise ValueError(
            "the simplified and full runs are not on a common output grid "
            "(their 't' columns differ on the common prefix); pass both runs of one case"
        )
    return {name: cols_s[name][:n] for name in cols_s}, {name: cols_f[name][:n] for name in cols_f}, n


def _ok(value: float, limit: float) -> bool:
    """``value <= limit``; False for NaN."""
    return bool(value <= limit)


# --------------------------------------------------------------------------- #
# Bounded differences
# --------------------------------------------------------------------------- #
def b1_tolerance_box(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
    channels: Sequence[str] | None = None,
) -> dict[str, float | bool]:
    """B1, the tolerance box: ``e_i = max_t |x_F,i - x_S,i| / tol_i``.

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray, shape (n_s,), (n_f,)
        Simplified and full trajectories with ``t`` and every channel of
        :data:`ALL_CHANNELS` (SI, radians); compared on the common prefix.
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).
    channels : sequence of str, optional
        Verdict channels (default :data:`DEFAULT_CHANNELS`).

    Returns
    -------
    dict
        ``B1_<ch>`` [-] for every channel of :data:`ALL_CHANNELS`; ``B1``, the largest
        ratio over the verdict channels; ``B1_pass``, ``B1 <= 1``.  NaN / False for
        fewer than :data:`MIN_SAMPLES` common samples.
    """
    tol = si_tolerances(tolerances)
    verdict = _verdict_channels(channels)
    cs, cf, n = _common_prefix(traj_s, traj_f, ALL_CHANNELS)
    out: dict[str, float | bool] = {}
    for ch in ALL_CHANNELS:
        out[f"B1_{ch}"] = (
            float(np.max(np.abs(cf[ch] - cs[ch])) / tol[ch]) if n >= MIN_SAMPLES else math.nan
        )
    out["B1"] = float(np.max([out[f"B1_{ch}"] for ch in verdict]))  # NaN propagates
    out["B1_pass"] = _ok(out["B1"], B1_LIMIT)
    return out


def b2_weighted_rms(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
    channels: Sequence[str] | None = None,
) -> dict[str, float | bool]:
    """B2, the tolerance-weighted RMS ``J = sqrt(mean_{t, i} (Delta_i / tol_i)^2)``.

    The mean runs over the common samples and the verdict channels (every sample
    and channel with equal weight).  Parameters as :func:`b1_tolerance_box`.

    Returns
    -------
    dict
        ``B2`` [-] and ``B2_pass`` (``J <= 0.5``); NaN / False for too few samples.
    """
    tol = si_tolerances(tolerances)
    verdict = _verdict_channels(channels)
    cs, cf, n = _common_prefix(traj_s, traj_f, verdict)
    if n < MIN_SAMPLES:
        j = math.nan
    else:
        scaled = np.stack([(cf[ch] - cs[ch]) / tol[ch] for ch in verdict])  # (n_channels, n)
        j = float(np.sqrt(np.mean(scaled**2)))
    return {"B2": j, "B2_pass": _ok(j, B2_LIMIT)}


def theil_decomposition(y_s: np.ndarray, y_f: np.ndarray, *,
                        floor: float = 0.0) -> tuple[float, float, float, float]:
    """Theil inequality coefficient of two series on their deviations from the initial value.

    With ``d_S = y_S - y_S[0]``, ``d_F = y_F - y_F[0]`` and ``MSE = mean((d_F - d_S)^2)``:
    ``U = sqrt(MSE) / (rms(d_S) + rms(d_F))``, and the standard decomposition of the MSE
    (population standard deviations ``s``, correlation ``r``)
    ``bias = (mean d_F - mean d_S)^2 / MSE``, ``variance = (s_F - s_S)^2 / MSE``,
    ``covariance = 2 (1 - r) s_F s_S / MSE``, which sum to 1.  The covariance term is
    evaluated as ``2 (s_F s_S - cov(d_S, d_F)) / MSE`` so that a constant series
    (undefined ``r``) needs no special case.

    Taking deviations removes a constant offset (a different trim, say): B3 measures
    the shape of the response, B1/B2 the absolute difference.

    ``floor`` bounds the denominator from below: ``U = sqrt(MSE) / max(rms(d_S) + rms(d_F),
    floor)``.  B3 passes the channel's tolerance, so a channel the controller holds
    (pitch, whose deviations are round-off) is not judged by noise over noise: there U
    measures the difference in tolerance units instead, as B1 does.

    Parameters
    ----------
    y_s, y_f : ndarray, shape (n,)
        The two series, any unit (U is dimensionless), ``n >= 1``.
    floor : float
        Smallest denominator, in the unit of the series (default 0: the textbook U).

    Returns
    -------
    U, bias, variance, covariance : float
        In [0, 1].  When the deviation series are identical (``MSE = 0``, the 0/0 case)
        all four are defined as 0: there is no difference to apportion.
    """
    d_s = y_s - y_s[0]
    d_f = y_f - y_f[0]
    mse = float(np.mean((d_f - d_s) ** 2))
    if mse == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    u = math.sqrt(mse) / max(math.sqrt(np.mean(d_s**2)) + math.sqrt(np.mean(d_f**2)), floor)
    m_s, m_f = float(np.mean(d_s)), float(np.mean(d_f))
    s_s, s_f = float(np.std(d_s)), float(np.std(d_f))
    cov = float(np.mean((d_s - m_s) * (d_f - m_f)))
    return u, (m_f - m_s) ** 2 / mse, (s_f - s_s) ** 2 / mse, 2.0 * (s_f * s_s - cov) / mse


def b3_theil(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
    channels: Sequence[str] | None = None,
) -> dict[str, float | bool]:
    """B3, Theil's U per channel on deviations from the initial value (:func:`theil_decomposition`).

    The channel's tolerance is the floor of U's denominator (see :func:`theil_decomposition`).

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray, shape (n_s,), (n_f,)
        As :func:`b1_tolerance_box`.
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).
    channels : sequence of str, optional
        Verdict channels (default :data:`DEFAULT_CHANNELS`).

    Returns
    -------
    dict
        ``B3_<ch>``, ``B3_<ch>_bias``, ``B3_<ch>_variance``, ``B3_<ch>_covariance`` [-]
        for every channel of :data:`ALL_CHANNELS`; ``B3_pass`` when ``U <= 0.25`` on
        every verdict channel.  NaN / False for too few samples.
    """
    verdict = _verdict_channels(channels)
    tol = si_tolerances(tolerances)
    cs, cf, n = _common_prefix(traj_s, traj_f, ALL_CHANNELS)
    out: dict[str, float | bool] = {}
    for ch in ALL_CHANNELS:
        values = (theil_decomposition(cs[ch], cf[ch], floor=tol[ch]) if n >= MIN_SAMPLES
                  else (math.nan,) * 4)
        for suffix, value in zip(_B3_SUFFIXES, values):
            out[f"B3_{ch}{suffix}"] = float(value)
    out["B3_pass"] = all(_ok(out[f"B3_{ch}"], B3_LIMIT) for ch in verdict)
    return out


@njit(cache=True)
def _frechet_rows(p, q):
    # c[i, j] = max(d(p_i, q_j), min(c[i-1, j], c[i-1, j-1], c[i, j-1])), one row at a time.
    n, m, dim = p.shape[0], q.shape[0], p.shape[1]
    prev = np.empty(m)
    cur = np.empty(m)
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(dim):
                diff = p[i, k] - q[j, k]
                acc += diff * diff
            d = math.sqrt(acc)
            if i == 0 and j == 0:
                best = 0.0
            elif i == 0:
                best = cur[j - 1]
            elif j == 0:
                best = prev[0]
            else:
                best = min(prev[j], prev[j - 1], cur[j - 1])
            if math.isnan(d) or math.isnan(best):
                cur[j] = math.nan
            else:
                cur[j] = max(d, best)
        prev, cur = cur, prev
    return prev[m - 1]


def discrete_frechet(p: np.ndarray, q: np.ndarray) -> float:
    """Discrete Frechet distance between two polylines (Eiter and Mannila, 1994).

    The coupling recursion ``c[i, j] = max(d(p_i, q_j), min(c[i-1, j], c[i-1, j-1], c[i, j-1]))``
    is evaluated row by row in a compiled loop: O(n m) work, O(m) memory (about 1 ms for
    two 629-point runs).

    Parameters
    ----------
    p : ndarray, shape (n, d)
    q : ndarray, shape (m, d)
        Vertices of the two curves (Euclidean metric), ``n, m >= 1``.

    Returns
    -------
    float
        The distance, in the unit of the coordinates; NaN if a coordinate is NaN.
    """
    p = np.ascontiguousarray(p, dtype=float)
    q = np.ascontiguousarray(q, dtype=float)
    if len(p) == 0 or len(q) == 0:
        return math.nan
    return float(_frechet_rows(p, q))


def b4_frechet(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
) -> dict[str, float | bool]:
    """B4, the discrete Frechet distance of the two runs in the scaled (theta, pitch) plane.

    The curves are the points ``(theta / tol_theta, pitch / tol_pitch)`` of each run on the
    common prefix (:func:`discrete_frechet`).  Unlike B1 it allows a time shift
    between the runs.  B4 is reported with its pass flag but is not part of ``bounded``.

    Returns
    -------
    dict
        ``B4`` [-] and ``B4_pass`` (``B4 <= 1``); NaN / False for too few samples.
    """
    tol = si_tolerances(tolerances)
    cs, cf, n = _common_prefix(traj_s, traj_f, ("theta", "pitch"))
    if n < MIN_SAMPLES:
        dist = math.nan
    else:
        scale = np.array([tol["theta"], tol["pitch"]])
        dist = discrete_frechet(
            np.column_stack([cs["theta"], cs["pitch"]]) / scale,
            np.column_stack([cf["theta"], cf["pitch"]]) / scale,
        )
    return {"B4": dist, "B4_pass": _ok(dist, B4_LIMIT)}


# --------------------------------------------------------------------------- #
# Topological equivalence
# --------------------------------------------------------------------------- #
def tracking_outcome(
    cols: Mapping[str, np.ndarray],
    *,
    status: str,
    t_start: float,
    t_end: float,
    tol_theta: float,
    tol_pitch: float,
) -> str:
    """Outcome class of one run: ``"tracking"`` or ``"not_tracking"``.

    A run is tracking when it completed and ``max |e_theta| <= tol_theta`` and
    ``max |e_pitch| <= tol_pitch`` over the samples with
    ``t >= t_start + TRACKING_SETTLE_FRACTION * (t_end - t_start)``.

    Parameters
    ----------
    cols : mapping of str to ndarray, shape (n,)
        ``t`` [s], ``e_theta``, ``e_pitch`` [rad].
    status : str
        The run's status; anything but ``"completed"`` is not tracking.
    t_start, t_end : float
        The planned horizon [s].
    tol_theta, tol_pitch : float
        Tolerances [rad].
    """
    t = cols["t"]
    if status != "completed" or len(t) < MIN_SAMPLES:
        return NOT_TRACKING
    late = t >= t_start + TRACKING_SETTLE_FRACTION * (t_end - t_start)
    if not late.any():
        return NOT_TRACKING
    ok = _ok(np.max(np.abs(cols["e_theta"][late])), tol_theta) and _ok(
        np.max(np.abs(cols["e_pitch"][late])), tol_pitch
    )
    return TRACKING if ok else NOT_TRACKING


def t1_outcome(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    status_s: str,
    status_f: str,
    tolerances: Mapping[str, float] | None = None,
) -> dict[str, str | bool]:
    """T1, the same outcome class and the same status.

    The planned horizon is ``[t_0, t_end]`` with ``t_end`` the last time of the longer
    of the two trajectories, so a run that stopped early is judged against the
    horizon it should have reached (:func:`tracking_outcome`).

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray, shape (n_s,), (n_f,)
        With ``t`` [s], ``e_theta``, ``e_pitch`` [rad].
    status_s, status_f : str
        Run statuses (:data:`clfstudy.trajectory.STATUSES`).
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).

    Returns
    -------
    dict
        ``T1_outcome_simplified``, ``T1_outcome_full`` (str) and ``T1_pass``: same class
        and same status (both completed, or both stopped with the same status).
    """
    tol = si_tolerances(tolerances)
    _check_status(status_s, MODELS[0])
    _check_status(status_f, MODELS[1])
    cs = _columns(traj_s, ("e_theta", "e_pitch"), MODELS[0])
    cf = _columns(traj_f, ("e_theta", "e_pitch"), MODELS[1])
    times = [c["t"] for c in (cs, cf) if len(c["t"])]
    t_start = min(t[0] for t in times) if times else 0.0
    t_end = max(t[-1] for t in times) if times else 0.0
    kw = dict(t_start=t_start, t_end=t_end, tol_theta=tol["theta"], tol_pitch=tol["pitch"])
    out_s = tracking_outcome(cs, status=status_s, **kw)
    out_f = tracking_outcome(cf, status=status_f, **kw)
    return {
        "T1_outcome_simplified": out_s,
        "T1_outcome_full": out_f,
        "T1_pass": bool(out_s == out_f and status_s == status_f),
    }


def lyapunov_figures(cols: Mapping[str, np.ndarray], *, tol_theta: float, tol_pitch: float):
    """Final-window bound and decay slope of the tolerance-scaled Lyapunov function.

    ``V_tol = (e_theta / tol_theta)^2 + (e_pitch / tol_pitch)^2`` [-] (the canonical
    ``V = e_theta^2 + e_pitch^2`` in tolerance units; ``V_tol <= 1`` is the ellipse
    inscribed in the T1 box).

    Parameters
    ----------
    cols : mapping of str to ndarray, shape (n,)
        ``t`` [s], ``e_theta``, ``e_pitch`` [rad].
    tol_theta, tol_pitch : float
        Tolerances [rad].

    Returns
    -------
    v_final : float
        ``max V_tol`` over the final window, the last ``ceil(0.1 n)`` samples [-].
    decay : float
        Least-squares slope of ``ln(V_tol + V_FLOOR)`` against ``t`` over the whole run
        [1/s]; negative when V decays (``V ~ exp(decay * t)``).
    Both NaN for fewer than :data:`MIN_SAMPLES` samples.
    """
    t = cols["t"]
    n = len(t)
    if n < MIN_SAMPLES:
        return math.nan, math.nan
    v = (cols["e_theta"] / tol_theta) ** 2 + (cols["e_pitch"] / tol_pitch) ** 2
    # round() first so that 0.1 * 630 = 63.00000000000001 does not round up to 64
    window = max(1, math.ceil(round(FINAL_WINDOW_FRACTION * n, 9)))
    v_final = float(np.max(v[-window:]))
    y = np.log(v + V_FLOOR)
    dt = t - t.mean()
    decay = float(np.sum(dt * (y - y.mean())) / np.sum(dt**2))
    return v_final, decay


def t2_attractor(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
) -> dict[str, float | bool]:
    """T2, the same ultimate bound of V (:func:`lyapunov_figures`), each run on its own samples.

    Passes when both final-window maxima are within the bound (``<= V_BOUND``), or both
    outside it (the two runs fail to converge alike); NaN never passes.  The decay
    slopes are reported, not judged.

    Returns
    -------
    dict
        ``T2_V_final_simplified``, ``T2_V_final_full`` [-], ``T2_decay_simplified``,
        ``T2_decay_full`` [1/s], ``T2_pass``.
    """
    tol = si_tolerances(tolerances)
    kw = dict(tol_theta=tol["theta"], tol_pitch=tol["pitch"])
    vs, ds = lyapunov_figures(_columns(traj_s, ("e_theta", "e_pitch"), MODELS[0]), **kw)
    vf, df = lyapunov_figures(_columns(traj_f, ("e_theta", "e_pitch"), MODELS[1]), **kw)
    finite = math.isfinite(vs) and math.isfinite(vf)
    return {
        "T2_V_final_simplified": vs,
        "T2_V_final_full": vf,
        "T2_decay_simplified": ds,
        "T2_decay_full": df,
        "T2_pass": bool(finite and ((vs <= V_BOUND) == (vf <= V_BOUND))),
    }


def jacobian_times(t_end: float, *, n: int = JACOBIAN_TIMES) -> np.ndarray:
    """Times at which the engine evaluates the closed-loop Jacobians for T3.

    Parameters
    ----------
    t_end : float
        Planned horizon [s], > 0.
    n : int, optional
        Number of times, at least :data:`MIN_JACOBIAN_TIMES`.

    Returns
    -------
    ndarray, shape (n,)
        Evenly spaced over ``[0.05 t_end, 0.95 t_end]`` (:data:`JACOBIAN_SPAN`) [s],
        away from the initial transient and the end of the grid.
    """
    if not (isinstance(t_end, (int, float, np.number)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a finite positive time in s, got {t_end!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < MIN_JACOBIAN_TIMES:
        raise ValueError(f"n must be an integer >= {MIN_JACOBIAN_TIMES} (spec: T3), got {n!r}")
    return np.linspace(JACOBIAN_SPAN[0] * t_end, JACOBIAN_SPAN[1] * t_end, int(n))


def stability_counts(jacobians: np.ndarray, *, eta: float = ETA) -> np.ndarray:
    """Counts of eigenvalues by the sign of their real part, per time.

    Parameters
    ----------
    jacobians : ndarray, shape (n_times, k, k)
        Closed-loop Jacobians [1/s] (k = 5 on :data:`REDUCED_STATE`).
    eta : float, optional
        Dead band [1/s].

    Returns
    -------
    ndarray of int, shape (n_times, 3)
        ``(n_stable, n_centre, n_unstable)`` with ``Re < -eta``, ``|Re| <= eta``,
        ``Re > eta``; a row of -1 where the Jacobian is not finite.
    """
    jac = np.asarray(jacobians, dtype=float)
    if jac.ndim != 3 or jac.shape[1] != jac.shape[2]:
        raise ValueError(
            f"jacobians must have shape (n_times, {len(REDUCED_STATE)}, {len(REDUCED_STATE)}), "
            f"got {jac.shape}"
        )
    counts = np.full((len(jac), 3), -1, dtype=int)
    finite = np.isfinite(jac).all(axis=(1, 2))
    if finite.any():
        re = np.linalg.eigvals(jac[finite]).real  # (n_finite, k)
        counts[finite] = np.stack(
            [(re < -eta).sum(axis=1), (np.abs(re) <= eta).sum(axis=1), (re > eta).sum(axis=1)],
            axis=1,
        )
    return counts


def _signature(counts: np.ndarray) -> str:
    return ";".join("nan" if row[0] < 0 else ",".join(str(int(c)) for c in row) for row in counts)


def t3_stability(
    jacobians_s: np.ndarray | None,
    jacobians_f: np.ndarray | None,
    *,
    eta: float = ETA,
) -> dict[str, str | int | bool]:
    """T3, the same local stability structure at matching times.

    Both arrays are taken at the same times (:func:`jacobian_times`); a run that stopped
    early has fewer, so the first ``min(n_s, n_f)`` times are compared.

    Parameters
    ----------
    jacobians_s, jacobians_f : ndarray, shape (n_times, 5, 5), or None
        Closed-loop Jacobians of each run on :data:`REDUCED_STATE` [1/s]; None when the
        engine did not provide them.
    eta : float, optional
        Dead band of :func:`stability_counts` [1/s].

    Returns
    -------
    dict
        ``T3_signature_simplified``, ``T3_signature_full``: the per-time count triples
        ``"n_stable,n_centre,n_unstable"`` joined by ``";"`` (``"nan"`` for a non-finite
        Jacobian; ``""`` when None); ``T3_compared`` (int), the number of matching times;
        ``T3_mismatches`` (int), those whose triples differ (a non-finite one always
        differs); ``T3_pass``, at least one time compared and no mismatch.
    """
    cs = None if jacobians_s is None else stability_counts(jacobians_s, eta=eta)
    cf = None if jacobians_f is None else stability_counts(jacobians_f, eta=eta)
    if cs is None or cf is None:
        compared = mismatches = 0
    else:
        compared = min(len(cs), len(cf))
        a, b = cs[:compared], cf[:compared]
        mismatches = int(np.sum(np.any(a != b, axis=1) | (a[:, 0] < 0) | (b[:, 0] < 0)))
    return {
        "T3_signature_simplified": "" if cs is None else _signature(cs),
        "T3_signature_full": "" if cf is None else _signature(cf),
        "T3_compared": int(compared),
        "T3_mismatches": int(mismatches),
        "T3_pass": bool(compared > 0 and mismatches == 0),
    }


def t4_ftle(ftle_s: float, ftle_f: float) -> dict[str, float | bool]:
    """T4, the same sign of the largest finite-time Lyapunov exponents [1/s].

    Passes when both are finite and ``sign(ftle_s) == sign(ftle_f)`` (both contracting,
    both expanding, or both exactly 0).  NaN (a failed run) never passes.
    """
    s, f = float(ftle_s), float(ftle_f)
    ok = math.isfinite(s) and math.isfinite(f) and np.sign(s) == np.sign(f)
    return {"T4_ftle_simplified": s, "T4_ftle_full": f, "T4_pass": bool(ok)}


def significant_overshoots(e: np.ndarray, *, tolerance: float) -> int:
    """Number of significant overshoots of one tracking error.

    After each sign change of ``e`` (a zero crossing between two consecutive nonzero
    samples; exact zeros are skipped), the extreme ``|e|`` up to the next crossing (or the
    end) is an overshoot; it is significant when it exceeds ``OVERSHOOT_FRACTION * r``
    with the reference ``r = max(|e[0]|, OVERSHOOT_REFERENCE_FLOOR * tolerance)``.  The
    floor keeps a zero initial error from making every numerical wiggle significant.
    The monotone approach before the first crossing is not an overshoot.  Only the
    finite prefix of ``e`` is used.

    Parameters
    ----------
    e : ndarray, shape (n,)
        The error [rad].
    tolerance : float
        The channel's tolerance [rad].

    Returns
    -------
    int
        The count (0 for fewer than two samples).
    """
    e = np.asarray(e, dtype=float)
    bad = np.flatnonzero(~np.isfinite(e))
    if len(bad):
        e = e[: bad[0]]
    if len(e) < MIN_SAMPLES:
        return 0
    threshold = OVERSHOOT_FRACTION * max(abs(e[0]), OVERSHOOT_REFERENCE_FLOOR * tolerance)
    nonzero = np.flatnonzero(e != 0.0)
    sign = np.sign(e[nonzero])
    starts = nonzero[1:][sign[1:] != sign[:-1]]  # first sample of each new sign
    if len(starts) == 0:
        return 0
    extremes = np.maximum.reduceat(np.abs(e), starts)  # segment k: [starts[k], starts[k+1])
    return int(np.sum(extremes > threshold))


def t5_overshoots(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    tolerances: Mapping[str, float] | None = None,
) -> dict[str, int | bool]:
    """T5, the same number of significant overshoots in e_theta and e_pitch, within one.

    Each run is counted on its own samples (:func:`significant_overshoots`).

    Returns
    -------
    dict
        ``T5_overshoots_simplified``, ``T5_overshoots_full`` (int): the sum of the two
        channels' counts; ``T5_pass`` when, channel by channel, the counts of S and F
        differ by at most :data:`OVERSHOOT_SLACK`.
    """
    tol = si_tolerances(tolerances)
    cols = (
        _columns(traj_s, ("e_theta", "e_pitch"), MODELS[0]),
        _columns(traj_f, ("e_theta", "e_pitch"), MODELS[1]),
    )
    counts = [
        {ch: significant_overshoots(c[f"e_{ch}"], tolerance=tol[ch]) for ch in ("theta", "pitch")}
        for c in cols
    ]
    ok = all(abs(counts[0][ch] - counts[1][ch]) <= OVERSHOOT_SLACK for ch in ("theta", "pitch"))
    return {
        "T5_overshoots_simplified": int(sum(counts[0].values())),
        "T5_overshoots_full": int(sum(counts[1].values())),
        "T5_pass": bool(ok),
    }


# --------------------------------------------------------------------------- #
# The pair
# --------------------------------------------------------------------------- #
def _reason(status_s: str, status_f: str, message_s: str, message_f: str, n_common: int) -> str:
    parts = []
    for model, status, message in ((MODELS[0], status_s, message_s), (MODELS[1], status_f, message_f)):
        if status != "completed":
            parts.append(f"{model}: {status}" + (f" ({message.strip()})" if message.strip() else ""))
    if not parts and n_common < MIN_SAMPLES:
        parts.append(f"fewer than {MIN_SAMPLES} common samples")
    return "; ".join(parts)


def compare_pair(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    status_s: str,
    status_f: str,
    message_s: str = "",
    message_f: str = "",
    jacobians_s: np.ndarray | None = None,
    jacobians_f: np.ndarray | None = None,
    ftle_s: float = math.nan,
    ftle_f: float = math.nan,
    tolerances: Mapping[str, float] | None = None,
    channels: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Every adequacy metric of one case, and the verdicts, as one flat row.

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray, shape (n_s,), (n_f,)
        Simplified and full trajectories (``RunResult.columns``: ``t`` [s], the channels
        of :data:`ALL_CHANNELS`, ``e_theta``, ``e_pitch`` [rad]) on the common output grid.
    status_s, status_f : str
        Run statuses (:data:`clfstudy.trajectory.STATUSES`).
    message_s, message_f : str, optional
        The runs' messages, quoted in ``reason``.
    jacobians_s, jacobians_f : ndarray, shape (n_times, 5, 5), optional
        Closed-loop Jacobians at :func:`jacobian_times` (T3; None fails T3).
    ftle_s, ftle_f : float, optional
        Largest finite-time Lyapunov exponents [1/s] (T4; NaN fails T4).
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).
    channels : sequence of str, optional
        Verdict channels of B1-B3 (default :data:`DEFAULT_CHANNELS`).

    Returns
    -------
    dict
        Keys :data:`PAIR_COLUMNS`, values plain ``float``, ``int``, ``bool`` or ``str``.
        ``reason`` is empty when both runs completed, otherwise e.g.
        ``"full: diverged (v < 10 m/s at t=12.3 s)"``.  The B-metrics are computed on the
        common prefix even for failed runs (they stay informative), but
        ``bounded = B1 and B2 and B3``, ``equivalent = T1 and ... and T5`` and
        ``adequate = bounded and equivalent`` are False unless both runs completed.
        With fewer than :data:`MIN_SAMPLES` samples in either run every pass flag is False.
        B4 is reported with its flag but does not enter ``bounded``.
    """
    _check_status(status_s, MODELS[0])
    _check_status(status_f, MODELS[1])
    verdict = _verdict_channels(channels)
    si_tolerances(tolerances)  # validate once, before any work

    row: dict[str, Any] = {}
    row.update(b1_tolerance_box(traj_s, traj_f, tolerances=tolerances, channels=verdict))
    row.update(b2_weighted_rms(traj_s, traj_f, tolerances=tolerances, channels=verdict))
    row.update(b3_theil(traj_s, traj_f, tolerances=tolerances, channels=verdict))
    row.update(b4_frechet(traj_s, traj_f, tolerances=tolerances))
    row.update(t1_outcome(traj_s, traj_f, status_s=status_s, status_f=status_f, tolerances=tolerances))
    row.update(t2_attractor(traj_s, traj_f, tolerances=tolerances))
    row.update(t3_stability(jacobians_s, jacobians_f))
    row.update(t4_ftle(ftle_s, ftle_f))
    row.update(t5_overshoots(traj_s, traj_f, tolerances=tolerances))

    n_s, n_f = len(np.asarray(traj_s["t"])), len(np.asarray(traj_f["t"]))
    enough = min(n_s, n_f) >= MIN_SAMPLES
    for check in CHECKS:
        row[f"{check}_pass"] = bool(row[f"{check}_pass"] and enough)
    both_completed = status_s == "completed" and status_f == "completed"
    row["status_simplified"] = status_s
    row["status_full"] = status_f
    row["reason"] = _reason(status_s, status_f, message_s, message_f, min(n_s, n_f))
    row["bounded"] = bool(both_completed and row["B1_pass"] and row["B2_pass"] and row["B3_pass"])
    row["equivalent"] = bool(both_completed and all(row[f"T{k}_pass"] for k in range(1, 6)))
    row["adequate"] = bool(row["bounded"] and row["equivalent"])
    return {name: row[name] for name in PAIR_COLUMNS}
