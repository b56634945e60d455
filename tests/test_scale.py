"""Scale: run_pair is the study's per-case computation, budgets from the axis lengths, bounded
validation, free space that covers the end phase."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import clfstudy
from clfstudy.run.runner import run_study
from clfstudy.study import StudyError, make_case, output_bytes, parse_study, study_from_mapping

SHORT = {"simulation": {"t_end": 4.0, "dt_out": 0.05}}
TIMING_COLUMNS = ("wall_s",)
"""Columns that measure the machine, not the case."""


def _missing(value) -> bool:
    """The store's rule: NaN, None and an empty string are all stored as null."""
    return value is None or value == "" or (isinstance(value, float) and math.isnan(value))


def _same(a, b) -> bool:
    if not isinstance(a, (list, tuple, np.ndarray)) and _missing(a):
        return not isinstance(b, (list, tuple, np.ndarray)) and _missing(b)
    if isinstance(a, (list, tuple, np.ndarray)):
        return isinstance(b, (list, tuple, np.ndarray)) and len(a) == len(b) and \
            all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _assert_row_equal(computed: dict, stored: pd.Series) -> None:
    keys = [k for k in computed if k not in TIMING_COLUMNS]
    missing = [k for k in keys if k not in stored.index]
    assert not missing, f"computed but not stored: {missing}"
    different = {k: (computed[k], stored[k]) for k in keys if not _same(computed[k], stored[k])}
    assert not different


def test_run_pair_rows_equal_the_stored_rows_of_a_one_case_study(tmp_path):
    case = {**SHORT, "aircraft": {"CY_dm": 0.3}}
    text = ("name: one\nbase:\n  aircraft: {CY_dm: 0.3}\n"
            "simulation: {t_end: 4.0, dt_out: 0.05}\n")
    study = parse_study(text)
    out = clfstudy.run_pair(case)
    assert out.case_id == study.cases[0].case_id
    same = clfstudy.run_pair(study.cases[0])  # a study's case, as it is
    assert [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in same.runs] == \
        [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in out.runs]
    run_study(study, tmp_path / "one", backend="serial")
    res = clfstudy.load(tmp_path / "one")
    assert [r["model"] for r in out.runs] == list(res.runs["model"])
    for row, (_, stored) in zip(out.runs, res.runs.iterrows()):
        _assert_row_equal(row, stored)
    _assert_row_equal(out.pair, res.pairs.iloc[0])
    assert out.verdict == res.pairs["verdict"].iloc[0]
    for model, run in out.trajectories.items():
        stored = res.trajectories(case_id=out.case_id, model=model)
        assert np.array_equal(run["theta"], stored["theta"].to_numpy())


def test_run_pair_without_adequacy_and_its_errors():
    out = clfstudy.run_pair(SHORT, adequacy=False)
    assert out.pair is None and out.verdict is None
    assert {r["status"] for r in out.runs} == {"completed"}
    with pytest.raises(StudyError, match="CY_dmm"):
        clfstudy.run_pair({"aircraft": {"CY_dmm": 0.3}})
    with pytest.raises(StudyError, match="tolerances.theta_dg"):
        clfstudy.run_pair(SHORT, tolerances={"theta_dg": 1.0})


def test_run_pair_tolerances_change_the_verdict_figures_only():
    loose = clfstudy.run_pair(SHORT, tolerances={"theta_deg": 100.0})
    tight = clfstudy.run_pair(SHORT, tolerances={"theta_deg": 1e-6})
    assert loose.pair["B1_theta"] < tight.pair["B1_theta"]
    assert [r["t_final"] for r in loose.runs] == [r["t_final"] for r in tight.runs]


# --------------------------------------------------------------------------- cases built on demand
VARIED = """name: varied
simulation: {t_end: 2.0, dt_out: 0.1}
grid:
  aircraft.mass: [9200, 9300]
  simulation.t_end: [1.0, 2.0, 3.0]
  gains: [{a1: -1.0}, {a1: -1.5}]
zip:
  engine.schedule: [[[0, 40000], [1, 45000]], [[0, 41000], [1, 46000]]]
seeds: {n: 2}
"""


def test_cases_built_on_demand_are_the_study_file_cases():
    study = parse_study(VARIED)
    assert len(study.cases) == 2 * 3 * 2 * 2 * 2
    for case in study.cases:
        # make_case is the id rule applied to a finished tree (floatify, flatten, hash)
        assert make_case(case.tree, case.index) == case
    first, again = study.cases[5], study.cases[5]
    assert first == again and first.tree is not again.tree
    again.tree["engine"]["schedule"][0][1] = -1.0  # a tree is the caller's own copy
    assert study.cases[5] == first and first.tree["engine"]["schedule"][0][1] != -1.0
    assert study.cases[-1] == study.cases[len(study.cases) - 1]
    assert list(study.cases[2:4]) == [study.cases[2], study.cases[3]]


