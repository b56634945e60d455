"""Benchmark: the report of a study against the study's compute, and where the report's time goes.

Usage::

    python bench/report.py [--study studies/robust.yaml] [--jobs 2] [--repeat 3]

Measures, in one run (each a new ``clfstudy`` process, as a user runs it, after one run that
warms the kernel cache):

1. the study's runs and metrics, ``clfstudy run STUDY --no-report`` (best of ``--repeat``);
2. the whole command, ``clfstudy run STUDY`` (runs, metrics and the report);
3. the report alone, ``clfstudy report DIR --force -q`` (imports, tables, drawing in parallel,
   PDF and HTML): wall and CPU time (the processes' own), best of ``--repeat``;
4. the unchanged-report short cut, ``clfstudy report DIR -q`` (nothing redrawn);
5. per figure, in this process and serially: the CPU time to build the figure and to draw and
   encode it (best of ``--repeat``), and the fixed costs (context, PDF, HTML).

Prints the report's wall time as a multiple of the runs and metrics' (the issue's bound: 2).
Nothing is asserted; on a shared machine both sides are slowed, and the ratio less than each.
"""
from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU of the process and its children) of one command [s]."""
    cpu, start = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start, _children_cpu() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--study", default=str(ROOT / "studies" / "robust.yaml"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    import matplotlib

    from clfstudy import store
    from clfstudy.report import FIGURES, make_context
    from clfstudy.report.format import RC
    from clfstudy.report.registry import pdf_from_pngs, write_index
    from clfstudy.report.render import save_png
    from clfstudy.study import load_study

    study = load_study(args.study)
    clf = [sys.executable, "-m", "clfstudy"]
    with tempfile.TemporaryDirectory(prefix="clfstudy-bench-report-") as tmp:
        out = Path(tmp) / "results"
        run = clf + ["run", args.study, "-j", str(args.jobs), "-q"]
        subprocess.run(run + ["--out", str(Path(tmp) / "warm"), "--no-report"], check=True,
                       stdout=subprocess.DEVNULL)
        compute = min(_timed(run + ["--out", str(Path(tmp) / f"c{i}"), "--no-report"])
                      for i in range(args.repeat))[0]
        whole = _timed(run + ["--out", str(out)])[0]
        cli = clf + ["report", str(out)]
        wall, cpu = min(_timed(cli + ["--force", "-q"]) for _ in range(args.repeat))
        unchanged = min(_timed(cli + ["-q"]) for _ in range(args.repeat))[0]

        results = store.load(out)
        start = time.perf_counter()
        ctx = make_context(results)
        ctx.preload(list(ctx.roles.values()))
        context_s = time.perf_counter() - start
        pngs_dir = Path(tmp) / "pngs"
        pngs_dir.mkdir()
        rows: dict[str, tuple[float, float]] = {}
        with matplotlib.rc_context(RC):
            for _ in range(args.repeat):
                for name, fn in FIGURES.items():
                    t0 = time.process_time()
                    fig = fn(ctx)
                    if fig is None:
                        continue
                    t1 = time.process_time()
                    save_png(fig, pngs_dir / f"{name}.png")
                    t2 = time.process_time()
                    best = rows.get(name, (float("inf"), float("inf")))
                    rows[name] = (min(best[0], t1 - t0), min(best[1], t2 - t1))
        pngs = [pngs_dir / f"{n}.png" for n in rows]
        start = time.perf_counter()
        pdf_from_pngs(pngs, Path(tmp) / "report.pdf", metadata={})
        pdf_s = time.perf_counter() - start
        start = time.perf_counter()
        write_index(ctx, pngs, Path(tmp) / "index.html")
        html_s = time.perf_counter() - start

    print(f"study {Path(args.study).name}: {len(study.cases)} cases, {args.jobs} jobs")
    print(f"  runs and metrics, clfstudy run --no-report: {compute:6.2f} s wall (best of {args.repeat})")
    print(f"  the whole command, clfstudy run:            {whole:6.2f} s wall")
    print(f"  report alone, clfstudy report --force:      {wall:6.2f} s wall, {cpu:5.2f} s CPU "
          f"(best of {args.repeat})")
    print(f"  unchanged report (not redrawn):             {unchanged:6.2f} s wall")
    print(f"  report / runs and metrics: {wall / compute:.2f}x (the issue's bound: 2x)")
    print(f"per figure, serial, CPU [s] (best of {args.repeat}):   build   draw+PNG")
    for name, (build, draw) in rows.items():
        print(f"  {name:<26} {build:7.3f}  {draw:7.3f}")
    builds = sum(b for b, _ in rows.values())
    draws = sum(d for _, d in rows.values())
    print(f"  {'all ' + str(len(rows)) + ' figures':<26} {builds:7.3f}  {draws:7.3f}   "
          f"sum {builds + draws:.2f}")
    print(f"fixed: context and trajectories {context_s:.3f} s, PDF {pdf_s:.3f} s, HTML {html_s:.3f} s")


if __name__ == "__main__":
    main()
