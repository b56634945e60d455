"""The search for the worst case in a box: SciPy's differential evolution and a local polish, replayed on known values.

The search is a pure function of the values of the points it has asked for.  :func:`replay`
runs :func:`scipy.optimize.differential_evolution` (seeded, ``vectorized=True``,
``updating="deferred"``, ``polish=False``, the constraints as a
:class:`scipy.optimize.NonlinearConstraint`) and then a local polish inside the box
(:func:`scipy.optimize.minimize`: Nelder-Mead with bounds, or COBYLA with the
constraints), answering every request from ``known``.  The first request that holds a
point whose value is not known stops the replay: that request's new points are the next
*round* (a generation of the evolution is one round of cases, run as one batch through the
study's backend).  Replayed again once those values are known, the search takes the same
path (the same seed, the same values) and goes one round further, so a study resumed after
an interruption asks for the same points and reaches the same answer.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["DE_SHARE", "MAX_POPSIZE", "MIN_GENERATIONS", "MIN_BUDGET", "POLISH_STEP", "POLISH_XTOL",
           "POLISH_FTOL", "Evaluation", "Replay", "de_plan", "replay", "point_key", "feasible", "violation"]

DE_SHARE = 0.7
"""Share of the budget given to the differential evolution; the polish gets the rest."""
MAX_POPSIZE = 15
"""Most population members per searched input (SciPy's default ``popsize``)."""
MIN_GENERATIONS = 5
"""Generations (the initial population included) the evolution's budget must allow before its
population per input is cut below :data:`MAX_POPSIZE`."""
MIN_BUDGET = 10
"""The smallest budget a search accepts [cases]."""
POLISH_STEP = 0.05
"""The polish's first step: Nelder-Mead's simplex edge, COBYLA's ``rhobeg`` [share of each range]."""
POLISH_XTOL = 1e-4
"""The polish stops when its steps are below this share of each range (COBYLA's ``tol``,
Nelder-Mead's ``xatol``)."""
POLISH_FTOL = 1e-6
"""Nelder-Mead's ``fatol``: the objective's spread over the simplex at which it stops [the column's unit]."""


def point_key(x: Sequence[float]) -> tuple:
    """The key of a point in ``known``: its coordinates as Python floats."""
    return tuple(float(v) for v in x)


@dataclass(frozen=True)
class Evaluation:
    """What the search knows of one point: the objective and the constrained columns.

    Attributes
    ----------
    value : float
        The objective column (NaN when undefined: a run that failed).
    constraints : tuple of float
        The constrained columns, in the order of the ``subject_to`` block (NaN: undefined,
        counted as violated).
    """

    value: float
    constraints: tuple = ()


@dataclass
class Replay:
    """Where a replay of the search stopped.

    Attributes
    ----------
    rounds : list of list of tuple
        The points of every round, in order, each point once over all rounds (the last round
        is the pending one when ``finished`` is False).
    phases : list of str
        ``"evolution"`` or ``"polish"`` per round.
    finished : bool
        Whether the search ended (converged, or the budget spent) with every point known.
    message : str
        How it ended (SciPy's messages), empty while pending.
    """

    rounds: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    finished: bool = False
    message: str = ""


class _Pending(Exception):
    """A request holds points whose values are not known yet (the replay stops here)."""


class _Spent(Exception):
    """The polish asked for more points than the budget leaves."""


def de_plan(budget: int, d: int) -> tuple[int, int]:
    """``(popsize, maxiter)`` of the evolution for ``budget`` cases over ``d`` inputs.

    The evolution gets :data:`DE_SHARE` of the budget; its population is ``popsize * d``
    members (at least 5, SciPy's floor) and it evaluates the population ``maxiter + 1`` times
    at most: ``popsize`` is :data:`MAX_POPSIZE` unless that leaves fewer than
    :data:`MIN_GENERATIONS` generations.
    """
    share = max(5, int(DE_SHARE * budget))
    popsize = max(1, min(MAX_POPSIZE, share // (d * MIN_GENERATIONS)))
    members = max(5, popsize * d)
    return popsize, max(0, share // members - 1)


def replay(bounds: Sequence[tuple[float, float]], known: Mapping[tuple, Evaluation], *, maximize: bool,
           limits: Sequence[tuple[float, float]] = (), budget: int, seed: int) -> Replay:
    """Replay the search on the values known so far.

    Parameters
    ----------
    bounds : sequence of (float, float)
        The box: (low, high) per searched input [the inputs' units].
    known : mapping of tuple to Evaluation
        :func:`point_key` -> what is known of that point.
    maximize : bool
        Whether the objective is maximized (else minimized).
    limits : sequence of (float, float)
        (lower, upper) bound of each constrained column (``-inf`` / ``inf`` when absent).
    budget : int
        Most points in all.
    seed : int
        The evolution's seed.

    Returns
    -------
    Replay
    """
    from scipy.optimize import NonlinearConstraint, differential_evolution

    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    d = len(bounds)
    out = Replay()
    seen: set = set()
    state = {"phase": "evolution"}
    sign = -1.0 if maximize else 1.0
    lower = np.array([lim[0] for lim in limits], dtype=float)
    upper = np.array([lim[1] for lim in limits], dtype=float)

    def request(points: np.ndarray, *, probe: bool = False) -> list[Evaluation] | None:
        keys = [point_key(p) for p in points]
        if probe:  # SciPy's look at one member (the number of constraints): no round of its own
            return [known[k] for k in keys] if all(k in known for k in keys) else None
        new = [k for k in dict.fromkeys(keys) if k not in seen]
        if new:
            if state["phase"] == "polish" and len(seen) + len(new) > budget:
                raise _Spent
            seen.update(new)
            out.rounds.append(new)
            out.phases.append(state["phase"])
        if any(k not in known for k in keys):
            raise _Pending
        return [known[k] for k in keys]

    def energy(evals: list[Evaluation]) -> np.ndarray:
        values = np.array([e.value for e in evals], dtype=float)
        return np.where(np.isfinite(values), sign * values, np.inf)  # undefined: never the best

    def constraint_values(evals: list[Evaluation]) -> np.ndarray:
        c = np.array([e.constraints for e in evals], dtype=float).reshape(len(evals), len(limits))
        violated = np.where(np.isfinite(upper), np.inf, -np.inf)  # undefined: violated
        return np.where(np.isnan(c), violated, c)

    def de_objective(x: np.ndarray) -> np.ndarray:
        points = np.asarray(x, dtype=float).T.reshape(-1, d)
        if not len(points):
            return np.zeros(0)
        return energy(request(points))

    def de_constraints(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            evals = request(x[None, :], probe=True)
            return np.zeros(len(limits)) if evals is None else constraint_values(evals)[0]
        return constraint_values(request(x.T)).T

    constraints = () if not limits else NonlinearConstraint(de_constraints, lower, upper)
    popsize, maxiter = de_plan(budget, d)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "the solution does not satisfy the constraints"
            result = differential_evolution(de_objective, list(zip(lo, hi)), popsize=popsize,
                                            maxiter=maxiter, rng=seed, polish=False,
                                            vectorized=True, updating="deferred",
                                            constraints=constraints)
    except _Pending:
        return out
    out.message = f"evolution: {result.message}"
    start = _best(known, seen, limits, lower, upper, sign)
    if start is None:  # no feasible point: nothing to polish from
        out.finished = True
        return out
    state["phase"] = "polish"
    width = np.where(hi > lo, hi - lo, 1.0)

    def to_x(u: np.ndarray) -> np.ndarray:
        return np.clip(lo + np.asarray(u, dtype=float) * width, lo, hi)

    def polish_objective(u: np.ndarray) -> float:
        return float(energy(request(to_x(u)[None, :]))[0])

    def polish_constraints(u: np.ndarray) -> np.ndarray:
        return constraint_values(request(to_x(u)[None, :]))[0]

    u0 = (np.asarray(start) - lo) / width
    try:
        out.message += "; polish: " + _polish(polish_objective, polish_constraints, u0, lower, upper,
                                             bool(limits))
    except _Pending:
        out.message = ""
        return out
    except _Spent:
        out.message += "; polish: stopped, the budget is spent"
    out.finished = True
    return out


def _polish(objective: Callable, constraints: Callable, u0: np.ndarray, lower: np.ndarray,
            upper: np.ndarray, constrained: bool) -> str:
    """The local polish in the unit box from ``u0``: COBYLA with the constraints, else
    Nelder-Mead with bounds; its message."""
    from scipy.optimize import Bounds, NonlinearConstraint, minimize

    d = len(u0)
    box = Bounds(np.zeros(d), np.ones(d))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if constrained:
            result = minimize(objective, u0, method="COBYLA", bounds=box,
                              constraints=[NonlinearConstraint(constraints, lower, upper)],
                              options={"rhobeg": POLISH_STEP, "tol": POLISH_XTOL, "maxiter": 100_000})
        else:
            simplex = np.vstack([u0] + [_step(u0, j) for j in range(d)])
            result = minimize(objective, u0, method="Nelder-Mead", bounds=box,
                              options={"initial_simplex": simplex, "xatol": POLISH_XTOL,
                                       "fatol": POLISH_FTOL, "maxfev": 100_000})
    return str(result.message)


def _step(u0: np.ndarray, j: int) -> np.ndarray:
    """``u0`` moved by :data:`POLISH_STEP` along input ``j``, towards the box's inside."""
    u = u0.copy()
    u[j] = u[j] + POLISH_STEP if u[j] + POLISH_STEP <= 1.0 else u[j] - POLISH_STEP
    return u


def feasible(evaluation: Evaluation, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether every constrained column of ``evaluation`` is defined and within its limits."""
    c = np.asarray(evaluation.constraints, dtype=float)
    return bool(not np.isnan(c).any() and np.all(c >= lower) and np.all(c <= upper))


def violation(evaluation: Evaluation, lower: np.ndarray, upper: np.ndarray) -> float:
    """The total violation of the limits (0 when feasible; inf for an undefined column)."""
    c = np.asarray(evaluation.constraints, dtype=float)
    if np.isnan(c).any():
        return math.inf
    return float(np.sum(np.maximum(lower - c, 0.0) + np.maximum(c - upper, 0.0)))


def _best(known: Mapping[tuple, Evaluation], seen: set, limits: Sequence, lower: np.ndarray,
          upper: np.ndarray, sign: float) -> tuple | None:
    """The feasible point of ``seen`` with the best defined objective (the first in key order
    on a tie), or None."""
    best, best_e = None, math.inf
    for key in sorted(seen):
        e = known[key]
        if not math.isfinite(e.value) or (limits and not feasible(e, lower, upper)):
            continue
        if sign * e.value < best_e:
            best, best_e = key, sign * e.value
    return best
