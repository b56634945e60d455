"""The report: files and pages from real results, degenerate studies, the case roles."""
from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pypdf
import pytest

import _cases
from clfstudy import report, store
from clfstudy.report import FIGURES, ROLES, build_report, find_axes, select_cases
from clfstudy.report.context import nominal_case
from clfstudy.run.runner import run_study
from clfstudy.study import load_study, study_from_mapping
from clfstudy.trajectory import MODELS

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"
SHORT = {"t_end": 5.0, "dt_out": 0.05}
# A thrust drop to 1 kN at 2 s: both models leave the envelope (|alpha| > 90 deg) near 11 s.
DROP = [[0, 45200], [2.0, 1000]]


def _run(study, out: Path) -> Path:
    run_study(study, out, jobs=1, backend="serial")
    return out


def pdf_pages(path: Path) -> int:
    """Pages of a PDF (read by pypdf)."""
    return len(pypdf.PdfReader(path).pages)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    return struct.unpack(">II", data[16:24])


def expected_names(results_dir: Path, *, applicable: set[str]) -> list[str]:
    """Registry names in order: ``applicable`` plus the case pages of the roles that exist."""
    res = store.load(results_dir)
    roles = select_cases(res.runs, res.pairs)
    return [n for n in FIGURES
            if n in applicable or (n.startswith("case_") and n[len("case_"):] in roles)]


@pytest.fixture(scope="module")
def quick(quick_5s, tmp_path_factory):
    """studies/quick.yaml on a 5 s horizon: 4 cases, both models, all completed (a copy of the
    session's run: the tests draw into it)."""
    return _cases.copy_results(quick_5s, tmp_path_factory.mktemp("report"))


@pytest.fixture(scope="module")
def failing(tmp_path_factory):
    """Two cases, one of which departs in both models."""
    study = study_from_mapping({"name": "failing", "grid": {"engine.schedule": [DROP, [[0, 45200]]]},
                                "simulation": {"t_end": 12.0, "dt_out": 0.05}})
    return _run(study, tmp_path_factory.mktemp("report") / "failing")


# ---------------------------------------------------------------- whole reports
def test_quick_report_files_pages_and_names(quick):
    out = quick / "report"
    out.mkdir()
    stale = out / "case_first_failed.png"  # from an earlier build; no case of quick fails
    stale.write_bytes(b"old")
    mine = out / "notes.txt"
    mine.write_text("keep me")

    paths = build_report(quick, strict=True)
    pdf, pngs = paths[0], [p for p in paths if p.suffix == ".png"]
    assert pdf == out / "report.pdf" and paths[-1] == out / "index.html"
    names = [p.stem for p in pngs]
    assert names == expected_names(quick, applicable={
        "summary", "verdict_map", "adequacy_map", "outcome_map", "overlay_1", "overlay_2",
        "distributions", "topology", "linear_analysis", "answer_along_1", "answer_along_2", "along_axis_1",
        "along_axis_2", "provenance"})
    assert "case_nominal" in names
    assert pdf_pages(pdf) == len(pngs)
    for png in pngs:
        assert png.parent == out
        width, height = png_size(png)
        assert width >= 900 and height >= 400, (png.name, width, height)
        assert png.stat().st_size > 20_000, png.name  # drawn, not blank
    assert not stale.exists()  # a registry figure not drawn this time is removed
    assert mine.read_text() == "keep me"  # anything else is left alone
    hidden = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert hidden == [report.build.KEY_FILE], "temp files left behind"


def test_axes_option(quick):
    ctx = report.make_context(store.load(quick), axes=["engine.thrust", "aircraft.CY_dm"])
    assert ctx.plot_axes == ("engine.thrust", "aircraft.CY_dm")
    fig = report.maps.fig_adequacy_map(ctx)
    assert fig.axes[0].get_xlabel() == "engine.thrust [N]"
    assert report.make_context(store.load(quick)).plot_axes == ("aircraft.CY_dm", "engine.thrust")
    with pytest.raises(ValueError, match=r"'nope' is not an axis of the study; expected some of "
                                         r"\['aircraft.CY_dm', 'engine.thrust'\]"):
        build_report(quick, axes=["nope"])
    with pytest.raises(ValueError, match="formats: 'tiff' given"):
        build_report(quick, formats=("tiff",))


