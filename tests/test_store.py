"""The results directory: schema and units, pandas compatibility, load(), orphans, locks."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import _cases  # noqa: E402

from clfstudy import store  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402
from clfstudy.trajectory import MODELS, TRAJECTORY_COLUMNS  # noqa: E402

N_SAMPLES = 41  # t_end 2 s, dt_out 0.05 s, both ends included


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished 6-case, two-model study (fake case function, serial)."""
    tmp = tmp_path_factory.mktemp("store")
    study = load_study(_cases.write_study(tmp))
    out = tmp / "results" / "quick"
    summary = run_study(study, out, backend="serial", case_fn=_cases.fake_case,
                        batch_size=4)
    return study, out, summary


@pytest.fixture(scope="module")
def parts_state(tmp_path_factory):
    """The same study, left as it is just before compaction (runs.parquet, parts/, part files)."""
    tmp = tmp_path_factory.mktemp("parts")
    study = load_study(_cases.write_study(tmp))
    out = tmp / "results" / "quick"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store, "compact", _cases.tables_only)
        summary = run_study(study, out, backend="serial", case_fn=_cases.fake_case,
                            batch_size=4)
    return study, out, summary


def test_unit_of_known_columns():
    assert store.unit_of("theta") == "rad"
    assert store.unit_of("q") == "rad/s"
    assert store.unit_of("V_clf") == "rad^2"
    assert store.unit_of("t_final") == "s"
    assert store.unit_of("wall_s") == "s"
    assert store.unit_of("aircraft.mass") == "kg"
    assert store.unit_of("engine.thrust") == "N"
    assert store.unit_of("max_abs_e_theta") == "rad"
    assert store.unit_of("final_abs_e_pitch") == "rad"
    assert store.unit_of("aircraft.CY_dm") == "1/rad"
    assert store.unit_of("zero_dynamics_max") == "1/s" and store.unit_of("zero_dynamics_max_full") == "1/s"
    assert store.unit_of("track_error_simplified") == "1" and store.unit_of("t_lost") == "s"
    assert store.unit_of("verdict") is None and store.unit_of("outcome_full") is None
    assert store.unit_of("e_q_max") is None  # not a column clfstudy writes: no unit guessed
    assert store.unit_of("frac_dm_limited") == "1"
    assert store.unit_of("B1_theta") == "1"
    assert store.unit_of("T4_max_re_full") == "1/s"
    assert store.unit_of("T3_eig_re_simplified") == "1/s" and store.unit_of("T3_times") == "s"
    assert store.unit_of("adequate") == "bool"
    assert store.unit_of("status") is None


def test_trajectory_schema_has_every_column_with_its_unit():
    schema = store.TRAJECTORY_SCHEMA
    assert schema.names == ["case_id", "model"] + list(TRAJECTORY_COLUMNS)
    assert schema.field("model").type == pa.string()  # a plain string, as in runs and pairs
    assert store.units(schema) == TRAJECTORY_COLUMNS
    assert json.loads(schema.metadata[b"units"]) == TRAJECTORY_COLUMNS
    assert schema.field("infeasible").type == pa.bool_()
    assert schema.field("theta").type == pa.float64()


def test_layout_before_compaction(parts_state):
    _, out, _ = parts_state
    # batches of 4 cases on the grid: cases 0-3 and 4-5
    for model in MODELS:
        assert sorted(p.name for p in (out / "trajectories" / model).iterdir()) == [
            "part-00000000.parquet", "part-00000004.parquet"]
    assert sorted(p.name for p in (out / "parts").glob("*.parquet")) == [
        "pairs-00000000.parquet", "pairs-00000004.parquet",
        "runs-00000000.parquet", "runs-00000004.parquet"]


