"""One case end to end: the adequacy null check, Jacobians against the closed form, failure isolation."""
import math

import numpy as np
import pytest

from clfstudy import adequacy, diagnostics
from clfstudy.aircraft import resolve
from clfstudy.engine import simulate
from clfstudy.pipeline import check_initial_states, run_case, topology_figures
from clfstudy.study import study_from_mapping


def test_null_check_simplified_against_itself_at_tighter_tolerance():
    """S against S at rtol/10 must be adequate with every B-metric near 0."""
    pr = resolve({})
    a = simulate(pr, "simplified")
    b = simulate(pr, "simplified", rtol=pr.rtol / 10, atol=pr.atol / 10)
    jac_a, ftle_a = topology_figures(pr, a)
    jac_b, ftle_b = topology_figures(resolve({"simulation": {"rtol": pr.rtol / 10, "atol": pr.atol / 10}}), b)
    row = adequacy.compare_pair(a.columns, b.columns, status_s=a.status, status_f=b.status,
                                jacobians_s=jac_a, jacobians_f=jac_b, ftle_s=ftle_a, ftle_f=ftle_b)
    assert row["adequate"] and row["bounded"] and row["equivalent"]
    b_metrics = [k for k in row if k.startswith(("B1", "B2", "B3", "B4")) and not k.endswith("_pass")
                 and not k.endswith(("_bias", "_variance", "_covariance"))]
    assert len(b_metrics) >= 19
    for key in b_metrics:
        assert row[key] <= 1e-3, key
    assert ftle_a == pytest.approx(ftle_b, rel=1e-2)


def test_jacobian_rows_match_the_closed_loop_structure():
    """Unsaturated simplified loop: q' = a3 (q - a4 pitch_bar) + a4 q and pitch' = q exactly,
    so the q row of the Jacobian and the sum of the theta and alpha rows are known."""
    pr = resolve({})
    run = simulate(pr, "simplified")
    k = np.arange(0, len(run), 60)
    assert not run["dm_limited"][k].any() and not run["dP_limited"][k].any()
    states = np.column_stack([run[c] for c in ("v", "theta", "alpha", "q", "h", "dP")])[k]
    J = diagnostics.closed_loop_jacobians(pr, "simplified", run["t"][k], states)
    a3, a4 = pr.a3, pr.a4
    # reduced order: v, theta, alpha, q, dP
    expected_q_row = np.array([0.0, -a3 * a4, -a3 * a4, a3 + a4, 0.0])
    np.testing.assert_allclose(J[:, 3, :], np.broadcast_to(expected_q_row, (len(k), 5)), atol=1e-6)
    pitch_rows = J[:, 1, :] + J[:, 2, :]
    np.testing.assert_allclose(pitch_rows, np.broadcast_to([0, 0, 0, 1.0, 0], (len(k), 5)), atol=1e-6)
    # the speed is not controlled: an eigenvalue with a positive real part, as T3 then counts
    counts = adequacy.stability_counts(J)
    assert np.all(counts[:, 2] >= 1)


def test_ftle_does_not_depend_on_the_perturbation_size(monkeypatch):
    pr = resolve({"simulation": {"rtol": 1e-9, "atol": 1e-11}})
    run = simulate(pr, "simplified")
    _, base = topology_figures(pr, run)
    monkeypatch.setattr(diagnostics, "FTLE_REL_STEP", 1e-4)
    _, coarse = topology_figures(pr, run)
    assert base > 0.05  # the unstable speed mode dominates over one period
    assert coarse == pytest.approx(base, rel=0.02)


def _study(grid, **extra):
    return study_from_mapping({"name": "t", "grid": grid, "simulation": {"t_end": 4.0, "dt_out": 0.05},
                               **extra})


def test_run_case_rows_and_pair():
    study = _study({"aircraft.CY_dm": [0.0, 0.3]})
    outcomes = [run_case(c, models=study.models, tolerances=study.tolerances, channels=study.channels)
                for c in study.cases]
    for case, outcome in zip(study.cases, outcomes):
        assert [r["model"] for r in outcome.runs] == ["simplified", "full"]
        assert all(r["status"] == "completed" for r in outcome.runs)
        assert outcome.pair["case_id"] == case.case_id
        assert outcome.pair["aircraft.CY_dm"] == case.inputs["aircraft.CY_dm"]
        assert len(outcome.trajectories["full"]) == 81
    # CY_dm = 0: the two models are the same equations, so the pair is identical
    same = outcomes[0].pair
    assert same["B1"] == 0.0 and same["adequate"]
    assert outcomes[1].pair["B1"] > 0.0


def test_run_case_turns_an_error_into_rows():
    study = _study({"atmosphere.rho_scale": [0.5]})  # no trim solution
    outcome = run_case(study.cases[0], models=study.models, tolerances=study.tolerances,
                       channels=study.channels)
    assert [r["status"] for r in outcome.runs] == ["error", "error"]
    assert "trim has no solution" in outcome.runs[0]["message"]
    assert not outcome.pair["adequate"] and not outcome.pair["bounded"]
    assert "simplified: error" in outcome.pair["reason"]
    assert math.isnan(outcome.runs[0]["ftle"])


def test_check_initial_states_names_the_case():
    study = _study({"atmosphere.rho_scale": [1.0, 0.5]})
    with pytest.raises(ValueError, match=r"case 1 \([0-9a-f]{16}\): initial\.dP: trim has no solution"):
        check_initial_states(study.cases)
