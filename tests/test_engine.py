"""The simulation core against closed forms, the SciPy reference path and the nominal facts."""
import math

import numpy as np
import pytest

from clfstudy import simulate
from clfstudy.sim.aircraft import NOMINAL_CASE, resolve
from clfstudy.sim.control import TrimError, initial_state, simplified_rates
from clfstudy.sim.engine import (DEPARTED, HIGH_ALPHA, INSIDE, MAX_STEP, STEP_BUDGET, Integration, flow,
                             output_times)
from clfstudy.sim.model import param_vector
from clfstudy.sim.reference import simulate_reference
from clfstudy.trajectory import SolverOptions

DEG = math.pi / 180
OFFSET_CASE = {
    # Nominal simplified case started off the manifolds: limits stay inactive.
    # dP fixed at the nominal trim (not re-trimmed), so alpha_bar(0) != 0 and every mode is excited.
    "initial": {"q": 0.03, "theta_deg": 5.5, "alpha_deg": 44.7, "dP": -4.657 * math.pi / 180},
    "simulation": {"t_end": 8.0, "dt_out": 0.05},
}
STATE = ("v", "theta", "alpha", "q", "h", "dP")


def states(run):
    return np.column_stack([run[name] for name in STATE])


@pytest.fixture(scope="module")
def offset_run():
    return simulate(OFFSET_CASE, "simplified", rtol=1e-11, atol=1e-13)


def test_closed_form_cascade(offset_run):
    run = offset_run
    assert run.status == "completed"
    assert not run["dP_limited"].any() and not run["dm_limited"].any() and not run["infeasible"].any()
    pr = resolve(OFFSET_CASE)
    a2, a3, a4 = pr.a2, pr.a3, pr.a4
    t = run["t"]
    qb0, pb0, ab0 = run["e_q"][0], run["e_pitch"][0], run["e_alpha"][0]
    assert qb0 == pytest.approx(0.03 - a4 * 0.2 * DEG, rel=1e-12)
    assert abs(ab0) > 1e-3  # phi(0) differs from alpha0: all three modes are excited
    q_bar = qb0 * np.exp(a3 * t)
    pitch_bar = pb0 * np.exp(a4 * t) + qb0 * (np.exp(a3 * t) - np.exp(a4 * t)) / (a3 - a4)
    alpha_bar = ab0 * np.exp(a2 * t) + qb0 * (np.exp(a3 * t) - np.exp(a2 * t)) / (a3 - a2)
    assert np.max(np.abs(run["e_q"] - q_bar)) <= 1e-8
    assert np.max(np.abs(run["e_pitch"] - pitch_bar)) <= 1e-8
    assert np.max(np.abs(run["e_alpha"] - alpha_bar)) <= 1e-8
    # The canonical Lyapunov function decays: after its peak it falls monotonically, to < 1 % of V(0).
    V = run["V_clf"]
    peak = int(np.argmax(V))
    assert np.all(np.diff(V[peak:]) < 0)
    assert V[-1] < 1e-2 * V[0]


def test_theta_bar_equation(offset_run):
    """theta_bar' = a1 theta_bar + A2s(alpha) - A2s(phi) along the simplified closed loop."""
    run = offset_run
    pr = resolve(OFFSET_CASE)
    p = param_vector(pr, "simplified")
    dt = run["t"][1] - run["t"][0]
    Y = states(run)
    a2s_alpha = np.array([simplified_rates(y, p)[1] for y in Y])
    Yphi = Y.copy()
    Yphi[:, 2] = run["phi"]
    a2s_phi = np.array([simplified_rates(y, p)[1] for y in Yphi])
    e = run["e_theta"]
    de = (-e[4:] + 8 * e[3:-1] - 8 * e[1:-3] + e[:-4]) / (12 * dt)  # 4th-order central difference
    rhs = (pr.a1 * e + a2s_alpha - a2s_phi)[2:-2]
    assert np.max(np.abs(de - rhs)) < 1e-6
    assert np.max(np.abs(rhs)) > 1e-3  # the check is not vacuous


