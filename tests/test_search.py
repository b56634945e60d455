"""Clearance by search: the search block's checks, the replayed evolution, known worst cases, resume and backends."""
from __future__ import annotations

import json

import numpy as np
import pytest

import clfstudy
from clfstudy.run.runner import run_study
from clfstudy.study import StudyError, parse_study
from clfstudy.study.search_design import Evaluation, de_plan, replay

CONSTRAINED = """
name: constrained
search:
  over: {engine.thrust: [45000, 45600]}
  maximize: track_error_full
  subject_to: {track_error_simplified: {max: 1.0}}
  budget: 150
  seed: 1
"""


# ------------------------------------------------------------------ the block's checks
@pytest.mark.parametrize("text, message", [
    (("grid: {aircraft.mass: [9300, 9400]}\nsearch: {over: {engine.thrust: [45000, 45600]}, "
      "maximize: B1, budget: 50}"), r"grid .*cannot have 'grid'; remove grid"),
    ("search: {over: {engine.thrust: [45000, 45600]}, maximize: track_error_ful, budget: 50}",
     r"search\.maximize .*did you mean 'track_error_full'"),
    ("search: {over: {engine.thrust: [45000, 45600]}, maximize: B1, minimize: B2, budget: 50}",
     r"exactly one of maximize or minimize"),
    ("search: {over: {engine.thrust: [45000, 45600]}, maximize: B1, budget: 5}",
     r"search\.budget .*from 10"),
    ("search: {over: {engine.thrust: [45600, 45000]}, maximize: B1, budget: 50}",
     r"search\.over\.engine\.thrust .*not below high"),
    (("search: {over: {engine.thrust: [45000, 45600]}, maximize: B1, budget: 50, "
      "subject_to: {B2: {mx: 1}}}"), r"search\.subject_to\.B2\.mx .*did you mean 'max'"),
    ("search: {over: {engine.thrust: [45000, 45600]}, maximize: verdict, budget: 50}",
     r"not a numeric column of pairs\.parquet"),
    ("models: [full]\nsearch: {over: {engine.thrust: [45000, 45600]}, maximize: B1, budget: 50}",
     r"needs both models"),
])
def test_bad_search_blocks_are_refused_with_the_fix(text, message):
    with pytest.raises(StudyError, match=message):
        parse_study("name: s\n" + text + "\n")


