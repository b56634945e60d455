"""Benchmark: the study path at scale against its limit, run_pair in warm workers.

Usage::

    python bench/scale.py [--jobs 2] [--quick]

Prints, in one run on ``--jobs`` cores (default 2), the five figures of a large study:

1. a 20,000-case grid near the nominal case (adequacy on, ``output: {trajectories: none}``,
   no report) through ``clfstudy.run_study`` (loky), against its limit:
   :func:`clfstudy.run_pair` over the same cases in ``--jobs`` warm worker processes with
   nothing written (target >= 90 %);
2. the same grid at 2,000 cases with ``trajectories: all``, against its own limit
   (target >= 75 %);
3. peak memory (this process and its children) of the 20,000-case study over the
   2,000-case one, both ``none`` (target <= 1.25);
4. ``clfstudy report`` (a separate process) on the 20,000-case results over the same on
   the 2,000-case results, both ``none`` (target <= 1.5);
5. loading, validating and expanding the 20,000 cases as a share of the study's wall
   time (target <= 5 %).

``--quick`` runs 2,000 and 200 cases instead of 20,000 and 2,000.  Prints measured numbers only;
nothing is asserted.  The machine's other load changes every figure: run it when quiet.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from study import PeakRSS, fresh_workers  # noqa: E402  (bench/study.py)

NOMINAL = {"aircraft.mass": 9300.0, "engine.thrust": 45200.0, "atmosphere.rho_scale": 1.0}
SPREAD = 0.01
"""Grid half-width, as a fraction of the nominal value."""
CHUNKS_PER_WORKER = 8
"""Chunks of cases per worker process in the limit's measurement."""


