"""The end of a completed study: the batches' trajectory files kept as the dataset (whole cases per
row group, offsets and statistics right in every reader), ``parts/`` removed, crash-safe, rerun a
no-op."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.store import writer  # noqa: E402
from clfstudy.study import load_study  # noqa: E402
from clfstudy.trajectory import MODELS  # noqa: E402

MASSES = (9200, 9250, 9300, 9350, 9400, 9450)  # 6 x 2 = 12 cases in 6 batches of 2


def _run(study, out, **kw):
    return run_study(study, out, backend="serial", case_fn=_cases.fake_case,
                     batch_size=2, **kw)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study"), masses=MASSES))


@pytest.fixture(scope="module")
def unfinished(study, tmp_path_factory):
    """The study as it is just before its end step (the tables written, ``parts/`` still there)."""
    out = tmp_path_factory.mktemp("unfinished") / "r"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "compact", _cases.tables_only)
        _run(study, out)
    return out


@pytest.fixture(scope="module")
def completed(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("completed") / "r"
    _run(study, out)
    return out


def _equal_tables(a: Path, b: Path) -> None:
    for x, y in zip(_cases.tables(a), _cases.tables(b)):
        pd.testing.assert_frame_equal(x, y)


def test_a_completed_study_keeps_one_trajectory_file_per_batch_and_no_parts(study, unfinished, completed):
    files = sorted((completed / "trajectories").rglob("*.parquet"))
    assert [f.relative_to(completed / "trajectories").as_posix() for f in files] == [
        f"{m}/part-{store.batch_id(k)}.parquet" for m in sorted(MODELS) for k in range(0, 12, 2)]
    assert not (completed / "parts").exists() and (unfinished / "parts").is_dir()
    _equal_tables(unfinished, completed)
    assert store.is_compacted(store.ResultsDir(completed))
    assert not store.is_compacted(store.ResultsDir(unfinished))


def test_row_groups_hold_whole_cases_and_filters_prune_by_statistics(monkeypatch, study, tmp_path):
    monkeypatch.setattr(writer, "ROW_GROUP_BYTES", 1)  # the smallest row group: one case
    _run(study, tmp_path / "r")
    paths = sorted((tmp_path / "r" / "trajectories" / "full").glob("*.parquet"))
    for k, path in enumerate(paths):
        meta = pq.ParquetFile(path).metadata
        assert meta.num_row_groups == 2  # the batch's two cases, one row group each, sorted
        ids = pq.read_table(path, columns=["case_id"]).column("case_id").to_pylist()
        cases = list(dict.fromkeys(ids))
        assert cases == sorted(c.case_id for c in study.cases[2 * k:2 * k + 2])
        for g in range(meta.num_row_groups):
            stats = meta.row_group(g).column(0).statistics
            assert stats.has_min_max and stats.min == stats.max == cases[g]
    wanted = study.cases[5].case_id
    dataset = ds.dataset(tmp_path / "r" / "trajectories" / "full")
    groups = [g for f in dataset.get_fragments() for g in f.split_by_row_group(ds.field("case_id") == wanted)]
    assert len(groups) == 1  # a reader opens the one row group that holds the case
    res = store.load(tmp_path / "r")
    one = res.trajectories(case_id=wanted, model="full")
    assert set(one["case_id"]) == {wanted} and len(one) == len(_cases._result(study.cases[5], "full")["t"])


def test_a_part_of_another_schema_is_damaged_and_its_batch_reruns_not_converted(
        study, unfinished, completed, tmp_path, caplog):
    out = tmp_path / "r"
    shutil.copytree(unfinished, out)
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "status": "interrupted"}))
    part = sorted((out / "trajectories" / "full").glob("part-*.parquet"))[1]
    pq.write_table(pq.read_table(part).drop_columns(["u_g", "w_g"]), part)  # as another version wrote it
    summary = _run(study, out)
    lines = [r.getMessage() for r in caplog.records if "runs again" in r.getMessage()]
    assert lines == [f"{part} is damaged (not of the schema this version writes); its batch "
                     f"(cases 2-3) runs again"]
    assert summary.n_skipped == len(study.cases) - 2
    _equal_tables(completed, out)


def _chunk_ranges(meta: pq.FileMetaData) -> list[tuple[int, int, int, int]]:
    """(row group, column, first byte, end byte) of every column chunk, from the footer."""
    out = []
    for g in range(meta.num_row_groups):
        rg = meta.row_group(g)
        for c in range(rg.num_columns):
            col = rg.column(c)
            start = col.dictionary_page_offset if col.has_dictionary_page else col.data_page_offset
            out.append((g, c, start, start + col.total_compressed_size))
    return out


@pytest.fixture(params=[False, True], ids=["stock", "page-index"])
def written_with(request, monkeypatch):
    """The trajectory files written with the store's options, and with ``write_page_index=True``."""
    if request.param:
        def with_page_index(where):
            return pq.ParquetWriter(where, writer.TRAJECTORY_SCHEMA, compression=writer.COMPRESSION,
                                    use_dictionary=["case_id", "model"], write_page_index=True,
                                    write_statistics=["case_id", "model", "t"])
        monkeypatch.setattr(writer, "trajectory_writer", with_page_index)
    return request.param


