"""Per-run outcomes and margins, and each pair's transfer class and headline verdict (spec v3)."""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .common import (MIN_SAMPLES, RUN_FIGURES,
                     TRACKING_SETTLE_FRACTION, si_tolerances)

# the outcome classes of one run
TRACKING = "tracking"
LOST = "lost"
DIVERGED = "diverged"
FAILED = "failed"
OUTCOMES = (TRACKING, LOST, DIVERGED, FAILED)
"""The values of a run's ``outcome``: ``tracking`` (completed, and the tracking error within
the tolerances after the first 10 % of the horizon), ``lost`` (completed, not tracking),
``diverged`` (stopped at the envelope), ``failed`` (``solver_failed`` or ``error``)."""

TRANSFERS = ("both_track", "hazard", "conservative", "neither", "failed")
"""The values of a pair's ``transfer``: S tracking and F tracking, S only (the design looked
fine on S and fails on F), F only, neither, and a failed run in the pair."""
VERDICTS = ("transfers", "transfers_differs", "transfers_unchecked", "hazard", "conservative",
            "fails_on_both", "failed_run")
"""The values of a pair's headline ``verdict``: ``both_track`` splits by ``adequate`` (true:
``transfers``, false: ``transfers_differs``, null: ``transfers_unchecked``); the other
transfer classes map one to one (``neither`` -> ``fails_on_both``, ``failed`` ->
``failed_run``)."""

ZERO_DYNAMICS_TIMES = 48
"""Fewest evenly spaced times of a run over which the zero-dynamics growth is integrated."""

def tracking_figures(cols: Mapping[str, np.ndarray], *, t_end: float, tol_theta: float,
                     tol_pitch: float) -> dict[str, float]:
    """The tracking error of one run in tolerance units, after the initial transient.

    The error is ``r(t) = max(|e_theta| / tol_theta, |e_pitch| / tol_pitch)`` over the
    samples with ``t >= t_0 + 0.1 (t_end - t_0)`` (:data:`TRACKING_SETTLE_FRACTION`).

    Parameters
    ----------
    cols : mapping of str to ndarray, shape (n,)
        ``t`` [s], ``e_theta``, ``e_pitch`` [rad] (the samples the run reached).
    t_end : float
        The planned horizon [s].
    tol_theta, tol_pitch : float
        Tolerances [rad].

    Returns
    -------
    dict
        ``track_error`` (max of r [-]), ``rms_error`` (its RMS [-]) and ``t_lost`` (the first
        time r > 1 [s], NaN if never), all NaN without a sample in the window.
    """
    t = np.asarray(cols["t"], dtype=float)
    nan = {"track_error": math.nan, "rms_error": math.nan, "t_lost": math.nan}
    if len(t) < MIN_SAMPLES:
        return nan
    late = t >= t[0] + TRACKING_SETTLE_FRACTION * (t_end - t[0])
    if not late.any():
        return nan
    r = np.maximum(np.abs(np.asarray(cols["e_theta"], dtype=float)[late]) / tol_theta,
                   np.abs(np.asarray(cols["e_pitch"], dtype=float)[late]) / tol_pitch)
    over = np.flatnonzero(~(r <= 1.0))  # NaN counts as lost
    return {"track_error": float(np.max(r)), "rms_error": float(np.sqrt(np.mean(r * r))),
            "t_lost": float(t[late][over[0]]) if len(over) else math.nan}


def run_outcome(status: str, track_error: float) -> str:
    """The outcome class of one run (:data:`OUTCOMES`) from its status and ``track_error``."""
    if status == "completed":
        return TRACKING if track_error <= 1.0 else LOST
    return DIVERGED if status == "diverged" else FAILED


def limit_figures(cols: Mapping[str, np.ndarray], *, dm_max: float, dP_max: float) -> dict[str, float]:
    """When the limits first act and how close the controls came to them.

    Parameters
    ----------
    cols : mapping of str to ndarray
        ``t`` [s], ``dm``, ``dP`` [rad], ``dm_limited``, ``dP_limited`` (flags; ``dP_limited``
        covers the nozzle's position and rate limits).
    dm_max, dP_max : float
        The stabilizer and nozzle position limits [rad].

    Returns
    -------
    dict
        ``t_first_limit`` [s] (NaN if no limit acted), ``nozzle_margin`` =
        ``min 1 - |dP| / dP_max`` and ``stabilizer_margin`` = ``min 1 - |dm| / dm_max`` [-]
        (0 at the limit); NaN without samples.
    """
    t = np.asarray(cols["t"], dtype=float)
    if not len(t):
        return {"t_first_limit": math.nan, "nozzle_margin": math.nan, "stabilizer_margin": math.nan}
    limited = np.flatnonzero(np.asarray(cols["dm_limited"], dtype=bool)
                             | np.asarray(cols["dP_limited"], dtype=bool))
    return {"t_first_limit": float(t[limited[0]]) if len(limited) else math.nan,
            "nozzle_margin": float(np.min(1.0 - np.abs(np.asarray(cols["dP"], dtype=float)) / dP_max)),
            "stabilizer_margin": float(np.min(1.0 - np.abs(np.asarray(cols["dm"], dtype=float)) / dm_max))}


