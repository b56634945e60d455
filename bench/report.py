"""Benchmark: the report of a study against the study's compute, where the report's time goes,
and whether drawing in a process pool would pay.

Usage::

    python bench/report.py [--study studies/robust.yaml] [--jobs 2] [--repeat 3]

Measures, in one run (each ``clfstudy`` command a new process, as a user runs it, after one
run that warms the kernel cache):

1. the study's runs and metrics, ``clfstudy run STUDY --no-report`` (best of ``--repeat``);
2. the report alone, ``clfstudy report DIR --force -q`` (imports, tables, drawing, PDF, PNGs,
   HTML): wall and CPU time, best of ``--repeat``; and the unchanged-report short cut;
3. per figure, in this process and serially: the CPU time to build the figure and to save it
   as a PDF page, a PNG and an SVG (best of ``--repeat``);
4. the PNGs drawn serially here against a pool of ``--jobs`` processes started by ``spawn``
   (``concurrent.futures``), each loading the results and the context once: the start-up a
   worker that does not fork its caller pays before its first figure.

Prints ratios measured within this run.  Nothing is asserted; on a shared machine both sides
of a ratio are slowed, the ratio less than each.
"""
from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import io
import multiprocessing
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_WORKER_CTX = None


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU of the process and its children) of one command [s]."""
    cpu, start = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start, _children_cpu() - cpu


def _png(fig) -> bytes:
    from clfstudy.report.format import PNG_DPI

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=PNG_DPI)
    return buffer.getvalue()


def _worker_init(results_dir: str) -> None:
    global _WORKER_CTX
    from clfstudy import store
    from clfstudy.report import make_context

    _WORKER_CTX = make_context(store.load(results_dir))
    _WORKER_CTX.preload(list(_WORKER_CTX.roles.values()))


def _worker_draw(name: str) -> int:
    import matplotlib

    from clfstudy.report import FIGURES
    from clfstudy.report.format import RC

    with matplotlib.rc_context(RC):
        fig = FIGURES[name](_WORKER_CTX)
        return len(_png(fig)) if fig is not None else 0


def _warm(_: int) -> int:
    return 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--study", default=str(ROOT / "studies" / "robust.yaml"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages

    from clfstudy import store
    from clfstudy.report import FIGURES, make_context
    from clfstudy.report.html import write_index
    from clfstudy.report.output import SAVE_RC
    from clfstudy.report.format import RC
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
        subprocess.run(run + ["--out", str(out), "--no-report"], check=True, stdout=subprocess.DEVNULL)
        cli = clf + ["report", str(out)]
        wall, cpu = min(_timed(cli + ["--force", "-q"]) for _ in range(args.repeat))
        unchanged = min(_timed(cli + ["-q"]) for _ in range(args.repeat))[0]
        pdf_size = (out / "report" / "report.pdf").stat().st_size

        results = store.load(out)
        start = time.perf_counter()
        ctx = make_context(results)
        ctx.preload(list(ctx.roles.values()))
        context_s = time.perf_counter() - start
        rows: dict[str, list[float]] = {}
        pngs: dict[str, bytes] = {}
        with matplotlib.rc_context({**RC, **SAVE_RC}):
            for _ in range(args.repeat):
                with PdfPages(Path(tmp) / "report.pdf") as pdf:
                    for name, fn in FIGURES.items():
                        t0 = time.process_time()
                        fig = fn(ctx)
                        if fig is None:
                            continue
                        t1 = time.process_time()
                        pdf.savefig(fig)
                        t2 = time.process_time()
                        pngs[name] = _png(fig)
                        t3 = time.process_time()
                        fig.savefig(Path(tmp) / f"{name}.svg", format="svg")
                        t4 = time.process_time()
                        times = [t1 - t0, t2 - t1, t3 - t2, t4 - t3]
                        rows[name] = [min(a, b) for a, b in zip(rows.get(name, times), times)]
                    t5 = time.process_time()
                close_s = time.process_time() - t5  # the fonts embedded at close
        start = time.perf_counter()
        write_index(ctx, pngs, Path(tmp) / "index.html")
        html_s = time.perf_counter() - start

        # PNGs only (a PDF's pages cannot be drawn apart without joining PDFs): serial here,
        # then in a pool of spawned workers, started and warmed as a caller would.
        names = list(rows)
        start = time.perf_counter()
        with matplotlib.rc_context(RC):
            for name in names:
                _png(FIGURES[name](ctx))
        serial_png = time.perf_counter() - start
        start = time.perf_counter()
        with ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_worker_init, initargs=(str(out),)) as pool:
            list(pool.map(_warm, range(args.jobs)))
            started = time.perf_counter() - start
            list(pool.map(_worker_draw, names))
        pooled_png = time.perf_counter() - start

    print(f"study {Path(args.study).name}: {len(study.cases)} cases, {args.jobs} jobs")
    print(f"  runs and metrics, clfstudy run --no-report: {compute:6.2f} s wall (best of {args.repeat})")
    print(f"  report alone, clfstudy report --force:      {wall:6.2f} s wall, {cpu:5.2f} s CPU "
          f"(best of {args.repeat}); report.pdf {pdf_size / 1e6:.2f} MB")
    print(f"  unchanged report (not redrawn):             {unchanged:6.2f} s wall")
    print(f"  report / runs and metrics: {wall / compute:.2f}x")
    print(f"per figure, serial, CPU [s] (best of {args.repeat}):   build  PDF page     PNG     SVG")
    for name, (build, pdf_t, png_t, svg_t) in rows.items():
        print(f"  {name:<26} {build:7.3f}  {pdf_t:7.3f}  {png_t:7.3f} {svg_t:7.3f}")
    sums = [sum(r[i] for r in rows.values()) for i in range(4)]
    print(f"  {'all ' + str(len(rows)) + ' figures':<26} " + "  ".join(f"{x:7.3f}" for x in sums))
    print(f"fixed: context and trajectories {context_s:.3f} s, PDF fonts at close {close_s:.3f} s, "
          f"HTML {html_s:.3f} s")
    print(f"PNGs of every figure: serial in this process {serial_png:.2f} s; spawn pool of {args.jobs} "
          f"{pooled_png:.2f} s (of which start-up and loading {started:.2f} s): "
          f"pool / serial {pooled_png / serial_png:.2f}x")


if __name__ == "__main__":
    main()
