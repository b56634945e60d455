"""The frozen-time linearisation and the closed-loop eigenvalues against known answers and an
independent implementation.

The independent path is :mod:`clfstudy.reference` (SciPy's solve_ivp for the trajectory, brentq for
phi, the paper's quotient form of law (10)) with the plant written out here from the spec's
equations, differenced with numpy: nothing of the engine's kernels.
"""
import math

import numpy as np
import pytest

import clfstudy
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.linear import eigenvalues_at, linearize_at, run_eigenvalues
from clfstudy.sim.reference import reference_control, simulate_reference
from clfstudy.trajectory import STATE_NAMES

G = 9.81
KNOWN_TIMES = (1.0, 8.0, 15.7)
KNOWN_ZERO_DYNAMICS = (0.1062, 0.1621, 0.1521)


def _plant(params, model, y, dm, rate, thrust):
    """The plant (1) with (2) or (3) in still air, as the spec writes it."""
    v, theta, alpha, q, h, dP = y
    rho = params.rho_scale * 1.2256 * (1 - 0.2257e-4 * h) ** 4.256
    m, S, l = params.mass, params.wing_area, params.chord
    CY = params.CY_alpha * math.sin(2 * alpha) + (params.CY_dm * dm if model == "full" else 0.0)
    CX = params.CX0 + params.k * CY ** 2
    Cm = params.Cm_alpha * math.sin(2 * alpha) + params.Cm_dm * dm + params.Cm_q * l / v * q
    dv = thrust / m * math.cos(alpha + dP) - 0.5 * rho * v * v * S * CX / m - G * math.sin(theta)
    dth = thrust / (m * v) * math.sin(alpha + dP) + 0.5 * rho * v * S * CY / m - G * math.cos(theta) / v
    dq = (0.5 * rho * v * v * S * l * Cm + thrust * (params.y_P + params.x_P * math.sin(dP))) / params.Izz
    return np.array([dv, dth, q - dth, dq, v * math.sin(theta), rate])


def _law(params, t, y, thrust):
    u = reference_control(t, np.asarray(y), params, thrust)
    return np.array([u["dm_cmd"], u["dP_rate_cmd"]])


def independent_linearization(params, model, t, y, step=1e-7):
    """(A_cl, A_plant, B, K) by numpy central differences of the reference equations."""
    thrust = params.schedule[0][1]
    y = np.asarray(y, dtype=float)
    u0 = _law(params, t, y, thrust)
    scale = np.maximum(np.abs(y), [1.0, 1.0, 1.0, 1.0, 1000.0, 1.0]) * step
    A_cl, A_pl, K = np.empty((6, 6)), np.empty((6, 6)), np.empty((2, 6))
    for j in range(6):
        yp, ym = y.copy(), y.copy()
        yp[j] += scale[j]
        ym[j] -= scale[j]
        up, um = _law(params, t, yp, thrust), _law(params, t, ym, thrust)
        A_cl[:, j] = (_plant(params, model, yp, *up, thrust) - _plant(params, model, ym, *um, thrust)) \
            / (2 * scale[j])
        A_pl[:, j] = (_plant(params, model, yp, *u0, thrust) - _plant(params, model, ym, *u0, thrust)) \
            / (2 * scale[j])
        K[:, j] = (up - um) / (2 * scale[j])
    B = np.empty((6, 2))
    for c in range(2):
        d = np.zeros(2)
        d[c] = 1e-6
        B[:, c] = (_plant(params, model, y, *(u0 + d), thrust) - _plant(params, model, y, *(u0 - d), thrust)) / 2e-6
    return A_cl, A_pl, B, K


def reference_states(case, model, times):
    """States of the independent trajectory (solve_ivp, DOP853, rtol 1e-11) at output times."""
    params = resolve(case or {})
    ref = simulate_reference(params, model, rtol=1e-11, atol=1e-11)
    index = np.rint(np.asarray(times) / params.dt_out).astype(int)
    return params, ref["t"][index], ref["y"][index]


def sorted_eig(A):
    e = np.linalg.eigvals(A)
    return e[np.lexsort((e.imag, e.real))]


@pytest.mark.parametrize("k", range(3))
def test_simplified_nominal_known_answer(k):
    # a3 = -4 and a4 = -1, one zero (the altitude) and the speed mode = the zero dynamics of S
    t = KNOWN_TIMES[k]
    eig = clfstudy.closed_loop_eigenvalues(None, "simplified", [t])[0]
    assert np.isfinite(eig).all()
    assert np.min(np.abs(eig - (-4.0))) < 1e-3
    assert np.min(np.abs(eig - (-1.0))) < 1e-3
    assert np.sum(np.abs(eig) < 1e-3) == 1
    top = eig[-1]
    assert abs(top.imag) == 0.0 and top.real > 0.05
    assert top.real == pytest.approx(KNOWN_ZERO_DYNAMICS[k], abs=1e-3)
    zd = clfstudy.zero_dynamics(None, "simplified", [t])[0]
    assert top.real == pytest.approx(zd, abs=1e-3)


def test_full_nominal_known_answer():
    eig = clfstudy.closed_loop_eigenvalues(None, "full", [1.0])[0]
    assert eig[-1].real == pytest.approx(0.097, abs=1e-3)
    assert eig[-1].imag == 0.0


