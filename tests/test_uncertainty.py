"""What the controller does not know: beliefs, gusts, Dryden turbulence, seeds (the spec's known answers)."""
from __future__ import annotations

import hashlib
import json
import math
import platform
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from scipy import signal, stats

import clfstudy
from clfstudy import simulate
from clfstudy.sim.aircraft import NOMINAL_CASE, resolve
from clfstudy.sim.reference import simulate_reference
from clfstudy.trajectory import TRAJECTORY_COLUMNS
from clfstudy.sim.wind import KNOT_STEP, SCALE_LENGTH, WindError, preset_sigma, wind_table

pytestmark = pytest.mark.usefixtures("compiled_kernels")  # they run kernels in workers or subprocesses

HERE = Path(__file__).parent
DEG = math.pi / 180
MODELS = ("simplified", "full")
WIND_COLUMNS = ("u_g", "w_g", "alpha_a", "v_a")
# Every belief set to the plant's nominal value (what "no controller group" means).
KNOWING = {"controller": {
    "aircraft": {k: NOMINAL_CASE["aircraft"][k] for k in (
        "mass", "wing_area", "chord", "Izz", "CY_alpha", "CX0", "k", "Cm_alpha", "Cm_dm", "Cm_q", "x_P", "y_P")},
    "engine": {"thrust": NOMINAL_CASE["engine"]["thrust"]},
    "atmosphere": {"rho_scale": NOMINAL_CASE["atmosphere"]["rho_scale"]}}}


def _assert_identical(a, b):
    assert (a.status, a.n_rhs, a.n_steps, a.n_rejected) == (b.status, b.n_rhs, b.n_steps, b.n_rejected)
    for name in TRAJECTORY_COLUMNS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


# ------------------------------------------------------------------ beliefs
@pytest.mark.parametrize("model", MODELS)
def test_beliefs_equal_to_the_truth_change_nothing(model):
    _assert_identical(simulate(KNOWING, model), simulate(None, model))


def test_scheduled_thrust_is_known_unless_a_belief_is_given():
    schedule = {"engine": {"schedule": [[0.0, 45200.0], [12.0, 44000.0]]}}
    plain = simulate(schedule, "simplified")
    beliefs = {"controller": {k: v for k, v in KNOWING["controller"].items() if k != "engine"}}
    _assert_identical(simulate({**schedule, **beliefs}, "simplified"), plain)
    # a constant belief of the initial thrust: the controller misses the step at 12 s
    fixed = simulate({**schedule, "controller": {"engine": {"thrust": 45200.0}}}, "simplified")
    before = fixed["t"] < 12.0
    np.testing.assert_array_equal(fixed["theta"][before], plain["theta"][before])
    assert np.abs(fixed["theta"] - plain["theta"]).max() > 1e-4


@pytest.mark.parametrize("model", MODELS)
def test_scaled_plant_with_a_nominal_controller_flies_the_nominal_trajectory(model):
    """Mass, Izz, thrust and density all x1.02, controller nominal: every acceleration is unchanged."""
    k = 1.02
    n = NOMINAL_CASE
    case = {"aircraft": {"mass": n["aircraft"]["mass"] * k, "Izz": n["aircraft"]["Izz"] * k},
            "engine": {"thrust": n["engine"]["thrust"] * k}, "atmosphere": {"rho_scale": k},
            "controller": {"aircraft": {"mass": n["aircraft"]["mass"], "Izz": n["aircraft"]["Izz"]},
                           "engine": {"thrust": n["engine"]["thrust"]}, "atmosphere": {"rho_scale": 1.0}}}
    # tight tolerances: the two runs may locate the nozzle's limit switches a round-off apart and
    # then take other steps, so they agree to the integration error, not the round-off
    scaled, nominal = simulate(case, model, rtol=1e-10, atol=1e-12), simulate(None, model, rtol=1e-10, atol=1e-12)
    assert scaled.status == nominal.status == "completed"
    for name in ("theta", "alpha", "pitch", "dP", "dm"):
        assert np.abs(scaled[name] - nominal[name]).max() <= 3e-10, name  # rad
    assert np.abs(scaled["v"] - nominal["v"]).max() <= 1e-8  # m/s
    # the same case in the independent plain-Python implementation
    ref = simulate_reference(case, model, rtol=1e-11, atol=1e-13)
    assert np.abs(ref["y"][:, 1] - nominal["theta"]).max() < 1e-6


