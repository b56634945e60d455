"""The results as data tools read them: pandas, pyarrow.dataset, polars and DuckDB.

Two shipped studies (quick: constant thrust; engine_failure: thrust schedules) run on a
short horizon; their tables must read alike in every tool, concatenate across the
studies, keep units, nulls and nested lists, and never clash on case-folded names.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

import clfstudy
from clfstudy.run.runner import run_study
from clfstudy.study import load_study
from clfstudy.trajectory import TRAJECTORY_COLUMNS

pl = pytest.importorskip("polars")
duckdb = pytest.importorskip("duckdb")

STUDIES = Path(__file__).resolve().parents[1] / "studies"
SHORT = {"simulation": {"t_end": 6.0, "dt_out": 0.1}}
TABLES = ("runs.parquet", "pairs.parquet")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """name -> results directory of studies/quick.yaml and studies/engine_failure.yaml."""
    root = tmp_path_factory.mktemp("readers")
    out = {}
    for name in ("quick", "engine_failure"):
        study = load_study(STUDIES / f"{name}.yaml", overrides=SHORT)
        run_study(study, root / name, jobs=1, backend="serial")
        out[name] = root / name
    return out


def _sql(query: str) -> list[tuple]:
    return duckdb.sql(query).fetchall()


def _glob(d: Path) -> str:
    return f"'{d}/trajectories/**/*.parquet'"


def test_no_two_column_names_equal_up_to_case(results):
    d = results["quick"]
    for schema in [pq.read_schema(d / t) for t in TABLES] + [clfstudy.load(d).dataset().schema]:
        folded = [n.lower() for n in schema.names]
        assert len(folded) == len(set(folded)), schema.names
    # DuckDB folds case: V_clf is the Lyapunov function, v the airspeed
    (v_clf, v), = _sql(f"SELECT max(V_clf), max(v) FROM read_parquet({_glob(d)}, hive_partitioning=true)")
    traj = pd.read_parquet(d / "trajectories")
    assert v_clf == pytest.approx(traj["V_clf"].max()) and v == pytest.approx(traj["v"].max())
    assert v_clf < 1.0 < v  # rad^2 against m/s: not the same column


def test_missing_values_are_nulls_not_nan_or_empty_text(results):
    for d in results.values():
        for name in TABLES:
            table = pq.read_table(d / name)
            for column, field in zip(table.columns, table.schema):
                if pa.types.is_floating(field.type):
                    assert pc.sum(pc.is_nan(column)).as_py() in (0, None), field.name
                if pa.types.is_string(field.type):
                    assert pc.sum(pc.equal(column, "")).as_py() in (0, None), field.name
        # every run completed on this horizon: message is null throughout, in SQL too
        (n, n_null), = _sql(f"SELECT count(*), count(*) FILTER (WHERE message IS NULL) "
                            f"FROM read_parquet('{d}/runs.parquet')")
        assert n == n_null > 0
        assert pl.read_parquet(d / "runs.parquet")["message"].null_count() == n


def test_missing_figures_are_null_in_every_tool(tmp_path):
    # the nozzle starts at its limit and stays there: no sample has the laws in force, so the
    # spectra (T3 and T4 of A_cl; J_e's fold and zero dynamics) have no value in either run
    study = clfstudy.study.study_from_mapping({
        "name": "held", "base": {"initial": {"dP": -0.349}},
        "simulation": {"t_end": 12.0, "dt_out": 0.1}})
    run_study(study, tmp_path / "held", backend="serial")
    pairs = pq.read_table(tmp_path / "held" / "pairs.parquet")
    assert pairs.column("T3_n_times").to_pylist() == [0]
    assert pairs.column("reason").to_pylist() == ["T3/T4: too few valid times (0); T5: start on the reference"]
    assert pairs.column("T3_pass").to_pylist() == [None] and pairs.column("adequate").to_pylist() == [None]
    nullable = [f.name for f in pairs.schema if pa.types.is_floating(f.type)
                and pairs.column(f.name).null_count]
    assert {"T3_shift", "T4_max_re_full", "zero_dynamics_max_full", "fold_margin_full"} <= set(nullable)
    for name in nullable:
        (n_null, avg), = _sql(f'SELECT count(*) FILTER (WHERE "{name}" IS NULL), avg("{name}") '
                              f"FROM read_parquet('{tmp_path}/held/pairs.parquet')")
        assert n_null == pairs.column(name).null_count
        assert avg is None or math.isfinite(avg)  # NaN would poison the average
        assert not math.isnan(pl.read_parquet(tmp_path / "held" / "pairs.parquet")[name].mean() or 0.0)


def test_one_schema_for_every_study(results):
    q, e = results["quick"], results["engine_failure"]
    for name in TABLES:
        sq, se = pq.read_schema(q / name), pq.read_schema(e / name)
        assert [(f.name, f.type) for f in sq] == [(f.name, f.type) for f in se], name
        both = pl.concat([pl.read_parquet(q / name), pl.read_parquet(e / name)])  # no SchemaError
        assert both.height == pq.read_metadata(q / name).num_rows + pq.read_metadata(e / name).num_rows
    runs = pq.read_schema(q / "runs.parquet")
    assert runs.field("initial.theta_deg").type == pa.float64()
    assert runs.field("initial.theta_deg_mode").type == pa.string()
    assert runs.field("engine.thrust").type == pa.float64()
    assert runs.field("engine.schedule").type == pa.list_(pa.list_(pa.float64()))
    types = dict(_sql(
        f"SELECT DISTINCT typeof(\"initial.theta_deg\"), typeof(\"engine.schedule\") FROM read_parquet("
        f"['{q}/runs.parquet', '{e}/runs.parquet'], union_by_name=true)"))
    assert types == {"DOUBLE": "DOUBLE[][]"}
    traj = pl.concat([pl.read_parquet(f"{d}/trajectories/**/*.parquet") for d in (q, e)])
    assert traj.schema["model"] == pl.String


def test_inputs_are_resolved_numbers_and_native_lists(results):
    runs = pl.read_parquet(results["engine_failure"] / "runs.parquet")
    study = load_study(STUDIES / "engine_failure.yaml", overrides=SHORT)
    # the reference at t = 0 is theta_m (1 + sin 0) = theta_m = 5 deg
    assert runs["initial.theta_deg"].to_list() == pytest.approx([5.0] * runs.height)
    assert set(runs["initial.theta_deg_mode"]) == {"ref"} and set(runs["initial.dP_mode"]) == {"trim"}
    assert runs["initial.dP"].is_null().sum() == 0
    assert set(runs["engine.thrust"]) == {45200.0}  # the initial thrust of every schedule
    assert runs["engine.schedule"].dtype == pl.List(pl.List(pl.Float64))
    assert runs["engine.schedule"].to_list()[::2] == [c.tree["engine"]["schedule"] for c in study.cases]
    (steps,), = _sql(f"SELECT max(len(\"engine.schedule\")) FROM "
                     f"read_parquet('{results['engine_failure']}/runs.parquet')")
    assert steps == 2
    quick = pd.read_parquet(results["quick"] / "runs.parquet")
    assert quick["engine.schedule"].isna().all()  # a constant thrust has no schedule


def test_model_has_one_type_everywhere(results):
    d = results["quick"]
    runs, traj = pd.read_parquet(d / "runs.parquet"), pd.read_parquet(d / "trajectories")
    assert runs["model"].dtype == traj["model"].dtype
    assert not isinstance(traj["model"].dtype, pd.CategoricalDtype)
    assert ds.dataset(d / "trajectories").schema.field("model").type == pa.string()
    assert pl.read_parquet(d / "runs.parquet").schema["model"] == pl.String
    merged = traj.merge(runs[["case_id", "model", "status"]], on=["case_id", "model"])
    assert len(merged) == len(traj)
    (kinds,), = _sql(f"SELECT DISTINCT typeof(model) FROM read_parquet({_glob(d)}, hive_partitioning=true)")
    assert kinds == "VARCHAR"


def test_units_in_field_metadata_key_value_metadata_units_json_and_attrs(results):
    d = results["quick"]
    (text,), = _sql(f"SELECT value FROM parquet_kv_metadata('{d}/runs.parquet') WHERE key = 'units'")
    from_sql = json.loads(text)
    assert from_sql["t_final"] == "s" and from_sql["aircraft.mass"] == "kg"
    assert from_sql["initial.theta_deg"] == "deg"
    assert json.loads(pl.read_parquet_metadata(d / "runs.parquet")["units"]) == from_sql
    files = sorted((d / "trajectories").rglob("*.parquet"))
    assert json.loads(pl.read_parquet_metadata(files[0])["units"]) == TRAJECTORY_COLUMNS
    units = json.loads((d / "units.json").read_text())
    assert units["runs"] == from_sql and units["trajectories"] == TRAJECTORY_COLUMNS
    assert units["pairs"]["B1"] == "1"
    res = clfstudy.load(d)
    assert res.runs.attrs["units"] == from_sql
    assert res.pairs.attrs["units"] == units["pairs"]
    one = res.trajectories(case_id=res.runs["case_id"][0], columns=["t", "theta"])
    assert one.attrs["units"] == {"t": "s", "theta": "rad"}


def test_no_values_packed_into_text(results):
    """Lists are native Arrow lists: no string column holds JSON, or numbers joined by ';' or ','."""
    import re

    packed = re.compile(r"^\s*[\[{]|^-?[\d.]+([,;]-?[\d.]+)+")
    for d in results.values():
        for name in TABLES:
            table = pq.read_table(d / name)
            for field in table.schema:
                if pa.types.is_string(field.type):
                    bad = [v for v in table.column(field.name).to_pylist()
                           if isinstance(v, str) and packed.search(v)]
                    assert not bad, (name, field.name, bad[:2])
    pairs = pq.read_schema(results["engine_failure"] / "pairs.parquet")
    assert any(pa.types.is_list(f.type) for f in pairs if f.name != "engine.schedule")


def _same(a: pd.Series, b: pd.Series) -> bool:
    """Equal values, nulls (None, NaN, NA) at the same places."""
    a, b = a.astype(object), b.astype(object)
    return a.where(a.notna(), None).tolist() == b.where(b.notna(), None).tolist()


def test_every_trajectory_file_reads_alike_in_the_four_readers(results):
    """Each file of the store's encoding (byte-stream-split floats) holds every documented
    column, and pandas, pyarrow, polars and DuckDB read the same values from it."""
    names = ["case_id", "model", *TRAJECTORY_COLUMNS]
    files = [p for d in results.values() for p in sorted((d / "trajectories").rglob("*.parquet"))]
    assert len(files) >= 4
    for path in files:
        meta = pq.ParquetFile(path).metadata
        theta = meta.schema.names.index("theta")
        assert "BYTE_STREAM_SPLIT" in meta.row_group(0).column(theta).encodings
        arrow = pq.read_table(path).to_pandas()
        frames = {"pandas": pd.read_parquet(path), "polars": pl.read_parquet(path).to_pandas(),
                  "duckdb": duckdb.sql(f"SELECT * FROM read_parquet('{path}')").df()}
        assert list(arrow.columns) == names and len(arrow) == meta.num_rows > 0
        for tool, frame in frames.items():
            assert list(frame.columns) == names, tool
            bad = [c for c in names if not _same(frame[c], arrow[c])]
            assert bad == [], (tool, path.name, bad)
