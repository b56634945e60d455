"""Model-adequacy metrics: the simplified run S against the full run F of one case.

Every function here is pure: it takes trajectories (mappings of column name to a
1-D array on the common output grid ``t_k = k * dt_out``, the ``columns`` of a
:class:`clfstudy.trajectory.RunResult`), run statuses, each run's frozen closed-loop
spectrum (:class:`LoopSpectrum`, the eigenvalues of A_cl from :mod:`clfstudy.sim.linear`) and
its canonical spectrum (:class:`RunSpectrum`, a diagnostic from :mod:`clfstudy.sim.canonical`),
and returns flat dicts of plain scalars (and lists of the spectra).  :func:`compare_pair`
joins every check of the registry :data:`CHECK_TABLE` (each computed by its function in
:data:`CHECK_FUNCTIONS`) into one row of ``pairs.parquet`` (keys :data:`PAIR_COLUMNS`).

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

The checks live in :mod:`.bounded` (B1-B5) and :mod:`.topology` (T1-T5); each run's
outcome and margins and each pair's transfer and verdict in :mod:`.outcome`; the
registries, units, tolerances and option validation in :mod:`.common`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from clfstudy.trajectory import MODELS

from .bounded import (b1_tolerance_box, b2_weighted_rms, b3_theil, b4_frechet, b5_margin, bounded_figures,
                      channel_figures, discrete_frechet, theil_decomposition)
from .common import (ALL_CHANNELS, B1_LIMIT, B2_LIMIT, B3_LIMIT, B4_LIMIT, B5_LIMIT, CANONICAL_ETA,
                     CANONICAL_LIST_COLUMNS, CANONICAL_SPAN, CANONICAL_TIMES, CHECK_DESCRIPTIONS, CHECK_GROUPS,
                     CHECK_TABLE, CHECKS, DEFAULT_CHANNELS, DEFAULT_TOLERANCES, ETA, INTERNAL_CHANNELS,
                     LIMIT_NAMES, LIMIT_TIME_FRACTION, LIST_COLUMNS, MIN_EVIDENCE, MIN_SAMPLES, NEAR_FOLD,
                     NO_VALID_TIME, NOT_TRACKING, NULLABLE_FLAGS, ON_REFERENCE, ONSET_TIMES, OVERSHOOT_FRACTION,
                     OVERSHOOT_REFERENCE_FLOOR, OVERSHOOT_SLACK, PAIR_COLUMNS, PAIR_UNITS, PERFORMANCE_FLOOR,
                     RUN_FIGURE_UNITS, RUN_FIGURES, T3_LIST_COLUMNS, T4_ABSOLUTE, T4_RELATIVE, TRACKING,
                     TRACKING_SETTLE_FRACTION, Check, check_status, checks_of, run_columns, si_tolerances,
                     too_few_times, verdict_channels)
from .outcome import (DEPARTED, FAILED, LOST, OUTCOMES, SEVERITY_ORDER, TRANSFERS, VERDICTS,
                      ZERO_DYNAMICS_COVERAGE, ZERO_DYNAMICS_TIMES, format_verdict_counts, limit_figures,
                      performance_ratio, run_figures, run_outcome, severity_figures, tracking_figures,
                      transfer_class, verdict_class, verdict_counts, zero_dynamics_figures)
from .topology import (LoopSpectrum, RunSpectrum, canonical_figures, canonical_times, first_limit,
                       signature_counts, significant_overshoots, t1_outcome, t2_limits, t3_signature, t4_growth,
                       t5_overshoots, tracking_outcome)

__all__ = [
    "ALL_CHANNELS", "B1_LIMIT", "B2_LIMIT", "B3_LIMIT", "B4_LIMIT", "B5_LIMIT", "CANONICAL_ETA",
    "CANONICAL_LIST_COLUMNS", "CANONICAL_SPAN", "CANONICAL_TIMES", "CHECK_DESCRIPTIONS", "CHECK_FUNCTIONS",
    "CHECK_GROUPS", "CHECK_TABLE", "CHECKS", "DEFAULT_CHANNELS", "DEFAULT_TOLERANCES", "ETA",
    "INTERNAL_CHANNELS", "LIMIT_NAMES", "LIMIT_TIME_FRACTION", "LIST_COLUMNS", "MIN_EVIDENCE", "MIN_SAMPLES",
    "NEAR_FOLD", "NO_VALID_TIME", "NOT_TRACKING", "NULLABLE_FLAGS", "ON_REFERENCE", "PAIR_UNITS",
    "PERFORMANCE_FLOOR", "RUN_FIGURE_UNITS", "RUN_FIGURES", "OUTCOMES", "TRANSFERS", "VERDICTS",
    "SEVERITY_ORDER", "verdict_counts", "format_verdict_counts", "severity_figures",
    "ZERO_DYNAMICS_COVERAGE", "ZERO_DYNAMICS_TIMES", "LOST", "DEPARTED", "FAILED", "Check", "PairInputs",
    "checks_of", "limit_figures", "performance_ratio", "run_figures", "run_outcome", "too_few_times",
    "tracking_figures", "transfer_class", "verdict_class", "zero_dynamics_figures",
    "ONSET_TIMES", "OVERSHOOT_FRACTION", "OVERSHOOT_REFERENCE_FLOOR", "OVERSHOOT_SLACK", "PAIR_COLUMNS",
    "LoopSpectrum", "RunSpectrum", "T3_LIST_COLUMNS", "T4_ABSOLUTE", "T4_RELATIVE", "TRACKING",
    "TRACKING_SETTLE_FRACTION", "b1_tolerance_box", "b2_weighted_rms", "b3_theil", "b4_frechet", "b5_margin",
    "bounded_figures", "canonical_figures", "canonical_times", "channel_figures", "compare_pair",
    "discrete_frechet", "first_limit", "si_tolerances", "signature_counts", "significant_overshoots",
    "t1_outcome", "t2_limits", "t3_signature", "t4_growth", "t5_overshoots", "theil_decomposition",
    "tracking_outcome",
]


# --------------------------------------------------------------------------- #
# The pair
# --------------------------------------------------------------------------- #
def _reason(status_s: str, status_f: str, message_s: str, message_f: str, n_common: int,
            t3_compared: int, t5_reason: str) -> str:
    parts = []
    for model, status, message in ((MODELS[0], status_s, message_s), (MODELS[1], status_f, message_f)):
        if status != "completed":
            parts.append(f"{model}: {status}" + (f" ({message.strip()})" if message.strip() else ""))
    if not parts and n_common < MIN_SAMPLES:
        parts.append(f"fewer than {MIN_SAMPLES} common samples")
    if t3_compared < MIN_EVIDENCE:
        parts.append(too_few_times(t3_compared))
    if t5_reason:
        parts.append(t5_reason)
    return "; ".join(parts)


def _all(values) -> bool | None:
    """Kleene's conjunction: False if any is False, else None (unknown) if any is None, else True."""
    values = list(values)
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


