"""The results directory: file names, :class:`ResultsDir` (resume, orphans, consolidation),
the content of ``manifest.json``, :class:`BatchWriter` (the worker side) and :func:`compact`.

The results directory: file names, resume and consolidation.

Layout and commit protocol: see :mod:`clfstudy.store`.  :class:`ResultsDir`
knows the path of every file, decides whether a run starts, resumes or
overwrites (:meth:`ResultsDir.check`), prepares a run (:meth:`ResultsDir.begin`:
session token, orphan removal) and, at the end, merges the part files into
``runs.parquet`` and ``pairs.parquet`` (:meth:`ResultsDir.consolidate`).

The manifest of a run (``manifest.json``): versions, hashes, times, counts.

Pure functions that build the manifest's content;
:meth:`ResultsDir.write_manifest` writes it.

The worker side of the store: writing and committing one batch's part files.

The commit protocol (trajectory parts, then pairs, then the runs part as the
batch's done marker, under the session lock) is described in :mod:`clfstudy.store`.

Compaction of a completed study: a few trajectory files per model, and no ``parts/``.

While a study runs, every batch writes one trajectory part per model (the resume state
is in those files): its cases sorted by ``case_id`` (each case's rows in ``t`` order), in
row groups of whole cases of about :data:`ROW_GROUP_BYTES`, with ``case_id`` statistics.
Once the study is complete (``runs.parquet`` and ``pairs.parquet`` written, the manifest
says ``complete``), :func:`compact` joins each model's parts, in batch order, into
``trajectories/<model>/data-<k>.parquet`` by copying their row groups byte for byte
(:mod:`clfstudy.store.footer`: nothing is decoded or compressed again), so a reader
filtering on ``case_id`` opens at most one row group per batch.  It is one
separate step and atomic as seen from the directory:

1. the compacted files are written and fsynced under ``.trajectories-compact/``;
2. ``trajectories/`` is renamed to ``.trajectories-old/`` and the staging directory to
   ``trajectories/`` (the swap), then the old one is removed;
3. ``parts/`` is renamed to ``.parts-old/`` and removed.

:func:`recover` (called before compacting, and by the runner before a run) finishes
or undoes an interrupted compaction: a staging directory beside an intact
``trajectories/`` is dropped, a swap cut between its two renames is completed, and the
``.old`` directories are removed.  A completed, compacted directory
(:func:`is_compacted`) is left as it is by a new run of the same study.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import datetime as _dt
import errno
import fcntl
import json
import logging
import os
from pathlib import Path
import re
import secrets
import shutil
import stat
import sys
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..trajectory import MODELS, STATUSES
from .durable import (COMPRESSION, LOCK_FILE, NOFOLLOW, STATISTICS_COLUMNS, TMP_SUFFIX, ResultsError,
                      dictionary_array, fsync_dir, parquet_writer, write_parquet_atomic,
                      write_text_atomic, write_tmp)
from .footer import SchemaMismatch, concat_parquet
from .tables import (TRAJECTORY_SCHEMA, units, with_units, entry_problem, read_checked, verify_part,
                     rows_to_table, trajectories_table)

__all__ = ["ResultsDir", "ResumeState", "batch_id", "BATCH_METADATA_KEY", "versions",
           "new_manifest", "finish_manifest", "BatchWriter", "compact", "recover",
           "is_compacted", "ROW_GROUP_BYTES", "FILE_BYTES", "STAGING_DIR",
           "OLD_TRAJECTORIES_DIR", "OLD_PARTS_DIR", "DATA_PREFIX"]


log = logging.getLogger("clfstudy")




# --------------------------------------------------------------------------- names
STUDY_FILE = "study.yaml"
MANIFEST_FILE = "manifest.json"
RUNS_FILE = "runs.parquet"
PAIRS_FILE = "pairs.parquet"
TRAJECTORIES_DIR = "trajectories"
PARTS_DIR = "parts"
REPORT_DIR = "report"
UNITS_FILE = "units.json"
BOUNDARY_FILE = "boundary.parquet"
"""The located crossings of a study with a ``refine`` block (:mod:`clfstudy.refine`)."""
SENSITIVITY_FILE = "sensitivity.parquet"
"""The sensitivity indices of a study with a ``sensitivity`` block (:mod:`clfstudy.sensitivity`)."""
SESSION_FILE = ".session"
OWNED_ENTRIES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, TRAJECTORIES_DIR, PARTS_DIR,
                 REPORT_DIR, UNITS_FILE, BOUNDARY_FILE, SENSITIVITY_FILE, ".trajectories-compact", ".trajectories-old", ".parts-old")
"""What a results directory consists of.  ``force`` removes, inside these, only files the
store wrote (known by name: see :meth:`ResultsDir.wipe`), and nothing else."""
_DIRECTORIES = (TRAJECTORIES_DIR, PARTS_DIR, REPORT_DIR, ".trajectories-compact", ".trajectories-old",
                ".parts-old")
_FILES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, UNITS_FILE, BOUNDARY_FILE, SENSITIVITY_FILE,
          ".lock")
_LOCK_RE = re.compile(r"^clfstudy run lock, pid \d+\n$")
STATUS_KILLED = "killed"
"""Manifest status of a run that ended without recording its end (SIGKILL, crash, power cut):
written by the next run, and shown by :func:`clfstudy.store.load` while no run holds the lock."""
BATCH_METADATA_KEY = b"clfstudy.batch"
"""Schema metadata key of a runs part: JSON ``{"pairs": rows, "trajectories": {model: rows}}``,
what the batch's other parts hold (checked on resume)."""
_OUR_TMP_RE = re.compile(r"^\.(manifest\.json|study\.yaml|runs\.parquet|pairs\.parquet|units\.json)"
                         r"\.\d+-[0-9a-f]+" + re.escape(TMP_SUFFIX) + "$")

HASH_COMMENT = "# clfstudy study_hash:"
"""Prefix of the trailing comment of ``study.yaml`` that records the study hash."""
BATCH_ID_WIDTH = 8
"""Digits of a batch id (the first case's index): file names sort in case order."""
_PART_RE = re.compile(r"^(runs|pairs|part)-(\d+)\.parquet$")
_DATA_RE = re.compile(r"^data-\d+\.parquet$")
"""Compacted trajectory files (:func:`compact`)."""
_STAGING, _OLD_TRAJECTORIES, _OLD_PARTS = ".trajectories-compact", ".trajectories-old", ".parts-old"


