"""Test-local case functions with the shape of :func:`clfstudy.run.pipeline.run_case`.

They are importable by worker processes and subprocesses (the tests put this
directory on ``sys.path`` / ``PYTHONPATH``).  Every value is a deterministic
function of the case's inputs, so serial, loky and dask runs must agree exactly.
"""
from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field

import numpy as np

from clfstudy.trajectory import BOOL_COLUMNS, TRAJECTORY_COLUMNS, RunResult

SLEEP_ENV = "CLFSTUDY_TEST_SLEEP"
"""Seconds :func:`slow_case` sleeps per case."""
FAIL_MASS = 9300.0
""":func:`flaky_case` raises for cases of this mass and thrust 45200 N."""
FAIL_THRUST = 45200.0


@dataclass
class Outcome:
    case_id: str
    runs: list
    pair: dict | None
    trajectories: dict = field(default_factory=dict)


def _result(case, model: str) -> RunResult:
    inp = case.inputs
    t_end, dt = inp["simulation.t_end"], inp["simulation.dt_out"]
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    scale = inp["aircraft.mass"] / 9300.0 * (1.0 if model == "full" else 1.01)
    cols = {}
    for k, name in enumerate(TRAJECTORY_COLUMNS):
        if name == "t":
            cols[name] = t
        elif name in BOOL_COLUMNS:
            cols[name] = np.sin(t * (k + 1) * scale) > 0.5
        else:
            cols[name] = np.sin(t * scale + k) * inp["engine.thrust"] / 45200.0
    departed = inp["aircraft.mass"] > 9350.0 and model == "full"
    status = "departed" if departed else "completed"
    return RunResult(model=model, status=status, message="left the envelope" if departed else "",
                     t_final=float(t[-1]), n_rhs=100 + len(t), n_steps=len(t), n_rejected=0,
                     wall_s=time.perf_counter() % 1.0, columns=cols)


def fake_case(case, *, models, tolerances, channels) -> Outcome:
    """A deterministic stand-in for the pipeline: synthetic trajectories, summary rows."""
    trajectories = {m: _result(case, m) for m in models}
    runs = []
    for m, r in trajectories.items():
        runs.append({"case_id": case.case_id, "model": m, **case.inputs, "status": r.status,
                     "message": r.message, "t_final": r.t_final, "n_rhs": r.n_rhs,
                     "n_steps": r.n_steps, "wall_s": r.wall_s,
                     "max_abs_e_theta": float(np.max(np.abs(r["e_theta"]))),
                     "frac_dm_limited": float(np.mean(r["dm_limited"]))})
    pair = None
    if len(models) == 2:
        s, f = trajectories["simplified"], trajectories["full"]
        b1 = float(np.max(np.abs(f["theta"] - s["theta"])) / np.radians(1.5))
        # the fake's verdict: S always tracks; F departs for the heavy cases
        verdict = "unconservative" if f.status == "departed" else "transfers" if b1 <= 1.0 else "transfers_differs"
        pair = {"case_id": case.case_id, **case.inputs, "status_simplified": s.status,
                "status_full": f.status, "B1_theta": b1, "B1": b1, "B1_pass": b1 <= 1.0,
                "adequate": b1 <= 1.0, "verdict": verdict}
    return Outcome(case.case_id, runs, pair, trajectories)


def slow_case(case, *, models, tolerances, channels) -> Outcome:
    """:func:`fake_case` after sleeping ``$CLFSTUDY_TEST_SLEEP`` seconds."""
    time.sleep(float(os.environ.get(SLEEP_ENV, "0.05")))
    return fake_case(case, models=models, tolerances=tolerances, channels=channels)


PARENT_ENV = "CLFSTUDY_TEST_PARENT_PID"
MARKER_ENV = "CLFSTUDY_TEST_MARKER"


_worker_cases = 0


def parent_interrupting_case(case, *, models, tolerances, channels) -> Outcome:
    """:func:`slow_case`; a worker, at its second case (its first batch is committed by then,
    with one case per batch), touches the file ``$CLFSTUDY_TEST_MARKER`` and sends Ctrl-C
    (SIGINT) to the run's process ``$CLFSTUDY_TEST_PARENT_PID``, once."""
    global _worker_cases
    marker = os.environ[MARKER_ENV]
    _worker_cases += 1
    if _worker_cases >= 2:
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))  # one worker only
        except FileExistsError:
            pass
        else:
            os.kill(int(os.environ[PARENT_ENV]), signal.SIGINT)
    return slow_case(case, models=models, tolerances=tolerances, channels=channels)


