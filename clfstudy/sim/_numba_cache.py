"""Where numba keeps the compiled kernels: one directory per version of the code they span.

numba invalidates a cached function only when *its own* source file changes, not
when a function (or a constant) it takes from another module does.  The simulation
kernels span model.py, control.py, engine.py, wind.py and canonical.py, so their
directory is keyed by :func:`clfstudy.version.kernel_hash` over the kernel modules
alone: a change to any of them compiles afresh instead of loading stale machine
code, and an edit to a metric (or to the report) loads them as they are.  The
metrics' own kernels (adequacy/bounded.py, adequacy/topology.py, which take
constants from adequacy/common.py) live in a directory keyed by both hashes.

The directory is chosen per source file by :class:`KeyedLocator`, put first in
numba's list of cache locators (``NUMBA_CACHE_LOCATOR_CLASSES``); files outside
the package keep numba's own locators.  This module must be imported before any
kernel is decorated (every kernel module imports :data:`KERNEL_OPTIONS` from it
first).  ``NUMBA_CACHE_DIR``, when set, is kept as the parent directory.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numba
from numba.core.caching import UserProvidedCacheLocator

from ..version import METRIC_MODULES, kernel_hash, metric_hash

_PACKAGE = Path(__file__).resolve().parents[1]  # the clfstudy package (this file is in sim/)
NUMBA_LOCATORS = "UserProvidedCacheLocator,InTreeCacheLocator,UserWideCacheLocator," \
                 "IPythonCacheLocator,ZipCacheLocator"
"""numba's default cache locators (by name), used after ours for files outside the package."""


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


def _prune(keep: tuple[Path, ...]) -> None:
    # Each edit of the kernel code makes a new directory; drop the old ones that
    # nobody has touched for a day (a running process of an old version keeps its own).
    for sibling in keep[0].parent.glob("clfstudy-numba-*"):
        try:
            if sibling not in keep and time.time() - sibling.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(sibling, ignore_errors=True)
        except OSError:
            pass


def kernel_dir_name() -> str:
    """Name of the directory of the simulation kernels (keyed by the kernel hash)."""
    return f"clfstudy-numba-{kernel_hash()}"


def metric_dir_name() -> str:
    """Name of the directory of the metrics' kernels (keyed by the kernel and metric hashes)."""
    return f"clfstudy-numba-{kernel_hash()}-{metric_hash()}"


def configure() -> tuple[str, str]:
    """Choose the parent directory of the caches and install :class:`KeyedLocator`.

    Returns the kernel and the metric directories ("" when none is writable).
    """
    candidates = [os.environ.get("NUMBA_CACHE_DIR"), str(_PACKAGE / "__pycache__"),
                  str(Path.home() / ".cache" / "clfstudy"), tempfile.gettempdir()]
    for parent in filter(None, candidates):
        kernels, metrics = Path(parent) / kernel_dir_name(), Path(parent) / metric_dir_name()
        if _writable(kernels) and _writable(metrics):
            if parent == candidates[1]:
                _prune((kernels, metrics))
            own = f"{__name__}.KeyedLocator"
            current = numba.config.CACHE_LOCATOR_CLASSES or NUMBA_LOCATORS
            if own not in current:
                numba.config.CACHE_LOCATOR_CLASSES = f"{own},{current}"
            return str(kernels), str(metrics)
    return "", ""


class KeyedLocator(UserProvidedCacheLocator):
    """numba cache locator of the package's kernels: the metric modules' kernels go to
    :data:`METRIC_CACHE_DIR`, every other module's to :data:`CACHE_DIR`."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        relative = Path(py_file).resolve().relative_to(_PACKAGE).as_posix()
        base = METRIC_CACHE_DIR if relative in METRIC_MODULES else CACHE_DIR
        self._cache_path = os.path.join(base, self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        if not CACHE_DIR or not Path(py_file).resolve().is_relative_to(_PACKAGE):
            return None  # not ours: numba's next locator
        return super(UserProvidedCacheLocator, cls).from_function(py_func, py_file)


CACHE_DIR, METRIC_CACHE_DIR = configure()

KERNEL_OPTIONS = {"cache": True, "error_model": "numpy", "nogil": True}
"""Options of every compiled kernel: cached on disk; numpy's error model (a division by
zero gives inf/nan, which the guards keep out of the state, instead of raising); the GIL
released, so that kernels may run in threads."""



def cache_is_cold() -> bool:
    """Whether the kernels of this code version will be compiled rather than loaded: no
    writable cache directory, or one (kernels or metrics) that holds no numba index yet (the
    first use after an install or after an edit of the kernel code)."""
    return not all(d and next(Path(d).rglob("*.nbi"), None) is not None
                   for d in (CACHE_DIR, METRIC_CACHE_DIR))
