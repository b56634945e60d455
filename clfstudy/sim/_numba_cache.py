"""Where numba keeps the compiled kernels: one directory per version of the code they span.

numba invalidates a cached function only when *its own* source file changes, not
when a function (or a constant) it takes from another module does.  The simulation
kernels span model.py, control.py, engine.py, wind.py and canonical.py, so the cache
directory is keyed by :func:`clfstudy.version.kernel_hash` over the kernel modules
alone: a change to any of them compiles afresh instead of loading stale machine
code, and an edit to a metric (or to the report) loads them as they are.  The
metrics' own kernels (adequacy/bounded.py, adequacy/topology.py) take nothing from
another module, so numba's own rule (a change of their file) keeps them fresh in the
same directory.

The directory is given to numba by its public setting, ``NUMBA_CACHE_DIR``, set in the
environment before numba is imported (and so inherited by the worker processes), and
numba's default locators do the rest.  Its parent is the ``NUMBA_CACHE_DIR`` the user set,
else the package's ``__pycache__``, else ``~/.cache/clfstudy``, else the temporary
directory: the first writable one.  This module must be imported before any kernel is
decorated (every kernel module imports :data:`KERNEL_OPTIONS` from it first).
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from ..version import kernel_hash

_PACKAGE = Path(__file__).resolve().parents[1]  # the clfstudy package (this file is in sim/)
PREFIX = "clfstudy-numba-"
"""The start of a kernel directory's name (then the kernel hash)."""
STALE_AFTER_S = 86_400
"""A kernel cache of another code version unused for this long is deleted (package cache only)."""


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path):
            return True
    except OSError:
        return False


def _prune(keep: Path) -> None:
    # Each edit of the kernel code makes a new directory; drop the old ones that
    # nobody has touched for a day (a running process of an old version keeps its own).
    for sibling in keep.parent.glob(f"{PREFIX}*"):
        try:
            if sibling != keep and time.time() - sibling.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(sibling, ignore_errors=True)
        except OSError:
            pass


def kernel_dir_name() -> str:
    """Name of the directory of the kernels (keyed by the kernel hash)."""
    return f"{PREFIX}{kernel_hash()}"


def configure() -> str:
    """Choose the kernel directory and give it to numba as ``NUMBA_CACHE_DIR``.

    A ``NUMBA_CACHE_DIR`` that is already this code version's directory (a worker process's,
    inherited) is kept.  Returns the directory ("" when none is writable: numba's defaults).
    """
    given = os.environ.get("NUMBA_CACHE_DIR") or None
    if given and Path(given).name == kernel_dir_name() and _writable(Path(given)):
        return given
    candidates = [given, str(_PACKAGE / "__pycache__"), str(Path.home() / ".cache" / "clfstudy"),
                  tempfile.gettempdir()]
    for parent in filter(None, candidates):
        kernels = Path(parent) / kernel_dir_name()
        if _writable(kernels):
            if parent == candidates[1]:
                _prune(kernels)
            os.environ["NUMBA_CACHE_DIR"] = str(kernels)
            numba = sys.modules.get("numba")
            if numba is not None:  # imported before clfstudy: its setting too
                numba.config.CACHE_DIR = str(kernels)
            return str(kernels)
    return ""


CACHE_DIR = configure()
"""The kernel directory of this process (numba's ``NUMBA_CACHE_DIR``)."""

KERNEL_OPTIONS = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every compiled kernel: cached on disk; numpy's error model (a division by
zero gives inf/nan, which the guards keep out of the state, instead of raising); the GIL
released, so that kernels may run in threads."""


def cache_is_cold() -> bool:
    """Whether the kernels of this code version will be compiled rather than loaded: no
    writable cache directory, or one that holds no numba index yet (the first use after an
    install or after an edit of the kernel code)."""
    return not (CACHE_DIR and next(Path(CACHE_DIR).rglob("*.nbi"), None) is not None)
