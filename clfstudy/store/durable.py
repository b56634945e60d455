"""Durable writes and the run lock: atomic file writes, the Parquet write options, and :class:`RunLock`, one run at a time per directory.

A file is written to a hidden temp name in its final directory (ending
in ``TMP_SUFFIX``), flushed, fsynced and renamed over its final name; the
directory is fsynced after the rename.  A crash leaves either the old file or
the new one, plus at most a temp file that the next run removes.  The helpers
are package-internal.
"""
from __future__ import annotations

from contextlib import contextmanager
import errno
import fcntl
import logging
import os
from pathlib import Path
import secrets
import stat
import time
from typing import IO, Any, Iterator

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
PAGE_CHECKSUMS = {"write_page_checksum": True}
"""Write options of every Parquet file: a CRC of each data page, verified by every read
(:data:`clfstudy.store.integrity.VERIFY_PAGES`); the footer is not covered, so each file's
digest (:func:`clfstudy.store.integrity.file_digest`) is recorded too (in its batch's runs part, and in the manifest of a complete study)."""

log = logging.getLogger("clfstudy")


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


def _open_new(path: Path, mode: str, *, root: Path | None = None, **kwargs: Any):
    """Open a file that must not exist yet (``O_EXCL``: never an existing file or a link); with
    ``root``, through a descriptor of its directory opened from ``root`` without following a
    link (:func:`open_dir_inside`)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    if root is None:
        fd = os.open(path, flags, 0o644)
    else:
        dir_fd = open_dir_inside(path.parent, root)
        try:
            fd = os.open(path.name, flags, 0o644, dir_fd=dir_fd)
        except OSError as exc:
            if exc.filename == path.name:
                exc.filename = str(path)  # the whole path, as an open by path would say
            raise
        finally:
            os.close(dir_fd)
    return os.fdopen(fd, mode, **kwargs)


def write_tmp(final: Path, write: Any, *, text: bool = False, root: Path | None = None) -> Path:
    """Write a hidden temp file beside ``final`` with ``write(fh)``, fsynced; returns its path.
    With ``root``, its directory is opened from ``root`` without following a link.  An error
    names ``final`` (the file being written), not the temp file."""
    tmp = _tmp_path(final)
    try:
        with _open_new(tmp, "w" if text else "wb", root=root,
                       **({"encoding": "utf-8"} if text else {})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as exc:
        _discard(tmp)
        if isinstance(exc, OSError):
            _name_final(exc, tmp, final)
        raise
    return tmp


def _write_atomic(final: Path, write: Any, *, text: bool = False) -> None:
    tmp = write_tmp(final, write, text=text)
    try:
        os.replace(tmp, final)
    except OSError as exc:
        _name_final(exc, tmp, final)
        raise
    finally:
        _discard(tmp)
    fsync_dir(final.parent)


def open_dir_inside(directory: Path, root: Path) -> int:
    """A descriptor of ``directory`` (``root`` or inside it), opened component by component
    from ``root`` without following a link (``O_NOFOLLOW`` with ``dir_fd``, openat-style): a
    directory swapped for a link at any moment is refused at the write that uses the
    descriptor, never written through.  (``root`` itself may be the user's link.)

    Raises
    ------
    ResultsError
        A component is a link or not a directory.
    """
    root, directory = Path(os.path.abspath(root)), Path(os.path.abspath(directory))
    parts = directory.relative_to(root).parts
    fd = os.open(root, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    here = root
    try:
        for part in parts:
            here = here / part
            try:
                inner = os.open(part, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | NOFOLLOW
                                | getattr(os, "O_CLOEXEC", 0), dir_fd=fd)
            except OSError as exc:
                if exc.errno in (errno.ELOOP, errno.ENOTDIR):
                    raise ResultsError(f"{here} is a symbolic link or not a directory (it changed "
                                       f"while clfstudy wrote there; clfstudy never writes through a "
                                       f"link); remove it and run the same command again") from None
                raise
            os.close(fd)
            fd = inner
    except BaseException:
        os.close(fd)
        raise
    return fd


def replace_inside(pairs: list[tuple[Path, Path]], root: Path) -> None:
    """Rename each temp file over its final name (``(tmp, final)``, both in one directory
    inside ``root``), through a descriptor of that directory (:func:`open_dir_inside`), and
    fsync the directory: a directory swapped for a link is refused, never written through."""
    by_dir: dict[Path, list[tuple[Path, Path]]] = {}
    for tmp, final in pairs:
        by_dir.setdefault(final.parent, []).append((tmp, final))
    for directory, items in by_dir.items():
        fd = open_dir_inside(directory, root)
        try:
            for tmp, final in items:
                try:
                    os.replace(tmp.name, final.name, src_dir_fd=fd, dst_dir_fd=fd)
                except OSError as exc:
                    _name_final(exc, tmp, final)
                    if exc.filename is None or exc.filename == tmp.name:
                        exc.filename = str(final)
                    raise
            os.fsync(fd)
        finally:
            os.close(fd)


def check_inside(path: Path, root: Path) -> None:
    """Refuse ``path`` unless it lies in the directory ``root`` with no symbolic link on the way.

    Every component of ``path.parent`` below ``root`` must be a directory, not a link (``root``
    itself is the user's choice and may be one); the file itself may be absent or a link (a rename replaces a link,
    never its target).

    Raises
    ------
    ResultsError
        A link or another kind of entry on the way, or ``path`` outside ``root``.
    """
    root, path = Path(os.path.abspath(root)), Path(os.path.abspath(path))
    try:
        inner = path.parent.relative_to(root)
    except ValueError:
        raise ResultsError(f"{path} is outside {root}; clfstudy writes only into the directory it "
                           f"owns") from None
    here = root  # (root itself may be a user's link: the user chose it)
    for part in inner.parts:
        here = here / part
        try:
            info = os.lstat(here)
        except FileNotFoundError:
            return  # created by the caller (a directory of its own)
        if stat.S_ISLNK(info.st_mode):
            raise ResultsError(f"{here} is a symbolic link (clfstudy never follows links in a results "
                               f"directory); remove it or choose another --out")
        if not stat.S_ISDIR(info.st_mode):
            raise ResultsError(f"{here} is not a directory (clfstudy writes a directory there); "
                               f"remove it or choose another --out")


@contextmanager
def atomic_file(final: str | os.PathLike, *, root: str | os.PathLike | None = None,
                text: bool = False) -> Iterator[IO]:
    """An open file whose content replaces ``final`` when the block ends: the one rule of every
    file clfstudy writes.

    The content goes to a new hidden temp file beside ``final`` (``O_CREAT | O_EXCL |
    O_NOFOLLOW``: never an existing file, never through a link), is fsynced and renamed over
    ``final`` (a link there is replaced, never its target); the directory is fsynced.  With
    ``root``, ``final`` must lie in that directory with no link on the way
    (:func:`check_inside`), checked before anything is written.  If the block raises, the
    temp file is removed and ``final`` is left as it was.

    Parameters
    ----------
    final : path
        The file.
    root : path, optional
        The directory the writer owns (e.g. a results directory).
    text : bool
        Open the temp file in text mode (UTF-8), else binary.

    Yields
    ------
    file object
    """
    final = Path(final)
    if root is not None:
        check_inside(final, Path(root))
    tmp = _tmp_path(final)
    try:
        with _open_new(tmp, "w" if text else "wb", root=None if root is None else Path(root),
                       **({"encoding": "utf-8"} if text else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if root is None:
            os.replace(tmp, final)
        else:  # through the directory's descriptor: a directory swapped for a link is refused
            replace_inside([(tmp, final)], Path(root))
    except OSError as exc:
        _name_final(exc, tmp, final)
        raise
    finally:
        _discard(tmp)
    if root is None:
        fsync_dir(final.parent)


def _discard(tmp: Path) -> None:
    """Remove a temp file if it is there (an error here must not hide the one being raised)."""
    try:
        os.unlink(tmp)
    except OSError:
        pass


def _name_final(exc: OSError, tmp: Path, final: Path) -> None:
    """Let an error of the temp file name the file being written (the user's, not ours)."""
    if exc.filename is not None and str(exc.filename) == str(tmp):
        exc.filename = str(final)
    if getattr(exc, "filename2", None) is not None and str(exc.filename2) == str(final):
        exc.filename2 = None


def write_file_atomic(final: str | os.PathLike, write: Any, *, root: str | os.PathLike | None = None,
                      text: bool = False) -> Path:
    """:func:`atomic_file` filled by ``write(fh)``; returns ``final`` as a Path."""
    with atomic_file(final, root=root, text=text) as fh:
        write(fh)
    return Path(final)


def write_bytes_atomic(data: bytes, final: str | os.PathLike, *, root: str | os.PathLike | None = None) -> Path:
    """:func:`write_file_atomic` of the bytes ``data``."""
    return write_file_atomic(final, lambda fh: fh.write(data), root=root)


def parquet_writer(table: pa.Table):
    def write(fh) -> None:
        pq.write_table(table, fh, compression=COMPRESSION, use_dictionary=dictionary_array(table),
                       write_statistics=[c for c in STATISTICS_COLUMNS if c in table.column_names],
                       row_group_size=max(1, table.num_rows), **PAGE_CHECKSUMS)
    return write


def write_parquet_atomic(table: pa.Table, final: Path) -> None:
    _write_atomic(final, parquet_writer(table))


def write_text_atomic(text: str, final: Path) -> None:
    _write_atomic(final, lambda fh: fh.write(text), text=True)


class ResultsError(ValueError):
    """A results directory cannot be used as asked (other study, busy, corrupt, missing)."""


REPORT_WAIT_S = 600.0
"""How long a run waits for reports (shared holders of the lock) to finish [s]."""
WAIT_POLL_S = 0.05
"""Interval of that wait [s]."""
LOCK_FILE = ".lock"
LOCK_TEXT = "clfstudy run lock, pid {pid}\n"
"""Content of ``.lock``: a lock file with other content is not ours and is never touched."""


class RunLock:
    """The lock of a results directory (``<dir>/.lock``): exclusive for a ``run``, shared for a report.

    ``fcntl.flock`` on an open descriptor: a killed process releases it with its
    descriptors, so a stale ``.lock`` file never blocks.  A run holds it exclusively (the
    file then holds its pid); ``report`` and ``show`` hold it shared, so that reports may
    draw side by side but never while a run writes the directory.  A run that finds only
    reports holding it waits for them (at most :data:`REPORT_WAIT_S`); a report that finds
    a run holding it is refused.  The file is removed on release by the last holder.  It is
    opened with ``O_NOFOLLOW`` and must be a regular file: a link in its place is refused,
    never followed.  The caller decides first that the directory is ours
    (:meth:`clfstudy.store.ResultsDir.check`), so a ``.lock`` that is not ours is never
    truncated.

    Parameters
    ----------
    root : path
        The results directory.
    shared : bool
        Take the lock shared (a report) instead of exclusive (a run).
    wait_s : float, optional
        How long an exclusive taker waits for reports to finish [s]; default
        :data:`REPORT_WAIT_S`.
    """

    def __init__(self, root: Path, *, shared: bool = False, wait_s: float | None = None):
        self.path = Path(root) / LOCK_FILE
        self.shared = shared
        self.wait_s = REPORT_WAIT_S if wait_s is None else float(wait_s)
        self._fd: int | None = None

    def _open(self) -> int:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                         0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise ResultsError(f"{self.path} is a symbolic link (clfstudy never follows links in "
                                   f"a results directory); remove it or choose another --out") from None
            if self.shared and exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
                # a report cannot be written here: say so of the report, not of the lock
                raise OSError(exc.errno, exc.strerror, str(self.path.parent / "report")) from None
            raise
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise ResultsError(f"{self.path} is not a regular file; remove it or choose another --out")
        refuse_shared(fd, self.path)
        return fd

    def _busy(self, fd: int) -> ResultsError:
        try:
            text = os.read(fd, 64).decode(errors="replace").strip()
            pid = text.rsplit(" ", 1)[-1] if text else "?"
        finally:
            os.close(fd)
        if self.shared:
            return ResultsError(
                f"{self.path.parent} is in use by a clfstudy run (pid {pid}); wait for it to finish "
                f"(a report is drawn from finished results), or draw a case elsewhere with show --out")
        return ResultsError(
            f"{self.path.parent} is in use by another clfstudy run (pid {pid}); wait for it "
            f"to finish or write elsewhere with --out")

    def acquire(self) -> "RunLock":
        if not self.shared:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        elif not self.path.parent.is_dir():
            raise ResultsError(f"{self.path.parent}: no such results directory")
        # The gate (the directory's own flock), held while taking the lock: a run waiting for
        # reports keeps new reports out, so that a stream of reports cannot starve it.
        with _DirFlock(self.path.parent):
            self._fd = self._take()
        return self

    def _take(self) -> int:
        deadline = time.monotonic() + self.wait_s
        waited = False
        while True:
            fd = self._open()
            try:
                fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                if self.shared or not _only_shared(fd) or time.monotonic() > deadline:
                    raise self._busy(fd) from None
                os.close(fd)  # only reports hold it: they take seconds, the run waits for them
                if not waited:
                    log.info("%s: waiting for a report to finish", self.path.parent)
                    waited = True
                time.sleep(WAIT_POLL_S)
                continue
            # The previous holder may have unlinked the file between our open and flock.
            try:
                same = os.path.samestat(os.fstat(fd), os.lstat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        if not self.shared:
            os.ftruncate(fd, 0)
            os.write(fd, LOCK_TEXT.format(pid=os.getpid()).encode())
        return fd

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            last = True
            if self.shared:  # the last reader removes the file: it alone can take it exclusively
                try:
                    fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    last = False
            try:  # only our own file: never one that replaced it meanwhile
                if last and os.path.samestat(os.fstat(self._fd), os.lstat(self.path)):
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


def refuse_shared(fd: int, path: Path) -> None:
    """Refuse (and close) the open file ``fd`` at ``path`` when it has other hard links: a file
    the store keeps and rewrites in place (``.lock``, ``parts/.session``) must be this
    directory's alone, or a snapshot (``cp -al``, ``rsync --link-dest``) would share its lock
    with the original and rewrite the original's file.

    Raises
    ------
    ResultsError
        Naming ``path`` and what to do.
    """
    links = os.fstat(fd).st_nlink
    if links > 1:
        os.close(fd)
        raise ResultsError(f"{path} has {links} hard links (a copy made with cp -al or rsync "
                           f"--link-dest shares it with another directory); clfstudy never writes "
                           f"a file it shares: remove {path} in this copy (its original keeps its "
                           f"own) and run the same command again")


def _only_shared(fd: int) -> bool:
    """Whether the lock on ``fd``'s file, which we could not take exclusively, is held shared
    only (reports): we can take it shared for an instant."""
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return False
    fcntl.flock(fd, fcntl.LOCK_UN)
    return True


class _DirFlock:
    """An exclusive ``flock`` of a directory's own descriptor (nothing is created), blocking."""

    def __init__(self, path: Path, *, follow: bool = True):
        self.path = Path(path)
        self.follow = follow
        self._fd: int | None = None

    def __enter__(self) -> "_DirFlock":
        fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
                     | (0 if self.follow else NOFOLLOW) | getattr(os, "O_CLOEXEC", 0))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


class ManifestLock(_DirFlock):
    """Held while a report changes the manifest: an exclusive ``flock`` of ``report/`` itself,
    so that two reports (each holding the :class:`RunLock` shared) never interleave their
    read-modify-write.  (The results directory's own flock is the gate of :class:`RunLock`.)"""

    def __init__(self, root: Path):
        super().__init__(Path(root) / "report", follow=False)
