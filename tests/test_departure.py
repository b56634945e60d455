"""Departure is physical (spec v4): the study's angle-of-attack and speed limits end a run as
``departed`` where the state first crosses them, checked against an independent SciPy solve of
the same case with a terminal event; the numerical guards end it too, named in the message; the
severity columns ``t_departed`` and ``height_loss``; the warning for a reference beyond the limit."""
import math

import numpy as np
import pytest

from clfstudy import run_pair, simulate
from clfstudy.adequacy.outcome import severity_figures
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.engine import (
    GUARD_SPEED,
    HIGH_ALPHA,
    INSIDE,
    LOW_SPEED,
    NON_FINITE,
    envelope_code,
    envelope_message,
)
from clfstudy.sim.model import param_vector
from clfstudy.sim.reference import simulate_reference
from clfstudy.study import StudyError, check_case, parse_study

DT_OUT = 0.05  # the nominal output step [s]


@pytest.mark.parametrize("case", [
    {"engine": {"thrust": 44000.0}},             # F loses the manoeuvre and pitches up past 60 deg
    {"maneuver": {"pitch_ref_deg": 63.0}},       # the reference itself needs alpha > 60 deg
], ids=["low_thrust", "reference_beyond"])
@pytest.mark.parametrize("model", ["simplified", "full"])
def test_a_run_departs_where_alpha_first_exceeds_the_default_limit(case, model):
    run = simulate(case, model)
    ref = simulate_reference(case, model, rtol=1e-11, atol=1e-13)
    assert run.status == ref["status"] == "departed"
    assert "|alpha| > 60 deg" in run.message and run.message.startswith("left the envelope")
    # the crossing is located to well within one output step of the SciPy event
    assert abs(run.t_final - ref["t_final"]) < 1e-3 * DT_OUT
    alpha = np.abs(run["alpha"])
    limit = math.radians(60.0)
    assert alpha.max() <= limit  # every stored sample is inside: the run stops at the crossing
    assert run["t"][-1] <= run.t_final < run["t"][-1] + DT_OUT
    # and alpha really reaches the limit there (not some other guard)
    assert limit - alpha[-1] < math.radians(2.0)


def test_a_run_departs_where_the_speed_first_falls_below_its_ratio_of_the_initial_speed():
    case = {"engine": {"thrust": 44000.0}, "limits": {"departure_v_ratio": 0.95}}
    for model in ("simplified", "full"):
        run = simulate(case, model)
        ref = simulate_reference(case, model, rtol=1e-11, atol=1e-13)
        assert run.status == ref["status"] == "departed"
        assert "v < 0.95 initial.v = 55.95 m/s" in run.message
        assert abs(run.t_final - ref["t_final"]) < 1e-3 * DT_OUT
        assert run["v"].min() >= 0.95 * 58.9 and run["t"][-1] <= run.t_final < run["t"][-1] + DT_OUT
        assert run.t_final < 5.0  # long before the angle of attack limit (23 s)


def test_in_wind_the_limit_is_on_the_air_relative_angle_of_attack():
    case = {"atmosphere": {"gust": {"w_max": 15.0}}, "limits": {"departure_alpha_deg": 52.0}}
    run = simulate(case, "full")
    ref = simulate_reference(case, "full", rtol=1e-11, atol=1e-13)
    assert run.status == ref["status"] == "departed" and "air-relative" in run.message
    assert abs(run.t_final - ref["t_final"]) < 1e-3 * DT_OUT
    assert np.abs(run["alpha"]).max() < math.radians(52.0) - 0.05  # the inertial alpha stays well inside
    alpha_a = np.abs(run["alpha_a"])  # the air-relative angle: inside, and at the limit at the end
    assert alpha_a.max() <= math.radians(52.0) and math.radians(52.0) - alpha_a[-1] < math.radians(2.0)
    assert simulate({"atmosphere": {"gust": {"w_max": 15.0}}}, "full").status == "completed"


