"""The ``linear_analysis`` page: the frozen-time linear analysis of both closed loops along the manoeuvre.

For the nominal case (the nominal role of the report): the real parts of the closed-loop
eigenvalues of S and F against t with MIL-F-8785C's Level 3 line (``ln 2 / 55 s``), the
fastest mode's time to double, and both loops' phase and delay margins against t; then the
study's per-run figures (``time_to_double``, the phase margins) over all its runs.  The title's
sentence says what the figures show, from the numbers drawn.  The spectra are computed from
the stored states (:func:`clfstudy.sim.linear.linearize_at`; the case is simulated again only
when no trajectory is stored).
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from ..trajectory import MODELS, STATE_NAMES
from .context import ReportContext
from .format import MODEL_COLORS, PAGE_SIZE, numeric_column

__all__ = ["LEVEL3_RATE", "PAGE_MARGIN_TIMES", "PAGE_TIMES", "fig_linear_analysis", "linear_sentence"]

LEVEL3_RATE = math.log(2.0) / 55.0
"""The growth rate of a mode that doubles in MIL-F-8785C 3.2.1.2's Level 3 floor of 55 s [1/s]."""
PAGE_TIMES = 96
"""Times of the spectra along the run (evenly spaced output samples)."""
PAGE_MARGIN_TIMES = 32
"""Times of the margins along the run."""
LOOP_STYLES = {"dm": "-", "dP_rate": "--"}


def _case_params(ctx: ReportContext, case_id: str):
    from ..run.recompute import tree_from_inputs
    from ..sim.aircraft import resolve
    from ..study import check_case

    row = ctx.case_row(case_id)
    return resolve(check_case(tree_from_inputs(row), source="stored case"))


def _states(ctx: ReportContext, case_id: str, params, model: str) -> tuple[np.ndarray, np.ndarray]:
    frame = ctx.trajectories(case_id)
    if len(frame) and "model" in frame:
        one = frame[frame["model"].astype(object) == model]
        if len(one) and all(name in one for name in STATE_NAMES):
            return one["t"].to_numpy(dtype=float), one[list(STATE_NAMES)].to_numpy(dtype=float)
    from ..sim.engine import simulate

    run = simulate(params, model, outputs="states")
    return run["t"], np.column_stack([run[name] for name in STATE_NAMES])


def _along(ctx: ReportContext, case_id: str) -> dict:
    """Per model: times, eigenvalues (n, 6) and, at fewer times, both loops' margins."""
    from ..sim.linear import linearize_at
    from ..sim.margins import batch_margins

    params = _case_params(ctx, case_id)
    out = {}
    for model in ctx.models:
        t, Y = _states(ctx, case_id, params, model)
        if not len(t):
            continue
        k = np.unique(np.rint(np.linspace(0, len(t) - 1, min(PAGE_TIMES, len(t)))).astype(int))
        at = np.unique(np.rint(np.linspace(0, len(k) - 1, min(PAGE_MARGIN_TIMES, len(k)))).astype(int))
        pieces = np.zeros(len(k), dtype=bool)
        pieces[at] = True
        lin = linearize_at(params, model, t[k], Y[k], pieces=pieces)
        eig = lin.eigenvalues()
        margins = batch_margins(lin, at, eig)
        out[model] = {"t": t[k], "eig": eig, "t_m": t[k][at], "margins": margins}
    return out


def _top(eig: np.ndarray) -> np.ndarray:
    # the largest real part at each time (NaN where the time is not valid)
    re = eig.real
    ok = np.isfinite(re).all(axis=1)
    out = np.full(len(re), np.nan)
    out[ok] = re[ok].max(axis=1)
    return out


