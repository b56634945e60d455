"""Parquet schema, the results directory, writing and loading.

Layout of a results directory (the contract of study-and-results.md)::

    study.yaml        the study as given + a trailing comment with the study hash
    manifest.json     versions, hashes, times, counts by status
    runs.parquet      one row per simulation (case x model), consolidated at the end
    pairs.parquet     one row per case (when the study has both models)
    trajectories/     hive-partitioned by model: model=<m>/part-<batch>.parquet
    parts/            per-batch runs-<batch>.parquet and pairs-<batch>.parquet

A *batch* is a contiguous range of cases (in case order) written by one worker.
Its id is the index of its first case, zero-padded, so that file names sort in
case order.  Every file is written to a hidden temp name in its final directory,
fsynced and renamed.  A batch commits its trajectory parts first, then its pairs
part and, last, its runs part: the runs part is the batch's *done marker*.  A
trajectory or pairs part without a runs part is an orphan of a crash; the next
run removes it before it starts (:meth:`ResultsDir.scan`), so a batch's rows
never appear twice.

A worker left over from a killed run could still be computing and try to commit
after the next run has started.  Commits therefore happen under a shared lock on
``parts/.session`` and only when the session token in that file is the worker's
own; a new run takes the lock exclusively to install its token, which waits for
commits in flight to finish and fences off every older worker.

Every trajectory column carries its unit as Arrow field metadata
(``{"unit": ...}``), and so do the runs and pairs columns whose unit is known
(:func:`unit_of`).  Columns are SI with angles in radians.
"""
from __future__ import annotations

import bisect
import datetime as _dt
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .trajectory import BOOL_COLUMNS, MODELS, STATUSES, TRAJECTORY_COLUMNS

__all__ = [
    "ResultsError", "ResultsDir", "Results", "BatchWriter", "RunLock", "load",
    "unit_of", "with_units", "rows_to_table", "trajectory_table", "TRAJECTORY_SCHEMA",
    "input_types", "versions", "batch_id",
]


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
LOCK_FILE = ".lock"
SESSION_FILE = ".session"
OWNED_ENTRIES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, TRAJECTORIES_DIR, PARTS_DIR,
                 REPORT_DIR)
"""What a results directory consists of; ``force`` removes these and nothing else."""

HASH_COMMENT = "# clfstudy study_hash:"
"""Prefix of the trailing comment of ``study.yaml`` that records the study hash."""
BATCH_ID_WIDTH = 8
"""Digits of a batch id (the first case's index): file names sort in case order."""
COMPRESSION = "lz4"
"""Parquet codec: trajectories are float samples that no codec shrinks much (zstd: -8 %
against lz4), so the faster one wins (lz4 writes in about half zstd's time)."""
DICTIONARY_COLUMNS = ["case_id", "model", "status", "message"]
"""Columns worth dictionary encoding (few distinct values); for the float columns of a
trajectory it would cost more than half of the write time and make the files larger."""
_TMP_SUFFIX = ".tmp"
_PART_RE = re.compile(r"^(runs|pairs|part)-(\d+)\.parquet$")


def batch_id(first_index: int) -> str:
    """The id of the batch whose first case has index ``first_index``."""
    return f"{int(first_index):0{BATCH_ID_WIDTH}d}"


# --------------------------------------------------------------------------- units
# Inputs (dotted case-tree names) and run/pair figures whose unit is fixed.
_EXACT_UNITS: dict[str, str] = {
    "aircraft.mass": "kg", "aircraft.wing_area": "m^2", "aircraft.chord": "m",
    "aircraft.Izz": "kg m^2", "aircraft.x_P": "m", "aircraft.y_P": "m",
    "aircraft.CY_alpha": "1", "aircraft.CY_dm": "1", "aircraft.CX0": "1", "aircraft.k": "1",
    "aircraft.Cm_alpha": "1", "aircraft.Cm_dm": "1", "aircraft.Cm_q": "1",
    "engine.thrust": "N", "engine.schedule": "[[s, N], ...] (JSON)",
    "atmosphere.rho_scale": "1",
    "limits.dm_max_deg": "deg", "limits.dP_max_deg": "deg", "limits.dP_rate_max_deg_s": "deg/s",
    "maneuver.theta_m_deg": "deg", "maneuver.omega": "rad/s", "maneuver.pitch_ref_deg": "deg",
    "initial.v": "m/s", "initial.h": "m", "initial.theta_deg": "deg", "initial.alpha_deg": "deg",
    "initial.q": "rad/s", "initial.dP": "rad",
    "simulation.t_end": "s", "simulation.dt_out": "s", "simulation.rtol": "1",
    "simulation.atol": "1",
    "t_final": "s", "wall_s": "s", "ftle": "1/s", "n_rhs": "1", "n_steps": "1", "n_rejected": "1",
    "B2": "1", "B4": "1",
}
# (pattern, unit), first match wins; for figures whose exact name the pipeline chooses.
_PATTERN_UNITS: tuple[tuple[re.Pattern, str], ...] = tuple((re.compile(p), u) for p, u in (
    (r"_pass$", "bool"),
    (r"^(bounded|equivalent|adequate)$", "bool"),
    (r"^B1(_|$)", "1"),                       # tolerance units
    (r"^B3_", "1"),
    (r"^T2_V_", "1"),                         # V in tolerance units
    (r"^T2_decay_", "1/s"),
    (r"^T4_ftle_", "1/s"),
    (r"^T5_overshoots_", "1"),
    (r"^T3_(compared|mismatches)$", "1"),
    (r"(^|_)(frac|fraction)(_|$)", "1"),
    (r"(^|_)wall(_s)?(_|$)", "s"),
    (r"(^|_)e_q(_|$)", "rad/s"),
    (r"(^|_)e_(theta|pitch|alpha)(_|$)", "rad"),
))


