"""Compaction of a completed study: few files, whole cases per row group, crash-safe, rerun a no-op."""
from __future__ import annotations

import importlib
import shutil
import sys
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.runner import run_study  # noqa: E402
compaction = importlib.import_module("clfstudy.store.directory")  # the module of compaction (the package re-exports the function)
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
    monkeypatch.setattr(compaction, "ROW_GROUP_BYTES", 1)  # the smallest row group: one case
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
    row = compaction._row_bytes()
    n = len(_cases._result(study.cases[0], "full")["t"])
    monkeypatch.setattr(compaction, "ROW_GROUP_BYTES", n * row)  # one case per row group
    out = tmp_path / "r"
    run_study(study, out, backend="serial", case_fn=_cases.fake_case, batch_size=4)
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


def test_a_part_of_an_older_schema_is_rewritten_not_joined_as_it_is(study, uncompacted, compacted,
                                                                    tmp_path):
    out = tmp_path / "r"
    shutil.copytree(uncompacted, out)
    part = sorted((out / "trajectories" / "full").glob("part-*.parquet"))[1]
    old = pq.read_table(part).drop_columns(["u_g", "w_g"])  # as a version without wind wrote it
    pq.write_table(old, part)
    store.compact(store.ResultsDir(out))
    got = pd.read_parquet(out / "trajectories" / "full")
    want = pd.read_parquet(compacted / "trajectories" / "full")
    rows = got["case_id"].isin(set(old.column("case_id").to_pylist()))
    assert got.loc[rows, ["u_g", "w_g"]].isna().all().all()
    pd.testing.assert_frame_equal(got.drop(columns=["u_g", "w_g"]), want.drop(columns=["u_g", "w_g"]))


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
