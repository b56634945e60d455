"""The canonical spectrum against its known answers, and B4's pruned recursion against the full one."""
import math

import numpy as np
import pytest
from numba import njit

import clfstudy
from clfstudy import adequacy
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.canonical import CANONICAL_STEP, canonical_error, spectra_at
from clfstudy.sim.control import N_CONTROL
from clfstudy.sim.engine import simulate
from clfstudy.sim.model import param_vector

GAIN_SETS = [
    {"a1": -1.0, "a2": -2.0, "a3": -4.0, "a4": -1.0},   # nominal (a1 = a4: a double eigenvalue)
    {"a1": -0.5, "a2": -1.0, "a3": -2.0, "a4": -0.5},
    {"a1": -2.0, "a2": -3.0, "a3": -5.0, "a4": -1.5},
]
GAIN_TOL = 1e-6
"""[1/s]. The central differences of J_e (step 1e-7) are good to about 2e-8 on these cases
(truncation error 3e5 step^2, round-off 1e-15 / step; see CANONICAL_STEP); 1e-6 leaves a
margin of 50 and is still 1000 times below the dead band eta of T3."""
TIMES = adequacy.canonical_times(31.4)


@pytest.mark.parametrize("gains", GAIN_SETS, ids=["nominal", "slow", "distinct"])
def test_simplified_spectrum_is_the_gains(gains):
    """S with the laws in force, on alpha_bar = 0: J_e is triangular with the gains on its diagonal."""
    eig = clfstudy.canonical_spectrum({"gains": gains}, "simplified", TIMES)
    assert eig.shape == (len(TIMES), 4) and eig.dtype == complex
    valid = np.isfinite(eig).all(axis=1)
    assert valid.sum() >= 20
    expected = np.sort(list(gains.values()))
    np.testing.assert_allclose(eig[valid].real, np.broadcast_to(expected, (valid.sum(), 4)),
                               rtol=0, atol=GAIN_TOL)
    np.testing.assert_allclose(eig[valid].imag, 0.0, atol=GAIN_TOL)


def test_full_model_spectrum_matches_the_independent_figures():
    """F at t = 1 s: {-4.00, -2.15, -1.00, -0.72} at CY_dm = 0.3; the theta eigenvalue -0.28 at 1."""
    eig = clfstudy.canonical_spectrum({"aircraft": {"CY_dm": 0.3}}, "full", [1.0, 8.0])
    np.testing.assert_allclose(eig[0].real, [-4.00, -2.15, -1.00, -0.72], atol=0.006)
    assert eig[1, 3].real == pytest.approx(-0.68, abs=0.006)  # weaker still at 8 s
    strong = clfstudy.canonical_spectrum({"aircraft": {"CY_dm": 1.0}}, "full", [1.0])
    assert strong[0, 3].real == pytest.approx(-0.28, abs=0.005)
    # near CY_dm = 2 the theta attractor is gone: the weakest eigenvalue reaches 0
    gone = clfstudy.canonical_spectrum({"aircraft": {"CY_dm": 2.0}}, "full", [1.0])
    assert abs(gone[0, 3].real) < 0.02


def test_e_dot_is_the_derivative_of_e_along_the_flow():
    """e_dot from the model's right-hand side and the implicit-function phi' against a central
    difference of e over a finely sampled trajectory (two independent routes)."""
    pr = resolve({"aircraft": {"CY_dm": 0.3}, "initial": {"q": 0.03, "theta_deg": 5.5},
                  "simulation": {"t_end": 2.0, "dt_out": 1e-3, "rtol": 1e-11, "atol": 1e-13}})
    run = simulate(pr, "full")
    p = param_vector(pr, "full")
    dt = pr.dt_out
    e = np.column_stack([run["e_theta"], run["e_alpha"], run["e_pitch"], run["e_q"]])
    for k in (100, 700, 1500):
        assert not (run["dm_limited"][k] or run["dP_limited"][k] or run["infeasible"][k])
        y = np.array([run[c][k] for c in ("v", "theta", "alpha", "q", "h", "dP")])
        e_k, e_dot = np.empty(4), np.empty(4)
        canonical_error(float(run["t"][k]), y, p, e_k, e_dot, np.empty(6), np.empty(N_CONTROL))
        np.testing.assert_allclose(e_k, e[k], atol=1e-14)
        numeric = (e[k + 1] - e[k - 1]) / (2 * dt)
        np.testing.assert_allclose(e_dot, numeric, rtol=0, atol=1e-6 * max(1.0, np.abs(e_dot).max()))


