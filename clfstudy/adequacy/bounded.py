"""Bounded differences B1-B5: the tolerance box, weighted RMS, Theil's U, the Frechet distance, the margin.

B1, B2 and B3 of every channel come from one compiled pass over the two runs
(:func:`channel_figures`); B4 from an exact discrete Frechet distance that visits only
the cells a coupling no worse than a known one can use (:func:`discrete_frechet`).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from clfstudy.sim._numba_cache import KERNEL_OPTIONS  # kernel cache keyed by code version; before any @njit

from .common import (ALL_CHANNELS, B1_LIMIT, B2_LIMIT, B3_LIMIT, B4_LIMIT, B5_LIMIT, MIN_SAMPLES, B3_SUFFIXES,
                     common_prefix, is_within, verdict_channels, si_tolerances)


@njit(**KERNEL_OPTIONS)
def _channel_stats(S, F, tol, floor, out):
    # Per channel c: out[c] = (max|D|/tol, mean (D/tol)^2, U, bias, variance, covariance)
    # with D = F - S; Theil's figures on the deviations from the initial values.
    n_ch, n = S.shape
    for c in range(n_ch):
        s0, f0 = S[c, 0], F[c, 0]
        big = 0.0
        sq = 0.0
        nan = False
        sum_s = sum_f = sum_ss = sum_ff = sum_sf = sum_dd = 0.0
        for k in range(n):
            d = F[c, k] - S[c, k]
            if math.isnan(d):
                nan = True
            big = max(big, abs(d))
            sq += d * d
            ds = S[c, k] - s0
            df = F[c, k] - f0
            sum_s += ds
            sum_f += df
            sum_ss += ds * ds
            sum_ff += df * df
            sum_sf += ds * df
            dd = df - ds
            sum_dd += dd * dd
        if nan:
            for i in range(6):
                out[c, i] = math.nan
            continue
        out[c, 0] = big / tol[c]
        out[c, 1] = sq / n / (tol[c] * tol[c])
        mse = sum_dd / n
        if mse == 0.0:
            out[c, 2] = out[c, 3] = out[c, 4] = out[c, 5] = 0.0
            continue
        m_s, m_f = sum_s / n, sum_f / n
        var_s = max(sum_ss / n - m_s * m_s, 0.0)
        var_f = max(sum_ff / n - m_f * m_f, 0.0)
        sd_s, sd_f = math.sqrt(var_s), math.sqrt(var_f)
        cov = sum_sf / n - m_s * m_f
        out[c, 2] = math.sqrt(mse) / max(math.sqrt(sum_ss / n) + math.sqrt(sum_ff / n), floor[c])
        out[c, 3] = (m_f - m_s) ** 2 / mse
        out[c, 4] = (sd_f - sd_s) ** 2 / mse
        out[c, 5] = 2.0 * (sd_f * sd_s - cov) / mse


def channel_figures(traj_s: Mapping[str, np.ndarray], traj_f: Mapping[str, np.ndarray], *,
                    tolerances: Mapping[str, float] | None = None) -> tuple[dict, int]:
    """B1 ratio, mean squared scaled difference and Theil's figures of every channel, in one pass.

    Parameters
    ----------
    traj_s, traj_f : mapping of str to ndarray
        With ``t`` and every channel of :data:`ALL_CHANNELS` (SI, radians); compared on the
        common prefix.
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).

    Returns
    -------
    figures : dict of str to ndarray (6,)
        Channel -> ``(B1, mean (Delta/tol)^2, U, bias, variance, covariance)``; NaN where the
        channel has a NaN sample or there are fewer than :data:`MIN_SAMPLES` samples.
    n : int
        Number of common samples.
    """
    tol = si_tolerances(tolerances)
    cs, cf, n = common_prefix(traj_s, traj_f, ALL_CHANNELS)
    if n < MIN_SAMPLES:
        return {ch: np.full(6, math.nan) for ch in ALL_CHANNELS}, n
    S = np.stack([cs[ch] for ch in ALL_CHANNELS])
    F = np.stack([cf[ch] for ch in ALL_CHANNELS])
    scale = np.array([tol[ch] for ch in ALL_CHANNELS])
    out = np.empty((len(ALL_CHANNELS), 6))
    _channel_stats(S, F, scale, scale, out)
    return {ch: out[i] for i, ch in enumerate(ALL_CHANNELS)}, n


def bounded_figures(traj_s: Mapping[str, np.ndarray], traj_f: Mapping[str, np.ndarray], *,
                    tolerances: Mapping[str, float] | None = None,
                    channels: Sequence[str] | None = None) -> dict[str, float | bool]:
    """B1, B2 and B3 with their pass flags, and each channel's own flags, from one pass.

    Returns
    -------
    dict
        The keys of :func:`b1_tolerance_box`, :func:`b2_weighted_rms` and :func:`b3_theil`,
        plus ``B1_<ch>_pass`` (``B1_<ch> <= 1``) and ``B3_<ch>_pass`` (``B3_<ch> <= 0.25``)
        for every channel of :data:`ALL_CHANNELS`.
    """
    verdict = verdict_channels(channels)
    figs, n = channel_figures(traj_s, traj_f, tolerances=tolerances)
    out: dict[str, float | bool] = {}
    for ch in ALL_CHANNELS:
        out[f"B1_{ch}"] = float(figs[ch][0])
    out["B1"] = float(np.max([out[f"B1_{ch}"] for ch in verdict]))  # NaN propagates
    out["B1_pass"] = is_within(out["B1"], B1_LIMIT)
    j = math.sqrt(float(np.mean([figs[ch][1] for ch in verdict])))
    out["B2"] = j
    out["B2_pass"] = is_within(j, B2_LIMIT)
    for ch in ALL_CHANNELS:
        for suffix, value in zip(B3_SUFFIXES, figs[ch][2:]):
            out[f"B3_{ch}{suffix}"] = float(value)
    out["B3_pass"] = all(is_within(out[f"B3_{ch}"], B3_LIMIT) for ch in verdict)
    for ch in ALL_CHANNELS:
        out[f"B1_{ch}_pass"] = is_within(out[f"B1_{ch}"], B1_LIMIT)
        out[f"B3_{ch}_pass"] = is_within(out[f"B3_{ch}"], B3_LIMIT)
    return out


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
    row = bounded_figures(traj_s, traj_f, tolerances=tolerances, channels=channels)
    return {k: row[k] for k in (*(f"B1_{ch}" for ch in ALL_CHANNELS), "B1", "B1_pass")}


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
    row = bounded_figures(traj_s, traj_f, tolerances=tolerances, channels=channels)
    return {"B2": row["B2"], "B2_pass": row["B2_pass"]}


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

    Computed in the same compiled pass as B1 and B2 (:func:`channel_figures`), from the
    sums of the deviations and their products.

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
    S = np.ascontiguousarray(y_s, dtype=float).reshape(1, -1)
    F = np.ascontiguousarray(y_f, dtype=float).reshape(1, -1)
    out = np.empty((1, 6))
    _channel_stats(S, F, np.ones(1), np.array([float(floor)]), out)
    return float(out[0, 2]), float(out[0, 3]), float(out[0, 4]), float(out[0, 5])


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
    row = bounded_figures(traj_s, traj_f, tolerances=tolerances, channels=channels)
    keys = [f"B3_{ch}{suffix}" for ch in ALL_CHANNELS for suffix in B3_SUFFIXES]
    return {**{k: row[k] for k in keys}, "B3_pass": row["B3_pass"]}


@njit(**KERNEL_OPTIONS)
def _dist2(p, q, i, j):
    # squared distance: the recursion only compares and takes max / min, so it runs on
    # squares and takes one square root at the end
    acc = 0.0
    for k in range(p.shape[1]):
        diff = p[i, k] - q[j, k]
        acc += diff * diff
    return acc


FRECHET_BAND = 8
"""Half-width [samples] of the band around the diagonal in which a first, cheap pass of the
Frechet recursion finds a coupling; its value bounds the exact pass (:func:`discrete_frechet`)."""
FRECHET_PRUNED_FRACTION = 0.6
"""The pruned pass gives up after visiting this fraction of the cells and the full recursion
runs instead: its tight loop costs about 0.6 of the pruned one's per cell, so past this
fraction the full recursion is the cheaper (the worst case costs 1.6 full recursions)."""


@njit(**KERNEL_OPTIONS)
def _diagonal_coupling(p, q):
    # The value of the monotone coupling (floor(k (n-1)/(L-1)), floor(k (m-1)/(L-1))), k < L.
    n, m = p.shape[0], q.shape[0]
    L = max(n, m)
    value = 0.0
    for k in range(L):
        i = (k * (n - 1)) // (L - 1) if L > 1 else 0
        j = (k * (m - 1)) // (L - 1) if L > 1 else 0
        value = max(value, _dist2(p, q, i, j))
    return value


@njit(**KERNEL_OPTIONS)
def _frechet_full(p, q):
    """The recursion over every cell (squared distances), in a tight loop without bookkeeping."""
    n, m = p.shape[0], q.shape[0]
    prev = np.empty(m)
    cur = np.empty(m)
    acc = 0.0
    for j in range(m):
        acc = max(acc, _dist2(p, q, 0, j))
        prev[j] = acc
    for i in range(1, n):
        cur[0] = max(prev[0], _dist2(p, q, i, 0))
        for j in range(1, m):
            d = _dist2(p, q, i, j)
            b = min(prev[j], prev[j - 1], cur[j - 1])
            cur[j] = d if d > b else b
        prev, cur = cur, prev
    return prev[m - 1]


@njit(**KERNEL_OPTIONS)
def _frechet_pruned(p, q, bound, band, max_visited):
    """The Frechet recursion over the cells with ``d <= bound`` (and within ``band``, if >= 0).

    ``c[i, j] = max(d_ij, min(c[i-1, j], c[i-1, j-1], c[i, j-1]))`` runs row by row over the
    kept cells reachable from (0, 0) only: those of row i start at the first reachable cell
    of row i-1 and end at the last cell reachable from it.  With ``band < 0`` and ``bound``
    at least the distance, the result is exact (an optimal coupling has no cell above dF);
    with a band it is the best coupling inside the band, an upper bound of dF.  Returns
    ``(value, cells visited)``; the value is inf when (n-1, m-1) is not reachable, NaN when
    more than ``max_visited`` cells would be visited (then the full recursion is cheaper).
    """
    n, m = p.shape[0], q.shape[0]
    span = max(n, m) - 1
    inf = math.inf
    # rows shifted by one (index j + 1 holds column j; index 0 is a left border at inf);
    # outside the cells a row computed, a row holds inf
    prev = np.full(m + 1, inf)
    cur = np.full(m + 1, inf)
    prev[0] = 0.0  # row 0: the cell (0, 0) starts the coupling
    visited = 0
    lo_prev, hi_prev, end_prev = 0, -1, 0  # row -1 "reaches" column 0 only (prev[0])
    cur_lo, cur_hi = 1, 0  # the span of cur holding values (from two rows ago): none
    for i in range(n):
        for j in range(cur_lo, cur_hi + 1):  # clear what row i-2 left in this array
            cur[j + 1] = inf
        start = lo_prev
        lo, hi = -1, -1
        j = start
        while j < m and (j <= hi_prev + 1 or cur[j] < inf):
            visited += 1
            if visited > max_visited:
                return math.nan, visited
            best = min(prev[j + 1], prev[j], cur[j])
            d = _dist2(p, q, i, j)
            value = d if d > best else best
            if d > bound or (band >= 0 and abs(i * (m - 1) - j * (n - 1)) > band * span):
                value = inf
            cur[j + 1] = value
            if value < inf:
                if lo < 0:
                    lo = j
                hi = j
            j += 1
        if lo < 0:
            return inf, visited
        if i == 0:
            prev[0] = inf
        prev, cur = cur, prev
        cur_lo, cur_hi = lo_prev, end_prev if i > 0 else -1
        lo_prev, hi_prev, end_prev = lo, hi, j - 1
    return prev[m], visited


@njit(**KERNEL_OPTIONS)
def frechet(p, q, band, max_fraction):
    bound = _diagonal_coupling(p, q)
    cells = p.shape[0] * q.shape[0]
    banded, visited = _frechet_pruned(p, q, bound, band, cells)
    bound = min(bound, banded)
    value, pruned = _frechet_pruned(p, q, bound, -1, max_fraction * cells)
    if math.isnan(value):  # most cells are within the bound: no pruning pays
        return math.sqrt(_frechet_full(p, q)), visited + pruned + cells
    return math.sqrt(value), visited + pruned


def discrete_frechet(p: np.ndarray, q: np.ndarray) -> float:
    """Discrete Frechet distance between two polylines (Eiter and Mannila, 1994).

    Exact.  The coupling recursion ``c[i, j] = max(d(p_i, q_j), min(c[i-1, j], c[i-1, j-1],
    c[i, j-1]))`` is evaluated in a compiled loop over the cells that can lie on an optimal
    coupling only.  The value ``U`` of any coupling bounds the distance (``dF <= U``), and
    every cell of an optimal coupling has ``d(p_i, q_j) <= dF <= U``; so the cells with
    ``d > U`` are dropped without changing the result, and the recursion visits only the
    kept cells reachable from ``(0, 0)``.  ``U`` is the better of the diagonal coupling and
    the best coupling within :data:`FRECHET_BAND` samples of the diagonal (a first, cheap
    pass).  For two runs that stay close this is a few percent of the ``n m`` cells (the
    nominal pair at CY_dm = 0.3: 6 %); for runs far apart most cells are within ``U``, and
    past :data:`FRECHET_PRUNED_FRACTION` of them the plain recursion over all cells runs.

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
    if len(p) == 0 or len(q) == 0 or not (np.isfinite(p).all() and np.isfinite(q).all()):
        return math.nan
    return float(frechet(p, q, FRECHET_BAND, FRECHET_PRUNED_FRACTION)[0])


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
    cs, cf, n = common_prefix(traj_s, traj_f, ("theta", "pitch"))
    if n < MIN_SAMPLES:
        dist = math.nan
    else:
        scale = np.array([tol["theta"], tol["pitch"]])
        dist = discrete_frechet(
            np.column_stack([cs["theta"], cs["pitch"]]) / scale,
            np.column_stack([cf["theta"], cf["pitch"]]) / scale,
        )
    return {"B4": dist, "B4_pass": is_within(dist, B4_LIMIT)}


def b5_margin(track_error_s: float, track_error_f: float) -> dict[str, float | bool]:
    """B5, the same margin to the tolerance: ``|track_error_full - track_error_simplified|``.

    Two runs at 0.97 and 0.21 of the tolerance both track, but S did not predict F's margin.

    Parameters
    ----------
    track_error_s, track_error_f : float
        The runs' ``track_error`` (max tracking error after the first 10 % of the horizon, in
        tolerance units) [-].

    Returns
    -------
    dict
        ``B5`` [-] (NaN when either is not finite) and ``B5_pass`` (``B5 <= 0.5``).
    """
    diff = abs(float(track_error_f) - float(track_error_s))
    return {"B5": diff, "B5_pass": is_within(diff, B5_LIMIT)}
