"""The tables of a results directory: column units, the Arrow tables of the part files, and the checks of a file before it is trusted.

Every column of known unit carries it twice: as Arrow field metadata
(``{"unit": ...}``) and in one plain JSON map, column -> unit, under the key
``units`` of the schema metadata (which Parquet stores as a key-value entry that
DuckDB's ``parquet_kv_metadata`` and polars' ``read_parquet_metadata`` show).
Columns are SI with angles in radians.

The input columns have one type in every study (:mod:`clfstudy.inputs`, from the leaf
table); a missing value is a null, never NaN or an empty string.  The table builders
turn what a worker computed (rows of figures, trajectories) into Arrow tables and
neither read nor write files.

:func:`verify_part` looks at one Parquet file the store wrote and says what is
wrong with it, or ``None``; :func:`entry_problem` says whether a name the store
owns holds what the store puts there (a regular file or a directory, never a
symbolic link).  Both only read; what to do about a problem is the caller's choice
(:func:`clfstudy.store.scan.prune_and_scan` re-runs the batch of a damaged part).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
import re
import stat
from typing import Any, Iterable, Mapping, Sequence, Collection

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..trajectory import BOOL_COLUMNS, TRAJECTORY_COLUMNS
from .integrity import VERIFY_PAGES

__all__ = ["unit_of", "with_units", "units", "TRAJECTORY_SCHEMA", "trajectory_table",
           "trajectories_table", "input_types", "rows_to_table", "UNITS_KEY", "column_type",
           "verify_part", "entry_problem", "read_checked"]


UNITS_KEY = b"units"
"""Schema (Parquet key-value) metadata key of the JSON map column -> unit."""


# --------------------------------------------------------------------------- units
# Every unit is declared where its column is computed: the inputs in the leaf table
# (:func:`clfstudy.inputs.input_units`), the trajectory columns in
# :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`, the run figures in
# :data:`clfstudy.runsummary.RUN_SUMMARY_UNITS`, the pair figures in
# :data:`clfstudy.adequacy.PAIR_UNITS`; here only the columns the store and the study
# searches add.
_EXACT_UNITS: dict[str, str] = {
    # boundary refinement and sensitivity (lo, hi, width, tolerance: the unit in `axis_unit`)
    "refine_round": "1", "search_round": "1", "n_cases_line": "1", "S1": "1", "S1_conf": "1", "ST": "1", "ST_conf": "1",
}


def unit_of(column: str) -> str | None:
    """The unit of a column of runs, pairs or trajectories, or ``None`` when unknown.

    Trajectory columns take theirs from :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.
    ``"1"`` marks a dimensionless number (tolerance units for the adequacy figures),
    ``"bool"`` a flag; text columns have none.
    """
    if column in TRAJECTORY_COLUMNS:
        return TRAJECTORY_COLUMNS[column]
    for table in (_input_units(), _figure_units(), _EXACT_UNITS):
        if column in table:
            return table[column]
    return None


_INPUT_UNITS: dict[str, str] | None = None
_FIGURE_UNITS: dict[str, str] | None = None


def _input_units() -> dict[str, str]:
    global _INPUT_UNITS
    if _INPUT_UNITS is None:
        from ..inputs import input_units

        _INPUT_UNITS = input_units()
    return _INPUT_UNITS


def _figure_units() -> dict[str, str]:
    global _FIGURE_UNITS
    if _FIGURE_UNITS is None:
        from ..adequacy import PAIR_UNITS
        from ..runsummary import LINEAR_PAIR_UNITS, RUN_SUMMARY_UNITS

        _FIGURE_UNITS = {**RUN_SUMMARY_UNITS, **PAIR_UNITS, **LINEAR_PAIR_UNITS}
    return _FIGURE_UNITS


def with_units(table: pa.Table) -> pa.Table:
    """``table`` with its units: ``{"unit": ...}`` field metadata on every column of known
    unit, and the JSON map column -> unit under :data:`UNITS_KEY` of the schema metadata."""
    fields, found = [], {}
    for f in table.schema:
        unit = unit_of(f.name)
        meta = dict(f.metadata or {})
        if unit is not None:
            meta[b"unit"] = unit.encode()
            found[f.name] = unit
        fields.append(f.with_metadata(meta) if meta else f)
    meta = dict(table.schema.metadata or {})
    meta[UNITS_KEY] = json.dumps(found).encode()
    return table.cast(pa.schema(fields, metadata=meta))


def units(schema: pa.Schema) -> dict[str, str]:
    """Column name -> unit, read back from the field metadata of ``schema``."""
    return {f.name: f.metadata[b"unit"].decode() for f in schema
            if f.metadata and b"unit" in f.metadata}


def _trajectory_schema() -> pa.Schema:
    fields = [pa.field("case_id", pa.string(), nullable=False),
              pa.field("model", pa.string(), nullable=False)]
    for name, unit in TRAJECTORY_COLUMNS.items():
        kind = pa.bool_() if name in BOOL_COLUMNS else pa.float64()
        fields.append(pa.field(name, kind, metadata={"unit": unit}))
    meta = {UNITS_KEY: json.dumps(dict(TRAJECTORY_COLUMNS)).encode()}
    return pa.schema(fields, metadata=meta)


TRAJECTORY_SCHEMA = _trajectory_schema()
"""Schema of a trajectory file: ``case_id``, ``model`` (a plain string, as in runs and
pairs), then :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`."""


def trajectory_table(case_id: str, result: Any, model: str | None = None) -> pa.Table:
    """One run's trajectory (a :class:`~clfstudy.trajectory.RunResult`) as a part-file table."""
    return trajectories_table([(case_id, result)], model=model)


def trajectories_table(runs: Sequence[tuple[str, Any]], model: str | None = None) -> pa.Table:
    """Several runs' trajectories, ``(case_id, RunResult)`` each, as one part-file table.

    Built column by column from the concatenated samples (one Arrow array per column,
    not per run: the per-run arrays cost as much as the simulation's output stage).
    ``model`` defaults to each result's own ``model``.  A sample the run does not have
    (a column it does not compute) is null; so is a NaN.
    """
    lengths = [len(result.columns["t"]) if "t" in result.columns else 0 for _, result in runs]
    n = sum(lengths)
    codes = pa.array(np.repeat(np.arange(len(runs), dtype=np.int32), lengths))

    def repeated(values: list[str]) -> pa.Array:
        if not runs:
            return pa.array([], pa.string())
        return pa.DictionaryArray.from_arrays(codes, pa.array(values, pa.string())).dictionary_decode()

    arrays = [repeated([case_id for case_id, _ in runs]),
              repeated([model or getattr(result, "model") for _, result in runs])]
    for f in TRAJECTORY_SCHEMA:
        if f.name in ("case_id", "model"):
            continue
        columns = [result.columns.get(f.name) for _, result in runs]
        if f.type == pa.bool_():
            if all(c is not None for c in columns):
                values = np.concatenate(columns).astype(bool, copy=False) if columns else np.empty(0, bool)
                arrays.append(pa.array(values, pa.bool_()))
                continue
            missing = np.concatenate([np.zeros(length, bool) if c is not None else np.ones(length, bool)
                                      for c, length in zip(columns, lengths)])
            values = np.concatenate([np.asarray(c, bool) if c is not None else np.zeros(length, bool)
                                     for c, length in zip(columns, lengths)])
            arrays.append(pa.array(values, pa.bool_(), mask=missing))
            continue
        values = np.concatenate([np.asarray(c, np.float64) if c is not None else np.full(length, np.nan)
                                 for c, length in zip(columns, lengths)]) if runs else np.empty(n)
        nan = np.isnan(values)
        arrays.append(pa.array(values, pa.float64(), mask=nan if nan.any() else None))  # NaN -> null
    return pa.Table.from_arrays(arrays, schema=TRAJECTORY_SCHEMA)


# --------------------------------------------------------------------------- rows
def input_types(cases: Iterable[Any] = ()) -> dict[str, pa.DataType]:
    """One Arrow type per flat input column, the same for every study.

    The input columns of the leaf table (:func:`clfstudy.inputs.input_arrow_types`)
    have fixed types; a key of ``Case.inputs`` that is not a leaf of the table (a
    custom case function's input) is typed over all ``cases``: all bool -> bool, all
    int -> int64, all numbers -> float64, anything else -> string.
    """
    from ..inputs import input_arrow_types

    fixed = input_arrow_types()
    kinds: dict[str, set] = {}
    for case in cases:
        for key, value in case.inputs.items():
            if key in fixed:
                continue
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
    return {**fixed, **out}


def _missing(value: Any) -> Any:
    """None for a missing value (NaN, an empty string), also inside lists; else the value."""
    kind = type(value)
    if kind is float:
        return None if value != value else value
    if kind is list or kind is tuple:
        if all(type(v) is float for v in value):  # the lists of the T3 columns: one pass
            return [None if v != v else v for v in value]
        return [_missing(v) for v in value]
    if isinstance(value, (float, np.floating)) and math.isnan(value):
        return None
    if isinstance(value, str) and not value:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_missing(v) for v in value]
    return value


_FLOATS = frozenset({float, int, np.float64, type(None)})
"""Value types of a column built through numpy (None and NaN become nulls)."""


def _floats(values: list) -> np.ndarray | None:
    """``values`` as float64 (None as NaN) when every one is a float, an int or None; else None."""
    if not all(type(v) in _FLOATS for v in values):
        return None
    return np.array([math.nan if v is None else v for v in values], dtype=np.float64)


def _column(values: list, kind: pa.DataType | None) -> pa.Array:
    if kind is None or pa.types.is_floating(kind):  # the figures: most columns, a fast path
        floats = _floats(values)
        if floats is not None and (kind is not None or any(type(v) is float for v in values)):
            nan = np.isnan(floats)
            return pa.array(floats, pa.float64(), mask=nan if nan.any() else None)
    values = [_missing(v) for v in values]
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


# Types of the run and pair columns that must not depend on the values of one study
# (an all-null column would otherwise be typed null, and a text column of one study
# could not be concatenated with another's).  Exact names, then patterns; a column of
# none of these that is null throughout is float64.
_EXACT_TYPES: dict[str, pa.DataType] = {
    "case_id": pa.string(), "model": pa.string(), "status": pa.string(), "message": pa.string(),
    "reason": pa.string(), "outcome": pa.string(), "method": pa.string(), "kernel_hash": pa.string(), "metric_hash": pa.string(),
    "t_final": pa.float64(), "wall_s": pa.float64(),
    "n_rhs": pa.int64(), "n_steps": pa.int64(), "n_rejected": pa.int64(),
    # the spectra's lists (native nested Arrow lists: per compared time the eigenvalues; T3's of
    # A_cl, the canonical diagnostic's of J_e)
    **{f"{prefix}_times": pa.list_(pa.float64()) for prefix in ("T3", "canonical")},
    **{f"{prefix}_eig_{part}_{model}": pa.list_(pa.list_(pa.float64())) for prefix in ("T3", "canonical")
       for part in ("re", "im") for model in ("simplified", "full")},
    "T3_n_times": pa.int64(), "T3_excluded": pa.int64(), "canonical_n_times": pa.int64(),
}
_PATTERN_TYPES: tuple[tuple[re.Pattern, pa.DataType], ...] = tuple(
    (re.compile(p), t) for p, t in (
        (r"^(status|message|reason)_", pa.string()),
        (r"^outcome_", pa.string()),
        (r"^T2_first_limit_", pa.string()),
        (r"^(transfer|verdict)$", pa.string()),
        (r"_pass$", pa.bool_()),
        (r"^(bounded|equivalent|adequate|near_fold)$", pa.bool_()),
        (r"^eigen_criterion(_simplified|_full)?$", pa.bool_()),  # null without a valid time
    ))


def column_type(column: str) -> pa.DataType | None:
    """The fixed type of a run / pair column, or None when its values decide."""
    if column in _EXACT_TYPES:
        return _EXACT_TYPES[column]
    for pattern, kind in _PATTERN_TYPES:
        if pattern.search(column):
            return kind
    return None


def rows_to_table(rows: Sequence[Mapping[str, Any]], *,
                  types: Mapping[str, pa.DataType] | None = None) -> pa.Table:
    """Rows (dicts) -> an Arrow table with units.

    Columns are the union of the rows' keys in order of first appearance (a key
    missing from a row is null, and so are NaN and empty strings).  ``types`` fixes
    the type of some columns.
    """
    names: dict[str, None] = {}
    for row in rows:
        for key in row:
            names.setdefault(key, None)
    types = types or {}
    arrays = []
    for name in names:
        array = _column([row.get(name) for row in rows], types.get(name) or column_type(name))
        if pa.types.is_null(array.type):
            array = array.cast(pa.float64())
        arrays.append(array)
    return with_units(pa.Table.from_arrays(arrays, names=list(names)))


def entry_problem(path: Path, *, directory: bool = False) -> str | None:
    """What is wrong with ``path`` as an entry the store writes, or ``None`` (also when absent).

    Parameters
    ----------
    path : Path
    directory : bool
        Whether the store puts a directory there (else a regular file).
    """
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(info.st_mode):
        return "is a symbolic link (clfstudy never follows links in a results directory)"
    if directory and not stat.S_ISDIR(info.st_mode):
        return "is not a directory (clfstudy writes a directory there)"
    if not directory and not stat.S_ISREG(info.st_mode):
        kind = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        return f"is {kind} (clfstudy writes a file there)"
    return None


def verify_part(path: Path, expected_case_ids: Collection[str] | None = None, *,
                rows: int | None = None, schema: pa.Schema | None = None) -> str | None:
    """What is wrong with the Parquet part ``path``, or ``None`` when it can be trusted.

    Checks, in order: a regular file (not a link), a readable Parquet footer, the
    column names and types (``schema``, when given; metadata aside), the row count
    (``rows``, when given) and that every ``case_id`` is one of ``expected_case_ids``
    (when given); the ``case_id`` column is decoded in full.

    Returns
    -------
    str or None
        A short reason ("missing", "truncated or not a Parquet file", ...).
    """
    if not os.path.lexists(path):
        return "missing"
    problem = entry_problem(path)
    if problem:
        return problem
    if os.lstat(path).st_size == 0:
        return "empty (0 bytes)"
    try:
        if schema is not None and not pq.read_schema(path).equals(schema):
            return "not of the schema this version writes"
        part = pq.ParquetFile(path, read_dictionary=["case_id"], **VERIFY_PAGES)
        if rows is not None and part.metadata.num_rows != rows:
            return f"holds {part.metadata.num_rows} rows, expected {rows}"
        ids = part.read(columns=["case_id"]).column("case_id")
        found: set = set()
        for chunk in ids.chunks:  # the distinct ids of each chunk, not every row's
            found.update((chunk.dictionary if pa.types.is_dictionary(chunk.type) else chunk.unique())
                         .to_pylist())
    except (pa.ArrowException, OSError, ValueError, KeyError) as exc:
        reason = (str(exc).splitlines() or [type(exc).__name__])[0].split(". ")[0]
        return f"truncated or not a Parquet file: {reason[:100]}"
    if expected_case_ids is not None:
        unknown = found - set(expected_case_ids)
        if unknown:
            return f"holds {len(unknown)} case(s) that do not belong to its batch"
    return None


def read_checked(path: Path, columns: list[str] | None = None) -> pa.Table:
    """``pq.read_table(path)``, with any decoding failure raised as :class:`ValueError` naming
    the file (a part damaged after it was verified)."""
    problem = entry_problem(path)
    if problem:
        raise ValueError(f"{path} {problem}")
    try:
        return pq.read_table(path, columns=columns, **VERIFY_PAGES)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise ValueError(f"{path} is damaged ({str(exc).splitlines()[0][:120]})") from None
