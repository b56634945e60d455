"""The batch writer: a worker's part files of one batch, written and committed under the session lock.

The commit protocol (trajectory parts, then pairs, then the runs part as the batch's
done marker, under the shared session lock and only while the session token is the
writer's own) is described in :mod:`clfstudy.store`.
"""
from __future__ import annotations

import dataclasses
import fcntl
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .directory import ResultsDir
from .durable import (COMPRESSION, DICTIONARY_COLUMNS, NOFOLLOW, PAGE_CHECKSUMS, STATISTICS_COLUMNS,
                      open_dir_inside, parquet_writer, replace_inside, write_tmp)
from .integrity import file_digest, schema_digest
from .names import BATCH_METADATA_KEY, SESSION_FILE
from .tables import TRAJECTORY_SCHEMA, rows_to_table, trajectories_table

__all__ = ["BatchWriter", "stored_run", "write_trajectory_part", "trajectory_writer", "TRAJECTORY_OPTIONS", "ROW_GROUP_BYTES", "row_bytes"]

ROW_GROUP_BYTES = 1 << 20
"""Target uncompressed size of a row group of a trajectory part [bytes] (whole cases, at least
one; about 8 nominal runs): a filtered read of one case decodes one row group of its batch's
file."""


def row_bytes() -> int:
    """Uncompressed size of one trajectory row [bytes] (strings counted as 24)."""
    return sum(8 if pa.types.is_floating(f.type) else 1 if pa.types.is_boolean(f.type) else 24
               for f in TRAJECTORY_SCHEMA)


def _trajectory_options() -> dict:
    return {"compression": COMPRESSION,
            "use_dictionary": [n for n in DICTIONARY_COLUMNS if n in TRAJECTORY_SCHEMA.names],
            "use_byte_stream_split": [f.name for f in TRAJECTORY_SCHEMA if pa.types.is_floating(f.type)],
            "write_statistics": [c for c in STATISTICS_COLUMNS if c in TRAJECTORY_SCHEMA.names],
            **PAGE_CHECKSUMS}


TRAJECTORY_OPTIONS: dict = _trajectory_options()
"""The :class:`pyarrow.parquet.ParquetWriter` options of a trajectory file: the store's codec,
dictionaries and statistics (those of ``case_id`` prune filtered reads), the float columns
byte-stream split, and a checksum of every page.  The only place where they are chosen.

Chosen by ``bench/encoding.py`` (bytes and write CPU per stored run together): splitting a
float's eight bytes into eight streams puts the slowly varying sign, exponent and leading
mantissa bytes of a smooth trajectory side by side, where lz4 finds them; that makes a run
0.79x the bytes of plain floats (67 against 85 kB per nominal run) for the same write CPU
within the measurement's spread (0.6x to 1.1x), while zstd (levels 1 to 9) saves at most 0.02x
more for 1.3x to 3x the write CPU.  Dictionaries on ``case_id`` and ``model``
cost and save nothing measurable; they stay for the readers that keep them."""


def trajectory_writer(where: Any, *, options: Mapping[str, Any] | None = None) -> pq.ParquetWriter:
    """A :class:`pyarrow.parquet.ParquetWriter` of trajectories to ``where`` (a path or a binary
    file) with :data:`TRAJECTORY_OPTIONS` (``options``: others, for a measurement)."""
    return pq.ParquetWriter(where, TRAJECTORY_SCHEMA, **dict(TRAJECTORY_OPTIONS if options is None else options))


def stored_run(result: Any, output: Any) -> Any:
    """What of a run (a :class:`~clfstudy.trajectory.RunResult`) a study with ``output``
    stores: None with ``trajectories: none``, else the run with the samples
    :func:`clfstudy.study.output_block.kept_samples` keeps (the same run with ``every: 1``)."""
    if output is None:
        return result
    if output.trajectories == "none":
        return None
    if output.every == 1:
        return result
    from ..study.output_block import kept_samples

    index = kept_samples(len(result.columns.get("t", ())), output.every)
    return dataclasses.replace(result, columns={name: np.asarray(values)[index]
                                                for name, values in result.columns.items()})


