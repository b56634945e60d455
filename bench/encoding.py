"""Benchmark: the Parquet encoding of the trajectory files, bytes per stored run and write CPU per run of a few candidates.

Usage::

    python bench/encoding.py [--n-cases 16] [--repeats 5]

Computes the trajectories of ``--n-cases`` cases near the nominal one (the nominal horizon,
629 samples per run, both models; half of them in turbulence, so that the wind columns
hold values) with :func:`clfstudy.run.pipeline.run_case`, builds each model's table as the
store's batch writer does, and writes one batch file per model to memory with
:func:`clfstudy.store.writer.write_trajectory_part` under each candidate's
:class:`pyarrow.parquet.ParquetWriter` options (codecs and levels, byte-stream-split
floats, dictionary-encoded ``case_id`` / ``model``).  For each: bytes per stored run,
write CPU per run and read CPU per run (``pyarrow.parquet.read_table``; ``time.process_time``,
best of ``--repeats``), and each as a ratio to the store's options.  Every candidate's files are read back by pandas, pyarrow, polars
and DuckDB and compared with the table written (a candidate a reader cannot read is
marked).

Prints measured numbers and ratios only; nothing is asserted.
"""
from __future__ import annotations

import argparse
import io
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def trajectories(n_cases: int) -> dict:
    """model -> (table, run lengths) of ``n_cases`` cases, as the batch writer builds them."""
    from clfstudy.run.pipeline import run_case
    from clfstudy.store.tables import trajectories_table
    from clfstudy.study import parse_study

    half = max(1, n_cases // 2)
    study = parse_study(f"""name: encoding
sample: {{method: lhs, n: {half}, seed: 3, ranges: {{aircraft.mass: [9207, 9393], engine.thrust: [44748, 45652],
          aircraft.CY_dm: [0.0, 1.0]}}}}
grid: {{atmosphere.turbulence.intensity: [none, light]}}
""")
    runs: dict = {}
    for case in study.cases[:n_cases]:
        outcome = run_case(case, models=study.models, adequacy=False)
        for model, result in outcome.trajectories.items():
            runs.setdefault(model, []).append((case.case_id, result))
    out = {}
    for model, items in runs.items():
        items.sort(key=lambda run: run[0])
        out[model] = (trajectories_table(items, model=model), [len(r.columns["t"]) for _, r in items])
    return out


def candidates() -> dict:
    """Name -> ParquetWriter options; the first is the store's."""
    import pyarrow as pa

    from clfstudy.store.tables import TRAJECTORY_SCHEMA
    from clfstudy.store.writer import TRAJECTORY_OPTIONS

    floats = [f.name for f in TRAJECTORY_SCHEMA if pa.types.is_floating(f.type)]
    stats = TRAJECTORY_OPTIONS["write_statistics"]
    keys = ["case_id", "model"]

    def opts(compression, *, level=None, bss=False, dictionary=True):
        o = {"compression": compression, "use_dictionary": keys if dictionary else False,
             "write_statistics": stats}
        if level is not None:
            o["compression_level"] = level
        if bss:
            o["use_byte_stream_split"] = floats
        return o

    return {
        "store": dict(TRAJECTORY_OPTIONS),
        "lz4, plain floats": opts("lz4"),
        "lz4, case_id/model plain": opts("lz4", dictionary=False),
        "snappy": opts("snappy"),
        "zstd 1": opts("zstd", level=1),
        "zstd 3": opts("zstd", level=3),
        "zstd 9": opts("zstd", level=9),
        "none + bss": opts("none", bss=True),
        "lz4 + bss": opts("lz4", bss=True),
        "lz4 + bss, case_id/model plain": opts("lz4", bss=True, dictionary=False),
        "snappy + bss": opts("snappy", bss=True),
        "zstd 1 + bss": opts("zstd", level=1, bss=True),
        "zstd 3 + bss": opts("zstd", level=3, bss=True),
        "zstd 9 + bss": opts("zstd", level=9, bss=True),
    }


def write(data: dict, options: dict) -> list[bytes]:
    from clfstudy.store.writer import write_trajectory_part

    out = []
    for table, lengths in data.values():
        fh = io.BytesIO()
        write_trajectory_part(fh, table, lengths, options=options)
        out.append(fh.getvalue())
    return out


def readers_agree(data: dict, files: list[bytes]) -> str:
    """"" when pandas, pyarrow, polars and DuckDB read every file as the table written."""
    import duckdb
    import pandas as pd
    import polars as pl
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory() as tmp:
        for (table, _), blob in zip(data.values(), files):
            path = Path(tmp) / "part.parquet"
            path.write_bytes(blob)
            expected = table.to_pandas()
            got = {"pyarrow": pq.read_table(path).to_pandas(), "pandas": pd.read_parquet(path),
                   "polars": pl.read_parquet(path).to_pandas(),
                   "duckdb": duckdb.sql(f"SELECT * FROM read_parquet('{path}')").df()}
            for name, frame in got.items():
                if list(frame.columns) != list(expected.columns) or len(frame) != len(expected):
                    return f"{name}: other columns or rows"
                for column in expected.columns:
                    a = expected[column].astype(object).where(expected[column].notna(), None).tolist()
                    b = frame[column].astype(object).where(frame[column].notna(), None).tolist()
                    if a != b:
                        return f"{name}: column {column} differs"
    return ""


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-cases", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    import pyarrow.parquet as pq

    start = time.perf_counter()
    data = trajectories(args.n_cases)
    n_runs = sum(len(lengths) for _, lengths in data.values())
    n_rows = sum(table.num_rows for table, _ in data.values())
    print(f"{args.n_cases} cases, {n_runs} runs, {n_rows} samples ({n_rows / n_runs:.0f} per run); "
          f"computed in {time.perf_counter() - start:.1f} s; best of {args.repeats} writes")
    rows = []
    for name, options in candidates().items():
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.process_time()
            files = write(data, options)
            best = min(best, time.process_time() - t0)
        size = sum(len(b) for b in files)
        read = float("inf")
        for _ in range(args.repeats):
            t0 = time.process_time()
            for blob in files:
                pq.read_table(io.BytesIO(blob))
            read = min(read, time.process_time() - t0)
        rows.append((name, size / n_runs, best / n_runs, read / n_runs, readers_agree(data, files)))
    base_bytes, base_cpu, base_read = rows[0][1], rows[0][2], rows[0][3]
    print(f"{'options':28s} {'kB/run':>8s} {'ratio':>6s} {'write ms CPU/run':>16s} {'ratio':>6s} "
          f"{'read ms CPU/run':>15s} {'ratio':>6s}  readers")
    for name, per_run, cpu, read, problem in rows:
        print(f"{name:28s} {per_run / 1e3:8.1f} {per_run / base_bytes:6.2f} {cpu * 1e3:16.3f} "
              f"{cpu / base_cpu:6.2f} {read * 1e3:15.3f} {read / base_read:6.2f}  "
              f"{problem or 'all four read it'}")


if __name__ == "__main__":
    main()
