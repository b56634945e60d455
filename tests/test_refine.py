"""Boundary refinement: a known threshold located within tolerance in few cases, the same
tables from every backend, resume after SIGKILL in the middle of refinement, validation."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
import _cases  # noqa: E402

import clfstudy  # noqa: E402
from clfstudy.adequacy import tracking_outcome  # noqa: E402
from clfstudy.adequacy.common import DEFAULT_TOLERANCES, si_tolerances  # noqa: E402
from clfstudy.run.refine import TARGETS, max_cases_per_crossing  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import StudyError, load_study, parse_study  # noqa: E402

ROOT = HERE.parent
SUBPROCESS_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(HERE)])}
KNOWN_T_END = 10.0
"""Horizon of the known-answer study [s]: the simplified model stops tracking between 42 and
44 kN on the nominal case over it (a few milliseconds per run)."""
KNOWN_RANGE = (42000.0, 44000.0)
KNOWN_TOL = 5.0


def _tables(d: Path):
    runs, pairs, traj = _cases.tables(d)
    return runs, pairs, traj, pd.read_parquet(d / "boundary.parquet")


def _assert_same(a: Path, b: Path) -> None:
    for x, y in zip(_tables(a), _tables(b)):
        if x is None:
            assert y is None
        else:
            assert_frame_equal(x, y, check_exact=True)


def _tracks_simplified(thrust: float) -> bool:
    """The simplified model tracks (T1's class) on the nominal case at ``thrust``: straight
    from :func:`clfstudy.simulate`, not through a study."""
    run = clfstudy.simulate({"engine": {"thrust": thrust}, "simulation": {"t_end": KNOWN_T_END}},
                            model="simplified")
    tol = si_tolerances(DEFAULT_TOLERANCES)
    return tracking_outcome(run.columns, status=run.status, t_start=0.0, t_end=KNOWN_T_END,
                            tol_theta=tol["theta"], tol_pitch=tol["pitch"]) == "tracking"


def test_refinement_brackets_the_threshold_found_by_dense_bisection(tmp_path):
    lo, hi = KNOWN_RANGE
    assert not _tracks_simplified(lo) and _tracks_simplified(hi)
    a, b = lo, hi  # the threshold to 0.5 N, independently of the study machinery
    while b - a > 0.5:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if not _tracks_simplified(mid) else (a, mid)
    threshold = 0.5 * (a + b)
    text = (f"name: known\ngrid: {{engine.thrust: [{lo}, {hi}]}}\nsimulation: {{t_end: {KNOWN_T_END}}}\n"
            f"refine: {{target: tracking_simplified, axes: [engine.thrust], "
            f"tolerance: {{engine.thrust: {KNOWN_TOL}}}, max_cases: 200}}\n")
    study = parse_study(text)
    summary = run_study(study, tmp_path / "known", backend="serial")
    assert summary.exit_code == 0
    boundary = pd.read_parquet(tmp_path / "known" / "boundary.parquet")
    assert len(boundary) == 1
    row = boundary.iloc[0]
    assert row["axis"] == "engine.thrust" and row["axis_unit"] == "N"
    assert row["lo"] - 0.25 <= threshold <= row["hi"] + 0.25, (row["lo"], threshold, row["hi"])
    assert row["hi"] - row["lo"] <= KNOWN_TOL and row["converged"]
    assert not row["target_lo"] and row["target_hi"]
    runs = pd.read_parquet(tmp_path / "known" / "runs.parquet")
    n_refined = runs.loc[runs["refine_round"] > 0, "case_id"].nunique()
    assert n_refined <= math.log2((hi - lo) / KNOWN_TOL) + 1
    assert n_refined == max_cases_per_crossing(hi - lo, KNOWN_TOL)
    # each round holds one new case, numbered 1, 2, ...
    rounds = runs.drop_duplicates("case_id")["refine_round"].tolist()
    assert rounds == [0, 0] + list(range(1, n_refined + 1))


def _tracks(model: str, thrust: float) -> bool:
    run = clfstudy.simulate({"engine": {"thrust": thrust}, "simulation": {"t_end": KNOWN_T_END}},
                            model=model)
    tol = si_tolerances(DEFAULT_TOLERANCES)
    return tracking_outcome(run.columns, status=run.status, t_start=0.0, t_end=KNOWN_T_END,
                            tol_theta=tol["theta"], tol_pitch=tol["pitch"]) == "tracking"


def _transfer(thrust: float) -> str:
    return {(True, True): "both_track", (True, False): "unconservative", (False, True): "conservative",
            (False, False): "neither"}[(_tracks("simplified", thrust), _tracks("full", thrust))]


def _threshold(model: str, lo: float, hi: float) -> float:
    a, b = lo, hi
    while b - a > 0.5:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if _tracks(model, mid) == _tracks(model, lo) else (a, mid)
    return 0.5 * (a + b)


def test_refinement_on_the_transfer_class_brackets_each_models_threshold(tmp_path):
    """``target: transfer`` bisects where the class changes; boundary.parquet names the classes,
    checked against each model's own tracking threshold found by dense bisection here."""
    lo, hi = KNOWN_RANGE
    thresholds = sorted(_threshold(m, lo, hi) for m in ("simplified", "full")
                        if _tracks(m, lo) != _tracks(m, hi))
    assert thresholds  # the transfer class changes on this axis
    text = (f"name: known\ngrid: {{engine.thrust: [{lo}, {hi}]}}\nsimulation: {{t_end: {KNOWN_T_END}}}\n"
            f"refine: {{target: transfer, axes: [engine.thrust], "
            f"tolerance: {{engine.thrust: {KNOWN_TOL}}}, max_cases: 200}}\n")
    summary = run_study(parse_study(text), tmp_path / "cls", backend="serial")
    assert summary.exit_code == 0
    boundary = pd.read_parquet(tmp_path / "cls" / "boundary.parquet").sort_values("lo")
    assert len(boundary) == len(thresholds)
    for (_, row), edge_at in zip(boundary.iterrows(), thresholds):
        assert row["target"] == "transfer" and row["converged"]
        assert row["lo"] - 0.25 <= edge_at <= row["hi"] + 0.25
        assert (row["class_lo"], row["class_hi"]) == (_transfer(row["lo"]), _transfer(row["hi"]))
        assert row["class_lo"] != row["class_hi"]
        assert pd.isna(row["target_lo"]) and pd.isna(row["target_hi"])


@pytest.fixture(scope="module")
def edge(tmp_path_factory):
    d = tmp_path_factory.mktemp("edge")
    path = d / "edge.yaml"
    path.write_text(_cases.refine_study_yaml())
    return load_study(path)


@pytest.fixture(scope="module")
def edge_reference(edge, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "edge"
    run_study(edge, out, backend="serial", case_fn=_cases.threshold_case)
    return out


def test_every_crossing_of_a_known_boundary_is_located(edge_reference):
    boundary = pd.read_parquet(edge_reference / "boundary.parquet")
    assert sorted(boundary["aircraft.mass"]) == [9200.0, 9300.0, 9400.0]
    for _, row in boundary.iterrows():
        edge_at = _cases.threshold_thrust(row["aircraft.mass"])
        assert row["lo"] <= edge_at <= row["hi"] and row["width"] <= 10.0
        assert row["converged"] and not row["target_lo"] and row["target_hi"]
        assert pd.isna(row["engine.thrust"])  # the axis itself is given by lo and hi
    runs = pd.read_parquet(edge_reference / "runs.parquet")
    # 1000 N brackets to 10 N: 7 bisections per crossing
    assert runs.loc[runs["refine_round"] > 0, "case_id"].nunique() == 3 * 7
    assert runs["refine_round"].max() == 7


def test_refinement_on_dask_starts_one_cluster_and_equals_serial(tmp_path, monkeypatch):
    """Every round of boundary refinement runs on the one local cluster of the study (3 rounds,
    1000 N to 125 N), and the tables are those of the serial run."""
    import distributed

    started = []
    real = distributed.LocalCluster

    def counting_cluster(*args, **kwargs):
        started.append(kwargs.get("n_workers"))
        return real(*args, **kwargs)

    monkeypatch.setattr(distributed, "LocalCluster", counting_cluster)
    study = parse_study(_cases.refine_study_yaml(tolerance=125.0))
    ref = tmp_path / "serial"
    run_study(study, ref, backend="serial", case_fn=_cases.threshold_case)
    run_study(study, tmp_path / "dask", backend="dask", jobs=2, case_fn=_cases.threshold_case)
    assert pd.read_parquet(ref / "runs.parquet")["refine_round"].max() == 3
    assert started == [2]
    _assert_same(ref, tmp_path / "dask")


def test_the_budget_stops_refinement(tmp_path):
    study = parse_study(_cases.refine_study_yaml(max_cases=5))
    run_study(study, tmp_path / "b", backend="serial", case_fn=_cases.threshold_case)
    runs = pd.read_parquet(tmp_path / "b" / "runs.parquet")
    assert runs.loc[runs["refine_round"] > 0, "case_id"].nunique() == 5
    boundary = pd.read_parquet(tmp_path / "b" / "boundary.parquet")
    assert len(boundary) == 3 and not boundary["converged"].all()


@pytest.mark.parametrize("after_parts", [11, 16])
def test_sigkill_in_the_middle_of_refinement_then_resume(edge, edge_reference, tmp_path, after_parts):
    """Killed inside round 1 (after 11 runs parts: the 9 grid cases and 2 of round 1's 3) or
    in a later round, then run again: the tables of the uninterrupted run."""
    out = tmp_path / "edge"
    code = ("import _cases; from clfstudy.study import load_study; from clfstudy.run.runner import "
            f"run_study; run_study(load_study({str(edge.path)!r}), {str(out)!r}, backend='loky', "
            "jobs=2, batch_size=1, case_fn=_cases.slow_threshold_case)")
    proc = subprocess.Popen([sys.executable, "-c", code], env={**SUBPROCESS_ENV,
                            _cases.SLEEP_ENV: "0.03"}, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "parts").glob("runs-*.parquet"))) < after_parts:
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        n_done = len(list((out / "parts").glob("runs-*.parquet")))
        assert after_parts <= n_done < 9 + 21
        assert not (out / "runs.parquet").exists()
        summary = run_study(edge, out, backend="loky", jobs=2, batch_size=1,
                            case_fn=_cases.threshold_case)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert summary.n_skipped >= after_parts - 2  # (a part in flight may be the last one)
    assert summary.n_cases == 9 + 21
    _assert_same(edge_reference, out)


