"""Benchmark: what starting the workers costs, this tree against another commit, in one run.

Usage::

    python bench/startup.py [--against 7c4d015] [--n-cases 64] [--jobs 2] [--repeats 3]

Runs the same small study (``--n-cases`` cases near the nominal one, loky, ``--jobs``
processes, no report) with this tree's ``clfstudy`` and with the one of ``--against``
(extracted by ``git archive`` into a temporary directory), alternately, ``--repeats`` times
each, every run in a fresh interpreter (so the workers start as in ``clfstudy run``; the numba
cache is warm, the first run of each side is not counted).  Prints, per side, the best and the
median wall time of ``run_study`` and of its compute phase (kernels, workers, batches), and the
ratios this / other.  Prints measured numbers only; nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
from clfstudy.study import load_study
from clfstudy.run.runner import run_study
summary = run_study(load_study(sys.argv[1]), sys.argv[2], jobs=int(sys.argv[3]), backend="loky")
print(json.dumps({"wall_s": summary.wall_s, "compute_s": (summary.phases or {}).get("compute_s"),
                  "process_s": time.perf_counter() - t0}))
"""


def study_text(n_cases: int) -> str:
    side = max(1, round(n_cases ** 0.5))
    masses = [9300.0 * (1 + 0.01 * (2 * i / max(1, side - 1) - 1)) for i in range(side)]
    thrusts = [45200.0 * (1 + 0.01 * (2 * i / max(1, side - 1) - 1)) for i in range(side)]
    return (f"name: startup\ngrid:\n  aircraft.mass: {masses}\n  engine.thrust: {thrusts}\n"
            "simulation: {t_end: 5.0, dt_out: 0.05}\nadequacy: {enabled: false}\n")


def extract(commit: str, into: Path) -> Path:
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), commit,
                    "clfstudy"], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    return into / "tree"


def one_run(tree: Path, study: Path, out: Path, jobs: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(study), str(out), str(jobs)],
                          env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--against", default="7c4d015")
    parser.add_argument("--n-cases", type=int, default=64)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        study = tmp / "startup.yaml"
        study.write_text(study_text(args.n_cases))
        sides = {"this": ROOT, args.against: extract(args.against, tmp)}
        times: dict[str, list[dict]] = {name: [] for name in sides}
        for k in range(args.repeats + 1):  # the first round warms the caches, not counted
            for name, tree in sides.items():
                result = one_run(tree, study, tmp / f"{name}-{k}", args.jobs)
                if k:
                    times[name].append(result)
        print(f"{args.n_cases} cases, loky, {args.jobs} jobs, {args.repeats} runs each "
              f"(alternating, fresh interpreters, warm numba cache)")
        summary = {}
        for name, runs in times.items():
            summary[name] = {key: (min(r[key] for r in runs), statistics.median(r[key] for r in runs))
                             for key in ("wall_s", "compute_s", "process_s")}
            print(f"  {name:>10}: " + ", ".join(f"{key} best {b:.2f} median {m:.2f}"
                                                for key, (b, m) in summary[name].items()))
        other = summary[args.against]
        print("  ratio this / " + args.against + ": " + ", ".join(
            f"{key} {summary['this'][key][0] / other[key][0]:.2f} (best) "
            f"{summary['this'][key][1] / other[key][1]:.2f} (median)" for key in other))


if __name__ == "__main__":
    main()