def linear_sentence(along: dict, runs: pd.DataFrame) -> str:
    """What the figures say, from their numbers: the margins against the fastest doubling."""
    pms, tops = [], []
    for data in along.values():
        for loop_margins in data["margins"].values():
            pms += [m.phase_margin_deg for m in loop_margins if m.valid and math.isfinite(m.phase_margin_deg)]
        tops += [x for x in _top(data["eig"]).tolist() if math.isfinite(x)]
    if not pms or not tops:
        return "The laws are not in force at the times shown (a limit is active): no linear analysis."
    worst = max(tops)
    low, high = np.percentile(pms, [10, 100])
    margin = f"phase margins of {low:.0f} to {high:.0f} deg at 90 % of the times (both loops"
    margin += f", min {min(pms):.0f} deg)" if min(pms) < low - 0.5 else ")"
    if worst > 0.0:
        doubling = math.log(2.0) / worst
        verdict = "below" if doubling < 55.0 else "above"
        text = (f"Nominal case: {margin} while the fastest closed-loop mode doubles in {doubling:.1f} s "
                f"({verdict} the Level 3 floor of 55 s)")
    else:
        text = f"Nominal case: {margin}, and no closed-loop mode grows"
    t2 = numeric_column(runs, "time_to_double")
    criterion = runs["eigen_criterion"] if "eigen_criterion" in runs else pd.Series(dtype=object)
    failing = int(criterion.astype(object).map(lambda v: v is False or v is np.False_).sum())
    known = int(criterion.notna().sum())
    if known:
        text += (f"; over the study, {failing} of {known} runs fail the eigenvalue criterion"
                 + (f" (fastest doubling {np.nanmin(t2):.1f} s)" if np.isfinite(t2).any() else ""))
        pm_runs = np.fmin(numeric_column(runs, "phase_margin_dm"), numeric_column(runs, "phase_margin_dP_rate"))
        if np.isfinite(pm_runs).any():
            text += f" and the smallest phase margin of a run is {np.nanmin(pm_runs):.0f} deg"
    if worst > 0.0 and low >= 45.0:
        text += ": classical margins do not see the unstable mode."
    else:
        text += "."
    return text


def fig_linear_analysis(ctx: ReportContext) -> Figure | None:
    """Spectra and margins of S and F along the nominal case; the study's per-run figures."""
    case_id = ctx.roles.get("nominal")
    if case_id is None or "unstable_mode_max" not in ctx.runs:
        return None
    along = _along(ctx, case_id)
    if not along:
        return None
    fig = Figure(figsize=PAGE_SIZE, layout="constrained")
    axs = fig.subplots(2, 3)
    for col, model in enumerate(MODELS[:2]):
        ax = axs[0, col]
        data = along.get(model)
        if data is None:
            ax.set_visible(False)
            continue
        for i in range(data["eig"].shape[1]):
            ax.plot(data["t"], data["eig"][:, i].real, ".", ms=3, color=MODEL_COLORS[model])
        ax.axhline(LEVEL3_RATE, color="r", lw=1, label="Level 3: doubles in 55 s")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_yscale("symlog", linthresh=0.01)
        ax.set_ylim(-10.0, 1.0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("Re λ(A_cl) [1/s]")
        ax.set_title(f"{model}: closed-loop eigenvalues (real parts)")
        ax.legend(loc="lower right", fontsize=8)
    ax = axs[0, 2]
    for model, data in along.items():
        top = _top(data["eig"])
        with np.errstate(divide="ignore", invalid="ignore"):
            ax.plot(data["t"], np.where(top > 0, math.log(2.0) / top, np.nan), "o-", ms=3,
                    color=MODEL_COLORS[model], label=model)
    ax.axhline(55.0, color="r", lw=1, label="Level 3 floor 55 s")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("time to double [s]")
    ax.set_title("fastest unstable mode: time to double")
    ax.legend(loc="best", fontsize=8)
    for col, (field, label) in enumerate((("phase_margin_deg", "phase margin [deg]"),
                                          ("delay_margin_s", "delay margin [s]"))):
        ax = axs[1, col]
        for model, data in along.items():
            for loop, found in data["margins"].items():
                ax.plot(data["t_m"], [getattr(m, field) for m in found], "o" + LOOP_STYLES[loop], ms=3,
                        color=MODEL_COLORS[model], label=f"{model}, loop at {loop}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.set_title(f"loop-at-a-time {label.split(' [')[0]}s (the other loop closed)")
        ax.legend(loc="best", fontsize=8)
    ax = axs[1, 2]
    runs = ctx.runs
    for model in ctx.models:
        mine = runs[runs["model"].astype(object) == model] if "model" in runs else runs
        t2 = numeric_column(mine, "time_to_double")
        pm = np.fmin(numeric_column(mine, "phase_margin_dm"), numeric_column(mine, "phase_margin_dP_rate"))
        ax.plot(t2, pm, "o", ms=4, mfc="none" if model == "full" else None, color=MODEL_COLORS[model],
                label=f"{model} ({len(mine)} runs)")
    ax.axvline(55.0, color="r", lw=1, label="Level 3 floor 55 s")
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("time_to_double [s] (worst over the run)")
    ax.set_ylabel("smallest phase margin [deg]")
    ax.set_title("every run of the study")
    ax.legend(loc="best", fontsize=8)
    sentence = linear_sentence(along, runs)
    fig.suptitle(f"Linear analysis along the manoeuvre — case {case_id}\n" + "\n".join(textwrap.wrap(sentence, 170)),
                 fontsize=11)
    return fig
