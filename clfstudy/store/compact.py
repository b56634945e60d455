"""Compaction of a completed study: a few trajectory files per model, and no ``parts/``.

While a study runs, every batch writes one trajectory part per model (the resume state
is in those files).  Once the study is complete (``runs.parquet`` and ``pairs.parquet``
written, the manifest says ``complete``), :func:`compact` rewrites the trajectories as
``trajectories/<model>/data-<k>.parquet``: the cases are sorted by ``case_id`` in chunks
of the file (each case's rows in ``t`` order), every row group holds whole cases and
carries ``case_id`` statistics, so a reader filtering on ``case_id`` opens one row group
per chunk.  It is one
separate step and atomic as seen from the directory:

1. the compacted files are written and fsynced under ``.trajectories-compact/``;
2. ``trajectories/`` is renamed to ``.trajectories-old/`` and the staging directory to
   ``trajectories/`` (the swap), then the old one is removed;
3. ``parts/`` is renamed to ``.parts-old/`` and removed.

:func:`recover` (called before compacting, and by the runner before a run) finishes
or undoes an interrupted compaction: a staging directory beside an intact
``trajectories/`` is dropped, a swap cut between its two renames is completed, and the
``.old`` directories are removed.  A completed, compacted directory
(:func:`is_compacted`) is left as it is by a new run of the same study.
"""
from __future__ import annotations

import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .atomic import COMPRESSION, STATISTICS_COLUMNS, dictionary_array, fsync_dir
from ..trajectory import MODELS
from .resultsdir import ResultsDir
from .schema import TRAJECTORY_SCHEMA

__all__ = ["compact", "recover", "is_compacted", "ROW_GROUP_BYTES", "CHUNK_BYTES", "FILE_BYTES",
           "STAGING_DIR", "OLD_TRAJECTORIES_DIR", "OLD_PARTS_DIR", "DATA_PREFIX"]

ROW_GROUP_BYTES = 4 << 20
"""Target uncompressed size of a row group [bytes] (whole cases; about 35 nominal runs): small
enough that a filtered read of one case decodes little, large enough for scans."""
CHUNK_BYTES = 32 << 20
"""Uncompressed bytes of trajectories sorted together (the memory compaction needs per model)."""
FILE_BYTES = 1 << 30
"""Target uncompressed size of a compacted file [bytes] (about 9000 nominal runs): a study of
tens of thousands of cases has a few files per model."""
STAGING_DIR = ".trajectories-compact"
OLD_TRAJECTORIES_DIR = ".trajectories-old"
OLD_PARTS_DIR = ".parts-old"
DATA_PREFIX = "data-"
"""Compacted files are ``<model>/data-<k>.parquet`` (part files are ``part-<batch>``)."""


def _row_bytes() -> int:
    return sum(8 if pa.types.is_floating(f.type) else 1 if pa.types.is_boolean(f.type) else 24
               for f in TRAJECTORY_SCHEMA)


def _part_paths(rd: ResultsDir, model: str) -> list[Path]:
    d = rd.model_dir(model)
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def is_compacted(rd: ResultsDir) -> bool:
    """Whether the trajectories are compacted and ``parts/`` is gone (a finished directory)."""
    if rd.parts.exists() or (rd.root / STAGING_DIR).exists():
        return False
    return not any(_part_paths(rd, m) for m in _models(rd))


def _models(rd: ResultsDir) -> list[str]:
    found = [p.name for p in rd.trajectories.iterdir() if p.is_dir()] if rd.trajectories.is_dir() else []
    return [m for m in MODELS if m in found] + sorted(m for m in found if m not in MODELS)


def _rmtree(path: Path) -> None:
    """Remove a directory of the store: only the files it wrote, known by name (a file
    that is not one of them, and its directory, stay, with a warning)."""
    ResultsDir.remove_owned_tree(path)


def recover(rd: ResultsDir) -> None:
    """Finish or undo an interrupted compaction (see the module docstring)."""
    staging, old = rd.root / STAGING_DIR, rd.root / OLD_TRAJECTORIES_DIR
    if staging.exists() and not rd.trajectories.exists() and old.exists():
        os.replace(staging, rd.trajectories)  # the swap was cut between its two renames
        fsync_dir(rd.root)
    _rmtree(staging)
    _rmtree(old)
    _rmtree(rd.root / OLD_PARTS_DIR)


