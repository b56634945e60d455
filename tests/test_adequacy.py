"""Adequacy metrics against closed forms, on synthetic trajectories (no engine)."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from clfstudy import adequacy as ad

DT = 0.05
T_END = 31.4
DEG = math.pi / 180.0
TOL = ad.si_tolerances()


def make_traj(n=None, *, e_theta=None, e_pitch=None):
    """A smooth tracking run on t_k = k * DT: small, decaying errors."""
    t = np.arange(round(T_END / DT) + 1) * DT if n is None else np.arange(n) * DT
    theta_ref = 5 * DEG * np.sin(0.2 * t)
    e_th = 0.5 * DEG * np.exp(-t) if e_theta is None else e_theta(t)
    e_pi = -0.4 * DEG * np.exp(-0.8 * t) if e_pitch is None else e_pitch(t)
    theta = theta_ref + e_th
    pitch = 50 * DEG + e_pi
    return {
        "t": t,
        "v": 58.9 + np.sin(0.3 * t),
        "theta": theta,
        "alpha": 0.05 + 0.01 * np.sin(t),
        "q": 0.02 * np.cos(0.7 * t),
        "h": 5000.0 + 10.0 * t,
        "pitch": pitch,
        "dP": 0.02 + 0.005 * np.cos(0.5 * t),
        "dm": -0.03 + 0.01 * np.sin(0.4 * t),
        "e_theta": e_th,
        "e_pitch": e_pi,
        "V_clf": e_th**2 + e_pi**2,
        "dm_limited": np.zeros(len(t), dtype=bool),
        "dP_limited": np.zeros(len(t), dtype=bool),
        "dP_pos_limited": np.zeros(len(t), dtype=bool),
    }


def shifted(traj, channel, delta):
    out = {k: v.copy() for k, v in traj.items()}
    out[channel] = out[channel] + delta
    return out


def spectrum(eigs, n=ad.CANONICAL_TIMES, valid=None, fold=0.05):
    """A RunSpectrum with the same eigenvalues (sorted by real part) at n times."""
    lam = np.sort_complex(np.asarray(eigs, dtype=complex))
    ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    eig = np.where(ok[:, None], lam[None, :], np.nan + 0j)
    return ad.RunSpectrum(times=ad.canonical_times(T_END, n=max(n, ad.CANONICAL_TIMES))[:n],
                          eigenvalues=eig, fold=np.where(ok, fold, np.nan), valid=ok)


S_LOOP = [-4.0, -2.0, -1.0, complex(-0.5, 0.3), complex(-0.5, -0.3), 0.12]
"""Six closed-loop eigenvalues like S's on the nominal case: the cascade and the speed mode."""


def loop(eigs, n=ad.CANONICAL_TIMES, valid=None):
    """A LoopSpectrum with the same eigenvalues (sorted by real part) at the valid ones of n times."""
    lam = np.sort_complex(np.asarray(eigs, dtype=complex))
    ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    times = ad.canonical_times(T_END, n=max(n, ad.CANONICAL_TIMES))[:n]
    return ad.LoopSpectrum(times=times, eigenvalues=np.where(ok[:, None], lam[None, :], np.nan + 0j))


def pair(traj_s, traj_f, **kw):
    kw.setdefault("status_s", "completed")
    kw.setdefault("status_f", "completed")
    kw.setdefault("spectrum_s", spectrum([-4.0, -2.0, -1.0, -1.0]))
    kw.setdefault("spectrum_f", spectrum([-4.0, -2.1, -1.0, -0.7]))
    kw.setdefault("loop_s", loop(S_LOOP))
    kw.setdefault("loop_f", loop([-4.0, -2.1, -1.0, complex(-0.5, 0.3), complex(-0.5, -0.3), 0.13]))
    return ad.compare_pair(traj_s, traj_f, **kw)


# --------------------------------------------------------------------------- #
def test_si_tolerances_converts_units():
    assert TOL["theta"] == pytest.approx(1.5 * DEG, rel=1e-15)
    assert TOL["q"] == pytest.approx(2.0 * DEG, rel=1e-15)
    assert TOL["v"] == 1.54 and TOL["h"] == 30.0
    assert ad.si_tolerances({"h": 10})["h"] == 10.0


@pytest.mark.parametrize(
    "tolerances, match",
    [({"theta": 1.0}, "did you mean 'theta_deg'"), ({"h": -1.0}, "finite and > 0"),
     ({"v": "2"}, "positive number")],
)
def test_bad_tolerances_rejected(tolerances, match):
    with pytest.raises(ValueError, match=match):
        ad.si_tolerances(tolerances)


