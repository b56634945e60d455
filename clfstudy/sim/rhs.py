"""The closed loop's compiled right-hand side and its arguments, for driving it with another integrator.

:func:`compiled_rhs` is the very function the engine integrates in still air
(:func:`clfstudy.sim.control.closed_loop_rhs`); :func:`rhs_arguments` builds what it takes for one
case.  Together they let a user drive the closed loop with another solver (SciPy's
``solve_ivp``, or a numba ``cfunc`` around it for a compiled one) and compare with
:func:`clfstudy.simulate`.
"""
from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import numpy as np


class RhsArguments(NamedTuple):
    """What :func:`rhs_arguments` returns."""

    y0: np.ndarray
    """Initial state (6,): v [m/s], theta [rad], alpha [rad], q [rad/s], h [m], dP [rad]."""
    p: np.ndarray
    """The parameter vector (N_PARAMS,) of the case and model (a writable copy)."""
    work: np.ndarray
    """Scratch array (N_CONTROL,) that receives the controller's record at each call."""
    t_out: np.ndarray
    """The case's output times [s], ``t_k = k dt_out``."""

    def __repr__(self) -> str:
        t = self.t_out
        span = f" from {t[0]:g} to {t[-1]:g} s" if len(t) else ""
        return (f"<RhsArguments y0 {tuple(self.y0.shape)}, p {tuple(self.p.shape)}, work "
                f"{tuple(self.work.shape)}, t_out {tuple(t.shape)}{span}>")


def compiled_rhs() -> Any:
    """The numba function ``f(t, y, p, dy, work)`` of the closed loop in still air, one thrust segment.

    ``t`` [s] a float, ``y`` (6,) and ``dy`` (6,) float64 arrays (``dy`` is written), ``p`` the
    parameter vector and ``work`` the controller's scratch array (N_CONTROL,), both from
    :func:`rhs_arguments`.  It is the function the engine integrates (one code path); it may be
    called from Python, from other numba code, or wrapped in a ``numba.cfunc``.

    Returns
    -------
    numba.core.registry.CPUDispatcher
        :func:`clfstudy.sim.control.closed_loop_rhs`.
    """
    from .control import closed_loop_rhs

    return closed_loop_rhs


def rhs_arguments(case: Mapping[str, Any] | Any | None = None, model: str = "full") -> RhsArguments:
    """The arguments of :func:`compiled_rhs` for a case: ``(y0, p, work, t_out)``.

    Parameters
    ----------
    case : mapping or CaseParams, optional
        A (partial) case tree, merged over the nominal case as :func:`clfstudy.simulate` takes it,
        or a resolved :class:`clfstudy.sim.aircraft.CaseParams`.  Default: nominal.
    model : {"simplified", "full"}
        The plant.

    Returns
    -------
    RhsArguments
        The named tuple ``(y0, p, work, t_out)``.

    Raises
    ------
    ValueError
        A case with wind (a gust or turbulence) or with a thrust schedule of more than one
        segment: :func:`compiled_rhs` is still air with constant thrust.
    """
    from .control import N_CONTROL, initial_state
    from .engine import as_params, output_times
    from .model import param_vector
    from .wind import wind_table

    params = as_params(case)
    if len(params.schedule) > 1:
        raise ValueError("engine.schedule: compiled_rhs() has one constant thrust; give engine.thrust instead "
                         "of a schedule, or integrate each segment with its thrust set in p "
                         "(clfstudy.sim.model.set_thrust)")
    if wind_table(params).shape[0]:
        raise ValueError("atmosphere: compiled_rhs() is still air; remove the gust and the turbulence "
                         "(atmosphere.gust, atmosphere.turbulence) or use clfstudy.simulate for wind")
    p = param_vector(params, model).copy()
    return RhsArguments(initial_state(params), p, np.zeros(N_CONTROL), output_times(params.t_end, params.dt_out))