@dataclass
class PairInputs:
    """What the checks of one pair read (:data:`CHECK_FUNCTIONS`): both runs and their figures."""

    traj_s: Mapping[str, np.ndarray]
    """The simplified run's columns (float arrays on the output grid, :func:`run_columns`)."""
    traj_f: Mapping[str, np.ndarray]
    """The full run's columns."""
    status_s: str
    status_f: str
    figures_s: Mapping[str, Any]
    """The simplified run's figures (:data:`RUN_FIGURES`)."""
    figures_f: Mapping[str, Any]
    loop_s: LoopSpectrum | None
    """The closed-loop spectra at the candidate times (T3, T4)."""
    loop_f: LoopSpectrum | None
    t_end: float
    """The horizon [s]: the last time of the longer run."""
    tolerances: Mapping[str, float] | None
    channels: tuple[str, ...]
    _bounded: dict | None = field(default=None, init=False, repr=False)

    def bounded(self) -> dict:
        """B1-B3 of every channel, from one pass (:func:`bounded_figures`), computed once."""
        if self._bounded is None:
            self._bounded = bounded_figures(self.traj_s, self.traj_f, tolerances=self.tolerances,
                                            channels=self.channels)
        return self._bounded


def _pick(row: dict, prefix: str) -> dict:
    return {k: v for k, v in row.items() if k == prefix or k.startswith(prefix + "_")}


