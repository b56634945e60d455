"""The adequacy checks v4 against known answers, some from the independent SciPy path.

The reference runs (:mod:`clfstudy.reference`: the spec's equations in plain Python through
``solve_ivp``, phi by ``brentq``) share nothing with the engine but the resolved case; the
figures each test derives from them (tracking errors, the nozzle at its limit, the speed
difference) are computed here from the states, not by the adequacy package.
"""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from clfstudy import adequacy
from clfstudy.run.pipeline import run_case, run_loop, run_spectrum
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.engine import simulate
from clfstudy.sim.reference import simulate_reference
from clfstudy.study import study_from_mapping

TOL = adequacy.si_tolerances()


def _reference_figures(case, model):
    """Tracking error, speed and the first time the nozzle sits at its position limit, from a
    SciPy run of the spec's equations."""
    pr = resolve(case)
    ref = simulate_reference(pr, model, rtol=1e-10, atol=1e-10)
    t, y = ref["t"], ref["y"]
    theta_r = pr.theta_m * (1 + np.sin(pr.omega * t))
    e_theta, e_pitch = y[:, 1] - theta_r, y[:, 1] + y[:, 2] - pr.pitch_ref
    late = t >= 0.1 * pr.t_end
    error = np.maximum(np.abs(e_theta) / TOL["theta"], np.abs(e_pitch) / TOL["pitch"])[late].max()
    at_limit = np.flatnonzero(np.abs(y[:, 5]) >= pr.dP_max * (1 - 1e-6))
    return {"status": ref["status"], "track_error": float(error), "v": y[:, 0],
            "t_nozzle": float(t[at_limit[0]]) if len(at_limit) else math.nan}


def _pair(tree):
    """The pair row of one case tree (merged over the nominal case) with the default settings."""
    return run_case(SimpleNamespace(case_id="k", tree=tree, inputs={})).pair


def test_nominal_pair_transfers_but_differs():
    """One period of the nominal case: both track, F's nozzle reaches its limit and S's does not
    (T2), and F's speed leaves S's by more than the 1.54 m/s tolerance (B1_v > 1)."""
    row = _pair({})
    ref_s, ref_f = (_reference_figures({}, m) for m in ("simplified", "full"))
    assert ref_s["track_error"] <= 1 and ref_f["track_error"] <= 1  # both track (SciPy)
    assert math.isnan(ref_s["t_nozzle"]) and ref_f["t_nozzle"] == pytest.approx(22.5, abs=0.1)
    speed_apart = float(np.max(np.abs(ref_f["v"] - ref_s["v"]))) / TOL["v"]
    assert speed_apart > 1
    assert row["transfer"] == "both_track" and row["verdict"] == "transfers_differs"
    assert (row["T2_first_limit_simplified"], row["T2_first_limit_full"], row["T2_pass"]) == (None, "dP", False)
    assert row["t_first_limit_full"] == pytest.approx(ref_f["t_nozzle"], abs=0.1)
    assert row["B1_v"] == pytest.approx(speed_apart, rel=1e-3) and not row["B1_v_pass"]
    assert row["B5"] == pytest.approx(abs(ref_f["track_error"] - ref_s["track_error"]), abs=1e-3)
    assert row["bounded"] is False and row["equivalent"] is False


def test_45315_newtons_is_unconservative():
    """At 45,315 N S tracks and F does not (SciPy): the design looked fine on S and fails on F."""
    tree = {"engine": {"thrust": 45315.0}}
    ref_s, ref_f = (_reference_figures(tree, m) for m in ("simplified", "full"))
    assert ref_s["track_error"] <= 1 < ref_f["track_error"]
    row = _pair(tree)
    assert row["outcome_simplified"] == "tracking" and row["outcome_full"] != "tracking"
    assert row["transfer"] == row["verdict"] == "unconservative"  # S tracks, F does not
    assert row["track_error_full"] == pytest.approx(ref_f["track_error"], rel=1e-3)
    assert row["B5"] > adequacy.B5_LIMIT and not row["B5_pass"]


def test_at_cy_dm_zero_f_is_s_and_every_both_tracking_pair_transfers():
    """With CY_dm = 0 the full model is the simplified one: every pair that tracks transfers (or is
    unchecked with too few valid times), B5 = 0, and no pair is unconservative or conservative,
    at thrusts inside and outside the tracking band, over one and two periods."""
    study = study_from_mapping({"name": "k", "base": {"aircraft": {"CY_dm": 0.0}},
                                "grid": {"engine.thrust": [44800.0, 45100.0, 45200.0, 45315.0, 45362.0, 47000.0],
                                         "simulation.t_end": [31.4, 62.8]}})
    verdicts = []
    for case in study.cases:
        row = run_case(case, models=study.models, tolerances=study.tolerances, channels=study.channels).pair
        assert row["B5"] == 0.0 and row["B1"] == 0.0 and row["T3_shift"] == 0.0, case.inputs
        assert row["transfer"] in ("both_track", "neither"), case.inputs
        if row["transfer"] == "both_track":
            assert row["verdict"] in ("transfers", "transfers_unchecked"), (case.inputs, row["reason"])
            assert (row["verdict"] == "transfers_unchecked") == (row["T3_n_times"] < adequacy.MIN_EVIDENCE)
        verdicts.append(row["verdict"])
    assert verdicts.count("transfers") >= 4 and "fails_on_both" in verdicts  # both sides of the band