def flaky_case(case, *, models, tolerances, channels) -> Outcome:
    """:func:`fake_case`, but raises for one (mass, thrust) combination."""
    if case.inputs["aircraft.mass"] == FAIL_MASS and case.inputs["engine.thrust"] == FAIL_THRUST:
        raise RuntimeError("boom in the case function")
    return fake_case(case, models=models, tolerances=tolerances, channels=channels)


# ---------------------------------------------------------------- helpers shared by the tests
def study_yaml(name: str = "quick", masses=(9200, 9300, 9400), thrusts=(45000, 45200),
               models=None, t_end: float = 2.0) -> str:
    """The text of a small grid study."""
    lines = [f"name: {name}", "description: a tiny test study", "grid:",
             f"  aircraft.mass: {list(masses)}", f"  engine.thrust: {list(thrusts)}"]
    if models is not None:
        lines.append(f"models: {list(models)}")
    lines.append(f"simulation: {{t_end: {t_end}, dt_out: 0.05}}")
    return "\n".join(lines) + "\n"


def write_study(directory, name: str = "quick", **kwargs):
    """Write :func:`study_yaml` to ``directory/<name>.yaml``; return the path."""
    from pathlib import Path

    path = Path(directory) / f"{name}.yaml"
    path.write_text(study_yaml(name, **kwargs))
    return path


def copy_results(results_dir, directory):
    """A copy of the results directory ``results_dir`` as ``directory/<its name>`` (files and
    their times as they are), for a test that writes into it; return the copy's path."""
    import shutil
    from pathlib import Path

    src = Path(results_dir)
    return Path(shutil.copytree(src, Path(directory) / src.name))


REPORT_FORMATS = ("pdf", "png", "svg", "html")
"""The formats of the session's shared report (``conftest.quick_report``): every format."""


def copy_report(drawn, directory):
    """A copy of a results directory with its report, ``(results, paths)`` as
    ``conftest.quick_report`` returns them, under ``directory`` (files and their times as they
    are, so the copy's report is unchanged for :func:`clfstudy.report.build_report`); the paths
    point into the copy."""
    out, paths = drawn
    copy = copy_results(out, directory)
    return copy, [copy / p.relative_to(out) for p in paths]


WALL_COLUMNS = ("wall_s",)
"""Columns that measure time and so differ between any two runs."""


def tables(results_dir):
    """(runs, pairs, trajectories) as read by pandas, wall-clock columns dropped, sorted."""
    from pathlib import Path

    import pandas as pd

    d = Path(results_dir)
    runs = pd.read_parquet(d / "runs.parquet")
    runs = runs.drop(columns=[c for c in runs.columns if c in WALL_COLUMNS])
    pairs = pd.read_parquet(d / "pairs.parquet") if (d / "pairs.parquet").exists() else None
    traj = pd.read_parquet(d / "trajectories")
    traj["model"] = traj["model"].astype(str)
    traj = traj.sort_values(["case_id", "model", "t"], kind="stable").reset_index(drop=True)
    return runs, pairs, traj


# ---------------------------------------------------------------- boundary refinement
def threshold_thrust(mass: float) -> float:
    """Where :func:`threshold_case` changes verdict along the thrust at ``mass`` [N]."""
    return 45000.0 + 3.7 * (mass - 9300.0)


def threshold_case(case, *, models, tolerances, channels) -> Outcome:
    """:func:`fake_case` whose pair is ``adequate`` exactly when the thrust is above
    :func:`threshold_thrust` of the mass (a known boundary in mass x thrust)."""
    out = fake_case(case, models=models, tolerances=tolerances, channels=channels)
    if out.pair is not None:
        inp = case.inputs
        out.pair["adequate"] = bool(inp["engine.thrust"] > threshold_thrust(inp["aircraft.mass"]))
    return out


def slow_threshold_case(case, *, models, tolerances, channels) -> Outcome:
    """:func:`threshold_case` after sleeping ``$CLFSTUDY_TEST_SLEEP`` seconds."""
    time.sleep(float(os.environ.get(SLEEP_ENV, "0.05")))
    return threshold_case(case, models=models, tolerances=tolerances, channels=channels)


def refine_study_yaml(name: str = "edge", masses=(9200, 9300, 9400), thrusts=(44000, 45000, 46000),
                      tolerance: float = 10.0, max_cases: int = 1000, target: str = "adequate") -> str:
    """A small grid study with a refine block along the thrust."""
    return (study_yaml(name, masses=masses, thrusts=thrusts, t_end=1.0)
            + f"refine: {{target: {target}, axes: [engine.thrust], "
              f"tolerance: {{engine.thrust: {tolerance}}}, max_cases: {max_cases}}}\n")


def tables_only(results, concurrently=None) -> dict:
    """A stand-in for :func:`clfstudy.store.compact` that writes the tables and the manifest
    (``concurrently``) but leaves the parts uncompacted."""
    if concurrently is not None:
        concurrently()
    return {}