def test_one_case_study(tmp_path):
    out = _run(study_from_mapping({"name": "one", "simulation": {"t_end": 3.0, "dt_out": 0.05}}),
               tmp_path / "one")
    paths = build_report(out, strict=True)
    names = [p.stem for p in paths if p.suffix == ".png"]
    # No axis: no maps; the single case is the nominal one.
    assert "adequacy_map" not in names and "outcome_map" not in names
    assert names[0] == "summary" and names[-1] == "provenance" and "case_nominal" in names
    assert pdf_pages(paths[0]) == len(names)


def test_failed_case_page(failing):
    res = store.load(failing)
    roles = select_cases(res.runs, res.pairs)
    bad = res.runs.loc[res.runs["status"] != "completed", "case_id"].iloc[0]
    assert roles["first_departed"] == bad and "first_failed" not in roles  # departed is not failed
    # The constant 45200 N schedule is the nominal thrust: that case is the nominal one.
    assert roles["nominal"] != bad
    paths = build_report(failing, formats=("png",), strict=True)
    assert "case_first_departed" in [p.stem for p in paths]


def test_all_runs_failed_and_single_model(tmp_path):
    failed = _run(study_from_mapping({"name": "down", "base": {"engine": {"schedule": DROP}},
                                      "simulation": {"t_end": 12.0, "dt_out": 0.05}}),
                  tmp_path / "down")
    assert set(store.load(failed).runs["status"]) == {"departed"}
    names = [p.stem for p in build_report(failed, formats=("png",), strict=True)]
    assert {"summary", "case_nominal", "case_first_departed", "provenance"} <= set(names)

    single = _run(study_from_mapping({"name": "single", "models": ["full"],
                                      "grid": {"aircraft.mass": [9207, 9300]},
                                      "simulation": {"t_end": 3.0, "dt_out": 0.05}}),
                  tmp_path / "single")
    assert store.load(single).pairs is None
    names = [p.stem for p in build_report(single, formats=("png",), strict=True)]
    assert names == ["summary", "outcome_map", "case_nominal", "overlay_1", "linear_analysis", "provenance"]


def test_along_axis_flags_checks_that_did_not_discriminate(quick):
    ctx = report.make_context(store.load(quick))
    quiet = report.format.non_discriminating(ctx.pairs)
    checks = ("B1", "B2", "B3", "B4", "B5", "T1", "T2", "T3", "T4", "T5")
    assert quiet == [c for c in checks if ctx.pairs[f"{c}_pass"].all()]
    assert quiet, "quick on 5 s: some check passes in every pair"
    fig = report.along.fig_along_axis(ctx, index=0)
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert len(labels) == 11  # ten checks and the internal channel
    for check in checks:
        label = next(lab for lab in labels if lab.startswith(check + ":"))
        assert ("did not discriminate here" in label) == (check in quiet), label
    assert fig.axes[0].get_xlabel() == "aircraft.CY_dm [1/rad]"
    # the spectra drawn are A_cl's, six eigenvalues per compared time
    assert fig.axes[-1].get_ylabel() == "Re λ of A_cl [1/s]"
    lines = [line for line in fig.axes[-1].get_lines() if line.get_marker() == "."]
    assert len(lines) == 6
    assert report.along.fig_along_axis(ctx, index=2) is None  # quick has two numeric axes


