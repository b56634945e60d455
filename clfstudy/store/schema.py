"""Column units and the Arrow tables of the part files.

Every trajectory column carries its unit as Arrow field metadata
(``{"unit": ...}``), and so do the runs and pairs columns whose unit is known
(:func:`unit_of`).  Columns are SI with angles in radians.

This module turns what a worker computed (rows of figures, trajectories) into
Arrow tables; it neither reads nor writes files.
"""
from __future__ import annotations

import json
import re
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa

from ..trajectory import BOOL_COLUMNS, TRAJECTORY_COLUMNS

__all__ = [
    "unit_of", "with_units", "units", "TRAJECTORY_SCHEMA", "trajectory_table",
    "trajectories_table", "input_types", "rows_to_table",
]


# --------------------------------------------------------------------------- units
# Inputs (dotted case-tree names) and run/pair figures whose unit is fixed.
_EXACT_UNITS: dict[str, str] = {
    "aircraft.mass": "kg", "aircraft.wing_area": "m^2", "aircraft.chord": "m",
    "aircraft.Izz": "kg m^2", "aircraft.x_P": "m", "aircraft.y_P": "m",
    "aircraft.CY_alpha": "1", "aircraft.CY_dm": "1", "aircraft.CX0": "1", "aircraft.k": "1",
    "aircraft.Cm_alpha": "1", "aircraft.Cm_dm": "1", "aircraft.Cm_q": "1",
    "engine.thrust": "N", "engine.schedule": "[[s, N], ...] (JSON)",
    "atmosphere.rho_scale": "1",
    "limits.dm_max_deg": "deg", "limits.dP_max_deg": "deg", "limits.dP_rate_max_deg_s": "deg/s",
    "maneuver.theta_m_deg": "deg", "maneuver.omega": "rad/s", "maneuver.pitch_ref_deg": "deg",
    "initial.v": "m/s", "initial.h": "m", "initial.theta_deg": "deg", "initial.alpha_deg": "deg",
    "initial.q": "rad/s", "initial.dP": "rad",
    "simulation.t_end": "s", "simulation.dt_out": "s", "simulation.rtol": "1",
    "simulation.atol": "1",
    "t_final": "s", "wall_s": "s", "ftle": "1/s", "n_rhs": "1", "n_steps": "1", "n_rejected": "1",
    "B2": "1", "B4": "1",
}
# (pattern, unit), first match wins; for figures whose exact name the pipeline chooses.
_PATTERN_UNITS: tuple[tuple[re.Pattern, str], ...] = tuple((re.compile(p), u) for p, u in (
    (r"_pass$", "bool"),
    (r"^(bounded|equivalent|adequate)$", "bool"),
    (r"^B1(_|$)", "1"),                       # tolerance units
    (r"^B3_", "1"),
    (r"^T2_V_", "1"),                         # V in tolerance units
    (r"^T2_decay_", "1/s"),
    (r"^T4_ftle_", "1/s"),
    (r"^T5_overshoots_", "1"),
    (r"^T3_(compared|mismatches)$", "1"),
    (r"(^|_)(frac|fraction)(_|$)", "1"),
    (r"(^|_)wall(_s)?(_|$)", "s"),
    (r"(^|_)e_q(_|$)", "rad/s"),
    (r"(^|_)e_(theta|pitch|alpha)(_|$)", "rad"),
))


def unit_of(column: str) -> str | None:
    """The unit of a column of runs, pairs or trajectories, or ``None`` when unknown.

    Trajectory columns take theirs from :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.
    ``"1"`` marks a dimensionless number (tolerance units for the adequacy figures).
    """
    if column in TRAJECTORY_COLUMNS:
        return TRAJECTORY_COLUMNS[column]
    if column in _EXACT_UNITS:
        return _EXACT_UNITS[column]
    if column.startswith("gains."):
        return "1/s"  # the gains a1..a4 are the rates of the error dynamics
    for pattern, unit in _PATTERN_UNITS:
        if pattern.search(column):
            return unit
    return None


def with_units(table: pa.Table) -> pa.Table:
    """``table`` with ``{"unit": ...}`` field metadata on every column of known unit."""
    fields = []
    for f in table.schema:
        unit = unit_of(f.name)
        meta = dict(f.metadata or {})
        if unit is not None:
            meta[b"unit"] = unit.encode()
        fields.append(f.with_metadata(meta) if meta else f)
    return table.cast(pa.schema(fields, metadata=table.schema.metadata))