CHECK_FUNCTIONS: dict[str, Callable[[PairInputs], dict]] = {
    "B1": lambda d: _pick(d.bounded(), "B1"),
    "B2": lambda d: _pick(d.bounded(), "B2"),
    "B3": lambda d: _pick(d.bounded(), "B3"),
    "B4": lambda d: b4_frechet(d.traj_s, d.traj_f, tolerances=d.tolerances),
    "B5": lambda d: b5_margin(d.figures_s["track_error"], d.figures_f["track_error"]),
    "T1": lambda d: t1_outcome(d.traj_s, d.traj_f, status_s=d.status_s, status_f=d.status_f,
                               tolerances=d.tolerances),
    "T2": lambda d: t2_limits(d.traj_s, d.traj_f, t_end=d.t_end),
    "T3": lambda d: t3_signature(d.loop_s, d.loop_f),
    "T4": lambda d: t4_growth(d.loop_s, d.loop_f),
    "T5": lambda d: t5_overshoots(d.traj_s, d.traj_f, tolerances=d.tolerances),
}
"""Each check of :data:`CHECK_TABLE` -> its function of the pair's inputs, returning its figures
and its ``<check>_pass`` flag (True, False, or None for unknown)."""


def compare_pair(
    traj_s: Mapping[str, np.ndarray],
    traj_f: Mapping[str, np.ndarray],
    *,
    status_s: str,
    status_f: str,
    message_s: str = "",
    message_f: str = "",
    loop_s: LoopSpectrum | None = None,
    loop_f: LoopSpectrum | None = None,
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
        of :data:`ALL_CHANNELS`, ``e_theta``, ``e_pitch`` [rad], the limit flags
        ``dm_limited``, ``dP_limited``, ``dP_pos_limited``) on the common output grid.
    status_s, status_f : str
        Run statuses (:data:`clfstudy.trajectory.STATUSES`).
    message_s, message_f : str, optional
        The runs' messages, quoted in ``reason``.
    loop_s, loop_f : LoopSpectrum, optional
        Each run's frozen closed-loop spectrum (``A_cl``, six states) at the candidate times
        (T3, T4; None compares nothing: T3/T4 unknown).
    spectrum_s, spectrum_f : RunSpectrum, optional
        Each run's canonical (J_e) spectrum: the ``canonical_*`` diagnostics and the fold margin.
    tolerances : mapping, optional
        Overrides of :data:`DEFAULT_TOLERANCES` (user units).
    channels : sequence of str, optional
        Verdict channels of B1-B3 (default :data:`DEFAULT_CHANNELS`).
    figures_s, figures_f : mapping, optional
        Each run's figures (:func:`run_figures`, keys :data:`RUN_FIGURES`), mirrored as
        ``<figure>_simplified`` / ``<figure>_full``; by default computed here from the
        trajectories and spectra, with the horizon the last time of the longer run (and NaN
        margins unless the trajectories hold the control columns).

    Returns
    -------
    dict
        Keys :data:`PAIR_COLUMNS`, values plain ``float``, ``int``, ``bool``, ``str`` or None,
        and lists of floats for :data:`LIST_COLUMNS`.  ``reason`` is empty when both runs
        completed, T3 compared enough times and T5 compared the overshoots, otherwise e.g.
        ``"full: departed (v < 10 m/s at t=12.3 s)"``, ``"T3/T4: too few valid times (3)"`` or
        ``"T5: start on the reference"``.
        Each check of :data:`CHECK_TABLE` is its function in :data:`CHECK_FUNCTIONS`;
        ``bounded`` is the conjunction of the ``bounded`` group (B1, B2, B3, B5),
        ``equivalent`` of the ``equivalent`` group (T1 ... T5), both False unless both runs
        completed, and ``adequate = bounded and equivalent``.  The B-metrics are computed on the
        common prefix even for failed runs (they stay informative).  ``T3_pass`` / ``T4_pass``
        are None (unknown) with fewer than :data:`MIN_EVIDENCE` compared times; the conjunctions
        are then Kleene's (False if any check is False, else None), so ``equivalent`` and
        ``adequate`` may be None.  ``near_fold`` is ``min(fold_margin_simplified,
        fold_margin_full) < NEAR_FOLD`` (None without a fold margin), reported outside the
        verdict.  ``transfer``, ``verdict`` and ``performance_ratio`` follow :mod:`.outcome`.
        With fewer than :data:`MIN_SAMPLES` samples in either run every pass flag is False.
    """
    check_status(status_s, MODELS[0])
    check_status(status_f, MODELS[1])
    verdict = verdict_channels(channels)
    si_tolerances(tolerances)  # validate once, before any work

    # each check reads its columns from these float arrays (converted and checked once)
    flags = ("dm_limited", "dP_limited", "dP_pos_limited")
    needed = ALL_CHANNELS + ("e_theta", "e_pitch") + flags
    traj_s, traj_f = run_columns(traj_s, needed, MODELS[0]), run_columns(traj_f, needed, MODELS[1])
    traj_of = {MODELS[0]: traj_s, MODELS[1]: traj_f}
    t_end = max([float(c["t"][-1]) for c in (traj_s, traj_f) if len(c["t"])], default=0.0)
    figures = {MODELS[0]: figures_s, MODELS[1]: figures_f}
    for model, status, spectrum in ((MODELS[0], status_s, spectrum_s), (MODELS[1], status_f, spectrum_f)):
        if figures[model] is None:
            figures[model] = run_figures(traj_of[model], status=status, t_end=t_end, tolerances=tolerances,
                                         spectrum=spectrum)
    inputs = PairInputs(traj_s=traj_s, traj_f=traj_f, status_s=status_s, status_f=status_f,
                        figures_s=figures[MODELS[0]], figures_f=figures[MODELS[1]], loop_s=loop_s,
                        loop_f=loop_f, t_end=t_end, tolerances=tolerances, channels=verdict)
    row: dict[str, Any] = {}
    for check in CHECK_TABLE:
        row.update(CHECK_FUNCTIONS[check.name](inputs))
    row.update(canonical_figures(spectrum_s, spectrum_f))

    n_s, n_f = len(traj_s["t"]), len(traj_f["t"])
    enough = min(n_s, n_f) >= MIN_SAMPLES
    for flag in [f"{c}_pass" for c in CHECKS] + [f"B{k}_{ch}_pass" for k in (1, 3) for ch in ALL_CHANNELS]:
        row[flag] = None if (row[flag] is None and enough) else bool(row[flag] and enough)
    both_completed = status_s == "completed" and status_f == "completed"
    row["status_simplified"] = status_s
    row["status_full"] = status_f
    row["reason"] = _reason(status_s, status_f, message_s, message_f, min(n_s, n_f), row["T3_n_times"],
                            row.get("T5_reason", ""))
    row["bounded"] = _all([both_completed] + [row[f"{c}_pass"] for c in checks_of("bounded")])
    row["equivalent"] = _all([both_completed] + [row[f"{c}_pass"] for c in checks_of("equivalent")])
    row["adequate"] = _all([row["bounded"], row["equivalent"]])

    for model in MODELS:
        for name in RUN_FIGURES:
            row[f"{name}_{model}"] = figures[model][name]
    folds = [row[f"fold_margin_{m}"] for m in MODELS if math.isfinite(row[f"fold_margin_{m}"])]
    row["near_fold"] = bool(min(folds) < NEAR_FOLD) if folds else None
    row["transfer"] = transfer_class(row[f"outcome_{MODELS[0]}"], row[f"outcome_{MODELS[1]}"])
    row["verdict"] = verdict_class(row["transfer"], row["adequate"])
    row["performance_ratio"] = performance_ratio(row[f"rms_error_{MODELS[0]}"], row[f"rms_error_{MODELS[1]}"])
    return {name: row[name] for name in PAIR_COLUMNS}