def test_bad_channel_and_status_rejected():
    traj = make_traj()
    with pytest.raises(ValueError, match="did you mean 'pitch'"):
        ad.b1_tolerance_box(traj, traj, channels=("pitc",))
    with pytest.raises(ValueError, match="unknown status of the full run 'crashed'"):
        pair(traj, traj, status_f="crashed")


def test_mismatched_grids_rejected():
    traj = make_traj()
    other = shifted(traj, "t", 0.01)
    with pytest.raises(ValueError, match="common output grid"):
        ad.b1_tolerance_box(traj, other)


def test_identical_runs_are_adequate_with_zero_b_metrics():
    traj = make_traj()
    row = pair(traj, traj)
    assert tuple(row) == ad.PAIR_COLUMNS
    for ch in ad.ALL_CHANNELS:
        assert row[f"B1_{ch}"] == 0.0
        assert row[f"B3_{ch}"] == 0.0
    assert row["B1"] == row["B2"] == row["B4"] == 0.0
    assert all(row[f"{c}_pass"] for c in ad.CHECKS)
    assert row["outcome_simplified"] == row["outcome_full"] == "tracking"
    assert row["transfer"] == "both_track" and row["verdict"] == "transfers"
    assert row["T3_n_times"] == ad.CANONICAL_TIMES and row["T3_excluded"] == 0
    assert row["T3_eig_re_full"][0] == [-4.0, -2.1, -1.0, -0.5, -0.5, 0.13]
    assert row["T3_shift"] == pytest.approx(0.1) and row["T3_margin_full"] == pytest.approx(0.13)
    assert row["T4_shift"] == pytest.approx(0.01) and row["T4_max_re_simplified"] == 0.12
    # the canonical (J_e) spectrum is a diagnostic beside them
    assert row["canonical_eig_re_full"][0] == [-4.0, -2.1, -1.0, -0.7]
    assert row["canonical_shift"] == pytest.approx(0.3) and row["canonical_margin_full"] == pytest.approx(0.7)
    assert row["canonical_max_re_full"] == -0.7 and row["canonical_n_times"] == ad.CANONICAL_TIMES
    assert row["near_fold"] is False and row["B5"] == 0.0
    assert row["bounded"] and row["equivalent"] and row["adequate"]
    assert row["reason"] == ""
    assert row["T2_first_limit_simplified"] is None and math.isnan(row["t_first_limit_full"])
    for key, value in row.items():
        if key in ad.LIST_COLUMNS:
            assert type(value) is list
        elif key.startswith("T2_first_limit_"):
            assert value is None
        else:
            assert type(value) in (float, int, bool, str), key


def test_constant_offset_gives_exact_b1_b2_and_zero_theil():
    traj = make_traj()
    c = 0.77 * DEG
    row = pair(traj, shifted(traj, "alpha", c))
    assert row["B1_alpha"] == pytest.approx(c / TOL["alpha"], rel=1e-12)
    assert row["B1"] == row["B1_alpha"]
    # the mean runs over the five default verdict channels
    assert row["B2"] == pytest.approx(math.sqrt((c / TOL["alpha"]) ** 2 / 5), rel=1e-12)
    # deviations from the initial value remove a constant offset
    assert row["B3_alpha"] == pytest.approx(0.0, abs=1e-12)
    assert row["B1_pass"] and row["B2_pass"]


def test_speed_is_a_verdict_channel_and_h_enters_only_when_listed():
    assert ad.DEFAULT_CHANNELS == ("theta", "pitch", "alpha", "q", "v")
    assert ad.INTERNAL_CHANNELS == ("h",)
    traj = make_traj()
    fast = pair(traj, shifted(traj, "v", 2.0 * TOL["v"]))  # F's speed 3.08 m/s above S's
    assert fast["B1_v"] == pytest.approx(2.0, rel=1e-12) and fast["B1"] == fast["B1_v"]
    assert not fast["B1_v_pass"] and not fast["B1_pass"] and not fast["adequate"]
    assert fast["verdict"] == "transfers_differs"
    narrowed = pair(traj, shifted(traj, "v", 2.0 * TOL["v"]), channels=("theta", "pitch", "alpha", "q"))
    assert narrowed["B1"] == 0.0 and narrowed["adequate"]
    other = shifted(traj, "h", 2.0 * TOL["h"])
    row = pair(traj, other)
    assert row["B1_h"] == pytest.approx(2.0, rel=1e-12)
    assert not row["B1_h_pass"] and row["B1_v_pass"] and row["B3_h_pass"]
    assert row["B1"] == 0.0 and row["adequate"]
    listed = pair(traj, other, channels=ad.DEFAULT_CHANNELS + ad.INTERNAL_CHANNELS)
    assert listed["B1"] == pytest.approx(2.0, rel=1e-12)
    assert not listed["B1_pass"] and not listed["adequate"]


