"""The public right-hand side: driven by SciPy's DOP853 it gives the engine's trajectory."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import clfstudy

CASE = {"simulation": {"t_end": 10.0}}


@pytest.mark.parametrize("model", ["simplified", "full"])
def test_scipy_dop853_on_compiled_rhs_agrees_with_simulate(model):
    f = clfstudy.compiled_rhs()
    y0, p, work, t_out = clfstudy.rhs_arguments(CASE, model)
    dy = np.empty(6)

    def fun(t, y):
        f(t, y, p, dy, work)
        return dy.copy()

    ref = solve_ivp(fun, (0.0, t_out[-1]), y0, method="DOP853", t_eval=t_out, rtol=1e-12, atol=1e-14)
    assert ref.success
    run = clfstudy.simulate(CASE, model, rtol=1e-12, atol=1e-14, outputs="states")
    assert set(run.columns) == {"t", "v", "theta", "alpha", "q", "h", "dP"}
    np.testing.assert_array_equal(run["t"], t_out)
    Y = np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")])
    assert np.abs(Y[:, 1:3] - ref.y.T[:, 1:3]).max() < 1e-9  # theta, alpha [rad]
    assert np.abs(Y[:, 0] - ref.y[0]).max() < 1e-7  # v [m/s]
    # the full run of the same case carries the same states
    full = clfstudy.simulate(CASE, model, rtol=1e-12, atol=1e-14)
    for k in run.columns:
        np.testing.assert_array_equal(run[k], full[k])


def test_rhs_arguments_refuse_wind_and_schedules():
    with pytest.raises(ValueError, match=r"atmosphere: compiled_rhs\(\) is still air"):
        clfstudy.rhs_arguments({"atmosphere": {"gust": {"w_max": 2.0}}})
    with pytest.raises(ValueError, match=r"engine.schedule: compiled_rhs\(\) has one constant thrust"):
        clfstudy.rhs_arguments({"engine": {"schedule": [[0.0, 45200.0], [5.0, 44000.0]]}})


def test_compiled_rhs_is_the_function_the_engine_integrates():
    from clfstudy.sim import engine
    from clfstudy.sim.control import closed_loop_rhs

    assert clfstudy.compiled_rhs() is closed_loop_rhs is engine.closed_loop_rhs
