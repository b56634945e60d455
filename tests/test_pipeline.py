"""One case end to end: the adequacy null check, the spectra of a run, failure isolation."""
import math

import numpy as np
import pytest

from clfstudy import adequacy
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.engine import simulate
from clfstudy.run.pipeline import check_initial_states, run_case, run_spectrum
from clfstudy.study import study_from_mapping


def test_run_spectrum_on_the_output_samples():
    pr = resolve({"aircraft": {"CY_dm": 0.3}})
    run = simulate(pr, "full")
    spec = run_spectrum(pr, run)
    k = np.rint(spec.times / pr.dt_out).astype(int)
    np.testing.assert_allclose(spec.times, run["t"][k], atol=1e-12)
    limited = run["dP_limited"][k] | run["dm_limited"][k] | run["infeasible"][k]
    assert limited.any() and np.array_equal(spec.valid, ~limited)
    assert np.isnan(spec.eigenvalues[~spec.valid]).all()
    assert np.isfinite(spec.eigenvalues[spec.valid]).all()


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
    assert "ftle" not in outcome.runs[0]


def test_run_case_without_adequacy_has_no_pair():
    study = _study({"aircraft.CY_dm": [0.3]}, adequacy={"enabled": False})
    assert study.adequacy is False
    outcome = run_case(study.cases[0], models=study.models, tolerances=study.tolerances,
                       channels=study.channels, adequacy=study.adequacy)
    assert outcome.pair is None
    assert [r["status"] for r in outcome.runs] == ["completed", "completed"]


def test_check_initial_states_names_the_case():
    study = _study({"atmosphere.rho_scale": [1.0, 0.5]})
    with pytest.raises(ValueError, match=r"case 1 \([0-9a-f]{16}\): initial\.dP: trim has no solution"):
        check_initial_states(study.cases)


def test_calibration_study_every_check_flips_once_along_cy_dm():
    """studies/calibration.yaml: all pass at CY_dm = 0 and every check but T5 fails somewhere on
    the axis; each flag but T3's is non-increasing in CY_dm (F's speed mode falls into T3's dead
    band next to the nozzle limit at some CY_dm and not at others).  The manoeuvre starts on the
    reference: T5 compares nothing and passes all along."""
    from pathlib import Path

    from clfstudy.study import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "calibration.yaml")
    pairs = [run_case(c, models=study.models, tolerances=study.tolerances,
                      channels=study.channels).pair for c in study.cases]
    cy = [p["aircraft.CY_dm"] for p in pairs]
    assert cy == sorted(cy) and cy[0] == 0.0 and cy[-1] >= 2.5
    for check in adequacy.CHECKS:
        flags = [p[f"{check}_pass"] for p in pairs]
        assert flags[0], check
        # null (unknown) only where T3/T4 compared too few valid times
        unknown = [p["T3_n_times"] < adequacy.MIN_EVIDENCE for p in pairs]
        assert [f is None for f in flags] == (unknown if check in ("T3", "T4") else [False] * len(flags))
        known = [f for f in flags if f is not None]
        if check == "T5":
            assert all(known) and all(adequacy.ON_REFERENCE in p["reason"] for p in pairs)
            continue
        if check != "T3":
            assert all(a >= b for a, b in zip(known, known[1:])), (check, flags)
        assert False in known, check
    # the theta attractor of F weakens along the axis (median over the compared times of J_e's
    # weakest eigenvalue, the canonical diagnostic)
    weakest = [np.median(np.array(p["canonical_eig_re_full"])[:, -1]) for p in pairs[:8]]
    assert all(a > b for a, b in zip(weakest[1:], weakest)), weakest