def batch_id(first_index: int) -> str:
    """The id of the batch whose first case has index ``first_index``."""
    return f"{int(first_index):0{BATCH_ID_WIDTH}d}"


# --------------------------------------------------------------------------- results dir
@dataclass(frozen=True)
class ResumeState:
    """What a results directory holds when a run starts."""

    done_case_ids: frozenset
    n_orphans: int
    session: str
    damaged: tuple = ()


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


class ResultsDir:
    """Paths and whole-directory operations of one results directory."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    study_yaml = property(lambda self: self.root / STUDY_FILE)
    manifest_path = property(lambda self: self.root / MANIFEST_FILE)
    runs_path = property(lambda self: self.root / RUNS_FILE)
    units_path = property(lambda self: self.root / UNITS_FILE)
    pairs_path = property(lambda self: self.root / PAIRS_FILE)
    trajectories = property(lambda self: self.root / TRAJECTORIES_DIR)
    parts = property(lambda self: self.root / PARTS_DIR)
    session_path = property(lambda self: self.root / PARTS_DIR / SESSION_FILE)

    def model_dir(self, model: str) -> Path:
        return self.trajectories / model

    def runs_part(self, bid: str) -> Path:
        return self.parts / f"runs-{bid}.parquet"

    def pairs_part(self, bid: str) -> Path:
        return self.parts / f"pairs-{bid}.parquet"

    def trajectory_part(self, model: str, bid: str) -> Path:
        return self.model_dir(model) / f"part-{bid}.parquet"

    # ---------------------------------------------------------------- reading state
    def read_manifest(self) -> dict | None:
        """The manifest, ``None`` when there is none.

        Raises
        ------
        ResultsError
            When ``manifest.json`` is a link, not a file, or not a JSON object.
        """
        try:
            text = _read_text(self.manifest_path)
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{self.manifest_path}: unreadable manifest ({exc})") from None
        try:
            manifest = json.loads(text)
        except ValueError as exc:
            raise ResultsError(f"{self.manifest_path}: damaged manifest (not JSON: {exc})") from None
        if not isinstance(manifest, dict):
            raise ResultsError(f"{self.manifest_path}: damaged manifest (not a JSON object)")
        return manifest

    def _yaml_hash(self) -> str | None:
        try:
            text = _read_text(self.study_yaml)
        except (OSError, ValueError):
            return None
        for line in reversed(text.splitlines()):
            if line.startswith(HASH_COMMENT):
                return line[len(HASH_COMMENT):].strip() or None
        return None

    def stored_hash(self) -> str | None:
        """The study hash recorded in the manifest (or in study.yaml's trailing comment)."""
        try:
            manifest = self.read_manifest()
        except ResultsError:
            manifest = None
        if manifest and manifest.get("study_hash"):
            return str(manifest["study_hash"])
        return self._yaml_hash()

    def owned(self) -> bool:
        """Whether this is a clfstudy results directory: a readable manifest, or a
        ``study.yaml`` carrying the hash comment (when the manifest was damaged)."""
        if entry_problem(self.manifest_path) is None and self.manifest_path.exists():
            try:
                manifest = self.read_manifest()
            except ResultsError:
                manifest = None
            if isinstance(manifest, dict) and manifest.get("study_hash") and \
                    isinstance(manifest.get("versions"), dict) and "clfstudy" in manifest["versions"]:
                return True
        return entry_problem(self.study_yaml) is None and self._yaml_hash() is not None

    def _leftovers_only(self, names: list[str]) -> bool:
        """Whether ``names`` are only what a run leaves before its manifest exists: its lock
        file (recognised by its content) and temp files of its own."""
        for name in names:
            if _OUR_TMP_RE.match(name):
                continue
            if name == LOCK_FILE and entry_problem(self.root / LOCK_FILE) is None:
                try:
                    with open(self.root / LOCK_FILE, "rb") as fh:
                        if _LOCK_RE.match(fh.read(64).decode(errors="replace")):
                            continue
                except OSError:
                    pass
            return False
        return True

    def _bad_entries(self) -> list[str]:
        """Entries with a name the store owns that hold something else (a link, a directory
        in place of a file...): ``"path problem"`` each."""
        found = []
        for name in _FILES:
            problem = entry_problem(self.root / name)
            if problem:
                found.append(f"{self.root / name} {problem}")
        for name in _DIRECTORIES:
            problem = entry_problem(self.root / name, directory=True)
            if problem:
                found.append(f"{self.root / name} {problem}")
        if not found:
            for path, is_dir in self._owned_inner():
                problem = entry_problem(path, directory=is_dir)
                if problem:
                    found.append(f"{path} {problem}")
        return found

    def _model_dirs(self, base: Path) -> list[Path]:
        """The model directories (named in :data:`clfstudy.trajectory.MODELS`) under ``base``."""
        return [base / m for m in MODELS if os.path.lexists(base / m)]

    def _owned_inner(self) -> Iterable[tuple[Path, bool]]:
        """(path, is a directory) of the store's entries inside parts/ and trajectories/
        (and the staging directories of compaction)."""
        for parts in (self.parts, self.root / _OLD_PARTS):
            if parts.is_dir() and not parts.is_symlink():
                for entry in os.scandir(parts):
                    if _PART_RE.match(entry.name) or entry.name == SESSION_FILE:
                        yield Path(entry.path), False
        for base in (self.trajectories, self.root / _STAGING, self.root / _OLD_TRAJECTORIES):
            if not base.is_dir() or base.is_symlink():
                continue
            for model_dir in self._model_dirs(base):
                yield model_dir, True
                if model_dir.is_dir() and not model_dir.is_symlink():
                    for sub in os.scandir(model_dir):
                        if _PART_RE.match(sub.name) or _DATA_RE.match(sub.name):
                            yield Path(sub.path), False

    def check(self, study_hash: str, *, force: bool = False) -> str:
        """Decide, without writing, what a run of the study ``study_hash`` does here.

        Returns ``"new"`` (absent or empty directory), ``"resume"`` (same study) or
        ``"overwrite"`` (``force`` on a clfstudy results directory, of this study or another).

        Raises
        ------
        ResultsError
            The path is not a directory (or lies under a file); the directory is not
            empty and not a clfstudy results directory (``force`` does not change that);
            it holds another study's results and ``force`` is false; or one of the names
            the store owns holds a symbolic link or the wrong kind of entry.
        """
        root = self.root
        if not root.exists():
            parent = root.parent
            while not parent.exists() and parent != parent.parent:
                parent = parent.parent
            if not parent.is_dir():
                raise ResultsError(f"{root}: {parent} is not a directory; choose another --out")
            return "new"
        if not root.is_dir():
            raise ResultsError(f"{root} exists and is not a directory; choose another --out")
        names = sorted(os.listdir(root))
        if not names or self._leftovers_only(names):
            return "new"
        if not self.owned():
            shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
            raise ResultsError(
                f"{root} is not empty and is not a clfstudy results directory (it holds {shown}); "
                f"clfstudy writes only into a new or empty directory or its own results: "
                f"choose another --out")
        self.check_entries()
        if force:
            return "overwrite"
        stored = self.stored_hash()
        try:
            manifest = self.read_manifest()
        except ResultsError:
            manifest = None
        if stored == study_hash:
            changed = other_code(manifest)
            if changed:
                raise ResultsError(
                    f"{root} holds this study's results computed by other {changed}; resuming would "
                    f"mix them with results of this code: use --force to compute them again or --out "
                    f"to write elsewhere")
            return "resume"
        raise ResultsError(
            f"{root} was made by a different study (hash {stored}, this study {study_hash}); "
            f"use --force to start over or --out to write elsewhere")

    # ---------------------------------------------------------------- preparing a run
    def wipe(self) -> None:
        """Remove the results, only files the store wrote, known by name.

        The top-level files (``study.yaml``, ``runs.parquet``, ``pairs.parquet``,
        ``units.json``, ``manifest.json`` last); in ``parts/`` and ``trajectories/<model>/``
        (and the staging directories of compaction) the part and data files, the session
        marker and temp files; in ``report/`` the files the manifest lists
        (``report_files``).  A directory is removed only when that leaves it empty;
        anything else stays.
        """
        try:
            manifest = self.read_manifest() or {}
        except ResultsError:
            manifest = {}
        report_files = [n for n in manifest.get("report_files", []) if isinstance(n, str)
                        and "/" not in n and n not in ("", ".", "..")]
        plan: list[Path] = [self.root / n for n in (RUNS_FILE, PAIRS_FILE, UNITS_FILE, STUDY_FILE)]
        plan += [self.report / n for n in report_files]
        bases = [self.trajectories, self.root / _STAGING, self.root / _OLD_TRAJECTORIES]
        dirs = [d for base in bases if base.is_dir() and not base.is_symlink()
                for d in self._model_dirs(base)]
        dirs += [self.parts, self.root / _OLD_PARTS]
        for d in dirs:
            if d.is_dir() and not d.is_symlink():
                plan += [p for p in d.iterdir() if _PART_RE.match(p.name) or _DATA_RE.match(p.name)
                         or p.name == SESSION_FILE
                         or (p.name.startswith(".") and p.name.endswith(TMP_SUFFIX))]
        for path in plan:
            if entry_problem(path) is None:  # a regular file (never a link, never a directory)
                path.unlink(missing_ok=True)
        kept = []
        for d in dirs + bases + [self.report]:
            try:
                os.rmdir(d)
            except (FileNotFoundError, NotADirectoryError):
                pass
            except OSError:
                kept.append(d)
        if kept:
            log.warning("kept %s: they hold files clfstudy did not write", ", ".join(map(str, kept)))
        self.manifest_path.unlink(missing_ok=True)

    report = property(lambda self: self.root / REPORT_DIR)

    def check_entries(self) -> None:
        """Refuse a directory where a name the store owns holds a link or the wrong kind of entry.

        Raises
        ------
        ResultsError
        """
        bad = self._bad_entries()
        if bad:
            raise ResultsError(f"{bad[0]}; remove it or choose another --out"
                               + (f" ({len(bad) - 1} more such entries)" if len(bad) > 1 else ""))

    def record_report(self, paths: Iterable[os.PathLike | str]) -> None:
        """List the report's files in the manifest (so that ``--force`` knows them as ours)."""
        manifest = self.read_manifest()
        if manifest is None:
            return
        names = [Path(p).name for p in paths if Path(p).parent.resolve() == self.report.resolve()]
        known = [n for n in manifest.get("report_files", []) if isinstance(n, str)]
        manifest["report_files"] = sorted(set(known) | set(names))
        self.write_manifest(manifest)

    def claim(self, manifest: Mapping[str, Any]) -> bool:
        """Write ``manifest.json`` if there is none (it marks the directory as ours before
        anything else is made in it); whether it was written."""
        if os.path.lexists(self.manifest_path):
            return False
        self.write_manifest(manifest)
        return True

    def _mkdir(self, path: Path) -> None:
        try:
            os.mkdir(path)
        except FileExistsError:
            problem = entry_problem(path, directory=True)
            if problem:
                raise ResultsError(f"{path} {problem}; remove it or choose another --out") from None

    def ensure_study_yaml(self, study: Any) -> None:
        """Write ``study.yaml`` when it is absent or does not carry this study's hash (damaged)."""
        if self._yaml_hash() != study.study_hash:
            write_text_atomic(_study_yaml_text(study), self.study_yaml)

    def begin(self, study: Any, case_order: Sequence[str] | None = None,
              models: Sequence[str] | None = None) -> ResumeState:
        """Start (or resume) a run here; the caller holds the :class:`RunLock` and has
        claimed the directory (:meth:`claim`).

        Writes ``study.yaml`` (when absent), installs a new session token (fencing off
        workers of earlier runs), removes temp files, orphan parts and damaged batches
        (:meth:`prune_and_scan`) and returns the ids of the finished cases.
        """
        for d in (self.parts, self.trajectories):
            self._mkdir(d)
        self.ensure_study_yaml(study)  # absent, or damaged: it is ours to rewrite
        session = secrets.token_hex(8)
        with self._session_lock() as fd:  # waits for commits in flight of stray workers
            os.ftruncate(fd, 0)
            os.write(fd, session.encode())
            os.fsync(fd)
            done, n_orphans, damaged = self.prune_and_scan(case_order, models, report=True)
        return ResumeState(done_case_ids=frozenset(done), n_orphans=n_orphans, session=session,
                           damaged=tuple(damaged))

    def rescan(self, case_order: Sequence[str], models: Sequence[str]) -> tuple[set[str], list[str]]:
        """:meth:`prune_and_scan` again at the end of a run (under the session lock): finished case ids
        and the damaged files removed."""
        with self._session_lock():
            done, _, damaged = self.prune_and_scan(case_order, models, report=True)
        return done, damaged

    class _SessionLock:
        def __init__(self, path: Path):
            self.path, self.fd = path, -1

        def __enter__(self) -> int:
            try:
                self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | NOFOLLOW, 0o644)
            except OSError as exc:
                if exc.errno == errno.ELOOP:
                    raise ResultsError(f"{self.path} is a symbolic link (clfstudy never follows links "
                                       f"in a results directory); remove it") from None
                raise
            if not stat.S_ISREG(os.fstat(self.fd).st_mode):
                os.close(self.fd)
                raise ResultsError(f"{self.path} is not a regular file; remove it")
            fcntl.flock(self.fd, fcntl.LOCK_EX)
            return self.fd

        def __exit__(self, *exc) -> None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)

    def _session_lock(self) -> "ResultsDir._SessionLock":
        return ResultsDir._SessionLock(self.session_path)

    def _part_dirs(self) -> list[Path]:
        return [self.parts] + ([d for d in self._model_dirs(self.trajectories)
                                if d.is_dir() and not d.is_symlink()]
                               if self.trajectories.is_dir() else [])

    def _part_files(self) -> Iterable[tuple[str, str, Path]]:
        """(kind, batch id, path) of every part file; kind runs | pairs | part."""
        for d in self._part_dirs():
            for path in sorted(d.iterdir()):
                m = _PART_RE.match(path.name)
                if m:
                    yield m.group(1), m.group(2), path

    def prune_and_scan(self, case_order: Sequence[str] | None = None, models: Sequence[str] | None = None, *,
             report: bool = False) -> tuple[set[str], int, list[str]]:
        """Remove temp files, orphan parts and damaged batches; return (finished case ids,
        orphans removed, damaged files).

        A batch is finished when its runs part (the done marker) is sound and holds,
        in case order from the batch's first case, one row per model for each of its
        cases; and each part its runs part announces (:data:`BATCH_METADATA_KEY`) is sound,
        with the announced rows and only the batch's cases (:func:`verify_part`).
        Without ``case_order`` only the files themselves are checked.  A batch that
        fails is removed, so that it runs again; ``report`` logs one warning line per
        damaged file.
        """
        for d in self._part_dirs():
            for path in d.iterdir():
                if path.name.startswith(".") and path.name.endswith(TMP_SUFFIX) and \
                        entry_problem(path) is None:
                    path.unlink(missing_ok=True)
        files = list(self._part_files())
        by_batch: dict[str, dict[str, Path]] = {}
        for kind, bid, path in files:
            key = kind if kind != "part" else f"part:{path.parent.name}"
            by_batch.setdefault(bid, {})[key] = path
        done: set[str] = set()
        damaged: list[str] = []
        n_orphans = 0
        covered = -1  # the last case position held by a batch already accepted
        order = sorted(by_batch, key=int)
        checked = self._check_batches({bid: by_batch[bid] for bid in order if "runs" in by_batch[bid]},
                                      case_order, models)
        for bid in order:
            paths = by_batch[bid]
            if "runs" not in paths:
                # A crash between a batch's commits, or a deleted done marker: the batch reruns.
                if report:
                    log.warning("%s is missing (the batch's other parts are there); its batch (from "
                                "case %d) runs again", self.runs_part(bid), int(bid))
                for path in paths.values():
                    path.unlink(missing_ok=True)
                    n_orphans += 1
                continue
            problem, ids = checked[bid]
            if ids and case_order is not None and int(bid) <= covered:  # (checked first, as it was)
                problem = (paths["runs"], f"overlaps the batch before it (case {int(bid)} is already done)")
            if problem is None:
                done.update(ids)
                covered = int(bid) + len(ids) - 1
                continue
            bad, reason = problem
            span = (f"case {int(bid)}" if len(ids) == 1 else
                    f"cases {int(bid)}-{int(bid) + len(ids) - 1}" if ids else
                    f"from case {int(bid)}")
            damaged.append(str(bad))
            if report:
                log.warning("%s is damaged (%s); its batch (%s) runs again", bad, reason, span)
            paths["runs"].unlink(missing_ok=True)  # the done marker first
            for key, path in paths.items():
                if key != "runs" and entry_problem(path) is None:
                    path.unlink(missing_ok=True)
        return done, n_orphans, damaged

    def _check_batches(self, batches: Mapping[str, Mapping[str, Path]], case_order: Sequence[str] | None,
                       models: Sequence[str] | None) -> dict:
        """:meth:`_check_batch` of every batch (by id), in threads: reading the parts releases the
        interpreter lock.  (Whether a batch overlaps the one before is the caller's check.)"""
        def one(bid: str):
            return self._check_batch(int(bid), batches[bid], case_order, models)

        with ThreadPoolExecutor(max_workers=READ_THREADS) as pool:
            return dict(zip(batches, pool.map(one, batches)))

    def _check_batch(self, first: int, paths: Mapping[str, Path], case_order: Sequence[str] | None,
                     models: Sequence[str] | None):
        """``(None, case ids)`` for a sound batch, else ``((file, reason), case ids)``."""
        runs = paths["runs"]
        problem = verify_part(runs)
        if problem:
            return (runs, problem), []
        try:
            table = pq.read_table(runs, columns=["case_id", "model"])
            meta = pq.read_schema(runs).metadata or {}
        except (pa.ArrowException, OSError) as exc:
            return (runs, f"unreadable ({str(exc).splitlines()[0][:120]})"), []
        rows = list(zip(table.column("case_id").to_pylist(), table.column("model").to_pylist()))
        ids = list(dict.fromkeys(c for c, _ in rows))
        if case_order is not None:
            expected = list(case_order[first:first + len(ids)])
            if ids != expected:
                return (runs, "holds cases that are not the study's cases at its position"), ids
            if models is not None and sorted(rows) != sorted((c, m) for c in ids for m in models):
                return (runs, f"does not hold one row per model ({', '.join(models)}) of each case"), ids
        announced = None
        if BATCH_METADATA_KEY in meta:
            try:
                announced = json.loads(meta[BATCH_METADATA_KEY])
            except ValueError:
                return (runs, "unreadable batch metadata"), ids
        expected_parts: dict[str, int | None] = {}
        if announced is not None:
            if announced.get("pairs"):
                expected_parts["pairs"] = int(announced["pairs"])
            for model, n in (announced.get("trajectories") or {}).items():
                if n:
                    expected_parts[f"part:{model}"] = int(n)
        else:  # an older runs part: check the files that are there
            expected_parts = {k: None for k in paths if k != "runs"}
        for key, n_rows in expected_parts.items():
            path = paths.get(key)
            if path is None:
                kind, _, model = key.partition(":")
                path = self.trajectory_part(model, batch_id(first)) if model else self.pairs_part(
                    batch_id(first))
            problem = verify_part(path, ids, rows=n_rows)
            if problem:
                return (path, problem), ids
        return None, ids

    @staticmethod
    def remove_owned_tree(path: Path) -> bool:
        """Remove the directory ``path`` of the store (a compaction staging or old directory):
        its part, data, session and temp files, then every directory left empty.  Links and
        files of other names are left, and so is their directory (a warning names it).

        Returns
        -------
        bool
            Whether ``path`` is gone.
        """
        if not os.path.lexists(path) or entry_problem(path, directory=True):
            return not os.path.lexists(path)

        def walk(d: Path) -> bool:
            empty = True
            for entry in os.scandir(d):
                if entry.is_dir(follow_symlinks=False):
                    empty = walk(Path(entry.path)) and empty
                elif entry.is_file(follow_symlinks=False) and (
                        _PART_RE.match(entry.name) or _DATA_RE.match(entry.name)
                        or entry.name == SESSION_FILE or entry.name.endswith(TMP_SUFFIX)):
                    os.unlink(entry.path)
                else:
                    empty = False
            if empty:
                os.rmdir(d)
            return empty

        gone = walk(Path(path))
        if not gone:
            log.warning("kept %s: it holds files clfstudy did not write", path)
        return gone

    @staticmethod
    def move_foreign(old: Path, new: Path) -> None:
        """Move what the store did not write from the directory ``old`` to the same place under
        ``new`` (when that place is free): a swap of ``trajectories/`` keeps the user's files."""
        for entry in sorted(os.scandir(old), key=lambda e: e.name):
            target = new / entry.name
            if entry.is_dir(follow_symlinks=False):
                if os.path.lexists(target):
                    if entry_problem(target, directory=True) is None:
                        ResultsDir.move_foreign(Path(entry.path), target)
                    continue
                os.rename(entry.path, target)  # a directory of the user's, whole
            elif not (entry.is_file(follow_symlinks=False) and (
                    _PART_RE.match(entry.name) or _DATA_RE.match(entry.name)
                    or entry.name.endswith(TMP_SUFFIX))) and not os.path.lexists(target):
                os.rename(entry.path, target)

    def compacted_files(self) -> list[Path]:
        """The compacted trajectory files (``trajectories/<model>/data-<k>.parquet``)."""
        return [p for d in self._part_dirs()[1:] for p in sorted(d.iterdir()) if _DATA_RE.match(p.name)]

    def trajectory_rows(self) -> dict[str, int]:
        """Rows of the trajectories per model, from the file footers (parts or compacted files)."""
        rows: dict[str, int] = {}
        for model_dir in self._model_dirs(self.trajectories):
            files = [p for p in sorted(model_dir.iterdir())
                     if _PART_RE.match(p.name) or _DATA_RE.match(p.name)]
            rows[model_dir.name] = sum(pq.ParquetFile(p).metadata.num_rows for p in files)
        return rows

    def verify_complete(self, case_order: Sequence[str], models: Sequence[str],
                        manifest: Mapping[str, Any], *, pairs: bool = True) -> str | None:
        """What is wrong with a completed, compacted directory (``"path: reason"``), or ``None``.

        ``runs.parquet`` must hold one row per (case, model) in case then model order,
        ``pairs.parquet`` one row per case (two models and ``pairs``: the adequacy metrics
        on), and the compacted trajectory
        files of each model only the study's cases, as many rows as the manifest recorded
        (``trajectory_rows``).  A damaged ``units.json`` is rewritten from the tables.
        """
        order = [m for m in MODELS if m in models]
        problem = verify_part(self.runs_path, case_order, rows=len(case_order) * len(order))
        if problem is None:
            table = pq.read_table(self.runs_path, columns=["case_id", "model"])
            got = list(zip(table.column("case_id").to_pylist(), table.column("model").to_pylist()))
            if got != [(c, m) for c in case_order for m in order]:
                problem = "does not hold one row per case and model, in case order"
        if problem:
            return f"{self.runs_path} {problem}"
        if pairs and set(MODELS) <= set(models):
            problem = verify_part(self.pairs_path, case_order, rows=len(case_order))
            if problem:
                return f"{self.pairs_path} {problem}"
        expected = manifest.get("trajectory_rows") or {}
        for model in order:
            model_dir = self.model_dir(model)
            files = sorted(p for p in model_dir.iterdir() if _DATA_RE.match(p.name)) \
                if model_dir.is_dir() else []
            total = 0
            for path in files:
                problem = verify_part(path, case_order)
                if problem:
                    return f"{path} {problem}"
                total += pq.ParquetFile(path).metadata.num_rows
            if model in expected and total != int(expected[model]):
                what = "missing" if not files else f"holds {total} rows, expected {expected[model]}"
                return f"{model_dir} {what} (trajectories of model {model})"
        try:
            json.loads(_read_text(self.units_path))
        except (OSError, ValueError):
            runs = pq.read_schema(self.runs_path)
            table_units = {"runs": units(runs)}
            if self.pairs_path.exists():
                table_units["pairs"] = units(pq.read_schema(self.pairs_path))
            table_units["trajectories"] = units(TRAJECTORY_SCHEMA)
            log.warning("%s was damaged; rewritten from the tables", self.units_path)
            write_text_atomic(json.dumps(table_units, indent=1) + "\n", self.units_path)
        return None

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        """Write ``manifest.json`` atomically; on a full disk, in place (the blocks of the old
        file are reused), so that the manifest still says how the run ended."""
        text = json.dumps(manifest, indent=2, sort_keys=False) + "\n"
        try:
            write_text_atomic(text, self.manifest_path)
        except OSError as exc:
            if exc.errno not in (errno.ENOSPC, errno.EDQUOT) or not os.path.lexists(self.manifest_path):
                raise
            fd = os.open(self.manifest_path, os.O_WRONLY | NOFOLLOW)
            try:
                data = text.encode()
                os.write(fd, data)
                os.ftruncate(fd, len(data))
                os.fsync(fd)
            finally:
                os.close(fd)

    # ---------------------------------------------------------------- the end of a run
    def part_counts(self) -> dict[str, int]:
        """Runs by status over the finished batches (without consolidating; a part that
        cannot be read is left out)."""
        counts = {s: 0 for s in STATUSES}
        for kind, _, path in self._part_files():
            if kind == "runs":
                try:
                    statuses = read_checked(path, ["status"]).column("status").to_pylist()
                except ValueError:
                    continue
                for status in statuses:
                    counts[status] = counts.get(status, 0) + 1
        return counts

    def _read_parts(self, kind: str) -> pa.Table | None:
        """The parts of one kind concatenated.

        Raises
        ------
        ResultsError
            When a part cannot be read (damaged after the run verified it), naming it.
        """
        paths = [path for k, _, path in self._part_files() if k == kind]
        try:
            # small files of many columns: their decoding releases the interpreter lock, and the
            # workers are done, so they are read side by side
            with ThreadPoolExecutor(max_workers=READ_THREADS) as pool:
                tables = list(pool.map(read_checked, paths))
        except ValueError as exc:
            raise ResultsError(f"{exc}; run the same command again: its batch is recomputed") from None
        if not tables:
            return None
        names: dict[str, None] = {}
        for t in tables:
            for n in t.column_names:
                names.setdefault(n, None)
        table = pa.concat_tables(tables, promote_options="permissive")
        meta = {k: v for k, v in (table.schema.metadata or {}).items() if k != BATCH_METADATA_KEY}
        return table.select(list(names)).replace_schema_metadata(meta or None)

    def read_finished(self, runs_columns: Sequence[str], pairs_columns: Sequence[str]) -> tuple:
        """``(runs, pairs)`` DataFrames of the cases finished so far, with those of the columns
        that exist: from the part files while a study runs, else from ``runs.parquet`` and
        ``pairs.parquet``.  A part that cannot be read is left out (its batch will be found
        damaged and run again); ``pairs`` is None when there are none."""
        def read(paths: list[Path], columns: Sequence[str]):
            frames = []
            for path in paths:
                try:
                    names = pq.read_schema(path).names
                    frames.append(pq.read_table(path, columns=[c for c in columns if c in names]))
                except (pa.ArrowException, OSError, ValueError):
                    continue
            if not frames:
                return None
            return pa.concat_tables(frames, promote_options="permissive").to_pandas()

        files = list(self._part_files()) if self.parts.is_dir() else []
        runs_parts = [p for kind, _, p in files if kind == "runs"]
        if runs_parts:
            pairs_parts = [p for kind, _, p in files if kind == "pairs"]
            return read(runs_parts, runs_columns), read(pairs_parts, pairs_columns)
        runs = read([self.runs_path], runs_columns) if self.runs_path.exists() else None
        pairs = read([self.pairs_path], pairs_columns) if self.pairs_path.exists() else None
        return runs, pairs

    def write_table(self, name: str, table: pa.Table) -> Path:
        """Write a table the store derives from the results (``boundary.parquet``,
        ``sensitivity.parquet``) atomically, with its units."""
        if name not in (BOUNDARY_FILE, SENSITIVITY_FILE):
            raise ValueError(f"{name!r} is not a derived table of a results directory")
        path = self.root / name
        write_parquet_atomic(with_units(table), path)
        return path

    def consolidate(self, case_order: Sequence[str], *,
                    model_order: Sequence[str] = MODELS) -> dict[str, int]:
        """Write ``runs.parquet`` and ``pairs.parquet`` from the parts; return counts by status.

        Rows are sorted by case index (the position in ``case_order``) then model
        (position in ``model_order``).

        Raises
        ------
        ResultsError
            When a (case, model) appears twice or a case is unknown (a corrupt directory).
        """
        rank = {cid: i for i, cid in enumerate(case_order)}
        mrank = {m: i for i, m in enumerate(model_order)}
        runs = self._read_parts("runs")
        counts = {s: 0 for s in STATUSES}
        if runs is None:
            return counts
        runs = with_units(_sorted(runs, rank, mrank, self.root, ("case_id", "model")))
        write_parquet_atomic(runs, self.runs_path)
        pairs = self._read_parts("pairs")
        table_units = {"runs": units(runs.schema)}
        if pairs is not None:
            pairs = with_units(_sorted(pairs, rank, mrank, self.root, ("case_id",)))
            write_parquet_atomic(pairs, self.pairs_path)
            table_units["pairs"] = units(pairs.schema)
        table_units["trajectories"] = units(TRAJECTORY_SCHEMA)
        write_text_atomic(json.dumps(table_units, indent=1) + "\n", self.units_path)
        for status in runs.column("status").to_pylist():
            counts[status] = counts.get(status, 0) + 1
        return counts


