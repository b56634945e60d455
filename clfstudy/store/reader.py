"""The reader side of the store: :func:`load` and :class:`Results`, the stored tables and trajectories read lazily.

``pyarrow.dataset`` and pandas are imported only when a table or trajectories are asked
for (the workers never pay for them).
"""
from __future__ import annotations

import bisect
import difflib
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import pyarrow as pa
import pyarrow.parquet as pq

from ..shortrepr import clip
from ..trajectory import MODELS, TRAJECTORY_COLUMNS
from .directory import ResultsDir
from .durable import ResultsError, RunLock
from .manifest import format_problem, output_of
from .names import MANIFEST_FILE, STATUS_KILLED, batch_id
from .tables import TRAJECTORY_SCHEMA, entry_problem, units

__all__ = ["Results", "load"]


if TYPE_CHECKING:  # the dataset module is imported by the readers that need it
    import pyarrow.dataset


Recompute = Callable[..., "pa.Table"]
"""What computes the samples a study did not store: ``recompute(manifest, runs, case_ids, models,
*, cases, where) -> pyarrow.Table`` (:func:`clfstudy.run.recompute.recompute_trajectories`, handed in
by the entry points: the store itself knows nothing of the simulation)."""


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

    def __init__(self, path: str | os.PathLike, *, recompute: Recompute | None = None):
        self._recompute = recompute
        self.dir = ResultsDir(path)
        self.path = self.dir.root
        if not self.path.is_dir():
            raise ResultsError(f"{self.path}: no such results directory")
        manifest = self.dir.read_manifest()
        if manifest is None:
            raise ResultsError(f"{self.path} is not a clfstudy results directory (no {MANIFEST_FILE})")
        problem = format_problem(manifest)
        if problem:
            raise ResultsError(f"{self.path} holds results of {problem}; results are never converted: "
                               f"compute them again with `clfstudy run STUDY.yaml --out {self.path} --force`")
        if manifest.get("status") == "running" and not RunLock.held(self.path):
            # No process holds the run lock: the run that wrote "running" ended without a
            # word (SIGKILL, a crash, a power cut).  Say so instead of repeating "running".
            manifest = {**manifest, "status": STATUS_KILLED}
        self.manifest = manifest
        self._runs = None
        self._pairs: Any = ...
        self._batches: dict[str, str] | None = None
        self._cases: dict | None = None
        self._study: Any = None

    @property
    def output(self) -> dict:
        """The study's ``output``: ``{"trajectories": "all" | "none", "every": K}`` (which
        samples are stored; see :meth:`trajectories`)."""
        return output_of(self.manifest)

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
            return _frame(self._read_table(path, kind))
        table = self.dir.read_parts(kind) if self.dir.parts.is_dir() else None
        if table is None:
            if kind == "pairs":
                return None
            raise ResultsError(f"{self.path}: no runs stored yet")
        return _frame(table)

    def _damaged(self, path: Path, what: str) -> ResultsError:
        return ResultsError(f"{path} is damaged ({what}); run the same command again (`clfstudy run "
                            f"STUDY.yaml --out {self.path}` recomputes what is damaged) or choose "
                            f"another --out")

    def _read_table(self, path: Path, kind: str):
        """``runs.parquet`` or ``pairs.parquet``, checked first against the manifest: a Parquet
        footer, the key columns, at most the rows the manifest records (read bounded)."""
        problem = entry_problem(path)
        if problem:
            raise ResultsError(f"{path} {problem}; remove it or choose another --out")
        try:
            meta = pq.read_metadata(path)
            names = set(meta.schema.names)
        except (pa.ArrowException, OSError) as exc:
            raise self._damaged(path, f"not a Parquet file: {str(exc).splitlines()[0][:120]}") from None
        missing = [c for c in KEY_COLUMNS[kind] if c not in names]
        if missing:
            raise self._damaged(path, f"no column {', '.join(missing)}: not a {kind} table of clfstudy")
        # (n_cases is the final count, refinement rounds included; runs: one per case and model)
        expected = _count(self.manifest.get("n_cases"))
        models = self.manifest.get("models")
        if kind == "runs":
            expected = expected * len(models) if expected is not None and isinstance(models, list) \
                and models else None
        if expected is not None and meta.num_rows != expected:
            raise self._damaged(path, f"{meta.num_rows} rows where the manifest records {expected}")
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as exc:
            raise self._damaged(path, str(exc).splitlines()[0][:120]) from None
        for column in KEY_COLUMNS[kind]:
            if not pa.types.is_string(table.schema.field(column).type) and \
                    not pa.types.is_dictionary(table.schema.field(column).type):
                raise self._damaged(path, f"column {column} is {table.schema.field(column).type}, "
                                          f"not text")
        return table

    def _row_limit(self, model: str) -> int:
        """The most trajectory rows of ``model`` these results can hold: what the manifest
        records of a complete study, else every run at the sample cap."""
        recorded = _count((self.manifest.get("trajectory_rows") or {}).get(model)) \
            if isinstance(self.manifest.get("trajectory_rows"), dict) else None
        if recorded is not None and self.manifest.get("status") == "complete":
            return recorded
        from ..study.limits import MAX_SAMPLES_PER_RUN

        n_cases = _count(self.manifest.get("n_cases")) or 0
        return n_cases * MAX_SAMPLES_PER_RUN

    def _bounded(self, files: list[str]) -> None:
        """Refuse trajectory files that declare more rows than these results can hold (their
        footers, read before any row: a damaged or planted file never fills the memory)."""
        declared: dict[str, int] = {}
        for name in files:
            path = Path(name)
            try:
                rows = pq.read_metadata(path).num_rows
            except (pa.ArrowException, OSError) as exc:
                raise self._damaged(path, f"not a Parquet file: {str(exc).splitlines()[0][:120]}") \
                    from None
            model = path.parent.name
            declared[model] = declared.get(model, 0) + rows
            limit = self._row_limit(model)
            if declared[model] > limit:
                raise self._damaged(path, f"declares {rows} rows; the trajectories of {model} hold at "
                                          f"most {limit} here")

    def dataset(self) -> pyarrow.dataset.Dataset:
        """The trajectories as a :class:`pyarrow.dataset.Dataset` (every file of ``trajectories/``)."""
        import pyarrow.dataset as ds  # readers only: workers never pay for the import

        return ds.dataset(self.dir.trajectories, format="parquet", schema=TRAJECTORY_SCHEMA)

    def case_ids(self) -> list[str]:
        """The ids of the cases stored so far, in case order."""
        return list(dict.fromkeys(self.runs["case_id"].tolist()))

    def _case_batches(self) -> dict[str, str]:
        """case_id -> id of the batch (part files) that holds it (absent: no trajectory is stored)."""
        if self._batches is None:
            mapping: dict[str, str] = {}
            if self.complete:
                # runs.parquet is in case order and holds every case: rank = case index,
                # and a case lies in the batch with the largest id <= its index (a batch
                # without trajectory files has no samples to find)
                ids = pq.read_table(self.dir.runs_path, columns=["case_id"]).column(
                    "case_id").to_pylist()
                order = list(dict.fromkeys(ids))
                starts = sorted({int(b) for _, b, _ in self.dir.part_files()})
                for index, cid in enumerate(order):
                    k = bisect.bisect_right(starts, index) - 1
                    if k >= 0:
                        mapping[cid] = batch_id(starts[k])
            else:
                for kind, bid, path in self.dir.part_files():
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

        A study run with ``output: {trajectories: none}`` stores no samples: the samples of
        the cases asked for by ``case_id`` are computed again, bit for bit those an ``all``
        study stores (:mod:`clfstudy.run.recompute`; refused with
        :class:`clfstudy.run.recompute.RecomputeRefused` when the running code differs from
        the recorded one), and without ``case_id`` the frame is empty, with a
        :class:`UserWarning` and ``attrs["note"]`` that say why.  A study with ``every: K``
        returns the samples it stored (every K-th, the first and the last).

        Parameters
        ----------
        case_id, model : str or sequence of str, optional
            Filters; ``None`` keeps all.  Only the files that hold the asked cases
            and models are opened (the batch of each case is known from the runs,
            the model from the directory), and in them the row groups that hold the
            cases (by their case_id statistics).
        columns : sequence of str, optional
            Trajectory columns to read (``case_id`` and ``model`` always lead).

        Returns
        -------
        pandas.DataFrame
            Columns ``case_id, model, t, ...`` in SI units with angles in radians,
            ``attrs["units"]`` the unit of every column; rows by model (registry
            order), then case (case order), then t.

        Raises
        ------
        ValueError
            An unknown column or model, or a case id that is not stored here.
        clfstudy.run.recompute.RecomputeRefused
            Samples to compute again (``trajectories: none``) with other code than the
            recorded one.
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
        dirs = [self.dir.model_dir(m) for m in (models or MODELS)]
        stored = self.output["trajectories"] != "none"
        note = ""
        if case_id is None and not stored:
            note = (f"{self.path}: this study stores no trajectories (output: {{trajectories: none}}); "
                    f"ask for cases by id, trajectories(case_id=...), and their samples are computed "
                    f"again")
            warnings.warn(note, UserWarning, stacklevel=2)
            files: list[str] = []
        elif case_id is None:
            files = [str(p) for d in dirs if d.is_dir() for p in sorted(d.glob("*.parquet"))]
        else:
            ids = [case_id] if isinstance(case_id, str) else list(case_id)
            known = set(self.case_ids())
            unknown = [c for c in ids if c not in known]
            if unknown:
                near = difflib.get_close_matches(str(unknown[0]), sorted(known), n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise ValueError(f"unknown case id(s) {unknown[:3]}{hint} ({len(known)} cases are "
                                 f"stored in {self.path}; see .runs.case_id)")
            filt = ds.field("case_id").isin(ids) if filt is None else filt & ds.field(
                "case_id").isin(ids)
            if stored:
                # only the files of the batches that hold the cases; in them, the row groups
                # are pruned by their case_id statistics
                batches = self._case_batches()
                bids = sorted({batches[c] for c in ids if c in batches})
                files = [str(p) for d in dirs for b in bids
                         if (p := d / self.dir.trajectory_part("_", b).name).exists()]
        if case_id is not None and not stored:
            if self._recompute is None:
                raise ResultsError(f"{self.path} stores no trajectory samples ({self.output}); open it "
                                   f"with clfstudy.load(), which computes them again on demand")
            table = self._recompute(self.manifest, self.runs, list(dict.fromkeys(ids)), models,
                                           cases=self._study_cases, where=str(self.path))
            table = table.select(names)
        else:
            files = [f for f in files if entry_problem(Path(f)) is None]  # never through a link
            self._bounded(files)
            if not files:  # no samples stored (e.g. every run diverged at t = 0): empty frames
                table = TRAJECTORY_SCHEMA.empty_table().select(names)
            else:
                try:
                    table = ds.dataset(files, format="parquet", schema=TRAJECTORY_SCHEMA).to_table(
                        columns=names, filter=filt)
                except (pa.ArrowException, OSError) as exc:
                    raise ResultsError(f"{self.path}: a trajectory file is damaged "
                                       f"({str(exc).splitlines()[0][:160]}); run the same command "
                                       f"again or choose another --out") from None
        frame = _frame(table)
        if note:
            frame.attrs["note"] = note
        if len(frame) > 1 and not isinstance(case_id, str):  # one case's rows are in order already
            import numpy as np
            import pandas as pd

            models = pd.Categorical(frame["model"], categories=list(MODELS)).codes
            cases = pd.Categorical(frame["case_id"], categories=self.case_ids()).codes
            t = frame["t"].to_numpy() if "t" in frame else np.zeros(len(frame))
            frame = frame.iloc[np.lexsort((t, cases, models))].reset_index(drop=True)
            frame.attrs["units"] = units(table.schema)
        return frame

    def study(self) -> Any:
        """The study of these results, parsed from their ``study.yaml`` (once, when first asked;
        :func:`stored_study`).

        Raises
        ------
        ResultsError
            ``study.yaml`` is missing, unreadable or no longer a valid study.
        """
        if self._study is None:
            self._study = stored_study(self.path)
        return self._study

    def _study_cases(self) -> dict:
        """case_id -> case of the stored study file ({} when it cannot be parsed)."""
        if self._cases is None:
            try:
                self._cases = {c.case_id: c for c in self.study().cases}
            except ResultsError:
                self._cases = {}
        return self._cases

    def __repr__(self) -> str:
        m = self.manifest
        return clip(f"<Results {m.get('study')!r} at {str(self.path)!r}: {m.get('n_cases')} cases, "
                    f"status {m.get('status')}, counts {m.get('counts')}>")

    def verdicts(self) -> dict:
        """How many cases got each verdict: ``pairs.verdict`` (else ``adequate``); empty for a
        single-model study or before any pair is stored."""
        try:
            pairs = self.pairs
        except ResultsError:
            return {}
        if pairs is None or not len(pairs):
            return {}
        column = "verdict" if "verdict" in pairs else "adequate" if "adequate" in pairs else None
        if column is None:
            return {}
        counts = pairs[column].astype(object).where(pairs[column].notna(), "null").value_counts()
        return {f"{column}={k}" if column == "adequate" else str(k): int(n)
                for k, n in counts.items()}

    def _repr_html_(self) -> str:
        """A notebook's view: the study, its counts by status and its verdict distribution."""
        from html import escape

        m = self.manifest
        counts = ", ".join(f"{s} {n}" for s, n in (m.get("counts") or {}).items() if n) or "none yet"
        verdicts = ", ".join(f"{k} {n}" for k, n in self.verdicts().items()) or "-"
        rows = [("study", m.get("study")), ("description", m.get("description") or "-"),
                ("path", str(self.path)), ("status", m.get("status")),
                ("cases", m.get("n_cases")), ("models", ", ".join(m.get("models") or [])),
                ("axes", ", ".join(m.get("axes") or []) or "-"),
                ("runs by status", counts), ("verdicts", verdicts)]
        body = "".join(f"<tr><th style='text-align:left'>{escape(str(k))}</th>"
                       f"<td style='text-align:left'>{escape(str(v))}</td></tr>" for k, v in rows)
        return f"<table><caption>clfstudy results</caption>{body}</table>"

    def to_xarray(self, columns: Sequence[str] | None = None):
        """The trajectories of a grid study as an :class:`xarray.Dataset`.

        Parameters
        ----------
        columns : sequence of str, optional
            Trajectory columns to include (default every column but ``t``).

        Returns
        -------
        xarray.Dataset
            One variable per column, dims ``(*axes, "model", "t")``: the study's axes in their
            order (a leaf axis with numbers has its values as coordinates, any other axis the
            positions 0..n-1 and ``attrs["labels"]``), the models, and the output times [s].
            NaN past the end of a run that stopped early (flags as 1.0 / 0.0);
            ``attrs["units"]`` on every variable; ``case_id`` a coordinate over the axes.

        Raises
        ------
        ImportError
            Without xarray (``pip install 'clfstudy[xarray]'``).
        ValueError
            For a study that is not a full grid (samples, refinement) or an unknown column.
        """
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Results.to_xarray needs xarray, an optional dependency: "
                              "pip install 'clfstudy[xarray]' (or pip install xarray)") from None
        from .gridview import grid_arrays

        names = [c for c in (columns or TRAJECTORY_COLUMNS) if c != "t"]
        frame = self.trajectories(columns=["t", *names])
        grid = grid_arrays(self.runs, frame, axes=list(self.manifest.get("axes") or []),
                           sections=list(self.manifest.get("sections") or []),
                           models=list(self.manifest.get("models") or MODELS), columns=names)
        units_of = frame.attrs.get("units", {})
        data = {name: (grid.dims, grid.values[name], {"units": units_of.get(name, "")})
                for name in names}
        coords = {**grid.coords, "t": ("t", grid.t, {"units": "s"})}
        return xr.Dataset(data, coords=coords,
                          attrs={"study": str(self.manifest.get("study")), "path": str(self.path)})

