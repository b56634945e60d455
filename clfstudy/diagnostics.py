"""Engine-side figures for the topological checks: closed-loop Jacobians (T3) and the FTLE (T4).

Both are taken on the reduced state ``(v, theta, alpha, q, dP)``: the altitude
enters the closed loop only through the slowly varying density, so it is held
at its sampled value.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS
from .aircraft import CaseParams
from .control import N_CONTROL, closed_loop_rhs
from .engine import MAX_STEP, MAX_STEPS, OK, _schedule_arrays, flow
from .model import THRUST, param_vector

REDUCED_INDEX = np.array([0, 1, 2, 3, 5])
"""Positions of (v, theta, alpha, q, dP) in the full state (v, theta, alpha, q, h, dP)."""
JACOBIAN_REL_STEP = 1e-6
"""Central-difference step of the Jacobian, relative to max(1, |x_j|)."""
FTLE_REL_STEP = 1e-5
"""Initial perturbation of the variational matrix, relative to max(1, |x_j|).  Large
enough that the integration error (rtol <= 1e-7) is small against it, small enough
that the flow is linear over it."""


@njit(**KERNEL_OPTIONS)
def _jacobians(p0, seg_t, seg_P, t, Y, idx, rel_step, J):
    p = p0.copy()
    n = idx.shape[0]
    y = np.empty(6)
    f_plus = np.empty(6)
    f_minus = np.empty(6)
    work = np.empty(N_CONTROL)
    for k in range(t.shape[0]):
        thrust = seg_P[0]
        for s in range(seg_t.shape[0]):
            if t[k] >= seg_t[s]:
                thrust = seg_P[s]
        p[THRUST] = thrust
        for j in range(n):
            col = idx[j]
            delta = rel_step * max(1.0, abs(Y[k, col]))
            for i in range(6):
                y[i] = Y[k, i]
            y[col] = Y[k, col] + delta
            closed_loop_rhs(t[k], y, p, f_plus, work)
            y[col] = Y[k, col] - delta
            closed_loop_rhs(t[k], y, p, f_minus, work)
            for i in range(n):
                J[k, i, j] = (f_plus[idx[i]] - f_minus[idx[i]]) / (2.0 * delta)


def closed_loop_jacobians(params: CaseParams, model: str, t: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Jacobians of the closed-loop right-hand side on the reduced state, by central differences.

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
    t : ndarray (n,)
        Times [s].
    states : ndarray (n, 6)
        Full states at those times.

    Returns
    -------
    ndarray (n, 5, 5)
        ``J[k, i, j] = d f_i / d x_j`` at ``(t[k], states[k])``, reduced coordinates.
    """
    p = param_vector(params, model)
    seg_t, seg_P = _schedule_arrays(params)
    J = np.empty((len(t), len(REDUCED_INDEX), len(REDUCED_INDEX)))
    _jacobians(p, seg_t, seg_P, np.ascontiguousarray(t, dtype=float),
               np.ascontiguousarray(states, dtype=float), REDUCED_INDEX, JACOBIAN_REL_STEP, J)
    return J


def ftle(params: CaseParams, model: str, y0: np.ndarray, y_final: np.ndarray, t_final: float, *,
         rtol: float, atol: float, h_max: float = MAX_STEP, max_steps: int = MAX_STEPS) -> float:
    """Largest finite-time Lyapunov exponent over ``[0, t_final]`` [1/s].

    The variational matrix on the reduced state is built by forward differences of
    the flow: one extra integration per reduced coordinate, perturbed at t = 0 by
    :data:`FTLE_REL_STEP`; ``ftle = ln(sigma_max) / t_final``.  NaN when a perturbed
    run does not complete.

    Parameters
    ----------
    y0, y_final : ndarray (6,)
        Initial state and the unperturbed state at ``t_final`` (same integrator settings).
    """
    if not t_final > 0.0:
        return math.nan
    t_out = np.array([0.0, t_final])
    n = len(REDUCED_INDEX)
    phi = np.empty((n, n))
    for j, col in enumerate(REDUCED_INDEX):
        delta = FTLE_REL_STEP * max(1.0, abs(y0[col]))
        y = np.array(y0, dtype=float)
        y[col] += delta
        Y, code, n_filled, *_ = flow(params, model, y, t_out, rtol=rtol, atol=atol,
                                     h_max=h_max, max_steps=max_steps)
        if code != OK or n_filled < 2:
            return math.nan
        phi[:, j] = (Y[1, REDUCED_INDEX] - y_final[REDUCED_INDEX]) / delta
    sigma = np.linalg.svd(phi, compute_uv=False)[0]
    return math.log(sigma) / t_final if sigma > 0 else -math.inf