def write_trajectory_part(fh: Any, table: pa.Table, lengths: Sequence[int], *,
                          options: Mapping[str, Any] | None = None) -> None:
    """Write one model's trajectories of a batch to ``fh``: ``table`` holds whole runs of
    ``lengths`` rows each, already sorted by ``case_id``; each row group holds whole runs,
    about :data:`ROW_GROUP_BYTES` (at least one run).  ``options``: as :func:`trajectory_writer`."""
    rows_per_group = max(1, ROW_GROUP_BYTES // row_bytes())
    ends = np.cumsum(lengths)
    with (trajectory_writer(fh) if options is None else trajectory_writer(fh, options=options)) as writer:
        start = 0
        while start < table.num_rows:
            # the first run end at or after the target size: a run never spans two row groups
            k = int(np.searchsorted(ends, start + rows_per_group))
            stop = int(ends[min(k, len(ends) - 1)])
            writer.write_table(table.slice(start, stop - start), row_group_size=stop - start)
            start = stop


class BatchWriter:
    """Writes one batch's part files (used inside a worker).

    The batch's trajectories are buffered (a batch is at most a few tens of cases) and
    written per model sorted by ``case_id``, in row groups of whole cases
    (:func:`write_trajectory_part`); ``output`` (the study's ``output`` block,
    :class:`clfstudy.study.OutputSpec`; None: every sample) says which samples are kept
    (:func:`stored_run`).  :meth:`commit` writes every part to a temp file,
    then renames the trajectory parts, the pairs part and, last, the runs part.
    """

    def __init__(self, root: str | os.PathLike, bid: str, session: str, *,
                 input_types: Mapping[str, pa.DataType] | None = None, output: Any = None):
        self.dir = ResultsDir(root)
        self.output = output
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
            result = stored_run(result, self.output)
            if result is not None and len(result.columns.get("t", ())):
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
        announced: dict = {"pairs": len(self.pairs), "trajectories": {}, "digests": {}}
        try:
            for model in sorted(self._trajectories):
                final = self.dir.trajectory_part(model, self.bid)
                self.dir.make_dir(final.parent)  # never through a link
                runs = sorted(self._trajectories[model], key=lambda run: run[0])
                table = trajectories_table(runs, model=model)
                announced["trajectories"][model] = table.num_rows
                lengths = [len(result.columns["t"]) for _, result in runs]
                staged.append((write_tmp(final, lambda fh: write_trajectory_part(fh, table, lengths),
                                         root=self.dir.root), final))
                announced["digests"][f"part:{model}"] = file_digest(staged[-1][0])
            if self.pairs:
                final = self.dir.pairs_part(self.bid)
                staged.append((self._stage(rows_to_table(self.pairs, types=self.input_types),
                                           final), final))
                announced["digests"]["pairs"] = file_digest(staged[-1][0])
            final = self.dir.runs_part(self.bid)
            runs = rows_to_table(self.runs, types=self.input_types)
            # The done marker says what the batch's other parts hold (rows and digests, which
            # cover their footers) and its own columns, for the checks on resume.
            announced["schema"] = schema_digest(runs.schema)
            runs = runs.replace_schema_metadata({**(runs.schema.metadata or {}),
                                                 BATCH_METADATA_KEY: json.dumps(announced).encode()})
            staged.append((self._stage(runs, final), final))
            return self._replace_all(staged)
        finally:
            for tmp, _ in staged:
                tmp.unlink(missing_ok=True)
            self.abort()

    def _stage(self, table: pa.Table, final: Path) -> Path:
        return write_tmp(final, parquet_writer(table), root=self.dir.root)

    def _replace_all(self, staged: list[tuple[Path, Path]]) -> bool:
        # Every directory is opened from the results directory without following a link
        # (openat-style): parts/ or a model directory swapped for a link meanwhile is refused
        # here, never committed into.
        parts_fd = open_dir_inside(self.dir.parts, self.dir.root)
        try:
            try:
                fd = os.open(SESSION_FILE, os.O_RDONLY | NOFOLLOW, dir_fd=parts_fd)
            except (FileNotFoundError, OSError):  # gone, or a link in its place: not our session
                return False
        finally:
            os.close(parts_fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            if os.read(fd, 64).decode() != self.session:
                return False
            # the trajectories are durable before the done marker; pairs, then runs, last
            replace_inside([(t, f) for t, f in staged if f.parent != self.dir.parts], self.dir.root)
            replace_inside([(t, f) for t, f in staged if f.parent == self.dir.parts], self.dir.root)
            return True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
