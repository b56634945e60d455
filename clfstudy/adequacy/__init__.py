"""Model-adequacy metrics: the simplified run S against the full run F of one case.

Every function here is pure: it takes trajectories (mappings of column name to a
1-D array on the common output grid ``t_k = k * dt_out``, the ``columns`` of a
:class:`clfstudy.trajectory.RunResult`), run statuses, and each run's canonical
spectrum (:class:`RunSpectrum`, computed by :mod:`clfstudy.sim.canonical`), and returns
flat dicts of plain scalars (and, for T3, lists).  :func:`compare_pair` joins all checks into one row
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

The checks live in :mod:`.bounded` (B1-B4) and :mod:`.topology` (T1-T5); each run's
outcome and margins and each pair's transfer and verdict in :mod:`.outcome`; the
registries, units, tolerances and option validation in :mod:`.common`.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from clfstudy.trajectory import MODELS

from .bounded import (b1_tolerance_box, b2_weighted_rms, b3_theil, b4_frechet, bounded_figures,
                      channel_figures, discrete_frechet, theil_decomposition)
from .common import (ALL_CHANNELS, B1_LIMIT, B2_LIMIT, B3_LIMIT, B4_LIMIT, CANONICAL_SPAN,
                     CANONICAL_TIMES, CHECK_DESCRIPTIONS, CHECKS, DEFAULT_CHANNELS, DEFAULT_TOLERANCES,
                     ETA, FINAL_WINDOW_FRACTION, INTERNAL_CHANNELS, MIN_EVIDENCE, MIN_SAMPLES,
                     NO_VALID_TIME, NOT_TRACKING, NULLABLE_FLAGS, ONSET_TIMES, PAIR_UNITS,
                     RUN_FIGURE_UNITS, RUN_FIGURES, OVERSHOOT_FRACTION, OVERSHOOT_REFERENCE_FLOOR,
                     OVERSHOOT_SLACK, PAIR_COLUMNS, T3_LIST_COLUMNS, TRACKING, TRACKING_SETTLE_FRACTION, V_BOUND, V_FLOOR,
                     check_status, run_columns, too_few_times, verdict_channels, si_tolerances)
from .outcome import (DIVERGED, FAILED, LOST, OUTCOMES, TRANSFERS, VERDICTS, ZERO_DYNAMICS_TIMES,
                      limit_figures, performance_ratio, run_figures, run_outcome, tracking_figures,
                      transfer_class, verdict_class, zero_dynamics_figures)
from .topology import (RunSpectrum, canonical_times, lyapunov_figures, signature_counts,
                       significant_overshoots, t1_outcome, t2_attractor, t3_signature, t4_attractivity,
                       t5_overshoots, tracking_outcome)

__all__ = [
    "ALL_CHANNELS", "B1_LIMIT", "B2_LIMIT", "B3_LIMIT", "B4_LIMIT", "CANONICAL_SPAN", "CANONICAL_TIMES",
    "CHECK_DESCRIPTIONS", "CHECKS", "DEFAULT_CHANNELS", "DEFAULT_TOLERANCES", "ETA",
    "FINAL_WINDOW_FRACTION", "INTERNAL_CHANNELS", "MIN_EVIDENCE", "MIN_SAMPLES", "NO_VALID_TIME",
    "NOT_TRACKING", "NULLABLE_FLAGS", "PAIR_UNITS", "RUN_FIGURE_UNITS", "RUN_FIGURES", "OUTCOMES",
    "TRANSFERS", "VERDICTS", "ZERO_DYNAMICS_TIMES", "LOST", "DIVERGED", "FAILED", "limit_figures",
    "performance_ratio", "run_figures", "run_outcome", "too_few_times", "tracking_figures",
    "transfer_class", "verdict_class", "zero_dynamics_figures",
    "ONSET_TIMES", "OVERSHOOT_FRACTION", "OVERSHOOT_REFERENCE_FLOOR", "OVERSHOOT_SLACK", "PAIR_COLUMNS",
    "RunSpectrum", "T3_LIST_COLUMNS", "TRACKING", "TRACKING_SETTLE_FRACTION", "V_BOUND", "V_FLOOR",
    "b1_tolerance_box", "b2_weighted_rms", "b3_theil", "b4_frechet", "bounded_figures",
    "canonical_times", "channel_figures", "compare_pair", "discrete_frechet", "lyapunov_figures",
    "si_tolerances", "signature_counts", "significant_overshoots", "t1_outcome", "t2_attractor",
    "t3_signature", "t4_attractivity", "t5_overshoots", "theil_decomposition", "tracking_outcome",
]


# --------------------------------------------------------------------------- #
# The pair
# --------------------------------------------------------------------------- #
def _reason(status_s: str, status_f: str, message_s: str, message_f: str, n_common: int,
            t3_compared: int) -> str:
    parts = []
    for model, status, message in ((MODELS[0], status_s, message_s), (MODELS[1], status_f, message_f)):
        if status != "completed":
            parts.append(f"{model}: {status}" + (f" ({message.strip()})" if message.strip() else ""))
    if not parts and n_common < MIN_SAMPLES:
        parts.append(f"fewer than {MIN_SAMPLES} common samples")
    if t3_compared < MIN_EVIDENCE:
        parts.append(too_few_times(t3_compared))
    return "; ".join(parts)


def _all(values) -> bool | None:
    """Kleene's conjunction: False if any is False, else None (unknown) if any is None, else True."""
    values = list(values)
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