def zero_dynamics_figures(times: np.ndarray, lam: np.ndarray, valid: np.ndarray, *,
                          t_end: float) -> dict[str, float]:
    """Growth of a speed error over a run from its zero-dynamics eigenvalues.

    Parameters
    ----------
    times : ndarray (n,)
        Increasing times [s], at least :data:`ZERO_DYNAMICS_TIMES` over the horizon.
    lam : ndarray (n,)
        lambda_zd at those times [1/s] (NaN where undefined).
    valid : ndarray of bool (n,)
        The run reached the time, phi was feasible and no limit was active.
    t_end : float
        The planned horizon [s].

    Returns
    -------
    dict
        ``zero_dynamics_growth`` = ``exp(integral of lambda_zd)`` [-] by the trapezoid rule over
        the intervals whose both ends are valid with a finite lambda_zd (NaN without such an
        interval), and ``zero_dynamics_coverage``, the share of the horizon those intervals
        cover [-].
    """
    times = np.asarray(times, dtype=float)
    lam = np.asarray(lam, dtype=float)
    ok = np.asarray(valid, dtype=bool) & np.isfinite(lam)
    both = ok[:-1] & ok[1:]
    if not both.any():
        return {"zero_dynamics_growth": math.nan, "zero_dynamics_coverage": 0.0}
    dt = np.diff(times)
    integral = float(np.sum((0.5 * (lam[:-1] + lam[1:]) * dt)[both]))
    return {"zero_dynamics_growth": math.exp(min(integral, 700.0)),
            "zero_dynamics_coverage": float(np.sum(dt[both]) / t_end) if t_end > 0 else math.nan}


def run_figures(cols: Mapping[str, np.ndarray], *, status: str, t_end: float,
                tolerances: Mapping[str, float] | None = None, dm_max: float = math.nan,
                dP_max: float = math.nan, spectrum: Any = None,
                zero_dynamics: Mapping[str, float] | None = None) -> dict[str, Any]:
    """Every v3 figure of one run (:data:`RUN_FIGURES`).

    Parameters
    ----------
    cols : mapping of str to ndarray
        The run's trajectory columns: ``t`` [s], ``e_theta``, ``e_pitch`` [rad], and for the
        margins ``dm``, ``dP`` [rad], ``dm_limited``, ``dP_limited``.
    status : str
        The run's status.
    t_end : float
        The planned horizon [s].
    tolerances : mapping, optional
        Overrides of the default tolerances (user units).
    dm_max, dP_max : float, optional
        Position limits [rad]; without them (or the control columns) the margins are NaN.
    spectrum : RunSpectrum, optional
        The run's canonical spectrum: ``fold_margin`` is the min of its ``fold`` (F_alpha at
        phi [1/s]) and ``zero_dynamics_max`` the max of its ``zero_dynamics`` [1/s], both over
        its valid times (NaN without one).
    zero_dynamics : mapping, optional
        ``zero_dynamics_growth`` and ``zero_dynamics_coverage`` (:func:`zero_dynamics_figures`).
    """
    tol = si_tolerances(tolerances)
    out: dict[str, Any] = dict(tracking_figures(cols, t_end=t_end, tol_theta=tol["theta"],
                                                tol_pitch=tol["pitch"]))
    out = {"outcome": run_outcome(status, out["track_error"]), **out}
    if all(k in cols for k in ("dm", "dP", "dm_limited", "dP_limited")):
        out.update(limit_figures(cols, dm_max=dm_max, dP_max=dP_max))
    else:
        out.update(t_first_limit=math.nan, nozzle_margin=math.nan, stabilizer_margin=math.nan)
    out["fold_margin"] = out["zero_dynamics_max"] = math.nan
    if spectrum is not None and spectrum.valid.any():
        fold = spectrum.fold[spectrum.valid]
        out["fold_margin"] = float(np.min(fold)) if np.isfinite(fold).any() else math.nan
        if spectrum.zero_dynamics is not None:
            lam = spectrum.zero_dynamics[spectrum.valid]
            lam = lam[np.isfinite(lam)]
            out["zero_dynamics_max"] = float(np.max(lam)) if len(lam) else math.nan
    zd = zero_dynamics or {}
    out["zero_dynamics_growth"] = float(zd.get("zero_dynamics_growth", math.nan))
    out["zero_dynamics_coverage"] = float(zd.get("zero_dynamics_coverage", math.nan))
    return {name: out[name] for name in RUN_FIGURES}


def transfer_class(outcome_s: str, outcome_f: str) -> str:
    """The pair's ``transfer`` (:data:`TRANSFERS`) from the two runs' outcomes."""
    if FAILED in (outcome_s, outcome_f):
        return "failed"
    s, f = outcome_s == TRACKING, outcome_f == TRACKING
    return {(True, True): "both_track", (True, False): "hazard", (False, True): "conservative",
            (False, False): "neither"}[(s, f)]


def verdict_class(transfer: str, adequate: bool | None) -> str:
    """The pair's headline ``verdict`` (:data:`VERDICTS`) from its transfer and ``adequate``
    (None: unknown)."""
    if transfer == "both_track":
        return "transfers_unchecked" if adequate is None else ("transfers" if adequate
                                                               else "transfers_differs")
    return {"hazard": "hazard", "conservative": "conservative", "neither": "fails_on_both",
            "failed": "failed_run"}[transfer]


def performance_ratio(rms_s: float, rms_f: float) -> float:
    """``rms_error_full / rms_error_simplified`` [-]; NaN (null) when S's is 0 or not finite."""
    if not (math.isfinite(rms_s) and rms_s != 0.0) or not math.isfinite(rms_f):
        return math.nan
    return float(rms_f / rms_s)
