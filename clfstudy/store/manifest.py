"""The manifest of a run (``manifest.json``): versions, hashes, times, counts.

Pure functions that build the manifest's content;
:meth:`clfstudy.resultsdir.ResultsDir.write_manifest` writes it.
"""
from __future__ import annotations

import datetime as _dt
import os
import sys
from typing import Any, Mapping

__all__ = ["versions", "new_manifest", "finish_manifest"]


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def versions() -> dict[str, str]:
    """Versions of clfstudy, numpy, scipy, numba, pyarrow, pandas and Python."""
    from importlib import metadata

    from ..version import __version__

    out = {"clfstudy": __version__}
    for name in ("numpy", "scipy", "numba", "pyarrow", "pandas"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = sys.version.split()[0]
    return out


def new_manifest(study: Any, *, previous: Mapping[str, Any] | None = None) -> dict:
    """The manifest of a run that starts now (keeping the first start time on resume)."""
    from ..version import code_record

    previous = dict(previous or {})
    return {
        "study": study.name,
        "study_hash": study.study_hash,
        # the kernel and metric code that computed the results, one digest per module
        "code": code_record(),
        "versions": versions(),
        "models": list(study.models),
        # what readers need of the study without parsing study.yaml again
        "description": str(getattr(study, "description", "") or ""),
        "axes": [str(name) for name in getattr(study, "axes", {})],
        "tolerances": {str(k): float(v) for k, v in dict(getattr(study, "tolerances", {}) or {}).items()},
        "channels": [str(c) for c in getattr(study, "channels", ())],
        "adequacy": bool(getattr(study, "adequacy", True)),
        # sections whose readers need the study itself (its specs and cases)
        "sections": [s for s in ("refine", "sensitivity") if getattr(study, s, None) is not None],
        "n_cases": len(study.cases),
        "n_runs": len(study.cases) * len(study.models),
        "status": "running",
        "started": previous.get("started") or _now(),
        "finished": None,
        "sessions": list(previous.get("sessions", [])) + [{"started": _now(), "pid": os.getpid()}],
        "counts": previous.get("counts", {}),
    }


def finish_manifest(manifest: dict, *, status: str, counts: Mapping[str, int],
                    **session_info: Any) -> dict:
    """The manifest updated at the end of a run (``status`` complete | interrupted)."""
    manifest = dict(manifest)
    manifest["status"] = status
    manifest["finished"] = _now()
    manifest["counts"] = dict(counts)
    if manifest.get("sessions"):
        manifest["sessions"] = list(manifest["sessions"])
        manifest["sessions"][-1] = {**manifest["sessions"][-1], "finished": manifest["finished"],
                                    **session_info}
    return manifest
