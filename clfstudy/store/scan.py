"""The resume scan of a results directory: which batches are finished and sound, and the removal of orphans and damaged batches.

A batch is finished when its runs part (the done marker) is sound and holds, in case
order from the batch's first case, one row per model for each of its cases; and each part
its runs part announces (:data:`~clfstudy.store.names.BATCH_METADATA_KEY`) is sound, with
the announced rows, only the batch's cases and (trajectory parts) the trajectory schema
(:func:`~clfstudy.store.tables.verify_part`).  A batch that fails is removed, so that it
runs again.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import json
import logging
from pathlib import Path
from typing import Any, Mapping, Sequence

import pyarrow as pa
import pyarrow.parquet as pq

from .durable import TMP_SUFFIX
from .integrity import VERIFY_PAGES, digest_problem, recorded, schema_digest
from .names import BATCH_METADATA_KEY, batch_id
from .tables import TRAJECTORY_SCHEMA, entry_problem, verify_part

__all__ = ["prune_and_scan", "READ_THREADS"]

log = logging.getLogger("clfstudy")

READ_THREADS = 4
"""Threads that read part files side by side (their decoding releases the interpreter lock)."""


def prune_and_scan(rd: Any, case_order: Sequence[str] | None = None, models: Sequence[str] | None = None,
                   *, report: bool = False) -> tuple[set[str], int, list[str]]:
    """Remove temp files, orphan parts and damaged batches of the results directory ``rd``.

    Parameters
    ----------
    rd : clfstudy.store.ResultsDir
    case_order : sequence of str, optional
        The study's case ids in order; without it only the files themselves are checked.
    models : sequence of str, optional
        The study's models (each case has one runs row per model).
    report : bool
        Log one warning line per damaged or orphaned batch.

    Returns
    -------
    tuple
        (finished case ids, orphans removed, damaged files).
    """
    for d in rd.part_dirs():
        for path in d.iterdir():
            if path.name.startswith(".") and path.name.endswith(TMP_SUFFIX) and entry_problem(path) is None:
                path.unlink(missing_ok=True)
    by_batch: dict[str, dict[str, Path]] = {}
    for kind, bid, path in rd.part_files():
        key = kind if kind != "part" else f"part:{path.parent.name}"
        by_batch.setdefault(bid, {})[key] = path
    done: set[str] = set()
    damaged: list[str] = []
    n_orphans = 0
    covered = -1  # the last case position held by a batch already accepted
    order = sorted(by_batch, key=int)
    checked = _check_batches(rd, {bid: by_batch[bid] for bid in order if "runs" in by_batch[bid]},
                             case_order, models)
    for bid in order:
        paths = by_batch[bid]
        if "runs" not in paths:
            # A crash between a batch's commits, or a deleted done marker: the batch reruns.
            if report:
                log.warning("%s is missing (the batch's other parts are there); its batch (from "
                            "case %d) runs again", rd.runs_part(bid), int(bid))
            for path in paths.values():
                path.unlink(missing_ok=True)
                n_orphans += 1
            continue
        problem, ids = checked[bid]
        if ids and case_order is not None and int(bid) <= covered:
            problem = (paths["runs"], f"overlaps the batch before it (case {int(bid)} is already done)")
        if problem is None:
            done.update(ids)
            covered = int(bid) + len(ids) - 1
            continue
        bad, reason = problem
        span = (f"case {int(bid)}" if len(ids) == 1 else
                f"cases {int(bid)}-{int(bid) + len(ids) - 1}" if ids else
                f"from case {int(bid)}")
        damaged.append(str(bad))
        if report:
            log.warning("%s is damaged (%s); its batch (%s) runs again", bad, reason, span)
        paths["runs"].unlink(missing_ok=True)  # the done marker first
        for key, path in paths.items():
            if key != "runs" and entry_problem(path) is None:
                path.unlink(missing_ok=True)
    return done, n_orphans, damaged


def _check_batches(rd: Any, batches: Mapping[str, Mapping[str, Path]], case_order: Sequence[str] | None,
                   models: Sequence[str] | None) -> dict:
    """:func:`_check_batch` of every batch (by id), in threads.  (Whether a batch overlaps the one
    before is the caller's check.)"""
    def one(bid: str):
        return _check_batch(rd, int(bid), batches[bid], case_order, models)

    with ThreadPoolExecutor(max_workers=READ_THREADS) as pool:
        return dict(zip(batches, pool.map(one, batches)))


def _check_batch(rd: Any, first: int, paths: Mapping[str, Path], case_order: Sequence[str] | None,
                 models: Sequence[str] | None):
    """``(None, case ids)`` for a sound batch, else ``((file, reason), case ids)``."""
    runs = paths["runs"]
    problem = verify_part(runs)
    if problem:
        return (runs, problem), []
    try:
        table = pq.read_table(runs, **VERIFY_PAGES)  # every page of the done marker, checked
        meta = table.schema.metadata or {}
    except (pa.ArrowException, OSError, ValueError) as exc:
        return (runs, f"unreadable ({str(exc).splitlines()[0][:120]})"), []
    rows = list(zip(table.column("case_id").to_pylist(), table.column("model").to_pylist()))
    ids = list(dict.fromkeys(c for c, _ in rows))
    if case_order is not None:
        expected = list(case_order[first:first + len(ids)])
        if ids != expected:
            return (runs, "holds cases that are not the study's cases at its position"), ids
        if models is not None and sorted(rows) != sorted((c, m) for c in ids for m in models):
            return (runs, f"does not hold one row per model ({', '.join(models)}) of each case"), ids
    if BATCH_METADATA_KEY not in meta:
        return (runs, "no batch metadata"), ids
    try:
        announced = json.loads(meta[BATCH_METADATA_KEY])
        expected_parts: dict[str, int] = {}
        if announced.get("pairs"):
            expected_parts["pairs"] = int(announced["pairs"])
        for model, n in (announced.get("trajectories") or {}).items():
            if n:
                expected_parts[f"part:{model}"] = int(n)
        digests = announced.get("digests")
    except (ValueError, TypeError, AttributeError):
        return (runs, "unreadable batch metadata"), ids
    if announced.get("schema") != schema_digest(table.schema):
        return (runs, "its columns are not the ones written (schema digest mismatch)"), ids
    for key, n_rows in expected_parts.items():
        _, _, model = key.partition(":")
        path = paths.get(key) or (rd.trajectory_part(model, batch_id(first)) if model
                                  else rd.pairs_part(batch_id(first)))
        problem = verify_part(path, ids, rows=n_rows, schema=TRAJECTORY_SCHEMA if model else None)
        if problem is None and path.exists():
            problem = digest_problem(path, recorded(digests, key))
        if problem:
            return (path, problem), ids
    return None, ids
