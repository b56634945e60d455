"""Topological equivalence T1-T5: outcome class, attractor, canonical signature, attractivity, overshoots."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from numba import njit

from clfstudy.sim._numba_cache import KERNEL_OPTIONS  # kernel cache keyed by code version; before any @njit
from clfstudy.trajectory import MODELS

from .common import (CANONICAL_SPAN, CANONICAL_TIMES, ETA, FINAL_WINDOW_FRACTION, MIN_EVIDENCE, MIN_SAMPLES,
                     NOT_TRACKING, OVERSHOOT_FRACTION, OVERSHOOT_REFERENCE_FLOOR, OVERSHOOT_SLACK,
                     TRACKING, TRACKING_SETTLE_FRACTION, V_BOUND, V_FLOOR, check_status, run_columns,
                     is_within, si_tolerances)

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
    ok = is_within(np.max(np.abs(cols["e_theta"][late])), tol_theta) and is_within(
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
        ``T1_pass``: the same class (:func:`tracking_outcome`) and the same status (both
        completed, or both stopped with the same status).  The runs' own classes are the
        pair's ``outcome_simplified`` / ``outcome_full`` (:mod:`.outcome`).
    """
    tol = si_tolerances(tolerances)
    check_status(status_s, MODELS[0])
    check_status(status_f, MODELS[1])
    cs = run_columns(traj_s, ("e_theta", "e_pitch"), MODELS[0])
    cf = run_columns(traj_f, ("e_theta", "e_pitch"), MODELS[1])
    times = [c["t"] for c in (cs, cf) if len(c["t"])]
    t_start = min(t[0] for t in times) if times else 0.0
    t_end = max(t[-1] for t in times) if times else 0.0
    kw = dict(t_start=t_start, t_end=t_end, tol_theta=tol["theta"], tol_pitch=tol["pitch"])
    out_s = tracking_outcome(cs, status=status_s, **kw)
    out_f = tracking_outcome(cf, status=status_f, **kw)
    return {"T1_pass": bool(out_s == out_f and status_s == status_f)}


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
    vs, ds = lyapunov_figures(run_columns(traj_s, ("e_theta", "e_pitch"), MODELS[0]), **kw)
    vf, df = lyapunov_figures(run_columns(traj_f, ("e_theta", "e_pitch"), MODELS[1]), **kw)
    finite = math.isfinite(vs) and math.isfinite(vf)
    return {
        "T2_V_final_simplified": vs,
        "T2_V_final_full": vf,
        "T2_decay_simplified": ds,
        "T2_decay_full": df,
        "T2_pass": bool(finite and ((vs <= V_BOUND) == (vf <= V_BOUND))),
    }


