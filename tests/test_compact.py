"""Compaction of a completed study: few files, whole cases per row group, offsets and statistics
right in every reader, crash-safe, rerun a no-op."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.runner import run_study  # noqa: E402
from clfstudy.store import compaction, writer  # noqa: E402
from clfstudy.study import load_study  # noqa: E402
from clfstudy.trajectory import MODELS  # noqa: E402

MASSES = (9200, 9250, 9300, 9350, 9400, 9450)  # 6 x 2 = 12 cases in 6 batches of 2


def _run(study, out, **kw):
    return run_study(study, out, backend="serial", case_fn=_cases.fake_case, progress=False,
                     batch_size=2, **kw)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study"), masses=MASSES))


@pytest.fixture(scope="module")
def uncompacted(study, tmp_path_factory):
    """The study as it is just before compaction."""
    out = tmp_path_factory.mktemp("uncompacted") / "r"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "compact", _cases.tables_only)
        _run(study, out)
    return out


@pytest.fixture(scope="module")
def compacted(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("compacted") / "r"
    _run(study, out)
    return out


def _equal_tables(a: Path, b: Path) -> None:
    for x, y in zip(_cases.tables(a), _cases.tables(b)):
        pd.testing.assert_frame_equal(x, y)


def test_compacted_holds_the_same_rows_in_few_files(uncompacted, compacted):
    assert len(list((uncompacted / "trajectories").rglob("*.parquet"))) == 2 * 6
    files = sorted((compacted / "trajectories").rglob("*.parquet"))
    assert [f.relative_to(compacted / "trajectories").as_posix() for f in files] == [
        f"{m}/data-0000.parquet" for m in sorted(MODELS)]
    assert not (compacted / "parts").exists()
    _equal_tables(uncompacted, compacted)
    assert store.is_compacted(store.ResultsDir(compacted))


def test_row_groups_hold_whole_cases_and_filters_prune_by_statistics(monkeypatch, study, tmp_path):
    monkeypatch.setattr(writer, "ROW_GROUP_BYTES", 1)  # the smallest row group: one case
    _run(study, tmp_path / "r")
    path = tmp_path / "r" / "trajectories" / "full" / "data-0000.parquet"
    meta = pq.ParquetFile(path).metadata
    assert meta.num_row_groups == len(study.cases)
    ids = pq.read_table(path, columns=["case_id"]).column("case_id").to_pylist()
    cases = list(dict.fromkeys(ids))
    for k in range(0, len(cases), 2):  # sorted within each batch (of two cases), batches in order
        assert cases[k:k + 2] == sorted(cases[k:k + 2])
        assert set(cases[k:k + 2]) == {c.case_id for c in study.cases[k:k + 2]}
    for g in range(meta.num_row_groups):
        stats = meta.row_group(g).column(0).statistics
        assert stats.has_min_max and stats.min == stats.max
    wanted = study.cases[5].case_id
    fragment = next(iter(ds.dataset(path).get_fragments()))
    groups = fragment.split_by_row_group(ds.field("case_id") == wanted)
    assert len(groups) == 1  # the reader opens the one row group that holds the case
    res = store.load(tmp_path / "r")
    one = res.trajectories(case_id=wanted, model="full")
    assert set(one["case_id"]) == {wanted} and len(one) == len(_cases._result(study.cases[5], "full")["t"])


def test_a_filter_opens_at_most_one_row_group_per_batch(compacted, monkeypatch, study, tmp_path):
    row = writer.row_bytes()
    n = len(_cases._result(study.cases[0], "full")["t"])
    monkeypatch.setattr(writer, "ROW_GROUP_BYTES", n * row)  # one case per row group
    out = tmp_path / "r"
    run_study(study, out, backend="serial", case_fn=_cases.fake_case, progress=False, batch_size=4)
    path = out / "trajectories" / "full" / "data-0000.parquet"
    assert pq.ParquetFile(path).metadata.num_row_groups == len(study.cases)
    n_batches = -(-len(study.cases) // 4)
    fragment = next(iter(ds.dataset(path).get_fragments()))
    for case in study.cases:
        groups = fragment.split_by_row_group(ds.field("case_id") == case.case_id)
        assert 1 <= len(groups) <= n_batches
    _equal_tables(compacted, out)


def test_a_file_takes_parts_up_to_its_size(compacted, monkeypatch, study, tmp_path):
    monkeypatch.setattr(compaction, "FILE_BYTES", 1)  # every part starts a new file
    out = tmp_path / "r"
    _run(study, out)
    files = sorted((out / "trajectories" / "full").glob("*.parquet"))
    assert [f.name for f in files] == [f"data-{k:04d}.parquet" for k in range(len(study.cases) // 2)]
    _equal_tables(compacted, out)


def test_a_part_of_another_schema_is_refused_by_compaction_and_rerun_by_the_next_run(
        study, uncompacted, compacted, tmp_path, caplog):
    out = tmp_path / "r"
    shutil.copytree(uncompacted, out)
    part = sorted((out / "trajectories" / "full").glob("part-*.parquet"))[1]
    pq.write_table(pq.read_table(part).drop_columns(["u_g", "w_g"]), part)  # as another version wrote it
    with pytest.raises(store.ResultsError, match=r"part-\d+\.parquet is not of the trajectory schema of "
                                                 r"this version; run the same command again"):
        store.compact(store.ResultsDir(out))
    assert part.exists() and not (out / ".trajectories-compact").exists()  # nothing half-written stays
    summary = _run(study, out)  # the batch is recomputed, not converted
    lines = [r.getMessage() for r in caplog.records if "runs again" in r.getMessage()]
    assert lines == [f"{part} is damaged (not of the schema this version writes); its batch "
                     f"(cases 2-3) runs again"]
    assert summary.n_skipped == len(study.cases) - 2
    _equal_tables(compacted, out)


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
    """Compaction with the store's writer options, and with ``write_page_index=True`` added."""
    if request.param:
        def with_page_index(where):
            return pq.ParquetWriter(where, writer.TRAJECTORY_SCHEMA, compression=writer.COMPRESSION,
                                    use_dictionary=["case_id", "model"], write_page_index=True,
                                    write_statistics=["case_id", "model", "t"])
        monkeypatch.setattr(compaction, "trajectory_writer", with_page_index)
    return request.param


