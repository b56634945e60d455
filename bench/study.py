"""Benchmark: a whole study end to end against the SciPy reference and the engine's own limit.

Usage::

    python bench/study.py [--n-cases 1000] [--jobs 2] [--quick]

Measures, on ``--jobs`` cores (default 2):

1. the study: a grid over mass x thrust x rho_scale near nominal (10 x 10 x 10
   for 1000 cases), validated, simulated on both models, adequacy computed and
   written (``clfstudy.runner.run_study``, loky, no report): runs/s;
2. the same cases through the SciPy reference path
   (``clfstudy.reference.simulate_reference``), a serial loop timed on a sample
   (>= 5 runs per model) and scaled by the number of cores: runs/s, and the
   ratio study / reference;
3. the engine's own rate on a sample of >= 100 cases, both models, with no I/O
   and no adequacy (joblib over ``clfstudy.engine.simulate``): the limit, and
   the fraction of it the study achieves; likewise ``pipeline.run_case`` alone
   (simulation + T3/T4 figures + adequacy, no I/O), which separates the cost of
   the adequacy metrics from the runner's own overhead;
4. peak RSS (parent + children) of the full study and of a quarter-size study:
   memory should stay flat.

Prints measured numbers only; nothing is asserted.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import psutil  # noqa: E402

NOMINAL = {"aircraft.mass": 9300.0, "engine.thrust": 45200.0, "atmosphere.rho_scale": 1.0}
SPREAD = 0.01
"""Grid half-width, as a fraction of the nominal value."""
RSS_PERIOD = 0.05
"""Seconds between two RSS samples."""


def grid_shape(n_cases: int) -> tuple[int, int, int]:
    """Axis lengths whose product is close to ``n_cases`` (10 x 10 x 10 for 1000)."""
    k = max(1, round(n_cases ** (1 / 3)))
    return k, k, max(1, round(n_cases / (k * k)))


def study_text(name: str, n_cases: int) -> str:
    lines = [f"name: {name}", "description: benchmark grid near the nominal case", "grid:"]
    for (key, nominal), n in zip(NOMINAL.items(), grid_shape(n_cases)):
        values = np.linspace(nominal * (1 - SPREAD), nominal * (1 + SPREAD), n) if n > 1 else [nominal]
        lines.append(f"  {key}: [{', '.join(repr(round(float(v), 6)) for v in values)}]")
    return "\n".join(lines) + "\n"


class PeakRSS:
    """Peak resident memory of this process and all its children, sampled in a thread."""

    def __init__(self):
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self):
        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            for p in [me] + me.children(recursive=True):
                try:
                    total += p.memory_info().rss
                except psutil.Error:
                    pass
            self.peak = max(self.peak, total)
            self._stop.wait(RSS_PERIOD)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def fresh_workers():
    """Shut the reusable loky workers down, so that each measurement starts them anew."""
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)


def run_whole_study(name: str, n_cases: int, jobs: int, workdir: Path) -> dict:
    from clfstudy.runner import run_study
    from clfstudy.study import load_study

    path = workdir / f"{name}.yaml"
    path.write_text(study_text(name, n_cases))
    fresh_workers()
    with PeakRSS() as rss:
        start = time.perf_counter()
        study = load_study(path)
        summary = run_study(study, workdir / name, jobs=jobs, backend="loky", progress=False)
        wall = time.perf_counter() - start
    return {"study": study, "summary": summary, "wall": wall, "rss": rss.peak,
            "rate": summary.n_runs / wall}


def reference_rate(cases, models, per_model: int, jobs: int) -> tuple[float, int]:
    """Runs/s of the SciPy path on ``jobs`` cores, from a serial loop of ``per_model`` runs per model."""
    from clfstudy.reference import simulate_reference

    times = []
    picks = [cases[i] for i in np.linspace(0, len(cases) - 1, per_model).round().astype(int)]
    for model in models:
        for case in picks:
            sim = case.tree["simulation"]
            start = time.perf_counter()
            simulate_reference(case.tree, model, rtol=sim["rtol"], atol=sim["atol"])
            times.append(time.perf_counter() - start)
    return jobs / statistics.mean(times), len(times)


def _engine_runs(trees, models):
    from clfstudy.engine import simulate

    for tree in trees:
        for model in models:
            simulate(tree, model)
    return len(trees) * len(models)


def _pipeline_runs(cases, models, tolerances, channels):
    from clfstudy.pipeline import run_case

    for case in cases:
        run_case(case, models=models, tolerances=tolerances, channels=channels)
    return len(cases) * len(models)


def parallel_rate(fn, items, extra: tuple, jobs: int) -> tuple[float, int]:
    """Runs/s of ``fn(chunk, *extra)`` over ``items`` on ``jobs`` warm loky workers (no I/O)."""
    import joblib

    chunks = [items[i::jobs * 4] for i in range(jobs * 4)]
    fresh_workers()
    with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
        par = joblib.Parallel(n_jobs=jobs)
        par(joblib.delayed(fn)(items[:1], *extra) for _ in range(jobs))  # compile / load caches
        start = time.perf_counter()
        n = sum(par(joblib.delayed(fn)(c, *extra) for c in chunks if c))
        wall = time.perf_counter() - start
    return n / wall, n


def engine_limit(cases, models, n_sample: int, jobs: int) -> tuple[float, int]:
    """Runs/s of ``engine.simulate`` alone on ``jobs`` processes (warm workers, no I/O)."""
    picks = [cases[i].tree for i in np.linspace(0, len(cases) - 1, n_sample).round().astype(int)]
    return parallel_rate(_engine_runs, picks, (models,), jobs)


def pipeline_limit(study, n_sample: int, jobs: int) -> tuple[float, int]:
    """Runs/s of ``pipeline.run_case`` (simulation + adequacy) alone: the study without I/O."""
    cases = study.cases
    picks = [cases[i] for i in np.linspace(0, len(cases) - 1, n_sample).round().astype(int)]
    return parallel_rate(_pipeline_runs, picks,
                         (tuple(study.models), dict(study.tolerances), tuple(study.channels)), jobs)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-cases", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true",
                        help="64 cases, 5 reference runs per model, 20 engine cases")
    args = parser.parse_args(argv)
    n_cases = 64 if args.quick else args.n_cases
    n_engine = 20 if args.quick else max(100, min(n_cases, 200))
    jobs = args.jobs

    from clfstudy.engine import warm_up

    print(f"numba warm-up (compile or load the cache): {warm_up():.2f} s")
    with tempfile.TemporaryDirectory(prefix="clfstudy-bench-") as tmp:
        work = Path(tmp)
        big = run_whole_study("bench_full", n_cases, jobs, work)
        small = run_whole_study("bench_quarter", max(1, n_cases // 4), jobs, work)
    study, s = big["study"], big["summary"]
    models = tuple(study.models)
    print(f"study: {s.n_cases} cases ({' x '.join(map(str, grid_shape(n_cases)))}), {s.n_runs} runs, "
          f"{jobs} jobs, batch size {s.batch_size}: {big['wall']:.2f} s end to end "
          f"-> {big['rate']:.1f} runs/s  {s.counts}")
    ref, n_ref = reference_rate(study.cases, models, 5, jobs)
    print(f"SciPy reference (solve_ivp): {ref:.2f} runs/s on {jobs} cores "
          f"(estimated from {n_ref} serial runs)")
    print(f"  study / reference = {big['rate'] / ref:.1f} x")
    limit, n_lim = engine_limit(study.cases, models, n_engine, jobs)
    print(f"engine limit (simulate only, no I/O, no adequacy): {limit:.1f} runs/s "
          f"({n_lim} runs on {jobs} cores)")
    print(f"  study achieves {100 * big['rate'] / limit:.0f} % of the engine limit")
    plimit, n_pl = pipeline_limit(study, n_engine, jobs)
    print(f"pipeline (run_case: simulation + T3/T4 + adequacy, no I/O): {plimit:.1f} runs/s "
          f"({n_pl} runs on {jobs} cores)")
    print(f"  study achieves {100 * big['rate'] / plimit:.0f} % of the pipeline rate "
          f"(the rest: worker start-up, writing, consolidation)")
    ss = small["summary"]
    print(f"peak RSS (parent + children): {big['rss'] / 2**20:.0f} MiB for {s.n_cases} cases, "
          f"{small['rss'] / 2**20:.0f} MiB for {ss.n_cases} cases "
          f"(ratio {big['rss'] / small['rss']:.2f}; {ss.n_runs / small['wall']:.1f} runs/s)")


if __name__ == "__main__":
    main()