def grid_shape(n_cases: int) -> tuple[int, int, int]:
    """Three axis lengths whose product is exactly ``n_cases``, as even as its divisors allow."""
    def near_root(n: int, k: int) -> int:
        a = max(1, round(n ** (1 / k)))
        return next(d for d in sorted(range(1, n + 1), key=lambda d: (abs(d - a), d))
                    if n % d == 0)

    a = near_root(n_cases, 3)
    b = near_root(n_cases // a, 2)
    return a, b, n_cases // (a * b)


def study_text(name: str, n_cases: int, *, trajectories: str | None) -> str:
    lines = [f"name: {name}", "description: scale benchmark grid near the nominal case", "grid:"]
    for (key, nominal), n in zip(NOMINAL.items(), grid_shape(n_cases)):
        values = np.linspace(nominal * (1 - SPREAD), nominal * (1 + SPREAD), n) if n > 1 else [nominal]
        lines.append(f"  {key}: [{', '.join(repr(round(float(v), 8)) for v in values)}]")
    if trajectories is not None:
        lines.append(f"output: {{trajectories: {trajectories}}}")
    return "\n".join(lines) + "\n"


def run_whole_study(path: Path, out: Path, jobs: int) -> dict:
    """Load, validate and expand ``path``, then run it (loky, no report): wall times, peak RSS."""
    from clfstudy.run.runner import check_study, run_study
    from clfstudy.study import load_study

    start = time.perf_counter()
    check_study(load_study(path))  # the trim of every case, as run_study checks it first
    checked = time.perf_counter() - start
    fresh_workers()
    with PeakRSS() as rss:
        start = time.perf_counter()
        study = load_study(path)
        loaded = time.perf_counter()
        summary = run_study(study, out, jobs=jobs, backend="loky")
        wall = time.perf_counter() - start
    fresh_workers()
    return {"study": study, "summary": summary, "wall": wall, "load": loaded - start,
            "check": checked - (loaded - start), "rss": rss.peak, "rate": summary.n_cases / wall}


def _pairs(cases: list, tolerances: dict, channels: tuple) -> int:
    import clfstudy

    for case in cases:
        clfstudy.run_pair(case, tolerances=tolerances, channels=channels)
    return len(cases)


def limit_rate(study, jobs: int) -> tuple[float, float]:
    """Cases/s of :func:`clfstudy.run_pair` over every case of ``study`` in ``jobs`` warm loky
    workers, nothing written; and the wall time [s]."""
    import joblib

    trees = list(study.cases)  # (each chunk's cases are pickled to its worker)
    n_chunks = jobs * CHUNKS_PER_WORKER
    chunks = [trees[i::n_chunks] for i in range(n_chunks)]
    extra = (dict(study.tolerances), tuple(study.channels))
    fresh_workers()
    with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
        par = joblib.Parallel(n_jobs=jobs)
        par(joblib.delayed(_pairs)(trees[:1], *extra) for _ in range(jobs))  # warm workers
        start = time.perf_counter()
        n = sum(par(joblib.delayed(_pairs)(c, *extra) for c in chunks if c))
        wall = time.perf_counter() - start
    fresh_workers()
    return n / wall, wall


def report_seconds(results: Path) -> float:
    """Wall time of ``clfstudy report DIR`` in a fresh process [s]."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")]),
           "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "clfstudy", "report", str(results)], env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        print(f"  (report exited {done.returncode}: {done.stderr.strip().splitlines()[-1:]})")
    return wall


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="2,000 and 200 cases")
    args = parser.parse_args(argv)
    big, small = (2_000, 200) if args.quick else (20_000, 2_000)
    jobs = args.jobs
    none = label = "none"

    from clfstudy.run.pipeline import warm_up

    print(f"numba warm-up (compile or load the cache): {warm_up():.2f} s")
    print(f"{jobs} jobs, {os.cpu_count()} cores seen, load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="clfstudy-scale-") as tmp:
        work = Path(tmp)
        runs = {}
        for name, n, traj in (("big_none", big, none), ("small_none", small, none),
                              ("small_all", small, None)):
            path = work / f"{name}.yaml"
            path.write_text(study_text(name, n, trajectories=traj))
            runs[name] = run_whole_study(path, work / name, jobs)
            s = runs[name]["summary"]
            print(f"study {name}: {s.n_cases} cases ({' x '.join(map(str, grid_shape(n)))}), "
                  f"batch size {s.batch_size}: {runs[name]['wall']:.1f} s -> "
                  f"{runs[name]['rate']:.1f} cases/s; load+validate+expand {runs[name]['load']:.2f} s, "
                  f"trim checks {runs[name]['check']:.2f} s; "
                  f"phases " + ", ".join(f"{k} {v:.1f} s" for k, v in (s.phases or {}).items())
                  + f"; peak RSS {runs[name]['rss'] / 2**20:.0f} MiB")
        limits = {}
        for name in ("big_none", "small_all"):
            limits[name] = limit_rate(runs[name]["study"], jobs)
            print(f"limit of {name}: run_pair over its {len(runs[name]['study'].cases)} cases in {jobs} "
                  f"warm workers: {limits[name][1]:.1f} s -> {limits[name][0]:.1f} cases/s")
        reports = {name: report_seconds(work / name) for name in ("big_none", "small_none")}
    b, s_all = runs["big_none"], runs["small_all"]
    print()
    print(f"1. {big} cases, trajectories {label}, no report: {b['rate']:.1f} / {limits['big_none'][0]:.1f} "
          f"cases/s = {100 * b['rate'] / limits['big_none'][0]:.0f} % of the limit (target >= 90 %)")
    print(f"2. {small} cases, trajectories all: {s_all['rate']:.1f} / {limits['small_all'][0]:.1f} cases/s "
          f"= {100 * s_all['rate'] / limits['small_all'][0]:.0f} % of the limit (target >= 75 %)")
    ratio = b["rss"] / runs["small_none"]["rss"]
    print(f"3. peak RSS parent + workers, {big} / {small} cases ({label}): "
          f"{b['rss'] / 2**20:.0f} / {runs['small_none']['rss'] / 2**20:.0f} MiB = {ratio:.2f} "
          f"(target <= 1.25)")
    print(f"4. clfstudy report, {big} / {small} cases ({label}): {reports['big_none']:.1f} / "
          f"{reports['small_none']:.1f} s = {reports['big_none'] / reports['small_none']:.2f} "
          f"(target <= 1.5)")
    head = b["load"] + b["check"]
    print(f"5. load+validate+expand {big} cases, every trim checked: {head:.2f} s of {b['wall']:.1f} s "
          f"= {100 * head / b['wall']:.1f} % (target <= 5 %; {b['load']:.2f} s without the trims)")
    if not math.isfinite(ratio):
        print("  (a peak RSS was not measured)")


if __name__ == "__main__":
    main()
