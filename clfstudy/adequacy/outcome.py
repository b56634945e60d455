"""Per-run outcomes and margins, and each pair's transfer class and headline verdict (spec v3)."""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .common import (MIN_SAMPLES, PERFORMANCE_FLOOR, RUN_FIGURES,
                     TRACKING_SETTLE_FRACTION, si_tolerances)

# the outcome classes of one run
TRACKING = "tracking"
LOST = "lost"
DEPARTED = "departed"
FAILED = "failed"
OUTCOMES = (TRACKING, LOST, DEPARTED, FAILED)
"""The values of a run's ``outcome``: ``tracking`` (completed, and the tracking error within
the tolerances after the first 10 % of the horizon), ``lost`` (completed, not tracking),
``departed`` (stopped at the envelope), ``failed`` (``solver_failed`` or ``error``)."""

TRANSFERS = ("both_track", "unconservative", "conservative", "neither", "failed")
"""The values of a pair's ``transfer``: S tracking and F tracking, S only (the design looked
fine on S and fails on F), F only, neither, and a failed run in the pair."""
VERDICTS = ("transfers", "transfers_differs", "transfers_unchecked", "unconservative", "conservative",
            "fails_on_both", "failed_run")
"""The values of a pair's headline ``verdict``: ``both_track`` splits by ``adequate`` (true:
``transfers``, false: ``transfers_differs``, null: ``transfers_unchecked``); the other
transfer classes map one to one (``neither`` -> ``fails_on_both``, ``failed`` ->
``failed_run``)."""

SEVERITY_ORDER = ("failed_run", "unconservative", "fails_on_both", "conservative", "transfers_differs",
                  "transfers_unchecked", "transfers")
"""The verdicts from the worst to the best: the one order of every table, count and page (within
``unconservative`` and every other class, the larger F ``track_error`` first)."""


def verdict_counts(verdicts: Any) -> dict[str, int]:
    """Pairs per verdict class (an iterable of ``verdict`` values), in :data:`SEVERITY_ORDER`,
    zeros included; a value outside :data:`VERDICTS` (none is written) is counted after them."""
    out = dict.fromkeys(SEVERITY_ORDER, 0)
    for v in verdicts:
        if v is not None and not (isinstance(v, float) and math.isnan(v)):
            out[str(v)] = out.get(str(v), 0) + 1
    return out


def format_verdict_counts(counts: Mapping[str, int]) -> str:
    """``"unconservative 2, transfers 8"``: the non-zero classes in severity order ("no pairs")."""
    return ", ".join(f"{k} {n}" for k, n in counts.items() if n) or "no pairs"


ZERO_DYNAMICS_TIMES = 48
"""Fewest evenly spaced times of a run over which the zero-dynamics growth is integrated."""
ZERO_DYNAMICS_COVERAGE = 0.9
"""The growth is reported only where its integral covers at least this share of the horizon [-]
(over lost runs v3's integral covered 30-72 % and was not comparable across cases)."""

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
    return DEPARTED if status == "departed" else FAILED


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
    """Growth of a speed error over the horizon from the zero-dynamics eigenvalues.

    Parameters
    ----------
    times : ndarray (n,)
        Increasing times [s], at least :data:`ZERO_DYNAMICS_TIMES` over the horizon.
    lam : ndarray (n,)
        lambda_zd at those times [1/s] (NaN where undefined), along the manifold's own speed
        (:func:`clfstudy.sim.zerodyn.manifold_zero_dynamics`).
    valid : ndarray of bool (n,)
        Where lambda_zd counts (the manifold exists there).
    t_end : float
        The planned horizon [s].

    Returns
    -------
    dict
        ``zero_dynamics_growth`` = ``exp(integral of lambda_zd)`` [-] by the trapezoid rule over
        the intervals whose both ends are valid with a finite lambda_zd, and
        ``zero_dynamics_coverage``, the share of the horizon those intervals cover [-]; the
        growth is NaN (null) where the coverage is below :data:`ZERO_DYNAMICS_COVERAGE`.
    """
    times = np.asarray(times, dtype=float)
    lam = np.asarray(lam, dtype=float)
    ok = np.asarray(valid, dtype=bool) & np.isfinite(lam)
    both = ok[:-1] & ok[1:]
    if not both.any():
        return {"zero_dynamics_growth": math.nan, "zero_dynamics_coverage": 0.0}
    dt = np.diff(times)
    integral = float(np.sum((0.5 * (lam[:-1] + lam[1:]) * dt)[both]))
    coverage = float(np.sum(dt[both]) / t_end) if t_end > 0 else math.nan
    growth = math.exp(min(integral, 700.0)) if coverage >= ZERO_DYNAMICS_COVERAGE else math.nan
    return {"zero_dynamics_growth": growth, "zero_dynamics_coverage": coverage}


