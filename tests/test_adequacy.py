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
    }


def shifted(traj, channel, delta):
    out = {k: v.copy() for k, v in traj.items()}
    out[channel] = out[channel] + delta
    return out


def stable_jacobians(eigs, n=ad.JACOBIAN_TIMES, seed=0):
    """n copies of a non-normal real 5x5 matrix with the given eigenvalues."""
    rng = np.random.default_rng(seed)
    blocks = np.zeros((5, 5))
    k = 0
    for lam in eigs:
        if isinstance(lam, complex):
            blocks[k : k + 2, k : k + 2] = [[lam.real, lam.imag], [-lam.imag, lam.real]]
            k += 2
        else:
            blocks[k, k] = lam
            k += 1
    s = np.eye(5) + 0.3 * rng.standard_normal((5, 5))
    a = s @ blocks @ np.linalg.inv(s)
    return np.repeat(a[None], n, axis=0)


def pair(traj_s, traj_f, **kw):
    kw.setdefault("status_s", "completed")
    kw.setdefault("status_f", "completed")
    kw.setdefault("jacobians_s", stable_jacobians([complex(-1, 2), -3.0, -0.5, -2.0]))
    kw.setdefault("jacobians_f", stable_jacobians([complex(-1, 2), -3.0, -0.5, -2.0], seed=1))
    kw.setdefault("ftle_s", -0.4)
    kw.setdefault("ftle_f", -0.5)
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
    assert row["T1_outcome_simplified"] == row["T1_outcome_full"] == "tracking"
    assert row["T3_signature_simplified"] == ";".join(["5,0,0"] * ad.JACOBIAN_TIMES)
    assert row["bounded"] and row["equivalent"] and row["adequate"]
    assert row["reason"] == ""
    for value in row.values():
        assert type(value) in (float, int, bool, str)


def test_constant_offset_gives_exact_b1_b2_and_zero_theil():
    traj = make_traj()
    c = 0.77
    row = pair(traj, shifted(traj, "v", c))
    assert row["B1_v"] == pytest.approx(c / 1.54, rel=1e-12)
    assert row["B1"] == row["B1_v"]
    assert row["B2"] == pytest.approx(math.sqrt((c / 1.54) ** 2 / 6), rel=1e-12)
    # deviations from the initial value remove a constant offset
    assert row["B3_v"] == pytest.approx(0.0, abs=1e-12)
    assert row["B1_pass"] and row["B2_pass"]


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
    assert j == pytest.approx(math.sqrt(0.25 / 7), rel=1e-12)
    assert not ad.b1_tolerance_box(traj, shifted(traj, "h", 31.0))["B1_pass"]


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


def test_b4_scaled_offset_and_speed():
    import time

    traj = make_traj()
    row = ad.b4_frechet(traj, shifted(traj, "theta", 0.6 * TOL["theta"]))
    assert row["B4"] == pytest.approx(0.6, rel=1e-12)  # >= endpoint distance, = diagonal coupling
    assert row["B4_pass"]
    start = time.perf_counter()
    ad.b4_frechet(traj, shifted(traj, "pitch", 2 * TOL["pitch"]))
    assert time.perf_counter() - start < 1.0


# --------------------------------------------------------------------------- #
def test_t1_ignores_initial_transient_and_detects_loss_of_tracking():
    big_start = lambda t: np.where(t < 0.1 * T_END, 3 * TOL["theta"], 0.1 * TOL["theta"])
    lost = lambda t: np.where(t > 20, 2 * TOL["pitch"], 0.0)
    s = make_traj(e_theta=big_start)
    f = make_traj(e_pitch=lost)
    row = ad.t1_outcome(s, f, status_s="completed", status_f="completed")
    assert row == {"T1_outcome_simplified": "tracking", "T1_outcome_full": "not_tracking",
                   "T1_pass": False}
    assert ad.t1_outcome(s, s, status_s="completed", status_f="completed")["T1_pass"]


def test_t2_bound_and_decay_closed_form():
    lam = 0.2
    s = make_traj(e_theta=lambda t: TOL["theta"] * np.exp(-lam * t), e_pitch=lambda t: 0 * t)
    f = make_traj(e_theta=lambda t: 0 * t + 2 * TOL["theta"], e_pitch=lambda t: 0 * t)
    row = ad.t2_attractor(s, f)
    n = len(s["t"])
    window = math.ceil(n / 10)
    assert row["T2_V_final_simplified"] == pytest.approx(math.exp(-2 * lam * s["t"][n - window]))
    assert row["T2_decay_simplified"] == pytest.approx(-2 * lam, rel=1e-5)
    assert row["T2_V_final_full"] == pytest.approx(4.0)
    assert row["T2_decay_full"] == pytest.approx(0.0, abs=1e-12)
    assert not row["T2_pass"]
    assert ad.t2_attractor(f, f)["T2_pass"]  # both outside the bound alike
    assert ad.t2_attractor(s, s)["T2_pass"]


