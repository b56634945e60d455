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
from .integrity import VERIFY_PAGES, digest_problem, footer_problem, recorded
from .manifest import format_problem, output_of
from .names import MANIFEST_FILE, PART_RE, STATUS_KILLED, batch_id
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
        self._verified: dict[str, tuple] = {}  # file -> (size, mtime) when its digest matched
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
            return _frame(self._checked_values(self._read_table(path, kind), path, kind))
        table = self.dir.read_parts(kind) if self.dir.parts.is_dir() else None
        if table is None:
            if kind == "pairs":
                return None
            raise ResultsError(f"{self.path}: no runs stored yet")
        return _frame(self._checked_values(table, self.dir.parts, kind))

    def _checked_values(self, table, where: Path, kind: str):
        """Refuse a table whose key values are not the study's: a model outside the manifest's
        models, a status not among :data:`clfstudy.trajectory.STATUSES`, pairs of case ids
        the runs do not hold."""
        from ..trajectory import STATUSES

        if kind == "runs":
            models = set(self.manifest.get("models") or MODELS)
            found = set(table.column("model").unique().to_pylist())
            if found - models:
                raise self._damaged(where, f"it holds runs of model(s) {sorted(map(str, found - models))[:3]}, "
                                           f"not of the study's {sorted(models)}")
            statuses = set(table.column("status").unique().to_pylist())
            if statuses - set(STATUSES):
                raise self._damaged(where, f"status {sorted(map(str, statuses - set(STATUSES)))[:3]} is not "
                                           f"one of {list(STATUSES)}")
        elif kind == "pairs":
            foreign = set(table.column("case_id").unique().to_pylist()) - set(self.case_ids())
            if foreign:
                raise self._damaged(where, f"it holds {len(foreign)} case id(s) the runs do not hold")
        return table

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
        self._check_digest(path)  # every byte, the footer too, before the footer is decoded
        try:
            meta = pq.read_metadata(path)
            names = set(meta.schema.names)
        except (pa.ArrowException, OSError, ValueError) as exc:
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
            table = pq.read_table(path, **VERIFY_PAGES)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise self._damaged(path, str(exc).splitlines()[0][:120]) from None
        for column in KEY_COLUMNS[kind]:
            if not pa.types.is_string(table.schema.field(column).type) and \
                    not pa.types.is_dictionary(table.schema.field(column).type):
                raise self._damaged(path, f"column {column} is {table.schema.field(column).type}, "
                                          f"not text")
        return table

    def _recorded_digests(self) -> dict | None:
        """The digests the files were written with: the manifest's of a complete study, else
        those the batches' runs parts record of their trajectory files (None: an older
        complete study that records none; its pages are still checked)."""
        if self.complete:
            found = self.manifest.get("digests")
            return dict(found) if isinstance(found, dict) else None
        from .consolidation import batch_digests

        return batch_digests(self.dir)

    def _check_digest(self, path: Path, digests: dict | None = ...) -> None:  # type: ignore[assignment]
        """Refuse ``path`` unless its bytes are the ones recorded in ``digests`` (default
        :meth:`_recorded_digests`), once per file and version."""
        if digests is ...:
            digests = self._recorded_digests()
        if digests is None:
            return
        try:
            info = os.lstat(path)
        except FileNotFoundError:
            raise self._damaged(path, "missing") from None
        stamp = (info.st_size, info.st_mtime_ns, info.st_ino)
        key = Path(path).relative_to(self.path).as_posix()
        if self._verified.get(key) == stamp:
            return
        problem = digest_problem(path, recorded(digests, key))
        if problem == "no digest recorded":
            problem = "not a file this study wrote (no digest recorded)"
        if problem:
            raise self._damaged(path, problem)
        self._verified[key] = stamp

    def _recorded_present(self, digests: dict | None, models: Sequence[str] | None,
                          bids: Sequence[str] | None) -> None:
        """Refuse when a trajectory file the complete study recorded (of ``models``, of the
        batches ``bids``; None: all) is missing: its cases would read as empty."""
        if not self.complete or digests is None:
            return
        for key in digests:
            parts = key.split("/")
            if len(parts) != 3 or parts[0] != self.dir.trajectories.name:
                continue
            if models is not None and parts[1] not in models:
                continue
            if bids is not None and not any(parts[2] == self.dir.trajectory_part("_", b).name
                                            for b in bids):
                continue
            path = self.path / key
            if not os.path.lexists(path):
                raise self._damaged(path, "missing (the manifest records it)")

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

    def _bounded(self, files: list[str]) -> dict[str, int]:
        """Refuse trajectory files that declare more rows than these results can hold (their
        footers, read before any row: a damaged or planted file never fills the memory)."""
        declared: dict[str, int] = {}
        for name in files:
            path = Path(name)
            try:
                meta = pq.read_metadata(path)
            except (pa.ArrowException, OSError, ValueError) as exc:
                raise self._damaged(path, f"not a Parquet file: {str(exc).splitlines()[0][:120]}") \
                    from None
            rows = meta.num_rows
            model = path.parent.name
            declared[model] = declared.get(model, 0) + rows
            limit = self._row_limit(model)
            if declared[model] > limit:
                raise self._damaged(path, f"declares {rows} rows; the trajectories of {model} hold at "
                                          f"most {limit} here")
            problem = footer_problem(meta)
            if problem:
                raise self._damaged(path, problem)
            try:
                schema = meta.schema.to_arrow_schema()
            except (pa.ArrowException, ValueError) as exc:
                raise self._damaged(path, f"unreadable schema: {str(exc).splitlines()[0][:120]}") from None
            if not schema.remove_metadata().equals(TRAJECTORY_SCHEMA.remove_metadata()):
                raise self._damaged(path, "not of the trajectory schema this version writes")
        return declared

    def dataset(self) -> pyarrow.dataset.Dataset:
        """The trajectories as a :class:`pyarrow.dataset.Dataset` (every file of ``trajectories/``)."""
        import pyarrow.dataset as ds  # readers only: workers never pay for the import

        return ds.dataset(self.dir.trajectories, format=_parquet_format(), schema=TRAJECTORY_SCHEMA)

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
                ids = pq.read_table(self.dir.runs_path, columns=["case_id"], **VERIFY_PAGES).column(
                    "case_id").to_pylist()
                order = list(dict.fromkeys(ids))
                # the batches the manifest records (a deleted file is then missed, not another
                # batch's file read in its place), and the files there
                recorded = [PART_RE.match(Path(k).name) for k in (self._recorded_digests() or {})]
                starts = sorted({int(b) for _, b, _ in self.dir.part_files()}
                                | {int(m.group(2)) for m in recorded if m and m.group(1) == "part"})
                for index, cid in enumerate(order):
                    k = bisect.bisect_right(starts, index) - 1
                    if k >= 0:
                        mapping[cid] = batch_id(starts[k])
            else:
                for kind, bid, path in self.dir.part_files():
                    if kind == "runs":
                        for cid in pq.read_table(path, columns=["case_id"], **VERIFY_PAGES).column(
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
            digests = self._recorded_digests()
            self._recorded_present(digests, models, bids=None if case_id is None else bids)
            if not self.complete and digests is not None:
                # a study still running: only the files of committed batches (a batch's
                # trajectory files are renamed into place before its done marker)
                files = [f for f in files if Path(f).relative_to(self.path).as_posix() in digests]
            declared = self._bounded(files)
            recorded_rows = self.manifest.get("trajectory_rows") or {}
            for m, n in declared.items() if case_id is None and self.complete else ():
                if isinstance(recorded_rows.get(m), int) and n != recorded_rows[m]:
                    raise ResultsError(f"{self.dir.model_dir(m)}: the trajectory files hold {n} rows, the "
                                       f"manifest records {recorded_rows[m]}; run the same command "
                                       f"again or choose another --out")
            for f in files:
                self._check_digest(Path(f), digests)
            if not files:  # no samples stored (e.g. every run departed at t = 0): empty frames
                table = TRAJECTORY_SCHEMA.empty_table().select(names)
            else:
                try:
                    table = ds.dataset(files, format=_parquet_format(), schema=TRAJECTORY_SCHEMA).to_table(
                        columns=names, filter=filt)
                except (pa.ArrowException, OSError, ValueError) as exc:
                    raise ResultsError(f"{self.path}: a trajectory file is damaged "
                                       f"({str(exc).splitlines()[0][:160]}); run the same command "
                                       f"again or choose another --out") from None
        if case_id is None and stored and table.num_rows:
            found = table.column("case_id").unique().to_pylist()
            foreign = set(found) - set(self.case_ids())
            if foreign:
                raise ResultsError(f"{self.path}: the trajectory files hold {len(foreign)} case id(s) the "
                                   f"runs do not hold (e.g. {min(foreign)!r}); run the same command "
                                   f"again or choose another --out")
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
        verdicts = ", ".join(f"{k} {n}" for k, n in self.verdicts().items())
        return clip(f"<Results {m.get('study')!r} at {str(self.path)!r}: {m.get('n_cases')} cases, "
                    f"status {m.get('status')}, counts {m.get('counts')}"
                    + (f", verdicts: {verdicts}" if verdicts else "") + ">")

    def verdicts(self) -> dict:
        """How many cases got each verdict: ``pairs.verdict`` in severity order
        (:data:`clfstudy.adequacy.SEVERITY_ORDER`, classes with no pair left out; else the
        ``adequate`` counts); empty for a single-model study or before any pair is stored."""
        try:
            pairs = self.pairs
        except ResultsError:
            return {}
        if pairs is None or not len(pairs):
            return {}
        column = "verdict" if "verdict" in pairs else "adequate" if "adequate" in pairs else None
        if column is None:
            return {}
        if column == "verdict":
            from ..adequacy import verdict_counts

            return {k: n for k, n in verdict_counts(pairs[column].astype(object)).items() if n}
        counts = pairs[column].astype(object).where(pairs[column].notna(), "null").value_counts()
        return {f"{column}={k}" if column == "adequate" else str(k): int(n)
                for k, n in counts.items()}

    def search(self) -> dict:
        """The answer of a study with a ``search`` block: ``search.json`` as a mapping
        (``best_case_id``, ``best_value``, ``best_inputs``, ``n_evaluations``, ``feasible``,
        ``history``, ...; docs/results.md describes every key).

        Raises
        ------
        ResultsError
            When the study has no search, or it has not finished (no ``search.json`` yet).
        """
        import json

        from .names import SEARCH_FILE, read_text

        path = self.path / SEARCH_FILE
        if not path.exists():
            raise ResultsError(f"{self.path} has no {SEARCH_FILE}: the study has no search block, or it "
                               f"has not finished (run it again to resume)")
        try:
            return json.loads(read_text(path))
        except (OSError, ValueError) as exc:
            raise self._damaged(path, f"not JSON: {str(exc)[:120]}") from None

    def probabilities(self, *, confidence: float = 0.95):
        """The probability of each loss event over a sampled study, with exact intervals.

        Parameters
        ----------
        confidence : float
            The intervals' confidence level (0..1).

        Returns
        -------
        pandas.DataFrame
            Indexed by event (``F_not_tracking``, ``F_departed``, ``S_not_tracking``,
            ``unconservative``), columns ``k``, ``n``, ``p`` = k / n and the Clopper-Pearson
            interval ``low``, ``high`` (SciPy's exact binomial interval); a study with ``seeds``
            and no sample is indexed by (``group``, ``event``), one group per setting
            (:func:`clfstudy.probability.event_probabilities`).

        Raises
        ------
        ValueError
            For a study whose cases are chosen, not drawn (a full-factorial grid, a zip, a search).
        """
        from ..probability import event_probabilities
        from .tables import input_types

        return event_probabilities(self.pairs, self.study_mapping(), inputs=tuple(input_types()),
                                   confidence=confidence)

    def study_mapping(self) -> dict:
        """The study file of these results as a mapping (the text :meth:`study` parsed).

        Raises
        ------
        ResultsError
            ``study.yaml`` is missing, unreadable or no longer a valid study.
        """
        from ..study.yamlread import load_yaml

        study = self.study()
        data, _ = load_yaml(study.source_text, str(self.path / "study.yaml"))
        return dict(data) if isinstance(data, dict) else {}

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


def _parquet_format():
    """The Parquet format of the trajectory datasets: every page's checksum verified."""
    import pyarrow.dataset as ds

    return ds.ParquetFileFormat(default_fragment_scan_options=ds.ParquetFragmentScanOptions(
        **VERIFY_PAGES))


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