def _sorted(table: pa.Table, rank: Mapping[str, int], mrank: Mapping[str, int], root: Path,
            key: tuple[str, ...]) -> pa.Table:
    ids = table.column("case_id").to_pylist()
    unknown = sorted({c for c in ids if c not in rank})
    if unknown:
        raise ResultsError(f"{root}: parts hold cases not in the study ({unknown[:3]}...); "
                           f"use --force to start over")
    k1 = np.array([rank[c] for c in ids], dtype=np.int64)
    if "model" in key:
        models = table.column("model").to_pylist()
        k2 = np.array([mrank.get(m, len(mrank)) for m in models], dtype=np.int64)
        order = np.lexsort((k2, k1))
        pairs = set(zip(k1.tolist(), k2.tolist()))
    else:
        order = np.argsort(k1, kind="stable")
        pairs = set(k1.tolist())
    if len(pairs) != table.num_rows:
        raise ResultsError(f"{root}: duplicate rows in the parts; use --force to start over")
    return table.take(pa.array(order))


def _read_text(path: Path, limit: int = 16 * 1024 * 1024) -> str:
    """A small text file the store wrote, opened without following a link (ELOOP -> ValueError)."""
    try:
        fd = os.open(path, os.O_RDONLY | NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ValueError("it is a symbolic link") from None
        raise
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise ValueError("not a regular file")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit} bytes")
    return data.decode("utf-8")


