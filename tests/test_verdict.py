"""Each pair's transfer class and headline verdict on cases with known outcomes.

The cases span half-, one- and two-period horizons and thrusts inside and outside each model's
tracking band (the band narrows as the horizon grows), a stabilizer lift large enough to lose
F, a thrust drop that leaves the envelope and a case with no trim.  The expected classes are
derived here from the runs' trajectories (the tolerance box after 10 % of the horizon), not
read from the pipeline's own figures.
"""
import math

import numpy as np
import pytest

from clfstudy import adequacy
from clfstudy.run.pipeline import run_case
from clfstudy.study import study_from_mapping

TOL = adequacy.si_tolerances()
PERIOD = 31.4
CASES = (
    [{"simulation": {"t_end": t_end}, "engine": {"thrust": thrust}}
     for t_end in (0.5 * PERIOD, PERIOD, 2 * PERIOD) for thrust in (45000.0, 45080.0, 45150.0, 45300.0)]
    + [{"simulation": {"t_end": 0.5 * PERIOD}, "aircraft": {"CY_dm": cy}} for cy in (0.85, 1.0)]
    + [{"simulation": {"t_end": PERIOD}, "engine": {"schedule": [[0.0, 45200.0], [5.0, 20000.0]]}},
       {"simulation": {"t_end": 0.5 * PERIOD}, "engine": {"thrust": 30000.0}}]
)
TABLE = {(True, True): "both_track", (True, False): "unconservative", (False, True): "conservative",
         (False, False): "neither"}


class _Case:
    def __init__(self, tree):
        self.case_id, self.tree, self.inputs = "c", tree, {}


def _expected_outcome(run, t_end):
    if run.status in ("solver_failed", "error"):
        return "failed"
    if run.status == "departed":
        return "departed"
    t = run["t"]
    late = t >= 0.1 * t_end
    r = np.maximum(np.abs(run["e_theta"][late]) / TOL["theta"], np.abs(run["e_pitch"][late]) / TOL["pitch"])
    return "tracking" if r.max() <= 1.0 else "lost"


def _kleene_and(values):
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


@pytest.fixture(scope="module")
def outcomes():
    return [(tree, run_case(_Case(tree))) for tree in CASES]


def test_every_pair_gets_the_transfer_and_verdict_of_its_runs(outcomes):
    seen = set()
    for tree, out in outcomes:
        t_end = tree["simulation"]["t_end"]
        pair = out.pair
        got = {m: _expected_outcome(out.trajectories[m], t_end) for m in ("simplified", "full")}
        assert (pair["outcome_simplified"], pair["outcome_full"]) == (got["simplified"], got["full"]), tree
        if "failed" in got.values():
            transfer = "failed"
        else:
            transfer = TABLE[(got["simplified"] == "tracking", got["full"] == "tracking")]
        assert pair["transfer"] == transfer, tree
        # minimum evidence: T3 / T4 unknown exactly when fewer than 8 times were compared
        # (a run without samples fails every check instead)
        few = pair["T3_n_times"] < 8
        sampled = min(len(out.trajectories[m]) for m in ("simplified", "full")) >= 2
        assert (pair["T3_pass"] is None, pair["T4_pass"] is None) == (few and sampled,) * 2, tree
        completed = pair["status_simplified"] == pair["status_full"] == "completed"
        bounded = completed and pair["B1_pass"] and pair["B2_pass"] and pair["B3_pass"] and pair["B5_pass"]
        equivalent = _kleene_and([completed] + [pair[f"T{k}_pass"] for k in range(1, 6)])
        adequate = _kleene_and([bounded, equivalent])
        assert pair["adequate"] is adequate, tree
        if few and completed:
            assert f"too few valid times ({pair['T3_n_times']})" in pair["reason"]
        verdict = {"unconservative": "unconservative", "conservative": "conservative", "neither": "fails_on_both",
                   "failed": "failed_run"}.get(transfer)
        if transfer == "both_track":
            verdict = {True: "transfers", False: "transfers_differs", None: "transfers_unchecked"}[adequate]
        assert pair["verdict"] == verdict, tree
        seen.add(pair["verdict"])
        rms_s, rms_f = pair["rms_error_simplified"], pair["rms_error_full"]
        if math.isfinite(rms_s) and math.isfinite(rms_f):
            assert pair["performance_ratio"] == pytest.approx(rms_f / max(rms_s, 1e-3), rel=1e-12)
        else:
            assert math.isnan(pair["performance_ratio"])
    # the cases reach every class a simulation of these inputs can reach
    assert {"transfers", "transfers_differs", "unconservative", "conservative", "fails_on_both",
            "failed_run"} <= seen