def _sorted_by_case(chunk: list[pa.Table]) -> tuple[pa.Table, np.ndarray]:
    """The rows of ``chunk`` with the cases in case_id order (each case's rows stay in t
    order), and the row index where each case ends."""
    table = pa.concat_tables(chunk, promote_options="permissive")
    if table.schema != TRAJECTORY_SCHEMA:
        table = table.cast(TRAJECTORY_SCHEMA)
    ids = table.column("case_id").combine_chunks().dictionary_encode()
    codes = ids.indices.to_numpy()
    if not len(codes):
        return table, np.empty(0, dtype=np.int64)
    # each case's rows are contiguous and in time order: sort the cases, not the rows
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    ends = np.r_[starts[1:], len(codes)]
    names = np.asarray(ids.dictionary.to_pylist(), dtype=object)[codes[starts]]
    order = np.argsort(names, kind="stable")
    index = np.concatenate([np.arange(starts[i], ends[i]) for i in order])
    return table.take(pa.array(index)), np.cumsum((ends - starts)[order])


def _write_model(parts: Sequence[Path], out_dir: Path) -> int:
    """Compacted files of one model from its parts (in case order); returns the files written.

    The parts are read in chunks of about :data:`CHUNK_BYTES`; a chunk's cases are sorted
    by id and cut into row groups of whole cases, so memory stays bounded and a row group's
    ``case_id`` range is a narrow slice of the id space (a filter opens one row group per
    chunk).  A file takes chunks up to about :data:`FILE_BYTES`.
    """
    row_bytes = _row_bytes()
    rows_per_group = max(1, ROW_GROUP_BYTES // row_bytes)
    rows_per_chunk = max(rows_per_group, CHUNK_BYTES // row_bytes)
    rows_per_file = max(rows_per_chunk, FILE_BYTES // row_bytes)
    out_dir.mkdir(parents=True, exist_ok=True)
    state = {"files": 0, "rows": 0, "writer": None, "fh": None}

    def close_file() -> None:
        if state["writer"] is not None:
            state["writer"].close()
            state["fh"].flush()
            os.fsync(state["fh"].fileno())
            state["fh"].close()
            state["writer"], state["fh"], state["rows"] = None, None, 0
            state["files"] += 1

    def write(chunk: list[pa.Table]) -> None:
        table, case_ends = _sorted_by_case(chunk)
        if state["writer"] is None:
            state["fh"] = open(out_dir / f"{DATA_PREFIX}{state['files']:04d}.parquet", "wb")
            state["writer"] = pq.ParquetWriter(
                state["fh"], TRAJECTORY_SCHEMA, compression=COMPRESSION,
                use_dictionary=dictionary_array(table),
                write_statistics=[c for c in STATISTICS_COLUMNS if c in table.column_names])
        start = 0
        while start < table.num_rows:
            # the first case end at or after the target size: a case never spans two row groups
            k = int(np.searchsorted(case_ends, min(table.num_rows, start + rows_per_group)))
            stop = int(case_ends[min(k, len(case_ends) - 1)])
            state["writer"].write_table(table.slice(start, stop - start), row_group_size=stop - start)
            start = stop
        state["rows"] += table.num_rows
        if state["rows"] >= rows_per_file:
            close_file()

    chunk: list[pa.Table] = []
    n_chunk = 0
    try:
        for part in parts:
            table = pq.read_table(part)
            chunk.append(table)
            n_chunk += table.num_rows
            if n_chunk >= rows_per_chunk:
                write(chunk)
                chunk, n_chunk = [], 0
        if chunk:
            write(chunk)
        close_file()
    finally:
        if state["fh"] is not None:
            state["fh"].close()
    fsync_dir(out_dir)
    return state["files"]


def compact(rd: ResultsDir) -> dict[str, int]:
    """Compact the trajectories of a completed study and remove ``parts/``.

    Call it only once ``runs.parquet`` / ``pairs.parquet`` and the ``complete`` manifest
    are written: afterwards the part files (the resume state) are gone.

    Returns
    -------
    dict of str to int
        Model -> number of compacted files (empty when there was nothing to compact).
    """
    recover(rd)
    staging = rd.root / STAGING_DIR
    counts: dict[str, int] = {}
    models = _models(rd)
    if any(_part_paths(rd, m) for m in models):
        staging.mkdir()

        def one(model: str) -> None:
            parts = _part_paths(rd, model)
            if parts:
                counts[model] = _write_model(parts, staging / model)
            else:
                shutil.copytree(rd.model_dir(model), staging / model)

        # one thread per model: Arrow and Parquet release the GIL, and the workers are idle now
        with ThreadPoolExecutor(max_workers=max(1, len(models))) as pool:
            list(pool.map(one, models))
        pa.default_memory_pool().release_unused()  # the chunks' memory back to the system
        fsync_dir(staging)
        old = rd.root / OLD_TRAJECTORIES_DIR
        os.replace(rd.trajectories, old)
        os.replace(staging, rd.trajectories)
        fsync_dir(rd.root)
        ResultsDir.move_foreign(old, rd.trajectories)  # the user's files stay where they were
        _rmtree(old)
    if rd.parts.exists():
        os.replace(rd.parts, rd.root / OLD_PARTS_DIR)
        fsync_dir(rd.root)
        _rmtree(rd.root / OLD_PARTS_DIR)
    return counts