def test_output_budget_from_the_axes_equals_the_cases_sum(monkeypatch):
    from clfstudy.study import limits

    study = parse_study(VARIED)
    exact = output_bytes(study.cases, study.models)
    monkeypatch.setattr(limits, "MAX_OUTPUT_BYTES", exact)
    assert parse_study(VARIED).study_hash == study.study_hash
    monkeypatch.setattr(limits, "MAX_OUTPUT_BYTES", exact - 1)
    with pytest.raises(StudyError, match=r"the study would write about .* of trajectories \(48 cases"):
        parse_study(VARIED)


MILLION_SECONDS = 5.0
"""Seconds a 10^6-case study may take to be refused (measured: under 1 s on a shared machine)."""
MILLION_BYTES = 20 * 1024 ** 2
"""Python memory (tracemalloc's peak) a 10^6-case study may take to be refused."""


def _grid(n_mass: int, n_chord: int, **simulation) -> dict:
    return {"name": "big", "simulation": simulation,
            "grid": {"aircraft.mass": [9000 + i * 0.01 for i in range(n_mass)],
                     "aircraft.chord": [1.0 + i * 1e-4 for i in range(n_chord)]}}


def test_a_million_cases_are_refused_from_the_axes_in_bounded_time_and_memory():
    import time
    import tracemalloc

    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(StudyError, match=r"1000000 cases x 2 models .* more than the .* limit"):
            study_from_mapping(_grid(1000, 1000))
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert seconds < MILLION_SECONDS and peak < MILLION_BYTES


BYTES_PER_CASE = 400
"""Python memory a validated study may hold per case [bytes] (its id, the set that refuses
repeats): 10^6 cases validate within 400 MB."""


@pytest.mark.slow  # a long trial (the slow tier)
def test_validation_holds_ids_not_case_trees():
    import tracemalloc

    sizes = []
    for n_mass in (10, 40):  # 1,000 and 4,000 cases
        tracemalloc.start()
        try:
            study = study_from_mapping(_grid(n_mass, 100, t_end=1.0, dt_out=0.5))
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert len(study.cases) == n_mass * 100
        sizes.append(peak)
    # the growth from 1,000 to 4,000 cases is the per-case cost; a case tree is several kB
    assert (sizes[1] - sizes[0]) / 3000 < BYTES_PER_CASE


# --------------------------------------------------------------------------- D2: free space
def _bytes_under(root) -> int:
    import os

    return sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(root) for f in files)


@pytest.mark.parametrize("batch_size", [1, 4])
def test_free_space_check_covers_the_peak_of_the_end_phase(tmp_path, monkeypatch, batch_size):
    from clfstudy import store
    from clfstudy.run.budget import DISK_MARGIN, disk_need

    peak = []
    consolidate = store.ResultsDir.consolidate

    def measured(self, *args, **kwargs):
        out = consolidate(self, *args, **kwargs)
        peak.append(_bytes_under(self.root))  # parts, their consolidated tables, trajectories
        return out

    monkeypatch.setattr(store.ResultsDir, "consolidate", measured)
    study = parse_study("name: d2\nsimulation: {t_end: 2.0, dt_out: 0.05}\n"
                        "grid: {aircraft.mass: [9200, 9250, 9300, 9350, 9400, 9450, 9500, 9550]}\n")
    run_study(study, tmp_path / "d2", backend="serial", batch_size=batch_size)
    need = disk_need(study.cases, study.models, n_batches=math.ceil(8 / batch_size))
    assert peak and need >= peak[0]
    # the trajectories alone (what the check asked for) are well below what the run wrote
    assert output_bytes(study.cases, study.models) * DISK_MARGIN < peak[0]
    assert need < 20 * peak[0]  # an estimate, not a refusal of every study


def test_free_space_refusal_names_the_directory_and_the_fix(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    from clfstudy import store

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda where: usage(10 ** 9, 10 ** 9, 10 ** 5))
    study = parse_study("name: full\nsimulation: {t_end: 2.0, dt_out: 0.05}\n")
    with pytest.raises(store.ResultsError, match=r"full: the study needs about .* for its results "
                                                 r"\(1 cases to run.*free some space or choose another --out"):
        run_study(study, tmp_path / "full", backend="serial")
    assert not (tmp_path / "full").exists()


@pytest.mark.parametrize("command, hint", [("validate", "use a smaller study"),
                                           ("run", "use fewer --jobs or a smaller study")])
def test_out_of_memory_message_fits_the_command(tmp_path, monkeypatch, command, hint):
    from click.testing import CliRunner

    import clfstudy.study
    from clfstudy.cli import main

    def no_memory(*args, **kwargs):
        raise MemoryError()

    path = tmp_path / "s.yaml"
    path.write_text("name: s\n")
    monkeypatch.setattr(clfstudy.study, "load_study", no_memory)
    result = CliRunner().invoke(main, [command, str(path)])
    assert result.exit_code == 3
    assert f"out of memory; {hint}" in result.output
    if command == "validate":
        assert "--jobs" not in result.output
