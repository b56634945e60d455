"""Work-precision benchmark: the engine's methods against the integrators a user would pick instead.

Run:  python bench/peers.py [--rounds N] [--cpu K]

One process pinned to one core (``os.sched_setaffinity``).  On the nominal case, both models,
for rtol 1e-6 .. 1e-12 (atol = rtol / 100) it times, interleaved round by round (min over the
rounds), each integrator on the same closed loop:

* the engine, ``simulate(..., outputs="states")`` with ``method="dop853"`` and ``"dp5"``, and the
  default ``simulate()`` (DOP853, every trajectory column);
* SciPy's ``solve_ivp`` with ``RK45`` and ``DOP853`` around :func:`clfstudy.compiled_rhs`;
* numbalsoda's ``dop853`` and ``lsoda`` on a ``numba.cfunc`` around the same function, when
  numbalsoda is installed (optional, for this benchmark only: it builds from source with a
  Fortran compiler, e.g. ``apt-get install gfortran cmake && pip install numbalsoda``).

The error is the max |theta - theta_ref| over the output grid [deg] against the engine's DOP853 at
rtol 1e-13 (its agreement with Dormand-Prince 5(4) at rtol 1e-12, an independent method, is
printed).  Then the cost of one right-hand-side evaluation: the function as the engine calls it
(numba arrays) against the same function through a ``cfunc`` on raw pointers (carray views), both
called in a compiled loop over the states of a run.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from numba import carray, cfunc, njit, types

import clfstudy
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.control import N_CONTROL
from clfstudy.sim.model import N_PARAMS

RTOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
MODELS = ("simplified", "full")
RHS = clfstudy.compiled_rhs()
N = 6

_rhs_sig = types.void(types.double, types.CPointer(types.double), types.CPointer(types.double),
                      types.CPointer(types.double))


@cfunc(_rhs_sig, cache=True)
def rhs_cfunc(t, u, du, data):
    """numbalsoda's signature around the engine's function: data = (p, work)."""
    y = carray(u, (N,))
    dy = carray(du, (N,))
    d = carray(data, (N_PARAMS + N_CONTROL,))
    RHS(t, y, d[:N_PARAMS], dy, d[N_PARAMS:])


@cfunc(_rhs_sig, cache=True)
def counting_cfunc(t, u, du, data):
    """:func:`rhs_cfunc` that also counts its calls in ``data[-1]`` (data = (p, work, count))."""
    y = carray(u, (N,))
    dy = carray(du, (N,))
    d = carray(data, (N_PARAMS + N_CONTROL + 1,))
    d[N_PARAMS + N_CONTROL] += 1.0
    RHS(t, y, d[:N_PARAMS], dy, d[N_PARAMS:N_PARAMS + N_CONTROL])


@njit(cache=True)
def _loop_arrays(t, Y, p, work, repeats):
    y = np.empty(N)
    dy = np.empty(N)
    acc = 0.0
    for _ in range(repeats):
        for k in range(t.shape[0]):
            for i in range(N):
                y[i] = Y[k, i]
            RHS(t[k], y, p, dy, work)
            acc += dy[0]
    return acc


_raw = rhs_cfunc.ctypes


@njit  # not cached: it calls the cfunc through its address
def _loop_raw(t, Y, data, repeats):
    y = np.empty(N)
    dy = np.empty(N)
    acc = 0.0
    for _ in range(repeats):
        for k in range(t.shape[0]):
            for i in range(N):
                y[i] = Y[k, i]
            _raw(t[k], y.ctypes, dy.ctypes, data.ctypes)
            acc += dy[0]
    return acc


def theta_error_deg(theta, ref):
    return float(np.degrees(np.abs(np.asarray(theta) - ref).max()))


NOMINAL = resolve({})
"""The nominal case, resolved once: a :class:`clfstudy.sim.aircraft.CaseParams` is taken as it is, as the
peers take the arguments :func:`clfstudy.rhs_arguments` built once (validating a case tree costs
about 0.25 ms a call, measured by :func:`python_overhead`)."""


def solvers(model, rtol):
    """name -> callable returning ``(theta samples, evaluations or None)`` of one run at this tolerance,
    and name -> the same run counting its evaluations, where the timed one cannot count them."""
    atol = rtol / 100.0
    counts = {}
    y0, p, work, t_out = clfstudy.rhs_arguments(None, model)
    data = np.concatenate([p, work])
    case = NOMINAL
    def engine(**options):
        run = clfstudy.simulate(case, model, rtol=rtol, atol=atol, **options)
        return run["theta"], run.n_rhs

    out = {
        "engine dop853 states": lambda: engine(method="dop853", outputs="states"),
        "engine dp5 states": lambda: engine(method="dp5", outputs="states"),
        "engine default simulate()": lambda: engine(),
    }
    try:
        import numbalsoda
    except ImportError:
        numbalsoda = None
    if numbalsoda is not None:
        address = rhs_cfunc.address
        counted = np.concatenate([data, [0.0]])

        def peer(solve):
            counted[-1] = 0.0  # the counting cfunc's tally, read after the run (not timed: see below)
            theta = solve(counting_cfunc.address, y0, t_out, data=counted, rtol=rtol, atol=atol)[0][:, 1]
            return theta, int(counted[-1])

        # timed on the plain cfunc; the error and the evaluations from the counting one (same bits)
        out["numbalsoda dop853"] = lambda: (numbalsoda.dop853(address, y0, t_out, data=data, rtol=rtol,
                                                              atol=atol)[0][:, 1], None)
        out["numbalsoda lsoda"] = lambda: (numbalsoda.lsoda(address, y0, t_out, data=data, rtol=rtol,
                                                            atol=atol)[0][:, 1], None)
        counts["numbalsoda dop853"] = lambda: peer(numbalsoda.dop853)
        counts["numbalsoda lsoda"] = lambda: peer(numbalsoda.lsoda)
    from scipy.integrate import solve_ivp
    dy = np.empty(N)

    def fun(t, y):
        RHS(t, y, p, dy, work)
        return dy.copy()

    def scipy(method):
        sol = solve_ivp(fun, (0.0, t_out[-1]), y0, method=method, t_eval=t_out, rtol=rtol, atol=atol)
        return sol.y[1], sol.nfev

    if rtol >= 1e-10:  # the Python-level right-hand side makes the tighter ones take seconds
        out["scipy RK45"] = lambda: scipy("RK45")
    out["scipy DOP853"] = lambda: scipy("DOP853")
    return out, counts


def work_precision(rounds):
    rows = []
    for model in MODELS:
        ref = clfstudy.simulate(None, model, rtol=1e-13, atol=1e-15, method="dop853")
        other = clfstudy.simulate(None, model, rtol=1e-12, atol=1e-14, method="dp5")
        print(f"{model}: reference DOP853 rtol 1e-13 against dp5 rtol 1e-12: "
              f"{theta_error_deg(other['theta'], ref['theta']):.1e} deg")
        for rtol in RTOLS:
            runs, counting = solvers(model, rtol)
            best = {name: math.inf for name in runs}
            err, evals = {}, {}
            for name, run in runs.items():  # warm-up (compile), the error and the evaluations
                theta, evals[name] = counting[name]() if name in counting else run()
                err[name] = theta_error_deg(theta, ref["theta"])
            for _ in range(rounds):
                for name, run in runs.items():
                    start = time.perf_counter()
                    run()
                    best[name] = min(best[name], time.perf_counter() - start)
            for name in runs:
                rows.append((model, rtol, name, best[name] * 1e3, err[name], evals[name]))
    return rows


def rhs_cost(rounds, repeats=5):
    """Nanoseconds per evaluation: the engine's call (numba arrays) and the cfunc on raw pointers."""
    run = clfstudy.simulate(None, "full")
    t = np.ascontiguousarray(run["t"])
    Y = np.ascontiguousarray(np.column_stack([run[k] for k in ("v", "theta", "alpha", "q", "h", "dP")]))
    _, p, work, _ = clfstudy.rhs_arguments(None, "full")
    data = np.concatenate([p, work])
    _loop_arrays(t, Y, p, work, 1)
    _loop_raw(t, Y, data, 1)
    best_a = best_r = math.inf
    n = repeats * len(t)
    for _ in range(max(5 * rounds, 45)):  # short interleaved chunks, min taken: robust to a busy machine
        start = time.perf_counter()
        _loop_arrays(t, Y, p, work, repeats)
        best_a = min(best_a, (time.perf_counter() - start) / n)
        start = time.perf_counter()
        _loop_raw(t, Y, data, repeats)
        best_r = min(best_r, (time.perf_counter() - start) / n)
    return best_a * 1e9, best_r * 1e9


