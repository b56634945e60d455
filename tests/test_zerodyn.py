"""The zero dynamics of the speed against an independent construction of the tracking manifold.

The manifold's controls are found here with SciPy (brentq on the theta equation for S, fsolve on
both equations for F), from the model's equations as the spec writes them, not through the
engine's kernels.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

import clfstudy
from clfstudy.sim.aircraft import resolve

G = 9.81
T_END = 31.4


def _rates(params, model, t, v, h, dP, dm):
    """(theta' - theta_r', pitching moment, v') on the manifold at (t, v, h) with controls dP, dm."""
    tm, w = params.theta_m, params.omega
    th_r, th_r1 = tm * (1 + math.sin(w * t)), tm * w * math.cos(w * t)
    a = params.pitch_ref - th_r
    rho = params.rho_scale * 1.2256 * (1 - 0.2257e-4 * h) ** 4.256
    P = params.schedule[0][1]
    m, S, l = params.mass, params.wing_area, params.chord
    CY = params.CY_alpha * math.sin(2 * a) + (params.CY_dm if model == "full" else 0.0) * dm
    theta_dot = P / (m * v) * math.sin(a + dP) + 0.5 * rho * v * S * CY / m - G * math.cos(th_r) / v
    moment = 0.5 * rho * v * v * S * l * (params.Cm_alpha * math.sin(2 * a) + params.Cm_dm * dm) \
        + P * (params.y_P + params.x_P * math.sin(dP))
    v_dot = P / m * math.cos(a + dP) - 0.5 * rho * v * v * S * (params.CX0 + params.k * CY ** 2) / m \
        - G * math.sin(th_r)
    return theta_dot - th_r1, moment, v_dot


def _dm_for_zero_moment(params, t, v, h, dP):
    # the moment is linear in dm: two evaluations give it exactly
    m0 = _rates(params, "simplified", t, v, h, dP, 0.0)[1]
    m1 = _rates(params, "simplified", t, v, h, dP, 1.0)[1]
    return -m0 / (m1 - m0)


def _controls(params, model, t, v, h):
    """(dP*, dm*) that keep the manifold invariant, solved with SciPy."""
    def theta_eq(dP):
        return _rates(params, model, t, v, h, dP, _dm_for_zero_moment(params, t, v, h, dP))[0]

    if theta_eq(-params.dP_max) * theta_eq(params.dP_max) > 0:
        return math.nan, math.nan  # no manifold within the nozzle's limits
    dP = brentq(theta_eq, -params.dP_max, params.dP_max, xtol=1e-15, rtol=1e-15)
    dm = _dm_for_zero_moment(params, t, v, h, dP)
    if model == "full":  # both equations at once, from the simplified solution
        dP, dm = fsolve(lambda x: _rates(params, model, t, v, h, x[0], x[1])[:2], [dP, dm],
                        xtol=1e-14)
    return dP, dm


def _v_dot(params, model, t, v, h):
    dP, dm = _controls(params, model, t, v, h)
    if not abs(dm) <= params.dm_max:
        return math.nan
    return _rates(params, model, t, v, h, dP, dm)[2]


def _lambda(params, model, t, v, h, dv=1e-3):
    return (_v_dot(params, model, t, v + dv, h) - _v_dot(params, model, t, v - dv, h)) / (2 * dv)


@pytest.mark.parametrize("model,case", [("simplified", {}), ("full", {"aircraft": {"CY_dm": 0.3}})])
def test_zero_dynamics_agrees_with_scipy_manifold(model, case):
    params = resolve(case)
    k = np.arange(20, 628, 50)  # output samples, t = 1 ... 31.0 s
    times = k * params.dt_out
    lam = clfstudy.zero_dynamics(case, model, times)
    run = clfstudy.simulate(case, model)
    ref = np.array([_lambda(params, model, t, run["v"][i], run["h"][i]) for t, i in zip(times, k)])
    # F's nozzle reaches its limit late in the period: there the manifold has no controls
    assert np.array_equal(np.isnan(lam), np.isnan(ref))
    assert np.isfinite(ref).sum() >= (8 if model == "full" else len(k))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(lam[ok], ref[ok], rtol=0, atol=2e-6)


def test_simplified_nominal_speed_is_unstable_on_the_manifold_by_feed_forward():
    params = resolve({})
    times = np.linspace(0.0, T_END, 63)
    lam = clfstudy.zero_dynamics(None, "simplified", times)
    assert (lam > 0).all()  # unstable all along the period
    growth = math.exp(float(np.sum(0.5 * (lam[1:] + lam[:-1]) * np.diff(times))))
    assert growth > 10.0  # a speed error grows by more than an order of magnitude
    # with dP held at the manifold's value (dm still holding the moment), dv'/dv < 0: the
    # controller's feed-forward on the nozzle creates the instability
    run = clfstudy.simulate({}, "simplified")
    for t in (1.0, 8.0, 15.0, 25.0):
        i = int(round(t / params.dt_out))
        v, h = run["v"][i], run["h"][i]
        dP, _ = _controls(params, "simplified", t, v, h)
        dv = 1e-3
        held = [_rates(params, "simplified", t, v + s, h, dP, _dm_for_zero_moment(params, t, v + s, h, dP))[2]
                for s in (dv, -dv)]
        assert (held[0] - held[1]) / (2 * dv) < 0


def test_zero_dynamics_is_nan_off_the_limits_and_checks_its_input():
    # a stabilizer limit too narrow for the manifold's dm* (-3 to -11 deg at these times, 1.5 deg
    # at 20 s): no solution within the limits
    lam = clfstudy.zero_dynamics({"limits": {"dm_max_deg": 0.5}}, "simplified", [1.0, 2.0, 8.0, 20.0])
    assert np.isnan(lam).all()
    assert np.isfinite(clfstudy.zero_dynamics({"limits": {"dm_max_deg": 12.0}}, "simplified", [1.0, 8.0])).all()
    with pytest.raises(ValueError, match="within"):
        clfstudy.zero_dynamics(None, "simplified", [T_END + 1])
    with pytest.raises(ValueError, match="unknown model"):
        clfstudy.zero_dynamics(None, "fuller", [1.0])