def _study_yaml_text(study: Any) -> str:
    text = getattr(study, "source_text", "") or ""
    lines = [ln for ln in text.splitlines() if not ln.startswith(HASH_COMMENT)]
    body = "\n".join(lines).rstrip("\n")
    return (f"{body}\n\n# clfstudy: the hash of the resolved cases (compared on resume)\n"
            f"{HASH_COMMENT} {study.study_hash}\n")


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


class BatchWriter:
    """Writes one batch's part files (used inside a worker).

    The batch's trajectories are buffered (a batch is at most a few tens of cases) and
    written per model sorted by ``case_id``, in row groups of whole cases
    (:func:`write_trajectory_part`).  :meth:`commit` writes every part to a temp file,
    then renames the trajectory parts, the pairs part and, last, the runs part.
    """

    def __init__(self, root: str | os.PathLike, bid: str, session: str, *,
                 input_types: Mapping[str, pa.DataType] | None = None):
        self.dir = ResultsDir(root)
        self.bid = bid
        self.session = session
        self.input_types = dict(input_types or {})
        self._trajectories: dict[str, list[tuple[str, Any]]] = {}
        self.runs: list[dict] = []
        self.pairs: list[dict] = []

    def add(self, case_id: str, runs: Sequence[Mapping], pair: Mapping | None,
            trajectories: Mapping[str, Any]) -> None:
        """One case: its runs rows, its pair row (or None) and model -> RunResult."""
        for model, result in trajectories.items():
            if len(result.columns.get("t", ())):
                self._trajectories.setdefault(model, []).append((case_id, result))
        self.runs.extend(dict(r) for r in runs)
        if pair is not None:
            self.pairs.append(dict(pair))

    def abort(self) -> None:
        """Drop what was buffered (nothing is on disk before :meth:`commit`)."""
        self._trajectories.clear()
        self.runs, self.pairs = [], []

    def commit(self) -> bool:
        """Make the batch visible; ``False`` (and nothing written) if a newer run took over."""
        staged: list[tuple[Path, Path]] = []
        announced: dict = {"pairs": len(self.pairs), "trajectories": {}}
        try:
            for model in sorted(self._trajectories):
                final = self.dir.trajectory_part(model, self.bid)
                self.dir._mkdir(final.parent)  # never through a link
                runs = sorted(self._trajectories[model], key=lambda run: run[0])
                table = trajectories_table(runs, model=model)
                announced["trajectories"][model] = table.num_rows
                lengths = [len(result.columns["t"]) for _, result in runs]
                staged.append((write_tmp(final, lambda fh: write_trajectory_part(fh, table, lengths)),
                               final))
            if self.pairs:
                final = self.dir.pairs_part(self.bid)
                staged.append((self._stage(rows_to_table(self.pairs, types=self.input_types),
                                           final), final))
            final = self.dir.runs_part(self.bid)
            runs = rows_to_table(self.runs, types=self.input_types)
            # The done marker says what the batch's other parts hold, for the checks on resume.
            runs = runs.replace_schema_metadata({**(runs.schema.metadata or {}),
                                                 BATCH_METADATA_KEY: json.dumps(announced).encode()})
            staged.append((self._stage(runs, final), final))
            return self._replace_all(staged)
        finally:
            for tmp, _ in staged:
                tmp.unlink(missing_ok=True)
            self.abort()

    def _stage(self, table: pa.Table, final: Path) -> Path:
        return write_tmp(final, parquet_writer(table))

    def _replace_all(self, staged: list[tuple[Path, Path]]) -> bool:
        try:
            fd = os.open(self.dir.session_path, os.O_RDONLY | NOFOLLOW)
        except (FileNotFoundError, OSError):  # gone, or a link in its place: not our session
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            if os.read(fd, 64).decode() != self.session:
                return False
            for tmp, final in staged:
                if final.parent != self.dir.parts:
                    os.replace(tmp, final)
            for d in sorted({final.parent for _, final in staged}):
                if d != self.dir.parts:
                    fsync_dir(d)  # the trajectories are durable before the done marker
            for tmp, final in staged:
                if final.parent == self.dir.parts:  # pairs, then runs (the done marker) last
                    os.replace(tmp, final)
            fsync_dir(self.dir.parts)
            return True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


