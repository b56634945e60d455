"""Registries, tuning constants, option validation and trajectory access of the adequacy metrics."""
from __future__ import annotations

import difflib
import math
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from clfstudy.trajectory import MODELS, STATUSES

# --------------------------------------------------------------------------- #
# Registries and tuning constants
# --------------------------------------------------------------------------- #
DEFAULT_TOLERANCES: dict[str, float] = {
    "theta_deg": 1.5,
    "pitch_deg": 1.5,
    "alpha_deg": 1.5,
    "v": 1.54,
    "q_deg_s": 2.0,
    "h": 30.0,
    "dm_deg": 1.0,
    "dP_deg": 1.0,
}
"""Default tolerances in user units (deg, m/s, deg/s, m), after FAA 14 CFR Part 60."""

ALL_CHANNELS = ("theta", "pitch", "alpha", "v", "q", "h", "dm", "dP")
"""Every channel that gets B1/B3 figures and pass flags; each is a trajectory column of the same name."""

DEFAULT_CHANNELS = ("theta", "pitch", "alpha", "q", "v")
"""The verdict channels of B1/B2/B3 unless the study lists others: the controlled channels (the
coordinates of the cascade) and the speed, which the design does not control and where the two
models differ first (a prediction that misses it is not a prediction)."""

INTERNAL_CHANNELS = ("h",)
"""The internal channel outside the default verdict: figures and pass flags always, verdict only
when listed."""


class Check(NamedTuple):
    """One row of the registry of checks (:data:`CHECK_TABLE`)."""

    name: str
    """The check's name; its flag is the pair column ``<name>_pass``."""
    group: str
    """``bounded`` or ``equivalent`` (the conjunction it enters) or ``reported`` (flag only)."""
    description: str
    """One line: what passes."""


CHECK_GROUPS = ("bounded", "equivalent", "reported")
"""The values of :attr:`Check.group`."""

CHECK_TABLE: tuple[Check, ...] = (
    Check("B1", "bounded", "tolerance box: max_t |Delta_i| / tol_i <= 1 per verdict channel"),
    Check("B2", "bounded", "tolerance-weighted RMS of Delta over verdict channels <= 0.5"),
    Check("B3", "bounded", "Theil inequality coefficient U <= 0.25 per verdict channel"),
    Check("B4", "reported", "discrete Frechet distance in the scaled (theta, pitch) plane <= 1"),
    Check("B5", "bounded", "same margin to the tolerance: |track_error_full - track_error_simplified| "
                           "<= 0.5"),
    Check("T1", "equivalent", "same outcome class (tracking or not) and same run status"),
    Check("T2", "equivalent", "same actuator-limit history: both reach a limit (dm, dP, dP rate) or "
                              "neither; when both, the same limit first, within 5 % of the horizon"),
    Check("T3", "equivalent", "same closed-loop signature: eigenvalue counts of A_cl (all six states) "
                              "by sign of Re (dead band 0.01 1/s) at every time valid in both runs"),
    Check("T4", "equivalent", "same unstable growth: max over compared times of |max Re lambda_F - "
                              "max Re lambda_S| of A_cl <= 0.25 max |max Re lambda_S| + 0.01 1/s"),
    Check("T5", "equivalent", "same number of significant overshoots of e_theta and e_pitch, within one"),
)
"""The registry of checks, in report order.  ``bounded`` and ``equivalent`` are the conjunctions of
the checks of their group; a new check is one row here plus its function in
:data:`clfstudy.adequacy.CHECK_FUNCTIONS`."""
CHECKS = tuple(c.name for c in CHECK_TABLE)
"""The names of the checks, in report order; each has a ``<check>_pass`` column."""
CHECK_DESCRIPTIONS: dict[str, str] = {c.name: c.description for c in CHECK_TABLE}


def checks_of(group: str) -> tuple[str, ...]:
    """The names of the checks of one group (:data:`CHECK_GROUPS`), in registry order."""
    if group not in CHECK_GROUPS:
        raise _unknown("check group", group, CHECK_GROUPS)
    return tuple(c.name for c in CHECK_TABLE if c.group == group)


# channel -> (tolerance key, factor from user unit to SI)
_DEG = math.pi / 180.0
_TOLERANCE_KEYS: dict[str, tuple[str, float]] = {
    "theta": ("theta_deg", _DEG),
    "pitch": ("pitch_deg", _DEG),
    "alpha": ("alpha_deg", _DEG),
    "v": ("v", 1.0),
    "q": ("q_deg_s", _DEG),
    "h": ("h", 1.0),
    "dm": ("dm_deg", _DEG),
    "dP": ("dP_deg", _DEG),
}

