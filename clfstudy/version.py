"""Versions: the package version and the hashes of the code that produced a result.

A case's id hashes its resolved case tree only (:mod:`clfstudy.study`), so the same
case has the same id in every version and results of two versions join on
``case_id``.  What the code computed is recorded beside it, in two hashes kept apart:

* the **kernel** hash, over :data:`KERNEL_MODULES`: the modules that define what a
  run computes (the table of inputs with its defaults and SI factors, their resolution,
  the plants, the controller, the
  integrator, the wind, the canonical Jacobians, the trajectory columns and the
  compiled-kernel options).  It also keys numba's cache of the compiled kernels;
* the **metric** hash, over :data:`METRIC_MODULES`: the adequacy metrics and the
  pipeline that turns a pair of runs into the rows of runs and pairs.

Every runs row and the manifest record both, with one digest per module, so that a
resume into results made by other kernel or metric code is refused with the names
of the modules that changed (:func:`changed_modules`).  Edits anywhere else (the
report, the command line, the store, the docs) change neither hash.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Mapping

__version__ = "0.1.0"

__all__ = ["__version__", "KERNEL_MODULES", "METRIC_MODULES", "CODE_GROUPS", "module_digests",
           "kernel_hash", "metric_hash", "code_record", "changed_modules"]

KERNEL_MODULES = ("leaves.py", "sim/aircraft.py", "sim/model.py", "sim/control.py", "sim/engine.py", "sim/wind.py",
                  "sim/canonical.py", "trajectory.py", "sim/_numba_cache.py",
                  "sim/dop853.py", "sim/dp5.py", "sim/columns.py")
"""Modules (relative to the package) whose source defines what a run computes."""
METRIC_MODULES = ("run/pipeline.py", "adequacy/__init__.py", "adequacy/common.py", "adequacy/bounded.py",
                  "adequacy/topology.py", "adequacy/outcome.py", "sim/zerodyn.py", "runsummary.py",
                  "sim/linear.py", "sim/margins.py")
"""Modules whose source defines the figures computed from the runs (runs and pairs rows)."""
CODE_GROUPS = {"kernel": KERNEL_MODULES, "metric": METRIC_MODULES}
"""Group name -> its modules; the manifest records one entry per group."""

DIGEST_CHARS = 16
"""Hex digits kept of a SHA-256 (64 bits: no accidental collision among versions)."""
_PACKAGE = Path(__file__).parent


def _group(name: str) -> tuple[str, ...]:
    # Looked up when called, so that a test can stand in another module set.
    return {"kernel": KERNEL_MODULES, "metric": METRIC_MODULES}[name]


def module_digests(modules: tuple[str, ...], root: Path | None = None) -> dict[str, str]:
    """Module name -> SHA-256 (first :data:`DIGEST_CHARS` hex digits) of its source text.

    A module that does not exist has the digest ``"absent"``.
    """
    root = _PACKAGE if root is None else root
    out = {}
    for name in modules:
        path = root / name
        out[name] = (hashlib.sha256(path.read_bytes()).hexdigest()[:DIGEST_CHARS]
                     if path.exists() else "absent")
    return out


def _combined(digests: Mapping[str, str]) -> str:
    text = "".join(f"{name}\0{digest}\n" for name, digest in digests.items())
    return hashlib.sha256(text.encode()).hexdigest()[:DIGEST_CHARS]


@lru_cache(maxsize=None)
def _record(name: str, modules: tuple[str, ...]) -> tuple[str, tuple[tuple[str, str], ...]]:
    digests = module_digests(modules)
    return _combined(digests), tuple(digests.items())


def kernel_hash() -> str:
    """Hash of the kernel modules (:data:`KERNEL_MODULES`), 16 hex digits."""
    return _record("kernel", _group("kernel"))[0]


def metric_hash() -> str:
    """Hash of the metric modules (:data:`METRIC_MODULES`), 16 hex digits."""
    return _record("metric", _group("metric"))[0]


def code_record() -> dict[str, dict]:
    """What the manifest records of the code: per group its hash and its modules' digests.

    ``{"kernel": {"hash": ..., "modules": {"sim/model.py": ..., ...}}, "metric": {...}}``.
    """
    out = {}
    for name in CODE_GROUPS:
        combined, digests = _record(name, _group(name))
        out[name] = {"hash": combined, "modules": dict(digests)}
    return out


def changed_modules(recorded: Mapping[str, object] | None) -> dict[str, list[str]]:
    """Group -> the modules whose source differs from ``recorded`` (a :func:`code_record`).

    Only groups that differ appear; a group or module missing from ``recorded`` counts
    as changed (the directory was made by a version that did not record it).
    """
    now = code_record()
    out: dict[str, list[str]] = {}
    for name, current in now.items():
        before = recorded.get(name) if isinstance(recorded, Mapping) else None
        if isinstance(before, Mapping) and before.get("hash") == current["hash"]:
            continue
        old = before.get("modules") if isinstance(before, Mapping) else None
        old = old if isinstance(old, Mapping) else {}
        names = sorted(set(current["modules"]) | set(old))
        out[name] = [m for m in names if old.get(m) != current["modules"].get(m)] or names
    return out
