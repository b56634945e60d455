"""Benchmark: what the linear analysis along the manoeuvre adds to a study's time.

Usage::

    python bench/linear.py [--study studies/quick.yaml] [--repeats 3] [--cases N]

Runs the study's cases end to end (``clfstudy.run.runner.run_study``, serial backend, in this
process, into temporary directories) in three settings, alternately, ``--repeats`` times each,
and keeps the best time of each (a change of the machine's load then affects every setting):

1. without the linear analysis: :func:`clfstudy.runsummary.linear_figures` replaced, for this
   measurement only, by one that returns the null figures (no eigenvalues, no margins);
2. ``adequacy: {margins: false}``: the closed-loop eigenvalues at the 24 candidate times only;
3. the default: the eigenvalues and both loops' margins at 6 of the times.

Prints the ratios (2) / (1) and (3) / (1) (the target of (3) / (1) is at most 1.25) and the cost
per run of the eigenvalues and of the margins.  Nothing is asserted.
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

import yaml  # noqa: E402 - after the path / the signal handlers


def _study(path: Path, *, margins: bool, cases: int | None):
    from clfstudy.study import study_from_mapping

    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    data["name"] = f"{data['name']}_linear_{'on' if margins else 'off'}"
    if not margins:
        data.setdefault("adequacy", {})["margins"] = False
    study = study_from_mapping(data)
    if cases is not None:
        from dataclasses import replace

        study = replace(study, cases=list(study.cases)[:cases])
    return study


def _timed(study, *, linear: bool) -> float:
    from clfstudy.run import pipeline
    from clfstudy.run.runner import run_study
    from clfstudy.runsummary import LINEAR_FIGURE_UNITS

    original = pipeline.linear_figures
    if not linear:
        def blank(*args, **kwargs):
            return dict.fromkeys(LINEAR_FIGURE_UNITS, math.nan) | {"eigen_criterion": None}

        pipeline.linear_figures = blank
    try:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_study(study, Path(tmp) / "out", backend="serial")
            return time.perf_counter() - start
    finally:
        pipeline.linear_figures = original


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--study", default=str(ROOT / "studies" / "quick.yaml"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", type=int, default=None, help="the first N cases only")
    args = parser.parse_args()

    from clfstudy.run.pipeline import warm_up

    warm_up()  # every kernel loaded (or compiled) before the first measurement
    path = Path(args.study)
    on = _study(path, margins=True, cases=args.cases)
    off = _study(path, margins=False, cases=args.cases)
    settings = {"without": (off, False), "eigenvalues": (off, True), "eigenvalues + margins": (on, True)}
    best = dict.fromkeys(settings, math.inf)
    for _ in range(args.repeats):
        for name, (study, linear) in settings.items():
            best[name] = min(best[name], _timed(study, linear=linear))
    runs = len(on.cases) * len(on.models)
    base = best["without"]
    print(f"study {path.name}: {len(on.cases)} cases, {runs} runs, serial, best of {args.repeats}")
    for name, seconds in best.items():
        print(f"  {name:22s} {seconds:8.3f} s   ratio to without {seconds / base:6.3f}")
    print(f"  per run: eigenvalues {1e3 * (best['eigenvalues'] - base) / runs:7.2f} ms, margins "
          f"{1e3 * (best['eigenvalues + margins'] - best['eigenvalues']) / runs:7.2f} ms")
    print(f"  target: eigenvalues + margins / without <= 1.25 "
          f"({'met' if best['eigenvalues + margins'] / base <= 1.25 else 'not met'} in this run)")


if __name__ == "__main__":
    main()
