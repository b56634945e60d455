"""The result of one simulation: a trajectory on the output grid plus its status.

Column names, units and the status vocabulary are defined here once; the store
writes them to Parquet, the adequacy metrics read them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple

import numpy as np

from .shortrepr import clip

STATE_NAMES = ("v", "theta", "alpha", "q", "h", "dP")
"""The state vector ``y`` of every kernel, in order [m/s, rad, rad, rad/s, m, rad]."""

MODEL_CY_DM = {"simplified": False, "full": True}
"""The registry of plant models: name -> whether the plant's lift sees the stabilizer (the
CY_dm term of (2)); the simplified model (3) is the full one with CY_dm = 0."""
MODELS = tuple(MODEL_CY_DM)
"""The plant models in registry order: the simplified model (1)-(3) and the full model (1)-(2)."""

STATUSES = ("completed", "departed", "solver_failed", "error")
"""Run outcomes.  ``departed``: left the flight envelope; ``solver_failed``: step size
collapsed or too many steps; ``error``: an exception inside the run."""

# name -> unit; order is the column order of trajectories.parquet after case_id, model.
TRAJECTORY_COLUMNS: dict[str, str] = {
    "t": "s",
    "v": "m/s",
    "theta": "rad",
    "alpha": "rad",
    "q": "rad/s",
    "h": "m",
    "pitch": "rad",
    "dP": "rad",
    "dm": "rad",
    "dm_cmd": "rad",
    "dP_rate": "rad/s",
    "theta_ref": "rad",
    "phi": "rad",
    "e_theta": "rad",
    "e_alpha": "rad",
    "e_pitch": "rad",
    "e_q": "rad/s",
    "V_clf": "rad^2",
    "infeasible": "bool",
    "dm_limited": "bool",
    "dP_limited": "bool",
    "dP_pos_limited": "bool",
    "u_g": "m/s",
    "w_g": "m/s",
    "alpha_a": "rad",
    "v_a": "m/s",
}
BOOL_COLUMNS = ("infeasible", "dm_limited", "dP_limited", "dP_pos_limited")
OUTPUTS = ("all", "states")
"""What a simulation returns: every trajectory column, or time and the state alone."""


class SolverOptions(NamedTuple):
    """The integrator options a run was computed with."""

    rtol: float
    """Relative tolerance of the error control."""
    atol: float
    """Absolute tolerance of the error control (in the state's SI units)."""
    h_max: float
    """Max-step guard [s]."""
    max_steps: int
    """Step budget (accepted plus rejected)."""
    first_step: float
    """First step of each thrust segment [s]; 0 chose it automatically."""
    method: str = "dop853"
    """The integration method used (``dop853`` or ``dp5``, :data:`clfstudy.sim.engine.METHODS`; ``auto``
    resolved)."""


@dataclass(frozen=True)
class RunResult:
    """One closed-loop simulation on the output grid.

    Attributes
    ----------
    model : str
        ``"simplified"`` or ``"full"``.
    status : str
        One of :data:`STATUSES`.
    message : str
        Human-readable reason for a non-completed status (empty otherwise).
    t_final : float
        Time the integration reached [s] (the envelope crossing for ``departed``).
    n_rhs, n_steps, n_rejected : int
        Right-hand-side evaluations, accepted and rejected steps.
    wall_s : float
        Wall-clock time of the integration [s].
    columns : mapping of str to ndarray, shape (n_samples,)
        The trajectory, keys of :data:`TRAJECTORY_COLUMNS` (``t`` and the states alone for a
        run made with ``outputs="states"``); samples up to ``t_final``.
    params : CaseParams or None
        The resolved case the run was computed with (None for a run that never started,
        such as an ``error`` run).  Not part of the stored tables.
    solver : SolverOptions or None
        The integrator options the run was computed with (None as for ``params``).
    """

    model: str
    status: str
    message: str
    t_final: float
    n_rhs: int
    n_steps: int
    n_rejected: int
    wall_s: float
    columns: Mapping[str, np.ndarray] = field(repr=False)
    params: Any = field(default=None, repr=False, compare=False)
    solver: SolverOptions | None = field(default=None, compare=False)

    @property
    def success(self) -> bool:
        return self.status == "completed"

    def __len__(self) -> int:
        return len(self.columns["t"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def to_pandas(self):
        """The trajectory as a :class:`pandas.DataFrame` (SI units, radians).

        Returns
        -------
        pandas.DataFrame
            One row per output time, the columns of :data:`TRAJECTORY_COLUMNS` the run holds;
            ``attrs["units"]`` the unit of every column (the units of the stored tables and
            of :func:`clfstudy.load`'s frames).
        """
        import pandas as pd

        names = [name for name in TRAJECTORY_COLUMNS if name in self.columns]
        frame = pd.DataFrame({name: self.columns[name] for name in names})
        frame.attrs["units"] = {name: TRAJECTORY_COLUMNS[name] for name in names}
        return frame

    def __repr__(self) -> str:
        solver = (f", {self.solver.method} rtol {self.solver.rtol:g} atol {self.solver.atol:g}"
                  if self.solver is not None else "")
        message = f"; {self.message!r}" if self.message else ""
        return clip(f"<RunResult {self.model} {self.status}: t_final {self.t_final:g} s, "
                    f"{len(self)} samples, {self.n_rhs} rhs evaluations, {self.n_steps} steps "
                    f"({self.n_rejected} rejected), {self.wall_s:.3g} s{solver}{message}>")

    def _repr_html_(self) -> str:
        """A notebook's view: the status, the solver's figures and the final state."""
        from html import escape

        rows = [("model", self.model), ("status", self.status), ("message", self.message or "-"),
                ("t_final [s]", f"{self.t_final:g}"), ("samples", len(self)),
                ("rhs evaluations", self.n_rhs),
                ("steps (rejected)", f"{self.n_steps} ({self.n_rejected})"),
                ("wall time [s]", f"{self.wall_s:.3g}")]
        if self.solver is not None:
            rows.append(("solver", f"{self.solver.method}, rtol {self.solver.rtol:g}, "
                                   f"atol {self.solver.atol:g}"))
        if len(self):
            final = ", ".join(f"{n} {float(self.columns[n][-1]):.4g} {TRAJECTORY_COLUMNS[n]}"
                              for n in STATE_NAMES if n in self.columns)
            rows.append(("final state", final))
        body = "".join(f"<tr><th style='text-align:left'>{escape(str(k))}</th>"
                       f"<td style='text-align:left'>{escape(str(v))}</td></tr>" for k, v in rows)
        return f"<table><caption>RunResult</caption>{body}</table>"