def test_spectrum_does_not_depend_on_the_step():
    pr = resolve({"aircraft": {"CY_dm": 0.6}})
    run = simulate(pr, "full")
    k = np.arange(20, 200, 30)
    states = np.column_stack([run[c][k] for c in ("v", "theta", "alpha", "q", "h", "dP")])
    a, _, ok_a = spectra_at(pr, "full", run["t"][k], states)
    b, _, ok_b = spectra_at(pr, "full", run["t"][k], states, step=3 * CANONICAL_STEP)
    assert ok_a.all() and np.array_equal(ok_a, ok_b)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_invalid_and_unreached_times_are_nan():
    """A limit active, or a time after the run stopped: a row of NaN."""
    case = {"engine": {"schedule": [[0, 45200], [5, 22600]]}}  # departs at about 20 s
    run = simulate(case, "full")
    assert run.status == "departed" and run.t_final < 25.0
    limited = run["t"][np.flatnonzero(run["dP_limited"])[0]]
    eig = clfstudy.canonical_spectrum(case, "full", [1.0, limited, 25.0, 1.0])
    assert np.isfinite(eig[0]).all() and np.array_equal(eig[0], eig[3])
    assert np.isnan(eig[1]).all() and np.isnan(eig[2]).all()
    with pytest.raises(ValueError, match=r"within \[0, t_end = 31.4\] s; got 40"):
        clfstudy.canonical_spectrum(case, "full", [1.0, 40.0])
    with pytest.raises(ValueError, match="unknown model 'fast'"):
        clfstudy.canonical_spectrum(case, "fast", [1.0])


@njit(cache=False)
def _frechet_full(p, q):
    # the textbook recursion over every cell, for comparison
    n, m = p.shape[0], q.shape[0]
    c = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            d = math.sqrt((p[i, 0] - q[j, 0]) ** 2 + (p[i, 1] - q[j, 1]) ** 2)
            if i == 0 and j == 0:
                c[i, j] = d
            elif i == 0:
                c[i, j] = max(c[i, j - 1], d)
            elif j == 0:
                c[i, j] = max(c[i - 1, j], d)
            else:
                c[i, j] = max(min(c[i - 1, j], c[i - 1, j - 1], c[i, j - 1]), d)
    return c[n - 1, m - 1]


@pytest.mark.parametrize("case", [
    {"aircraft": {"CY_dm": 0.3}},
    {"aircraft": {"CY_dm": 1.0}},
    {"engine": {"schedule": [[0, 45200], [10, 33900]]}, "aircraft": {"CY_dm": 0.6}},
    {"initial": {"q": 0.03, "theta_deg": 5.5, "alpha_deg": 44.7}, "aircraft": {"CY_dm": 2.0}},
])
def test_b4_equals_the_full_recursion_on_real_pairs(case):
    tol = adequacy.si_tolerances()
    s, f = simulate(case, "simplified"), simulate(case, "full")
    n = min(len(s), len(f))
    curve = lambda r: np.column_stack([r["theta"][:n] / tol["theta"], r["pitch"][:n] / tol["pitch"]])
    exact = _frechet_full(curve(s), curve(f))
    assert adequacy.b4_frechet(s.columns, f.columns)["B4"] == pytest.approx(exact, rel=1e-14, abs=1e-15)