def test_simplified_against_itself_at_a_tenth_of_the_tolerances_is_adequate():
    """The null check: S against S at rtol/10 is adequate, every B-figure, B5, T3_shift and
    T4_shift <= 1e-3."""
    pr = resolve({})
    tight = resolve({"simulation": {"rtol": pr.rtol / 10, "atol": pr.atol / 10}})
    a, b = simulate(pr, "simplified"), simulate(tight, "simplified")
    row = adequacy.compare_pair(a.columns, b.columns, status_s=a.status, status_f=b.status,
                                loop_s=run_loop(pr, a), loop_f=run_loop(tight, b),
                                spectrum_s=run_spectrum(pr, a), spectrum_f=run_spectrum(tight, b))
    assert row["adequate"] and row["bounded"] and row["equivalent"]
    b_figures = [k for k in row if k.startswith(("B1", "B2", "B3", "B4", "B5")) and not k.endswith("_pass")
                 and not k.endswith(("_bias", "_variance", "_covariance"))]
    assert len(b_figures) >= 20
    for key in b_figures:
        assert row[key] <= 1e-3, key
    assert row["T3_shift"] <= 1e-3 and row["T4_shift"] <= 1e-3
    assert row["T3_n_times"] == adequacy.CANONICAL_TIMES and row["T3_excluded"] == 0
    # the speed mode of A_cl, unstable all along (the zero dynamics of S), alike in both runs
    assert 0.1 < row["T4_max_re_simplified"] < 0.2
    assert row["canonical_max_re_simplified"] == pytest.approx(-1.0, abs=1e-6)  # the gains of J_e
    assert row["transfer"] == "both_track" and row["verdict"] == "transfers"


def _reference_outcome(pr, model):
    """The outcome and track_error of one run from its SciPy reference (the spec's classes);
    None where the reference cannot follow the run (its brentq finds no phi once (5) has no root
    on the branch, where the engine clamps phi)."""
    try:
        ref = simulate_reference(pr, model, rtol=1e-10, atol=1e-10)
    except ValueError:
        return None
    t, y = ref["t"], ref["y"]
    theta_r = pr.theta_m * (1 + np.sin(pr.omega * t))
    late = t >= 0.1 * pr.t_end
    error = float(np.max(np.maximum(np.abs(y[:, 1] - theta_r) / TOL["theta"],
                                    np.abs(y[:, 1] + y[:, 2] - pr.pitch_ref) / TOL["pitch"])[late]))
    if ref["status"] != "completed":
        return "not_tracking", math.nan
    return ("tracking" if error <= 1.0 else "lost"), error


@pytest.mark.parametrize("base", [{}, {"engine": {"failure": {"t": 28.0, "fraction": 0.5}}}])
def test_transfer_outcomes_and_b5_match_the_scipy_reference(base):
    """Thrusts in and out of each model's band, CY_dm = 0 and 0.6, one and two periods (and a
    thrust failure to 50 %): each pair's transfer class and B5 as the reference's runs give them."""
    study = study_from_mapping({"name": "k", "base": base,
                                "grid": {"engine.thrust": [44800.0, 45200.0, 45315.0, 46500.0],
                                         "aircraft.CY_dm": [0.0, 0.6], "simulation.t_end": [31.4, 62.8]}})
    classes, compared = set(), 0
    for case in study.cases:
        pr = resolve(case.tree)
        refs = [_reference_outcome(pr, m) for m in ("simplified", "full")]
        if None in refs:
            continue
        compared += 1
        (out_s, err_s), (out_f, err_f) = refs
        row = run_case(case, models=study.models, tolerances=study.tolerances, channels=study.channels).pair
        tracks = (out_s == "tracking", out_f == "tracking")
        assert (row["outcome_simplified"] == "tracking", row["outcome_full"] == "tracking") == tracks, case.inputs
        expected = {(True, True): "both_track", (True, False): "unconservative",
                    (False, True): "conservative", (False, False): "neither"}[tracks]
        assert row["transfer"] == expected, case.inputs
        if expected != "both_track":
            assert row["verdict"] == {"neither": "fails_on_both"}.get(expected, expected)
        if math.isfinite(err_s) and math.isfinite(err_f):
            assert row["B5"] == pytest.approx(abs(err_f - err_s), abs=2e-3), case.inputs
        classes.add(expected)
    # after a thrust failure to 50 % every run loses tracking, and the reference follows only
    # some of them (phi ceases to exist)
    assert compared >= (4 if base else len(study.cases) // 2), compared
    assert len(classes) >= (1 if base else 2), classes


@pytest.mark.parametrize("tree", [{}, {"limits": {"dP_rate_max_deg_s": 2.0}}])
def test_trajectory_flags_tell_the_nozzle_position_limit_from_its_rate(tree):
    """dP_pos_limited: the nozzle sits at its position limit; dP_limited without it: the rate law
    was clipped at the rate limit (a slow nozzle reaches it first)."""
    pr = resolve(tree)
    run = simulate(pr, "full")
    pos, either = run["dP_pos_limited"], run["dP_limited"]
    assert (either | ~pos).all()  # the position flag is one of the nozzle's limits
    assert (np.abs(run["dP"][pos]) >= pr.dP_max * (1 - 1e-9)).all() and (run["dP_rate"][pos] == 0).all()
    rate = either & ~pos
    assert np.allclose(np.abs(run["dP_rate"][rate]), pr.dP_rate_max, rtol=1e-12)
    name, _ = adequacy.first_limit(run.columns)
    assert name == ("dP" if not tree else "dP_rate")
    assert pos.any() if not tree else rate.any()