def test_w2_w3_reduction():
    """The paper's W2 and W3, by finite differences along the trajectory, equal the reduced form."""
    case = dict(OFFSET_CASE, simulation={"t_end": 3.0, "dt_out": 0.002})
    run = simulate(case, "simplified", rtol=1e-12, atol=1e-14)
    assert run.status == "completed" and not run["dP_limited"].any()
    pr = resolve(case)
    p = param_vector(pr, "simplified")
    dt = run["t"][1] - run["t"][0]
    a2s = np.array([simplified_rates(y, p)[1] for y in states(run)])

    def d1(x):
        return (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * dt)

    def d2(x):
        return (-x[4:] + 16 * x[3:-1] - 30 * x[2:-2] + 16 * x[1:-3] - x[:-4]) / (12 * dt * dt)

    inner = slice(2, -2)
    q, alpha, phi = run["q"][inner], run["alpha"][inner], run["phi"][inner]
    pitch_bar = run["e_pitch"][inner]
    dphi = d1(run["phi"])
    W2 = pr.a3 * (q - pr.a2 * (alpha - phi) - a2s[inner] - dphi)
    W3 = pr.a2 * (d1(run["alpha"]) - dphi) + d1(a2s) + d2(run["phi"])
    W2_reduced = pr.a3 * (q - pr.a4 * pitch_bar)
    W3_reduced = pr.a4 * q
    assert np.max(np.abs(W2 - W2_reduced)) < 1e-6
    assert np.max(np.abs(W2 + W3 - (W2_reduced + W3_reduced))) < 1e-5
    assert np.max(np.abs(W2_reduced + W3_reduced)) > 1e-2


@pytest.mark.parametrize("model", ["simplified", "full"])
@pytest.mark.parametrize("engine", [{}, {"schedule": [[0.0, 45200.0], [12.0, 44000.0]]}],
                         ids=["constant", "thrust_step"])
def test_engine_matches_scipy_reference(model, engine):
    case = {"engine": engine} if engine else {}
    run = simulate(case, model, rtol=1e-10, atol=1e-12)
    ref = simulate_reference(case, model, rtol=1e-11, atol=1e-13, method="DOP853")
    assert run.status == ref["status"] == "completed"
    np.testing.assert_array_equal(run["t"], ref["t"])
    diff = np.abs(states(run) - ref["y"])
    assert diff[:, 1].max() <= 1e-6  # theta [rad]
    assert diff[:, 2].max() <= 1e-6  # alpha [rad]
    assert diff[:, 0].max() <= 1e-4  # v [m/s]


