"""The run lock: one ``run`` at a time per results directory."""
from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

from .resultsdir import LOCK_FILE, ResultsError

__all__ = ["RunLock"]


class RunLock:
    """Exclusive lock of a results directory for one ``run`` (``<dir>/.lock`` holding the pid).

    ``fcntl.flock`` on an open descriptor: a killed process releases it with its
    descriptors, so a stale ``.lock`` file never blocks.  The file is removed on
    release.
    """

    def __init__(self, root: Path):
        self.path = Path(root) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                try:
                    pid = os.read(fd, 32).decode(errors="replace").strip() or "?"
                finally:
                    os.close(fd)
                raise ResultsError(
                    f"{self.path.parent} is in use by another clfstudy run (pid {pid}); wait for it "
                    f"to finish or write elsewhere with --out") from None
            # The previous holder may have unlinked the file between our open and flock.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