def test_b2_over_listed_channels_and_controls_only_when_listed():
    traj = make_traj()
    c = 0.5 * DEG
    other = shifted(traj, "dm", c)
    default = ad.b1_tolerance_box(traj, other)
    assert default["B1_dm"] == pytest.approx(0.5, rel=1e-12)
    assert default["B1"] == 0.0
    listed = ad.b1_tolerance_box(traj, other, channels=ad.ALL_CHANNELS)
    assert listed["B1"] == pytest.approx(0.5, rel=1e-12)
    j = ad.b2_weighted_rms(traj, other, channels=ad.DEFAULT_CHANNELS + ("dm",))["B2"]
    assert j == pytest.approx(math.sqrt(0.25 / 6), rel=1e-12)
    assert not ad.b1_tolerance_box(traj, shifted(traj, "h", 31.0), channels=("h",))["B1_pass"]


def test_theil_pure_scaling_closed_form():
    n, periods, amp, g = 200, 4, 0.3, 0.2
    k = np.arange(n)
    y_s = 2.0 + amp * np.sin(2 * np.pi * periods * k / n)
    y_f = 2.0 + (1 + g) * (y_s - 2.0)
    u, bias, variance, covariance = ad.theil_decomposition(y_s, y_f)
    assert u == pytest.approx(g / (2 + g), rel=1e-12)
    assert bias == pytest.approx(0.0, abs=1e-12)
    assert variance == pytest.approx(1.0, rel=1e-12)
    assert covariance == pytest.approx(0.0, abs=1e-12)


def test_theil_offset_after_start_closed_form():
    """y_F = y_S + c for k >= 1 on a sinusoid over whole periods (sums known exactly)."""
    n, periods, amp, c = 200, 4, 0.3, 0.05
    y_s = amp * np.sin(2 * np.pi * periods * np.arange(n) / n)
    y_f = y_s + c * (np.arange(n) >= 1)
    traj_s = make_traj(n)
    traj_s["q"] = y_s
    traj_f = dict(traj_s, q=y_f)
    row = ad.b3_theil(traj_s, traj_f)
    frac = (n - 1) / n
    u = c * math.sqrt(frac) / (amp / math.sqrt(2) + math.sqrt(amp**2 / 2 + c**2 * frac))
    sd_s, sd_f = amp / math.sqrt(2), math.sqrt(amp**2 / 2 + c**2 * (n - 1) / n**2)
    mse = c**2 * frac
    assert row["B3_q"] == pytest.approx(u, rel=1e-12)
    assert row["B3_q_bias"] == pytest.approx(frac, rel=1e-12)
    assert row["B3_q_variance"] == pytest.approx((sd_f - sd_s) ** 2 / mse, rel=1e-9)
    assert row["B3_q_covariance"] == pytest.approx(1 - frac - (sd_f - sd_s) ** 2 / mse, rel=1e-6)
    assert row["B3_q_bias"] + row["B3_q_variance"] + row["B3_q_covariance"] == pytest.approx(1.0)


def test_theil_fails_on_a_different_shape():
    traj = make_traj()
    other = dict(traj, alpha=traj["alpha"][0] - (traj["alpha"] - traj["alpha"][0]))  # mirrored
    # a tolerance far below the signal: the textbook U, no floor
    row = ad.b3_theil(traj, other, tolerances={"alpha_deg": 1e-9})
    assert row["B3_alpha"] == pytest.approx(1.0, rel=1e-12)
    assert not row["B3_pass"]


# --------------------------------------------------------------------------- #
def frechet_brute(p, q):
    """The textbook memoised recursion, for comparison."""
    from functools import lru_cache

    @lru_cache(maxsize=None)
    def c(i, j):
        d = float(np.linalg.norm(p[i] - q[j]))
        if i == 0 and j == 0:
            return d
        if i == 0:
            return max(c(0, j - 1), d)
        if j == 0:
            return max(c(i - 1, 0), d)
        return max(min(c(i - 1, j), c(i - 1, j - 1), c(i, j - 1)), d)

    return c(len(p) - 1, len(q) - 1)


def test_frechet_parallel_lines():
    x = np.linspace(0, 5, 40)
    assert ad.discrete_frechet(np.c_[x, 0 * x], np.c_[x, 0 * x + 0.3]) == pytest.approx(0.3)


def test_frechet_time_shift_is_smaller_than_pointwise_max():
    p = np.c_[[0.0, 1, 2, 3, 3], np.zeros(5)]
    q = np.c_[[0.0, 0, 1, 2, 3], np.zeros(5)]
    assert np.max(np.linalg.norm(p - q, axis=1)) == 1.0
    assert ad.discrete_frechet(p, q) == 0.0


