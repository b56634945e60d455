"""The results directory: file names, resume and consolidation.

Layout and commit protocol: see :mod:`clfstudy.store`.  :class:`ResultsDir`
knows the path of every file, decides whether a run starts, resumes or
overwrites (:meth:`ResultsDir.check`), prepares a run (:meth:`ResultsDir.begin`:
session token, orphan removal) and, at the end, merges the part files into
``runs.parquet`` and ``pairs.parquet`` (:meth:`ResultsDir.consolidate`).
"""
from __future__ import annotations

import fcntl
import json
import os
import re
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .atomic import _TMP_SUFFIX, _write_parquet_atomic, _write_text_atomic
from .schema import TRAJECTORY_SCHEMA, units, with_units
from ..trajectory import MODELS, STATUSES

__all__ = ["ResultsError", "ResultsDir", "ResumeState", "batch_id"]


class ResultsError(ValueError):
    """A results directory cannot be used as asked (other study, busy, corrupt, missing)."""


# --------------------------------------------------------------------------- names
STUDY_FILE = "study.yaml"
MANIFEST_FILE = "manifest.json"
RUNS_FILE = "runs.parquet"
PAIRS_FILE = "pairs.parquet"
TRAJECTORIES_DIR = "trajectories"
PARTS_DIR = "parts"
REPORT_DIR = "report"
UNITS_FILE = "units.json"
LOCK_FILE = ".lock"
SESSION_FILE = ".session"
OWNED_ENTRIES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, TRAJECTORIES_DIR, PARTS_DIR,
                 REPORT_DIR, UNITS_FILE, ".trajectories-compact", ".trajectories-old", ".parts-old")
"""What a results directory consists of; ``force`` removes these and nothing else."""

