"""The results directory: where each file is, whether a run may start, resume or overwrite here, and preparing a run (session token, removal of orphans).

Layout and commit protocol: see :mod:`clfstudy.store`.  :class:`ResultsDir` knows the
path of every file, decides whether a run starts, resumes or overwrites
(:meth:`ResultsDir.check`), prepares a run (:meth:`ResultsDir.begin`) and hands the
rest to the modules of one job each: the resume scan (:mod:`~clfstudy.store.scan`),
consolidation (:mod:`~clfstudy.store.consolidation`) and the manifest
(:mod:`~clfstudy.store.manifest`).
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
import errno
import fcntl
import logging
import os
from pathlib import Path
import secrets
import stat
from typing import Any, Iterable, Iterator, Mapping, Sequence

import pyarrow as pa

from ..trajectory import MODELS
from . import consolidation, scan
from .durable import (LOCK_FILE, NOFOLLOW, ManifestLock, ResultsError, RunLock, refuse_shared, write_parquet_atomic,
                      write_text_atomic)
from .manifest import (format_problem, other_code, output_of, read_manifest, stored_output,
                       write_manifest)
from .names import (BOUNDARY_FILE, DIRECTORIES, FILES, HASH_COMMENT, LOCK_RE, MANIFEST_FILE, OLD_PARTS_DIR,
                    OUR_TMP_RE, PAIRS_FILE, PART_RE, PARTS_DIR, REPORT_DIR, REPORT_KEY_FILE,
                    REPORT_FILE_TMP_RE, REPORT_TMP_RE, RUNS_FILE, SEARCH_FILE, SENSITIVITY_FILE,
                    SESSION_FILE, STUDY_FILE, TRAJECTORIES_DIR, UNITS_FILE, is_store_file, read_text)
from .tables import entry_problem, with_units

__all__ = ["ResultsDir", "ResumeState", "other_code", "remove_report_temps"]

log = logging.getLogger("clfstudy")


@dataclass(frozen=True)
class ResumeState:
    """What a results directory holds when a run starts."""

    done_case_ids: frozenset
    n_orphans: int
    session: str
    damaged: tuple = ()


class _SessionLock:
    """``parts/.session`` locked exclusively (a new run installs its token under it)."""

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
        refuse_shared(self.fd, self.path)
        fcntl.flock(self.fd, fcntl.LOCK_EX)
        return self.fd

    def __exit__(self, *exc) -> None:
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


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
    report = property(lambda self: self.root / REPORT_DIR)
    session_path = property(lambda self: self.root / PARTS_DIR / SESSION_FILE)

    def model_dir(self, model: str) -> Path:
        return self.trajectories / model

    def runs_part(self, bid: str) -> Path:
        return self.parts / f"runs-{bid}.parquet"

    def pairs_part(self, bid: str) -> Path:
        return self.parts / f"pairs-{bid}.parquet"

    def trajectory_part(self, model: str, bid: str) -> Path:
        return self.model_dir(model) / f"part-{bid}.parquet"

    def model_dirs(self, base: Path) -> list[Path]:
        """The model directories (named in :data:`clfstudy.trajectory.MODELS`) under ``base``."""
        return [base / m for m in MODELS if os.path.lexists(base / m)]

    def part_dirs(self) -> list[Path]:
        """``parts/`` and the model directories of ``trajectories/`` (never through a link)."""
        return [self.parts] + ([d for d in self.model_dirs(self.trajectories)
                                if d.is_dir() and not d.is_symlink()]
                               if self.trajectories.is_dir() else [])

    def part_files(self) -> Iterable[tuple[str, str, Path]]:
        """(kind, batch id, path) of every part file; kind runs | pairs | part."""
        for d in self.part_dirs():
            if not d.is_dir():
                continue
            for path in sorted(d.iterdir()):
                m = PART_RE.match(path.name)
                if m:
                    yield m.group(1), m.group(2), path

    def trajectory_files(self, model: str) -> list[Path]:
        """The trajectory files of ``model`` (``trajectories/<model>/part-<batch>.parquet``), in batch order."""
        d = self.model_dir(model)
        if not d.is_dir() or d.is_symlink():
            return []
        return sorted(p for p in d.iterdir() if PART_RE.match(p.name) and p.name.startswith("part-"))

    # ---------------------------------------------------------------- reading state
    def read_manifest(self) -> dict | None:
        """The manifest, ``None`` when there is none (:func:`clfstudy.store.manifest.read_manifest`)."""
        return read_manifest(self.manifest_path)

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        """Write ``manifest.json`` (:func:`clfstudy.store.manifest.write_manifest`)."""
        write_manifest(self.manifest_path, manifest)

    def _yaml_hash(self) -> str | None:
        try:
            text = read_text(self.study_yaml)
        except (OSError, ValueError):
            return None
        for line in reversed(text.splitlines()):
            if line.startswith(HASH_COMMENT):
                return line[len(HASH_COMMENT):].strip() or None
        return None

    def _manifest_or_none(self) -> dict | None:
        try:
            return self.read_manifest()
        except ResultsError:
            return None

    def stored_hash(self) -> str | None:
        """The study hash recorded in the manifest (or in study.yaml's trailing comment)."""
        manifest = self._manifest_or_none()
        if manifest and manifest.get("study_hash"):
            return str(manifest["study_hash"])
        return self._yaml_hash()

    def owned(self) -> bool:
        """Whether this is a clfstudy results directory: a readable manifest, or a
        ``study.yaml`` carrying the hash comment (when the manifest was damaged)."""
        if entry_problem(self.manifest_path) is None and self.manifest_path.exists():
            manifest = self._manifest_or_none()
            if isinstance(manifest, dict) and manifest.get("study_hash") and \
                    isinstance(manifest.get("versions"), dict) and "clfstudy" in manifest["versions"]:
                return True
        return entry_problem(self.study_yaml) is None and self._yaml_hash() is not None

    def _leftovers_only(self, names: list[str]) -> bool:
        """Whether ``names`` are only what a run leaves before its manifest exists: its lock
        file (recognised by its content) and temp files of its own."""
        for name in names:
            if OUR_TMP_RE.match(name):
                continue
            if name == LOCK_FILE and entry_problem(self.root / LOCK_FILE) is None:
                try:
                    with open(self.root / LOCK_FILE, "rb") as fh:
                        if LOCK_RE.match(fh.read(64).decode(errors="replace")):
                            continue
                except OSError:
                    pass
            return False
        return True

    def _bad_entries(self) -> list[str]:
        """Entries with a name the store owns that hold something else (a link, a directory
        in place of a file...): ``"path problem"`` each."""
        found = []
        for names, is_dir in ((FILES, False), (DIRECTORIES, True)):
            for name in names:
                problem = entry_problem(self.root / name, directory=is_dir)
                if problem:
                    found.append(f"{self.root / name} {problem}")
        if not found:
            for path, is_dir in self._owned_inner():
                problem = entry_problem(path, directory=is_dir)
                if problem:
                    found.append(f"{path} {problem}")
        return found

    def _owned_inner(self) -> Iterable[tuple[Path, bool]]:
        """(path, is a directory) of the store's entries inside parts/ and trajectories/."""
        for parts in (self.parts, self.root / OLD_PARTS_DIR):
            if parts.is_dir() and not parts.is_symlink():
                for entry in os.scandir(parts):
                    if PART_RE.match(entry.name) or entry.name == SESSION_FILE:
                        yield Path(entry.path), False
        if self.trajectories.is_dir() and not self.trajectories.is_symlink():
            for model_dir in self.model_dirs(self.trajectories):
                yield model_dir, True
                if model_dir.is_dir() and not model_dir.is_symlink():
                    for sub in os.scandir(model_dir):
                        if PART_RE.match(sub.name):
                            yield Path(sub.path), False

    def check(self, study_hash: str, *, force: bool = False, output: Any = None) -> str:
        """Decide, without writing, what a run of the study ``study_hash`` does here.

        Returns ``"new"`` (absent or empty directory), ``"resume"`` (same study) or
        ``"overwrite"`` (``force`` on a clfstudy results directory, of this study or another).

        Raises
        ------
        ResultsError
            The path is not a directory (or lies under a file); the directory is not
            empty and not a clfstudy results directory (``force`` does not change that);
            it holds another study's results, results of another results format or of
            other kernel or metric code, or stored with another ``output`` (the study's
            ``output`` block, :class:`clfstudy.study.OutputSpec`; None: the default), and
            ``force`` is false; or one of the names the store owns holds a symbolic link or
            the wrong kind of entry.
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
        manifest = self._manifest_or_none()
        problem = format_problem(manifest)
        if problem:
            raise ResultsError(f"{root} holds results of {problem}; results are never converted: use "
                               f"--force to compute them again or --out to write elsewhere")
        stored = self.stored_hash()
        if stored == study_hash:
            changed = other_code(manifest)
            if changed:
                raise ResultsError(
                    f"{root} holds this study's results computed by other {changed}; resuming would "
                    f"mix them with results of this code: use --force to compute them again or --out "
                    f"to write elsewhere")
            old, new = output_of(manifest), stored_output(output)
            if manifest is not None and old != new:
                raise ResultsError(
                    f"{root} holds this study's results stored with output: {_flow(old)}, and this "
                    f"run asks for output: {_flow(new)}; a study keeps one output: run it with "
                    f"output: {_flow(old)} to resume, or use --force to compute it again with the "
                    f"new one, or --out to write elsewhere")
            return "resume"
        raise ResultsError(
            f"{root} was made by a different study (hash {stored}, this study {study_hash}); "
            f"use --force to start over or --out to write elsewhere")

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

    # ---------------------------------------------------------------- preparing a run
    def wipe(self) -> None:
        """Remove the results, only files the store wrote, known by name.

        The top-level files (``study.yaml``, ``runs.parquet``, ``pairs.parquet``,
        ``units.json``, ``manifest.json`` last); in ``parts/`` and ``trajectories/<model>/``
        the part files, the session marker and temp files; in ``report/`` the files the manifest lists
        (``report_files``).  A directory is removed only when that leaves it empty;
        anything else stays.
        """
        manifest = self._manifest_or_none() or {}
        report_files = [n for n in manifest.get("report_files", []) if isinstance(n, str)
                        and "/" not in n and n not in ("", ".", "..")]
        plan: list[Path] = [self.root / n for n in (RUNS_FILE, PAIRS_FILE, UNITS_FILE, STUDY_FILE)]
        plan += [self.report / n for n in report_files + [REPORT_KEY_FILE]]
        self.remove_report_temps(every=True)
        bases = [self.trajectories]
        dirs = [d for base in bases if base.is_dir() and not base.is_symlink()
                for d in self.model_dirs(base)]
        dirs += [self.parts, self.root / OLD_PARTS_DIR]
        for d in dirs:
            if d.is_dir() and not d.is_symlink():
                plan += [p for p in d.iterdir() if is_store_file(p.name)]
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

    @contextmanager
    def reporting(self) -> Iterator[str | None]:
        """Hold the directory's lock shared while a report or a case page is drawn into it.

        Reports may draw side by side; never while a run holds the lock (refused at once),
        and a run waits for them.  Inside: the owned names are checked (no link, no wrong
        kind of entry) and the temp directories of reports that were killed are removed.

        Yields
        ------
        str or None
            The study hash of the results (:meth:`record_report` checks it again).

        Raises
        ------
        ResultsError
            A run holds the lock, or an owned name holds a link or the wrong kind of entry.
        """
        with RunLock(self.root, shared=True):
            self.check_entries()
            self.remove_report_temps()
            yield self.stored_hash()

    def remove_report_temps(self, *, every: bool = False) -> list[Path]:
        """Remove the temp directories of reports in ``report/`` whose process is gone (``every``:
        all of them; for a run, which holds the lock exclusively).  Only their files and links
        are removed (never followed), and a directory only when that leaves it empty.

        Returns
        -------
        list of Path
            The directories removed.
        """
        return remove_report_temps(self.report, every=every)

    def record_report(self, paths: Iterable[os.PathLike | str], *, study_hash: str | None = None) -> None:
        """List the report's files in the manifest (so that ``--force`` knows them as ours).

        The manifest is changed under :class:`~clfstudy.store.durable.ManifestLock` (reports
        beside each other never lose each other's files); the caller holds the directory's
        lock (:meth:`reporting`), so no run writes the manifest meanwhile.  Nothing is written
        when every file is listed already.

        Raises
        ------
        ResultsError
            ``study_hash`` given and the directory now holds another study's results.
        """
        names = [Path(p).name for p in paths
                 if os.path.abspath(Path(p).parent) == os.path.abspath(self.report)]
        if not names or entry_problem(self.report, directory=True) or not self.report.is_dir():
            return
        with ManifestLock(self.root):
            manifest = self.read_manifest()
            if manifest is None:
                return
            if study_hash is not None and manifest.get("study_hash") != study_hash:
                raise ResultsError(f"{self.root} now holds the results of another study; the report "
                                   f"was not recorded: draw it again")
            known = [n for n in manifest.get("report_files", []) if isinstance(n, str)]
            if set(names) <= set(known):
                return
            manifest["report_files"] = sorted(set(known) | set(names))
            self.write_manifest(manifest)

    def claim(self, manifest: Mapping[str, Any]) -> bool:
        """Write ``manifest.json`` if there is none (it marks the directory as ours before
        anything else is made in it); whether it was written."""
        if os.path.lexists(self.manifest_path):
            return False
        self.write_manifest(manifest)
        return True

    def make_dir(self, path: Path) -> None:
        """Create the directory ``path`` of the store (an existing link or file there is refused)."""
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
            self.make_dir(d)
        self.remove_report_temps(every=True)  # of killed reports (this run holds the lock)
        self.ensure_study_yaml(study)  # absent, or damaged: it is ours to rewrite
        session = secrets.token_hex(8)
        with _SessionLock(self.session_path) as fd:  # waits for commits in flight of stray workers
            os.ftruncate(fd, 0)
            os.write(fd, session.encode())
            os.fsync(fd)
            done, n_orphans, damaged = self.prune_and_scan(case_order, models, report=True)
        return ResumeState(done_case_ids=frozenset(done), n_orphans=n_orphans, session=session,
                           damaged=tuple(damaged))

    def rescan(self, case_order: Sequence[str], models: Sequence[str]) -> tuple[set[str], list[str]]:
        """:meth:`prune_and_scan` again at the end of a run (under the session lock): finished case ids
        and the damaged files removed."""
        with _SessionLock(self.session_path):
            done, _, damaged = self.prune_and_scan(case_order, models, report=True)
        return done, damaged

    def prune_and_scan(self, case_order: Sequence[str] | None = None, models: Sequence[str] | None = None,
                       *, report: bool = False) -> tuple[set[str], int, list[str]]:
        """Remove temp files, orphan parts and damaged batches (:func:`clfstudy.store.scan.prune_and_scan`)."""
        return scan.prune_and_scan(self, case_order, models, report=report)

    # ---------------------------------------------------------------- the end of a run
    def part_counts(self) -> dict[str, int]:
        """Runs by status over the finished batches (:func:`clfstudy.store.consolidation.part_counts`)."""
        return consolidation.part_counts(self)

    def read_parts(self, kind: str) -> pa.Table | None:
        """The parts of one kind concatenated (:func:`clfstudy.store.consolidation.read_parts`)."""
        return consolidation.read_parts(self, kind)

    def read_finished(self, runs_columns: Sequence[str], pairs_columns: Sequence[str]) -> tuple:
        """The cases finished so far (:func:`clfstudy.store.consolidation.read_finished`)."""
        return consolidation.read_finished(self, runs_columns, pairs_columns)

    def consolidate(self, case_order: Sequence[str], *, model_order: Sequence[str] = MODELS) -> dict[str, int]:
        """Write the tables from the parts (:func:`clfstudy.store.consolidation.consolidate`)."""
        return consolidation.consolidate(self, case_order, model_order=model_order)

    def digests(self) -> dict[str, str]:
        """The digests of a completed directory's files (:func:`clfstudy.store.consolidation.digests`)."""
        return consolidation.digests(self)

    def trajectory_rows(self) -> dict[str, int]:
        """Rows of the trajectories per model (:func:`clfstudy.store.consolidation.trajectory_rows`)."""
        return consolidation.trajectory_rows(self)

    def verify_complete(self, case_order: Sequence[str], models: Sequence[str],
                        manifest: Mapping[str, Any], *, pairs: bool = True) -> str | None:
        """What is wrong with a completed directory (:func:`clfstudy.store.consolidation.verify_complete`)."""
        return consolidation.verify_complete(self, case_order, models, manifest, pairs=pairs)

    def write_table(self, name: str, table: pa.Table) -> Path:
        """Write a table the store derives from the results (``boundary.parquet``,
        ``sensitivity.parquet``) atomically, with its units."""
        if name not in (BOUNDARY_FILE, SENSITIVITY_FILE):
            raise ValueError(f"{name!r} is not a derived table of a results directory")
        path = self.root / name
        write_parquet_atomic(with_units(table), path)
        return path

    def write_search(self, answer: Mapping[str, Any]) -> Path:
        """Write ``search.json`` (the answer of a study with a ``search`` block) atomically."""
        import json

        path = self.root / SEARCH_FILE
        write_text_atomic(json.dumps(answer, indent=1, allow_nan=False) + "\n", path)
        return path


def remove_report_temps(directory: Path, *, every: bool = False) -> list[Path]:
    """Remove from a report's ``directory`` the temp directories (``.report-<pid>-<random>``,
    :data:`~clfstudy.store.names.REPORT_TMP_RE`) and temp files
    (:data:`~clfstudy.store.names.REPORT_FILE_TMP_RE`) of reports whose process is gone
    (``every``: all of them).  Only entries of exactly those names are the tool's; in a temp
    directory only its files and links are removed (never followed), and the directory only
    when that leaves it empty.

    Returns
    -------
    list of Path
        The entries removed.
    """
    removed: list[Path] = []
    if entry_problem(directory, directory=True) is not None or not directory.is_dir():
        return removed
    for entry in os.scandir(directory):
        match = REPORT_TMP_RE.match(entry.name) or REPORT_FILE_TMP_RE.match(entry.name)
        if match is None or (not every and _alive(int(match.group(1)))):
            continue
        if not entry.is_dir(follow_symlinks=False):
            if entry.is_file(follow_symlinks=False) and REPORT_FILE_TMP_RE.match(entry.name):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
            continue
        for sub in os.scandir(entry.path):
            if not sub.is_dir(follow_symlinks=False):
                os.unlink(sub.path)
        try:
            os.rmdir(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            log.warning("kept %s: it holds directories clfstudy did not write", entry.path)
    return removed


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (signal 0)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _study_yaml_text(study: Any) -> str:
    text = getattr(study, "source_text", "") or ""
    lines = [ln for ln in text.splitlines() if not ln.startswith(HASH_COMMENT)]
    body = "\n".join(lines).rstrip("\n")
    return (f"{body}\n\n# clfstudy: the hash of the resolved cases (compared on resume)\n"
            f"{HASH_COMMENT} {study.study_hash}\n")


def _flow(output: Mapping) -> str:
    """An ``output`` entry as the study file writes it: ``{trajectories: all, every: 1}``."""
    return "{" + ", ".join(f"{k}: {v}" for k, v in output.items()) + "}"