def test_frechet_detour_and_unequal_lengths():
    p = np.array([[0.0, 0.0], [2.0, 0.0]])
    q = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    assert ad.discrete_frechet(p, q) == pytest.approx(math.sqrt(2))
    assert ad.discrete_frechet(q, p) == pytest.approx(math.sqrt(2))
    assert ad.discrete_frechet(p[:1], q[:1]) == 0.0


def test_frechet_matches_brute_force():
    rng = np.random.default_rng(3)
    for n, m in [(1, 7), (7, 1), (5, 9), (12, 8), (10, 10)]:
        p, q = rng.standard_normal((n, 2)), rng.standard_normal((m, 2))
        assert ad.discrete_frechet(p, q) == pytest.approx(frechet_brute(p, q), rel=1e-14)


def test_frechet_of_curves_that_double_back():
    """Random walks with repeats and reversals: the pruned recursion equals the textbook one."""
    rng = np.random.default_rng(11)
    from clfstudy.adequacy.bounded import frechet

    for n, m in [(40, 40), (35, 50), (60, 20)]:
        p = np.cumsum(rng.standard_normal((n, 2)), axis=0)
        q = p[np.sort(rng.integers(0, n, m))] + 0.3 * rng.standard_normal((m, 2))
        exact = frechet_brute(p, q)
        assert ad.discrete_frechet(p, q) == pytest.approx(exact, rel=1e-14)
        # the pruned recursion alone, and the full one it falls back to, agree
        pruned, visited = frechet(p, q, 8, 1.0)
        full, _ = frechet(p, q, 8, 0.0)
        assert visited <= 2 * n * m and pruned == pytest.approx(exact, rel=1e-14)
        assert full == pytest.approx(exact, rel=1e-14)
    p = rng.standard_normal((8, 2))
    p[3, 1] = np.nan
    assert math.isnan(ad.discrete_frechet(p, p))


def test_b4_scaled_offset():
    traj = make_traj()
    row = ad.b4_frechet(traj, shifted(traj, "theta", 0.6 * TOL["theta"]))
    assert row["B4"] == pytest.approx(0.6, rel=1e-12)  # >= endpoint distance, = diagonal coupling
    assert row["B4_pass"]
    assert not ad.b4_frechet(traj, shifted(traj, "pitch", 2 * TOL["pitch"]))["B4_pass"]


# --------------------------------------------------------------------------- #
def test_t1_ignores_initial_transient_and_detects_loss_of_tracking():
    big_start = lambda t: np.where(t < 0.1 * T_END, 3 * TOL["theta"], 0.1 * TOL["theta"])
    lost = lambda t: np.where(t > 20, 2 * TOL["pitch"], 0.0)
    s = make_traj(e_theta=big_start)
    f = make_traj(e_pitch=lost)
    row = ad.t1_outcome(s, f, status_s="completed", status_f="completed")
    assert row == {"T1_pass": False}
    assert ad.tracking_outcome(f, status="completed", t_start=0.0, t_end=T_END, tol_theta=TOL["theta"],
                               tol_pitch=TOL["pitch"]) == "not_tracking"
    assert ad.t1_outcome(s, s, status_s="completed", status_f="completed")["T1_pass"]


def limited(traj, flag, t0, t1=math.inf):
    """The trajectory with ``flag`` set on t0 <= t < t1 (``dP_pos`` sets the nozzle's position
    flag and ``dP_limited`` with it, as the controller does)."""
    out = dict(traj)
    on = (traj["t"] >= t0) & (traj["t"] < t1)
    if flag == "dP_pos":
        out["dP_pos_limited"] = traj["dP_pos_limited"] | on
        out["dP_limited"] = traj["dP_limited"] | on
    else:
        out[flag] = traj[flag] | on
    return out


def test_first_limit_tells_the_nozzle_position_from_its_rate():
    traj = make_traj()
    assert ad.first_limit(traj)[0] is None and math.isnan(ad.first_limit(traj)[1])
    assert ad.first_limit(limited(traj, "dP_limited", 10.0)) == ("dP_rate", pytest.approx(10.0))
    assert ad.first_limit(limited(traj, "dP_pos", 12.0)) == ("dP", pytest.approx(12.0))
    assert ad.first_limit(limited(traj, "dm_limited", 3.0, 4.0)) == ("dm", pytest.approx(3.0))
    # the rate limit first, then the position limit: the rate limit is the first
    both = limited(limited(traj, "dP_limited", 5.0, 6.0), "dP_pos", 20.0)
    assert ad.first_limit(both) == ("dP_rate", pytest.approx(5.0))
    # a tie at one sample goes in the order of LIMIT_NAMES
    assert ad.first_limit(limited(limited(traj, "dP_pos", 7.0), "dm_limited", 7.0))[0] == "dm"