def test_elevator_power_belief_error_gives_the_stated_pitch_error():
    """Plant Cm_dm -0.96, controller believes -1.2 (20 % less elevator power than believed)."""
    wrong = simulate({"aircraft": {"Cm_dm": -0.96}, "controller": {"aircraft": {"Cm_dm": -1.2}}},
                     "simplified", rtol=1e-10, atol=1e-12)
    knowing = simulate({"aircraft": {"Cm_dm": -0.96}}, "simplified", rtol=1e-10, atol=1e-12)
    assert wrong.status == "completed" and not wrong["dm_limited"].any()
    assert np.degrees(np.abs(wrong["e_pitch"]).max()) == pytest.approx(1.148, abs=1e-3)
    assert np.degrees(np.abs(wrong["e_theta"]).max()) == pytest.approx(0.060, abs=1e-3)
    assert np.degrees(np.abs(knowing["e_pitch"]).max()) < 1e-3
    assert np.degrees(np.abs(knowing["e_theta"]).max()) < 1e-3


def test_beliefs_agree_with_the_independent_implementation():
    case = {"controller": {"aircraft": {"mass": 9320.0, "Cm_dm": -1.1, "CY_alpha": 2.02},
                           "atmosphere": {"rho_scale": 1.005}},
            "simulation": {"t_end": 10.0}}
    run = simulate(case, "full", rtol=1e-10, atol=1e-12)
    ref = simulate_reference(case, "full", rtol=1e-11, atol=1e-13)
    Y = np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")])
    assert np.abs(Y[:, 1:4] - ref["y"][:, 1:4]).max() < 1e-6
    assert np.abs(run["theta"] - simulate({"simulation": case["simulation"]}, "full")["theta"]).max() > 1e-4


# ------------------------------------------------------------------ still air
def test_still_air_is_bit_identical_to_the_code_before_wind_and_beliefs():
    """Trajectory hashes recorded by the engine before this change (same platform and versions)."""
    ref = json.loads((HERE / "data" / "still_air_before.json").read_text())
    here = ([platform.machine(), sys.platform], np.__version__, numba.__version__)
    if here != (ref["platform"], ref["numpy"], ref["numba"]):
        pytest.skip(f"hashes recorded on {ref['platform']} numpy {ref['numpy']} numba {ref['numba']}")
    columns = ref["columns"]  # the columns the recording hashed (later columns are outside it)
    assert set(columns) <= set(TRAJECTORY_COLUMNS) - set(WIND_COLUMNS)
    for key, want in ref["runs"].items():
        name, model = key.split("/")
        run = simulate(ref["cases"][name], model)
        digest = hashlib.sha256()
        for c in columns:
            digest.update(np.ascontiguousarray(run[c]).tobytes())
        assert (digest.hexdigest(), run.n_rhs, run.n_steps) == (want["sha256"], want["n_rhs"], want["n_steps"]), key


@pytest.mark.parametrize("model", MODELS)
def test_no_gust_and_zero_intensities_are_still_air(model):
    calm = {"atmosphere": {"gust": {"w_max": 0.0, "u_max": 0.0, "t_start": 3.0, "duration": 4.0},
                           "turbulence": {"sigma_u": 0.0, "sigma_w": 0.0, "seed": 5}}}
    assert wind_table(resolve(calm)).size == 0
    run, still = simulate(calm, model), simulate(None, model)
    _assert_identical(run, still)
    np.testing.assert_array_equal(still["u_g"], np.zeros(len(still)))
    np.testing.assert_array_equal(still["w_g"], np.zeros(len(still)))
    np.testing.assert_array_equal(still["alpha_a"], still["alpha"])
    np.testing.assert_array_equal(still["v_a"], still["v"])


