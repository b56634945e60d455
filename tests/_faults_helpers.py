"""Case functions that kill a process at a chosen point (for tests/test_faults.py).

Importable by subprocesses and loky workers (the tests put this directory on the path).
"""
from __future__ import annotations

import os
import signal

import _cases

KILL_AT_ENV = "CLFSTUDY_TEST_KILL_AT"
""":func:`killing_case` SIGKILLs its own process when it reaches the case of this index."""
KILL_WORKER_ENV = "CLFSTUDY_TEST_KILL_WORKER"
"""Marker file: :func:`worker_killing_case` SIGKILLs the first worker that runs a case, once."""


def killing_case(case, **kw):
    """:func:`_cases.fake_case`, but the process dies (SIGKILL) at case ``$CLFSTUDY_TEST_KILL_AT``."""
    if case.index == int(os.environ[KILL_AT_ENV]):
        os.kill(os.getpid(), signal.SIGKILL)
    return _cases.fake_case(case, **kw)


def worker_killing_case(case, **kw):
    """:func:`_cases.fake_case`; the first loky worker to run a case dies (SIGKILL)."""
    marker = os.environ[KILL_WORKER_ENV]
    if str(os.getpid()) != os.environ.get(_cases.PARENT_ENV) and not os.path.exists(marker):
        open(marker, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return _cases.fake_case(case, **kw)


WORKER_PID_ENV = "CLFSTUDY_TEST_WORKER_PID_FILE"
"""File: :func:`parent_killing_case` writes the pid of a worker there, then the parent dies."""


def parent_killing_case(case, **kw):
    """:func:`_cases.slow_case`; the first worker to run a case writes its pid to
    ``$CLFSTUDY_TEST_WORKER_PID_FILE`` and SIGKILLs the parent (``$CLFSTUDY_TEST_PARENT_PID``),
    so that a worker is busy when its parent dies."""
    pid_file = os.environ[WORKER_PID_ENV]
    if str(os.getpid()) != os.environ.get(_cases.PARENT_ENV) and not os.path.exists(pid_file):
        with open(pid_file + ".tmp", "w") as fh:
            fh.write(str(os.getpid()))
        os.replace(pid_file + ".tmp", pid_file)
        os.kill(int(os.environ[_cases.PARENT_ENV]), signal.SIGKILL)
    return _cases.slow_case(case, **kw)
