"""The run lock: one ``run`` at a time per results directory."""
from __future__ import annotations

import errno
import fcntl
import os
import stat
from pathlib import Path

from .atomic import NOFOLLOW
from .resultsdir import LOCK_FILE, LOCK_TEXT, ResultsError

__all__ = ["RunLock"]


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