# ------------------------------------------------------------------ gust
def test_gust_peaks_at_w_max_at_mid_gust_and_is_zero_outside():
    case = {"atmosphere": {"gust": {"w_max": 3.0, "u_max": -1.5, "t_start": 5.0, "duration": 2.0}}}
    run = simulate(case, "simplified")
    t, w, u = run["t"], run["w_g"], run["u_g"]
    mid = int(np.argmin(np.abs(t - 6.0)))
    assert w[mid] == pytest.approx(3.0, abs=1e-12) and u[mid] == pytest.approx(-1.5, abs=1e-12)
    assert w.max() == w[mid] and t[np.argmax(w)] == pytest.approx(6.0)
    outside = (t < 5.0) | (t > 7.0)
    assert np.all(w[outside] == 0.0) and np.all(u[outside] == 0.0)
    inside = (t > 5.0) & (t < 7.0)
    expected = 1.5 * (1 - np.cos(np.pi * (t[inside] - 5.0)))
    np.testing.assert_allclose(w[inside], expected, rtol=1e-12)
    # air-relative angle and speed as the spec defines them
    np.testing.assert_allclose(run["alpha_a"], run["alpha"] + np.arctan2(w, run["v"] + u), rtol=0, atol=1e-15)
    np.testing.assert_allclose(run["v_a"], np.hypot(run["v"] + u, w), rtol=1e-15)


@pytest.mark.parametrize("model", MODELS)
def test_plant_in_a_gust_agrees_with_the_vector_form_reference(model):
    case = {"atmosphere": {"gust": {"w_max": 4.0, "u_max": 2.0, "t_start": 1.0, "duration": 2.0}},
            "simulation": {"t_end": 6.0}}
    run = simulate(case, model, rtol=1e-10, atol=1e-12)
    ref = simulate_reference(case, model, rtol=1e-11, atol=1e-13)
    assert run.status == ref["status"] == "completed"
    Y = np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")])
    assert np.abs(Y[:, 1:4] - ref["y"][:, 1:4]).max() < 1e-6   # rad, rad/s
    assert np.abs(Y[:, 0] - ref["y"][:, 0]).max() < 1e-5       # m/s
    assert np.abs(run["theta"] - simulate({"simulation": {"t_end": 6.0}}, model)["theta"]).max() > 1e-4


# ------------------------------------------------------------------ Dryden
V0, H0 = 58.9, 5000.0


@pytest.fixture(scope="module")
def long_record():
    """4000 L/V of turbulence sampled every 0.1 s."""
    sigma_u, sigma_w = 1.5, 2.0
    t = np.arange(0.0, 4000 * SCALE_LENGTH / V0, 0.1)
    u, w = clfstudy.dryden(t, V=V0, h=H0, sigma_u=sigma_u, sigma_w=sigma_w, seed=11)
    return t, u, w, sigma_u, sigma_w


def test_dryden_standard_deviations_within_5_percent(long_record):
    t, u, w, sigma_u, sigma_w = long_record
    assert t[-1] >= 1000 * SCALE_LENGTH / V0
    assert u.std() == pytest.approx(sigma_u, rel=0.05)
    assert w.std() == pytest.approx(sigma_w, rel=0.05)
    assert abs(u.mean()) < 0.1 * sigma_u and abs(np.corrcoef(u, w)[0, 1]) < 0.05


def _dryden_psd(omega, sigma, L, which):
    x = L * omega / V0
    if which == "u":
        return sigma ** 2 * 2 * L / (math.pi * V0) / (1 + x ** 2)
    return sigma ** 2 * L / (math.pi * V0) * (1 + 3 * x ** 2) / (1 + x ** 2) ** 2


def test_dryden_spectra_within_the_confidence_band(long_record):
    """Welch (Hann, no overlap: 2K degrees of freedom per bin) against |H|^2 times the spline's response,
    averaged over bands of bins two apart (nearly independent), inside the chi-square 99.9 % band."""
    t, u, w, sigma_u, sigma_w = long_record
    fs, nperseg = 10.0, 2048
    for which, x, sigma in (("u", u, sigma_u), ("w", w, sigma_w)):
        f, P = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=0, detrend=False)
        K = len(x) // nperseg
        omega = 2 * math.pi * f
        P_omega = P / (2 * math.pi)  # one-sided, per rad/s
        spline = np.sinc(omega * KNOT_STEP / (2 * math.pi)) ** 8  # cubic B-spline, power
        model = _dryden_psd(omega, sigma, SCALE_LENGTH, which) * spline
        edges = np.geomspace(0.02, 3.0, 9)  # rad/s: below the corner V/L = 0.11 to well above it
        for lo, hi in zip(edges[:-1], edges[1:]):
            idx = np.flatnonzero((omega >= lo) & (omega < hi))[::2]
            assert len(idx) >= 1
            ratio = np.mean(P_omega[idx] / model[idx])
            dof = 2 * K * len(idx)
            low, high = stats.chi2.ppf([0.0005, 0.9995], dof) / dof
            assert low <= ratio <= high, (which, lo, hi, ratio, low, high)


