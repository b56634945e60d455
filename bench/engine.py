"""Engine benchmark: the compiled engine against the SciPy reference path, one process.

Run:  python bench/engine.py [--repeat N]

Prints, for each model on the nominal case at rtol 1e-8 / atol 1e-10: the run time of
the engine and of ``solve_ivp`` (RK45, the same Dormand-Prince pair) on the same
equations, their ratio, evaluations per run, microseconds per right-hand-side
evaluation (inside the integrator and alone), and the cold-compile and cached-start
times measured in fresh subprocesses.

Then the cost of wind, in the same process: microseconds per right-hand-side evaluation
in still air and in turbulence (the same states), the time to build a case's wind table,
and per run (table, integration and trajectory columns) still air against weak turbulence
(sigma 0.05 m/s: the same flight, the aircraft still tracks) and the light and moderate
presets (the aircraft loses tracking: a different, busier flight), with the ratios.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import njit

from clfstudy.sim.aircraft import resolve
from clfstudy.sim.control import N_CONTROL, closed_loop_rhs, closed_loop_rhs_wind
from clfstudy.sim.engine import simulate, warm_up
from clfstudy.sim.model import param_vector
from clfstudy.sim.reference import simulate_reference
from clfstudy.sim.wind import wind_table

RTOL, ATOL = 1e-8, 1e-10
START_SCRIPT = "import time; t=time.perf_counter(); import clfstudy.sim.engine as e; e.warm_up(); print(time.perf_counter()-t)"


@njit(cache=True)
def _rhs_loop(p, t, Y, repeats):
    dy = np.empty(6)
    work = np.empty(N_CONTROL)
    acc = 0.0
    for _ in range(repeats):
        for k in range(t.shape[0]):
            closed_loop_rhs(t[k], Y[k], p, dy, work)
            acc += dy[0]
    return acc


@njit(cache=True)
def _rhs_wind_loop(p, wind, t, Y, repeats):
    dy = np.empty(6)
    work = np.empty(N_CONTROL)
    acc = 0.0
    for _ in range(repeats):
        for k in range(t.shape[0]):
            closed_loop_rhs_wind(t[k], Y[k], p, wind, dy, work)
            acc += dy[0]
    return acc


WEAK = {"atmosphere": {"turbulence": {"sigma_u": 0.05, "sigma_w": 0.05, "seed": 1}}}
SEEDS = (1, 2, 3, 4, 5)


def _turbulence(intensity: str, seed: int) -> dict:
    return {"atmosphere": {"turbulence": {"intensity": intensity, "seed": seed}}}


def time_rhs_wind(model: str, repeats: int = 200, rounds: int = 7) -> tuple[float, float]:
    """CPU seconds per evaluation in still air and in moderate turbulence, on the same states (min of rounds)."""
    pr = resolve({})
    run = simulate(pr, model, rtol=RTOL, atol=ATOL)
    t = run["t"]
    Y = np.ascontiguousarray(np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")]))
    p = param_vector(pr, model)
    wind = wind_table(resolve(_turbulence("moderate", 1)))
    _rhs_loop(p, t, Y, 1)
    _rhs_wind_loop(p, wind, t, Y, 1)
    best = [math.inf, math.inf]
    for _ in range(rounds):  # alternate, so that a burst of load hits both alike
        for i, (fn, args) in enumerate(((_rhs_loop, (p, t, Y, repeats)), (_rhs_wind_loop, (p, wind, t, Y, repeats)))):
            start = time.process_time()
            fn(*args)
            best[i] = min(best[i], (time.process_time() - start) / (repeats * len(t)))
    return best[0], best[1]


def time_runs(groups: list, model: str, repeat: int, rounds: int = 5) -> list[tuple[float, float]]:
    """Per group of cases: CPU seconds per simulate() run (min over rounds, the groups alternating)
    and mean n_rhs."""
    for cases in groups:
        for case in cases:
            simulate(case, model, rtol=RTOL, atol=ATOL)
    best = [math.inf] * len(groups)
    n_rhs = [0.0] * len(groups)
    for _ in range(rounds):
        for g, cases in enumerate(groups):
            reps = max(1, repeat // len(cases))
            start = time.process_time()
            n = 0
            for _ in range(reps):
                for case in cases:
                    n += simulate(case, model, rtol=RTOL, atol=ATOL).n_rhs
            best[g] = min(best[g], (time.process_time() - start) / (reps * len(cases)))
            n_rhs[g] = n / (reps * len(cases))
    return list(zip(best, n_rhs))


def wind_section(repeat: int) -> None:
    print()
    print(f"wind: nominal case, rtol {RTOL:g}; CPU time of this process (min of alternating rounds); "
          f"per run = simulate() incl. its wind table; preset rows over seeds {SEEDS[0]}..{SEEDS[-1]}")
    start = time.process_time()
    for _ in range(200):
        wind_table(resolve(_turbulence("moderate", 1)))
    t_table = (time.process_time() - start) / 200
    print(f"wind table of a case (resolve + Dryden series): {t_table * 1e3:.3f} ms")
    print(f"{'model':<11} {'us/eval still':>13} {'us/eval turb':>12} {'ratio':>6}")
    for model in ("simplified", "full"):
        still, turb = time_rhs_wind(model)
        print(f"{model:<11} {still * 1e6:13.3f} {turb * 1e6:12.3f} {turb / still:6.2f}")
    print(f"{'model':<11} {'air':<22} {'ms/run':>7} {'n_rhs':>7} {'us/eval':>8} "
          f"{'run ratio':>9} {'n_rhs ratio':>11} {'eval ratio':>10}")
    labels = ("still air", "weak (sigma 0.05 m/s)", "light preset", "moderate preset")
    for model in ("simplified", "full"):
        groups = [[None], [WEAK], [_turbulence("light", s) for s in SEEDS],
                  [_turbulence("moderate", s) for s in SEEDS]]
        rows = time_runs(groups, model, repeat)
        base_t, base_n = rows[0]
        for label, (t_run, n_rhs) in zip(labels, rows):
            print(f"{model:<11} {label:<22} {t_run * 1e3:7.3f} {n_rhs:7.0f} {t_run / n_rhs * 1e6:8.3f} "
                  f"{t_run / base_t:9.2f} {n_rhs / base_n:11.2f} {(t_run / n_rhs) / (base_t / base_n):10.2f}")
    print("run ratio = ms/run over still air's; eval ratio = cost per right-hand side over still air's "
          "(the run ratio without the extra steps the turbulent flight needs)")


def time_rhs(model: str, repeats: int = 300) -> float:
    """Seconds per closed-loop evaluation, on the states of the nominal trajectory."""
    pr = resolve({})
    run = simulate(pr, model, rtol=RTOL, atol=ATOL)
    t = run["t"]
    Y = np.ascontiguousarray(np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")]))
    p = param_vector(pr, model)
    _rhs_loop(p, t, Y, 1)
    start = time.perf_counter()
    _rhs_loop(p, t, Y, repeats)
    return (time.perf_counter() - start) / (repeats * len(t))


def start_times() -> tuple[float, float]:
    """Cold compile (empty numba cache) and cached start, each in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        cold = float(subprocess.check_output([sys.executable, "-c", START_SCRIPT], env=env, text=True))
        cached = float(subprocess.check_output([sys.executable, "-c", START_SCRIPT], env=env, text=True))
    return cold, cached


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50, help="engine runs per model (default 50)")
    parser.add_argument("--ref-repeat", type=int, default=3, help="reference runs per model (default 3)")
    args = parser.parse_args()

    cold, cached = start_times()
    warm_up()
    print(f"engine benchmark: nominal case, rtol {RTOL:g}, atol {ATOL:g}, one process after warm-up")
    print(f"cold compile (empty cache): {cold:.2f} s   cached start: {cached:.3f} s")
    print(f"{'model':<11} {'engine ms':>9} {'scipy ms':>9} {'ratio':>7} {'n_rhs':>6} {'scipy nfev':>10} "
          f"{'us/eval in run':>14} {'us/eval alone':>13}")
    for model in ("simplified", "full"):
        runs = [simulate(None, model, rtol=RTOL, atol=ATOL) for _ in range(args.repeat)]
        t_engine = min(r.wall_s for r in runs)
        start = time.perf_counter()
        for _ in range(args.repeat):
            simulate(None, model, rtol=RTOL, atol=ATOL)
        t_engine_total = (time.perf_counter() - start) / args.repeat
        refs = [simulate_reference(None, model, rtol=RTOL, atol=ATOL, method="RK45")
                for _ in range(args.ref_repeat)]
        t_ref = min(r["wall_s"] for r in refs)
        n_rhs = runs[0].n_rhs
        print(f"{model:<11} {t_engine_total * 1e3:9.3f} {t_ref * 1e3:9.1f} {t_ref / t_engine_total:7.0f} "
              f"{n_rhs:6d} {refs[0]['nfev']:10d} {t_engine / n_rhs * 1e6:14.2f} {time_rhs(model) * 1e6:13.2f}")
    print("ratio = scipy solve_ivp(RK45) run time / engine simulate() run time (incl. trajectory columns)")
    wind_section(args.repeat)


if __name__ == "__main__":
    main()