MIN_SAMPLES = 2
"""Fewest samples (per run and in common) for which any metric is defined."""

B1_LIMIT = 1.0
"""B1 passes when every verdict ratio max|Delta|/tol is at most this [-]."""
B2_LIMIT = 0.5
"""B2 passes when the weighted RMS is at most this [-]."""
B3_LIMIT = 0.25
"""B3 passes when every verdict Theil U is at most this [-]."""
B4_LIMIT = 1.0
"""B4 passes when the scaled Frechet distance is at most this [-]."""

TRACKING_SETTLE_FRACTION = 0.1
"""T1 ignores the first this fraction of the planned horizon (the initial transient)."""
B5_LIMIT = 0.5
"""B5 passes when the two runs' track_error differ by at most this [-] (half a tolerance)."""
LIMIT_NAMES = ("dm", "dP", "dP_rate")
"""T2's names of the actuator limits: the stabilizer position, the nozzle position, the nozzle rate
(the order breaks a tie when two limits first act at the same sample)."""
LIMIT_TIME_FRACTION = 0.05
"""T2: when both runs reach a limit, their first times differ by at most this fraction of the
horizon [-]."""

ETA = 0.01
"""T3 dead band of the real parts separating stable / centre / unstable [1/s]: a mode slower than
100 s is neutral over any horizon here (the altitude's eigenvalue, about 5e-4 1/s, must not flip
the count)."""
CANONICAL_ETA = 1e-3
"""The dead band of the canonical (J_e) diagnostic's margins, as in v3 [1/s]."""
T4_RELATIVE = 0.25
"""T4 passes when ``T4_shift <= T4_RELATIVE * max |lambda_max,S| + T4_ABSOLUTE``."""
T4_ABSOLUTE = 0.01
"""See :data:`T4_RELATIVE` [1/s]."""
NEAR_FOLD = 0.02
"""A pair is ``near_fold`` when the smaller fold margin of its runs is below this [1/s]."""
CANONICAL_TIMES = 24
"""Number of evenly spaced candidate times of the spectra (T3/T4 on A_cl, the J_e diagnostic)."""
CANONICAL_SPAN = (0.05, 0.95)
"""First and last canonical time as fractions of the horizon (interior of the run)."""
ONSET_TIMES = 24
"""At most this many limit onsets per run (the last valid sample before a limit becomes
active) join the canonical times of a pair."""
NO_VALID_TIME = "T3: no valid time"
"""Kept for readers of older tables: the reason v2 gave when no time was valid in both runs."""
MIN_EVIDENCE = 8
"""Fewest compared valid times on which T3 and T4 are judged; with fewer their pass flags are
null (unknown) and the pair's ``reason`` says ``too few valid times (n)``."""


def too_few_times(n: int) -> str:
    """The ``reason`` part of a pair whose T3/T4 compared only ``n`` valid times."""
    return f"T3/T4: too few valid times ({n})"


OVERSHOOT_FRACTION = 0.05
"""T5: an overshoot is significant when its extreme |e| exceeds this fraction of the reference."""
OVERSHOOT_REFERENCE_FLOOR = 0.1
"""T5: the reference is at least this fraction of the channel's tolerance, so that a zero
initial error does not make every numerical wiggle significant [-]; with both channels' initial
errors below it T5 compares nothing (:data:`ON_REFERENCE`)."""
ON_REFERENCE = "T5: start on the reference"
"""The ``reason`` part of a pair whose runs start within 0.1 tolerance of the reference on both
channels: T5 compares nothing and passes."""
OVERSHOOT_SLACK = 1
"""T5 passes when the per-channel counts of S and F differ by at most this."""

_GRID_RTOL = 1e-9
_GRID_ATOL = 1e-9  # [s]; the two runs of a pair come from the same t_k = k * dt_out

B3_SUFFIXES = ("", "_bias", "_variance", "_covariance")

RUN_FIGURE_UNITS: dict[str, str] = {
    "outcome": "",
    "track_error": "1",
    "rms_error": "1",
    "t_lost": "s",
    "t_departed": "s",
    "height_loss": "m",
    "t_first_limit": "s",
    "nozzle_margin": "1",
    "stabilizer_margin": "1",
    "fold_margin": "1/s",
    "zero_dynamics_max": "1/s",
    "zero_dynamics_growth": "1",
    "zero_dynamics_coverage": "1",
}
"""The v3/v4 figures of one run (runs.parquet; ``<name>_simplified`` / ``<name>_full`` in
pairs.parquet) and their units ("" for the text column ``outcome``)."""
RUN_FIGURES = tuple(RUN_FIGURE_UNITS)