READ_THREADS = 4
"""Threads that read the runs or pairs parts at consolidation."""
ROW_GROUP_BYTES = 1 << 20
"""Target uncompressed size of a row group of a trajectory part [bytes] (whole cases, at least
one; about 8 nominal runs): a filtered read of one case decodes one row group per batch, and
the footer of a compacted file stays small (about 140 row groups per 1000 nominal cases)."""
FILE_BYTES = 1 << 30
"""Target size of a compacted file [bytes] (parts are joined while the file is smaller; about
14000 nominal runs): a study of tens of thousands of cases has a few files per model."""
STAGING_DIR = ".trajectories-compact"
OLD_TRAJECTORIES_DIR = ".trajectories-old"
OLD_PARTS_DIR = ".parts-old"
DATA_PREFIX = "data-"
"""Compacted files are ``<model>/data-<k>.parquet`` (part files are ``part-<batch>``)."""


def _row_bytes() -> int:
    return sum(8 if pa.types.is_floating(f.type) else 1 if pa.types.is_boolean(f.type) else 24
               for f in TRAJECTORY_SCHEMA)


def _part_paths(rd: ResultsDir, model: str) -> list[Path]:
    d = rd.model_dir(model)
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def is_compacted(rd: ResultsDir) -> bool:
    """Whether the trajectories are compacted and ``parts/`` is gone (a finished directory)."""
    if rd.parts.exists() or (rd.root / STAGING_DIR).exists():
        return False
    return not any(_part_paths(rd, m) for m in _models(rd))