def test_dryden_presets_and_the_case_series_are_the_same():
    assert preset_sigma("light", H0) == pytest.approx((4.6 + (2.7 - 4.6) * (H0 / 0.3048 - 15000) / 10000) * 0.3048)
    assert preset_sigma("moderate", H0) == pytest.approx(2.378, abs=1e-3)
    assert preset_sigma("severe", H0) == pytest.approx(6.646, abs=1e-3)
    case = {"atmosphere": {"turbulence": {"intensity": "moderate", "seed": 3}}, "simulation": {"t_end": 5.0}}
    run = simulate(case, "full")
    u, w = clfstudy.dryden(run["t"], V=V0, h=H0, intensity="moderate", seed=3)
    np.testing.assert_array_equal(run["u_g"], u)
    np.testing.assert_array_equal(run["w_g"], w)
    # a longer record keeps the same values where they overlap (local spline, prefix-stable noise)
    u2, w2 = clfstudy.dryden(np.linspace(0, 50, 1001), V=V0, h=H0, intensity="moderate", seed=3)
    np.testing.assert_array_equal(u2[:101], u[:101])
    other, _ = clfstudy.dryden(run["t"], V=V0, h=H0, intensity="moderate", seed=4)
    assert np.abs(other - u).max() > 0.1


@pytest.mark.parametrize("kwargs, message", [
    ({"intensity": "light", "sigma_u": 1.0}, r"either a turbulence intensity \('light'\) or sigma_u"),
    ({"intensity": "light", "h": 300.0}, r"defined above 2000 ft \(609\.6 m\); the case starts at 300 m"),
    ({"intensity": "stormy"}, r"unknown turbulence intensity 'stormy'"),
    ({}, r"give an intensity \(light, moderate, severe\) or sigma_u / sigma_w"),
])
def test_dryden_refuses_inconsistent_settings(kwargs, message):
    args = {"V": V0, "h": H0, "seed": 1, **kwargs}
    with pytest.raises(WindError, match=message):
        clfstudy.dryden([0.0, 1.0], **args)


# ------------------------------------------------------------------ smoothness for the integrator
def test_turbulence_series_is_twice_continuously_differentiable_at_the_knots():
    """One-sided differences of value, slope and curvature agree across every knot (a C2 spline)."""
    knots = np.arange(1, 40) * KNOT_STEP
    h = 1e-4
    table = wind_table(resolve({"atmosphere": {"turbulence": {"sigma_u": 2.0, "sigma_w": 2.0, "seed": 9}}}))
    from clfstudy.sim.wind import evaluate

    def side(sign):
        pts = knots[:, None] + sign * h * np.arange(4)[None, :]
        _, w = evaluate(table, pts.ravel())
        w = w.reshape(pts.shape)
        slope = sign * (-11 * w[:, 0] + 18 * w[:, 1] - 9 * w[:, 2] + 2 * w[:, 3]) / (6 * h)
        curv = (2 * w[:, 0] - 5 * w[:, 1] + 4 * w[:, 2] - w[:, 3]) / h ** 2
        return w[:, 0], slope, curv

    (w_l, s_l, c_l), (w_r, s_r, c_r) = side(-1.0), side(1.0)
    np.testing.assert_allclose(w_l, w_r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_l, s_r, rtol=0, atol=1e-4 * np.abs(s_l).max())
    np.testing.assert_allclose(c_l, c_r, rtol=0, atol=2e-2 * np.abs(c_l).max())
    third = np.diff(c_r) / KNOT_STEP
    assert np.abs(third).max() > 1.0  # the curvature does vary: the check is not vacuous


