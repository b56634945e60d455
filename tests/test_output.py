"""What a study stores (``output: {trajectories: all | none, every: K}``) and the samples it did not store, computed again bit for bit."""
from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from pandas.testing import assert_frame_equal

from clfstudy.casework import rerun_case, show_case
from clfstudy.cli import main
from clfstudy.report import make_context
from clfstudy.run.runner import run_study
from clfstudy import load  # the entry point: it hands the store the recomputation
from clfstudy.store import ResultsError
from clfstudy.run.recompute import RecomputeRefused
from clfstudy.study import OutputSpec, StudyError, output_bytes, parse_study
from clfstudy.study.output_block import kept_samples
from clfstudy.studyschema import study_schema
from clfstudy.trajectory import TRAJECTORY_COLUMNS

# two cases in still air (dop853), two in turbulence (dp5, the wind columns hold values)
STUDY = """name: out
grid: {aircraft.mass: [9207, 9393], atmosphere.turbulence.intensity: [none, light]}
simulation: {t_end: 4.0, dt_out: 0.05}
"""
EVERY = 7


def _study(output: str = ""):
    return parse_study(STUDY + output)


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """kind -> results directory of the same study with output all, none and every: 7."""
    root = tmp_path_factory.mktemp("output")
    out = {}
    for kind, block in (("all", ""), ("none", "output: {trajectories: none}\n"),
                        ("every", f"output: {{trajectories: all, every: {EVERY}}}\n")):
        summary = run_study(_study(block), root / kind, backend="serial")
        assert summary.exit_code == 0
        out[kind] = root / kind
    return out


# ---------------------------------------------------------------- the block
@pytest.mark.parametrize("block, where, match", [
    ("output: {trajectories: nne}", "output.trajectories", "did you mean 'none'"),
    ("output: {trajectories: 3}", "output.trajectories", "expected one of all, none"),
    ("output: {every: 0}", "output.every", "positive whole number"),
    ("output: {every: 2.5}", "output.every", "positive whole number"),
    ("output: {every: true}", "output.every", "positive whole number"),
    ("output: {trajectories: none, every: 3}", "output.every", "stores none"),
    ("output: {evry: 2}", "output.evry", "did you mean 'every'"),
    ("output: all", "output", "expected a mapping"),
])
def test_a_bad_output_block_is_refused_naming_its_path(block, where, match):
    with pytest.raises(StudyError, match=rf"{where} \(line 4\): .*{match}"):
        _study(block + "\n")


def test_output_changes_neither_the_case_ids_nor_the_study_hash():
    plain = _study()
    for block in ("output: {trajectories: none}\n", "output: {every: 5}\n"):
        other = _study(block)
        assert [c.case_id for c in other.cases] == [c.case_id for c in plain.cases]
        assert other.study_hash == plain.study_hash
    assert plain.output == OutputSpec("all", 1)
    assert _study("output: {trajectories: none}\n").output == OutputSpec("none", 1)


def test_output_is_also_an_override(tmp_path):
    from clfstudy.study import load_study

    path = tmp_path / "s.yaml"
    path.write_text(STUDY)
    study = load_study(path, overrides={"output": {"trajectories": "none"}})
    assert study.output == OutputSpec("none", 1)
    with pytest.raises(StudyError, match=r"output \(from overrides\), at every: .*positive whole number"):
        load_study(path, overrides={"output": {"every": -1}})


