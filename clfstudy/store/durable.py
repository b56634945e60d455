"""Durable writes and the run lock: atomic file writes, the Parquet write options, and :class:`RunLock`, one run at a time per directory.

A file is written to a hidden temp name in its final directory (ending
in ``TMP_SUFFIX``), flushed, fsynced and renamed over its final name; the
directory is fsynced after the rename.  A crash leaves either the old file or
the new one, plus at most a temp file that the next run removes.  The helpers
are package-internal.
"""
from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path
import secrets
import stat
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq


COMPRESSION = "lz4"
"""Parquet codec of every file: float samples shrink little under any codec (zstd saves a few
per cent more than lz4 for more write CPU), so the faster one wins; the trajectory files also
split their floats' bytes (:data:`clfstudy.store.writer.TRAJECTORY_OPTIONS`)."""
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


class ResultsError(ValueError):
    """A results directory cannot be used as asked (other study, busy, corrupt, missing)."""


LOCK_FILE = ".lock"
LOCK_TEXT = "clfstudy run lock, pid {pid}\n"
"""Content of ``.lock``: a lock file with other content is not ours and is never touched."""


class RunLock:
    """Exclusive lock of a results directory for one ``run`` (``<dir>/.lock`` holding the pid).

    ``fcntl.flock`` on an open descriptor: a killed process releases it with its
    descriptors, so a stale ``.lock`` file never blocks.  The file is removed on
    release.  It is opened with ``O_NOFOLLOW`` and must be a regular file: a link in
    its place is refused, never followed.  The caller decides first that the
    directory is ours (:meth:`clfstudy.store.ResultsDir.check`), so a ``.lock`` that
    is not ours is never truncated.
    """

    def __init__(self, root: Path):
        self.path = Path(root) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                             0o644)
            except OSError as exc:
                if exc.errno == errno.ELOOP:
                    raise ResultsError(f"{self.path} is a symbolic link (clfstudy never follows links in "
                                       f"a results directory); remove it or choose another --out") from None
                raise
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise ResultsError(f"{self.path} is not a regular file; remove it or choose another --out")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                try:
                    text = os.read(fd, 64).decode(errors="replace").strip()
                    pid = text.rsplit(" ", 1)[-1] if text else "?"
                finally:
                    os.close(fd)
                raise ResultsError(
                    f"{self.path.parent} is in use by another clfstudy run (pid {pid}); wait for it "
                    f"to finish or write elsewhere with --out") from None
            # The previous holder may have unlinked the file between our open and flock.
            try:
                same = os.path.samestat(os.fstat(fd), os.lstat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, LOCK_TEXT.format(pid=os.getpid()).encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            try:  # only our own file: never one that replaced it meanwhile
                if os.path.samestat(os.fstat(self._fd), os.lstat(self.path)):
                    self.path.unlink()
            except FileNotFoundError:
                pass
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    @staticmethod
    def held(root: Path) -> bool:
        """Whether a live process holds the lock of ``root`` (the probe takes it shared for an
        instant; a missing or foreign-kind ``.lock`` means no run)."""
        try:
            fd = os.open(Path(root) / LOCK_FILE, os.O_RDONLY | NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            return False
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                return False
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(fd, fcntl.LOCK_UN)
            return False
        finally:
            os.close(fd)

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
