"""Benchmark: the loky backend's parent only schedules and writes, against a parent that also computes.

Usage::

    python bench/backend.py [--cases 20000] [--jobs 2] [--trajectories none|all]

Runs one grid near the nominal case (adequacy on, no report) through ``clfstudy.run_study``
twice in one process on ``--jobs`` cores:

1. ``loky`` as shipped: ``jobs`` worker processes compute, this process submits a bounded
   window and writes every batch;
2. the alternative it replaced: ``jobs - 1`` workers, and this process computes a batch
   itself whenever every worker has its window full (written here, for the measurement only).

and prints both throughputs [cases/s] and their ratio (2 over 1): the gain a computing parent
would buy.  The default is the 20,000-case ``output: {trajectories: none}`` study of
bench/scale.py; ``--cases 400`` is a quick look.  Prints measured numbers only; nothing is
asserted.  The machine's other load changes every figure: run it when quiet.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from clfstudy.run import executors  # noqa: E402 - after the path / the signal handlers
from clfstudy.run.pipeline import warm_up  # noqa: E402 - after the path / the signal handlers
from clfstudy.run.runner import run_study  # noqa: E402 - after the path / the signal handlers
from clfstudy.study import study_from_mapping  # noqa: E402 - after the path / the signal handlers


class ComputingParent(executors.LokyBackend):
    """``jobs - 1`` loky workers, and this process computes too (the design before)."""

    def run(self, tasks):
        if self.jobs < 2 or len(tasks) < 2:
            yield from super().run(tasks)
            return
        self.jobs -= 1  # the pool's size
        try:
            pool = self._pool()
        finally:
            self.jobs += 1
        queue, in_flight = iter(tasks), {}
        window = executors.IN_FLIGHT_PER_WORKER * (self.jobs - 1)
        while True:
            while len(in_flight) < window:
                task = next(queue, None)
                if task is None:
                    break
                in_flight[pool.submit(executors.compute_batch, task)] = task
            done = [f for f in in_flight if f.done()]
            mine = next(queue, None) if not done else None
            if mine is not None:  # every worker busy: compute one here
                yield executors.run_batch(dataclasses.replace(mine, limit_threads=False))
            elif not in_flight:
                return
            elif not done:
                done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            for future in [f for f in in_flight if f in done]:
                yield executors.write_batch(in_flight.pop(future), future.result())


def _study(n_cases: int, trajectories: str):
    side = math.ceil(n_cases ** 0.5)
    masses = [9300.0 + 0.01 * k for k in range(side)]
    thrusts = [45200.0 + 0.01 * k for k in range(math.ceil(n_cases / side))]
    return study_from_mapping({"name": "backend", "grid": {"aircraft.mass": masses,
                                                            "engine.thrust": thrusts},
                               "output": {"trajectories": trajectories}})


def _run(study, jobs: int, root: Path, label: str) -> float:
    start = time.perf_counter()
    summary = run_study(study, root / label, jobs=jobs, backend="loky")
    assert summary.exit_code in (0, 1) and not summary.interrupted
    return summary.n_cases / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=20_000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trajectories", choices=("none", "all"), default="none")
    args = parser.parse_args()
    study = _study(args.cases, args.trajectories)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        warm_up()  # this process's kernels (the computing parent's), then the fork server's
        _run(_study(4 * args.jobs, args.trajectories), args.jobs, root, "warm-up")
        writes = _run(study, args.jobs, root, "parent-writes")
        shipped = executors.EXECUTORS["loky"]
        executors.EXECUTORS["loky"] = ComputingParent  # the alternative, for this call only
        try:
            computes = _run(study, args.jobs, root, "parent-computes")
        finally:
            executors.EXECUTORS["loky"] = shipped
    print(f"{len(study.cases)} cases, trajectories: {args.trajectories}, {args.jobs} jobs")
    print(f"  parent schedules and writes, {args.jobs} workers compute: {writes:8.1f} cases/s")
    print(f"  parent also computes, {args.jobs - 1} workers:             {computes:8.1f} cases/s")
    print(f"  ratio (computing parent / writing parent): {computes / writes:.3f}")


if __name__ == "__main__":
    main()
