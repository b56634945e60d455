"""Checks of the files of a results directory before they are trusted.

:func:`verify_part` looks at one Parquet file the store wrote and says what is
wrong with it, or ``None``; :func:`entry_problem` says whether a name the store
owns holds what the store puts there (a regular file or a directory, never a
symbolic link).  Both only read; what to do about a problem is the caller's choice
(:meth:`clfstudy.store.ResultsDir.prune_and_scan` re-runs the batch of a damaged part).
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Collection

import pyarrow as pa
import pyarrow.parquet as pq

__all__ = ["verify_part", "entry_problem", "read_checked"]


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
                rows: int | None = None) -> str | None:
    """What is wrong with the Parquet part ``path``, or ``None`` when it can be trusted.

    Checks, in order: a regular file (not a link), a readable Parquet footer, the
    row count (``rows``, when given) and that every ``case_id`` is one of
    ``expected_case_ids`` (when given); the ``case_id`` column is decoded in full.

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
        meta = pq.ParquetFile(path).metadata
        if rows is not None and meta.num_rows != rows:
            return f"holds {meta.num_rows} rows, expected {rows}"
        ids = pq.read_table(path, columns=["case_id"]).column("case_id")
    except (pa.ArrowException, OSError, ValueError, KeyError) as exc:
        reason = (str(exc).splitlines() or [type(exc).__name__])[0].split(". ")[0]
        return f"truncated or not a Parquet file: {reason[:100]}"
    if expected_case_ids is not None:
        unknown = set(ids.to_pylist()) - set(expected_case_ids)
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
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"{path} is damaged ({str(exc).splitlines()[0][:120]})") from None
