"""The trajectory columns of a run from its sampled states, in one compiled pass.

The controller is evaluated again at each output sample (its record gives dm, the nozzle rate,
phi and the limit flags), the wind at each sample time, and every derived column (the errors,
the canonical Lyapunov function, the air-relative values) in the same loop.  The rows of the
matrix :func:`fill_columns` writes are the columns of :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`
in that order.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS
from .control import (C_DM, C_DM_CMD, C_DM_LIMITED, C_DP_LIMITED, C_DP_POS_LIMITED, C_DP_RATE,
                      C_INFEASIBLE, C_PHI, N_CONTROL, control_law)
from .model import A4, OMEGA, PITCH_REF, THETA_M, set_thrust, thrust_at
from ..trajectory import BOOL_COLUMNS, STATE_NAMES, TRAJECTORY_COLUMNS
from .wind import wind_at

N_COLUMNS = len(TRAJECTORY_COLUMNS)
"""Rows of the column matrix."""
STATE_COLUMNS = ("t",) + STATE_NAMES
"""The columns of ``outputs="states"``: time and the state."""
(R_T, R_V, R_THETA, R_ALPHA, R_Q, R_H, R_PITCH, R_DP, R_DM, R_DM_CMD, R_DP_RATE, R_THETA_REF, R_PHI,
 R_E_THETA, R_E_ALPHA, R_E_PITCH, R_E_Q, R_V_CLF, R_INFEASIBLE, R_DM_LIMITED, R_DP_LIMITED, R_DP_POS_LIMITED,
 R_U_G, R_W_G, R_ALPHA_A, R_V_A) = range(N_COLUMNS)
BOOL_ROWS = tuple(list(TRAJECTORY_COLUMNS).index(name) for name in BOOL_COLUMNS)
"""Rows holding flags (1.0 / 0.0)."""


@njit(**KERNEL_OPTIONS)
def fill_columns(p0, seg_t, seg_P, t_out, Y, n, wind, M):
    """Write the trajectory columns of the first ``n`` samples into ``M`` (N_COLUMNS, >= n).

    Parameters
    ----------
    p0 : ndarray (N_PARAMS,)
        The run's parameter vector (its thrust entry follows the schedule per sample,
        right-continuous in t).
    seg_t, seg_P : ndarray (n_seg,)
        The thrust schedule [s], [N].
    t_out : ndarray (>= n,)
        Sample times [s].
    Y : ndarray (>= n, 6)
        Sampled states.
    n : int
        Samples to fill.
    wind : ndarray
        The wind table (empty: still air, where the air-relative values are the state's exactly).
    M : ndarray (N_COLUMNS, >= n)
        Output, rows in the order of :data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`.
    """
    p = p0.copy()
    rec = np.empty(N_CONTROL)
    still = wind.shape[0] == 0
    for k in range(n):
        t = t_out[k]
        y = Y[k]
        set_thrust(p, thrust_at(t, seg_t, seg_P))
        control_law(t, y, p, rec)
        v, theta, alpha, q = y[0], y[1], y[2], y[3]
        theta_r = p[THETA_M] * (1.0 + math.sin(p[OMEGA] * t))
        pitch = theta + alpha
        e_theta = theta - theta_r
        e_pitch = pitch - p[PITCH_REF]
        phi = rec[C_PHI]
        M[R_T, k] = t
        M[R_V, k] = v
        M[R_THETA, k] = theta
        M[R_ALPHA, k] = alpha
        M[R_Q, k] = q
        M[R_H, k] = y[4]
        M[R_PITCH, k] = pitch
        M[R_DP, k] = y[5]
        M[R_DM, k] = rec[C_DM]
        M[R_DM_CMD, k] = rec[C_DM_CMD]
        M[R_DP_RATE, k] = rec[C_DP_RATE]
        M[R_THETA_REF, k] = theta_r
        M[R_PHI, k] = phi
        M[R_E_THETA, k] = e_theta
        M[R_E_ALPHA, k] = alpha - phi
        M[R_E_PITCH, k] = e_pitch
        M[R_E_Q, k] = q - p[A4] * e_pitch
        M[R_V_CLF, k] = e_theta * e_theta + e_pitch * e_pitch
        M[R_INFEASIBLE, k] = rec[C_INFEASIBLE]
        M[R_DM_LIMITED, k] = rec[C_DM_LIMITED]
        M[R_DP_LIMITED, k] = rec[C_DP_LIMITED]
        M[R_DP_POS_LIMITED, k] = rec[C_DP_POS_LIMITED]
        if still:
            M[R_U_G, k] = 0.0
            M[R_W_G, k] = 0.0
            M[R_ALPHA_A, k] = alpha
            M[R_V_A, k] = v
        else:
            u_g, w_g = wind_at(t, wind)
            vx = v + u_g
            M[R_U_G, k] = u_g
            M[R_W_G, k] = w_g
            M[R_ALPHA_A, k] = alpha + math.atan2(w_g, vx)
            M[R_V_A, k] = math.sqrt(vx * vx + w_g * w_g)


def columns_of(M: np.ndarray, n: int, *, outputs: str = "all") -> dict:
    """The column dict of a run from the matrix :func:`fill_columns` wrote (rows are views).

    ``outputs="states"``: ``M`` is the matrix :func:`fill_states` wrote (time and the state).
    """
    names = STATE_COLUMNS if outputs == "states" else TRAJECTORY_COLUMNS
    out = {}
    for row, name in enumerate(names):
        out[name] = M[row, :n] != 0.0 if row in BOOL_ROWS and outputs != "states" else M[row, :n]
    return out


@njit(**KERNEL_OPTIONS)
def fill_states(t_out, Y, n, M):
    """Write time and the state of the first ``n`` samples into ``M`` (7, >= n), rows ``t, v, ..., dP``."""
    for k in range(n):
        M[0, k] = t_out[k]
        for i in range(Y.shape[1]):
            M[1 + i, k] = Y[k, i]