def test_a_completed_refined_study_is_a_no_op(edge, edge_reference):
    before = (edge_reference / "runs.parquet").stat().st_mtime_ns
    again = run_study(edge, edge_reference, backend="serial", case_fn=_cases.threshold_case)
    assert again.n_skipped == again.n_cases == 30
    assert (edge_reference / "runs.parquet").stat().st_mtime_ns == before


@pytest.mark.parametrize("refine, match", [
    ("{target: trackin_full, axes: [engine.thrust], tolerance: {engine.thrust: 2}, max_cases: 10}",
     r"refine\.target.*unknown target 'trackin_full'; did you mean 'tracking_full'"),
    ("{target: adequate, axes: [engine.thrus], tolerance: {engine.thrust: 2}, max_cases: 10}",
     r"refine\.axes\[0\].*not a numeric axis of the grid; did you mean 'engine.thrust'"),
    ("{target: adequate, axes: [atmosphere.rho_scale], tolerance: {atmosphere.rho_scale: 2}, "
     "max_cases: 10}", r"refine\.axes\[0\].*aircraft\.mass, engine\.thrust"),
    ("{target: adequate, axes: [engine.thrust], tolerance: {engine.thrust: 0}, max_cases: 10}",
     r"refine\.tolerance\.engine\.thrust.*positive bracket width"),
    ("{target: adequate, axes: [engine.thrust], tolerance: {aircraft.mass: 1}, max_cases: 10}",
     r"refine\.tolerance\.aircraft\.mass.*unknown axis"),
    ("{target: adequate, axes: [engine.thrust], tolerance: {engine.thrust: 1}, max_cases: 0}",
     r"refine\.max_cases.*positive whole number"),
    ("{target: adequate, axes: [engine.thrust], tolerance: {engine.thrust: 1}, max_case: 9}",
     r"refine\.max_case.*did you mean 'max_cases'"),
])
def test_bad_refine_blocks_are_refused_with_the_yaml_path(refine, match):
    text = _cases.study_yaml("bad", t_end=1.0) + f"refine: {refine}\n"
    with pytest.raises(StudyError, match=match):
        parse_study(text)