HASH_COMMENT = "# clfstudy study_hash:"
"""Prefix of the trailing comment of ``study.yaml`` that records the study hash."""
BATCH_ID_WIDTH = 8
"""Digits of a batch id (the first case's index): file names sort in case order."""
_PART_RE = re.compile(r"^(runs|pairs|part)-(\d+)\.parquet$")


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
        try:
            return json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{self.manifest_path}: unreadable manifest ({exc})") from None

    def stored_hash(self) -> str | None:
        """The study hash recorded in the manifest (or in study.yaml's trailing comment)."""
        manifest = self.read_manifest()
        if manifest and manifest.get("study_hash"):
            return str(manifest["study_hash"])
        try:
            text = self.study_yaml.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        for line in reversed(text.splitlines()):
            if line.startswith(HASH_COMMENT):
                return line[len(HASH_COMMENT):].strip()
        return None

    def check(self, study_hash: str, *, force: bool = False) -> str:
        """Decide, without writing, what a run of the study ``study_hash`` does here.

        Returns ``"new"`` (absent or empty directory), ``"resume"`` (same study) or
        ``"overwrite"`` (``force`` on a directory holding other results).

        Raises
        ------
        ResultsError
            The directory holds results of a different study, or is not a results
            directory, and ``force`` is false; or the path is not a directory.
        """
        root = self.root
        if root.exists() and not root.is_dir():
            raise ResultsError(f"{root} exists and is not a directory; choose another --out")
        if not root.exists() or not [p for p in root.iterdir() if not p.name.startswith(".")]:
            return "new"
        stored = self.stored_hash()
        if stored == study_hash:
            return "resume"
        if force:
            return "overwrite"
        if stored is None:
            raise ResultsError(
                f"{root} exists and is not a clfstudy results directory; use --force to write "
                f"into it anyway or --out to write elsewhere")
        detail = ""
        manifest = self.read_manifest() or {}
        from ..version import code_hash

        if manifest.get("code_hash") and manifest["code_hash"] != code_hash():
            detail = f"; the simulation code changed too (code hash {manifest['code_hash']} -> {code_hash()})"
        raise ResultsError(
            f"{root} was made by a different study (hash {stored}, this study {study_hash}){detail}; "
            f"use --force to start over or --out to write elsewhere")

    # ---------------------------------------------------------------- preparing a run
    def wipe(self) -> None:
        """Remove the results (only the entries a results directory consists of)."""
        for name in OWNED_ENTRIES:
            path = self.root / name
            if path.is_dir() and not path.is_symlink():
                for _ in range(3):  # a file may appear while a stray worker writes
                    try:
                        shutil.rmtree(path)
                        break
                    except FileNotFoundError:
                        break
                    except OSError:
                        continue
            else:
                path.unlink(missing_ok=True)

    def begin(self, study: Any, manifest: Mapping[str, Any]) -> ResumeState:
        """Start (or resume) a run here; the caller holds the :class:`RunLock`.

        Writes ``study.yaml`` (when absent) and ``manifest.json``, installs a new
        session token (fencing off workers of earlier runs), removes temp files and
        orphan parts and returns the ids of the finished cases.
        """
        for d in (self.root, self.parts, self.trajectories):
            d.mkdir(parents=True, exist_ok=True)
        if not self.study_yaml.exists():
            _write_text_atomic(_study_yaml_text(study), self.study_yaml)
        self.write_manifest(manifest)
        session = secrets.token_hex(8)
        fd = os.open(self.session_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)  # waits for commits in flight of stray workers
            os.ftruncate(fd, 0)
            os.write(fd, session.encode())
            os.fsync(fd)
            done, n_orphans = self.scan()
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        return ResumeState(done_case_ids=frozenset(done), n_orphans=n_orphans, session=session)

    def _part_files(self) -> Iterable[tuple[str, str, Path]]:
        """(kind, batch id, path) of every part file; kind runs | pairs | part."""
        dirs = [self.parts] + ([p for p in self.trajectories.iterdir() if p.is_dir()]
                               if self.trajectories.is_dir() else [])
        for d in dirs:
            for path in sorted(d.iterdir()):
                m = _PART_RE.match(path.name)
                if m:
                    yield m.group(1), m.group(2), path

    def scan(self) -> tuple[set[str], int]:
        """Remove temp files and orphan parts; return (finished case ids, orphans removed)."""
        dirs = [self.parts] + ([p for p in self.trajectories.iterdir() if p.is_dir()]
                               if self.trajectories.is_dir() else [])
        for d in dirs:
            for path in d.iterdir():
                if path.name.startswith(".") and path.name.endswith(_TMP_SUFFIX):
                    path.unlink(missing_ok=True)
        files = list(self._part_files())
        done_batches = {bid for kind, bid, _ in files if kind == "runs"}
        n_orphans = 0
        for kind, bid, path in files:
            if kind != "runs" and bid not in done_batches:
                path.unlink()
                n_orphans += 1
        done: set[str] = set()
        for kind, bid, path in files:
            if kind == "runs":
                ids = pq.read_table(path, columns=["case_id"]).column("case_id").to_pylist()
                done.update(ids)
        return done, n_orphans

    def write_manifest(self, manifest: Mapping[str, Any]) -> None:
        _write_text_atomic(json.dumps(manifest, indent=2, sort_keys=False) + "\n",
                           self.manifest_path)

    # ---------------------------------------------------------------- the end of a run
    def part_counts(self) -> dict[str, int]:
        """Runs by status over the finished batches (without consolidating)."""
        counts = {s: 0 for s in STATUSES}
        for kind, _, path in self._part_files():
            if kind == "runs":
                for status in pq.read_table(path, columns=["status"]).column("status").to_pylist():
                    counts[status] = counts.get(status, 0) + 1
        return counts

    def _read_parts(self, kind: str) -> pa.Table | None:
        tables = [pq.read_table(path) for k, _, path in self._part_files() if k == kind]
        if not tables:
            return None
        names: dict[str, None] = {}
        for t in tables:
            for n in t.column_names:
                names.setdefault(n, None)
        table = pa.concat_tables(tables, promote_options="permissive")
        return table.select(list(names))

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
        _write_parquet_atomic(runs, self.runs_path)
        pairs = self._read_parts("pairs")
        table_units = {"runs": units(runs.schema)}
        if pairs is not None:
            pairs = with_units(_sorted(pairs, rank, mrank, self.root, ("case_id",)))
            _write_parquet_atomic(pairs, self.pairs_path)
            table_units["pairs"] = units(pairs.schema)
        table_units["trajectories"] = units(TRAJECTORY_SCHEMA)
        _write_text_atomic(json.dumps(table_units, indent=1) + "\n", self.units_path)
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


def _study_yaml_text(study: Any) -> str:
    text = getattr(study, "source_text", "") or ""
    lines = [ln for ln in text.splitlines() if not ln.startswith(HASH_COMMENT)]
    body = "\n".join(lines).rstrip("\n")
    return (f"{body}\n\n# clfstudy: the hash of the resolved cases (compared on resume)\n"
            f"{HASH_COMMENT} {study.study_hash}\n")
