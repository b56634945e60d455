"""Benchmark: compaction by pyarrow against keeping the per-batch parts as the dataset (the store's choice).

Usage::

    python bench/compact.py [--n-cases 1000] [--jobs 2] [--repeats 3]

Builds, in a temporary directory, the trajectory parts of a study of ``--n-cases``
nominal-length runs (629 samples each, both models) as the store writes them
(:class:`clfstudy.store.BatchWriter`, the runner's batch plan for ``--jobs`` workers),
then measures in one run, best of ``--repeats``:

1. compaction by pyarrow (each model's parts joined into one file, ``read_row_group`` ->
   ``ParquetWriter.write_table`` with the store's trajectory writer, the models in
   threads), the alternative the store does not take: its wall time, and per 1000 runs
   per model;
2. what a reader pays with each layout (the parts as they are, which costs nothing at
   the end of a study; or the compacted files): ``pd.read_parquet(".../trajectories")``, a DuckDB aggregate over
   every file and a pyarrow dataset filter on one case.

Prints measured numbers and their ratios only; nothing is asserted.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import shutil
import sys
import tempfile
import time
from types import SimpleNamespace

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

N_SAMPLES = 629
"""Samples of a nominal run (t_end 31.4 s, dt_out 0.05 s, both ends included)."""


def _result(rng: np.random.Generator, model: str):
    from clfstudy.trajectory import BOOL_COLUMNS, TRAJECTORY_COLUMNS

    t = np.arange(N_SAMPLES) * 0.05
    columns = {"t": t}
    for name in TRAJECTORY_COLUMNS:
        if name == "t":
            continue
        if name in BOOL_COLUMNS:
            columns[name] = rng.random(N_SAMPLES) < 0.05
        else:  # smooth signals, as a trajectory is (a random walk)
            columns[name] = np.cumsum(rng.normal(0.0, 1e-3, N_SAMPLES))
    return SimpleNamespace(model=model, columns=columns)


def build(root: Path, n_cases: int, jobs: int) -> list[str]:
    """The parts of ``n_cases`` cases under ``root``; returns the case ids."""
    from clfstudy import store
    from clfstudy.run.runner import batch_starts, default_batch_size
    from clfstudy.trajectory import MODELS

    rd = store.ResultsDir(root)
    root.mkdir()
    for d in (rd.parts, rd.trajectories):
        d.mkdir()
    rd.session_path.write_text("bench")
    rng = np.random.default_rng(1)
    ids = [f"{k:016x}" for k in range(n_cases)]
    starts = sorted(batch_starts(n_cases, default_batch_size(n_cases, jobs))) + [n_cases]
    for first, end in zip(starts, starts[1:]):
        writer = store.BatchWriter(root, store.batch_id(first), "bench")
        for k in range(first, end):
            runs = [{"case_id": ids[k], "model": m, "status": "completed"} for m in MODELS]
            writer.add(ids[k], runs, None, {m: _result(rng, m) for m in MODELS})
        assert writer.commit()
    return ids


def join_by_pyarrow(root: Path, out: Path) -> None:
    """Each model's parts under ``root`` joined, row group by row group, into ``out/<model>/data-0000.parquet``."""
    from concurrent.futures import ThreadPoolExecutor

    import pyarrow.parquet as pq

    from clfstudy.store.writer import trajectory_writer

    def one(model_dir: Path) -> None:
        (out / model_dir.name).mkdir(parents=True)
        with trajectory_writer(str(out / model_dir.name / "data-0000.parquet")) as writer:
            for part in sorted(model_dir.glob("part-*.parquet")):
                source = pq.ParquetFile(part)
                for g in range(source.metadata.num_row_groups):
                    group = source.read_row_group(g)
                    writer.write_table(group, row_group_size=group.num_rows)

    dirs = sorted(d for d in (root / "trajectories").iterdir() if d.is_dir())
    with ThreadPoolExecutor(max_workers=len(dirs)) as pool:
        list(pool.map(one, dirs))


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-cases", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)

    import duckdb
    import pandas as pd
    import pyarrow.dataset as ds

    with tempfile.TemporaryDirectory() as tmp:
        parts = Path(tmp) / "parts-layout"
        ids = build(parts, args.n_cases, args.jobs)
        n_files = len(list((parts / "trajectories" / "full").glob("*.parquet")))
        size = sum(p.stat().st_size for p in (parts / "trajectories").rglob("*.parquet"))
        print(f"{args.n_cases} cases x 2 models, {N_SAMPLES} samples per run: {n_files} parts per model, "
              f"{size / 2**20:.0f} MiB of trajectories")

        compacted = Path(tmp) / "compacted-layout"

        def compact_once() -> None:
            shutil.rmtree(compacted, ignore_errors=True)
            join_by_pyarrow(parts, compacted / "trajectories")

        t_compact = best(compact_once, args.repeats)
        print(f"compaction by pyarrow (both models in threads): {t_compact:.3f} s, "
              f"{t_compact / (args.n_cases / 1000) / 2:.3f} s per 1000 runs per model")

        wanted = ids[len(ids) // 2]
        layouts = {"parts": parts, "compacted": compacted}

        def reads(root: Path) -> dict:
            traj = root / "trajectories"
            files = f"{traj}/**/*.parquet"
            out = {
                "pd.read_parquet(trajectories)": lambda: pd.read_parquet(traj),
                "DuckDB max |e_theta| by case": lambda: duckdb.sql(
                    f"SELECT case_id, max(abs(e_theta)) FROM read_parquet('{files}') GROUP BY case_id").fetchall(),
                "pyarrow dataset filter, one case": lambda: ds.dataset(traj, format="parquet").to_table(
                    filter=ds.field("case_id") == wanted),
            }
            return out

        times: dict[str, dict[str, float]] = {}
        for name, root in layouts.items():
            for what, fn in reads(root).items():
                times.setdefault(what, {})[name] = best(fn, args.repeats)
        print(f"{'read':36s} {'parts':>9s} {'compacted':>10s} {'parts/compacted':>16s}")
        for what, t in times.items():
            print(f"{what:36s} {t['parts']:8.3f}s {t['compacted']:9.3f}s {t['parts'] / t['compacted']:15.2f}x")
        print(f"compaction / pd.read_parquet of the compacted files: "
              f"{t_compact / times['pd.read_parquet(trajectories)']['compacted']:.2f}x")


if __name__ == "__main__":
    main()