def test_layout_of_results_dir(done):
    study, out, summary = done
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "pairs.parquet", "runs.parquet", "study.yaml", "trajectories", "units.json"]
    for model in MODELS:  # compacted: one file per model, parts/ removed
        assert sorted(p.name for p in (out / "trajectories" / model).iterdir()) == [
            "part-00000000.parquet", "part-00000004.parquet"]
    text = (out / "study.yaml").read_text()
    assert text.startswith(study.source_text.rstrip("\n"))
    assert text.rstrip().endswith(f"# clfstudy study_hash: {study.study_hash}")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["study_hash"] == study.study_hash
    assert set(manifest["versions"]) >= {"clfstudy", "numpy", "scipy", "numba", "pyarrow", "python"}
    from clfstudy.version import code_record

    assert manifest["code"] == code_record()
    assert manifest["status"] == "complete"
    assert manifest["counts"] == {"completed": 10, "departed": 2, "solver_failed": 0, "error": 0}
    assert manifest["started"] and manifest["finished"]


def test_units_round_trip_through_parquet(done):
    _, out, _ = done
    traj_schema = pq.read_schema(out / "trajectories" / "full" / "part-00000000.parquet")
    assert store.units(traj_schema) == TRAJECTORY_COLUMNS
    runs_units = store.units(pq.read_schema(out / "runs.parquet"))
    assert runs_units["t_final"] == "s"
    assert runs_units["wall_s"] == "s"
    assert runs_units["aircraft.mass"] == "kg"
    assert runs_units["max_abs_e_theta"] == "rad"
    assert "status" not in runs_units
    pairs_units = store.units(pq.read_schema(out / "pairs.parquet"))
    assert pairs_units["B1_theta"] == "1"
    assert pairs_units["B1_pass"] == "bool"


def test_pandas_reads_runs_and_trajectories_as_they_are(done):
    study, out, _ = done
    runs = pd.read_parquet(out / "runs.parquet")
    assert list(runs.columns[:3]) == ["case_id", "model", "aircraft.mass"]
    # sorted by case index, then model in registry order
    expected = [(c.case_id, m) for c in study.cases for m in MODELS]
    assert list(zip(runs["case_id"], runs["model"])) == expected
    assert runs.loc[runs["model"] == "full", "status"].tolist() == [
        "completed"] * 4 + ["departed"] * 2
    traj = pd.read_parquet(out / "trajectories")
    assert {"case_id", "model", "t", "theta", "dP_limited"} <= set(traj.columns)
    assert len(traj) == len(study.cases) * 2 * N_SAMPLES
    assert sorted(traj["model"].astype(str).unique()) == ["full", "simplified"]
    assert not traj.duplicated(["case_id", "model", "t"]).any()
    assert traj["infeasible"].dtype == bool
    pairs = pd.read_parquet(out / "pairs.parquet")
    assert pairs["case_id"].tolist() == [c.case_id for c in study.cases]


def test_load_tables_and_filters(done):
    study, out, _ = done
    res = store.load(out)
    assert res.complete
    assert res.manifest["n_cases"] == 6
    pd.testing.assert_frame_equal(res.runs, pd.read_parquet(out / "runs.parquet"))
    assert len(res.pairs) == 6
    cid = study.cases[2].case_id
    one = res.trajectories(case_id=cid, model="full")
    assert list(one.columns) == ["case_id", "model"] + list(TRAJECTORY_COLUMNS)
    assert len(one) == N_SAMPLES
    assert set(one["case_id"]) == {cid} and set(one["model"]) == {"full"}
    expected = _cases._result(study.cases[2], "full")
    np.testing.assert_array_equal(one["theta"].to_numpy(), expected["theta"])
    two = res.trajectories(case_id=[cid, study.cases[0].case_id], columns=["t", "theta"])
    assert list(two.columns) == ["case_id", "model", "t", "theta"]
    assert len(two) == 2 * 2 * N_SAMPLES
    assert len(res.trajectories(model="simplified")) == 6 * N_SAMPLES
    assert len(res.trajectories()) == 12 * N_SAMPLES


def test_load_unfinished_results_reads_the_parts(parts_state, tmp_path):
    study, out, _ = parts_state
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "runs.parquet").unlink()
    (copy / "pairs.parquet").unlink()
    manifest = json.loads((copy / "manifest.json").read_text())
    (copy / "manifest.json").write_text(json.dumps({**manifest, "status": "interrupted"}))
    res = store.load(copy)
    assert not res.complete
    assert len(res.runs) == 12 and len(res.pairs) == 6
    cid = study.cases[5].case_id  # in the second batch
    one = res.trajectories(case_id=cid, columns=["t"])
    assert len(one) == 2 * N_SAMPLES and set(one["case_id"]) == {cid}
    with pytest.raises(ValueError, match=r"unknown case id\(s\) \['0123456789abcdef'\]"):
        res.trajectories(case_id="0123456789abcdef")