def test_t3_signature_from_known_eigenvalues():
    a = stable_jacobians([complex(-1, 2), -3.0, 0.0, 0.5])
    b = stable_jacobians([complex(-1, 2), -3.0, -0.5, 0.5])
    same = ad.t3_stability(a, a[:7])
    assert same["T3_signature_simplified"] == ";".join(["3,1,1"] * 12)
    assert same["T3_signature_full"] == ";".join(["3,1,1"] * 7)
    assert (same["T3_compared"], same["T3_mismatches"], same["T3_pass"]) == (7, 0, True)
    diff = ad.t3_stability(a, b)
    assert diff["T3_signature_full"].split(";")[0] == "4,0,1"
    assert (diff["T3_compared"], diff["T3_mismatches"], diff["T3_pass"]) == (12, 12, False)
    none = ad.t3_stability(a, None)
    assert none["T3_signature_full"] == "" and not none["T3_pass"]


def test_t3_dead_band():
    jac = np.diag([-1.0, 0.5 * ad.ETA, -0.5 * ad.ETA, 2 * ad.ETA, -2 * ad.ETA])[None]
    assert ad.stability_counts(jac).tolist() == [[2, 2, 1]]
    bad = np.full((1, 5, 5), np.nan)
    assert ad.stability_counts(bad).tolist() == [[-1, -1, -1]]
    assert ad.t3_stability(bad, bad)["T3_mismatches"] == 1
    with pytest.raises(ValueError, match="shape"):
        ad.stability_counts(np.zeros((5, 5)))


def test_jacobian_times():
    times = ad.jacobian_times(31.4)
    assert times.shape == (ad.JACOBIAN_TIMES,) and ad.JACOBIAN_TIMES >= 10
    assert times[0] == pytest.approx(0.05 * 31.4) and times[-1] == pytest.approx(0.95 * 31.4)
    assert np.allclose(np.diff(times), np.diff(times)[0])
    with pytest.raises(ValueError, match=">= 10"):
        ad.jacobian_times(31.4, n=5)


def test_t4_signs():
    assert ad.t4_ftle(-0.1, -0.2)["T4_pass"]
    assert ad.t4_ftle(0.1, 0.3)["T4_pass"]
    assert not ad.t4_ftle(-0.1, 0.2)["T4_pass"]
    assert not ad.t4_ftle(-0.1, math.nan)["T4_pass"]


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


def test_t5_monotone_decay_has_no_overshoot():
    assert ad.significant_overshoots(np.exp(-np.linspace(0, 10, 200)), tolerance=TOL["theta"]) == 0


# --------------------------------------------------------------------------- #
def test_failed_full_run_is_reported_not_raised():
    s = make_traj()
    f = {k: v[:250] for k, v in s.items()}
    row = pair(s, f, status_f="diverged", message_f="v < 10 m/s at t=12.45 s", ftle_f=math.nan,
               jacobians_f=None)
    assert row["reason"] == "full: diverged (v < 10 m/s at t=12.45 s)"
    assert row["status_full"] == "diverged"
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
    row = pair(s, s, status_s="error", status_f="error", jacobians_s=None, jacobians_f=None,
               ftle_s=math.nan, ftle_f=math.nan)
    for key in ("B1", "B2", "B4", "B1_theta", "B3_theta", "T2_V_final_full", "T2_decay_full"):
        assert math.isnan(row[key])
    assert not any(row[f"{c}_pass"] for c in ad.CHECKS)
    assert not row["adequate"]
    assert tuple(row) == ad.PAIR_COLUMNS
    completed = pair(s, make_traj(), jacobians_s=None)
    assert math.isnan(completed["B1"]) and not completed["adequate"]


def test_nan_in_trajectory_never_passes():
    s = make_traj()
    f = shifted(s, "theta", np.where(np.arange(len(s["t"])) == 300, np.nan, 0.0))
    row = pair(s, f)
    assert math.isnan(row["B1_theta"]) and not row["B1_pass"] and not row["bounded"]


def test_check_registry_matches_columns():
    assert set(ad.CHECKS) == set(ad.CHECK_DESCRIPTIONS)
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
