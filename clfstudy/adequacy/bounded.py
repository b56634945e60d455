"""Bounded differences B1-B4: the tolerance box, weighted RMS, Theil's U, the Frechet distance."""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from clfstudy._numba_cache import KERNEL_OPTIONS  # kernel cache keyed by code version; before any @njit

from .common import (ALL_CHANNELS, B1_LIMIT, B2_LIMIT, B3_LIMIT, B4_LIMIT, MIN_SAMPLES, _B3_SUFFIXES,
                     _common_prefix, _ok, _verdict_channels, si_tolerances)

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


@njit(**KERNEL_OPTIONS)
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