def test_load_rejects_bad_arguments(done, tmp_path):
    _, out, _ = done
    res = store.load(out)
    with pytest.raises(ValueError, match=r"unknown trajectory column\(s\) \['thetta'\]"):
        res.trajectories(columns=["thetta"])
    with pytest.raises(ValueError, match=r"unknown model\(s\) \['fast'\]"):
        res.trajectories(model="fast")
    with pytest.raises(store.ResultsError, match="not a clfstudy results directory"):
        store.load(tmp_path)
    with pytest.raises(store.ResultsError, match="no such results directory"):
        store.load(tmp_path / "nothing")


def test_rows_to_table_unions_keys_and_keeps_mixed_values():
    table = store.rows_to_table([{"a": 1, "t_final": 2.0}, {"a": 2, "b": "x"},
                                 {"a": 3, "b": 4.5}], types={"a": pa.float64()})
    assert table.column_names == ["a", "t_final", "b"]
    assert table.column("a").type == pa.float64()
    assert table.column("t_final").to_pylist() == [2.0, None, None]
    assert table.column("b").to_pylist() == [None, "x", "4.5"]
    assert store.units(table.schema) == {"t_final": "s"}
    assert json.loads(table.schema.metadata[b"units"]) == {"t_final": "s"}


def test_rows_to_table_stores_nulls_not_nan_or_empty_text():
    table = store.rows_to_table([{"t_final": float("nan"), "message": "", "x": None},
                                 {"t_final": 1.0, "message": "left", "x": None}])
    assert table.column("t_final").to_pylist() == [None, 1.0]
    assert table.column("message").to_pylist() == [None, "left"]
    assert table.column("t_final").null_count == 1
    # a column null throughout still has a type that concatenates with other studies'
    assert table.column("x").type == pa.float64()
    assert table.column("message").type == pa.string()
    nested = store.rows_to_table([{"sig": [[1.0, float("nan")], [2.0, 3.0]]}, {"sig": None}])
    assert nested.column("sig").type == pa.list_(pa.list_(pa.float64()))  # a native nested list
    assert nested.column("sig").to_pylist() == [[[1.0, None], [2.0, 3.0]], None]


def test_input_types_are_fixed_per_study():
    class C:
        def __init__(self, inputs):
            self.inputs = inputs

    types = store.input_types([C({"m": 1, "x": 1.5, "w": "ref", "b": True}),
                               C({"m": 2, "x": 2, "w": 5.0, "b": False})])
    extra = {k: v for k, v in types.items() if "." not in k}
    assert extra == {"m": pa.int64(), "x": pa.float64(), "w": pa.string(), "b": pa.bool_()}
    # the leaf table's inputs have one type whatever the cases
    assert types["initial.theta_deg"] == pa.float64()
    assert types["initial.theta_deg_mode"] == pa.string()
    assert types["engine.thrust"] == pa.float64()
    assert types["engine.schedule"] == pa.list_(pa.list_(pa.float64()))


def test_scan_removes_orphans_and_temp_files(parts_state, tmp_path):
    _, out, _ = parts_state
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    rd = store.ResultsDir(copy)
    # a crash after the trajectory parts of batch 4 were renamed, before its runs part
    (copy / "parts" / "runs-00000004.parquet").unlink()
    tmp_file = copy / "trajectories" / "full" / ".part-00000008.parquet.123-ab.tmp"
    tmp_file.write_bytes(b"half a file")
    done_ids, n_orphans, damaged = rd.prune_and_scan()
    assert damaged == []
    assert n_orphans == 3  # two trajectory parts and one pairs part
    assert not tmp_file.exists()
    assert not (copy / "trajectories" / "full" / "part-00000004.parquet").exists()
    assert not (copy / "parts" / "pairs-00000004.parquet").exists()
    assert len(done_ids) == 4