def _models(rd: ResultsDir) -> list[str]:
    found = [p.name for p in rd.trajectories.iterdir() if p.is_dir()] if rd.trajectories.is_dir() else []
    return [m for m in MODELS if m in found] + sorted(m for m in found if m not in MODELS)


def _rmtree(path: Path) -> None:
    """Remove a directory of the store: only the files it wrote, known by name (a file
    that is not one of them, and its directory, stay, with a warning)."""
    ResultsDir.remove_owned_tree(path)


def recover(rd: ResultsDir) -> None:
    """Finish or undo an interrupted compaction (see the module docstring)."""
    staging, old = rd.root / STAGING_DIR, rd.root / OLD_TRAJECTORIES_DIR
    if staging.exists() and not rd.trajectories.exists() and old.exists():
        os.replace(staging, rd.trajectories)  # the swap was cut between its two renames
        fsync_dir(rd.root)
    _rmtree(staging)
    _rmtree(old)
    _rmtree(rd.root / OLD_PARTS_DIR)


def write_trajectory_part(fh: Any, table: pa.Table, lengths: Sequence[int]) -> None:
    """Write one model's trajectories of a batch to ``fh``: ``table`` holds whole runs of
    ``lengths`` rows each, already sorted by ``case_id``; each row group holds whole runs,
    about :data:`ROW_GROUP_BYTES` (at least one run)."""
    rows_per_group = max(1, ROW_GROUP_BYTES // _row_bytes())
    ends = np.cumsum(lengths)
    with pq.ParquetWriter(fh, TRAJECTORY_SCHEMA, compression=COMPRESSION,
                          use_dictionary=dictionary_array(table),
                          write_statistics=[c for c in STATISTICS_COLUMNS if c in table.column_names]) as writer:
        start = 0
        while start < table.num_rows:
            # the first run end at or after the target size: a run never spans two row groups
            k = int(np.searchsorted(ends, start + rows_per_group))
            stop = int(ends[min(k, len(ends) - 1)])
            writer.write_table(table.slice(start, stop - start), row_group_size=stop - start)
            start = stop


def _as_current_part(part: Path) -> bytes:
    """A part of another schema (written by another version) rewritten in the current one."""
    import io

    table = pq.read_table(part)
    table = table.select([n for n in TRAJECTORY_SCHEMA.names if n in table.column_names])
    for f in TRAJECTORY_SCHEMA:
        if f.name not in table.column_names:
            table = table.append_column(f.name, pa.nulls(table.num_rows, f.type))
    table = table.select(TRAJECTORY_SCHEMA.names).cast(TRAJECTORY_SCHEMA)
    ids = table.column("case_id").to_numpy(zero_copy_only=False)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]) if len(ids) else np.empty(0, int)
    order = np.argsort(ids[starts], kind="stable")
    ends = np.r_[starts[1:], len(ids)]
    table = pa.concat_tables([table.slice(starts[i], ends[i] - starts[i]) for i in order]) \
        if len(order) else table
    buf = io.BytesIO()
    write_trajectory_part(buf, table, [int(ends[i] - starts[i]) for i in order])
    return buf.getvalue()


