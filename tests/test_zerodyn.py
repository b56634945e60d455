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


def _scipy_manifold(params, model, times, v0, h0):
    """The manifold's own flow v' = A1(... dP*, dm*), h' = v sin(theta_r), with solve_ivp on the
    SciPy manifold above, up to the last of ``times`` where the manifold exists."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        th_r = params.theta_m * (1 + math.sin(params.omega * t))
        return [_v_dot(params, model, t, y[0], y[1]), y[0] * math.sin(th_r)]

    sol = solve_ivp(rhs, (times[0], times[-1]), [v0, h0], t_eval=times, rtol=1e-11, atol=1e-10)
    return sol.y[0], sol.y[1]


@pytest.mark.parametrize("model,case", [("simplified", {}), ("full", {"aircraft": {"CY_dm": 0.3}})])
def test_manifold_speed_agrees_with_scipy_and_is_the_simplified_run_itself(model, case):
    from clfstudy.sim.control import initial_state
    from clfstudy.run.pipeline import run_zero_dynamics, zero_dynamics_index
    from clfstudy.sim.zerodyn import manifold_zero_dynamics

    params = resolve(case)
    k = zero_dynamics_index(params)
    times = k * params.dt_out
    y0 = initial_state(params)
    v, h, lam = manifold_zero_dynamics(params, model, times, v0=y0[0], h0=y0[4], dP0=y0[5])
    ok = np.isfinite(v)
    assert ok.sum() >= 12 and np.array_equal(ok, np.isfinite(lam))
    v_ref, h_ref = _scipy_manifold(params, model, times[ok], y0[0], y0[4])
    np.testing.assert_allclose(v[ok], v_ref, rtol=0, atol=2e-6)
    np.testing.assert_allclose(h[ok], h_ref, rtol=0, atol=2e-6)
    ref = [_lambda(params, model, t, a, b) for t, a, b in zip(times[ok], v[ok], h[ok])]
    np.testing.assert_allclose(lam[ok], ref, rtol=0, atol=2e-6)
    figures = run_zero_dynamics(params, model)
    if model == "simplified":
        # S tracks the nominal reference from a start on it: its run is the manifold's flow
        run = clfstudy.simulate(case, model)
        np.testing.assert_allclose(v, run["v"][k], rtol=0, atol=1e-5)
        assert figures["zero_dynamics_coverage"] == pytest.approx(1.0)
        integral = float(np.sum(0.5 * (lam[1:] + lam[:-1]) * np.diff(times)))
        assert figures["zero_dynamics_growth"] == pytest.approx(math.exp(integral), rel=1e-12)
        assert figures["zero_dynamics_growth"] > 10.0
    else:
        # F's exact inverse leaves the nozzle's range late in the period: the growth is null
        # below 0.9 coverage (SciPy's manifold ends there too)
        last = times[ok][-1]
        nxt = times[np.flatnonzero(~ok)[0]] if not ok.all() else None
        coverage = figures["zero_dynamics_coverage"]
        assert coverage == pytest.approx(last / params.t_end)
        assert (coverage >= 0.9) == math.isfinite(figures["zero_dynamics_growth"])
        if nxt is not None:
            # the SciPy manifold, continued from the last time in small Euler steps, ends before
            # the next time too
            t, a, b = last, v[ok][-1], h[ok][-1]
            while t < nxt:
                rate = _v_dot(params, model, t, a, b)
                if math.isnan(rate):
                    break
                a, b, t = a + 0.01 * rate, b + 0.01 * a * math.sin(params.theta_m * (1 + math.sin(
                    params.omega * t))), t + 0.01
            assert t < nxt


def test_manifold_flow_checks_its_input():
    from clfstudy.sim.zerodyn import manifold_zero_dynamics

    params = resolve({})
    with pytest.raises(ValueError, match="increasing"):
        manifold_zero_dynamics(params, "simplified", [2.0, 1.0], v0=58.9, h0=5000.0)
    with pytest.raises(ValueError, match="unknown model"):
        manifold_zero_dynamics(params, "fuller", [0.0, 1.0], v0=58.9, h0=5000.0)
