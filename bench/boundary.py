"""Benchmark: the runs boundary refinement needs against a dense grid of equal resolution.

Usage::

    python bench/boundary.py [--jobs 2] [--study studies/boundary.yaml]

Measures, in one run:

1. ``studies/boundary.yaml`` end to end (``clfstudy.run.runner.run_study``, loky, no report): its
   cases (the grid's and the refinement's) and its wall time;
2. a dense grid of the same resolution over the same ranges (spacing = the refine tolerance on
   every refine axis): its number of cases, counted, and its wall time, estimated from dense
   lines that are run here (along each refine axis through the middle of the others' ranges;
   per-case time x the dense grid's cases);
3. as a check of the answer, the crossings of the target on those dense lines against the
   brackets the refinement found on the same lines (each dense crossing must lie in a bracket,
   up to one dense step).

Prints the ratios dense / refinement of the cases and of the wall times.  Nothing is asserted.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402


def _dense_values(values, step):
    lo, hi = min(values), max(values)
    n = int(math.ceil((hi - lo) / step)) + 1
    return np.linspace(lo, hi, n)


def _line_study(data: dict, axis: str, values, fixed: dict) -> dict:
    line = {k: v for k, v in data.items() if k not in ("refine", "grid")}
    line["name"] = f"{data['name']}_dense_{axis.replace('.', '_')}"
    line["grid"] = {axis: [float(v) for v in values]}
    base = {}
    for key, value in fixed.items():
        group, leaf = key.split(".")
        base.setdefault(group, {})[leaf] = float(value)
    line["base"] = base
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--study", default=str(ROOT / "studies" / "boundary.yaml"))
    args = parser.parse_args()

    from clfstudy.run.refine import TARGETS
    from clfstudy.run.runner import run_study
    from clfstudy.study import load_study, study_from_mapping

    data = yaml.safe_load(Path(args.study).read_text())
    study = load_study(args.study)
    spec = study.refine
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "refined"
        t0 = time.perf_counter()
        summary = run_study(study, out, jobs=args.jobs)
        wall_refined = time.perf_counter() - t0
        boundary = pd.read_parquet(out / "boundary.parquet")
        n_grid = len(study.cases)
        n_refined = summary.n_cases

        grid = {k: [float(v) for v in vals] for k, vals in data["grid"].items()}
        dense_axes = {a: _dense_values(grid[a], spec.tolerance[a]) for a in spec.axes}
        n_dense = math.prod(len(v) for v in dense_axes.values()) * math.prod(
            len(v) for k, v in grid.items() if k not in spec.axes)

        # dense lines along each refine axis, the other grid axes at their middle grid value
        measured_cases, measured_wall, checks = 0, 0.0, []
        for axis in spec.axes:
            fixed = {k: sorted(v)[len(v) // 2] for k, v in grid.items() if k != axis}
            line = study_from_mapping(_line_study(data, axis, dense_axes[axis], fixed),
                                      source="dense line")
            line_out = Path(tmp) / f"dense_{axis}"
            t0 = time.perf_counter()
            run_study(line, line_out, jobs=args.jobs)
            measured_wall += time.perf_counter() - t0
            measured_cases += len(line.cases)
            runs = pd.read_parquet(line_out / "runs.parquet")
            pairs = pd.read_parquet(line_out / "pairs.parquet") if (line_out / "pairs.parquet").exists() else None
            values = runs.drop_duplicates("case_id").set_index("case_id")[axis]
            for target in spec.targets:
                t = TARGETS[target].read(runs, pairs).reindex(values.index)
                order = np.argsort(values.to_numpy())
                xs, ts = values.to_numpy()[order], t.to_numpy()[order]
                dense_cross = [0.5 * (xs[i] + xs[i + 1]) for i in range(len(xs) - 1) if ts[i] != ts[i + 1]]
                mine = boundary[(boundary["axis"] == axis) & (boundary["target"] == target)]
                for k, v in fixed.items():
                    mine = mine[np.isclose(mine[k], v)]
                step = dense_axes[axis][1] - dense_axes[axis][0]
                found = [any(r.lo - step <= c <= r.hi + step for r in mine.itertuples()) for c in dense_cross]
                checks.append((axis, target, fixed, len(dense_cross), len(mine), sum(found)))

    per_case = measured_wall / measured_cases
    wall_dense = per_case * n_dense
    print(f"study {study.name}: grid {n_grid} cases, after refinement {n_refined} cases "
          f"({n_refined - n_grid} refinement cases), {len(boundary)} crossings located, "
          f"{int(boundary['converged'].sum())} within tolerance; wall {wall_refined:.1f} s "
          f"({args.jobs} jobs)")
    print("dense grid of equal resolution: " + " x ".join(
        f"{len(v)} ({a}, step {spec.tolerance[a]:g})" for a, v in dense_axes.items())
        + f" = {n_dense} cases")
    print(f"dense wall time estimated from {measured_cases} dense cases run here "
          f"({per_case * 1e3:.1f} ms per case): {wall_dense:.0f} s")
    print(f"ratio dense / refinement: cases {n_dense / n_refined:.0f}x, wall {wall_dense / wall_refined:.0f}x")
    for axis, target, fixed, n_dense_cross, n_brackets, n_found in checks:
        where = ", ".join(f"{k}={v:g}" for k, v in fixed.items())
        print(f"check along {axis} at {where}, {target}: the dense line crosses {n_dense_cross} times, "
              f"refinement found {n_brackets} brackets there, {n_found} of the dense crossings lie in one")


if __name__ == "__main__":
    main()