def compare_pair(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    status_s: str,
    status_f: str,
    message_s: str = "",
    message_f: str = "",
    spectrum_s: RunSpectrum | None = None,
    spectrum_f: RunSpectrum | None = None,
    tolerances: Mapping[str, float] | None = None,
    channels: Sequence[str] | None = None,
    figures_s: Mapping[str, Any] | None = None,
    figures_f: Mapping[str, Any] | None = None,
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
    spectrum_s, spectrum_f : RunSpectrum, optional
        Each run's canonical spectrum at the same planned times (T3, T4, internal
        dynamics; None fails T3 and T4).
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).
    channels : sequence of str, optional
        Verdict channels of B1-B3 (default :data:`DEFAULT_CHANNELS`).
    figures_s, figures_f : mapping, optional
        Each run's v3 figures (:func:`run_figures`, keys :data:`RUN_FIGURES`), mirrored as
        ``<figure>_simplified`` / ``<figure>_full``; by default computed here from the
        trajectories and spectra, with the horizon the last time of the longer run (and NaN
        margins unless the trajectories hold the control columns).

    Returns
    -------
    dict
        Keys :data:`PAIR_COLUMNS`, values plain ``float``, ``int``, ``bool`` or ``str``, and
        lists of floats for :data:`T3_LIST_COLUMNS`.  ``reason`` is empty when both runs
        completed and T3 compared a time, otherwise e.g.
        ``"full: diverged (v < 10 m/s at t=12.3 s)"`` or ``"T3/T4: too few valid times (3)"``.
        The B-metrics are computed on the common prefix even for failed runs (they stay
        informative), but
        ``bounded = B1 and B2 and B3``, ``equivalent = T1 and ... and T5`` and
        ``adequate = bounded and equivalent`` are False unless both runs completed.
        ``T3_pass`` / ``T4_pass`` are None (unknown) with fewer than :data:`MIN_EVIDENCE`
        compared times; the conjunctions are then Kleene's (False if any check is False,
        else None), so ``equivalent`` and ``adequate`` may be None.  ``transfer``,
        ``verdict`` and ``performance_ratio`` follow :mod:`.outcome`.
        With fewer than :data:`MIN_SAMPLES` samples in either run every pass flag is False.
        B4 is reported with its flag but does not enter ``bounded``; nor do the per-channel
        flags ``B1_<ch>_pass``, ``B3_<ch>_pass`` of channels outside the verdict channels.
    """
    check_status(status_s, MODELS[0])
    check_status(status_f, MODELS[1])
    verdict = verdict_channels(channels)
    si_tolerances(tolerances)  # validate once, before any work

    # each check reads its columns from these float arrays (converted and checked once)
    needed = ALL_CHANNELS + ("e_theta", "e_pitch")
    raw_s, raw_f = traj_s, traj_f
    traj_s, traj_f = run_columns(traj_s, needed, MODELS[0]), run_columns(traj_f, needed, MODELS[1])
    traj_of = {MODELS[0]: traj_s, MODELS[1]: traj_f}
    row: dict[str, Any] = {}
    row.update(bounded_figures(traj_s, traj_f, tolerances=tolerances, channels=verdict))
    row.update(b4_frechet(traj_s, traj_f, tolerances=tolerances))
    row.update(t1_outcome(traj_s, traj_f, status_s=status_s, status_f=status_f, tolerances=tolerances))
    row.update(t2_attractor(traj_s, traj_f, tolerances=tolerances))
    row.update(t3_signature(spectrum_s, spectrum_f))
    row.update(t4_attractivity(spectrum_s, spectrum_f))
    row.update(t5_overshoots(traj_s, traj_f, tolerances=tolerances))

    n_s, n_f = len(np.asarray(traj_s["t"])), len(np.asarray(traj_f["t"]))
    enough = min(n_s, n_f) >= MIN_SAMPLES
    for flag in [f"{c}_pass" for c in CHECKS] + [f"B{k}_{ch}_pass" for k in (1, 3) for ch in ALL_CHANNELS]:
        row[flag] = None if (row[flag] is None and enough) else bool(row[flag] and enough)
    both_completed = status_s == "completed" and status_f == "completed"
    row["status_simplified"] = status_s
    row["status_full"] = status_f
    row["reason"] = _reason(status_s, status_f, message_s, message_f, min(n_s, n_f), row["T3_n_times"])
    row["bounded"] = bool(both_completed and row["B1_pass"] and row["B2_pass"] and row["B3_pass"])
    row["equivalent"] = _all([both_completed] + [row[f"T{k}_pass"] for k in range(1, 6)])
    row["adequate"] = _all([row["bounded"], row["equivalent"]])

    t_end = max([float(c["t"][-1]) for c in (traj_s, traj_f) if len(c["t"])], default=0.0)
    for model, figures, raw, status, spectrum in ((MODELS[0], figures_s, raw_s, status_s, spectrum_s),
                                                  (MODELS[1], figures_f, raw_f, status_f, spectrum_f)):
        if figures is None:
            cols = dict(raw) if all(k in raw for k in ("dm_limited", "dP_limited")) else traj_of[model]
            figures = run_figures(cols, status=status, t_end=t_end, tolerances=tolerances,
                                  spectrum=spectrum)
        for name in RUN_FIGURES:
            row[f"{name}_{model}"] = figures[name]
    row["transfer"] = transfer_class(row[f"outcome_{MODELS[0]}"], row[f"outcome_{MODELS[1]}"])
    row["verdict"] = verdict_class(row["transfer"], row["adequate"])
    row["performance_ratio"] = performance_ratio(row[f"rms_error_{MODELS[0]}"], row[f"rms_error_{MODELS[1]}"])
    return {name: row[name] for name in PAIR_COLUMNS}