def test_t2_same_actuator_limit_history():
    traj = make_traj()
    horizon = traj["t"][-1]
    row = ad.t2_limits(traj, traj)
    assert row["T2_pass"] and row["T2_first_limit_simplified"] is None and row["T2_first_limit_full"] is None
    # F reaches the nozzle's position limit, S no limit (the nominal pair): fails
    nozzle = limited(traj, "dP_pos", 22.5)
    row = ad.t2_limits(traj, nozzle)
    assert not row["T2_pass"] and row["T2_first_limit_full"] == "dP"
    assert row["T2_t_first_limit_full"] == pytest.approx(22.5)
    assert not ad.t2_limits(nozzle, traj)["T2_pass"]
    # the same limit first, within 5 % of the horizon: passes; just beyond: fails
    inside = limited(traj, "dP_pos", 22.5 + 0.05 * horizon - 0.06)
    beyond = limited(traj, "dP_pos", 22.5 + 0.05 * horizon + 0.06)
    assert ad.t2_limits(nozzle, inside)["T2_pass"]
    assert not ad.t2_limits(nozzle, beyond)["T2_pass"]
    # a different limit first at the same time: fails
    assert not ad.t2_limits(nozzle, limited(traj, "dP_limited", 22.5))["T2_pass"]
    assert not ad.t2_limits(nozzle, limited(traj, "dm_limited", 22.5))["T2_pass"]
    # in the pair row: the columns, the flag, and t_first_limit of each run
    row = pair(traj, nozzle)
    assert (row["T2_first_limit_simplified"], row["T2_first_limit_full"], row["T2_pass"]) == (None, "dP", False)
    assert row["t_first_limit_full"] == pytest.approx(22.5) and math.isnan(row["t_first_limit_simplified"])
    assert row["verdict"] == "transfers_differs"
    with pytest.raises(KeyError, match="dP_pos_limited"):
        ad.t2_limits({k: v for k, v in traj.items() if k != "dP_pos_limited"}, traj)


def test_b5_same_margin_to_the_tolerance():
    assert ad.b5_margin(0.97, 0.21) == {"B5": pytest.approx(0.76), "B5_pass": False}
    assert ad.b5_margin(0.5, 0.9)["B5_pass"] and ad.b5_margin(0.2, 0.7)["B5_pass"]
    assert not ad.b5_margin(math.nan, 0.1)["B5_pass"]
    # in the pair: S tracks at 0.1 of the tolerance, F at 0.9, bounded alike otherwise
    s = make_traj(e_theta=lambda t: 0.1 * TOL["theta"] + 0 * t, e_pitch=lambda t: 0 * t)
    f = make_traj(e_theta=lambda t: 0.9 * TOL["theta"] + 0 * t, e_pitch=lambda t: 0 * t)
    f["theta"] = s["theta"]  # the tracking errors alone differ (their columns are the judge's)
    row = pair(s, f)
    assert row["B5"] == pytest.approx(0.8) and not row["B5_pass"]
    assert row["B1_pass"] and row["B2_pass"] and row["B3_pass"]
    assert row["bounded"] is False and row["verdict"] == "transfers_differs"
    assert "B5" in ad.checks_of("bounded") and "B4" in ad.checks_of("reported")


def test_t3_signature_shift_and_margin_from_known_eigenvalues():
    s = loop([-4.0, -2.0, complex(-1.0, 0.5), complex(-1.0, -0.5), 5e-4, 0.12])
    f = loop([-4.0, -2.0, complex(-0.4, 0.5), complex(-0.4, -0.5), -5e-4, 0.15])
    row = ad.t3_signature(s, f)
    assert row["T3_pass"] and row["T3_n_times"] == ad.CANONICAL_TIMES
    assert row["T3_eig_im_simplified"][0] == [0.0, 0.0, -0.5, 0.5, 0.0, 0.0]  # sorted by Re, then Im
    assert row["T3_shift"] == pytest.approx(0.6, rel=1e-12)
    assert row["T3_margin_simplified"] == pytest.approx(5e-4) and row["T3_margin_full"] == pytest.approx(5e-4)
    # the altitude's eigenvalue (about 5e-4 1/s) on either side of 0 does not flip the count; a
    # speed mode that turns stable does
    stable = ad.t3_signature(s, loop([-4.0, -2.0, -1.0, -1.0, 5e-4, -0.05]))
    assert not stable["T3_pass"]


