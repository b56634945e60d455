"""Topological equivalence T1-T5 (outcome, actuator limits, closed-loop signature and growth, overshoots)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from clfstudy.sim._numba_cache import KERNEL_OPTIONS  # kernel cache keyed by code version; before any @njit
from clfstudy.trajectory import MODELS

from .common import (CANONICAL_SPAN, CANONICAL_TIMES, ETA, LIMIT_NAMES, LIMIT_TIME_FRACTION, MIN_EVIDENCE,
                     MIN_SAMPLES, NOT_TRACKING, ON_REFERENCE, OVERSHOOT_FRACTION, OVERSHOOT_REFERENCE_FLOOR,
                     OVERSHOOT_SLACK, T4_ABSOLUTE, T4_RELATIVE, TRACKING, TRACKING_SETTLE_FRACTION,
                     check_status, run_columns, is_within, si_tolerances)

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


def first_limit(cols: Mapping[str, np.ndarray]) -> tuple[str | None, float]:
    """Which actuator limit one run reaches first, and when.

    Parameters
    ----------
    cols : mapping of str to ndarray, shape (n,)
        ``t`` [s] and the flags ``dm_limited``, ``dP_limited`` (either nozzle limit) and
        ``dP_pos_limited`` (the nozzle held at its position limit).

    Returns
    -------
    name : str or None
        ``dm``, ``dP`` (the nozzle's position) or ``dP_rate`` (its rate alone) at the first
        sample where a limit is active (ties in the order of :data:`LIMIT_NAMES`); None when
        no limit acted.
    t : float
        That sample's time [s]; NaN when no limit acted.
    """
    dm = np.asarray(cols["dm_limited"], dtype=bool)
    pos = np.asarray(cols["dP_pos_limited"], dtype=bool)
    rate = np.asarray(cols["dP_limited"], dtype=bool) & ~pos
    flags = np.stack([dm, pos, rate]) if len(dm) else np.zeros((3, 0), dtype=bool)
    hit = np.flatnonzero(flags.any(axis=0))
    if not len(hit):
        return None, math.nan
    k = int(hit[0])
    return LIMIT_NAMES[int(np.flatnonzero(flags[:, k])[0])], float(np.asarray(cols["t"], dtype=float)[k])


def t2_limits(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    t_end: float | None = None,
) -> dict[str, Any]:
    """T2, the same actuator-limit history (:func:`first_limit` of each run on its own samples).

    Passes when neither run reaches a limit, or both do, the same limit first, at times that
    differ by at most :data:`LIMIT_TIME_FRACTION` of the horizon.

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray
        With ``t`` [s], ``dm_limited``, ``dP_limited``, ``dP_pos_limited``.
    t_end : float, optional
        The planned horizon [s]; default the last time of the longer run.

    Returns
    -------
    dict
        ``T2_first_limit_simplified``, ``T2_first_limit_full`` (``dm``, ``dP``, ``dP_rate`` or
        None), ``T2_t_first_limit_simplified``, ``T2_t_first_limit_full`` [s] (NaN without a
        limit; the pair's ``t_first_limit_<model>`` columns) and ``T2_pass``.
    """
    names = ("dm_limited", "dP_limited", "dP_pos_limited")
    runs = (run_columns(traj_s, names, MODELS[0]), run_columns(traj_f, names, MODELS[1]))
    if t_end is None:
        t_end = max([float(c["t"][-1]) for c in runs if len(c["t"])], default=0.0)
    (ls, ts), (lf, tf) = (first_limit(c) for c in runs)
    if ls is None and lf is None:
        ok = True
    else:
        ok = bool(ls == lf and abs(tf - ts) <= LIMIT_TIME_FRACTION * t_end)
    return {"T2_first_limit_simplified": ls, "T2_first_limit_full": lf,
            "T2_t_first_limit_simplified": ts, "T2_t_first_limit_full": tf, "T2_pass": ok}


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


@dataclass(frozen=True)
class LoopSpectrum:
    """One run's frozen closed-loop spectrum at the candidate times (:func:`canonical_times`).

    Attributes
    ----------
    times : ndarray (n,)
        The times [s] (output samples); the same for both runs of a pair.
    eigenvalues : ndarray of complex (n, 6)
        Eigenvalues of ``A_cl`` over the six states [1/s] sorted by real part (then imaginary
        part); NaN rows where the time is not valid (not reached, a limit active or phi
        infeasible).
    """

    times: np.ndarray
    eigenvalues: np.ndarray

    def __post_init__(self):
        n = len(self.times)
        if np.ndim(self.eigenvalues) != 2 or np.shape(self.eigenvalues)[0] != n:
            raise ValueError(f"LoopSpectrum.eigenvalues must have shape (n, k) for {n} times, "
                             f"got {np.shape(self.eigenvalues)}")

    @property
    def valid(self) -> np.ndarray:
        """The times with a finite spectrum, bool (n,)."""
        return np.isfinite(np.asarray(self.eigenvalues)).all(axis=1)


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


def _compared(spec_s, spec_f, what: str) -> tuple[np.ndarray, int]:
    """The times valid in both spectra (bool mask) and the number of candidate times."""
    if spec_s is not None and spec_f is not None:
        if not np.array_equal(spec_s.times, spec_f.times):
            raise ValueError(f"the two {what} are not at the same times; evaluate both runs at "
                             "canonical_times(t_end) of the case")
        return spec_s.valid & spec_f.valid, len(spec_s.times)
    one = spec_s if spec_s is not None else spec_f
    return np.zeros(0, dtype=bool), (len(one.times) if one is not None else 0)


def _spectrum_lists(prefix: str, spec_s, spec_f, both: np.ndarray) -> dict:
    """``<prefix>_times``, ``<prefix>_eig_re/im_<model>``, ``<prefix>_shift`` and
    ``<prefix>_margin_<model>`` over the compared times (empty lists / NaN without one)."""
    out: dict = {f"{prefix}_times": [], f"{prefix}_shift": math.nan}
    for model in MODELS:
        out.update({f"{prefix}_eig_re_{model}": [], f"{prefix}_eig_im_{model}": [],
                    f"{prefix}_margin_{model}": math.nan})
    if both.any():
        ls, lf = np.asarray(spec_s.eigenvalues)[both], np.asarray(spec_f.eigenvalues)[both]
        out[f"{prefix}_times"] = np.asarray(spec_s.times)[both].tolist()
        for model, lam in ((MODELS[0], ls), (MODELS[1], lf)):
            out[f"{prefix}_eig_re_{model}"] = lam.real.tolist()
            out[f"{prefix}_eig_im_{model}"] = lam.imag.tolist()
            out[f"{prefix}_margin_{model}"] = float(np.min(np.abs(lam.real)))
        out[f"{prefix}_shift"] = float(np.max(np.abs(lf - ls)))
    return out


def t3_signature(loop_s: LoopSpectrum | None, loop_f: LoopSpectrum | None, *,
                 eta: float = ETA) -> dict:
    """T3, the same closed-loop signature at every candidate time valid in both runs.

    Parameters
    ----------
    loop_s, loop_f : LoopSpectrum or None
        The two runs' spectra of ``A_cl`` at the same candidate times; None when a run
        produced none (an ``error`` run): then nothing is compared.
    eta : float, optional
        Dead band of :func:`signature_counts` [1/s] (:data:`ETA`).

    Returns
    -------
    dict
        ``T3_times`` (list of the compared times [s]); ``T3_eig_re_simplified``,
        ``T3_eig_im_simplified``, ``T3_eig_re_full``, ``T3_eig_im_full`` (per compared time
        a list of the eigenvalues' real or imaginary parts, sorted by real part [1/s]);
        ``T3_shift`` (max over compared times of ``max_i |lambda_F,i - lambda_S,i|`` [1/s]);
        ``T3_margin_simplified``, ``T3_margin_full`` (min over compared times of
        ``min_i |Re lambda_i|`` [1/s]); ``T3_n_times`` (compared), ``T3_excluded`` (candidate
        times not valid in one of the runs); ``T3_pass``: equal counts at each compared time,
        null (unknown) with fewer than :data:`MIN_EVIDENCE` compared times.
    """
    both, planned = _compared(loop_s, loop_f, "closed-loop spectra")
    out = _spectrum_lists("T3", loop_s, loop_f, both)
    n = int(both.sum())
    ok = bool(n and np.array_equal(signature_counts(np.asarray(loop_s.eigenvalues)[both], eta=eta),
                                   signature_counts(np.asarray(loop_f.eigenvalues)[both], eta=eta)))
    out["T3_n_times"] = n
    out["T3_excluded"] = int(planned - n)
    out["T3_pass"] = ok if n >= MIN_EVIDENCE else None
    return out


def t4_growth(loop_s: LoopSpectrum | None, loop_f: LoopSpectrum | None) -> dict:
    """T4, the same unstable growth: the largest real part of ``A_cl`` at each compared time.

    Returns
    -------
    dict
        ``T4_max_re_simplified``, ``T4_max_re_full``: max over the compared times of the
        largest real part [1/s] (NaN without a compared time); ``T4_shift``: max over the
        compared times of ``|lambda_max,F - lambda_max,S|`` [1/s]; ``T4_pass`` when
        ``T4_shift <= T4_RELATIVE * max |lambda_max,S| + T4_ABSOLUTE``, null (unknown) with
        fewer than :data:`MIN_EVIDENCE` compared times.
    """
    both, _ = _compared(loop_s, loop_f, "closed-loop spectra")
    out: dict = {f"T4_max_re_{m}": math.nan for m in MODELS}
    out["T4_shift"] = math.nan
    n = int(both.sum())
    ok = False
    if n:
        top_s = np.asarray(loop_s.eigenvalues)[both].real.max(axis=1)
        top_f = np.asarray(loop_f.eigenvalues)[both].real.max(axis=1)
        out[f"T4_max_re_{MODELS[0]}"] = float(top_s.max())
        out[f"T4_max_re_{MODELS[1]}"] = float(top_f.max())
        shift = float(np.max(np.abs(top_f - top_s)))
        out["T4_shift"] = shift
        ok = bool(shift <= T4_RELATIVE * float(np.max(np.abs(top_s))) + T4_ABSOLUTE)
    out["T4_pass"] = ok if n >= MIN_EVIDENCE else None
    return out


def canonical_figures(spectrum_s: RunSpectrum | None, spectrum_f: RunSpectrum | None) -> dict:
    """The canonical (J_e) spectrum of the two runs: a diagnostic outside the verdict.

    Next to the fold of (5) the map x -> e is singular and J_e is no spectrum of any motion;
    its figures are reported, named ``canonical_*``, and judged by no check.

    Returns
    -------
    dict
        ``canonical_times``, ``canonical_eig_re_<model>``, ``canonical_eig_im_<model>``,
        ``canonical_shift``, ``canonical_margin_<model>`` over the times valid in both runs,
        as :func:`t3_signature`'s (four eigenvalues per time); ``canonical_max_re_<model>``,
        the largest real part of J_e over that run's own valid times [1/s] (NaN without one),
        and ``canonical_n_times`` (times valid in both).
    """
    both, _ = _compared(spectrum_s, spectrum_f, "canonical spectra")
    out = _spectrum_lists("canonical", spectrum_s, spectrum_f, both)
    for model, spec in ((MODELS[0], spectrum_s), (MODELS[1], spectrum_f)):
        out[f"canonical_max_re_{model}"] = (math.nan if spec is None else _max_over_valid(
            np.asarray(spec.eigenvalues).real.max(axis=1), spec.valid))
    out["canonical_n_times"] = int(both.sum())
    return out


def _max_over_valid(values: np.ndarray, valid: np.ndarray) -> float:
    return float(np.max(values[valid])) if valid.any() else math.nan


def significant_overshoots(e: np.ndarray, *, tolerance: float) -> int:
    """Number of significant overshoots of one tracking error.

    After each sign change of ``e`` (a zero crossing between two consecutive nonzero
    samples; exact zeros are skipped), the extreme ``|e|`` up to the next crossing (or the
    end) is an overshoot; it is significant when it exceeds ``OVERSHOOT_FRACTION * r``
    with the reference ``r = max(|e[0]|, OVERSHOOT_REFERENCE_FLOOR * tolerance)`` (5 % of
    max(|e0|, 0.1 tol)).  The floor keeps a zero initial error from making every numerical
    wiggle significant.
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
) -> dict[str, Any]:
    """T5, the same number of significant overshoots in e_theta and e_pitch, within one.

    Each run is counted on its own samples (:func:`significant_overshoots`).  When both runs
    start within ``OVERSHOOT_REFERENCE_FLOOR`` tolerance of the reference on both channels
    (``|e0| < 0.1 tol``), there is no initial error whose overshoots could be compared: T5
    compares nothing and passes, with the reason :data:`ON_REFERENCE`.

    Returns
    -------
    dict
        ``T5_overshoots_simplified``, ``T5_overshoots_full`` (int): the sum of the two
        channels' counts; ``T5_pass`` when, channel by channel, the counts of S and F
        differ by at most :data:`OVERSHOOT_SLACK` (or the runs start on the reference);
        ``T5_reason``: :data:`ON_REFERENCE` or "".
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
    on_reference = all(len(c["t"]) and abs(c[f"e_{ch}"][0]) < OVERSHOOT_REFERENCE_FLOOR * tol[ch]
                       for c in cols for ch in ("theta", "pitch"))
    ok = on_reference or all(abs(counts[0][ch] - counts[1][ch]) <= OVERSHOOT_SLACK
                             for ch in ("theta", "pitch"))
    return {
        "T5_overshoots_simplified": int(sum(counts[0].values())),
        "T5_overshoots_full": int(sum(counts[1].values())),
        "T5_pass": bool(ok),
        "T5_reason": ON_REFERENCE if on_reference else "",
    }
