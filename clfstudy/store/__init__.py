"""The results store: the public face of reading and writing a results directory.

Layout of a results directory (the contract of study-and-results.md)::

    study.yaml        the study as given + a trailing comment with the study hash
    manifest.json     versions, hashes, times, counts by status
    runs.parquet      one row per simulation (case x model), consolidated at the end
    pairs.parquet     one row per case (when the study has both models)
    units.json        column -> unit of runs, pairs and trajectories
    trajectories/     one directory per model: <model>/part-<batch>.parquet (compacted
                      to <model>/data-<k>.parquet when the study completes)
    parts/            per-batch runs-<batch>.parquet and pairs-<batch>.parquet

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

Column units: :mod:`clfstudy.store.schema`.

The store is a package split by job; this module re-exports the public names of

================================  ================================================================
:mod:`clfstudy.store.schema`      column units and the Arrow tables of the part files
:mod:`clfstudy.store.atomic`      durable atomic file writes, the Parquet write options
:mod:`clfstudy.store.verify`      checks of a part file or an entry before it is trusted
:mod:`clfstudy.store.resultsdir`  file names, :class:`ResultsDir` (resume, orphans, consolidation)
:mod:`clfstudy.store.lock`        :class:`RunLock`, one run at a time per directory
:mod:`clfstudy.store.manifest`    the content of ``manifest.json``
:mod:`clfstudy.store.writer`      :class:`BatchWriter`, the worker side
:mod:`clfstudy.store.results`     :func:`load` and :class:`Results`, the reader side
:mod:`clfstudy.store.compact`     :func:`compact`: a few trajectory files per model at the end
================================  ================================================================

so that ``clfstudy.store.X`` keeps working.  Imports run one way: each of those
modules imports only modules above it in the table, and none imports this one.
"""
from __future__ import annotations

# Re-exports (the names below are the store's API; see the table above).
from .atomic import COMPRESSION, DICTIONARY_COLUMNS
from .lock import RunLock
from .manifest import finish_manifest, new_manifest, versions
from .results import Results, load
from .resultsdir import (BATCH_ID_WIDTH, BOUNDARY_FILE, SENSITIVITY_FILE, HASH_COMMENT, LOCK_FILE, MANIFEST_FILE, OWNED_ENTRIES,
                         PAIRS_FILE, PARTS_DIR, REPORT_DIR, RUNS_FILE, SESSION_FILE, STATUS_KILLED,
                         STUDY_FILE, TRAJECTORIES_DIR, UNITS_FILE, ResultsDir, ResultsError, ResumeState,
                         batch_id)
from .verify import entry_problem, verify_part
from .schema import (TRAJECTORY_SCHEMA, input_types, rows_to_table, trajectories_table,
                     trajectory_table, unit_of, units, with_units)
from .writer import BatchWriter
from .compact import compact, is_compacted, recover

__all__ = [
    "ResultsError", "ResultsDir", "Results", "BatchWriter", "RunLock", "load",
    "unit_of", "with_units", "rows_to_table", "trajectory_table", "TRAJECTORY_SCHEMA",
    "input_types", "versions", "batch_id", "compact", "is_compacted", "recover", "verify_part",
    "entry_problem",
]
