"""Consolidation of a run's part files into ``runs.parquet``, ``pairs.parquet`` and ``units.json``, and the check of a consolidated directory."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import json
import logging
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..trajectory import MODELS, STATUSES
from .durable import ResultsError, write_parquet_atomic, write_text_atomic
from .integrity import VERIFY_PAGES, digest_problem, file_digest, recorded
from .names import BATCH_METADATA_KEY, read_text
from .scan import READ_THREADS
from .tables import TRAJECTORY_SCHEMA, read_checked, units, verify_part, with_units

__all__ = ["part_counts", "read_parts", "read_finished", "consolidate", "trajectory_rows",
           "verify_complete", "digests", "batch_digests"]

log = logging.getLogger("clfstudy")


def part_counts(rd: Any) -> dict[str, int]:
    """Runs by status over the finished batches of ``rd`` (without consolidating; a part that
    cannot be read is left out)."""
    counts = {s: 0 for s in STATUSES}
    for kind, _, path in rd.part_files():
        if kind == "runs":
            try:
                statuses = read_checked(path, ["status"]).column("status").to_pylist()
            except ValueError:
                continue
            for status in statuses:
                counts[status] = counts.get(status, 0) + 1
    return counts


def read_parts(rd: Any, kind: str) -> pa.Table | None:
    """The parts of one kind (``runs`` or ``pairs``) of ``rd`` concatenated, None when there are none.

    Raises
    ------
    ResultsError
        When a part cannot be read (damaged after the run verified it), naming it.
    """
    paths = [path for k, _, path in rd.part_files() if k == kind]
    try:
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


def read_finished(rd: Any, runs_columns: Sequence[str], pairs_columns: Sequence[str]) -> tuple:
    """``(runs, pairs)`` DataFrames of the cases finished so far, with those of the columns that
    exist: from the part files while a study runs, else from ``runs.parquet`` and
    ``pairs.parquet``.  A part that cannot be read is left out (its batch will be found
    damaged and run again); ``pairs`` is None when there are none."""
    def read(paths: list[Path], columns: Sequence[str]):
        frames = []
        for path in paths:
            try:
                names = pq.read_schema(path).names
                frames.append(pq.read_table(path, columns=[c for c in columns if c in names],
                                            **VERIFY_PAGES))
            except (pa.ArrowException, OSError, ValueError):
                continue
        if not frames:
            return None
        return pa.concat_tables(frames, promote_options="permissive").to_pandas()

    files = list(rd.part_files()) if rd.parts.is_dir() else []
    runs_parts = [p for kind, _, p in files if kind == "runs"]
    if runs_parts:
        pairs_parts = [p for kind, _, p in files if kind == "pairs"]
        return read(runs_parts, runs_columns), read(pairs_parts, pairs_columns)
    runs = read([rd.runs_path], runs_columns) if rd.runs_path.exists() else None
    pairs = read([rd.pairs_path], pairs_columns) if rd.pairs_path.exists() else None
    return runs, pairs


def consolidate(rd: Any, case_order: Sequence[str], *, model_order: Sequence[str] = MODELS) -> dict[str, int]:
    """Write ``runs.parquet``, ``pairs.parquet`` and ``units.json`` of ``rd`` from its parts;
    return the counts of runs by status.

    Rows are sorted by case index (the position in ``case_order``) then model
    (position in ``model_order``).

    Raises
    ------
    ResultsError
        When a (case, model) appears twice or a case is unknown (a corrupt directory).
    """
    rank = {cid: i for i, cid in enumerate(case_order)}
    mrank = {m: i for i, m in enumerate(model_order)}
    runs = read_parts(rd, "runs")
    counts = {s: 0 for s in STATUSES}
    if runs is None:
        return counts
    runs = with_units(_sorted(runs, rank, mrank, rd.root, ("case_id", "model")))
    write_parquet_atomic(runs, rd.runs_path)
    pairs = read_parts(rd, "pairs")
    table_units = {"runs": units(runs.schema)}
    if pairs is not None:
        pairs = with_units(_sorted(pairs, rank, mrank, rd.root, ("case_id",)))
        write_parquet_atomic(pairs, rd.pairs_path)
        table_units["pairs"] = units(pairs.schema)
    table_units["trajectories"] = units(TRAJECTORY_SCHEMA)
    write_text_atomic(json.dumps(table_units, indent=1) + "\n", rd.units_path)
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


def batch_digests(rd: Any) -> dict[str, str]:
    """The digests of the trajectory files the batches' runs parts record, by the file's path in
    ``rd`` (``trajectories/<model>/part-<batch>.parquet``); a runs part that cannot be read
    records none (its batch is found damaged and runs again)."""
    found: dict[str, str] = {}
    for kind, bid, path in rd.part_files():
        if kind != "runs":
            continue
        try:
            announced = json.loads((pq.read_schema(path).metadata or {})[BATCH_METADATA_KEY])
            for key, digest in (announced.get("digests") or {}).items():
                kind_, _, model = key.partition(":")
                if kind_ == "part" and model in MODELS and isinstance(digest, str):
                    found[rd.trajectory_part(model, bid).relative_to(rd.root).as_posix()] = digest
        except (pa.ArrowException, OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
    return found


def digests(rd: Any) -> dict[str, str]:
    """The digests of a completed directory's files, for its manifest: ``runs.parquet``,
    ``pairs.parquet`` (hashed now, just written) and every trajectory file (as its batch
    recorded it when it was committed)."""
    found = {p.name: file_digest(p) for p in (rd.runs_path, rd.pairs_path) if p.exists()}
    return {**found, **batch_digests(rd)}


def trajectory_rows(rd: Any) -> dict[str, int]:
    """Rows of the trajectories of ``rd`` per model, from the file footers."""
    return {d.name: sum(pq.ParquetFile(p).metadata.num_rows for p in rd.trajectory_files(d.name))
            for d in rd.model_dirs(rd.trajectories)}


def verify_complete(rd: Any, case_order: Sequence[str], models: Sequence[str],
                    manifest: Mapping[str, Any], *, pairs: bool = True) -> str | None:
    """What is wrong with the completed directory ``rd`` (``"path: reason"``), or ``None``.

    ``runs.parquet`` must hold one row per (case, model) in case then model order,
    ``pairs.parquet`` one row per case (two models and ``pairs``: the adequacy metrics
    on), and the trajectory files of each model only the study's cases, in the trajectory
    schema, as many rows in all as the manifest recorded (``trajectory_rows``).
    A damaged ``units.json`` is rewritten from the tables.
    """
    order = [m for m in MODELS if m in models]
    recorded_digests = manifest.get("digests")
    if not isinstance(recorded_digests, Mapping):
        return (f"{rd.root / 'manifest.json'} records no digests of the files (written by an older "
                f"clfstudy, or damaged)")

    def check(path: Path, **kwargs: Any) -> str | None:
        key = path.relative_to(rd.root).as_posix()
        return verify_part(path, case_order, **kwargs) or digest_problem(path, recorded(recorded_digests, key))

    problem = check(rd.runs_path, rows=len(case_order) * len(order))
    if problem is None:
        table = pq.read_table(rd.runs_path, columns=["case_id", "model"], **VERIFY_PAGES)
        got = list(zip(table.column("case_id").to_pylist(), table.column("model").to_pylist()))
        if got != [(c, m) for c in case_order for m in order]:
            problem = "does not hold one row per case and model, in case order"
    if problem:
        return f"{rd.runs_path} {problem}"
    if pairs and set(MODELS) <= set(models):
        problem = check(rd.pairs_path, rows=len(case_order))
        if problem:
            return f"{rd.pairs_path} {problem}"
    expected = manifest.get("trajectory_rows") or {}
    for model in order:
        model_dir = rd.model_dir(model)
        files = rd.trajectory_files(model)
        total = 0
        for path in files:
            problem = check(path, schema=TRAJECTORY_SCHEMA)
            if problem:
                return f"{path} {problem}"
            total += pq.ParquetFile(path).metadata.num_rows
        if model in expected and total != int(expected[model]):
            what = "missing" if not files else f"holds {total} rows, expected {expected[model]}"
            return f"{model_dir} {what} (trajectories of model {model})"
    try:
        json.loads(read_text(rd.units_path))
    except (OSError, ValueError):
        table_units = {"runs": units(pq.read_schema(rd.runs_path))}
        if rd.pairs_path.exists():
            table_units["pairs"] = units(pq.read_schema(rd.pairs_path))
        table_units["trajectories"] = units(TRAJECTORY_SCHEMA)
        log.warning("%s was damaged; rewritten from the tables", rd.units_path)
        write_text_atomic(json.dumps(table_units, indent=1) + "\n", rd.units_path)
    return None
