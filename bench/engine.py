"""Engine benchmark: the compiled engine against the SciPy reference path, one process.

Run:  python bench/engine.py [--repeat N]

Prints, for each model on the nominal case at rtol 1e-8 / atol 1e-10: the run time of
the engine and of ``solve_ivp`` (RK45, the same Dormand-Prince pair) on the same
equations, their ratio, evaluations per run, microseconds per right-hand-side
evaluation (inside the integrator and alone), and the cold-compile and cached-start
times measured in fresh subprocesses.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import njit

from clfstudy.aircraft import resolve
from clfstudy.control import N_CONTROL, closed_loop_rhs
from clfstudy.engine import simulate, warm_up
from clfstudy.model import param_vector
from clfstudy.reference import simulate_reference

RTOL, ATOL = 1e-8, 1e-10
START_SCRIPT = "import time; t=time.perf_counter(); import clfstudy.engine as e; e.warm_up(); print(time.perf_counter()-t)"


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


if __name__ == "__main__":
    main()