def test_runs_rows_carry_the_figures_the_pair_mirrors(outcomes):
    for tree, out in outcomes:
        for row in out.runs:
            model = row["model"]
            for name in adequacy.RUN_FIGURES:
                a, b = row[name], out.pair[f"{name}_{model}"]
                assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), (tree, name)
            assert row["outcome"] in adequacy.OUTCOMES


def test_t_lost_and_margins_from_the_trajectory(outcomes):
    for tree, out in outcomes:
        t_end = tree["simulation"]["t_end"]
        for row in out.runs:
            run = out.trajectories[row["model"]]
            if not len(run):
                assert math.isnan(row["track_error"]) and row["outcome"] == "failed"
                continue
            t = run["t"]
            late = t >= 0.1 * t_end
            r = np.maximum(np.abs(run["e_theta"]) / TOL["theta"], np.abs(run["e_pitch"]) / TOL["pitch"])
            over = np.flatnonzero(late & (r > 1.0))
            assert row["track_error"] == pytest.approx(r[late].max(), rel=1e-12)
            if len(over):
                assert row["t_lost"] == t[over[0]]
            else:
                assert math.isnan(row["t_lost"])
            dP_max = math.radians(20.0)
            assert row["nozzle_margin"] == pytest.approx(1 - np.abs(run["dP"]).max() / dP_max, abs=1e-12)
            limited = np.flatnonzero(run["dm_limited"] | run["dP_limited"])
            assert (math.isnan(row["t_first_limit"]) if not len(limited) else row["t_first_limit"] == t[limited[0]])


def test_tracking_band_narrows_with_the_horizon(outcomes):
    """S tracks at 45 150 N over half and one period but not over two; at 45 000 N only over half."""
    s = {(tree["simulation"]["t_end"], tree["engine"].get("thrust")): out.pair["outcome_simplified"]
         for tree, out in outcomes if "thrust" in tree.get("engine", {})}
    assert s[(0.5 * PERIOD, 45000.0)] == s[(0.5 * PERIOD, 45150.0)] == s[(PERIOD, 45150.0)] == "tracking"
    assert s[(PERIOD, 45000.0)] == s[(2 * PERIOD, 45150.0)] == "lost"


def test_both_track_with_too_few_times_is_unchecked():
    """A both-tracking pair whose spectra share fewer than 8 valid times: adequacy unknown."""
    t = np.arange(0.0, 10.0 + 1e-9, 0.05)
    traj = {name: np.zeros_like(t) for name in adequacy.ALL_CHANNELS + ("e_theta", "e_pitch")}
    traj.update({flag: np.zeros(len(t), dtype=bool) for flag in ("dm_limited", "dP_limited", "dP_pos_limited")})
    traj["t"] = t
    times = adequacy.canonical_times(10.0)
    eig = np.tile(np.array([-4.0, -2.0, -1.0, -1.0, 5e-4, 0.12], dtype=complex), (len(times), 1))
    for n_valid, expected in ((7, None), (8, True)):
        valid = np.arange(len(times)) < n_valid
        loop = adequacy.LoopSpectrum(times=times, eigenvalues=np.where(valid[:, None], eig, np.nan))
        row = adequacy.compare_pair(traj, traj, status_s="completed", status_f="completed",
                                    loop_s=loop, loop_f=loop)
        assert row["T3_pass"] is expected and row["T4_pass"] is expected
        assert row["equivalent"] is expected and row["adequate"] is expected
        assert row["transfer"] == "both_track"
        assert row["verdict"] == ("transfers" if expected else "transfers_unchecked")
        assert (("too few valid times (7)" in row["reason"]) == (n_valid == 7))