def test_stale_session_cannot_commit(parts_state, tmp_path):
    study, out, _ = parts_state
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "parts" / ".session").write_text("a-newer-session")
    writer = store.BatchWriter(copy, "00000009", "an-old-session")
    outcome = _cases.fake_case(study.cases[0], models=MODELS, tolerances={}, channels=())
    writer.add(outcome.case_id, outcome.runs, outcome.pair, outcome.trajectories)
    assert writer.commit() is False
    leftovers = [p.name for p in copy.rglob("*00000009*")]
    assert leftovers == []


def test_lock_refuses_a_second_holder_and_is_removed(tmp_path):
    with store.RunLock(tmp_path):
        assert re.fullmatch(r"clfstudy run lock, pid \d+\n", (tmp_path / ".lock").read_text())
        with pytest.raises(store.ResultsError, match=r"in use by another clfstudy run \(pid \d+\)"):
            store.RunLock(tmp_path).acquire()
    assert not (tmp_path / ".lock").exists()
    with store.RunLock(tmp_path):  # free again
        pass



def test_single_model_study_has_no_pairs(tmp_path):
    study = load_study(_cases.write_study(tmp_path, "one", models=["full"]))
    out = tmp_path / "one"
    run_study(study, out, backend="serial", case_fn=_cases.fake_case)
    assert not (out / "pairs.parquet").exists()
    res = store.load(out)
    assert res.pairs is None
    assert set(res.runs["model"]) == {"full"}
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == ["full"]
    assert len(pd.read_parquet(out / "trajectories")) == 6 * N_SAMPLES


@pytest.mark.parametrize("recorded", [None, 0, store.FORMAT_VERSION + 1], ids=["absent", "older", "newer"])
def test_results_of_another_format_version_are_refused_not_converted(done, tmp_path, recorded):
    from click.testing import CliRunner

    from clfstudy.cli import main

    study, out, _ = done
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    assert manifest["format"] == store.FORMAT_VERSION  # what this version records
    manifest.pop("format")
    if recorded is not None:
        manifest["format"] = recorded
    (copy / "manifest.json").write_text(json.dumps(manifest))
    before = {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    what = "an older results format" if recorded is None else f"results format {recorded}"
    message = (rf"holds results of {what} \(this clfstudy \S+ reads and writes results format "
               rf"{store.FORMAT_VERSION}\); results are never converted")
    with pytest.raises(store.ResultsError, match=message + ": use --force to compute them again"):
        run_study(study, copy, backend="serial", case_fn=_cases.fake_case)
    with pytest.raises(store.ResultsError, match=message + r": compute them again with `clfstudy run"):
        store.load(copy)
    result = CliRunner().invoke(main, ["report", str(copy)])
    assert result.exit_code == 2 and "results are never converted" in result.output
    assert {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()} == before  # nothing written
    summary = run_study(study, copy, backend="serial", case_fn=_cases.fake_case,
                        force=True)
    assert summary.n_skipped == 0 and store.load(copy).manifest["format"] == store.FORMAT_VERSION
    for x, y in zip(_cases.tables(out), _cases.tables(copy)):
        pd.testing.assert_frame_equal(x, y)


def test_a_runs_part_without_its_batch_metadata_is_damaged_and_its_batch_reruns(parts_state, tmp_path,
                                                                                caplog):
    study, out, _ = parts_state
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    part = copy / "parts" / "runs-00000004.parquet"
    table = pq.read_table(part)
    meta = {k: v for k, v in table.schema.metadata.items() if k != store.names.BATCH_METADATA_KEY}
    pq.write_table(table.replace_schema_metadata(meta), part)
    done_ids, _, damaged = store.ResultsDir(copy).prune_and_scan(
        [c.case_id for c in study.cases], list(MODELS), report=True)
    assert damaged == [str(part)]
    assert done_ids == {c.case_id for c in study.cases[:4]}
    assert not part.exists() and not list(copy.rglob("*-00000004.parquet"))
    assert any(r.getMessage() == f"{part} is damaged (no batch metadata); its batch (cases 4-5) runs again"
               for r in caplog.records)