KEY_COLUMNS = {"runs": ("case_id", "model", "status"), "pairs": ("case_id",)}
"""Columns a stored table must have (text), checked before it is read."""


def _count(value: Any) -> int | None:
    """A count recorded in the manifest, ``None`` when it is not a whole number >= 0."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        return None
    return value


def _frame(table):
    """A pandas frame of an Arrow table, with ``attrs["units"]`` (column -> unit)."""
    frame = table.to_pandas()
    frame.attrs["units"] = units(table.schema)
    return frame


def stored_study(path: str | os.PathLike) -> Any:
    """The study stored in the results directory ``path``: its ``study.yaml`` read (bounded, never
    through a link) and parsed with the study file's rules, the one reader of that file.

    Returns
    -------
    clfstudy.study.Study

    Raises
    ------
    ResultsError
        ``study.yaml`` is missing, unreadable or no longer a valid study (the message says why).
    """
    from ..study import StudyError, parse_study
    from .names import STUDY_FILE, read_text

    file = Path(path) / STUDY_FILE
    try:
        return parse_study(read_text(file), source=str(file))
    except (OSError, ValueError, StudyError) as exc:
        raise ResultsError(f"{file}: cannot rebuild the study's cases ({exc})") from None


def load(path: str | os.PathLike, *, recompute: Recompute | None = None) -> Results:
    """Open a results directory: ``.runs``, ``.pairs``, ``.manifest``, ``.trajectories(...)``.

    Raises
    ------
    ResultsError
        When ``path`` is not a results directory.
    """
    return Results(path, recompute=recompute)