def test_t3_compares_only_times_valid_in_both_runs():
    n = ad.CANONICAL_TIMES
    valid_f = np.arange(n) < 10  # e.g. the nozzle at its limit after the tenth time
    s = loop(S_LOOP)
    f = loop(S_LOOP, valid=valid_f)
    row = ad.t3_signature(s, f)
    assert (row["T3_n_times"], row["T3_excluded"], row["T3_pass"]) == (10, n - 10, True)
    assert row["T3_times"] == pytest.approx(list(s.times[:10]))
    assert len(row["T3_eig_re_full"]) == 10 and len(row["T3_eig_re_full"][0]) == 6
    few = ad.t3_signature(s, loop(S_LOOP, valid=np.arange(n) < ad.MIN_EVIDENCE - 1))
    assert few["T3_pass"] is None and few["T3_n_times"] == ad.MIN_EVIDENCE - 1
    none = ad.t3_signature(s, loop(S_LOOP, valid=np.zeros(n)))
    assert (none["T3_n_times"], none["T3_excluded"], none["T3_pass"]) == (0, n, None)
    assert math.isnan(none["T3_shift"]) and none["T3_times"] == []
    traj = make_traj()
    row = pair(traj, traj, loop_f=loop(S_LOOP, valid=np.zeros(n)))
    assert row["reason"] == ad.too_few_times(0) and row["equivalent"] is None
    assert row["T4_pass"] is None and math.isnan(row["T4_shift"])
    assert row["adequate"] is None and row["verdict"] == "transfers_unchecked"
    assert ad.t3_signature(s, None)["T3_pass"] is None
    with pytest.raises(ValueError, match="not at the same times"):
        ad.t3_signature(s, loop(S_LOOP, n=n - 1))


def test_t3_dead_band():
    assert ad.ETA == 0.01
    lam = np.array([[-1.0, 0.5 * ad.ETA, -0.5 * ad.ETA, 2 * ad.ETA, -2 * ad.ETA]], dtype=complex)
    assert ad.signature_counts(lam).tolist() == [[2, 2, 1]]
    assert ad.signature_counts(np.full((1, 4), np.nan + 0j)).tolist() == [[-1, -1, -1]]
    with pytest.raises(ValueError, match="shape"):
        ad.signature_counts(np.zeros(4))


def test_canonical_times():
    times = ad.canonical_times(31.4)
    assert times.shape == (ad.CANONICAL_TIMES,) and ad.CANONICAL_TIMES >= 24
    assert times[0] == pytest.approx(0.05 * 31.4) and times[-1] == pytest.approx(0.95 * 31.4)
    assert np.allclose(np.diff(times), np.diff(times)[0])
    with pytest.raises(ValueError, match=">= 24"):
        ad.canonical_times(31.4, n=5)


def test_t4_same_unstable_growth():
    n = ad.CANONICAL_TIMES
    ramp = np.linspace(0.11, 0.16, n)  # S's speed mode along the nominal run

    def growing(top, valid=None):
        eig = np.tile(np.array([-4.0, -2.0, -1.0, -1.0, 5e-4, 0.0], dtype=complex), (n, 1))
        eig[:, -1] = top
        if valid is not None:
            eig[~np.asarray(valid)] = np.nan
        return ad.LoopSpectrum(times=ad.canonical_times(T_END), eigenvalues=eig)

    s = growing(ramp)
    row = ad.t4_growth(s, growing(ramp + 0.04))  # within 0.25 * 0.16 + 0.01 = 0.05
    assert row["T4_shift"] == pytest.approx(0.04) and row["T4_pass"]
    assert row["T4_max_re_simplified"] == pytest.approx(0.16) and row["T4_max_re_full"] == pytest.approx(0.20)
    fails = ad.t4_growth(s, growing(ramp + 0.06))
    assert fails["T4_shift"] == pytest.approx(0.06) and not fails["T4_pass"]
    assert not ad.t4_growth(s, growing(np.full(n, 0.34)))["T4_pass"]  # a large CY_dm
    # no growth in S (the altitude's 5e-4 the largest): the absolute part of the threshold, 0.01 1/s
    calm = growing(np.full(n, -0.3))
    assert ad.t4_growth(calm, growing(np.full(n, 0.008)))["T4_pass"]
    assert not ad.t4_growth(calm, growing(np.full(n, 0.02)))["T4_pass"]
    # a larger growth at a time not valid in S does not count
    half = np.arange(n) < 12
    row = ad.t4_growth(growing(ramp, valid=half), growing(np.where(half, ramp, 0.9)))
    assert row["T4_pass"] and row["T4_max_re_full"] == pytest.approx(ramp[11])
    none = ad.t4_growth(s, None)
    assert math.isnan(none["T4_max_re_full"]) and none["T4_pass"] is None  # nothing compared
    with pytest.raises(ValueError, match="eigenvalues must have shape"):
        ad.LoopSpectrum(times=s.times, eigenvalues=np.zeros((3, 6)))


