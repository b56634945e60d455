"""The notebook API: short reprs, rich displays, units on RunResult frames, to_xarray (plot_case and
diff on real results: test_diff.py)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import _cases

import clfstudy
from clfstudy.sim.aircraft import resolve
from clfstudy.run.runner import run_study
from clfstudy.shortrepr import REPR_CHARS
from clfstudy.study import load_study

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"simulation": {"t_end": 2.0, "dt_out": 0.1}}


@pytest.fixture(scope="module")
def fake_results(tmp_path_factory):
    """A 3 x 2 grid (mass x thrust) run with the fake case function."""
    root = tmp_path_factory.mktemp("fake")
    study = load_study(_cases.write_study(root))
    summary = run_study(study, root / "out", backend="serial", case_fn=_cases.fake_case)
    return study, summary, root / "out"


def test_reprs_of_public_objects_are_short(fake_results):
    study, summary, out = fake_results
    robust = load_study(ROOT / "studies" / "robust.yaml")  # 324 cases: its full repr is ~1 MB
    run = clfstudy.simulate(SHORT, "full")
    results = clfstudy.load(out)
    objects = {"Study": robust, "Case": robust.cases[-1], "StudySummary": summary,
               "Results": results, "RunResult": run, "RhsArguments": clfstudy.rhs_arguments(SHORT),
               "StudyDiff": clfstudy.diff(out, out), "CaseOutcome": clfstudy.run_pair(SHORT),
               "Linearization": clfstudy.linearize(SHORT, "full", 1.0),
               "LoopMargins": clfstudy.loop_margins(SHORT, "full", 1.0, "dm")}
    for name, obj in objects.items():
        text = repr(obj)
        assert 0 < len(text) <= REPR_CHARS, (name, len(text))
        assert text.startswith(f"<{name}"), text[:80]
    # a resolved case (the dataclass's own repr), with the controller's beliefs: the longest shipped
    beliefs = load_study(ROOT / "studies" / "beliefs_mass.yaml").cases[-1]
    assert len(repr(resolve(beliefs.tree))) <= REPR_CHARS
    assert "324 cases x 2 models" in repr(robust)
    assert f"{robust.cases[-1].case_id}" in repr(robust.cases[-1])
    # every object the public functions return is covered, or is numpy's own (arrays)
    returned = {"simulate": "RunResult", "load_study": "Study", "run_study": "StudySummary",
                "load": "StudyResults", "diff": "StudyDiff", "rhs_arguments": "RhsArguments",
                "run_pair": "CaseOutcome", "linearize": "Linearization", "loop_margins": "LoopMargins"}
    for fn in clfstudy.__all__[1:]:
        annotation = str(clfstudy.__dict__[fn].__annotations__.get("return", ""))
        assert fn in returned or "ndarray" in annotation or fn == "compiled_rhs" or \
            "tuple" in annotation, (fn, annotation)


def test_html_of_results_and_run(fake_results):
    _, _, out = fake_results
    results = clfstudy.load(out)
    page = results._repr_html_()
    assert "quick" in page and "completed 10, departed 2" in page
    verdicts = results.verdicts()  # the verdict classes, worst first, the empty ones left out
    expected = results.pairs["verdict"].value_counts().to_dict()
    assert verdicts == expected and list(verdicts)[0] == "unconservative" and verdicts["unconservative"] == 2
    assert "verdicts: unconservative 2" in repr(results)
    assert all(f"{k} {v}" in page for k, v in verdicts.items())
    run = clfstudy.simulate(SHORT, "full")
    html = run._repr_html_()
    assert "<table>" in html and "completed" in html and f"{run.t_final:g}" in html


def test_run_result_frame_has_the_units_of_the_stored_tables(fake_results):
    _, _, out = fake_results
    run = clfstudy.simulate(SHORT, "full")
    frame = run.to_pandas()
    stored = clfstudy.load(out).trajectories(columns=list(frame.columns))
    assert frame.attrs["units"] == {c: stored.attrs["units"][c] for c in frame.columns}
    assert frame.attrs["units"]["theta"] == "rad" and frame.attrs["units"]["t"] == "s"


def test_to_xarray_places_every_case_on_its_grid_point(fake_results):
    _, _, out = fake_results
    results = clfstudy.load(out)
    ds = results.to_xarray(columns=["theta", "dm_limited"])
    assert ds["theta"].dims == ("aircraft.mass", "engine.thrust", "model", "t")
    assert ds["theta"].shape == (3, 2, 2, 41)
    assert ds["aircraft.mass"].values.tolist() == [9200.0, 9300.0, 9400.0]
    assert ds["theta"].attrs["units"] == "rad" and ds["t"].attrs["units"] == "s"
    runs = results.runs
    for cid in results.case_ids():
        row = runs[runs["case_id"] == cid].iloc[0]
        point = {"aircraft.mass": row["aircraft.mass"], "engine.thrust": row["engine.thrust"]}
        assert ds["case_id"].sel(point).item() == cid
        for model in ("simplified", "full"):
            traj = results.trajectories(case_id=cid, model=model)
            np.testing.assert_array_equal(ds["theta"].sel(point).sel(model=model).values,
                                          traj["theta"].to_numpy())


def test_to_xarray_without_xarray_says_how_to_install(fake_results, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"pip install 'clfstudy\[xarray\]'"):
        clfstudy.load(fake_results[2]).to_xarray()
