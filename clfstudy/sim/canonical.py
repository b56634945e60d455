"""Canonical coordinates of the error dynamics and their Jacobian J_e (a diagnostic of the adequacy pairs).

At time t and state ``x = (v, theta, alpha, q, h, dP)`` the canonizing map of the
design is

    e(t, x) = (theta_bar, alpha_bar, pitch_bar, q_bar)
            = (theta - theta_r(t), alpha - phi(t, x), theta + alpha - pitch_ref,
               q - a4 (theta + alpha - pitch_ref))

and ``e_dot(t, x)`` is its derivative along the closed-loop flow of the model being
judged (S or F, limits as applied): the model's own right-hand side for theta', alpha',
q', and ``phi' = -(F_t + F_v v' + F_theta theta' + F_h h' + F_dP dP') / F_alpha`` with
the implicit-function derivatives of (5) (:func:`clfstudy.sim.control.phi_terms`).  No
second level of differences is taken: ``e_dot`` is exact up to round-off.

The canonical Jacobian ``J_e = (d e_dot / d x_c) (d e / d x_c)^-1`` with
``x_c = (theta, alpha, q, dP)`` and t, v, h held is formed from central differences of
``e`` and ``e_dot`` in x_c (:data:`CANONICAL_STEP`).  For the simplified model with the
laws in force it is triangular on ``alpha_bar = 0`` with the gains on its diagonal.
At each time the fold figure ``F_alpha`` (the derivative of the residual of (5) in alpha
at phi; 0 at the fold, where phi ceases to exist) is reported with it.  The speed the
design leaves uncontrolled is judged by its zero dynamics (:mod:`clfstudy.sim.zerodyn`).

A time is *valid* when, at that state, phi is feasible and no limit is active
(stabilizer position, nozzle position or rate): only there is the flow smooth and
the canonical form the design's.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS  # keys the kernel cache by code version; before any @njit
from .aircraft import CaseParams
from .control import (C_DM_LIMITED, C_DP_LIMITED, C_INFEASIBLE, N_CONTROL, closed_loop_rhs, phi_terms,
                      theta_ref)
from .model import (A4, B_RHO_SCALE, N_STATE, PITCH_REF, density_and_slope, param_vector,
                    set_thrust, thrust_at)

CONTROLLED_INDEX = np.array([1, 2, 3, 5])
"""Positions of x_c = (theta, alpha, q, dP) in the state (v, theta, alpha, q, h, dP)."""
CANONICAL_STEP = 1e-7
"""Central-difference step in x_c [rad, rad/s].  e_dot is exact to round-off, but its third
derivatives are large (phi_x = -F_x / F_alpha with F_alpha about 0.06 1/s near alpha = 45 deg),
so the truncation error of the eigenvalues is about 3e5 step^2 on the nominal case and the
round-off error about 1e-15 / step: measured on the simplified model (three gain sets, 30 times
each), the largest error against the gains is 3e-4 at step 1e-5, 3e-6 at 1e-6, 2e-8 at 1e-7 and
3e-8 at 3e-8 (round-off taking over)."""


@njit(**KERNEL_OPTIONS)
def canonical_error(t, y, p, e, e_dot, dy, work):
    """e(t, y) and its derivative along the closed loop; writes ``e``, ``e_dot`` (4,).

    ``dy`` (6,) receives the closed-loop right-hand side and ``work`` (N_CONTROL,) the
    controller record.  Returns ``F_alpha`` at phi (> 0 where phi is feasible).
    """
    closed_loop_rhs(t, y, p, dy, work)
    rho, drho = density_and_slope(y[4], p[B_RHO_SCALE])  # phi is the controller's: its density
    phi, _, F_a, F_t, F_theta, F_dP, F_v, F_h = phi_terms(t, y, p, rho, drho)
    th_r, th_r1, _ = theta_ref(t, p)
    a4 = p[A4]
    pitch_bar = y[1] + y[2] - p[PITCH_REF]
    e[0] = y[1] - th_r
    e[1] = y[2] - phi
    e[2] = pitch_bar
    e[3] = y[3] - a4 * pitch_bar
    phi_dot = -(F_t + F_v * dy[0] + F_theta * dy[1] + F_h * dy[4] + F_dP * dy[5]) / F_a
    pitch_dot = dy[1] + dy[2]
    e_dot[0] = dy[1] - th_r1
    e_dot[1] = dy[2] - phi_dot
    e_dot[2] = pitch_dot
    e_dot[3] = dy[3] - a4 * pitch_dot
    return F_a


@njit(**KERNEL_OPTIONS)
def _solve_right(A, B, X):
    # X = A B^-1 for 4 x 4 matrices, i.e. X B = A: Gaussian elimination with partial
    # pivoting on B^T X^T = A^T.  Returns False when B is singular (phi_dP = 0).
    M = np.empty((4, 8))
    for i in range(4):
        for j in range(4):
            M[i, j] = B[j, i]
            M[i, 4 + j] = A[j, i]
    for c in range(4):
        piv = c
        for r in range(c + 1, 4):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if M[piv, c] == 0.0 or not math.isfinite(M[piv, c]):
            return False
        if piv != c:
            for j in range(8):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
        for r in range(4):
            if r != c:
                f = M[r, c] / M[c, c]
                for j in range(c, 8):
                    M[r, j] -= f * M[c, j]
    for i in range(4):
        for j in range(4):
            X[j, i] = M[i, 4 + j] / M[i, i]
    return True


@njit(**KERNEL_OPTIONS)
def canonical_jacobians(p0, seg_t, seg_P, t, Y, step, J, fold, valid):
    """The canonical Jacobian and the fold figure F_alpha at each time.

    Parameters
    ----------
    p0 : ndarray (N_PARAMS,)
        Parameter vector of the model; its thrust entry is set from the schedule.
    seg_t, seg_P : ndarray (n_seg,)
        Thrust schedule (segment start times [s], thrust [N]); right-continuous in t.
    t : ndarray (n,)
        Times [s].
    Y : ndarray (n, 6)
        States at those times.
    step : float
        Central-difference step in x_c.
    J : ndarray (n, 4, 4)
        Output: ``J_e = (d e_dot / d x_c) (d e / d x_c)^-1``.
    fold : ndarray (n,)
        Output: F_alpha at phi [1/s] (the controller's residual of (5)).
    valid : ndarray of bool (n,)
        Output: phi feasible, no limit active at ``(t[k], Y[k])``, and J_e finite.
    """
    p = p0.copy()
    y = np.empty(N_STATE)
    e_p = np.empty(4)
    e_m = np.empty(4)
    d_p = np.empty(4)
    d_m = np.empty(4)
    dy = np.empty(N_STATE)
    work = np.empty(N_CONTROL)
    A = np.empty((4, 4))
    B = np.empty((4, 4))
    for k in range(t.shape[0]):
        set_thrust(p, thrust_at(t[k], seg_t, seg_P))  # the controller's too, when it follows the schedule
        for i in range(N_STATE):
            y[i] = Y[k, i]
        closed_loop_rhs(t[k], y, p, dy, work)  # the base point: its record
        ok = True
        for i in range(N_STATE):
            if not math.isfinite(y[i]):
                ok = False
        valid[k] = ok and work[C_INFEASIBLE] == 0.0 and work[C_DM_LIMITED] == 0.0 \
            and work[C_DP_LIMITED] == 0.0
        if not valid[k]:  # the figures are not used there: no differences taken
            fold[k] = math.nan
            for i in range(4):
                for j in range(4):
                    J[k, i, j] = math.nan
            continue
        for j in range(4):
            col = CONTROLLED_INDEX[j]
            y[col] = Y[k, col] + step
            canonical_error(t[k], y, p, e_p, d_p, dy, work)
            y[col] = Y[k, col] - step
            canonical_error(t[k], y, p, e_m, d_m, dy, work)
            y[col] = Y[k, col]
            for i in range(4):
                A[i, j] = (d_p[i] - d_m[i]) / (2.0 * step)
                B[i, j] = (e_p[i] - e_m[i]) / (2.0 * step)
        rho, drho = density_and_slope(y[4], p[B_RHO_SCALE])
        fold[k] = phi_terms(t[k], y, p, rho, drho)[2]
        solved = _solve_right(A, B, J[k])
        for i in range(4):
            for j in range(4):
                if not math.isfinite(J[k, i, j]):
                    solved = False
        valid[k] = valid[k] and solved and math.isfinite(fold[k])


def sorted_eigenvalues(matrices: np.ndarray) -> np.ndarray:
    """Eigenvalues of a stack of square matrices, each row sorted by real part (then imaginary).

    Parameters
    ----------
    matrices : ndarray (n, k, k)

    Returns
    -------
    ndarray of complex (n, k)
        NaN rows where a matrix is not finite.
    """
    mats = np.asarray(matrices, dtype=float)
    out = np.full(mats.shape[:2], np.nan + 0j, dtype=complex)
    finite = np.isfinite(mats).all(axis=(1, 2))
    if finite.any():
        eig = np.linalg.eigvals(mats[finite])
        order = np.lexsort((eig.imag, eig.real), axis=-1)
        out[finite] = np.take_along_axis(eig, order, axis=-1)
    return out


def spectra_at(params: CaseParams, model: str, t: np.ndarray, states: np.ndarray, *,
               step: float = CANONICAL_STEP):
    """Canonical spectra and fold figures at given states of one run.

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
    t : ndarray (n,)
        Times [s].
    states : ndarray (n, 6)
        The run's states at those times.
    step : float, optional
        Central-difference step in x_c.

    Returns
    -------
    canonical : ndarray of complex (n, 4)
        Eigenvalues of J_e [1/s], sorted by real part; NaN rows at invalid times.
    fold : ndarray (n,)
        F_alpha at phi [1/s]; NaN at invalid times.
    valid : ndarray of bool (n,)
    """
    from .engine import schedule_arrays  # the engine imports nothing from here

    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    states = np.ascontiguousarray(states, dtype=float).reshape(len(t), N_STATE)
    n = len(t)
    J = np.empty((n, 4, 4))
    fold = np.empty(n)
    valid = np.zeros(n, dtype=bool)
    if n:
        seg_t, seg_P = schedule_arrays(params)
        canonical_jacobians(param_vector(params, model), seg_t, seg_P, t, states, float(step),
                            J, fold, valid)
    canonical = np.full((n, 4), np.nan + 0j, dtype=complex)
    if valid.any():
        canonical[valid] = sorted_eigenvalues(J[valid])
    fold[~valid] = np.nan
    return canonical, fold, valid


def canonical_spectrum(case: Mapping | CaseParams | None, model: str,
                       times: Sequence[float] | np.ndarray) -> np.ndarray:
    """Eigenvalues of the canonical Jacobian J_e of one closed loop at given times.

    The case is simulated (its own tolerances and thrust schedule) up to the last time
    asked for, and J_e is evaluated on that trajectory at each time.

    Parameters
    ----------
    case : mapping or CaseParams or None
        A (partial) case tree merged over the nominal case, as :func:`clfstudy.simulate`
        takes, or a resolved :class:`CaseParams`; None is the nominal case.
    model : {"simplified", "full"}
    times : sequence of float
        Times [s], each in ``[0, t_end]`` of the case; any order, repeats allowed.

    Returns
    -------
    ndarray of complex, shape (len(times), 4)
        Eigenvalues [1/s] sorted by real part (then imaginary part); a row of NaN where
        the time is not valid (phi infeasible or a limit active) or the run stopped
        (departed, solver failed) before reaching it.

    Raises
    ------
    ValueError
        For an unknown model, or a time that is not finite or outside ``[0, t_end]``.
    """
    from .control import initial_state
    from .engine import case_times, flow

    params, t = case_times(case, model, times)
    out = np.full((len(t), 4), np.nan + 0j, dtype=complex)
    if not len(t):
        return out
    grid, inverse = np.unique(t, return_inverse=True)
    t_out = grid if grid[0] == 0.0 else np.concatenate([[0.0], grid])
    Y, result = flow(params, model, initial_state(params), t_out, rtol=params.rtol, atol=params.atol)
    n_filled = result.n_filled
    first = len(t_out) - len(grid)  # index of grid[0] in t_out
    reached = np.arange(len(grid)) + first < n_filled
    eig = np.full((len(grid), 4), np.nan + 0j, dtype=complex)
    if reached.any():
        idx = np.flatnonzero(reached)
        eig[idx], _, _ = spectra_at(params, model, grid[idx], Y[idx + first])
    out[:] = eig[inverse]
    return out
