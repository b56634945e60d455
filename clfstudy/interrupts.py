"""Ctrl-C and SIGTERM answered at safe points: held while a step that must not be cut runs.

A signal handler of the command line (:func:`handler`, for SIGINT and SIGTERM) calls
:func:`request`: a ``KeyboardInterrupt`` at once, or, inside a :func:`held` block, a request
that the block's end (or a :func:`checkpoint` in it) turns into the ``KeyboardInterrupt``.  The
loky backend holds the signals while it starts its workers, submits a batch, waits for one a
short while and writes one, so an interruption comes between two of these steps, never inside a
process start, a dependency's call or a commit.  In a script or a notebook, where Ctrl-C is
Python's own ``default_int_handler``, :func:`held` answers Ctrl-C in the same way for the
block's length (the main thread only: Python runs signal handlers there).

The ``clfstudy`` program installs :func:`handler` before it imports anything heavy
(:func:`start_program`, called first by the package when it is the program being started):
a signal while the command line loads is held until the command starts, which then stops with
exit status 130 and one line.  Nothing here imports more than the standard library's
``signal``, ``sys`` and ``threading``.
"""
from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["STOP_SIGNALS", "checkpoint", "handler", "held", "is_program_start", "once", "pending",
           "release_start", "request", "start_program"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a run (a terminal sends Ctrl-C to every process of its group)."""


class _State:
    holds = 0
    """Depth of the :func:`held` blocks the main thread runs."""
    starting = False
    """The program is starting (:func:`start_program` until :func:`release_start`)."""
    requested = False
    """A signal came while held."""
    unraisablehook = sys.unraisablehook
    """The hook :func:`_unraisable` hands every other exception to."""


def request() -> None:
    """What a handler of :data:`STOP_SIGNALS` does: ``KeyboardInterrupt`` now, or, inside a
    :func:`held` block (or while the program starts), at its end."""
    if _State.holds or _State.starting:
        _State.requested = True
        return
    raise KeyboardInterrupt


def handler(signum, frame) -> None:
    """A signal handler that calls :func:`request`."""
    request()


def once(signum, frame) -> None:
    """The program's handler: :func:`request` for the first signal; later ones are ignored
    while the run stops its workers and records the interruption (a few seconds at most), so
    that a second Ctrl-C cannot cut that short."""
    for other in STOP_SIGNALS:
        signal.signal(other, signal.SIG_IGN)
    request()


def pending() -> bool:
    """Whether an interruption waits for the end of a hold."""
    return _State.requested


def checkpoint() -> None:
    """Raise the ``KeyboardInterrupt`` a held signal asked for (a safe point)."""
    if _State.requested:
        _State.requested = False
        raise KeyboardInterrupt


@contextmanager
def held() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM for the block: a signal answered by :func:`request` (the
    command line's handler, or Python's own Ctrl-C handler, replaced for the block) raises
    ``KeyboardInterrupt`` when the outermost block ends, not inside it.  Outside the main
    thread the block holds nothing (no signal handler runs in another thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    swapped = None
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        swapped = signal.signal(signal.SIGINT, handler)
    _State.holds += 1
    try:
        yield
    finally:
        _State.holds -= 1
        if swapped is not None:
            signal.signal(signal.SIGINT, swapped)
    if not _State.holds and not _State.starting:
        checkpoint()


def is_program_start() -> bool:
    """Whether this interpreter is starting the ``clfstudy`` program: ``python -m clfstudy``
    while Python locates it, or the ``clfstudy`` console script as the main module."""
    argv = list(getattr(sys, "orig_argv", ()))
    if sys.argv[:1] == ["-m"] and "-m" in argv[:-1] and argv[argv.index("-m") + 1] == "clfstudy":
        return True
    script = getattr(sys.modules.get("__main__"), "__file__", None)
    return bool(script) and os.path.basename(sys.argv[0] or "") == "clfstudy" \
        and os.path.abspath(script) == os.path.abspath(sys.argv[0])


def start_program() -> None:
    """The ``clfstudy`` program's first act: :func:`once` for :data:`STOP_SIGNALS`, and the
    signals held (one while the command line loads waits for the command to start: no
    ``KeyboardInterrupt`` inside an import).  The command's start ends the hold
    (:func:`release_start`)."""
    if _State.starting or threading.current_thread() is not threading.main_thread():
        return
    for signum in STOP_SIGNALS:
        signal.signal(signum, once)
    _State.starting = True
    _State.unraisablehook = sys.unraisablehook
    sys.unraisablehook = _unraisable


def _unraisable(info) -> None:
    """A ``KeyboardInterrupt`` raised inside a callback that Python calls from C (a weakref's,
    a ``__del__``, a ctypes callback of numba's compiler) is swallowed and would be lost: it is
    delivered again, from a thread, once this hook has returned (:func:`_again`)."""
    if isinstance(info.exc_value, KeyboardInterrupt):
        signal.signal(signal.SIGINT, _again)
        threading.Timer(REDELIVER_S, _thread.interrupt_main).start()
        return
    _State.unraisablehook(info)


REDELIVER_S = 0.01
"""Seconds after a swallowed interruption when it is delivered again."""


def _again(signum, frame) -> None:
    """The swallowed interruption delivered again, as :func:`once` does (again later when it
    lands in a callback's hook)."""
    if frame is not None and frame.f_code is _unraisable.__code__:
        threading.Timer(REDELIVER_S, _thread.interrupt_main).start()
        return
    once(signum, frame)


def release_start() -> None:
    """End the hold of :func:`start_program` (the command starts, inside its handling of
    ``KeyboardInterrupt``): raises the interruption a signal asked for meanwhile."""
    if _State.starting and threading.current_thread() is threading.main_thread():
        _State.starting = False
        if not _State.holds:
            checkpoint()
