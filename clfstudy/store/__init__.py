"""The results store: the public face of reading and writing a results directory.

Layout of a results directory (the contract of study-and-results.md)::

    study.yaml        the study as given + a trailing comment with the study hash
    manifest.json     versions, hashes, times, counts by status
    runs.parquet      one row per simulation (case x model), consolidated at the end
    pairs.parquet     one row per case (when the study has both models)
    units.json        column -> unit of runs, pairs and trajectories
    trajectories/     one directory per model: <model>/part-<batch>.parquet, one file per
                      batch (they stay as the dataset when the study completes)
    parts/            per-batch runs-<batch>.parquet and pairs-<batch>.parquet (the resume
                      state; removed when the study completes)

A *batch* is a contiguous range of cases (in case order) written by one worker.
Its id is the index of its first case, zero-padded, so that file names sort in
case order.  Every file is written to a hidden temp name in its final directory
(opened with ``O_EXCL | O_NOFOLLOW``: never an existing file, never through a link),
fsynced and renamed.  A batch commits its trajectory parts first, then its pairs
part and, last, its runs part: the runs part is the batch's *done marker*.  A
trajectory or pairs part without a runs part is an orphan of a crash; the next
run removes it before it starts (:meth:`ResultsDir.prune_and_scan`), so a batch's rows
never appear twice.

A worker left over from a killed run could still be computing and try to commit
after the next run has started.  Commits therefore happen under a shared lock on
``parts/.session`` and only when the session token in that file is the worker's
own; a new run takes the lock exclusively to install its token, which waits for
commits in flight to finish and fences off every older worker.

Every column's type, unit and nullability: the table of outputs, :mod:`clfstudy.store.schema`.

The store is a package split by job; this module re-exports the public names of

====================================  ============================================================
:mod:`clfstudy.store.schema`          the table of outputs: one row (name, Arrow type, unit,
                                      nullable, description) per column of every table
:mod:`clfstudy.store.durable`         durable atomic file writes, the Parquet write options, and
                                      :class:`RunLock` (one run at a time per directory)
:mod:`clfstudy.store.integrity`       page checksums verified on read, file and schema digests,
                                      footers bounded before decoding
:mod:`clfstudy.store.tables`          the Arrow tables of the part files (of the declared schema), the
                                      checks of a part file or an entry before it is trusted
:mod:`clfstudy.store.names`           file and directory names, batch ids, the results format
                                      version
:mod:`clfstudy.store.manifest`        the content of ``manifest.json``, reading and writing it
:mod:`clfstudy.store.scan`            the resume scan: finished batches, orphans, damaged parts
:mod:`clfstudy.store.consolidation`   ``runs.parquet``, ``pairs.parquet`` and ``units.json``
                                      from the parts; the check of a completed directory
:mod:`clfstudy.store.directory`       :class:`ResultsDir`: paths, ownership, start / resume /
                                      overwrite, preparing a run
:mod:`clfstudy.store.writer`          :class:`BatchWriter` (the worker side) and the trajectory
                                      writer options
:mod:`clfstudy.store.compaction`      :func:`compact`, the end step of a completed study
                                      (``parts/`` removed, the trajectory files kept), and
                                      :func:`recover`
:mod:`clfstudy.run.recompute`       the trajectories a study did not store (``output:
                                      {trajectories: none}``), computed again once the running
                                      code is checked to be the recorded one
:mod:`clfstudy.store.reader`          :func:`load` and :class:`Results`, the reader side
====================================  ============================================================

so that ``clfstudy.store.X`` keeps working.  Imports run one way: each of those
modules imports only modules above it in the table, and none imports this one.
Every Parquet file is written and read by pyarrow; results of another results format
version (:data:`clfstudy.store.names.FORMAT_VERSION`, recorded in the manifest) are
refused with a message, never converted.
"""
from __future__ import annotations

# Re-exports (the names below are the store's API; see the table above).
from .durable import (COMPRESSION, DICTIONARY_COLUMNS, LOCK_FILE, ResultsError, RunLock, atomic_file,
                      check_inside, write_bytes_atomic, write_file_atomic)
from .names import (BATCH_ID_WIDTH, BOUNDARY_FILE, FORMAT_VERSION, HASH_COMMENT, MANIFEST_FILE,
                    OWNED_ENTRIES, PAIRS_FILE, PARTS_DIR, REPORT_DIR, REPORT_FILE_TMP_RE, REPORT_KEY_FILE,
                    REPORT_TMP_PREFIX, REPORT_TMP_RE,
                    RUNS_FILE, SEARCH_FILE, SENSITIVITY_FILE, SESSION_FILE, STATUS_KILLED, STUDY_FILE, TRAJECTORIES_DIR, UNITS_FILE, batch_id)
from .manifest import finish_manifest, new_manifest, versions
from .directory import ResultsDir, ResumeState, remove_report_temps
from .writer import BatchWriter
from .compaction import compact, is_compacted, recover
from .reader import Results, load, stored_study
from .schema import UndeclaredColumn, schema_of
from .tables import (TRAJECTORY_SCHEMA, entry_problem, input_types, rows_to_table,
                     trajectories_table, trajectory_table, unit_of, units, verify_part, with_units)

__all__ = [
    "ResultsError", "ResultsDir", "Results", "BatchWriter", "RunLock", "load", "stored_study", "SEARCH_FILE",
    "unit_of", "with_units", "rows_to_table", "schema_of", "UndeclaredColumn", "trajectory_table", "TRAJECTORY_SCHEMA",
    "input_types", "versions", "batch_id", "compact", "is_compacted", "recover", "verify_part",
    "entry_problem", "atomic_file", "check_inside", "write_file_atomic", "write_bytes_atomic",
    "COMPRESSION", "DICTIONARY_COLUMNS", "LOCK_FILE", "BATCH_ID_WIDTH", "BOUNDARY_FILE", "FORMAT_VERSION",
    "HASH_COMMENT", "MANIFEST_FILE", "OWNED_ENTRIES", "PAIRS_FILE", "PARTS_DIR", "REPORT_DIR",
    "REPORT_KEY_FILE", "REPORT_TMP_PREFIX", "RUNS_FILE", "SENSITIVITY_FILE", "SESSION_FILE",
    "STATUS_KILLED", "STUDY_FILE", "TRAJECTORIES_DIR", "UNITS_FILE", "finish_manifest", "new_manifest",
    "ResumeState", "trajectories_table", "units",
    "remove_report_temps", "REPORT_TMP_RE", "REPORT_FILE_TMP_RE",
]