@pytest.mark.parametrize("method, steps, order", [
    ("dp5", (0.125, 0.0625, 0.03125, 0.015625), 5),
    ("dop853", (0.5, 0.25, 0.125, 0.0625), 8),
])
def test_convergence_order(method, steps, order):
    """Fixed steps (error control off, steps set by the max-step guard) on the closed loop whose
    q_bar = q_bar0 exp(a3 t) is known exactly: the error falls as h^5 (dp5) and h^8 (dop853)."""
    case = dict(OFFSET_CASE, simulation={"t_end": 2.0, "dt_out": 0.5})
    pr = resolve(case)
    errors = []
    for h in steps:
        run = simulate(case, "simplified", rtol=1e6, atol=1e6, h_max=h, first_step=h, method=method)
        assert run.n_rejected == 0 and run.n_steps == round(2.0 / h)
        exact = run["e_q"][0] * np.exp(pr.a3 * run["t"])
        errors.append(np.max(np.abs(run["e_q"] - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > order - 0.4) and np.all(orders < order + 0.6), orders


def test_the_dop853_tableau_has_its_invariants():
    """Consistency (rows of A sum to c), the weights sum to 1, the error weights E5, E3 sum to 0
    and kill a constant, and the quadrature conditions sum b_i c_i^(q-1) = 1/q hold to order 8."""
    from clfstudy.sim import dop853 as d

    np.testing.assert_allclose(d.A.sum(axis=1), d.C, atol=1e-14)
    assert d.B.sum() == pytest.approx(1.0, abs=1e-14)
    assert abs(d.E5.sum()) < 1e-14 and abs(d.E3.sum()) < 1e-14
    c = d.C[:d.N_STAGES]
    for q in range(1, 9):
        assert (d.B * c ** (q - 1)).sum() == pytest.approx(1.0 / q, abs=1e-13), q


@pytest.mark.parametrize("method", ["dop853", "dp5"])
def test_the_nozzle_switch_is_located_and_the_run_reaches_the_tight_reference(method, tight_full):
    """The full nominal run drives the nozzle onto its limit; with the switches located no step
    straddles a kink, so the run at the default tolerance is within 1e-8 deg of a tight one."""
    run = simulate(None, "full", method=method, rtol=1e-9, atol=1e-11)
    err = np.degrees(np.abs(run["theta"] - tight_full["theta"]).max())
    assert run["dP"].min() == -resolve({}).dP_max  # put exactly on the limit, held there
    assert err < (1e-8 if method == "dop853" else 1e-7), err


def test_a_step_into_a_limit_switch_is_cut_at_the_switch_not_rejected_again_and_again(tight_full):
    """The full nominal run's two nozzle switches cost a few retaken steps: the step that fails its
    error test at a switch is taken to the switch predicted on the previous step's dense output
    (shrinking it until the error test passed took about 12 rejected steps a switch; DP5, whose
    quartic predicts too poorly, still does that).  The samples on the held limit (dP exactly
    -dP_max) have the accuracy of the rest, for both methods."""
    dP_max = resolve({}).dP_max
    for method in ("dop853", "dp5"):
        run = simulate(None, "full", method=method, rtol=1e-8, atol=1e-10)
        held = run["dP"] == -dP_max
        assert held.sum() > 100, method
        assert method != "dop853" or run.n_rejected <= 15, run.n_rejected
        err = np.abs(run["theta"] - tight_full["theta"])
        assert err[held].max() <= 2.0 * err[~held].max(), method
@pytest.fixture(scope="module")
def tight_full():
    return simulate(None, "full", method="dop853", rtol=1e-13, atol=1e-15)


@pytest.fixture(scope="module")
def nominal():
    return {model: simulate(None, model) for model in ("simplified", "full")}


def _range_deg(x):
    return np.degrees(x.min()), np.degrees(x.max())


def test_nominal_simplified_facts(nominal):
    run = nominal["simplified"]
    assert run.status == "completed" and len(run) == 629
    assert np.degrees(np.abs(run["e_theta"]).max()) < 1e-3
    assert run["v"].min() == pytest.approx(49.640, abs=0.1)
    assert run["v"].max() == pytest.approx(61.341, abs=0.1)
    assert run["h"].max() == pytest.approx(5147.125, abs=0.1)
    np.testing.assert_allclose(_range_deg(run["alpha"]), (40.000, 50.000), atol=0.1)
    np.testing.assert_allclose(_range_deg(run["dP"]), (-15.285, 8.249), atol=0.1)
    np.testing.assert_allclose(_range_deg(run["dm"]), (-11.304, 4.581), atol=0.1)
    assert np.degrees(run["dP"][0]) == pytest.approx(-4.657, abs=1e-3)
    assert 1500 < run.n_rhs < 3000


def test_nominal_full_facts(nominal):
    run = nominal["full"]
    assert run.status == "completed"
    assert np.degrees(np.abs(run["e_theta"]).max()) == pytest.approx(0.77, abs=0.03)
    assert np.degrees(np.abs(run["e_pitch"]).max()) < 1e-3  # pitch held
    np.testing.assert_allclose((run["v"].min(), run["v"].max()), (50.481, 62.332), atol=0.1)
    assert run["h"].max() == pytest.approx(5151.306, abs=0.1)
    np.testing.assert_allclose(_range_deg(run["alpha"]), (40.265, 49.772), atol=0.1)
    np.testing.assert_allclose(_range_deg(run["dP"]), (-20.000, 9.328), atol=0.1)
    np.testing.assert_allclose(_range_deg(run["dm"]), (-11.946, 8.141), atol=0.1)
    assert run["dP_limited"].any()


def test_nozzle_limit_holds(nominal):
    pr = resolve({})
    for run in nominal.values():
        assert np.abs(run["dP"]).max() <= pr.dP_max + 1e-6
        assert np.abs(run["dP_rate"]).max() <= pr.dP_rate_max + 1e-12


def test_stabilizer_limit_holds():
    case = {"limits": {"dm_max_deg": 5.0}}
    run = simulate(case, "full")
    dm_max = 5.0 * DEG
    assert run["dm_limited"].any()
    assert np.abs(run["dm_cmd"]).max() > dm_max  # the law asks for more than the limit
    assert np.abs(run["dm"]).max() <= dm_max + 1e-15
    limited = run["dm_limited"]
    np.testing.assert_allclose(np.abs(run["dm"][limited]), dm_max, rtol=1e-15)


def test_infeasible_phi_is_flagged_and_finite():
    # +1 % mass: the speed is not controlled, (5) loses its root on the branch (with the departure
    # limit at 90 deg: the run pitches up past the default 60 deg while phi is clamped).
    run = simulate({"aircraft": {"mass": 9393.0}, "limits": {"departure_alpha_deg": 90.0}}, "simplified")
    assert run.status == "completed"
    assert run["infeasible"].sum() > 50
    for name, column in run.columns.items():
        assert np.all(np.isfinite(column.astype(float))), name
    # Clamped phi lies on a branch end: the fold a_star (well above 45 deg) here.
    assert np.all(run["phi"][run["infeasible"]] > 45 * DEG)


def test_engine_failure_departure_is_departed_with_partial_trajectory():
    case = {"engine": {"schedule": [[0.0, 45200.0], [2.0, 1000.0]]}}
    run = simulate(case, "full")
    assert run.status == "departed"
    assert "alpha" in run.message
    assert 2.0 < run.t_final < 31.4
    assert len(run) == int(run.t_final / 0.05) + 1
    assert run["t"][-1] <= run.t_final
    assert np.abs(run["alpha"]).max() <= 60 * DEG  # limits.departure_alpha_deg
    assert np.abs(run["alpha"][-1]) > 55 * DEG  # kept up to the crossing


def test_trim_initial_state_and_error():
    pr = resolve({})
    y0 = initial_state(pr)
    assert np.degrees(y0[1]) == pytest.approx(5.0)
    assert np.degrees(y0[2]) == pytest.approx(45.0)
    p = param_vector(pr, "simplified")
    assert simplified_rates(y0, p)[1] == pytest.approx(pr.theta_m * pr.omega, abs=1e-14)
    with pytest.raises(TrimError, match=r"initial\.dP: trim has no solution"):
        initial_state(resolve({"atmosphere": {"rho_scale": 0.5}}))


def test_output_grid_includes_t_end():
    t = output_times(31.4, 0.05)
    assert len(t) == 629 and t[0] == 0.0 and t[-1] == pytest.approx(31.4, abs=1e-12)


def test_to_pandas_columns(nominal):
    df = nominal["full"].to_pandas()
    assert list(df.columns)[:3] == ["t", "v", "theta"]
    assert df.shape == (629, 26)  # the 26 trajectory columns, dP_pos_limited among them
    assert df["dP_limited"].dtype == bool


def test_step_budget_ends_as_solver_failed_with_partial_trajectory():
    run = simulate(None, "full", max_steps=40)
    assert run.status == "solver_failed"
    assert run.message.startswith("step budget of 40 steps spent at t = ")
    assert run.n_steps + run.n_rejected == 40
    assert 0.0 < run.t_final < 31.4
    assert 1 < len(run) < 629 and run["t"][-1] <= run.t_final
    assert np.all(np.isfinite(run["v"]))


def test_unknown_model_is_refused():
    with pytest.raises(ValueError, match=r"unknown model 'ful'; did you mean 'full'\? Allowed: simplified, full"):
        simulate(None, "ful")
    from clfstudy.sim.engine import simulate as engine_simulate

    with pytest.raises(ValueError, match=r"unknown model 'ful'; expected one of \['full', 'simplified'\]"):
        engine_simulate(None, "ful")


def test_the_controller_force_law_is_the_simplified_plant_bit_for_bit():
    """The premise of the design: the controller's A1s, A2s are the simplified plant's dv/dt,
    dtheta/dt (one force law, model.path_rates), whatever the stabilizer deflection."""
    from clfstudy.sim.model import density, plant_rhs

    params = resolve(NOMINAL_CASE)
    p = param_vector(params, "simplified")
    rng = np.random.default_rng(3)
    dy = np.empty(6)
    for _ in range(50):
        y = np.array([rng.uniform(30, 90), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 1.2),
                      rng.uniform(-1, 1), rng.uniform(0, 9000), rng.uniform(-0.3, 0.3)])
        plant_rhs(y, p, density(y[4], params.rho_scale), rng.uniform(-0.5, 0.5), 0.0, dy)
        assert simplified_rates(y, p) == (dy[0], dy[1])


def test_a_run_records_its_parameters_and_solver_options_and_they_reproduce_it():
    case = {"aircraft": {"mass": 9400.0}, "simulation": {"t_end": 2.0}}
    run = simulate(case, "full", rtol=1e-7, max_steps=5000, first_step=1e-3)
    assert run.params == resolve(case)
    assert run.solver == SolverOptions(rtol=1e-7, atol=resolve(case).atol, h_max=MAX_STEP,
                                       max_steps=5000, first_step=1e-3)
    again = simulate(run.params, run.model, **run.solver._asdict())
    assert (again.n_rhs, again.n_steps, again.n_rejected) == (run.n_rhs, run.n_steps, run.n_rejected)
    for name in run.columns:
        assert np.array_equal(again[name], run[name])
    default = simulate(case, "full", rtol=1e-7)  # a different solver option, a different run
    assert default.solver.first_step == 0.0 and default.n_rhs != run.n_rhs


def test_flow_returns_the_named_integration_record():
    case = {"engine": {"schedule": [[0.0, 45200.0], [2.0, 1000.0]]}}
    params = resolve(case)
    t_out = output_times(params.t_end, params.dt_out)
    Y, result = flow(params, "full", initial_state(params), t_out, rtol=params.rtol, atol=params.atol)
    assert type(result) is Integration and Integration._fields == (
        "code", "n_filled", "t_final", "n_rhs", "n_steps", "n_rejected", "envelope", "h_last")
    assert result.code == DEPARTED and result.envelope == HIGH_ALPHA
    run = simulate(case, "full")
    assert (result.n_rhs, result.n_steps, result.n_rejected) == (run.n_rhs, run.n_steps, run.n_rejected)
    assert result.t_final == run.t_final and result.n_filled == len(run)
    assert np.array_equal(Y[:result.n_filled, 2], run["alpha"]) and np.isnan(Y[result.n_filled:]).all()
    budget = flow(params, "full", initial_state(params), t_out, rtol=params.rtol, atol=params.atol,
                  max_steps=7).result
    assert budget.code == STEP_BUDGET and budget.n_steps + budget.n_rejected == 7
    assert budget.h_last > 0.0 and budget.envelope == INSIDE


def test_the_method_is_chosen_by_the_case_and_refused_when_unknown():
    import clfstudy

    short = {"simulation": {"t_end": 1.0}}
    assert simulate(short, "full").solver.method == "dop853"  # auto in still air
    turbulent = {**short, "atmosphere": {"turbulence": {"sigma_u": 0.5, "sigma_w": 0.5, "seed": 1}}}
    assert simulate(turbulent, "full").solver.method == "dp5"  # auto in turbulence
    chosen = simulate({"simulation": {"t_end": 1.0, "method": "dp5"}}, "full")
    assert chosen.solver.method == "dp5"
    assert chosen.n_rhs == simulate(short, "full", method="dp5").n_rhs
    with pytest.raises(ValueError, match=r"method: unknown method 'dop85'; did you mean 'dop853'\?"):
        clfstudy.simulate(short, "full", method="dop85")
    with pytest.raises(ValueError, match=r"outputs: expected 'all' or 'states'"):
        clfstudy.simulate(short, "full", outputs="controls")