def python_overhead(rounds=300):
    """Microseconds of Python around one call, on a run of one output step (t_end = dt_out = 1 ms):
    ``simulate`` on a resolved case (both output forms), the compiled integration alone on the
    same run, and the validation of a case tree (``simulate(None)`` does it on every call)."""
    from clfstudy.sim import engine
    from clfstudy.sim.model import N_STATE, param_vector
    from clfstudy.study import check_case

    short = resolve({"simulation": {"t_end": 1e-3, "dt_out": 1e-3}})
    p = param_vector(short, "full")
    seg_t, seg_P = engine.segment_arrays(short)
    y0 = clfstudy.rhs_arguments(short, "full").y0
    t_out = engine.output_times(short.t_end, short.dt_out)
    Y = np.empty((len(t_out), N_STATE))
    calls = {
        "empty Python call": lambda: None,
        "compiled integration alone": lambda: engine.integrate(p, seg_t, seg_P, y0, t_out, 1e-8, 1e-10, 1.0,
                                                               1000, 0.0, Y, None, engine.DOP853),
        "simulate(case, outputs='states')": lambda: clfstudy.simulate(short, "full", outputs="states"),
        "simulate(case)": lambda: clfstudy.simulate(short, "full"),
        "validating a case tree": lambda: check_case(None),
    }
    best = {name: math.inf for name in calls}
    for call in calls.values():
        call()
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            best[name] = min(best[name], time.perf_counter() - start)
    return {name: value * 1e6 for name, value in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=9, help="interleaved rounds (min taken)")
    parser.add_argument("--cpu", type=int, default=None, help="the core to pin to (default: the last allowed)")
    args = parser.parse_args()
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    print(f"pinned to core {cpu}; {args.rounds} interleaved rounds, min taken")
    rows = work_precision(args.rounds)
    print()
    print("| model | rtol | integrator | ms per run | max theta error [deg] | evaluations |")
    print("|---|---|---|---|---|---|")
    for model, rtol, name, ms, err, n in rows:
        print(f"| {model} | {rtol:.0e} | {name} | {ms:.3f} | {err:.1e} | {n} |")
    us = python_overhead()
    print()
    print("Python around one call (one output step), min of 300 interleaved rounds: "
          + ", ".join(f"{name} {value:.1f} us" for name, value in us.items()))
    kernel = us["compiled integration alone"]
    states, full = us["simulate(case, outputs='states')"], us["simulate(case)"]
    print(f"simulate minus the compiled integration: states {states - kernel:.1f} us, "
          f"all columns {full - kernel:.1f} us")
    engine_ns, raw_ns = rhs_cost(args.rounds)
    print()
    print(f"right-hand side per evaluation: {engine_ns:.0f} ns as the engine calls it, {raw_ns:.0f} ns through "
          f"a cfunc on raw pointers (ratio {engine_ns / raw_ns:.3f})")


if __name__ == "__main__":
    main()
