"""The table of outputs (clfstudy/store/schema.py): every column the pipeline writes is declared
with its type and unit, the writers build their tables from it (no type inferred from values),
an undeclared column is a clear error, the readers check against it, the registries it is
generated from agree with the metrics'."""
from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from clfstudy import store
from clfstudy.store import schema
from clfstudy.store.integrity import file_digest
from clfstudy.store.tables import rows_to_table


# ---------------------------------------------------------------- the real pipeline's tables
@pytest.mark.parametrize("kind", ["runs", "pairs"])
def test_the_pipeline_writes_only_declared_columns_of_their_declared_types(quick_5s, kind):
    written = pq.read_schema(quick_5s / f"{kind}.parquet")
    assert schema.schema_problem(kind, written) is None
    declared = schema.schema_of(kind, written.names)
    assert declared.names == written.names  # the table's order
    for f in written:
        col = schema.column(kind, f.name)
        assert f.type == col.type, f.name
        assert (f.metadata or {}).get(b"unit") == (col.unit.encode() if col.unit else None), f.name
    assert json.loads(written.metadata[schema.UNITS_KEY]) == {
        n: c.unit for n, c in schema.columns(kind).items() if n in written.names and c.unit is not None}


def test_units_json_is_the_declared_units(quick_5s):
    stored = json.loads((quick_5s / store.UNITS_FILE).read_text())
    for kind in ("runs", "pairs", "trajectories"):
        assert stored[kind], kind
        assert stored[kind] == {n: schema.unit_of(n) for n in stored[kind]}, kind
    assert stored["trajectories"] == {n: c.unit for n, c in schema.columns("trajectories").items()
                                      if c.unit is not None}


def test_the_trajectory_files_are_the_declared_schema(quick_5s):
    part = next((quick_5s / store.TRAJECTORIES_DIR).rglob("*.parquet"))
    assert pq.read_schema(part).equals(schema.schema_of("trajectories"))
    assert store.TRAJECTORY_SCHEMA.equals(schema.schema_of("trajectories"), check_metadata=True)


# ---------------------------------------------------------------- no inference
def test_types_come_from_the_table_not_from_the_values():
    # every value null, or of a kind that would infer another type: the declared types hold
    rows = [{"case_id": "a" * 16, "model": "full", "status": "completed", "message": None,
             "n_rhs": 12, "t_final": 3, "outcome": None, "refine_round": 2},
            {"case_id": "b" * 16, "model": "full", "status": "error", "message": "",
             "n_rhs": None, "t_final": math.nan, "outcome": "failed"}]
    table = rows_to_table(rows, table="runs")
    types = {f.name: f.type for f in table.schema}
    assert types["message"] == pa.string() and table.column("message").null_count == 2  # "" is null
    assert types["n_rhs"] == pa.int64() and types["t_final"] == pa.float64()
    assert types["outcome"] == pa.string() and types["refine_round"] == pa.int64()
    assert table.column("t_final").to_pylist() == [3.0, None]  # NaN is null
    assert table.column_names == [n for n in schema.columns("runs") if n in rows[0] or n in rows[1]]
    pair = rows_to_table([{"case_id": "a" * 16, "T3_pass": None, "T5_overshoots_full": None}], table="pairs")
    assert pair.schema.field("T3_pass").type == pa.bool_()
    assert pair.schema.field("T5_overshoots_full").type == pa.int64()
    assert pair.schema.field("T3_pass").metadata[b"unit"] == b"bool"


def test_an_undeclared_column_is_an_error_naming_it_and_the_table_file():
    with pytest.raises(schema.UndeclaredColumn) as err:
        rows_to_table([{"case_id": "a" * 16, "model": "full", "status": "completed",
                        "e_q_max": 1.0}], table="runs")
    text = str(err.value)
    assert "'e_q_max'" in text and "runs" in text and str(schema.SCHEMA_FILE) in text
    assert schema.SCHEMA_FILE.name == "schema.py" and schema.SCHEMA_FILE.exists()


def test_a_value_of_another_type_or_a_null_key_is_an_error_naming_the_column():
    with pytest.raises(ValueError, match=r"'n_rhs' of runs is declared int64.*'many'"):
        rows_to_table([{"case_id": "a" * 16, "model": "full", "status": "completed", "n_rhs": "many"}],
                      table="runs")
    with pytest.raises(ValueError, match=r"'case_id' of runs is null in 1 row.*not nullable"):
        rows_to_table([{"case_id": None, "model": "full", "status": "completed"}], table="runs")


def test_the_declared_tables_agree_with_the_metrics_registries():
    from clfstudy.adequacy import ALL_CHANNELS, CHECKS, PAIR_COLUMNS, PAIR_UNITS, RUN_FIGURES
    from clfstudy.runsummary import RUN_SUMMARY_UNITS
    from clfstudy.trajectory import ADEQUACY_CHANNELS

    assert ALL_CHANNELS == ADEQUACY_CHANNELS
    pairs = schema.columns("pairs")
    assert [n for n in pairs if n in PAIR_COLUMNS] == list(PAIR_COLUMNS)  # every key, in order
    assert [c.name for c in schema.CHECK_FLAGS] == [f"{c}_pass" for c in CHECKS]
    assert [c.name for c in schema.RUN_FIGURES] == list(RUN_FIGURES)
    for name, unit in {**PAIR_UNITS, **RUN_SUMMARY_UNITS}.items():
        assert schema.unit_of(name) == unit, name


def test_the_input_columns_come_from_the_table_of_inputs():
    from clfstudy.inputs import input_arrow_types, input_units

    runs = schema.columns("runs")
    assert schema.input_names() == list(input_arrow_types())
    for name, kind in input_arrow_types().items():
        assert runs[name].type == kind and runs[name].unit == input_units().get(name), name
    assert set(schema.input_names()) <= set(schema.columns("boundary"))


# ---------------------------------------------------------------- the readers
def test_the_reader_refuses_a_column_of_another_type_or_not_declared(quick_5s, tmp_path):
    import _cases

    for change in ("retype", "foreign"):
        copy = _cases.copy_results(quick_5s, tmp_path / change)
        path = copy / "runs.parquet"
        table = pq.read_table(path)
        if change == "retype":
            i = table.schema.get_field_index("n_rhs")
            table = table.set_column(i, "n_rhs", table.column("n_rhs").cast(pa.float64()))
            expected = r"column 'n_rhs' is double, where runs has int64"
        else:
            table = table.append_column("e_q_max", pa.array([1.0] * table.num_rows))
            expected = r"column 'e_q_max' is not a column of runs"
        pq.write_table(table, path)
        # the manifest records the new file's digest: only the check of the columns can refuse it
        manifest_path = copy / store.MANIFEST_FILE
        manifest = json.loads(manifest_path.read_text())
        assert "runs.parquet" in manifest["digests"]
        manifest["digests"]["runs.parquet"] = file_digest(path)
        manifest_path.write_text(json.dumps(manifest))
        with pytest.raises(store.ResultsError, match=rf"runs.parquet is damaged \({expected}"):
            store.load(copy).runs