def test_a_target_needs_its_models():
    text = _cases.study_yaml("bad", models=["full"], t_end=1.0) + (
        "refine: {target: tracking_simplified, axes: [engine.thrust], "
        "tolerance: {engine.thrust: 1}, max_cases: 9}\n")
    with pytest.raises(StudyError, match=r"needs the model\(s\) simplified"):
        parse_study(text)


def test_the_targets_are_documented():
    text = (ROOT / "docs" / "study-file.md").read_text()
    for name in TARGETS:
        assert f"`{name}`" in text


def test_the_report_draws_the_crossings(edge_reference):
    from clfstudy.report import make_context
    from clfstudy.report.refinement import fig_boundary_axes, fig_boundary_map, fig_sensitivity

    ctx = make_context(clfstudy.load(edge_reference))
    boundary = pd.read_parquet(edge_reference / "boundary.parquet")
    fig = fig_boundary_map(ctx)
    (ax,) = fig.axes
    crosses = [ln for ln in ax.lines if ln.get_marker() == "x" and len(ln.get_xdata()) == 1]
    assert sorted(round(ln.get_xdata()[0], 6) for ln in crosses) == \
        sorted(round(v, 6) for v in 0.5 * (boundary["lo"] + boundary["hi"]))
    assert len(fig_boundary_axes(ctx).axes) == 1
    assert fig_sensitivity(ctx) is None  # no sensitivity block
    # the points the outcome map overlays: at (midpoint, the line's mass)
    from clfstudy.report.refinement import crossing_points

    xs, ys = crossing_points(ctx, "adequate", "engine.thrust", "aircraft.mass")
    assert sorted(zip(xs, ys)) == sorted(zip(0.5 * (boundary["lo"] + boundary["hi"]), boundary["aircraft.mass"]))
    assert len(crossing_points(ctx, "tracking_full", "engine.thrust", "aircraft.mass")[0]) == 0