PAIR_FIGURE_UNITS: dict[str, str] = {"transfer": "", "verdict": "", "performance_ratio": "1"}
PERFORMANCE_FLOOR = 1e-3
"""The floor of S's rms_error in ``performance_ratio`` [-] (S tracks to round-off on some cases)."""
"""The v3 figures of a pair and their units."""


T3_LIST_COLUMNS = ("T3_times", "T3_eig_re_simplified", "T3_eig_im_simplified",
                   "T3_eig_re_full", "T3_eig_im_full")
"""The T3 columns that hold lists (Arrow ``list<double>`` for the times, ``list<list<double>>``
for the eigenvalues: one list of the six eigenvalues of A_cl per compared time)."""
CANONICAL_LIST_COLUMNS = ("canonical_times", "canonical_eig_re_simplified", "canonical_eig_im_simplified",
                          "canonical_eig_re_full", "canonical_eig_im_full")
"""The canonical (J_e) diagnostic's lists, as T3's (four eigenvalues per compared time)."""
LIST_COLUMNS = T3_LIST_COLUMNS + CANONICAL_LIST_COLUMNS
"""Every pair column that holds a list."""

PAIR_COLUMNS: tuple[str, ...] = (
    ("status_simplified", "status_full", "reason")
    + tuple(f"B1_{ch}" for ch in ALL_CHANNELS)
    + ("B1", "B2")
    + tuple(f"B3_{ch}{suffix}" for ch in ALL_CHANNELS for suffix in B3_SUFFIXES)
    + ("B4", "B5")
    + ("T2_first_limit_simplified", "T2_first_limit_full")
    + T3_LIST_COLUMNS
    + ("T3_shift", "T3_margin_simplified", "T3_margin_full", "T3_n_times", "T3_excluded")
    + ("T4_max_re_simplified", "T4_max_re_full", "T4_shift")
    + ("T5_overshoots_simplified", "T5_overshoots_full")
    + CANONICAL_LIST_COLUMNS
    + ("canonical_shift", "canonical_margin_simplified", "canonical_margin_full",
       "canonical_max_re_simplified", "canonical_max_re_full", "canonical_n_times", "near_fold")
    + tuple(f"{fig}_{model}" for fig in RUN_FIGURES for model in MODELS)
    + ("transfer", "verdict", "performance_ratio")
    + tuple(f"{check}_pass" for check in CHECKS)
    + tuple(f"B1_{ch}_pass" for ch in ALL_CHANNELS)
    + tuple(f"B3_{ch}_pass" for ch in ALL_CHANNELS)
    + ("bounded", "equivalent", "adequate")
)
"""The keys of :func:`compare_pair`'s row, in column order.  ``B1_<ch>_pass`` and
``B3_<ch>_pass`` are each channel's own flags (internal and control channels included),
whether or not it is a verdict channel.  ``T3_pass``, ``T4_pass``, ``equivalent`` and
``adequate`` may be null (unknown: too few valid times)."""

NULLABLE_FLAGS = ("T3_pass", "T4_pass", "equivalent", "adequate", "near_fold")
"""The boolean pair columns that may be null (unknown)."""

TRACKING = "tracking"
NOT_TRACKING = "not_tracking"
"""T1's class of a run that is not tracking (lost, departed or failed alike)."""


def _pair_units() -> dict[str, str]:
    units: dict[str, str] = {}
    for ch in ALL_CHANNELS:
        units[f"B1_{ch}"] = "1"
        for suffix in B3_SUFFIXES:
            units[f"B3_{ch}{suffix}"] = "1"
    units.update({"B1": "1", "B2": "1", "B4": "1", "B5": "1", "T3_times": "s", "T3_shift": "1/s",
                  "T3_n_times": "1", "T3_excluded": "1", "T4_shift": "1/s", "canonical_times": "s",
                  "canonical_shift": "1/s", "canonical_n_times": "1", "near_fold": "bool"})
    for model in MODELS:
        units.update({f"T3_eig_re_{model}": "1/s", f"T3_eig_im_{model}": "1/s",
                      f"T3_margin_{model}": "1/s", f"T4_max_re_{model}": "1/s",
                      f"T5_overshoots_{model}": "1", f"canonical_eig_re_{model}": "1/s",
                      f"canonical_eig_im_{model}": "1/s", f"canonical_margin_{model}": "1/s",
                      f"canonical_max_re_{model}": "1/s"})
        units.update({f"{fig}_{model}": unit for fig, unit in RUN_FIGURE_UNITS.items() if unit})
    units.update({name: unit for name, unit in PAIR_FIGURE_UNITS.items() if unit})
    units.update({name: "bool" for name in PAIR_COLUMNS if name.endswith("_pass")})
    units.update({"bounded": "bool", "equivalent": "bool", "adequate": "bool"})
    return units


