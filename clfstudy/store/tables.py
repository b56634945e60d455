"""The tables of a results directory: column units, the Arrow tables of the part files, and the checks of a file before it is trusted.

Every column of known unit carries it twice: as Arrow field metadata
(``{"unit": ...}``) and in one plain JSON map, column -> unit, under the key
``units`` of the schema metadata (which Parquet stores as a key-value entry that
DuckDB's ``parquet_kv_metadata`` and polars' ``read_parquet_metadata`` show).
Columns are SI with angles in radians.

Every column has one type in every study, declared with its unit and nullability in
the table of outputs (:mod:`clfstudy.store.schema`; the input columns from the table of
inputs); a missing value is a null, never NaN or an empty string.  The table builders
turn what a worker computed (rows of figures, trajectories) into Arrow tables of the
declared schema and neither read nor write files.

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
import stat
from typing import Any, Mapping, Sequence, Collection

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from . import schema
from .integrity import VERIFY_PAGES
from .schema import UNITS_KEY

__all__ = ["unit_of", "with_units", "units", "TRAJECTORY_SCHEMA", "trajectory_table",
           "trajectories_table", "input_types", "rows_to_table", "UNITS_KEY",
           "verify_part", "entry_problem", "read_checked"]




# --------------------------------------------------------------------------- units
# Every column's type, unit and nullability is a row of the table of outputs
# (:mod:`clfstudy.store.schema`); nothing here infers a type from values.
def unit_of(column: str) -> str | None:
    """The unit of a column of runs, pairs, trajectories, boundary or sensitivity (a row of
    :mod:`clfstudy.store.schema`), or ``None`` for text and for a name no row declares.

    ``"1"`` marks a dimensionless number (tolerance units for the adequacy figures),
    ``"bool"`` a flag.
    """
    return schema.unit_of(column)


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


TRAJECTORY_SCHEMA = schema.schema_of("trajectories")
"""Schema of a trajectory file: ``case_id``, ``model`` (a plain string, as in runs and
pairs), then :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS` (the rows of
:mod:`clfstudy.store.schema`)."""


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
def input_types() -> dict[str, pa.DataType]:
    """One Arrow type per flat input column (and ``refine_round``), the same for every study:
    the rows of :mod:`clfstudy.store.schema` (from the table of inputs)."""
    return {name: col.type for name, col in schema.columns("runs").items()
            if name in schema.input_names() or name == "refine_round"}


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


def _column(values: list, field: pa.Field, table: str) -> pa.Array:
    """The values of one declared column as an Arrow array of its declared type."""
    kind = field.type
    if pa.types.is_floating(kind):  # the figures: most columns, a fast path
        floats = _floats(values)
        if floats is not None:
            nan = np.isnan(floats)
            array = pa.array(floats, kind, mask=nan if nan.any() else None)
            return _nulls_checked(array, field, table)
    values = [_missing(v) for v in values]
    if pa.types.is_string(kind):
        values = [None if v is None else (v if isinstance(v, str) else json.dumps(v)
                                          if isinstance(v, (list, dict)) else str(v))
                  for v in values]
    try:
        array = pa.array(values, type=kind)
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError, OverflowError) as exc:
        bad = next((v for v in values if v is not None), None)
        raise ValueError(f"column {field.name!r} of {table} is declared {kind} in {schema.SCHEMA_FILE}, "
                         f"but a value is {bad!r} ({str(exc).splitlines()[0][:120]})") from None
    return _nulls_checked(array, field, table)


def _nulls_checked(array: pa.Array, field: pa.Field, table: str) -> pa.Array:
    if not field.nullable and array.null_count:
        raise ValueError(f"column {field.name!r} of {table} is null in {array.null_count} row(s), "
                         f"but it is declared not nullable in {schema.SCHEMA_FILE}")
    return array


def rows_to_table(rows: Sequence[Mapping[str, Any]], *, table: str,
                  types: Mapping[str, pa.DataType] | None = None) -> pa.Table:
    """Rows (dicts) -> an Arrow table of the declared ``table`` (``runs``, ``pairs``,
    ``boundary``, ``sensitivity``), with units.

    The columns are those the rows have, in the table's order, each of its declared type
    (:func:`clfstudy.store.schema.schema_of`): a key missing from a row is null, and so are
    NaN and empty strings.

    Parameters
    ----------
    rows : sequence of mappings
    table : str
        The declared table the rows belong to.
    types : mapping, optional
        Types the caller expects for some columns: each must be the declared one.

    Raises
    ------
    clfstudy.store.schema.UndeclaredColumn
        A row has a column no row of the table of outputs declares (it names the column
        and the file where its row goes).
    ValueError
        A value that is not of its column's declared type, or a null where none may be.
    """
    names: dict[str, None] = {}
    for row in rows:
        for key in row:
            names.setdefault(key, None)
    declared = schema.schema_of(table, names)
    for name, kind in (types or {}).items():
        if name in names and not declared.field(name).type.equals(kind):
            raise ValueError(f"column {name!r} of {table}: {kind} expected by the caller, "
                             f"{declared.field(name).type} declared in {schema.SCHEMA_FILE}")
    arrays = [_column([row.get(f.name) for row in rows], f, table) for f in declared]
    return pa.Table.from_arrays(arrays, schema=declared)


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