@pytest.mark.parametrize("n, every", [(1, 1), (2, 5), (81, 1), (81, 7), (81, 8), (81, 80), (81, 200)])
def test_kept_samples_are_every_kth_with_the_first_and_the_last(n, every):
    kept = kept_samples(n, every)
    assert kept[0] == 0 and kept[-1] == n - 1
    assert np.all(np.diff(kept) > 0)
    inner = kept[:-1] if (n - 1) % every else kept
    assert np.array_equal(inner, np.arange(0, n, every)[:len(inner)])
    assert len(kept) == -(-(n - 1) // every) + 1 if n > 1 else len(kept) == 1


def test_the_size_estimate_follows_the_output():
    study = _study()
    full = output_bytes(study.cases, study.models)
    n = 81  # samples per run: 4.0 / 0.05 + 1
    assert output_bytes(study.cases, study.models, output=OutputSpec("all", EVERY)) == \
        full * len(kept_samples(n, EVERY)) // n
    assert output_bytes(study.cases, study.models, output=OutputSpec("none", 1)) == 0


def test_the_json_schema_knows_output():
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(study_schema())
    assert validator.is_valid({"name": "a", "output": {"trajectories": "none"}})
    assert validator.is_valid({"name": "a", "output": {"every": 10}})
    assert not validator.is_valid({"name": "a", "output": {"trajectories": "some"}})
    assert not validator.is_valid({"name": "a", "output": {"every": 0}})
    assert not validator.is_valid({"name": "a", "output": {"evry": 2}})


# ---------------------------------------------------------------- what is stored
def test_none_stores_no_samples_and_the_same_runs_and_pairs(stored):
    a, n = load(stored["all"]), load(stored["none"])
    assert not list((stored["none"]).rglob("part-*.parquet"))
    assert n.manifest["output"] == {"trajectories": "none", "every": 1}
    assert a.manifest["output"] == {"trajectories": "all", "every": 1}
    drop = ["wall_s"]
    assert_frame_equal(a.runs.drop(columns=drop), n.runs.drop(columns=drop), check_exact=True)
    assert_frame_equal(a.pairs, n.pairs, check_exact=True)
    assert set(a.runs["method"]) == {"dop853", "dp5"}


def test_none_recomputes_bit_for_bit_what_all_stored(stored):
    a, n = load(stored["all"]), load(stored["none"])
    for case_id in a.case_ids():
        assert_frame_equal(n.trajectories(case_id=case_id), a.trajectories(case_id=case_id),
                           check_exact=True)
    ids = a.case_ids()[1:3]
    assert_frame_equal(n.trajectories(case_id=ids, model="full", columns=["t", "theta", "u_g"]),
                       a.trajectories(case_id=ids, model="full", columns=["t", "theta", "u_g"]),
                       check_exact=True)


def test_every_k_stores_the_all_frame_sliced(stored):
    a, e = load(stored["all"]), load(stored["every"])
    for case_id in a.case_ids():
        full = a.trajectories(case_id=case_id)
        parts = []
        for _, run in full.groupby("model", sort=False):
            parts.append(run.iloc[kept_samples(len(run), EVERY)])
        expected = pd.concat(parts).reset_index(drop=True)
        expected.attrs = full.attrs
        assert_frame_equal(e.trajectories(case_id=case_id), expected, check_exact=True)
    assert len(e.trajectories()) == sum(len(kept_samples(81, EVERY)) for _ in range(8))


def test_reading_every_trajectory_of_a_none_study_is_empty_and_says_why(stored):
    with pytest.warns(UserWarning, match=r"stores no trajectories.*case_id="):
        frame = load(stored["none"]).trajectories()
    assert len(frame) == 0
    assert list(frame.columns) == ["case_id", "model", *TRAJECTORY_COLUMNS]
    assert "computed again" in frame.attrs["note"]
    assert frame.attrs["units"]["theta"] == "rad"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a stored study says nothing
        assert len(load(stored["all"]).trajectories()) == 8 * 81


# ---------------------------------------------------------------- resuming, refusing
def test_resuming_with_another_output_is_refused_naming_both(stored, tmp_path):
    out = tmp_path / "r"
    shutil.copytree(stored["all"], out)
    with pytest.raises(ResultsError, match=r"output: \{trajectories: all, every: 1\}.*asks for output: "
                                           r"\{trajectories: none, every: 1\}"):
        run_study(_study("output: {trajectories: none}\n"), out, backend="serial")
    assert run_study(_study(), out, backend="serial").n_skipped == 4  # the same output resumes
    path = tmp_path / "s.yaml"
    path.write_text(STUDY + "output: {every: 3}\n")
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(out), "--no-report"])
    assert result.exit_code == 2
    assert "asks for output: {trajectories: all, every: 3}" in " ".join(result.output.split())


def _edit_manifest(path, edit):
    manifest = json.loads((path / "manifest.json").read_text())
    edit(manifest)
    (path / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize("edit, match", [
    (lambda m: m["versions"].update(numba="0.1.0"), r"numba \S+ here, 0\.1\.0 recorded"),
    (lambda m: m["code"]["kernel"].update(hash="0" * 16, modules={**m["code"]["kernel"]["modules"],
                                                                  "engine.py": "0" * 16}),
     r"kernel code \(changed: engine\.py\)"),
])
def test_recomputing_with_other_code_is_refused_naming_the_difference(stored, tmp_path, edit, match):
    out = tmp_path / "n"
    shutil.copytree(stored["none"], out)
    _edit_manifest(out, edit)
    case_id = load(out).case_ids()[0]
    with pytest.raises(RecomputeRefused, match=match):
        load(out).trajectories(case_id=case_id)
    with pytest.raises(RecomputeRefused, match=match):
        show_case(out, case_id, out=tmp_path / "c.png")
    result = CliRunner().invoke(main, ["show", str(out), case_id, "--out", str(tmp_path / "c.png")])
    assert result.exit_code == 2 and "the bits would not be the same" in " ".join(result.output.split())
    assert not (tmp_path / "c.png").exists()


def test_recomputing_a_run_of_another_method_is_refused(stored, monkeypatch):
    import clfstudy.sim.engine

    monkeypatch.setattr(clfstudy.sim.engine, "resolved_method", lambda params, method=None: "dp5")
    results = load(stored["none"])
    still = results.runs.loc[results.runs["method"] == "dop853", "case_id"].iloc[0]
    with pytest.raises(RecomputeRefused, match=rf"case {still}, model \w+: the run used method dop853, "
                                               rf"the running code would take dp5"):
        results.trajectories(case_id=still)


# ---------------------------------------------------------------- show, rerun, the report
def test_show_rerun_and_the_case_pages_work_on_a_none_study(stored, tmp_path):
    a, n = load(stored["all"]), load(stored["none"])
    case_id = a.case_ids()[3]
    png = show_case(stored["none"], case_id, out=tmp_path / "case.png")
    assert png.stat().st_size > 10_000
    ctx = make_context(n)
    assert_frame_equal(ctx.trajectories(case_id).reset_index(drop=True),
                       make_context(a).trajectories(case_id).reset_index(drop=True), check_exact=True)
    again = rerun_case(stored["none"], case_id)
    stored_full = a.trajectories(case_id=case_id, model="full")
    for name in TRAJECTORY_COLUMNS:
        np.testing.assert_array_equal(again.trajectories["full"][name], stored_full[name].to_numpy(float))
    result = CliRunner().invoke(main, ["show", str(stored["none"]), case_id, "--out",
                                       str(tmp_path / "cli.png")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cli.png").stat().st_size > 10_000
