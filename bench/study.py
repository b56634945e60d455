"""Benchmark: a whole study end to end against the SciPy reference and the engine's own limit.

Usage::

    python bench/study.py [--n-cases 1000] [--jobs 2] [--quick]

Measures, on ``--jobs`` cores (default 2), in one run:

1. the study without the adequacy metrics (``adequacy: {enabled: false}`` in the study
   file): a grid over mass x thrust x rho_scale near nominal (10 x 10 x 10 for 1000
   cases), validated, simulated on both models and written
   (``clfstudy.run.runner.run_study``, loky, no report): runs/s and peak RSS (parent +
   children), also for a quarter-size study (memory should stay flat);
2. the same study with the adequacy metrics (canonical spectra of both runs, B1-B4,
   T1-T5, the pairs table), as ``clfstudy run`` does: runs/s, the adequacy cost per
   pair, and the ratio of the two wall times and of the two CPU times (parent and
   reaped workers; less sensitive to other load on the machine); the target is at
   most 1.5.  The two studies run alternately, ``--repeats`` times each (default 2),
   and the best run of each is used, so that a change of the machine's load affects
   both sides;
3. the same cases through the SciPy reference path (``solve_ivp``, RK45, the same
   Dormand-Prince pair at the same tolerances), a serial loop timed on >= 5 runs
   per model and scaled by the number of cores: runs/s, and the study's ratio to it;
4. the engine's own rate on >= 100 of the cases, both models, no I/O (joblib over
   ``clfstudy.sim.engine.simulate`` on warm workers): the limit, and the fraction of it
   the study (1) achieves.

Prints measured numbers only; nothing is asserted.
"""
from __future__ import annotations

import argparse
import resource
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


def study_text(name: str, n_cases: int, *, adequacy: bool = True) -> str:
    lines = [f"name: {name}", "description: benchmark grid near the nominal case", "grid:"]
    for (key, nominal), n in zip(NOMINAL.items(), grid_shape(n_cases)):
        values = np.linspace(nominal * (1 - SPREAD), nominal * (1 + SPREAD), n) if n > 1 else [nominal]
        lines.append(f"  {key}: [{', '.join(repr(round(float(v), 6)) for v in values)}]")
    if not adequacy:
        lines.append("adequacy: {enabled: false}")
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


def run_whole_study(name: str, n_cases: int, jobs: int, workdir: Path, *, adequacy: bool,
                    out: str | None = None) -> dict:
    from clfstudy.run.runner import run_study
    from clfstudy.study import load_study

    path = workdir / f"{name}.yaml"
    path.write_text(study_text(name, n_cases, adequacy=adequacy))
    fresh_workers()
    cpu0 = cpu_seconds()
    with PeakRSS() as rss:
        start = time.perf_counter()
        study = load_study(path)
        summary = run_study(study, workdir / (out or name), jobs=jobs, backend="loky")
        wall = time.perf_counter() - start
    fresh_workers()  # the workers exit and are reaped: their CPU time is counted
    return {"study": study, "summary": summary, "wall": wall, "rss": rss.peak,
            "rate": summary.n_runs / wall, "cpu": cpu_seconds() - cpu0}


