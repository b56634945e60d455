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

The checks live in :mod:`.bounded` (B1-B4) and :mod:`.topology` (T1-T5); the
registries, tolerances and option validation in :mod:`.common`.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from clfstudy.trajectory import MODELS

from .bounded import (b1_tolerance_box, b2_weighted_rms, b3_theil, b4_frechet, discrete_frechet,
                      theil_decomposition)
from .common import (ALL_CHANNELS, B1_LIMIT, B2_LIMIT, B3_LIMIT, B4_LIMIT, CHECK_DESCRIPTIONS, CHECKS,
                     DEFAULT_CHANNELS, DEFAULT_TOLERANCES, ETA, FINAL_WINDOW_FRACTION, JACOBIAN_SPAN,
                     JACOBIAN_TIMES, MIN_JACOBIAN_TIMES, MIN_SAMPLES, NOT_TRACKING, OVERSHOOT_FRACTION,
                     OVERSHOOT_REFERENCE_FLOOR, OVERSHOOT_SLACK, PAIR_COLUMNS, REDUCED_STATE, TRACKING,
                     TRACKING_SETTLE_FRACTION, V_BOUND, V_FLOOR, _check_status, _verdict_channels,
                     si_tolerances)
from .topology import (jacobian_times, lyapunov_figures, significant_overshoots, stability_counts,
                       t1_outcome, t2_attractor, t3_stability, t4_ftle, t5_overshoots, tracking_outcome)

__all__ = [
    "ALL_CHANNELS", "B1_LIMIT", "B2_LIMIT", "B3_LIMIT", "B4_LIMIT", "CHECK_DESCRIPTIONS", "CHECKS",
    "DEFAULT_CHANNELS", "DEFAULT_TOLERANCES", "ETA", "FINAL_WINDOW_FRACTION", "JACOBIAN_SPAN",
    "JACOBIAN_TIMES", "MIN_JACOBIAN_TIMES", "MIN_SAMPLES", "NOT_TRACKING", "OVERSHOOT_FRACTION",
    "OVERSHOOT_REFERENCE_FLOOR", "OVERSHOOT_SLACK", "PAIR_COLUMNS", "REDUCED_STATE", "TRACKING",
    "TRACKING_SETTLE_FRACTION", "V_BOUND", "V_FLOOR", "b1_tolerance_box", "b2_weighted_rms",
    "b3_theil", "b4_frechet", "compare_pair", "discrete_frechet", "jacobian_times",
    "lyapunov_figures", "si_tolerances", "significant_overshoots", "stability_counts",
    "t1_outcome", "t2_attractor", "t3_stability", "t4_ftle", "t5_overshoots",
    "theil_decomposition", "tracking_outcome",
]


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