def severity_figures(cols: Mapping[str, np.ndarray], *, status: str,
                     t_final: float | None = None) -> dict[str, float]:
    """How bad a run's end is: when it departed and how much height it lost.

    Parameters
    ----------
    cols : mapping of str to ndarray
        ``t`` [s] and ``h`` [m] (the samples the run reached).
    status : str
        The run's status.
    t_final : float, optional
        The time the integration reached [s] (for a departed run the located envelope
        crossing); default the last sample's time.

    Returns
    -------
    dict
        ``t_departed`` [s] (``t_final`` for a ``departed`` run, else NaN) and ``height_loss``
        = ``h(0) - min h`` [m] over the samples (NaN without ``h`` or samples).
    """
    t = np.asarray(cols.get("t", ()), dtype=float)
    h = np.asarray(cols["h"], dtype=float) if "h" in cols else np.empty(0)
    if t_final is None or not math.isfinite(t_final):
        t_final = float(t[-1]) if len(t) else math.nan
    finite = h[np.isfinite(h)]
    return {"t_departed": float(t_final) if status == DEPARTED else math.nan,
            "height_loss": float(h[0] - finite.min()) if len(h) and math.isfinite(h[0]) and len(finite)
            else math.nan}


def run_figures(cols: Mapping[str, np.ndarray], *, status: str, t_end: float,
                tolerances: Mapping[str, float] | None = None, dm_max: float = math.nan,
                dP_max: float = math.nan, spectrum: Any = None,
                zero_dynamics: Mapping[str, float] | None = None,
                t_final: float | None = None) -> dict[str, Any]:
    """Every v3/v4 figure of one run (:data:`RUN_FIGURES`).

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
    t_final : float, optional
        The time the integration reached [s] (:func:`severity_figures`).
    """
    tol = si_tolerances(tolerances)
    out: dict[str, Any] = dict(tracking_figures(cols, t_end=t_end, tol_theta=tol["theta"],
                                                tol_pitch=tol["pitch"]))
    out = {"outcome": run_outcome(status, out["track_error"]), **out}
    out.update(severity_figures(cols, status=status, t_final=t_final))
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
    return {(True, True): "both_track", (True, False): "unconservative", (False, True): "conservative",
            (False, False): "neither"}[(s, f)]


def verdict_class(transfer: str, adequate: bool | None) -> str:
    """The pair's headline ``verdict`` (:data:`VERDICTS`) from its transfer and ``adequate``
    (None: unknown)."""
    if transfer == "both_track":
        return "transfers_unchecked" if adequate is None else ("transfers" if adequate
                                                               else "transfers_differs")
    return {"unconservative": "unconservative", "conservative": "conservative", "neither": "fails_on_both",
            "failed": "failed_run"}[transfer]


def performance_ratio(rms_s: float, rms_f: float) -> float:
    """``rms_error_full / max(rms_error_simplified, PERFORMANCE_FLOOR)`` [-]; NaN (null) when
    either is not finite.  The floor keeps a simplified run that tracks to round-off from making
    the ratio astronomical (it reached 8e9 without it)."""
    if not (math.isfinite(rms_s) and math.isfinite(rms_f)):
        return math.nan
    return float(rms_f / max(rms_s, PERFORMANCE_FLOOR))