@pytest.mark.parametrize("initial, said", [
    ({"h": -1.0, "dP": 0.0}, "stopped by the numerical guard h < 0 m at t = 0.0000 s"),
    ({"q": 6.0, "dP": 0.0}, "stopped by the numerical guard |q| > 5 rad/s at t = 0.0000 s"),
])
def test_the_numerical_guards_end_a_run_as_departed_and_are_named(initial, said):
    run = simulate({"initial": initial}, "full")
    assert run.status == "departed" and run.message == said and run.t_final == 0.0


def test_a_non_finite_state_is_a_guard_and_the_physical_limits_come_first():
    p = param_vector(resolve({}), "full")
    y = np.array([58.9, 0.1, 0.7, 0.0, 5000.0, 0.0])
    assert envelope_code(0.0, y, p, None) == INSIDE
    bad = y.copy()
    bad[3] = math.nan
    assert envelope_code(0.0, bad, p, None) == NON_FINITE
    slow = y.copy()
    slow[0] = 5.0  # below both 0.6 v0 and the 10 m/s guard: the physical limit is named
    assert envelope_code(0.0, slow, p, None) == LOW_SPEED
    steep = y.copy()
    steep[2] = math.radians(61.0)
    assert envelope_code(0.0, steep, p, None) == HIGH_ALPHA
    p_low = param_vector(resolve({"limits": {"departure_v_ratio": 0.1}}), "full")
    slow[0] = 8.0  # above the 5.89 m/s limit, below the 10 m/s guard behind it
    assert envelope_code(0.0, slow, p_low, None) == GUARD_SPEED
    assert envelope_message(GUARD_SPEED) == "numerical guard v < 10 m/s"


def test_departure_limits_are_validated_with_the_path():
    with pytest.raises(StudyError, match=r"limits\.departure_alpha_deg.*at most 90"):
        check_case({"limits": {"departure_alpha_deg": 95.0}})
    with pytest.raises(StudyError, match=r"limits\.departure_v_ratio.*between 0 and 1"):
        check_case({"limits": {"departure_v_ratio": 1.5}})


def test_severity_columns_of_a_departed_pair():
    out = run_pair({"engine": {"schedule": [[0, 45200], [5, 22600]]}})
    runs = {row["model"]: row for row in out.runs}
    for model, run in out.trajectories.items():
        assert run.status == "departed"
        assert runs[model]["t_departed"] == run.t_final
        h = run["h"]
        assert runs[model]["height_loss"] == pytest.approx(h[0] - h.min())
        assert out.pair[f"t_departed_{model}"] == run.t_final
        assert out.pair[f"height_loss_{model}"] == runs[model]["height_loss"]
        assert out.pair[f"outcome_{model}"] == "departed"
    nominal = run_pair(None)
    assert all(math.isnan(row["t_departed"]) for row in nominal.runs)
    assert all(row["height_loss"] >= 0.0 for row in nominal.runs)


def test_severity_figures_known_answers():
    cols = {"t": np.array([0.0, 1.0, 2.0, 3.0]), "h": np.array([100.0, 90.0, 95.0, 80.0])}
    out = severity_figures(cols, status="departed", t_final=3.02)
    assert out == {"t_departed": 3.02, "height_loss": 20.0}
    out = severity_figures({**cols, "h": np.array([100.0, 120.0, 130.0, 140.0])}, status="completed")
    assert math.isnan(out["t_departed"]) and out["height_loss"] == 0.0
    assert severity_figures(cols, status="departed")["t_departed"] == 3.0  # default: the last sample


def test_a_reference_beyond_the_departure_limit_is_warned_about():
    s = parse_study("name: w\nbase: {maneuver: {pitch_ref_deg: 63}}\n", source="w.yaml")
    assert len(s.warnings) == 1
    assert ("w.yaml: base.maneuver.pitch_ref_deg (line 2): in every case, the reference needs an angle of "
            "attack of up to 63 deg") in s.warnings[0]
    assert "limits.departure_alpha_deg = 60 deg" in s.warnings[0]
    raised = parse_study("name: w\nbase: {maneuver: {pitch_ref_deg: 63}, limits: {departure_alpha_deg: 70}}\n")
    assert raised.warnings == ()
    assert parse_study("name: ok\n").warnings == ()
