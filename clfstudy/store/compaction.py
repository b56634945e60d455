"""Compaction of a completed study: its trajectory parts joined by pyarrow into a few files per model, atomically, and ``parts/`` removed.

While a study runs, every batch writes one trajectory part per model (the resume state
is in those files): its cases sorted by ``case_id`` (each case's rows in ``t`` order), in
row groups of whole cases of about :data:`~clfstudy.store.writer.ROW_GROUP_BYTES`, with
``case_id`` statistics.  Once the study is complete (``runs.parquet`` and
``pairs.parquet`` written, the manifest says ``complete``), :func:`compact` copies each
model's parts, in batch order, row group by row group (``read_row_group`` then
``ParquetWriter.write_table`` with the parts' own writer options, the models in threads)
into ``trajectories/<model>/data-<k>.parquet``.  Every row group of a compacted file is
one row group of a part, so a reader filtering on ``case_id`` opens at most one row
group per batch; pyarrow writes every offset, statistic and index of the new file
itself.  It is one separate step and atomic as seen from the directory:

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

from concurrent.futures import ThreadPoolExecutor
import os
from pathlib import Path
import shutil
from typing import Any, Sequence

import pyarrow.parquet as pq

from ..trajectory import MODELS
from .directory import ResultsDir
from .durable import ResultsError, fsync_dir
from .names import DATA_PREFIX, OLD_PARTS_DIR, OLD_TRAJECTORIES_DIR, STAGING_DIR
from .tables import TRAJECTORY_SCHEMA
from .tree import move_foreign, remove_owned_tree
from .writer import trajectory_writer

__all__ = ["compact", "recover", "is_compacted", "FILE_BYTES"]

FILE_BYTES = 1 << 30
"""Target size of a compacted file [bytes] (parts are joined while the file is smaller; about
14000 nominal runs): a study of tens of thousands of cases has a few files per model."""


def _part_paths(rd: ResultsDir, model: str) -> list[Path]:
    d = rd.model_dir(model)
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def _models(rd: ResultsDir) -> list[str]:
    found = [p.name for p in rd.trajectories.iterdir() if p.is_dir()] if rd.trajectories.is_dir() else []
    return [m for m in MODELS if m in found] + sorted(m for m in found if m not in MODELS)


def is_compacted(rd: ResultsDir) -> bool:
    """Whether the trajectories are compacted and ``parts/`` is gone (a finished directory)."""
    if rd.parts.exists() or (rd.root / STAGING_DIR).exists():
        return False
    return not any(_part_paths(rd, m) for m in _models(rd))


def recover(rd: ResultsDir) -> None:
    """Finish or undo an interrupted compaction (see the module docstring)."""
    staging, old = rd.root / STAGING_DIR, rd.root / OLD_TRAJECTORIES_DIR
    if staging.exists() and not rd.trajectories.exists() and old.exists():
        os.replace(staging, rd.trajectories)  # the swap was cut between its two renames
        fsync_dir(rd.root)
    remove_owned_tree(staging)
    remove_owned_tree(old)
    remove_owned_tree(rd.root / OLD_PARTS_DIR)


def _join(parts: Sequence[Path], out: Path) -> None:
    """The row groups of ``parts``, in order, copied into the new file ``out`` (fsynced).

    Raises
    ------
    ResultsError
        When a part is not of the trajectory schema (damaged after the resume scan checked it).
    """
    with open(out, "wb") as fh:
        with trajectory_writer(fh) as writer:
            for part in parts:
                source = pq.ParquetFile(part)
                if not source.schema_arrow.equals(TRAJECTORY_SCHEMA):
                    raise ResultsError(f"{part} is not of the trajectory schema of this version; run the "
                                       f"same command again (its batch is recomputed)")
                for g in range(source.metadata.num_row_groups):
                    group = source.read_row_group(g)
                    writer.write_table(group, row_group_size=max(1, group.num_rows))
        fh.flush()
        os.fsync(fh.fileno())


def _write_model(parts: Sequence[Path], out_dir: Path) -> int:
    """Compacted files of one model from its parts (in batch order); returns the files written.
    A file takes parts while it is smaller than :data:`FILE_BYTES`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    groups: list[list[Path]] = [[]]
    size = 0
    for part in parts:
        if groups[-1] and size >= FILE_BYTES:
            groups.append([])
            size = 0
        groups[-1].append(part)
        size += part.stat().st_size
    for k, group in enumerate(groups):
        _join(group, out_dir / f"{DATA_PREFIX}{k:04d}.parquet")
    fsync_dir(out_dir)
    return len(groups)


def compact(rd: ResultsDir, concurrently: Any = None) -> dict[str, int]:
    """Compact the trajectories of a completed study and remove ``parts/``.

    Call it only once ``runs.parquet`` / ``pairs.parquet`` and the ``complete`` manifest
    are written, or pass what writes them as ``concurrently``: it is called while threads
    write the compacted files (they only read the parts), and the swap that removes the
    part files (the resume state) follows only if it returns.

    Returns
    -------
    dict of str to int
        Model -> number of compacted files (empty when there was nothing to compact).
    """
    recover(rd)
    models = _models(rd)
    try:
        with ThreadPoolExecutor(max_workers=max(1, len(models))) as pool:
            staged = _stage(rd, models, pool)
            try:
                if concurrently is not None:
                    concurrently()
                counts = {model: future.result() for model, future in staged.items()}
            except BaseException:
                for future in staged.values():
                    future.cancel()
                raise
    except BaseException:
        remove_owned_tree(rd.root / STAGING_DIR)  # the threads are done; the parts are intact
        raise
    if any(counts.values()):
        staging, old = rd.root / STAGING_DIR, rd.root / OLD_TRAJECTORIES_DIR
        fsync_dir(staging)
        os.replace(rd.trajectories, old)
        os.replace(staging, rd.trajectories)
        fsync_dir(rd.root)
        move_foreign(old, rd.trajectories)  # the user's files stay where they were
        remove_owned_tree(old)
    else:
        remove_owned_tree(rd.root / STAGING_DIR)
    if rd.parts.exists():
        os.replace(rd.parts, rd.root / OLD_PARTS_DIR)
        fsync_dir(rd.root)
        remove_owned_tree(rd.root / OLD_PARTS_DIR)
    return {m: n for m, n in counts.items() if n}


def _stage(rd: ResultsDir, models: Sequence[str], pool: ThreadPoolExecutor) -> dict:
    """Step 1 of :func:`compact`, submitted to ``pool``: model -> future of the number of
    compacted files written under the staging directory (0 when the model has no parts; its
    directory is copied as it is)."""
    if not any(_part_paths(rd, m) for m in models):
        return {}
    staging = rd.root / STAGING_DIR
    staging.mkdir()

    def one(model: str) -> int:
        parts = _part_paths(rd, model)
        if parts:
            return _write_model(parts, staging / model)
        shutil.copytree(rd.model_dir(model), staging / model)
        return 0

    return {model: pool.submit(one, model) for model in models}