def unit_of(column: str) -> str | None:
    """The unit of a column of runs, pairs or trajectories, or ``None`` when unknown.

    Trajectory columns take theirs from :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.
    ``"1"`` marks a dimensionless number (tolerance units for the adequacy figures).
    """
    if column in TRAJECTORY_COLUMNS:
        return TRAJECTORY_COLUMNS[column]
    if column in _EXACT_UNITS:
        return _EXACT_UNITS[column]
    if column.startswith("gains."):
        return "1/s"  # the gains a1..a4 are the rates of the error dynamics
    for pattern, unit in _PATTERN_UNITS:
        if pattern.search(column):
            return unit
    return None


def with_units(table: pa.Table) -> pa.Table:
    """``table`` with ``{"unit": ...}`` field metadata on every column of known unit."""
    fields = []
    for f in table.schema:
        unit = unit_of(f.name)
        meta = dict(f.metadata or {})
        if unit is not None:
            meta[b"unit"] = unit.encode()
        fields.append(f.with_metadata(meta) if meta else f)
    return table.cast(pa.schema(fields, metadata=table.schema.metadata))


def units(schema: pa.Schema) -> dict[str, str]:
    """Column name -> unit, read back from the field metadata of ``schema``."""
    return {f.name: f.metadata[b"unit"].decode() for f in schema
            if f.metadata and b"unit" in f.metadata}


def _trajectory_schema() -> pa.Schema:
    fields = [pa.field("case_id", pa.string(), nullable=False)]
    for name, unit in TRAJECTORY_COLUMNS.items():
        kind = pa.bool_() if name in BOOL_COLUMNS else pa.float64()
        fields.append(pa.field(name, kind, metadata={"unit": unit}))
    return pa.schema(fields)


TRAJECTORY_SCHEMA = _trajectory_schema()
"""Schema of a trajectory part file.  ``model`` is not stored in the files: it is
the hive partition key (``trajectories/model=<m>/``) and comes back on reading."""


def trajectory_table(case_id: str, result: Any) -> pa.Table:
    """One run's trajectory (a :class:`~clfstudy.trajectory.RunResult`) as a part-file table."""
    return trajectories_table([(case_id, result)])


def trajectories_table(runs: Sequence[tuple[str, Any]]) -> pa.Table:
    """Several runs' trajectories, ``(case_id, RunResult)`` each, as one part-file table.

    Built column by column from the concatenated samples (one Arrow array per column,
    not per run: the per-run arrays cost as much as the simulation's output stage).
    """
    lengths = [len(result.columns["t"]) if "t" in result.columns else 0 for _, result in runs]
    n = sum(lengths)
    codes = np.repeat(np.arange(len(runs), dtype=np.int32), lengths)
    ids = pa.array([case_id for case_id, _ in runs], pa.string())
    arrays = [pa.DictionaryArray.from_arrays(pa.array(codes), ids).dictionary_decode()
              if runs else pa.array([], pa.string())]
    for f in TRAJECTORY_SCHEMA:
        if f.name == "case_id":
            continue
        kind = bool if f.type == pa.bool_() else np.float64
        parts = [np.asarray(result.columns[f.name], dtype=kind) if f.name in result.columns
                 else np.full(length, np.nan) for (_, result), length in zip(runs, lengths)]
        arrays.append(pa.array(np.concatenate(parts) if parts else np.empty(n, dtype=kind)))
    return pa.Table.from_arrays(arrays, schema=TRAJECTORY_SCHEMA)


