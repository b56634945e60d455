"""Benchmark: the cost of the adequacy metrics, a study with them against the same study without.

Usage::

    python bench/adequacy.py [--n-cases 64] [--jobs 1] [--t-end 31.4]

Measures, in one run:

1. the study (a grid over mass x thrust near the nominal case, both models) with
   ``adequacy: {enabled: false}`` and with the metrics on, run alternately through
   ``clfstudy.runner.run_study`` into fresh directories (serial with ``--jobs 1``, loky
   otherwise): the wall and CPU times (parent and reaped workers) of each, and their ratios
   (on / off; the target is at most 1.5);
2. where the adequacy time goes, on the first few cases in this process: the closed-loop
   spectra A_cl of both runs (T3/T4), the canonical J_e and zero dynamics at the run's own
   states, the zero dynamics along the manifold, and the pair row (:func:`clfstudy.adequacy.
   compare_pair`), each per pair.

Prints measured numbers only; nothing is asserted.  Timings on a loaded machine say little:
take the figures on a quiet one.
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

NOMINAL = {"aircraft.mass": 9300.0, "engine.thrust": 45200.0}
SPREAD = 0.005
"""Grid half-width, as a fraction of the nominal value."""
BREAKDOWN_CASES = 4
"""Cases timed part by part in this process."""


def make_study(n_cases: int, t_end: float, *, adequacy: bool):
    from clfstudy.study import study_from_mapping

    k = max(1, round(n_cases ** 0.5))
    grid = {name: [round(float(v), 3) for v in np.linspace(x * (1 - SPREAD), x * (1 + SPREAD), k)]
            for name, x in NOMINAL.items()}
    return study_from_mapping({"name": f"bench-adequacy-{'on' if adequacy else 'off'}", "grid": grid,
                               "simulation": {"t_end": t_end}, "adequacy": {"enabled": adequacy}})


def cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def timed_study(study, jobs: int) -> tuple[float, float]:
    from clfstudy.run.runner import run_study

    backend = "serial" if jobs == 1 else "loky"
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu = time.perf_counter(), cpu_seconds()
        run_study(study, Path(tmp) / "out", jobs=jobs, backend=backend)
        return time.perf_counter() - wall, cpu_seconds() - cpu


def breakdown(study) -> dict[str, float]:
    """Seconds per pair of each part of the adequacy work, on the first cases."""
    from clfstudy import adequacy
    from clfstudy.run.pipeline import (
        run_loop,
        run_spectrum,
        run_zero_dynamics,
        spectrum_index,
    )
    from clfstudy.sim.aircraft import resolve
    from clfstudy.sim.engine import simulate
    from clfstudy.sim.wind import wind_table
    from clfstudy.trajectory import MODELS

    parts = {"simulation (both runs)": 0.0, "A_cl spectra (T3/T4)": 0.0,
             "J_e spectra and zero dynamics at the run's states": 0.0,
             "zero dynamics along the manifold": 0.0, "pair row (compare_pair)": 0.0}
    cases = list(study.cases)[:BREAKDOWN_CASES]
    for case in cases:
        params = resolve(case.tree)
        wind = wind_table(params)
        start = time.perf_counter()
        runs = {m: simulate(params, m, wind=wind) for m in MODELS}
        parts["simulation (both runs)"] += time.perf_counter() - start
        start = time.perf_counter()
        loops = {m: run_loop(params, r, wind) for m, r in runs.items()}
        parts["A_cl spectra (T3/T4)"] += time.perf_counter() - start
        start = time.perf_counter()
        index = spectrum_index(params, list(runs.values()))
        spectra = {m: run_spectrum(params, r, index) for m, r in runs.items()}
        parts["J_e spectra and zero dynamics at the run's states"] += time.perf_counter() - start
        start = time.perf_counter()
        for m in MODELS:
            run_zero_dynamics(params, m)
        parts["zero dynamics along the manifold"] += time.perf_counter() - start
        start = time.perf_counter()
        s, f = runs[MODELS[0]], runs[MODELS[1]]
        adequacy.compare_pair(s.columns, f.columns, status_s=s.status, status_f=f.status,
                              loop_s=loops[MODELS[0]], loop_f=loops[MODELS[1]],
                              spectrum_s=spectra[MODELS[0]], spectrum_f=spectra[MODELS[1]])
        parts["pair row (compare_pair)"] += time.perf_counter() - start
    return {name: value / len(cases) for name, value in parts.items()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--n-cases", type=int, default=64)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--t-end", type=float, default=31.4)
    args = parser.parse_args(argv)

    from clfstudy.run.pipeline import warm_up

    warm_up()  # every kernel loaded before anything is timed
    off = make_study(args.n_cases, args.t_end, adequacy=False)
    on = make_study(args.n_cases, args.t_end, adequacy=True)
    wall_off, cpu_off = timed_study(off, args.jobs)
    wall_on, cpu_on = timed_study(on, args.jobs)
    n = len(on.cases)
    print(f"{n} cases x 2 models, t_end {args.t_end:g} s, jobs {args.jobs}")
    print(f"  adequacy off: wall {wall_off:8.2f} s   cpu {cpu_off:8.2f} s")
    print(f"  adequacy on:  wall {wall_on:8.2f} s   cpu {cpu_on:8.2f} s")
    print(f"  ratio on/off: wall {wall_on / wall_off:6.2f}     cpu {cpu_on / cpu_off:6.2f}   (target <= 1.5)")
    print(f"  adequacy cost per pair: {(wall_on - wall_off) / n * 1e3:.1f} ms wall")
    print(f"where the time goes, per pair (first {min(BREAKDOWN_CASES, n)} cases, this process):")
    for name, seconds in breakdown(on).items():
        print(f"  {name:52s} {seconds * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