def canonical_times(t_end: float, *, n: int = CANONICAL_TIMES) -> np.ndarray:
    """The planned times of the canonical spectrum (T3, T4, internal dynamics).

    Parameters
    ----------
    t_end : float
        Planned horizon [s], > 0.
    n : int, optional
        Number of times, at least :data:`CANONICAL_TIMES` (the spec's minimum).

    Returns
    -------
    ndarray, shape (n,)
        Evenly spaced over ``[0.05 t_end, 0.95 t_end]`` (:data:`CANONICAL_SPAN`) [s], away
        from the initial transient and the end of the run.  The pipeline takes the output
        sample nearest to each.
    """
    if not (isinstance(t_end, (int, float, np.number)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a finite positive time in s, got {t_end!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < CANONICAL_TIMES:
        raise ValueError(f"n must be an integer >= {CANONICAL_TIMES} (spec: T3), got {n!r}")
    return np.linspace(CANONICAL_SPAN[0] * t_end, CANONICAL_SPAN[1] * t_end, int(n))


@dataclass(frozen=True)
class RunSpectrum:
    """One run's canonical spectrum at the planned times (:func:`canonical_times`).

    Attributes
    ----------
    times : ndarray (n,)
        The times [s] (output samples); the same for both runs of a pair.
    eigenvalues : ndarray of complex (n, 4)
        Eigenvalues of J_e [1/s] sorted by real part; NaN rows where not valid.
    fold : ndarray (n,)
        F_alpha, the derivative of the residual of (5) in alpha at phi [1/s] (0 at the fold,
        where phi ceases to exist); NaN where not valid.
    valid : ndarray of bool (n,)
        Reached by the run, phi feasible and no limit active.
    zero_dynamics : ndarray (n,), optional
        The zero-dynamics eigenvalue of the speed, lambda_zd [1/s]
        (:func:`clfstudy.sim.zerodyn.zero_dynamics_at`); NaN where undefined.
    """

    times: np.ndarray
    eigenvalues: np.ndarray
    fold: np.ndarray
    valid: np.ndarray
    zero_dynamics: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.times)
        shapes = {"eigenvalues": (np.shape(self.eigenvalues), (n, 4)),
                  "fold": (np.shape(self.fold), (n,)),
                  "valid": (np.shape(self.valid), (n,))}
        if self.zero_dynamics is not None:
            shapes["zero_dynamics"] = (np.shape(self.zero_dynamics), (n,))
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"RunSpectrum.{name} must have shape {want} for {n} times, got {got}")


def signature_counts(eigenvalues: np.ndarray, *, eta: float = ETA) -> np.ndarray:
    """Counts of eigenvalues by the sign of their real part, per time.

    Parameters
    ----------
    eigenvalues : ndarray of complex (n_times, k)
        Spectra [1/s].
    eta : float, optional
        Dead band [1/s].

    Returns
    -------
    ndarray of int, shape (n_times, 3)
        ``(n_stable, n_centre, n_unstable)`` with ``Re < -eta``, ``|Re| <= eta``,
        ``Re > eta``; a row of -1 where a spectrum is not finite.
    """
    lam = np.asarray(eigenvalues)
    if lam.ndim != 2:
        raise ValueError(f"eigenvalues must have shape (n_times, k), got {lam.shape}")
    re = lam.real
    counts = np.stack([(re < -eta).sum(axis=1), (np.abs(re) <= eta).sum(axis=1),
                       (re > eta).sum(axis=1)], axis=1)
    counts[~np.isfinite(lam).all(axis=1)] = -1
    return counts


def t3_signature(spectrum_s: RunSpectrum | None, spectrum_f: RunSpectrum | None, *,
                 eta: float = ETA) -> dict:
    """T3, the same canonical signature at every time valid in both runs.

    Parameters
    ----------
    spectrum_s, spectrum_f : RunSpectrum or None
        The two runs' spectra at the same planned times; None when a run produced none
        (an ``error`` run): then nothing is compared.
    eta : float, optional
        Dead band of :func:`signature_counts` [1/s].

    Returns
    -------
    dict
        ``T3_times`` (list of the compared times [s]); ``T3_eig_re_simplified``,
        ``T3_eig_im_simplified``, ``T3_eig_re_full``, ``T3_eig_im_full`` (per compared time
        a list of the four eigenvalues' real or imaginary parts, sorted by real part
        [1/s]); ``T3_shift`` (max over compared times of ``max_i |lambda_F,i - lambda_S,i|``
        [1/s]); ``T3_margin_simplified``, ``T3_margin_full`` (min over compared times of
        ``min_i |Re lambda_i|`` [1/s]); ``T3_n_times`` (compared), ``T3_excluded`` (planned
        times not valid in one of the runs); ``T3_pass``: equal counts at each compared time,
        null (unknown) with fewer than :data:`MIN_EVIDENCE` compared times.  The figures are
        NaN without a compared time.
    """
    if spectrum_s is not None and spectrum_f is not None:
        if not np.array_equal(spectrum_s.times, spectrum_f.times):
            raise ValueError("the two spectra are not at the same times; evaluate both runs at "
                             "canonical_times(t_end) of the case")
        both = spectrum_s.valid & spectrum_f.valid
        planned = len(spectrum_s.times)
    else:
        both = np.zeros(0, dtype=bool)
        planned = len((spectrum_s or spectrum_f).times) if (spectrum_s or spectrum_f) else 0
    out: dict = {"T3_times": [], "T3_eig_re_simplified": [], "T3_eig_im_simplified": [],
                 "T3_eig_re_full": [], "T3_eig_im_full": [], "T3_shift": math.nan,
                 "T3_margin_simplified": math.nan, "T3_margin_full": math.nan}
    n = int(both.sum())
    ok = False
    if n:
        ls, lf = spectrum_s.eigenvalues[both], spectrum_f.eigenvalues[both]
        out["T3_times"] = spectrum_s.times[both].tolist()
        for model, lam in ((MODELS[0], ls), (MODELS[1], lf)):
            out[f"T3_eig_re_{model}"] = lam.real.tolist()
            out[f"T3_eig_im_{model}"] = lam.imag.tolist()
            out[f"T3_margin_{model}"] = float(np.min(np.abs(lam.real)))
        out["T3_shift"] = float(np.max(np.abs(lf - ls)))
        ok = bool(np.array_equal(signature_counts(ls, eta=eta), signature_counts(lf, eta=eta)))
    out["T3_n_times"] = n
    out["T3_excluded"] = int(planned - n)
    out["T3_pass"] = ok if n >= MIN_EVIDENCE else None
    return out


def _max_over_valid(values: np.ndarray, valid: np.ndarray) -> float:
    return float(np.max(values[valid])) if valid.any() else math.nan


def t4_attractivity(spectrum_s: RunSpectrum | None, spectrum_f: RunSpectrum | None) -> dict:
    """T4, the same attractivity of the cascade.

    Returns
    -------
    dict
        ``T4_max_re_simplified``, ``T4_max_re_full``: the largest real part of J_e's
        eigenvalues over the valid times of that run [1/s] (NaN without a valid time);
        ``T4_pass`` when both are finite and both < 0 or both >= 0; null (unknown) when
        fewer than :data:`MIN_EVIDENCE` times are valid in both runs.
    """
    out: dict = {}
    for model, spec in ((MODELS[0], spectrum_s), (MODELS[1], spectrum_f)):
        out[f"T4_max_re_{model}"] = (math.nan if spec is None else
                                     _max_over_valid(spec.eigenvalues.real.max(axis=1), spec.valid))
    s, f = out[f"T4_max_re_{MODELS[0]}"], out[f"T4_max_re_{MODELS[1]}"]
    compared = (int((spectrum_s.valid & spectrum_f.valid).sum())
                if spectrum_s is not None and spectrum_f is not None else 0)
    out["T4_pass"] = (bool(math.isfinite(s) and math.isfinite(f) and (s < 0.0) == (f < 0.0))
                      if compared >= MIN_EVIDENCE else None)
    return out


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
    return int(_count_overshoots(np.ascontiguousarray(e), threshold))


@njit(**KERNEL_OPTIONS)
def _count_overshoots(e, threshold):
    # A segment starts at the first sample of each new sign (zeros keep the previous sign) and
    # runs to the next start; its extreme |e| over all its samples is the overshoot.
    count = 0
    sign = 0
    started = False
    extreme = 0.0
    for k in range(e.shape[0]):
        x = e[k]
        if x != 0.0:
            s = 1 if x > 0.0 else -1
            if sign != 0 and s != sign:
                if started and extreme > threshold:
                    count += 1
                started = True
                extreme = 0.0
            sign = s
        if started:
            extreme = max(extreme, abs(x))
    if started and extreme > threshold:
        count += 1
    return count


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
        run_columns(traj_s, ("e_theta", "e_pitch"), MODELS[0]),
        run_columns(traj_f, ("e_theta", "e_pitch"), MODELS[1]),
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