PAIR_UNITS: dict[str, str] = _pair_units()
"""Unit of every numeric and boolean column of :data:`PAIR_COLUMNS` ("1": dimensionless,
tolerance units for the B figures; "bool" for the flags)."""


# --------------------------------------------------------------------------- #
# Validation of the options
# --------------------------------------------------------------------------- #
def _unknown(kind: str, name: Any, valid: Sequence[str]) -> ValueError:
    close = difflib.get_close_matches(str(name), list(valid), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ValueError(f"unknown {kind} {name!r}{hint} (allowed: {', '.join(valid)})")


def si_tolerances(tolerances: Mapping[str, float] | None = None) -> dict[str, float]:
    """Tolerances per channel in SI units, angles in radians.

    Parameters
    ----------
    tolerances : mapping of str to float, optional
        Overrides of :data:`DEFAULT_TOLERANCES` in user units (``theta_deg`` [deg],
        ``v`` [m/s], ``q_deg_s`` [deg/s], ``h`` [m], ...).  Missing keys keep the
        defaults.

    Returns
    -------
    dict of str to float
        Channel name (:data:`ALL_CHANNELS`) to tolerance [rad, m/s, rad/s, m].

    Raises
    ------
    ValueError
        For an unknown key (the nearest valid one is named) or a value that is not
        a finite positive number.
    """
    merged = dict(DEFAULT_TOLERANCES)
    for key, value in (tolerances or {}).items():
        if key not in DEFAULT_TOLERANCES:
            raise _unknown("tolerance", key, tuple(DEFAULT_TOLERANCES))
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
            raise ValueError(f"tolerance {key!r} must be a positive number, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"tolerance {key!r} must be finite and > 0, got {value!r}")
        merged[key] = float(value)
    return {ch: merged[key] * factor for ch, (key, factor) in _TOLERANCE_KEYS.items()}


def verdict_channels(channels: Sequence[str] | None) -> tuple[str, ...]:
    if channels is None:
        return DEFAULT_CHANNELS
    if isinstance(channels, str):
        raise ValueError(f"channels must be a list of names, got the string {channels!r}")
    chosen = tuple(channels)
    if not chosen:
        raise ValueError(f"channels must not be empty (allowed: {', '.join(ALL_CHANNELS)})")
    for ch in chosen:
        if ch not in ALL_CHANNELS:
            raise _unknown("channel", ch, ALL_CHANNELS)
    return tuple(dict.fromkeys(chosen))


def check_status(status: str, model: str) -> None:
    if status not in STATUSES:
        raise _unknown(f"status of the {model} run", status, STATUSES)


# --------------------------------------------------------------------------- #
# Access to the trajectories
# --------------------------------------------------------------------------- #
def run_columns(traj: Any, names: Sequence[str], model: str) -> dict[str, np.ndarray]:
    """The named columns (and ``t``) of one run as float arrays of equal length."""
    out = {}
    for name in ("t", *names):
        try:
            raw = traj[name]
        except KeyError:
            raise KeyError(f"the {model} trajectory has no column {name!r}") from None
        out[name] = np.asarray(raw, dtype=float).reshape(-1)
    n = len(out["t"])
    for name, values in out.items():
        if len(values) != n:
            raise ValueError(
                f"column {name!r} of the {model} trajectory has {len(values)} samples "
                f"but 't' has {n}; every column must be on the output grid"
            )
    return out


def common_prefix(traj_s: Any, traj_f: Any, names: Sequence[str]):
    """Columns of both runs cut to their common prefix, after checking the shared grid."""
    cols_s = run_columns(traj_s, names, MODELS[0])
    cols_f = run_columns(traj_f, names, MODELS[1])
    n = min(len(cols_s["t"]), len(cols_f["t"]))
    if not np.allclose(cols_s["t"][:n], cols_f["t"][:n], rtol=_GRID_RTOL, atol=_GRID_ATOL):
        raise ValueError(
            "the simplified and full runs are not on a common output grid "
            "(their 't' columns differ on the common prefix); pass both runs of one case"
        )
    return {name: cols_s[name][:n] for name in cols_s}, {name: cols_f[name][:n] for name in cols_f}, n


def is_within(value: float, limit: float) -> bool:
    """``value <= limit``; False for NaN."""
    return bool(value <= limit)