def test_report_without_adequacy_has_no_adequacy_pages(tmp_path):
    study = study_from_mapping({"name": "off", "grid": {"aircraft.CY_dm": [0.0, 0.3]},
                                "adequacy": {"enabled": False},
                                "simulation": {"t_end": 3.0, "dt_out": 0.05}})
    out = _run(study, tmp_path / "off")
    assert store.load(out).pairs is None
    assert not (out / "pairs.parquet").exists()
    again = run_study(study, out, jobs=1, backend="serial")  # complete: a no-op
    assert again.n_skipped == len(study.cases) and not (out / "pairs.parquet").exists()
    names = [p.stem for p in build_report(out, formats=("png",), strict=True)]
    assert names == ["summary", "outcome_map", "case_nominal", "overlay_1", "linear_analysis", "provenance"]


# ---------------------------------------------------------------- the case roles
def _tables():
    """Five cases in order; mass varies; runs of both models; hand-set metrics."""
    ids = ["c0", "c1", "c2", "c3", "c4"]
    mass = [9207.0, 9300.0, 9393.0, 9300.0, 9500.0]
    thrust = [45200.0, 45200.0, 45200.0, 45652.0, 45200.0]
    status_full = ["error", "completed", "completed", "departed", "completed"]
    runs = pd.DataFrame([{"case_id": c, "model": m, "aircraft.mass": ms, "engine.thrust": th,
                          "status": sf if m == "full" else "completed"}
                         for c, ms, th, sf in zip(ids, mass, thrust, status_full)
                         for m in ("simplified", "full")])
    pairs = pd.DataFrame({"case_id": ids, "aircraft.mass": mass, "engine.thrust": thrust,
                          "status_simplified": ["completed"] * 5, "status_full": status_full,
                          "verdict": ["failed_run", "unconservative", "unconservative", "unconservative",
                                      "conservative"],
                          "track_error_full": [np.nan, 2.0, 5.0, np.nan, 0.3],
                          "track_error_simplified": [0.2, 0.5, 0.6, 0.4, 1.7],
                          "B1": [0.4, 0.9, 3.0, 50.0, np.nan]})
    return runs, pairs


def test_select_cases_roles():
    runs, pairs = _tables()
    roles = select_cases(runs, pairs)
    assert list(roles) == list(ROLES)
    assert roles["nominal"] == "c1"                  # mass 9300, thrust 45200: all nominal
    assert roles["worst_unconservative"] == "c2"     # F's track error 5.0 > 2.0 (c3's NaN ranks last)
    assert roles["worst_conservative"] == "c4"
    assert roles["first_departed"] == "c3"
    assert roles["first_failed"] == "c0"             # failed means solver_failed or error only


def test_select_cases_edge_cases():
    runs, pairs = _tables()
    # A NaN track error ranks below every number; ties go to the first case.
    pairs.loc[:, "track_error_full"] = [np.nan, np.nan, np.nan, 1.0, np.nan]
    assert select_cases(runs, pairs)["worst_unconservative"] == "c3"
    pairs.loc[:, "track_error_full"] = np.nan
    assert select_cases(runs, pairs)["worst_unconservative"] == "c1"
    # No pairs (a single-model study): the roles that need them are absent.
    roles = select_cases(runs[runs["model"] == "full"], None)
    assert roles == {"nominal": "c1", "first_departed": "c3", "first_failed": "c0"}
    # Nothing fails, nothing is unconservative or conservative: those pages are absent.
    ok_runs = runs.assign(status="completed")
    ok_pairs = pairs.assign(verdict="transfers", status_full="completed")
    roles = select_cases(ok_runs, ok_pairs)
    assert roles == {"nominal": "c1"}


def test_nominal_case_fallback_and_schedule():
    cases = pd.DataFrame({"case_id": ["a", "b"], "aircraft.mass": [9000.0, 9100.0]})
    assert nominal_case(cases) == ("a", False)  # no nominal value: the first case
    cases = pd.DataFrame({"case_id": ["a", "b"],
                          "engine.schedule": ["[[0.0, 45200.0], [2.0, 1000.0]]", "[[0.0, 45200.0]]"]})
    assert nominal_case(cases) == ("b", True)  # a constant schedule at the nominal thrust
    one = pd.DataFrame({"case_id": ["only"], "aircraft.mass": [9999.0]})
    assert nominal_case(one) == ("only", True)  # nothing varies


