"""Reading stored results: :func:`load` and :class:`Results`.

The reader side of the store.  ``pyarrow.dataset`` and pandas are imported only
when a table or trajectories are asked for (the workers never pay for them).
"""
from __future__ import annotations

import bisect
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import pyarrow.parquet as pq

if TYPE_CHECKING:  # the dataset module is imported by the readers that need it
    import pyarrow.dataset

from .resultsdir import MANIFEST_FILE, ResultsDir, ResultsError, batch_id
from .schema import TRAJECTORY_SCHEMA
from ..trajectory import MODELS, TRAJECTORY_COLUMNS

__all__ = ["Results", "load"]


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

    def dataset(self) -> pyarrow.dataset.Dataset:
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
