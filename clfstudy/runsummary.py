"""The per-run summary figures of runs.parquet (tracking errors, fractions of time limited) and
the unit of every numeric run column."""
from __future__ import annotations

import math

import numpy as np

from .adequacy import RUN_FIGURE_UNITS
from .trajectory import RunResult

RUN_SUMMARY_UNITS: dict[str, str] = {
    "t_final": "s", "n_rhs": "1", "n_steps": "1", "n_rejected": "1", "wall_s": "s",
    "max_abs_e_theta": "rad", "final_abs_e_theta": "rad", "max_abs_e_pitch": "rad",
    "final_abs_e_pitch": "rad", "frac_dm_limited": "1", "frac_dP_limited": "1", "frac_infeasible": "1",
    **{name: unit for name, unit in RUN_FIGURE_UNITS.items() if unit},
}
"""Unit of every numeric column :func:`clfstudy.run.pipeline.run_case` writes to runs.parquet."""


def run_summary(run: RunResult) -> dict:
    """The per-run figures of runs.parquet (tracking errors, fractions of time limited)."""
    n = len(run)

    def stat(values, fn):
        return float(fn(values)) if n else math.nan

    return {
        "status": run.status, "message": run.message,
        # the integration method used (auto resolved; checked before samples are computed again)
        "method": run.solver.method if run.solver is not None else None,
        "t_final": run.t_final, "n_rhs": run.n_rhs,
        "n_steps": run.n_steps, "n_rejected": run.n_rejected, "wall_s": run.wall_s,
        "max_abs_e_theta": stat(np.abs(run["e_theta"]), np.max),
        "final_abs_e_theta": stat(np.abs(run["e_theta"]), lambda x: x[-1]),
        "max_abs_e_pitch": stat(np.abs(run["e_pitch"]), np.max),
        "final_abs_e_pitch": stat(np.abs(run["e_pitch"]), lambda x: x[-1]),
        "frac_dm_limited": stat(run["dm_limited"], np.mean),
        "frac_dP_limited": stat(run["dP_limited"], np.mean),
        "frac_infeasible": stat(run["infeasible"], np.mean),
    }