def test_a_sensitivity_study_writes_its_indices_and_figure(tmp_path):
    from clfstudy.report import make_context
    from clfstudy.report.refinement import fig_boundary_map, fig_sensitivity

    text = ("name: sens\nsample: {method: sobol, n: 8, seed: 3, ranges: {aircraft.mass: [9200, 9400], "
            "engine.thrust: [44000, 46000]}}\nsimulation: {t_end: 1.0, dt_out: 0.05}\n"
            "sensitivity: {outputs: [B1]}\n")
    study = parse_study(text)
    run_study(study, tmp_path / "s", backend="serial", case_fn=_cases.fake_case)
    table = pd.read_parquet(tmp_path / "s" / "sensitivity.parquet")
    assert list(table["input"]) == ["aircraft.mass", "engine.thrust"] and (table["n_rows"] == 32).all()
    ctx = make_context(clfstudy.load(tmp_path / "s"))
    assert len(fig_sensitivity(ctx).axes) == 1 and fig_boundary_map(ctx) is None


def test_validate_names_the_refinement():
    from click.testing import CliRunner

    from clfstudy.cli import main

    got = CliRunner().invoke(main, ["validate", str(ROOT / "studies" / "boundary.yaml")])
    assert got.exit_code == 0, got.output
    assert ("refine: tracking_simplified, tracking_full along engine.thrust to 5, aircraft.mass to 1; "
            "then up to 2000 refinement cases") in got.output


def _belief_tracks(mass: float) -> bool:
    """S tracks over one period when the controller believes ``mass`` (the plant nominal)."""
    run = clfstudy.simulate({"controller": {"aircraft": {"mass": mass}}}, model="simplified")
    tol = si_tolerances(DEFAULT_TOLERANCES)
    return tracking_outcome(run.columns, status=run.status, t_start=0.0, t_end=31.4,
                            tol_theta=tol["theta"], tol_pitch=tol["pitch"]) == "tracking"


def test_refinement_along_a_nested_belief_axis(tmp_path):
    lo, hi = 9300.0, 9400.0
    assert _belief_tracks(lo) and not _belief_tracks(hi)
    a, b = lo, hi  # the belief limit to 0.25 kg, straight from simulate
    while b - a > 0.25:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if _belief_tracks(mid) else (a, mid)
    limit = 0.5 * (a + b)
    text = (f"name: belief\ngrid: {{controller.aircraft.mass: [{lo}, {hi}]}}\n"
            "refine: {target: tracking_simplified, axes: [controller.aircraft.mass], "
            "tolerance: {controller.aircraft.mass: 1.0}, max_cases: 50}\n")
    summary = run_study(parse_study(text), tmp_path / "belief", backend="serial")
    assert summary.exit_code == 0
    boundary = pd.read_parquet(tmp_path / "belief" / "boundary.parquet")
    assert len(boundary) == 1
    row = boundary.iloc[0]
    assert row["axis"] == "controller.aircraft.mass" and row["axis_unit"] == "kg"
    assert row["converged"] and row["hi"] - row["lo"] <= 1.0
    assert row["lo"] - 0.25 <= limit <= row["hi"] + 0.25, (row["lo"], limit, row["hi"])
    assert row["target_lo"] and not row["target_hi"]
    runs = pd.read_parquet(tmp_path / "belief" / "runs.parquet")
    assert runs["refine_round"].max() == max_cases_per_crossing(hi - lo, 1.0)