# --------------------------------------------------------------------------- rows
def input_types(cases: Iterable[Any]) -> dict[str, pa.DataType]:
    """One Arrow type per flat input over all ``cases`` (``Case.inputs``).

    Fixed before the first job so that every part file of a study types its input
    columns alike: all bool -> bool, all int -> int64, all numbers -> float64,
    anything else -> string.
    """
    kinds: dict[str, set] = {}
    for case in cases:
        for key, value in case.inputs.items():
            if value is None:
                kind = "null"
            elif isinstance(value, (bool, np.bool_)):
                kind = "bool"
            elif isinstance(value, (int, np.integer)):
                kind = "int"
            elif isinstance(value, (float, np.floating)):
                kind = "float"
            else:
                kind = "str"
            kinds.setdefault(key, set()).add(kind)
    out = {}
    for key, ks in kinds.items():
        ks = ks - {"null"}
        if not ks:
            out[key] = pa.null()
        elif ks == {"bool"}:
            out[key] = pa.bool_()
        elif ks == {"int"}:
            out[key] = pa.int64()
        elif ks <= {"int", "float"}:
            out[key] = pa.float64()
        else:
            out[key] = pa.string()
    return out


def _column(values: list, kind: pa.DataType | None) -> pa.Array:
    if kind is not None:
        if pa.types.is_string(kind):
            values = [None if v is None else (v if isinstance(v, str) else json.dumps(v)
                                              if isinstance(v, (list, dict)) else str(v))
                      for v in values]
        return pa.array(values, type=kind)
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        # Mixed kinds (e.g. a number and a word): keep every value, as text.
        return pa.array([None if v is None else str(v) for v in values], pa.string())


def rows_to_table(rows: Sequence[Mapping[str, Any]], *,
                  types: Mapping[str, pa.DataType] | None = None) -> pa.Table:
    """Rows (dicts) -> an Arrow table with units.

    Columns are the union of the rows' keys in order of first appearance (a key
    missing from a row is null).  ``types`` fixes the type of some columns.
    """
    names: dict[str, None] = {}
    for row in rows:
        for key in row:
            names.setdefault(key, None)
    types = types or {}
    arrays = [_column([row.get(name) for row in rows], types.get(name)) for name in names]
    return with_units(pa.Table.from_arrays(arrays, names=list(names)))


# --------------------------------------------------------------------------- atomic files
def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _tmp_path(final: Path) -> Path:
    return final.with_name(f".{final.name}.{os.getpid()}-{secrets.token_hex(4)}{_TMP_SUFFIX}")


def _dictionary(table: pa.Table) -> list[str]:
    return [name for name in DICTIONARY_COLUMNS if name in table.column_names]


