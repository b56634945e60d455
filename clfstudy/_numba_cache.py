"""Where numba keeps the compiled kernels: one directory per version of the simulation code.

numba invalidates a cached function only when *its own* source file changes, not
when a function it calls from another module does.  The kernels here span
model.py, control.py and engine.py, so the cache directory is keyed by
:func:`clfstudy.version.code_hash` over all of them: a change anywhere compiles
afresh instead of loading stale machine code.  Must run before any kernel is
decorated (model.py imports it first).  ``NUMBA_CACHE_DIR``, when set, is kept as
the parent directory.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numba

from .version import code_hash


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, delete=True)
        probe.close()
        return True
    except OSError:
        return False


STALE_AFTER_S = 86_400
"""A kernel cache of another code version unused for this long is deleted (package cache only)."""


def _prune(target: Path) -> None:
    # Each edit of the simulation code makes a new directory; drop the old ones that
    # nobody has touched for a day (a running process of an old version keeps its own).
    for sibling in target.parent.glob("clfstudy-numba-*"):
        try:
            if sibling != target and time.time() - sibling.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(sibling, ignore_errors=True)
        except OSError:
            pass


def configure() -> str:
    """Point numba's cache at the directory for this code version; returns it."""
    candidates = [os.environ.get("NUMBA_CACHE_DIR"), str(Path(__file__).parent / "__pycache__"),
                  str(Path.home() / ".cache" / "clfstudy"), tempfile.gettempdir()]
    for parent in filter(None, candidates):
        target = Path(parent) / f"clfstudy-numba-{code_hash()}"
        if _writable(target):
            numba.config.CACHE_DIR = str(target)
            if parent == candidates[1]:
                _prune(target)
            return str(target)
    return ""


CACHE_DIR = configure()

KERNEL_OPTIONS = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every compiled kernel: cached on disk; numpy's error model (a division by
zero gives inf/nan, which the guards keep out of the state, instead of raising); the GIL
released, so that kernels may run in threads."""
