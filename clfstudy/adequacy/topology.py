"""Topological equivalence T1-T5: outcome class, attractor, local stability, FTLE sign, overshoots."""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from clfstudy.trajectory import MODELS

from .common import (ETA, FINAL_WINDOW_FRACTION, JACOBIAN_SPAN, JACOBIAN_TIMES, MIN_JACOBIAN_TIMES,
                     MIN_SAMPLES, NOT_TRACKING, OVERSHOOT_FRACTION, OVERSHOOT_REFERENCE_FLOOR,
                     OVERSHOOT_SLACK, REDUCED_STATE, TRACKING, TRACKING_SETTLE_FRACTION, V_BOUND,
                     V_FLOOR, _check_status, _columns, _ok, si_tolerances)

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