# ---------------------------------------------------------------- axes
def test_find_axes_from_study_names_and_from_data():
    cases = pd.DataFrame({
        "case_id": [f"c{i}" for i in range(6)],
        "aircraft.mass": [9207.0, 9300.0, 9393.0] * 2,
        "engine.thrust": [44748.0, 45200.0, 45652.0] * 2,   # zipped with the mass
        "gains.a1": [-1.0] * 3 + [-2.0] * 3,                # a whole-group axis
        "gains.a2": [-2.0] * 3 + [-4.0] * 3,
        "gains.a3": [-4.0] * 6,
        "atmosphere.rho_scale": [1.0] * 6,
    })
    named = find_axes(cases, ["zip(aircraft.mass, engine.thrust)", "gains"])
    assert list(named) == ["zip(aircraft.mass, engine.thrust)", "gains"]
    assert named["gains"].columns == ("gains.a1", "gains.a2", "gains.a3")
    assert named["gains"].labels == ("a1 -1, a2 -2", "a1 -2, a2 -4")  # case order, varying keys
    assert named["zip(aircraft.mass, engine.thrust)"].labels[0] == "9207, 44748"
    found = find_axes(cases)
    assert {n: a.columns for n, a in found.items()} == {
        "zip(aircraft.mass, engine.thrust)": ("aircraft.mass", "engine.thrust"),
        "gains": ("gains.a1", "gains.a2"),
    }
    assert find_axes(cases.iloc[:1]) == {}


def test_numeric_axis_sorted_and_continuous():
    cases = pd.DataFrame({"case_id": [f"c{i}" for i in range(40)],
                          "aircraft.mass": np.linspace(9400.0, 9200.0, 40)})
    axis = find_axes(cases)["aircraft.mass"]
    assert axis.keys[0] == 9200.0 and axis.continuous
    assert axis.title == "aircraft.mass [kg]"
    assert report.MODEL_COLORS == {"simplified": "C0", "full": "C1"}


# ---------------------------------------------------------------- what the store records for readers
def test_the_store_records_axes_tolerances_channels_and_outcomes(quick, failing, monkeypatch):
    import clfstudy.study as study_mod
    from clfstudy.run.pipeline import OUTCOMES
    from clfstudy.report.context import make_context

    study = load_study(QUICK, overrides={"simulation": SHORT})
    res = store.load(quick)
    m = res.manifest
    assert m["axes"] == list(study.axes) and m["channels"] == list(study.channels)
    assert m["tolerances"] == study.tolerances and m["adequacy"] is True
    # the stored outcome of each run is the one its pair mirrors
    runs = res.runs.astype({"outcome": object, "case_id": object, "model": object})
    assert set(runs["outcome"]) <= set(OUTCOMES)
    mirrored = {(cid, model): v for model in MODELS for cid, v in
                zip(res.pairs["case_id"].astype(object), res.pairs[f"outcome_{model}"].astype(object))}
    assert [mirrored[(c, mo)] for c, mo in zip(runs["case_id"], runs["model"])] == list(runs["outcome"])
    failed = store.load(failing).runs
    stopped = failed.loc[failed["status"].astype(object) != "completed"]
    assert set(stopped["outcome"].astype(object)) <= {"departed", "failed"} and len(stopped)
    assert all((o == "departed") == (s == "departed") for o, s in
               zip(stopped["outcome"].astype(object), stopped["status"].astype(object)))
    # the report takes the study from the manifest: study.yaml is not parsed again
    expected = make_context(res, study=study)

    def no_parse(*args, **kwargs):
        raise AssertionError("study.yaml parsed again")

    monkeypatch.setattr(study_mod, "parse_study", no_parse)
    ctx = make_context(res)
    assert list(ctx.axes) == list(expected.axes) and ctx.plot_axes == expected.plot_axes
    assert ctx.tolerances == expected.tolerances and ctx.channels == expected.channels
    assert ctx.name == expected.name and ctx.description == expected.description
