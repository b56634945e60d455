"""The manifest of a results directory (``manifest.json``): its content, reading and writing it, and the checks of its format version and code."""
from __future__ import annotations

import datetime as _dt
import errno
import json
import os
from pathlib import Path
import sys
from typing import Any, Mapping

from .durable import NOFOLLOW, ResultsError, write_text_atomic
from .names import FORMAT_VERSION, read_text

__all__ = ["versions", "new_manifest", "finish_manifest", "read_manifest", "write_manifest",
           "other_code", "format_problem", "stored_output", "output_of", "manifest_problem",
           "ENTRY_TYPES"]

ENTRY_TYPES: dict = {"study": str, "study_hash": str, "status": str, "models": list, "axes": list,
                     "channels": list, "sections": list, "sessions": list, "description": str,
                     "tolerances": dict, "output": dict, "counts": dict, "code": dict,
                     "versions": dict, "trajectory_rows": dict, "digests": dict,
                     "report_files": list, "n_cases": int, "n_runs": int}
"""The JSON type of each entry of the manifest (absent entries aside): what the readers rely on."""

DEFAULT_OUTPUT = {"trajectories": "all", "every": 1}
"""The ``output`` of a study without an ``output`` block (every sample stored)."""


def stored_output(output: Any) -> dict:
    """The manifest's ``output`` entry of a study's ``output`` block
    (:class:`clfstudy.study.OutputSpec`; None: the default)."""
    if output is None:
        return dict(DEFAULT_OUTPUT)
    return {"trajectories": str(output.trajectories), "every": int(output.every)}


def output_of(manifest: Mapping[str, Any] | None) -> dict:
    """The ``output`` a results directory was run with (a manifest without one: the default)."""
    found = manifest.get("output") if isinstance(manifest, Mapping) else None
    if not isinstance(found, Mapping):
        return dict(DEFAULT_OUTPUT)
    return {**DEFAULT_OUTPUT, **{k: found[k] for k in DEFAULT_OUTPUT if k in found}}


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
        "format": FORMAT_VERSION,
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
        # which trajectory samples are stored (output_of reads it; absent: all of them)
        "output": stored_output(getattr(study, "output", None)),
        "n_cases": len(study.cases),
        "n_runs": len(study.cases) * len(study.models),
        "status": "running",
        "started": previous.get("started") or _now(),
        "finished": None,
        "sessions": list(previous.get("sessions", [])) + [{"started": _now(), "pid": os.getpid()}],
        "counts": previous.get("counts", {}),
        # the report's files stay the tool's own across a resume (``--force`` removes them)
        **({"report_files": list(previous["report_files"])}
           if isinstance(previous.get("report_files"), list) else {}),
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


def read_manifest(path: Path) -> dict | None:
    """The manifest at ``path``, ``None`` when there is none.

    Raises
    ------
    ResultsError
        When ``path`` is a link, not a file, not a JSON object, or an entry is not of its
        kind (:func:`manifest_problem`).
    """
    try:
        text = read_text(path)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path}: unreadable manifest ({exc})") from None
    try:
        manifest = json.loads(text)
    except ValueError as exc:
        raise ResultsError(f"{path}: damaged manifest (not JSON: {exc})") from None
    if not isinstance(manifest, dict):
        raise ResultsError(f"{path}: damaged manifest (not a JSON object)")
    problem = manifest_problem(manifest)
    if problem:
        raise ResultsError(f"{path} is damaged ({problem}); run the same command again (a run writes "
                           f"it anew) or choose another --out")
    return manifest


def write_manifest(path: Path, manifest: Mapping[str, Any]) -> None:
    """Write ``manifest`` to ``path`` atomically; on a full disk, in place (the blocks of the
    old file are reused), so that the manifest still says how the run ended."""
    # (ensure_ascii=False: text as UTF-8, not six bytes per character of non-ASCII text)
    text = json.dumps(manifest, indent=2, sort_keys=False, ensure_ascii=False) + "\n"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate (YAML's "\ud800"): escaped, as JSON can
        text = json.dumps(manifest, indent=2, sort_keys=False) + "\n"
    try:
        write_text_atomic(text, path)
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT) or not os.path.lexists(path):
            raise
        fd = os.open(path, os.O_WRONLY | NOFOLLOW)
        if os.fstat(fd).st_nlink > 1:  # never the manifest of another directory (a cp -al copy)
            os.close(fd)
            raise
        try:
            data = text.encode()
            os.write(fd, data)
            os.ftruncate(fd, len(data))
            os.fsync(fd)
        finally:
            os.close(fd)


def manifest_problem(manifest: Mapping[str, Any]) -> str | None:
    """What is wrong with the entries of a manifest (a list where a mapping belongs, a model that
    is not one of :data:`clfstudy.trajectory.MODELS`, a negative count), or ``None``."""
    from ..trajectory import MODELS

    for key, kind in ENTRY_TYPES.items():
        value = manifest.get(key)
        if value is None:
            continue
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            return f"its entry {key!r} is {type(value).__name__}, not {kind.__name__}"
    models = manifest.get("models") or []
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        return f"its models {unknown} are not among {list(MODELS)}"
    for key in ("n_cases", "n_runs"):
        if isinstance(manifest.get(key), int) and manifest[key] < 0:
            return f"its entry {key!r} is negative"
    return None


def format_problem(manifest: Mapping[str, Any] | None) -> str:
    """How the results format of ``manifest`` differs from this version's ("" when it does not).

    A directory without a readable manifest has no recorded format: nothing to compare.
    """
    if not isinstance(manifest, Mapping):
        return ""
    found = manifest.get("format")
    if found == FORMAT_VERSION:
        return ""
    what = f"results format {found}" if found is not None else "an older results format"
    return f"{what} (this clfstudy {_version()} reads and writes results format {FORMAT_VERSION})"


def _version() -> str:
    from ..version import __version__

    return __version__


def other_code(manifest: Mapping[str, Any] | None) -> str:
    """What of the code differs from the one that made ``manifest`` ("" when nothing does).

    E.g. ``"metric code (changed: adequacy/common.py)"``.  A directory without a manifest
    (interrupted before the first was written) holds nothing yet to compare.
    """
    from ..version import changed_modules

    if not isinstance(manifest, Mapping):
        return ""
    changed = changed_modules(manifest.get("code"))
    return " and ".join(f"{group} code (changed: {', '.join(modules)})"
                        for group, modules in changed.items())