def test_offsets_statistics_and_every_reader_agree_on_the_trajectory_files(
        study, tmp_path, monkeypatch, written_with):
    monkeypatch.setattr(writer, "ROW_GROUP_BYTES", 1)  # several row groups per file: one case each
    out = tmp_path / "r"
    _run(study, out)
    traj = out / "trajectories" / "full"
    paths = sorted(traj.glob("*.parquet"))
    tables = []
    for path in paths:
        meta = pq.ParquetFile(path).metadata
        # the column chunks tile the file between its magic and its footer, in order, none overlapping
        ranges = _chunk_ranges(meta)
        assert ranges[0][2] == 4
        assert all(a[3] == b[2] for a, b in zip(ranges, ranges[1:]))
        assert ranges[-1][3] <= path.stat().st_size - meta.serialized_size - 8
        # a second footer reader (DuckDB's) finds the same chunks; the page indexes, when written, lie
        # between the last chunk and the footer, one per chunk, none overlapping
        rows = duckdb.sql(f"SELECT row_group_id, column_id, data_page_offset, dictionary_page_offset, "
                          f"offset_index_offset, offset_index_length FROM parquet_metadata('{path}') "
                          f"ORDER BY row_group_id, column_id").fetchall()
        assert [(g, c) for g, c, *_ in rows] == [(g, c) for g, c, _, _ in ranges]
        assert [d if d is not None and d > 0 else p for _, _, p, d, _, _ in rows] == [a for _, _, a, _ in ranges]
        if written_with:
            assert all(meta.row_group(g).column(c).has_offset_index for g, c, _, _ in ranges)
            index = sorted((o, o + n) for *_, o, n in rows)
            assert index[0][0] >= ranges[-1][3] and all(a[1] <= b[0] for a, b in zip(index, index[1:]))
            assert index[-1][1] <= path.stat().st_size - 8
        else:
            assert not any(meta.row_group(g).column(c).has_offset_index for g, c, _, _ in ranges)
        # each row group's statistics are its own rows' bounds
        f = pq.ParquetFile(path)
        for g in range(meta.num_row_groups):
            got = f.read_row_group(g)
            tables.append(got)
            for name in ("case_id", "t"):
                stats = meta.row_group(g).column(got.schema.get_field_index(name)).statistics
                bounds = pc.min_max(got.column(name))
                assert (stats.min, stats.max) == (bounds["min"].as_py(), bounds["max"].as_py())
    assert len(tables) == len(study.cases)
    # every reader reads the same rows, whole and filtered on one case
    whole = pa.concat_tables(tables).to_pandas()
    readers = {
        "pandas": lambda: pd.read_parquet(traj),
        "pyarrow": lambda: ds.dataset(traj).to_table().to_pandas(),
        "polars": lambda: pl.read_parquet(f"{traj}/*.parquet").to_pandas(),
        "duckdb": lambda: duckdb.sql(f"SELECT * FROM read_parquet('{traj}/*.parquet')").df(),
    }
    key = ["case_id", "t"]
    whole_sorted = whole.sort_values(key).reset_index(drop=True)
    for name, read in readers.items():
        frame = read().sort_values(key).reset_index(drop=True)
        pd.testing.assert_frame_equal(frame, whole_sorted, check_dtype=False, obj=name)
    pd.testing.assert_frame_equal(pd.read_parquet(traj), whole, obj="pandas, in file order")
    wanted = study.cases[3].case_id
    one = whole[whole["case_id"] == wanted].reset_index(drop=True)
    filtered = {
        "pyarrow": ds.dataset(traj).to_table(filter=ds.field("case_id") == wanted).to_pandas(),
        "polars": pl.scan_parquet(f"{traj}/*.parquet").filter(pl.col("case_id") == wanted).collect().to_pandas(),
        "duckdb": duckdb.sql(f"SELECT * FROM read_parquet('{traj}/*.parquet') WHERE case_id = '{wanted}' "
                             f"ORDER BY t").df(),
        "load": store.load(out).trajectories(case_id=wanted, model="full"),
    }
    for name, frame in filtered.items():
        pd.testing.assert_frame_equal(frame.reset_index(drop=True), one, check_dtype=False, obj=name)


def test_rerun_of_a_completed_study_is_a_no_op(study, completed):
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in completed.rglob("*") if p.is_file()}
    summary = _run(study, completed)
    assert summary.n_skipped == len(study.cases)
    assert summary.counts == store.load(completed).manifest["counts"]
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in completed.rglob("*") if p.is_file()}
    assert after == before


@pytest.mark.parametrize("cut", ["before-the-rename", "after-the-rename"])
def test_an_end_step_cut_short_is_finished_by_the_next_run(study, unfinished, tmp_path, monkeypatch, cut):
    out = tmp_path / "r"
    shutil.copytree(unfinished, out)
    if cut == "before-the-rename":
        def crashing(src, dst):
            raise OSError("simulated crash")

        monkeypatch.setattr(os, "replace", crashing)
        with pytest.raises(OSError, match="simulated crash"):
            store.compact(store.ResultsDir(out))
        monkeypatch.undo()
        assert (out / "parts").is_dir()
    else:  # the resume state renamed away, not yet removed
        os.rename(out / "parts", out / ".parts-old")
    summary = _run(study, out)
    assert summary.n_skipped == len(study.cases)  # nothing recomputed
    assert store.is_compacted(store.ResultsDir(out))
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".") and p.is_dir()) == []
    _equal_tables(unfinished, out)
