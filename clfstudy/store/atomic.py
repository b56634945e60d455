"""Durable atomic file writes and the Parquet write options.

A file is written to a hidden temp name in its final directory (ending
in ``TMP_SUFFIX``), flushed, fsynced and renamed over its final name; the
directory is fsynced after the rename.  A crash leaves either the old file or
the new one, plus at most a temp file that the next run removes.

The helpers are package-internal (used by :mod:`clfstudy.store.resultsdir` and
:mod:`clfstudy.store.writer`).
"""
from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq


COMPRESSION = "lz4"
"""Parquet codec: trajectories are float samples that no codec shrinks much (zstd: -8 %
against lz4), so the faster one wins (lz4 writes in about half zstd's time)."""
DICTIONARY_COLUMNS = ["case_id", "model", "status", "message"]
"""Columns worth dictionary encoding (few distinct values); for the float columns of a
trajectory it would cost more than half of the write time and make the files larger."""
STATISTICS_COLUMNS = ["case_id", "model", "t", "status"]
"""Columns whose row-group statistics are written (the readers' filters prune by case id);
statistics of every float column of a trajectory would cost a third of the write time."""
TMP_SUFFIX = ".tmp"


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_path(final: Path) -> Path:
    return final.with_name(f".{final.name}.{os.getpid()}-{secrets.token_hex(4)}{TMP_SUFFIX}")


def dictionary_array(table: pa.Table) -> list[str]:
    return [name for name in DICTIONARY_COLUMNS if name in table.column_names]


NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
"""Flag of every ``os.open`` of the store: a symbolic link in place of one of its files is
an error (ELOOP), never followed."""


def _open_new(path: Path, mode: str, **kwargs: Any):
    """Open a file that must not exist yet (``O_EXCL``: never an existing file or a link)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                 0o644)
    return os.fdopen(fd, mode, **kwargs)


def write_tmp(final: Path, write: Any, *, text: bool = False) -> Path:
    """Write a hidden temp file beside ``final`` with ``write(fh)``, fsynced; returns its path."""
    tmp = _tmp_path(final)
    try:
        with _open_new(tmp, "w" if text else "wb", **({"encoding": "utf-8"} if text else {})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _write_atomic(final: Path, write: Any, *, text: bool = False) -> None:
    tmp = write_tmp(final, write, text=text)
    try:
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(final.parent)


def parquet_writer(table: pa.Table):
    def write(fh) -> None:
        pq.write_table(table, fh, compression=COMPRESSION, use_dictionary=dictionary_array(table),
                       write_statistics=[c for c in STATISTICS_COLUMNS if c in table.column_names],
                       row_group_size=max(1, table.num_rows))
    return write


def write_parquet_atomic(table: pa.Table, final: Path) -> None:
    _write_atomic(final, parquet_writer(table))


def write_text_atomic(text: str, final: Path) -> None:
    _write_atomic(final, lambda fh: fh.write(text), text=True)