def test_cy_dm_zero_full_equals_simplified():
    case = {"aircraft": {"CY_dm": 0.0}}
    for t in (1.0, 8.0, 20.0):
        s, f = clfstudy.linearize(case, "simplified", t), clfstudy.linearize(case, "full", t)
        assert s.valid and f.valid
        for name in ("A", "A_plant", "B", "K"):
            np.testing.assert_array_equal(getattr(f, name), getattr(s, name))


def test_pieces_compose_and_name_the_states():
    lin = clfstudy.linearize({"aircraft": {"CY_dm": 0.6}}, "full", 4.0)
    assert lin.valid
    assert lin.state_names == ("v", "theta", "alpha", "q", "h", "dP")
    assert lin.control_names == ("dm", "dP_rate")
    assert lin.A.shape == (6, 6) and lin.B.shape == (6, 2) and lin.K.shape == (2, 6)
    np.testing.assert_allclose(lin.A, lin.A_plant + lin.B @ lin.K, rtol=0, atol=1e-7 * np.abs(lin.A).max())
    # the nozzle rate is the nozzle's derivative, exactly
    np.testing.assert_allclose(lin.B[:, 1], [0, 0, 0, 0, 0, 1], atol=1e-9)


INDEPENDENT_CASES = [
    ({"aircraft": {"mass": 9400.0}}, "simplified", (2.5, 6.0)),
    ({"aircraft": {"mass": 9250.0, "CY_dm": 0.5}}, "full", (3.0, 11.0)),
    ({"aircraft": {"CY_dm": 1.0}}, "full", (1.7, 3.6)),
    ({"aircraft": {"CY_dm": 0.15}, "engine": {"thrust": 45300.0}}, "full", (12.3, 17.5)),
    ({"initial": {"q": 0.02}, "aircraft": {"mass": 9200.0}}, "full", (0.8, 9.9)),
]


@pytest.mark.parametrize("case, model, times", INDEPENDENT_CASES)
def test_against_independent_linearization(case, model, times):
    params, t, Y = reference_states(case, model, times)
    lin = linearize_at(params, model, t, Y)
    eig, valid = eigenvalues_at(params, model, t, Y)
    for k in range(len(t)):
        A_cl, A_pl, B, K = independent_linearization(params, model, t[k], Y[k])
        assert lin.valid[k] and valid[k]
        scale = np.abs(A_cl).max()
        np.testing.assert_allclose(lin.A[k], A_cl, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(lin.A_plant[k], A_pl, rtol=0, atol=1e-6 * np.abs(A_pl).max())
        np.testing.assert_allclose(lin.B[k], B, rtol=0, atol=1e-6 * np.abs(B).max())
        np.testing.assert_allclose(lin.K[k], K, rtol=0, atol=1e-6 * np.abs(K).max())
        np.testing.assert_allclose(eig[k], sorted_eig(A_cl), rtol=0, atol=1e-5)
    # and along the engine's own run: the same figures to integration accuracy
    public = clfstudy.closed_loop_eigenvalues(case, model, t)
    np.testing.assert_allclose(public, eig, rtol=0, atol=1e-4)


def test_spectra_of_a_run_from_its_samples():
    # the reusable piece: a run's stored samples, no second simulation; NaN rows exactly where a
    # limit is active or phi infeasible (the full nominal run holds the nozzle at -20 deg)
    params = resolve({})
    run = clfstudy.simulate(params, "full")
    index = np.arange(0, len(run), 20)
    times, eig, valid = run_eigenvalues(params, run, index)
    np.testing.assert_allclose(times, index * params.dt_out)
    limited = run["dm_limited"][index] | run["dP_limited"][index] | run["infeasible"][index]
    assert limited.any() and (~limited).any()
    np.testing.assert_array_equal(valid, ~limited)
    assert np.isnan(eig[~valid]).all() and np.isfinite(eig[valid]).all()
    states = np.column_stack([run[name][index] for name in STATE_NAMES])
    direct, _ = eigenvalues_at(params, "full", run["t"][index], states)
    np.testing.assert_array_equal(direct, eig)
    # not reached: past the end of the run's samples
    _, eig2, valid2 = run_eigenvalues(params, run, np.array([len(run) + 3]))
    assert not valid2[0] and np.isnan(eig2).all()


def test_not_reached_and_study_case():
    # a run that departs early: the rows after its end are NaN; a study's Case is taken as it is
    case = {"engine": {"schedule": [[0.0, 45200.0], [2.0, 1000.0]]}}
    run = clfstudy.simulate(case, "full")
    assert run.status != "completed" and run.t_final < 25.0
    late = run.t_final + 1.0
    eig = clfstudy.closed_loop_eigenvalues(case, "full", [1.0, late, 1.0])
    assert np.isfinite(eig[0]).all() and np.isnan(eig[1]).all()
    np.testing.assert_array_equal(eig[0], eig[2])
    assert not clfstudy.linearize(case, "full", late).valid
    from clfstudy.study import check_case, make_case

    one = make_case(check_case(case), 0)
    np.testing.assert_array_equal(clfstudy.closed_loop_eigenvalues(one, "full", [1.0, late]), eig[:2])


def test_bad_input():
    with pytest.raises(ValueError, match="t_end"):
        clfstudy.closed_loop_eigenvalues(None, "full", [40.0])
    with pytest.raises(ValueError, match="model"):
        clfstudy.linearize(None, "fll", 1.0)
    with pytest.raises(clfstudy.study.StudyError):
        clfstudy.linearize({"aircraft": {"mas": 1.0}}, "full", 1.0)