def test_canonical_diagnostic_and_near_fold_stay_outside_the_verdict():
    traj = make_traj()
    s = spectrum([-4.0, -2.0, -1.0, -1.0])
    unstable = spectrum([-4.0, -2.0, -1.0, 44.0], fold=0.01)  # next to the fold of (5)
    row = pair(traj, traj, spectrum_s=s, spectrum_f=unstable)
    assert row["canonical_max_re_full"] == 44.0 and row["canonical_shift"] == pytest.approx(45.0)
    assert row["near_fold"] is True and row["fold_margin_full"] == pytest.approx(0.01)
    assert row["adequate"] and row["verdict"] == "transfers"
    assert pair(traj, traj, spectrum_s=None, spectrum_f=None)["near_fold"] is None
    none = ad.canonical_figures(s, None)
    assert none["canonical_n_times"] == 0 and none["canonical_max_re_simplified"] == -1.0


def test_t5_damped_oscillation_count_closed_form():
    e0, z, w = 1.0 * DEG, 0.3, 2.0
    # extrema of e0 exp(-z t) cos(w t) at t_k = (k pi - atan(z/w)) / w, k >= 1, each after a crossing
    ks = np.arange(1, 100)
    t_k = (ks * np.pi - math.atan(z / w)) / w
    peaks = np.exp(-z * t_k) * w / math.hypot(w, z)
    expected = int(np.sum((peaks > ad.OVERSHOOT_FRACTION) & (t_k < T_END)))
    assert expected == 6
    assert np.min(np.abs(peaks - ad.OVERSHOOT_FRACTION)) > 0.005  # margin over sampling error
    traj = make_traj(e_theta=lambda t: e0 * np.exp(-z * t) * np.cos(w * t),
                     e_pitch=lambda t: 1e-9 * np.sin(3 * t))  # zero initial error, wiggles below floor
    assert ad.significant_overshoots(traj["e_theta"], tolerance=TOL["theta"]) == expected
    assert ad.significant_overshoots(traj["e_pitch"], tolerance=TOL["pitch"]) == 0
    # the error cut to 0 just before the crossing that starts overshoot j + 1 has j overshoots;
    # one fewer than S still passes, two fewer fails
    crossing = lambda j: (np.pi / 2 + j * np.pi) / w
    fewer = lambda n_less: make_traj(
        e_theta=lambda t: e0 * np.exp(-z * t) * np.cos(w * t)
        * (t < crossing(expected - n_less) - 0.1),
        e_pitch=lambda t: 0 * t)
    row1 = ad.t5_overshoots(traj, fewer(1))
    assert (row1["T5_overshoots_simplified"], row1["T5_overshoots_full"], row1["T5_pass"]) == (6, 5, True)
    row2 = ad.t5_overshoots(traj, fewer(2))
    assert (row2["T5_overshoots_full"], row2["T5_pass"]) == (4, False)


def test_t5_floor_and_a_start_on_the_reference():
    assert ad.OVERSHOOT_FRACTION * ad.OVERSHOOT_REFERENCE_FLOOR == pytest.approx(0.005)
    # noise around the reference, 1e-3 tolerance: below the floor's 5e-3 tolerance, no overshoot
    wiggle = 1e-3 * TOL["theta"] * np.sin(np.linspace(0, 60, 600))
    assert ad.significant_overshoots(wiggle, tolerance=TOL["theta"]) == 0
    assert ad.significant_overshoots(10 * wiggle, tolerance=TOL["theta"]) > 10
    # both runs start on the reference (|e0| < 0.1 tol on both channels): T5 compares nothing
    calm = make_traj(e_theta=lambda t: 0 * t, e_pitch=lambda t: 0 * t)
    busy = make_traj(e_theta=lambda t: 0.03 * TOL["theta"] * np.sin(3 * t), e_pitch=lambda t: 0 * t)
    row = ad.t5_overshoots(calm, busy)
    assert row["T5_pass"] and row["T5_reason"] == ad.ON_REFERENCE and row["T5_overshoots_full"] > 1
    assert ad.ON_REFERENCE in pair(calm, busy)["reason"]
    # with an initial error the same counts fail
    off = make_traj(e_theta=lambda t: 0.2 * TOL["theta"] * np.cos(3 * t), e_pitch=lambda t: 0 * t)
    row = ad.t5_overshoots(make_traj(e_pitch=lambda t: 0 * t), off)
    assert not row["T5_pass"] and row["T5_reason"] == ""