def cpu_seconds() -> float:
    """User + system CPU time of this process and of its reaped children [s]."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def reference_rate(cases, models, per_model: int, jobs: int) -> tuple[float, int]:
    """Runs/s of the SciPy path on ``jobs`` cores, from a serial loop of ``per_model`` runs per model."""
    from clfstudy.sim.reference import simulate_reference

    times = []
    picks = [cases[i] for i in np.linspace(0, len(cases) - 1, per_model).round().astype(int)]
    for model in models:
        for case in picks:
            sim = case.tree["simulation"]
            start = time.perf_counter()
            simulate_reference(case.tree, model, rtol=sim["rtol"], atol=sim["atol"], method="RK45")
            times.append(time.perf_counter() - start)
    return jobs / statistics.mean(times), len(times)


def _engine_runs(trees, models):
    from clfstudy.sim.engine import simulate

    for tree in trees:
        for model in models:
            simulate(tree, model)
    return len(trees) * len(models)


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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-cases", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2,
                        help="runs of each of the two 1000-case studies (with / without adequacy)")
    parser.add_argument("--quick", action="store_true",
                        help="64 cases, 5 reference runs per model, 20 engine cases")
    args = parser.parse_args(argv)
    n_cases = 64 if args.quick else args.n_cases
    n_engine = 20 if args.quick else max(100, min(n_cases, 200))
    jobs = args.jobs

    from clfstudy.sim.engine import warm_up

    print(f"numba warm-up (compile or load the cache): {warm_up():.2f} s")
    with tempfile.TemporaryDirectory(prefix="clfstudy-bench-") as tmp:
        work = Path(tmp)
        without, with_ = [], []
        for i in range(max(1, args.repeats)):  # alternately, so that load drifts hit both
            without.append(run_whole_study("bench_runs", n_cases, jobs, work, adequacy=False,
                                           out=f"bench_runs_{i}"))
            with_.append(run_whole_study("bench_full", n_cases, jobs, work, adequacy=True,
                                         out=f"bench_full_{i}"))
        quarter = run_whole_study("bench_quarter", max(1, n_cases // 4), jobs, work, adequacy=False)
    runs_only = min(without, key=lambda r: r["wall"])
    full = min(with_, key=lambda r: r["wall"])
    wall_without, wall_with = runs_only["wall"], full["wall"]
    cpu_without = min(r["cpu"] for r in without)
    cpu_with = min(r["cpu"] for r in with_)
    study, s = runs_only["study"], runs_only["summary"]
    models = tuple(study.models)
    print(f"study (validate, simulate, write): {s.n_cases} cases "
          f"({' x '.join(map(str, grid_shape(n_cases)))}), {s.n_runs} runs, {jobs} jobs, batch size "
          f"{s.batch_size}: {runs_only['wall']:.2f} s -> {runs_only['rate']:.1f} runs/s  {s.counts}")
    load_s = runs_only["wall"] - s.wall_s
    ph = s.phases
    print(f"  phases: load and validate {load_s:.2f} s, prepare {ph['prepare_s']:.2f} s, compute "
          f"{ph['compute_s']:.2f} s (kernels, workers, batches, final check of the parts), finish "
          f"{ph['finish_s']:.2f} s (runs.parquet, compaction)")
    f = full["summary"]
    per_pair = (cpu_with - cpu_without) / f.n_cases
    print(f"study with adequacy (as `clfstudy run`, no report): {full['wall']:.2f} s -> "
          f"{full['rate']:.1f} runs/s; adequacy cost {per_pair * 1e3:.2f} ms CPU per pair "
          f"(canonical spectra, B1-B4, T1-T5, pairs table)")
    print(f"  with / without adequacy = {wall_with / wall_without:.2f} in wall time, "
          f"{cpu_with / cpu_without:.2f} in CPU time (best of {len(with_)} alternate runs each: "
          f"{wall_with:.2f} s / {wall_without:.2f} s wall, {cpu_with:.2f} s / {cpu_without:.2f} s "
          f"CPU; target <= 1.5)")
    runs_text = {label: ", ".join(f"{r['wall']:.2f}/{r['cpu']:.2f}" for r in rs)
                 for label, rs in (("without", without), ("with", with_))}
    print(f"  every run [wall s / CPU s]: without {runs_text['without']}; with {runs_text['with']}")
    ref, n_ref = reference_rate(study.cases, models, 5, jobs)
    print(f"SciPy reference (solve_ivp RK45): {ref:.2f} runs/s on {jobs} cores "
          f"(estimated from {n_ref} serial runs)")
    print(f"  study / reference = {runs_only['rate'] / ref:.0f} x "
          f"(with adequacy: {full['rate'] / ref:.0f} x)")
    limit, n_lim = engine_limit(study.cases, models, n_engine, jobs)
    print(f"engine limit (simulate only, no I/O): {limit:.1f} runs/s ({n_lim} runs on {jobs} cores)")
    print(f"  study achieves {100 * runs_only['rate'] / limit:.0f} % of the engine limit "
          f"({100 * s.n_runs / ph['compute_s'] / limit:.0f} % in its compute phase alone)")
    q = quarter["summary"]
    print(f"peak RSS (parent + children): {runs_only['rss'] / 2**20:.0f} MiB for {s.n_cases} cases, "
          f"{quarter['rss'] / 2**20:.0f} MiB for {q.n_cases} cases "
          f"(ratio {runs_only['rss'] / quarter['rss']:.2f}); with adequacy {full['rss'] / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
