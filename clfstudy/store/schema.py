"""The table of outputs: one declarative row per column of runs, pairs, trajectories, boundary and sensitivity.

Each :class:`Column` row says everything the store needs to know about one column: its
name, its Arrow type, its unit (``None`` for text; ``"1"`` dimensionless, tolerance units for
the adequacy figures; ``"bool"`` a flag), whether it may be null, and a one-line
description.  Everything else is derived from these rows:

* the schema of every part file and table the store writes (:func:`schema_of`; the writers
  build their tables with ``pa.Table.from_pylist(rows, schema=...)``), so no type is
  inferred from the values of one study;
* the units: Arrow field metadata, the ``units`` map of the Parquet key-value metadata and
  ``units.json`` (:func:`unit_of`);
* the check of a table read back (:func:`check_table`);
* the column lists of ``docs/results.md`` (:mod:`clfstudy.docgen`; a test keeps the page
  current).

The columns that depend on registries elsewhere are generated from them, not inferred: the
flat input columns from the table of inputs (:func:`clfstudy.inputs.input_columns`), the
per-channel figures from :data:`clfstudy.trajectory.ADEQUACY_CHANNELS`, the per-model figures
from :data:`clfstudy.trajectory.MODELS`, the trajectory columns from
:data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.

Adding a column is one row in the table of its file (``RUNS``, ``PAIR_FIGURES``, ...),
beside the code that computes it; a writer that meets a column no row declares raises
:class:`UndeclaredColumn`, naming the column and this file.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable

import pyarrow as pa

from ..inputs import MODE_SUFFIX, input_columns
from ..trajectory import ADEQUACY_CHANNELS, BOOL_COLUMNS, MODELS, TRAJECTORY_COLUMNS

__all__ = ["Column", "UndeclaredColumn", "TABLES", "SCHEMA_FILE", "columns", "column",
           "schema_of", "unit_of", "schema_problem", "input_names", "UNITS_KEY", "INPUTS", "RUNS", "RUN_FIGURES", "LINEAR_FIGURES", "PAIR_FIGURES",
           "BOUNDARY", "SENSITIVITY"]

UNITS_KEY = b"units"
"""Schema (Parquet key-value) metadata key of the JSON map column -> unit."""
SCHEMA_FILE = Path(__file__).resolve()
"""This file: named by the error for an undeclared column (where its row goes)."""

F64, I64, STR, BOOL = pa.float64(), pa.int64(), pa.string(), pa.bool_()
F64_LIST = pa.list_(pa.float64())
F64_LISTS = pa.list_(pa.list_(pa.float64()))
SCHEDULE_TYPE = F64_LISTS
"""Arrow type of a thrust schedule: ``[t s, P N]`` steps."""


@dataclass(frozen=True)
class Column:
    """One column of an output table: a row of this module's tables.

    Attributes
    ----------
    name : str
        The column's name.
    type : pyarrow.DataType
        Its Arrow type (the same in every study).
    unit : str or None
        Its unit (SI, angles in radians; inputs in the study file's unit); ``"1"``
        dimensionless, ``"bool"`` a flag, ``None`` for text.
    nullable : bool
        Whether a row may hold null (a missing value is a null, never NaN or "").
    doc : str
        One line: what it holds.
    family : str
        For a column of a generated family, the family's template (``"B1_<ch>"``); the docs
        show a family as one row.
    """

    name: str
    type: pa.DataType
    unit: str | None
    nullable: bool
    doc: str
    family: str = ""
    """The template of a generated family (``B1_<ch>``, ``T2_decay_<model>``): one row of the docs."""


class UndeclaredColumn(KeyError):
    """A table was asked for a column that no row of the table of outputs declares."""

    def __init__(self, name: str, table: str):
        super().__init__(name)
        self.column, self.table = name, table

    def __str__(self) -> str:
        return (f"column {self.column!r} of {self.table} is not declared: add its row (name, Arrow "
                f"type, unit, nullable, description) to the {self.table} table of {SCHEMA_FILE}")


def _c(name: str, kind: pa.DataType, unit: str | None, doc: str, *, nullable: bool = True,
       family: str = "") -> Column:
    return Column(name, kind, unit, nullable, doc, family)


# --------------------------------------------------------------------------- the rows
KEYS = (
    _c("case_id", STR, None, "the case (16 hex digits)", nullable=False),
    _c("model", STR, None, "simplified or full", nullable=False),
)
REFINE_ROUND = _c("refine_round", I64, "1", "0 for a grid case, k for a case of the k-th round of "
                  "boundary refinement (a study with `refine`)")
SEARCH_ROUND = _c("search_round", I64, "1", "the round of the search that evaluated the case (a study with "
                  "`search`: one generation of the differential evolution, then one polish step, a round)")

RUN_FIGURES = (
    _c("outcome", STR, None, "tracking (completed, and the tracking error within the tolerances after "
       "the first 10 % of the horizon), lost (completed, not tracking), departed (stopped at the "
       "envelope: the angle of attack beyond limits.departure_alpha_deg, v below "
       "limits.departure_v_ratio initial.v, or a numerical guard) or failed (solver_failed or error)"),
    _c("track_error", F64, "1", "max over t >= 10 % of the horizon of max(|e_theta| / tol_theta, "
       "|e_pitch| / tol_pitch): the figure behind `outcome` (<= 1: tracking)"),
    _c("rms_error", F64, "1", "the RMS of the same quantity over the same window"),
    _c("t_lost", F64, "s", "the first time after 10 % of the horizon when it exceeds 1 (null while "
       "tracking; horizon-free)"),
    _c("t_departed", F64, "s", "the time the run left the envelope (the located crossing of the departure "
       "limit or numerical guard; null unless departed)"),
    _c("height_loss", F64, "m", "h(0) - min h over the samples: how much height the run lost (0 when it "
       "never went below its start)"),
    _c("t_first_limit", F64, "s", "first time any limit is active (dm, dP position, dP rate); null if none"),
    _c("nozzle_margin", F64, "1", "min over t of 1 - |dP| / dP_max (0 at the limit)"),
    _c("stabilizer_margin", F64, "1", "min over t of 1 - |dm| / dm_max (0 at the limit)"),
    _c("fold_margin", F64, "1/s", "min over the valid canonical times of F_alpha, the slope of the "
       "residual of (5) in alpha at phi (0 at the fold, where phi ceases to exist)"),
    _c("zero_dynamics_max", F64, "1/s", "max over the valid canonical times of lambda_zd, the speed's "
       "eigenvalue on the tracking manifold (`clfstudy.zero_dynamics`; > 0: unstable)"),
    _c("zero_dynamics_growth", F64, "1", "exp(integral of lambda_zd along the manifold's own speed from "
       "v0): the factor by which the design multiplies a speed error (null below 0.9 coverage)"),
    _c("zero_dynamics_coverage", F64, "1", "the share of the horizon the growth integral covers"),
)
"""The figures of one run: columns of runs.parquet, and ``<name>_<model>`` in pairs.parquet."""

LINEAR_FIGURES = (
    _c("unstable_mode_max", F64, "1/s", "largest real part of the frozen closed-loop matrix A_cl over the "
       "valid candidate times (24 in [5 %, 95 %] of the horizon; `clfstudy.closed_loop_eigenvalues`); "
       "> 0: an unstable mode"),
    _c("time_to_double", F64, "s", "ln 2 / unstable_mode_max (null when it is <= 0): the time to double "
       "of the fastest unstable mode"),
    _c("eigen_criterion", BOOL, "bool", "true when time_to_double is null or >= 55 s, MIL-F-8785C "
       "3.2.1.2's Level 3 floor (null without a valid time)"),
    _c("phase_margin_dm", F64, "deg", "smallest phase margin of the loop broken at dm (the nozzle loop "
       "closed) over 6 of the candidate times (`clfstudy.loop_margins`; null with "
       "`adequacy.margins: false`)"),
    _c("phase_margin_dP_rate", F64, "deg", "the same, the loop broken at the nozzle rate"),
    _c("gain_margin_dm", F64, "dB", "the gain margin smaller in magnitude (upper > 0, lower < 0; inf "
       "where no phase crossover) over the same times, loop at dm"),
    _c("gain_margin_dP_rate", F64, "dB", "the same, loop at dP_rate"),
    _c("delay_margin_dm", F64, "s", "smallest delay margin (min over the gain crossovers of PM / omega) "
       "over the same times, loop at dm"),
    _c("delay_margin_dP_rate", F64, "s", "the same, loop at dP_rate"),
)
"""The linear analysis of one run (:mod:`clfstudy.sim.linear`, :mod:`clfstudy.sim.margins`): columns
of runs.parquet, and ``<name>_<model>`` in pairs.parquet."""

RUNS = (
    _c("status", STR, None, "completed, departed, solver_failed or error", nullable=False),
    _c("message", STR, None, "why a run did not complete (null when it did)"),
    _c("method", STR, None, "the integration method the run used (`simulation.method` with `auto` "
       "resolved; null for a run that never started)"),
    _c("t_final", F64, "s", "time the integration reached (the envelope crossing for departed)"),
    _c("n_rhs", I64, "1", "right-hand-side evaluations"),
    _c("n_steps", I64, "1", "accepted steps"),
    _c("n_rejected", I64, "1", "rejected steps"),
    _c("wall_s", F64, "s", "wall-clock time of the integration"),
    _c("max_abs_e_theta", F64, "rad", "max over the samples of |e_theta|"),
    _c("final_abs_e_theta", F64, "rad", "|e_theta| at the last sample"),
    _c("max_abs_e_pitch", F64, "rad", "max over the samples of |e_pitch|"),
    _c("final_abs_e_pitch", F64, "rad", "|e_pitch| at the last sample"),
    _c("frac_dm_limited", F64, "1", "fraction of the samples with dm limited"),
    _c("frac_dP_limited", F64, "1", "fraction of the samples with dP limited"),
    _c("frac_infeasible", F64, "1", "fraction of the samples with phi infeasible"),
    *RUN_FIGURES,
    *LINEAR_FIGURES,
    _c("kernel_hash", STR, None, "the kernel code that computed the run (`clfstudy.version.kernel_hash`)"),
    _c("metric_hash", STR, None, "the metric code that computed the row (`clfstudy.version.metric_hash`)"),
)
"""The columns of runs.parquet after the keys and the inputs."""

B3_PARTS = (("", "Theil's inequality coefficient U of the channel's deviations from its initial value"),
            ("_bias", "the bias share of the MSE"), ("_variance", "the variance share of the MSE"),
            ("_covariance", "the covariance share of the MSE (the three shares sum to 1)"))
"""The B3 figures per channel: ``B3_<channel><suffix>``."""


def _per_model(name: str, kind: pa.DataType, unit: str | None, doc: str) -> tuple[Column, ...]:
    """``name`` (a template with ``{model}``) for every model of :data:`clfstudy.trajectory.MODELS`."""
    return tuple(_c(name.format(model=m), kind, unit, doc, family=name.format(model="<model>"))
                 for m in MODELS)


def _per_channel(name: str, kind: pa.DataType, unit: str | None, doc: str) -> tuple[Column, ...]:
    """``name`` (a template with ``{ch}``) for every channel of
    :data:`clfstudy.trajectory.ADEQUACY_CHANNELS`."""
    return tuple(_c(name.format(ch=ch), kind, unit, doc, family=name.format(ch="<ch>"))
                 for ch in ADEQUACY_CHANNELS)


CHECK_FLAGS = (
    _c("B1_pass", BOOL, "bool", "B1 passed: every verdict channel's max |Delta| / tol <= 1"),
    _c("B2_pass", BOOL, "bool", "B2 passed: the tolerance-weighted RMS <= 0.5"),
    _c("B3_pass", BOOL, "bool", "B3 passed: every verdict channel's Theil U <= 0.25"),
    _c("B4_pass", BOOL, "bool", "B4 passed: the scaled Frechet distance <= 1"),
    _c("B5_pass", BOOL, "bool", "B5 passed: |track_error_full - track_error_simplified| <= 0.5"),
    _c("T1_pass", BOOL, "bool", "T1 passed: the same outcome class and run status"),
    _c("T2_pass", BOOL, "bool", "T2 passed: the same actuator-limit history (both reach a limit or "
       "neither; the same first, within 5 % of the horizon)"),
    _c("T3_pass", BOOL, "bool", "T3 passed; null (unknown) with fewer than 8 compared valid times"),
    _c("T4_pass", BOOL, "bool", "T4 passed; null (unknown) with fewer than 8 compared valid times"),
    _c("T5_pass", BOOL, "bool", "T5 passed: the same number of significant overshoots, within one"),
)
"""One pass flag per check (``<check>_pass``): a new check adds its row here."""

PAIR_FIGURES = (
    _c("status_simplified", STR, None, "the simplified run's status"),
    _c("status_full", STR, None, "the full run's status"),
    _c("reason", STR, None, "why a verdict could not be reached (null otherwise)"),
    *_per_channel("B1_{ch}", F64, "1", "B1: max_t |Delta| / tol of the channel"),
    _c("B1", F64, "1", "B1: the largest verdict channel's max_t |Delta| / tol"),
    _c("B2", F64, "1", "B2: the tolerance-weighted RMS of Delta over the verdict channels"),
    *(col for ch in ADEQUACY_CHANNELS for suffix, doc in B3_PARTS
      for col in (_c(f"B3_{ch}{suffix}", F64, "1", f"B3: {doc}", family=f"B3_<ch>{suffix}"),)),
    _c("B4", F64, "1", "B4: the discrete Frechet distance in the scaled (theta, pitch) plane"),
    _c("B5", F64, "1", "B5, the same margin to the tolerance: |track_error_full - "
       "track_error_simplified|; passes <= 0.5"),
    *_per_model("T2_first_limit_{model}", STR, None, "T2: the actuator limit the run reaches first: dm, "
                "dP (the nozzle's position), dP_rate (its rate), or null (none)"),
    _c("T3_times", F64_LIST, "s", "T3: the compared candidate times (valid in both runs)"),
    *(col for m in MODELS for part in ("re", "im") for col in (
        _c(f"T3_eig_{part}_{m}", F64_LISTS, "1/s", f"T3: per compared time the six eigenvalues' "
           f"{'real' if part == 're' else 'imaginary'} parts of A_cl, sorted by real part",
           family=f"T3_eig_{part}_<model>"),)),
    _c("T3_shift", F64, "1/s", "T3: max over the compared times of max_i |lambda_F,i - lambda_S,i| of A_cl"),
    *_per_model("T3_margin_{model}", F64, "1/s", "T3: min over the compared times of min_i |Re lambda_i|"),
    _c("T3_n_times", I64, "1", "T3: the compared valid times"),
    _c("T3_excluded", I64, "1", "T3: planned times not valid in one of the runs"),
    *_per_model("T4_max_re_{model}", F64, "1/s", "T4: the largest Re of A_cl over the compared times"),
    _c("T4_shift", F64, "1/s", "T4: max over the compared times of |max Re lambda_F - max Re lambda_S| of "
       "A_cl; passes when <= 0.25 max |max Re lambda_S| + 0.01 1/s"),
    *_per_model("T5_overshoots_{model}", I64, "1", "T5: the significant overshoots (> 5 % of max(|e0|, 0.1 tol)) of e_theta and e_pitch"),
    _c("canonical_times", F64_LIST, "s", "diagnostic, not in the verdict: the times valid in both runs "
       "for the canonical J_e"),
    *(col for m in MODELS for part in ("re", "im") for col in (
        _c(f"canonical_eig_{part}_{m}", F64_LISTS, "1/s", f"diagnostic: per time the four J_e "
           f"eigenvalues' {'real' if part == 're' else 'imaginary'} parts, sorted by real part",
           family=f"canonical_eig_{part}_<model>"),)),
    _c("canonical_shift", F64, "1/s", "diagnostic: max |lambda_F - lambda_S| of J_e over its times"),
    *_per_model("canonical_margin_{model}", F64, "1/s", "diagnostic: min over its times of min_i |Re "
                "lambda_i| of J_e"),
    *_per_model("canonical_max_re_{model}", F64, "1/s", "diagnostic: the largest Re of J_e over the run's "
                "valid times"),
    _c("canonical_n_times", I64, "1", "diagnostic: the times of the canonical comparison"),
    _c("near_fold", BOOL, "bool", "min(fold_margin_simplified, fold_margin_full) < 0.02 1/s (reported, "
       "not in the verdict; null without a fold margin)"),
    *(col for fig in (*RUN_FIGURES, *LINEAR_FIGURES) for col in _per_model(
        f"{fig.name}_{{model}}", fig.type, fig.unit, f"the run's `{fig.name}` (runs.parquet)")),
    _c("transfer", STR, None, "both_track, unconservative (S tracks, F does not), conservative (F tracks, "
       "S does not), neither, or failed (a run failed)"),
    _c("verdict", STR, None, "transfers (both track, adequate), transfers_differs (both track, not "
       "adequate), transfers_unchecked (both track, adequacy unknown), unconservative, conservative, "
       "fails_on_both, failed_run"),
    _c("performance_ratio", F64, "1", "rms_error_full / max(rms_error_simplified, 0.001)"),
    *CHECK_FLAGS,
    *_per_channel("B1_{ch}_pass", BOOL, "bool", "the channel's own B1 flag"),
    *_per_channel("B3_{ch}_pass", BOOL, "bool", "the channel's own B3 flag"),
    _c("bounded", BOOL, "bool", "B1 and B2 and B3 and B5 (false unless both runs completed)"),
    _c("equivalent", BOOL, "bool", "T1 and ... and T5 (null when a check is unknown and none failed)"),
    _c("adequate", BOOL, "bool", "bounded and equivalent (null when unknown)"),
)
"""The columns of pairs.parquet after ``case_id`` and the inputs."""

BOUNDARY = (
    _c("axis", STR, None, "the refine axis the bracket lies along (a dotted input name)", nullable=False),
    _c("axis_unit", STR, None, "the unit of `lo`, `hi`, `width`, `tolerance` (the axis's unit)"),
    _c("lo", F64, None, "the bracket's low end: the axis value of one of the two neighbouring cases "
       "(unit: `axis_unit`)"),
    _c("hi", F64, None, "the bracket's high end (unit: `axis_unit`)"),
    _c("width", F64, None, "`hi - lo` (unit: `axis_unit`)"),
    _c("tolerance", F64, None, "the study's tolerance of the axis (unit: `axis_unit`)"),
    _c("converged", BOOL, "bool", "`width <= tolerance` (false when the budget `max_cases` ran out first)"),
    _c("target", STR, None, "the refine target whose value changes"),
    _c("target_lo", BOOL, "bool", "a yes/no target's value at `lo` (null for a class target)"),
    _c("target_hi", BOOL, "bool", "a yes/no target's value at `hi` (null for a class target)"),
    _c("class_lo", STR, None, "a class target's class (`transfer`, `verdict`) at `lo` (null for a "
       "yes/no target)"),
    _c("class_hi", STR, None, "a class target's class at `hi` (null for a yes/no target)"),
    _c("case_id_lo", STR, None, "the case at `lo`"),
    _c("case_id_hi", STR, None, "the case at `hi`"),
    _c("n_cases_line", I64, "1", "cases on the line (grid and refinement)"),
)
"""The columns of boundary.parquet before the inputs (the fixed inputs of the line)."""

SENSITIVITY = (
    _c("output", STR, None, "the output (as named in the study file)", nullable=False),
    _c("method", STR, None, "`sobol` or `morris`"),
    _c("n_rows", I64, "1", "design rows"),
    _c("n_missing", I64, "1", "rows whose output is not finite (the indices are then null)"),
    _c("input", STR, None, "the sampled input", nullable=False),
    _c("S1", F64, "1", "sobol: the first-order index"),
    _c("S1_conf", F64, "1", "sobol: the half-width of its 95 % bootstrap interval"),
    _c("ST", F64, "1", "sobol: the total index"),
    _c("ST_conf", F64, "1", "sobol: the half-width of its 95 % bootstrap interval"),
    _c("mu", F64, None, "morris: the mean elementary effect per whole range of the input (the output's unit)"),
    _c("mu_star", F64, None, "morris: the mean absolute elementary effect (the output's unit)"),
    _c("mu_star_conf", F64, None, "morris: the half-width of its 95 % interval (the output's unit)"),
    _c("sigma", F64, None, "morris: the standard deviation of the elementary effects (the output's unit)"),
)
"""The columns of sensitivity.parquet."""

TRAJECTORY_DOCS = {
    "t": "output time, `t_k = k dt_out`",
    "v": "airspeed (state)", "theta": "flight-path angle (state)", "alpha": "angle of attack (state)",
    "q": "pitch rate (state)", "h": "altitude (state)", "dP": "nozzle deflection (state)",
    "pitch": "pitch attitude `theta + alpha`",
    "dm": "stabilizer deflection applied (law (12), limited)",
    "dm_cmd": "stabilizer deflection commanded by law (12) before the limit",
    "dP_rate": "nozzle rate applied (law (10) after the rate and position limits)",
    "theta_ref": "the reference `theta_m (1 + sin(omega t))`",
    "phi": "the solution of (5) for alpha on the front-side branch",
    "e_theta": "`theta - theta_ref`", "e_alpha": "`alpha - phi`",
    "e_pitch": "`pitch - pitch_ref`", "e_q": "`q - a4 e_pitch`",
    "V_clf": "canonical Lyapunov function `e_theta^2 + e_pitch^2`",
    "u_g": "wind along the flight path, positive as a headwind (0 in still air)",
    "w_g": "wind perpendicular to the path in the vertical plane, positive upward (0 in still air)",
    "alpha_a": "aerodynamic angle of attack `alpha + atan2(w_g, v + u_g)` (alpha in still air)",
    "v_a": "airspeed relative to the air `sqrt((v + u_g)^2 + w_g^2)` (v in still air)",
    "infeasible": "(5) had no root on the branch (phi clamped)",
    "dm_limited": "the stabilizer limit was active", "dP_limited": "a nozzle limit was active (position or rate)",
    "dP_pos_limited": "the nozzle was held at its position limit (dP_limited without it: the rate limit)",
}
"""What each trajectory column holds (its unit is :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`'s,
its type bool for :data:`clfstudy.trajectory.BOOL_COLUMNS`, else float64)."""


def _trajectory_rows() -> tuple[Column, ...]:
    return tuple(_c(name, BOOL if name in BOOL_COLUMNS else F64, unit, TRAJECTORY_DOCS.get(name, ""))
                 for name, unit in TRAJECTORY_COLUMNS.items())


# --------------------------------------------------------------------------- the tables
def inputs() -> tuple[Column, ...]:
    """The flat input columns (:func:`clfstudy.inputs.input_columns`, from the table of inputs):
    a number -> float64 in the study file's unit, a schedule -> ``list<list<float64>>``, a
    word-accepting leaf's ``_mode`` and any other leaf -> string."""
    kinds = {"number": F64, "schedule": SCHEDULE_TYPE, "string": STR, "mode": STR}
    out = []
    for name, kind, unit in input_columns():
        if kind == "mode":
            doc = f"how `{name[:-len(MODE_SUFFIX)]}` was given: the word (`ref`, `trim`) or `given`"
        elif kind == "schedule":
            doc = "the thrust steps; null when the thrust is constant"
        else:
            doc = "input"
        out.append(_c(name, kinds[kind], unit, doc))
    return tuple(out)


def input_names() -> list[str]:
    """The names of the flat input columns, in order."""
    return [c.name for c in inputs()]


INPUTS = "inputs"
"""The name of the family of input columns in :data:`TABLES` (generated by :func:`inputs`)."""

TABLES: dict[str, tuple[str, ...]] = {
    "runs": ("keys", INPUTS, "refine_round", "search_round", "runs"),
    "pairs": ("case_id", INPUTS, "refine_round", "search_round", "pair_figures"),
    "trajectories": ("keys", "trajectory"),
    "boundary": ("boundary", INPUTS),
    "sensitivity": ("sensitivity",),
}
"""Table -> its column families, in column order."""


def _family(name: str) -> tuple[Column, ...]:
    if name == INPUTS:
        return inputs()
    if name == "trajectory":
        return _trajectory_rows()
    return {"keys": KEYS, "case_id": KEYS[:1], "refine_round": (REFINE_ROUND,),
            "search_round": (SEARCH_ROUND,), "runs": RUNS,
            "pair_figures": PAIR_FIGURES, "boundary": BOUNDARY, "sensitivity": SENSITIVITY}[name]


@lru_cache(maxsize=None)
def columns(table: str) -> dict[str, Column]:
    """Name -> :class:`Column` of every column ``table`` may hold, in column order.

    Raises
    ------
    KeyError
        ``table`` is not one of :data:`TABLES`.
    """
    out: dict[str, Column] = {}
    for family in TABLES[table]:
        for col in _family(family):
            out.setdefault(col.name, col)
    return out


def column(table: str, name: str) -> Column:
    """The row of ``name`` in ``table``; :class:`UndeclaredColumn` when none declares it."""
    try:
        return columns(table)[name]
    except KeyError:
        raise UndeclaredColumn(name, table) from None


def _field(col: Column) -> pa.Field:
    meta = {b"unit": col.unit.encode()} if col.unit is not None else None
    return pa.field(col.name, col.type, nullable=col.nullable, metadata=meta)


def schema_of(table: str, names: Iterable[str] | None = None) -> pa.Schema:
    """The Arrow schema of ``table`` (all its columns, or those of ``names``, in the table's
    order), with the units as field metadata and as the JSON map under ``units``.

    Raises
    ------
    UndeclaredColumn
        A name of ``names`` that the table does not declare.
    """
    declared = columns(table)
    if names is None:
        chosen = list(declared.values())
    else:
        wanted = set(names)
        for name in wanted:
            if name not in declared:
                raise UndeclaredColumn(name, table)
        chosen = [c for c in declared.values() if c.name in wanted]
    units = {c.name: c.unit for c in chosen if c.unit is not None}
    return pa.schema([_field(c) for c in chosen], metadata={UNITS_KEY: json.dumps(units).encode()})


def unit_of(name: str) -> str | None:
    """The unit of a column of any output table (None for text, or a name none declares)."""
    for table in ("trajectories", "runs", "pairs", "boundary", "sensitivity"):
        col = columns(table).get(name)
        if col is not None:
            return col.unit
    return None


def schema_problem(table: str, schema: pa.Schema) -> str | None:
    """What is wrong with a table read back (its Arrow ``schema``) as the declared ``table``:
    a column no row declares, or one of another type; ``None`` when every column is declared
    with its type.  Columns may be missing (a study that does not compute them)."""
    declared = columns(table)
    for f in schema:
        col = declared.get(f.name)
        if col is None:
            return f"column {f.name!r} is not a column of {table} that this version writes"
        kind = f.type.value_type if pa.types.is_dictionary(f.type) else f.type
        if not kind.equals(col.type):
            return f"column {f.name!r} is {f.type}, where {table} has {col.type}"
    return None