def test_the_first_round_is_the_initial_population():
    study = parse_study(CONSTRAINED)
    popsize, _ = de_plan(150, 1)
    assert len(study.cases) == popsize and all(c.inputs["search_round"] == 1 for c in study.cases)
    thrusts = [c.tree["engine"]["thrust"] for c in study.cases]
    assert all(45000 <= x <= 45600 for x in thrusts)
    # Latin hypercube: one point in each of the equal bins of the box
    assert sorted(int((x - 45000) // (600 / popsize)) for x in thrusts) == list(range(popsize))
    assert parse_study(CONSTRAINED).study_hash == study.study_hash
    assert parse_study(CONSTRAINED.replace("seed: 1", "seed: 2")).study_hash != study.study_hash


# ------------------------------------------------------------------ the replay, on closed forms
def _drive(bounds, f, **kw):
    known = {}
    rounds = 0
    while True:
        trace = replay(bounds, known, **kw)
        if trace.finished:
            return known, trace
        rounds += 1
        assert trace.rounds[-1] and all(k not in known for k in trace.rounds[-1])
        for key in trace.rounds[-1]:
            known[key] = f(np.array(key))


def test_replay_finds_a_constrained_optimum_on_the_constraint():
    # maximize x subject to g(x) = (x - 45000) / 362 <= 1: the optimum is x = 45362
    def f(x):
        return Evaluation(float(x[0]), ((x[0] - 45000) / 362.0,))

    known, trace = _drive([(45000, 45600)], f, maximize=True, limits=[(-np.inf, 1.0)], budget=150, seed=3)
    best = max((k for k, e in known.items() if e.constraints[0] <= 1), key=lambda k: known[k].value)
    assert best[0] == pytest.approx(45362, abs=0.5) and len(known) <= 150
    assert "polish" in trace.phases


def test_replay_reaches_a_corner_of_the_box():
    # a linear objective over a tilted box: the worst point is the corner (low x0, high x1)
    def f(x):
        return Evaluation(-(x[0] - 45200) / 100 + (x[1] - 9300) / 30)

    known, _ = _drive([(45064.4, 45335.6), (9272.1, 9327.9)], f, maximize=True, budget=200, seed=1)
    best = max(known, key=lambda k: known[k].value)
    assert best == pytest.approx((45064.4, 9327.9), abs=1e-6) and len(known) <= 200


def test_replay_is_the_same_search_whatever_order_the_values_came_in():
    def f(x):
        return Evaluation(float(np.sin(x[0] / 50) + np.cos(x[1] / 7)))

    known, trace = _drive([(0, 400), (0, 60)], f, maximize=False, budget=120, seed=5)
    shuffled = dict(sorted(known.items(), reverse=True))
    again = replay([(0, 400), (0, 60)], shuffled, maximize=False, budget=120, seed=5)
    assert again.finished and again.rounds == trace.rounds and again.phases == trace.phases


def test_an_undefined_objective_is_never_the_best():
    def f(x):
        return Evaluation(float("nan") if x[0] > 0.5 else float(x[0]))

    known, _ = _drive([(0, 1)], f, maximize=True, budget=60, seed=2)
    finite = {k: e.value for k, e in known.items() if np.isfinite(e.value)}
    assert max(finite.values()) == pytest.approx(0.5, abs=0.01)


# ------------------------------------------------------------------ known answers on the models
@pytest.fixture(scope="module")
def constrained(tmp_path_factory):
    out = tmp_path_factory.mktemp("search") / "constrained"
    study = parse_study(CONSTRAINED)
    summary = clfstudy.run_study(study, out, backend="serial")
    assert summary.exit_code == 0
    return study, out, summary


def test_the_constrained_thrust_search_stops_on_the_constraint(constrained):
    # reference (independent bisection of the band edge, nominal case, one period): 45,362 N, 1.531
    _, out, summary = constrained
    answer = clfstudy.load(out).search()
    assert answer["feasible"] is True and answer["n_evaluations"] <= 150
    assert answer["best_inputs"]["engine.thrust"] == pytest.approx(45362, abs=2)
    assert answer["best_value"] == pytest.approx(1.531, abs=0.01)
    pairs = clfstudy.load(out).pairs.set_index("case_id")
    best = pairs.loc[answer["best_case_id"]]
    assert best["track_error_full"] == answer["best_value"] and best["track_error_simplified"] <= 1.0
    feasible = pairs[pairs["track_error_simplified"] <= 1.0]
    assert answer["best_value"] == feasible["track_error_full"].max()  # the best of every evaluated case
    assert summary.n_cases == answer["n_evaluations"] == len(pairs)
    rounds = pairs["search_round"].to_numpy()
    assert rounds.min() == 1 and len(answer["history"]) == rounds.max()
    values = [h["best_value"] for h in answer["history"] if h["best_value"] is not None]
    assert values == sorted(values)  # the convergence history never gets worse


@pytest.mark.slow  # a long trial (the slow tier)
def test_an_interrupted_search_resumes_to_the_same_answer(constrained, tmp_path):
    study, reference, _ = constrained
    out = tmp_path / "resumed"
    from clfstudy.run.pipeline import run_case

    def stop_in_round_3(case, **kw):
        if case.inputs["search_round"] == 3 and case.index % 2:
            raise KeyboardInterrupt
        return run_case(case, **kw)

    first = run_study(study, out, backend="serial", batch_size=2, case_fn=stop_in_round_3)
    assert first.interrupted
    done_before = len(clfstudy.load(out).runs) // 2
    ran = []

    def counting(case, **kw):
        ran.append(case.case_id)
        return run_case(case, **kw)

    second = run_study(study, out, backend="serial", case_fn=counting)
    assert second.exit_code == 0 and second.n_skipped == done_before
    assert len(ran) == second.n_cases - done_before and len(set(ran)) == len(ran)
    assert (out / "search.json").read_text() == (reference / "search.json").read_text()


@pytest.mark.slow  # a long trial (the slow tier)
def test_both_cores_give_the_same_search(constrained, tmp_path):
    study, reference, _ = constrained
    out = tmp_path / "loky"
    summary = clfstudy.run_study(study, out, backend="loky", jobs=2)
    assert summary.exit_code == 0
    assert json.loads((out / "search.json").read_text()) == json.loads((reference / "search.json").read_text())


def test_without_the_stabilizer_lift_a_feasible_point_tracks_on_both(tmp_path):
    # CY_dm = 0: F is S, so no point where S tracks and F does not can be feasible
    text = CONSTRAINED.replace("search:", "base: {aircraft: {CY_dm: 0.0}}\nsearch:").replace("budget: 150",
                                                                                        "budget: 60")
    out = tmp_path / "cy0"
    clfstudy.run_study(parse_study(text), out, backend="serial")
    res = clfstudy.load(out)
    answer = res.search()
    pairs = res.pairs
    feasible = pairs[pairs["track_error_simplified"] <= 1.0]
    assert answer["feasible"] is True and len(feasible)
    assert (feasible["outcome_full"].astype(str) == "tracking").all()
    assert not (pairs["verdict"].astype(str) == "unconservative").any()
    assert answer["best_value"] <= 1.0


def _grid_best(thrusts, masses):
    best = None
    for thrust in thrusts:
        for mass in masses:
            value = clfstudy.run_pair({"engine": {"thrust": float(thrust)},
                                       "aircraft": {"mass": float(mass)}}).pair["track_error_full"]
            if best is None or value > best[0]:
                best = (value, thrust, mass)
    return best


@pytest.mark.slow
def test_the_worst_point_of_a_thrust_mass_box_beats_a_9x9_grid(tmp_path):
    box = {"engine.thrust": [45200 * 0.997, 45200 * 1.003], "aircraft.mass": [9300 * 0.997, 9300 * 1.003]}
    text = (f"name: box\nsearch: {{over: {{engine.thrust: {box['engine.thrust']}, aircraft.mass: "
            f"{box['aircraft.mass']}}}, maximize: track_error_full, budget: 300, seed: 1}}\n")
    out = tmp_path / "box"
    clfstudy.run_study(parse_study(text), out, jobs=2)
    answer = clfstudy.load(out).search()
    grid = _grid_best(np.linspace(*box["engine.thrust"], 9), np.linspace(*box["aircraft.mass"], 9))
    assert answer["n_evaluations"] <= 300
    assert answer["best_value"] >= grid[0] - 1e-9