def test_weak_turbulence_costs_few_extra_steps():
    """Where the air barely moves the aircraft, the series does not force small steps (counts, not time)."""
    still = simulate(None, "simplified")
    run = simulate({"atmosphere": {"turbulence": {"sigma_u": 0.05, "sigma_w": 0.05, "seed": 2}}}, "simplified")
    assert run.status == "completed"
    assert np.degrees(np.abs(run["e_theta"]).max()) < 0.1  # still tracking: the same flight
    assert run.n_rhs < 1.25 * still.n_rhs


# ------------------------------------------------------------------ the study file
from clfstudy.study import StudyError, parse_study  # noqa: E402


def test_belief_and_wind_leaves_are_reachable_from_grid_zip_sample_and_seeds():
    s = parse_study(
        "name: u\n"
        "base: {atmosphere: {turbulence: {intensity: light}}, controller: {aircraft: {Cm_dm: -1.1}}}\n"
        "grid: {controller.aircraft.mass: [9250, 9300], atmosphere.gust.w_max: [0, 2]}\n"
        "zip: {controller.engine.thrust: [45000, 45400], controller.atmosphere.rho_scale: [0.99, 1.01]}\n"
        "sample: {method: lhs, n: 2, seed: 3, ranges: {controller.aircraft.CY_alpha: [1.98, 2.02]}}\n"
        "seeds: {n: 3, first: 7}\n")
    assert len(s.cases) == 2 * 2 * 2 * 2 * 3
    assert list(s.axes)[-1] == "atmosphere.turbulence.seed" and s.axes["atmosphere.turbulence.seed"] == [7, 8, 9]
    case = s.cases[0]
    assert case.tree["controller"]["aircraft.Cm_dm"] == -1.1
    assert case.inputs["controller.aircraft.mass"] == 9250.0
    assert case.inputs["controller.aircraft.x_P"] is None  # absent: the plant's value
    assert case.inputs["atmosphere.turbulence.seed"] == 7.0  # a float64 column like every number
    assert case.tree["atmosphere"]["turbulence.seed"] == 7 and isinstance(case.tree["atmosphere"]["turbulence.seed"], int)
    pr = resolve(case.tree)
    assert (pr.controller.mass, pr.controller.Cm_dm, pr.controller.thrust) == (9250.0, -1.1, 45000.0)
    assert pr.controller.x_P == pr.x_P and pr.mass == 9300.0  # the plant keeps the case's values
    assert pr.turbulence.seed == 7 and pr.turbulence.intensity == "light"
    # every case has the same input columns
    assert len({tuple(c.inputs) for c in s.cases}) == 1


@pytest.mark.parametrize("text, message", [
    ("grid: {controller.aircraft.CY_dm: [0.1]}", r"grid\.controller\.aircraft\.CY_dm \(line 2\): "
                                                 r"controller\.aircraft\.CY_dm is not a belief: the design takes"),
    ("base: {controller: {aircraft: {mas: 9000}}}", r"base\.controller\.aircraft\.mas \(line 2\): unknown key "
                                                    r"'aircraft\.mas'; did you mean 'aircraft\.mass'"),
    ("base: {controller: {engine: {thrust: -1}}}", r"base\.controller\.engine\.thrust \(line 2\): got -1; "
                                                   r"expected a positive number \[N\], e\.g\. 45200\.0"),
    ("base: {atmosphere: {gust: 3}}", r"base\.atmosphere\.gust \(line 2\): atmosphere\.gust is a group of keys"),
    ("grid: {atmosphere.turbulence: [1]}", r"'atmosphere\.turbulence' is a group of keys, not an axis; vary its "
                                           r"leaves, e\.g\. atmosphere\.turbulence\.intensity"),
    ("grid: {atmosphere.turbulence.intensity: [light, stormy]}",
     r"grid\.atmosphere\.turbulence\.intensity\[1\] \(line 2\): unknown value 'stormy'"),
    ("sample: {method: uniform, n: 5, seed: 1, ranges: {atmosphere.turbulence.seed: [0, 9]}}",
     r"is a whole-number seed and cannot be sampled from a range; use seeds: \{n: 50, first: 1\}"),
    ("grid: {atmosphere.turbulence.seed: [1.5]}", r"got 1\.5; expected a whole number >= 0"),
    ("seeds: {n: 0}", r"seeds\.n \(line 2\): expected a positive whole number of seeds, got 0"),
    ("grid: {atmosphere.turbulence.seed: [1, 2]}\nseeds: 3", r"seeds \(line 3\): overlaps grid\.atmosphere\.turbulence\.seed"),
    ("base: {atmosphere: {turbulence: {intensity: light, sigma_w: 1.0}}}",
     r"base\.atmosphere\.turbulence\.intensity \(line 2\): case 0: give either a turbulence intensity"),
    ("base: {initial: {h: 300}, atmosphere: {turbulence: {intensity: severe}}}",
     r"case 0: turbulence presets are the medium/high-altitude model, defined above 2000 ft"),
])
def test_bad_uncertainty_input_is_refused_with_its_path(text, message):
    with pytest.raises(StudyError, match=message):
        parse_study(f"name: a\n{text}\n")