def _write_model(parts: Sequence[Path], out_dir: Path) -> int:
    """Compacted files of one model from its parts (in batch order); returns the files written.

    The parts' row groups are copied as they are (:func:`clfstudy.store.footer.concat_parquet`);
    a file takes parts while it is smaller than :data:`FILE_BYTES`.  A part of another schema
    (an older version's, in a resumed study) is rewritten in the current one first.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    groups: list[list[Path]] = [[]]
    size = 0
    for part in parts:
        if groups[-1] and size >= FILE_BYTES:
            groups.append([])
            size = 0
        groups[-1].append(part)
        size += part.stat().st_size
    for k, group in enumerate(groups):
        with open(out_dir / f"{DATA_PREFIX}{k:04d}.parquet", "wb") as fh:
            try:
                concat_parquet(group, fh)
            except SchemaMismatch:
                fh.seek(0)
                fh.truncate()
                concat_parquet([_as_current_part(p) for p in group], fh)
            fh.flush()
            os.fsync(fh.fileno())
    fsync_dir(out_dir)
    return len(groups)


def compact(rd: ResultsDir, concurrently: Any = None) -> dict[str, int]:
    """Compact the trajectories of a completed study and remove ``parts/``.

    Call it only once ``runs.parquet`` / ``pairs.parquet`` and the ``complete`` manifest
    are written, or pass what writes them as ``concurrently``: it is called while a thread
    writes the compacted files (they only read the parts), and the swap that removes the
    part files (the resume state) follows only if it returns.

    Returns
    -------
    dict of str to int
        Model -> number of compacted files (empty when there was nothing to compact).
    """
    recover(rd)
    with ThreadPoolExecutor(max_workers=1) as pool:
        staged = pool.submit(_stage, rd)
        if concurrently is not None:
            try:
                concurrently()
            except BaseException:
                staged.cancel()
                raise  # (the staging directory, if written, is dropped by the next recover)
        counts = staged.result()
    if counts is not None:
        staging, old = rd.root / STAGING_DIR, rd.root / OLD_TRAJECTORIES_DIR
        os.replace(rd.trajectories, old)
        os.replace(staging, rd.trajectories)
        fsync_dir(rd.root)
        ResultsDir.move_foreign(old, rd.trajectories)  # the user's files stay where they were
        _rmtree(old)
    if rd.parts.exists():
        os.replace(rd.parts, rd.root / OLD_PARTS_DIR)
        fsync_dir(rd.root)
        _rmtree(rd.root / OLD_PARTS_DIR)
    return counts or {}


def _stage(rd: ResultsDir) -> dict[str, int] | None:
    """Step 1 of :func:`compact`: the compacted files, written and fsynced under the staging
    directory (the parts stay); None when there is nothing to compact."""
    models = _models(rd)
    if not any(_part_paths(rd, m) for m in models):
        return None
    staging = rd.root / STAGING_DIR
    staging.mkdir()
    counts: dict[str, int] = {}
    for model in models:
        parts = _part_paths(rd, model)
        if parts:
            counts[model] = _write_model(parts, staging / model)
        else:
            shutil.copytree(rd.model_dir(model), staging / model)
    fsync_dir(staging)
    return counts