def test_performance_ratio_floor():
    assert ad.performance_ratio(1e-12, 0.5) == pytest.approx(500.0)
    assert ad.performance_ratio(0.2, 0.5) == pytest.approx(2.5)
    assert ad.performance_ratio(0.0, 0.0) == 0.0
    assert math.isnan(ad.performance_ratio(math.nan, 0.5))


def test_t5_monotone_decay_has_no_overshoot():
    assert ad.significant_overshoots(np.exp(-np.linspace(0, 10, 200)), tolerance=TOL["theta"]) == 0


# --------------------------------------------------------------------------- #
def test_failed_full_run_is_reported_not_raised():
    s = make_traj()
    f = {k: v[:250] for k, v in s.items()}
    row = pair(s, f, status_f="departed", message_f="v < 10 m/s at t=12.45 s",
               spectrum_f=spectrum([-4.0, -2.0, -1.0, -1.0], valid=np.arange(ad.CANONICAL_TIMES) < 9),
               loop_f=loop(S_LOOP, valid=np.arange(ad.CANONICAL_TIMES) < 9))
    assert row["reason"] == "full: departed (v < 10 m/s at t=12.45 s)"
    assert row["status_full"] == "departed"
    assert row["B1"] == 0.0 and row["B2"] == 0.0  # common prefix is identical
    assert row["B1_pass"] and not row["T1_pass"]
    assert not (row["bounded"] or row["equivalent"] or row["adequate"])
    both = pair(s, s, status_s="error", message_s="boom", status_f="solver_failed")
    assert both["reason"] == "simplified: error (boom); full: solver_failed"
    assert not both["adequate"]
    import pandas as pd

    table = pd.DataFrame([pair(s, s), row, both])
    assert list(table.columns) == list(ad.PAIR_COLUMNS)
    assert table["adequate"].tolist() == [True, False, False]


@pytest.mark.parametrize("n", [0, 1])
def test_short_trajectories_give_nan_and_false(n):
    s = make_traj(n)
    row = pair(s, s, status_s="error", status_f="error", spectrum_s=None, spectrum_f=None, loop_s=None,
               loop_f=None)
    for key in ("B1", "B2", "B4", "B5", "B1_theta", "B3_theta", "T4_shift", "canonical_shift"):
        assert math.isnan(row[key])
    assert not any(row[f"{c}_pass"] for c in ad.CHECKS)
    assert not any(row[f"B1_{ch}_pass"] or row[f"B3_{ch}_pass"] for ch in ad.ALL_CHANNELS)
    assert row["adequate"] is False and ad.too_few_times(0) in row["reason"]
    assert tuple(row) == ad.PAIR_COLUMNS
    completed = pair(s, make_traj(), spectrum_s=None, loop_s=None)
    assert math.isnan(completed["B1"]) and not completed["adequate"]


def test_nan_in_trajectory_never_passes():
    s = make_traj()
    f = shifted(s, "theta", np.where(np.arange(len(s["t"])) == 300, np.nan, 0.0))
    row = pair(s, f)
    assert math.isnan(row["B1_theta"]) and not row["B1_pass"] and not row["bounded"]


def test_check_registry_matches_columns():
    assert set(ad.CHECKS) == set(ad.CHECK_DESCRIPTIONS) == set(ad.CHECK_FUNCTIONS)
    assert ad.checks_of("bounded") == ("B1", "B2", "B3", "B5")
    assert ad.checks_of("equivalent") == ("T1", "T2", "T3", "T4", "T5")
    with pytest.raises(ValueError, match="did you mean 'bounded'"):
        ad.checks_of("bound")
    for check in ad.CHECKS:
        assert f"{check}_pass" in ad.PAIR_COLUMNS
    assert len(set(ad.PAIR_COLUMNS)) == len(ad.PAIR_COLUMNS)
    assert list(itertools.islice(ad.PAIR_COLUMNS, 3)) == ["status_simplified", "status_full", "reason"]


def test_theil_floor_ignores_round_off_on_a_held_channel():
    """A channel the controller holds (deviations at round-off) is judged in tolerance units."""
    traj = make_traj()
    n = len(traj["t"])
    held = np.full(n, 0.8)
    noise = held + 1e-16 * np.sin(np.arange(n))
    textbook = ad.theil_decomposition(held + 2e-16 * np.cos(np.arange(n)), noise)[0]
    assert textbook > 0.1  # noise over noise
    row = ad.b3_theil(dict(traj, pitch=held + 2e-16 * np.cos(np.arange(n))), dict(traj, pitch=noise))
    assert row["B3_pitch"] < 1e-12
    assert row["B3_pass"]