# ------------------------------------------------------------------ seeds on every backend, the report
def _seed_study(tmp_path):
    from clfstudy.study import load_study

    path = tmp_path / "seeds.yaml"
    path.write_text("name: seeds\n"
                    "grid: {atmosphere.turbulence.intensity: [light, moderate]}\n"
                    "seeds: {n: 3}\n"
                    "simulation: {t_end: 4.0, dt_out: 0.1, rtol: 1.0e-7, atol: 1.0e-9}\n")
    return load_study(path)


def test_seeds_give_the_same_series_on_serial_loky_and_dask(tmp_path, dask_scheduler):
    from pandas.testing import assert_frame_equal

    from clfstudy import store
    from clfstudy.run.runner import run_study

    study = _seed_study(tmp_path)
    a = run_study(study, tmp_path / "a", backend="serial")
    b = run_study(study, tmp_path / "b", backend="loky", jobs=2, batch_size=1)
    c = run_study(study, tmp_path / "c", backend="dask", scheduler=dask_scheduler)  # the session's cluster
    assert a.counts == b.counts == c.counts
    frames = [store.load(tmp_path / x).trajectories(columns=["t", "u_g", "w_g", "theta"]) for x in "abc"]
    assert_frame_equal(frames[0], frames[1], check_exact=True)
    assert_frame_equal(frames[0], frames[2], check_exact=True)
    f = frames[0]
    # one series per case, shared by both models; different seeds differ
    by_model = {m: g.sort_values(["case_id", "t"])["w_g"].to_numpy() for m, g in f.groupby("model", observed=True)}
    np.testing.assert_array_equal(by_model["simplified"], by_model["full"])
    cases = f[f["model"] == "full"].groupby("case_id", observed=True)["w_g"].apply(lambda s: round(float(s.iloc[-1]), 12))
    assert cases.nunique() == len(study.cases)


def test_seed_intervals_are_scipys_exact_intervals():
    from clfstudy.probability import exact_interval

    for k, n in ((0, 50), (3, 50), (25, 50), (50, 50), (1, 3)):
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        assert exact_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


@pytest.mark.slow  # a long trial (the slow tier)
def test_seed_pages_are_drawn_and_belief_axes_are_labelled(tmp_path):
    from clfstudy import store
    from clfstudy.report import build_report, make_context
    from clfstudy.report.cases import pass_fractions
    from clfstudy.run.runner import run_study

    study = _seed_study(tmp_path)
    run_study(study, tmp_path / "r", backend="serial")
    paths = build_report(tmp_path / "r", formats=("png",), strict=True)
    names = {p.stem for p in paths}
    assert {"seed_envelopes", "seed_pass"} <= names
    table = pass_fractions(make_context(store.load(tmp_path / "r")))
    assert set(table["group"]) == {"intensity light", "intensity moderate"}
    assert set(table["n"]) == {3}
    assert np.all((table["low"] <= table["fraction"]) & (table["fraction"] <= table["high"]))

    from clfstudy.report.context import find_axes
    import pandas as pd
    cases = pd.DataFrame({"case_id": ["a", "b"], "controller.aircraft.mass": [9200.0, 9300.0]})
    axis = find_axes(cases)["controller.aircraft.mass"]
    assert axis.title == "belief: mass [kg]" and axis.label == "belief: mass"
    assert axis.describe(9200.0) == "belief: mass = 9200 kg"
