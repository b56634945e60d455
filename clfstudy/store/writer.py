"""The worker side of the store: writing and committing one batch's part files.

The commit protocol (trajectory parts, then pairs, then the runs part as the
batch's done marker, under the session lock) is described in :mod:`clfstudy.store`.
"""
from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import pyarrow as pa

from .atomic import NOFOLLOW, fsync_dir, parquet_writer, write_tmp
from .resultsdir import BATCH_METADATA_KEY, ResultsDir
from .schema import rows_to_table, trajectories_table

__all__ = ["BatchWriter"]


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
        announced: dict = {"pairs": len(self.pairs), "trajectories": {}}
        try:
            for model in sorted(self._trajectories):
                final = self.dir.trajectory_part(model, self.bid)
                self.dir._mkdir(final.parent)  # never through a link
                table = trajectories_table(self._trajectories[model], model=model)
                announced["trajectories"][model] = table.num_rows
                staged.append((self._stage(table, final), final))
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