def test_offsets_statistics_and_every_reader_agree_on_the_compacted_files(
        study, uncompacted, tmp_path, monkeypatch, written_with):
    monkeypatch.setattr(writer, "ROW_GROUP_BYTES", 1)  # many row groups: one case each
    source = tmp_path / "src"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "compact", _cases.tables_only)
        _run(study, source)
    parts = sorted((source / "trajectories" / "full").glob("part-*.parquet"))
    out = tmp_path / "r"
    shutil.copytree(source, out)
    store.compact(store.ResultsDir(out))
    path = out / "trajectories" / "full" / "data-0000.parquet"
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
    # each row group is one row group of a part, decoded to the same rows; its statistics are its own
    want = [pq.ParquetFile(p).read_row_group(g) for p in parts for g in range(pq.ParquetFile(p).num_row_groups)]
    assert meta.num_row_groups == len(want) == len(study.cases)
    f = pq.ParquetFile(path)
    for g, expected in enumerate(want):
        got = f.read_row_group(g)
        assert got.equals(expected)
        for name in ("case_id", "t"):
            stats = meta.row_group(g).column(got.schema.get_field_index(name)).statistics
            bounds = pc.min_max(got.column(name))
            assert (stats.min, stats.max) == (bounds["min"].as_py(), bounds["max"].as_py())
    # every reader reads the same rows, whole and filtered on one case
    whole = pa.concat_tables(want).to_pandas()
    readers = {
        "pandas": lambda: pd.read_parquet(out / "trajectories" / "full"),
        "pyarrow": lambda: ds.dataset(path).to_table().to_pandas(),
        "polars": lambda: pl.read_parquet(path).to_pandas(),
        "duckdb": lambda: duckdb.sql(f"SELECT * FROM read_parquet('{path}')").df(),
    }
    for name, read in readers.items():
        frame = read()
        pd.testing.assert_frame_equal(frame.reset_index(drop=True), whole, check_dtype=False, obj=name)
    wanted = study.cases[3].case_id
    one = whole[whole["case_id"] == wanted].reset_index(drop=True)
    filtered = {
        "pyarrow": ds.dataset(path).to_table(filter=ds.field("case_id") == wanted).to_pandas(),
        "polars": pl.scan_parquet(path).filter(pl.col("case_id") == wanted).collect().to_pandas(),
        "duckdb": duckdb.sql(f"SELECT * FROM read_parquet('{path}') WHERE case_id = '{wanted}' "
                             f"ORDER BY t").df(),
        "load": store.load(out).trajectories(case_id=wanted, model="full"),
    }
    for name, frame in filtered.items():
        pd.testing.assert_frame_equal(frame.reset_index(drop=True), one, check_dtype=False, obj=name)


def test_rerun_of_a_completed_study_is_a_no_op(study, compacted):
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in compacted.rglob("*") if p.is_file()}
    summary = _run(study, compacted)
    assert summary.n_skipped == len(study.cases)
    assert summary.counts == store.load(compacted).manifest["counts"]
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in compacted.rglob("*") if p.is_file()}
    assert after == before


@pytest.mark.parametrize("crash_at", [1, 2, 3], ids=["before-swap", "mid-swap", "before-parts-removal"])
def test_a_crash_during_compaction_recovers_on_the_next_run(study, uncompacted, tmp_path,
                                                            monkeypatch, crash_at):
    out = tmp_path / "r"
    shutil.copytree(uncompacted, out)
    calls = {"n": 0}
    real = compaction.os.replace

    def crashing(src, dst):
        calls["n"] += 1
        if calls["n"] == crash_at:
            raise OSError("simulated crash")
        return real(src, dst)

    monkeypatch.setattr(compaction.os, "replace", crashing)
    with pytest.raises(OSError, match="simulated crash"):
        store.compact(store.ResultsDir(out))
    monkeypatch.setattr(compaction.os, "replace", real)
    if crash_at == 2:
        assert not (out / "trajectories").exists()  # the state between the two renames
    summary = _run(study, out)
    assert summary.n_skipped == len(study.cases)  # nothing recomputed
    assert store.is_compacted(store.ResultsDir(out))
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".") and p.is_dir()) == []
    _equal_tables(uncompacted, out)