def units(schema: pa.Schema) -> dict[str, str]:
    """Column name -> unit, read back from the field metadata of ``schema``."""
    return {f.name: f.metadata[b"unit"].decode() for f in schema
            if f.metadata and b"unit" in f.metadata}


def _trajectory_schema() -> pa.Schema:
    fields = [pa.field("case_id", pa.string(), nullable=False)]
    for name, unit in TRAJECTORY_COLUMNS.items():
        kind = pa.bool_() if name in BOOL_COLUMNS else pa.float64()
        fields.append(pa.field(name, kind, metadata={"unit": unit}))
    return pa.schema(fields)


TRAJECTORY_SCHEMA = _trajectory_schema()
"""Schema of a trajectory part file.  ``model`` is not stored in the files: it is
the hive partition key (``trajectories/model=<m>/``) and comes back on reading."""


def trajectory_table(case_id: str, result: Any) -> pa.Table:
    """One run's trajectory (a :class:`~clfstudy.trajectory.RunResult`) as a part-file table."""
    return trajectories_table([(case_id, result)])


def trajectories_table(runs: Sequence[tuple[str, Any]]) -> pa.Table:
    """Several runs' trajectories, ``(case_id, RunResult)`` each, as one part-file table.

    Built column by column from the concatenated samples (one Arrow array per column,
    not per run: the per-run arrays cost as much as the simulation's output stage).
    """
    lengths = [len(result.columns["t"]) if "t" in result.columns else 0 for _, result in runs]
    n = sum(lengths)
    codes = np.repeat(np.arange(len(runs), dtype=np.int32), lengths)
    ids = pa.array([case_id for case_id, _ in runs], pa.string())
    arrays = [pa.DictionaryArray.from_arrays(pa.array(codes), ids).dictionary_decode()
              if runs else pa.array([], pa.string())]
    for f in TRAJECTORY_SCHEMA:
        if f.name == "case_id":
            continue
        kind = bool if f.type == pa.bool_() else np.float64
        parts = [np.asarray(result.columns[f.name], dtype=kind) if f.name in result.columns
                 else np.full(length, np.nan) for (_, result), length in zip(runs, lengths)]
        arrays.append(pa.array(np.concatenate(parts) if parts else np.empty(n, dtype=kind)))
    return pa.Table.from_arrays(arrays, schema=TRAJECTORY_SCHEMA)


# --------------------------------------------------------------------------- rows
def input_types(cases: Iterable[Any]) -> dict[str, pa.DataType]:
    """One Arrow type per flat input over all ``cases`` (``Case.inputs``).

    Fixed before the first job so that every part file of a study types its input
    columns alike: all bool -> bool, all int -> int64, all numbers -> float64,
    anything else -> string.
    """
    kinds: dict[str, set] = {}
    for case in cases:
        for key, value in case.inputs.items():
            if value is None:
                kind = "null"
            elif isinstance(value, (bool, np.bool_)):
                kind = "bool"
            elif isinstance(value, (int, np.integer)):
                kind = "int"
            elif isinstance(value, (float, np.floating)):
                kind = "float"
            else:
                kind = "str"
            kinds.setdefault(key, set()).add(kind)
    out = {}
    for key, ks in kinds.items():
        ks = ks - {"null"}
        if not ks:
            out[key] = pa.null()
        elif ks == {"bool"}:
            out[key] = pa.bool_()
        elif ks == {"int"}:
            out[key] = pa.int64()
        elif ks <= {"int", "float"}:
            out[key] = pa.float64()
        else:
            out[key] = pa.string()
    return out


def _column(values: list, kind: pa.DataType | None) -> pa.Array:
    if kind is not None:
        if pa.types.is_string(kind):
            values = [None if v is None else (v if isinstance(v, str) else json.dumps(v)
                                              if isinstance(v, (list, dict)) else str(v))
                      for v in values]
        return pa.array(values, type=kind)
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        # Mixed kinds (e.g. a number and a word): keep every value, as text.
        return pa.array([None if v is None else str(v) for v in values], pa.string())


def rows_to_table(rows: Sequence[Mapping[str, Any]], *,
                  types: Mapping[str, pa.DataType] | None = None) -> pa.Table:
    """Rows (dicts) -> an Arrow table with units.

    Columns are the union of the rows' keys in order of first appearance (a key
    missing from a row is null).  ``types`` fixes the type of some columns.
    """
    names: dict[str, None] = {}
    for row in rows:
        for key in row:
            names.setdefault(key, None)
    types = types or {}
    arrays = [_column([row.get(name) for row in rows], types.get(name)) for name in names]
    return with_units(pa.Table.from_arrays(arrays, names=list(names)))