def _write_tmp(final: Path, write: Any, *, text: bool = False) -> Path:
    """Write a hidden temp file beside ``final`` with ``write(fh)``, fsynced; returns its path."""
    tmp = _tmp_path(final)
    try:
        with open(tmp, "w" if text else "wb", **({"encoding": "utf-8"} if text else {})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _write_atomic(final: Path, write: Any, *, text: bool = False) -> None:
    tmp = _write_tmp(final, write, text=text)
    try:
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(final.parent)


def _parquet_writer(table: pa.Table):
    def write(fh) -> None:
        pq.write_table(table, fh, compression=COMPRESSION, use_dictionary=_dictionary(table),
                       row_group_size=max(1, table.num_rows))
    return write


def _write_parquet_atomic(table: pa.Table, final: Path) -> None:
    _write_atomic(final, _parquet_writer(table))


def _write_text_atomic(text: str, final: Path) -> None:
    _write_atomic(final, lambda fh: fh.write(text), text=True)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def versions() -> dict[str, str]:
    """Versions of clfstudy, numpy, scipy, numba, pyarrow, pandas and Python."""
    from importlib import metadata

    from .version import __version__

    out = {"clfstudy": __version__}
    for name in ("numpy", "scipy", "numba", "pyarrow", "pandas"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = sys.version.split()[0]
    return out


# --------------------------------------------------------------------------- locking
class RunLock:
    """Exclusive lock of a results directory for one ``run`` (``<dir>/.lock`` holding the pid).

    ``fcntl.flock`` on an open descriptor: a killed process releases it with its
    descriptors, so a stale ``.lock`` file never blocks.  The file is removed on
    release.
    """

    def __init__(self, root: Path):
        self.path = Path(root) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                try:
                    pid = os.read(fd, 32).decode(errors="replace").strip() or "?"
                finally:
                    os.close(fd)
                raise ResultsError(
                    f"{self.path.parent} is in use by another clfstudy run (pid {pid}); wait for it "
                    f"to finish or write elsewhere with --out") from None
            # The previous holder may have unlinked the file between our open and flock.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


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
    pairs_path = property(lambda self: self.root / PAIRS_FILE)
    trajectories = property(lambda self: self.root / TRAJECTORIES_DIR)
    parts = property(lambda self: self.root / PARTS_DIR)
    session_path = property(lambda self: self.root / PARTS_DIR / SESSION_FILE)

    def model_dir(self, model: str) -> Path:
        return self.trajectories / f"model={model}"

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
        from .version import code_hash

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
        runs = _sorted(runs, rank, mrank, self.root, ("case_id", "model"))
        _write_parquet_atomic(with_units(runs), self.runs_path)
        pairs = self._read_parts("pairs")
        if pairs is not None:
            pairs = _sorted(pairs, rank, mrank, self.root, ("case_id",))
            _write_parquet_atomic(with_units(pairs), self.pairs_path)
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


def new_manifest(study: Any, *, previous: Mapping[str, Any] | None = None) -> dict:
    """The manifest of a run that starts now (keeping the first start time on resume)."""
    from .version import code_hash

    previous = dict(previous or {})
    return {
        "study": study.name,
        "study_hash": study.study_hash,
        "code_hash": code_hash(),
        "versions": versions(),
        "models": list(study.models),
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


# --------------------------------------------------------------------------- worker side
class BatchWriter:
    """Writes one batch's part files (used inside a worker).

    The batch's trajectories are buffered (a batch is at most a few tens of cases)
    and written as one row group per model: a row group per run would cost more
    than the metadata it saves.  :meth:`commit` writes every part to a temp file,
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
        try:
            for model in sorted(self._trajectories):
                final = self.dir.trajectory_part(model, self.bid)
                final.parent.mkdir(parents=True, exist_ok=True)
                table = trajectories_table(self._trajectories[model])
                staged.append((self._stage(table, final), final))
            if self.pairs:
                final = self.dir.pairs_part(self.bid)
                staged.append((self._stage(rows_to_table(self.pairs, types=self.input_types),
                                           final), final))
            final = self.dir.runs_part(self.bid)
            staged.append((self._stage(rows_to_table(self.runs, types=self.input_types), final),
                           final))
            return self._replace_all(staged)
        finally:
            for tmp, _ in staged:
                tmp.unlink(missing_ok=True)
            self.abort()

    def _stage(self, table: pa.Table, final: Path) -> Path:
        return _write_tmp(final, _parquet_writer(table))

    def _replace_all(self, staged: list[tuple[Path, Path]]) -> bool:
        try:
            fd = os.open(self.dir.session_path, os.O_RDONLY)
        except FileNotFoundError:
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
                    _fsync_dir(d)  # the trajectories are durable before the done marker
            for tmp, final in staged:
                if final.parent == self.dir.parts:  # pairs, then runs (the done marker) last
                    os.replace(tmp, final)
            _fsync_dir(self.dir.parts)
            return True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


# --------------------------------------------------------------------------- loading
class Results:
    """Stored results of a study, read lazily.

    Attributes
    ----------
    path : Path
    manifest : dict
    runs : pandas.DataFrame
        One row per run; from the parts while a study is unfinished.
    pairs : pandas.DataFrame or None
        One row per case; ``None`` for a single-model study.
    """

    def __init__(self, path: str | os.PathLike):
        self.dir = ResultsDir(path)
        self.path = self.dir.root
        if not self.path.is_dir():
            raise ResultsError(f"{self.path}: no such results directory")
        manifest = self.dir.read_manifest()
        if manifest is None:
            raise ResultsError(f"{self.path} is not a clfstudy results directory (no {MANIFEST_FILE})")
        self.manifest = manifest
        self._runs = None
        self._pairs: Any = ...
        self._batches: dict[str, str] | None = None

    @property
    def complete(self) -> bool:
        """Whether every case was run (``runs.parquet`` consolidated)."""
        return self.manifest.get("status") == "complete" and self.dir.runs_path.exists()

    @property
    def runs(self):
        if self._runs is None:
            self._runs = self._table(self.dir.runs_path, "runs")
        return self._runs

    @property
    def pairs(self):
        if self._pairs is ...:
            self._pairs = self._table(self.dir.pairs_path, "pairs")
        return self._pairs

    def _table(self, path: Path, kind: str):
        if path.exists() and self.complete:
            return pq.read_table(path).to_pandas()
        table = self.dir._read_parts(kind) if self.dir.parts.is_dir() else None
        if table is None:
            if kind == "pairs":
                return None
            raise ResultsError(f"{self.path}: no runs stored yet")
        return table.to_pandas()

    def dataset(self) -> "pyarrow.dataset.Dataset":
        """The trajectories as a :class:`pyarrow.dataset.Dataset` (``model`` from the partitioning)."""
        import pyarrow.dataset as ds  # readers only: workers never pay for the import

        return ds.dataset(self.dir.trajectories, format="parquet", partitioning="hive")

    def _case_batches(self) -> dict[str, str]:
        """case_id -> id of the batch (part files) that holds it."""
        if self._batches is None:
            mapping: dict[str, str] = {}
            if self.complete:
                # runs.parquet is in case order and holds every case: rank = case index,
                # and a case lies in the batch with the largest id <= its index.
                ids = pq.read_table(self.dir.runs_path, columns=["case_id"]).column(
                    "case_id").to_pylist()
                order = list(dict.fromkeys(ids))
                starts = sorted(int(b) for k, b, _ in self.dir._part_files() if k == "runs")
                for index, cid in enumerate(order):
                    mapping[cid] = batch_id(starts[bisect.bisect_right(starts, index) - 1])
            else:
                for kind, bid, path in self.dir._part_files():
                    if kind == "runs":
                        for cid in pq.read_table(path, columns=["case_id"]).column(
                                "case_id").to_pylist():
                            mapping[cid] = bid
            self._batches = mapping
        return self._batches

    def trajectories(self, case_id: str | Sequence[str] | None = None,
                     model: str | Sequence[str] | None = None,
                     columns: Sequence[str] | None = None):
        """Trajectory rows of the given case(s) and model(s) as a DataFrame.

        Parameters
        ----------
        case_id, model : str or sequence of str, optional
            Filters; ``None`` keeps all.  Only the part files that hold the asked
            cases and models are opened (the batch of each case is known from the
            runs; the model is the partition directory).
        columns : sequence of str, optional
            Trajectory columns to read (``case_id`` and ``model`` always lead).

        Returns
        -------
        pandas.DataFrame
            Columns ``case_id, model, t, ...`` in SI units with angles in radians;
            rows in part-file order (model, then case order).
        """
        import pyarrow.dataset as ds

        names = list(TRAJECTORY_COLUMNS) if columns is None else list(columns)
        bad = [c for c in names if c not in TRAJECTORY_COLUMNS and c not in ("case_id", "model")]
        if bad:
            raise ValueError(f"unknown trajectory column(s) {bad}; expected some of "
                             f"{list(TRAJECTORY_COLUMNS)}")
        names = ["case_id", "model"] + [c for c in names if c not in ("case_id", "model")]
        models = None
        if model is not None:
            models = [model] if isinstance(model, str) else list(model)
            bad = [m for m in models if m not in MODELS]
            if bad:
                raise ValueError(f"unknown model(s) {bad}; expected some of {list(MODELS)}")
        filt = None if models is None else ds.field("model").isin(models)
        if case_id is None:
            dataset = self.dataset()
        else:
            ids = [case_id] if isinstance(case_id, str) else list(case_id)
            filt = ds.field("case_id").isin(ids) if filt is None else filt & ds.field(
                "case_id").isin(ids)
            batches = self._case_batches()
            bids = sorted({batches[c] for c in ids if c in batches})
            files = [str(p) for m in (models or MODELS) for b in bids
                     if (p := self.dir.trajectory_part(m, b)).exists()]
            if not files:
                import pandas as pd

                empty = TRAJECTORY_SCHEMA.empty_table().to_pandas()
                empty.insert(1, "model", pd.Series([], dtype=str))
                return empty[names]
            dataset = ds.dataset(files, format="parquet", partitioning="hive",
                                 partition_base_dir=str(self.dir.trajectories))
        frame = dataset.to_table(columns=names, filter=filt).to_pandas()
        frame["model"] = frame["model"].astype(str)
        return frame

    def __repr__(self) -> str:
        m = self.manifest
        return (f"<Results {m.get('study')!r} at {self.path}: {m.get('n_cases')} cases, "
                f"status {m.get('status')}, counts {m.get('counts')}>")


def load(path: str | os.PathLike) -> Results:
    """Open a results directory: ``.runs``, ``.pairs``, ``.manifest``, ``.trajectories(...)``.

    Raises
    ------
    ResultsError
        When ``path`` is not a results directory.
    """
    return Results(path)
