"""The Dormand-Prince 5(4) method (the ``dp5`` method): its tableau, one step and its dense output.

The coefficients of Dormand & Prince (1980) and the quartic continuous extension of Shampine
(1986), as scipy's ``RK45`` (``RK45.P``); the error is the 4th-order estimate in the RMS norm of
``err / (atol + rtol max(|y|, |y_new|))``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._numba_cache import KERNEL_OPTIONS
from .control import closed_loop_rhs, closed_loop_rhs_wind

DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
])
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
DP_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])
ERROR_EXPONENT = -1.0 / 5.0
"""DP5's step-size exponent, -1 / (error estimator order + 1)."""


@njit(**KERNEL_OPTIONS)
def rms_scaled(x, scale):
    """The RMS norm of ``x / scale``."""
    s = 0.0
    for i in range(x.shape[0]):
        r = x[i] / scale[i]
        s += r * r
    return math.sqrt(s / x.shape[0])


@njit(**KERNEL_OPTIONS)
def dp5_dense(y_old, K, h, x, out):
    """The quartic continuous extension of the step ``(y_old, K, h)`` at the step fraction ``x``:
    ``y_old + h K^T P [x, x^2, x^3, x^4]``."""
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    for i in range(y_old.shape[0]):
        acc = 0.0
        for s in range(7):
            ks = K[s, i]
            if ks != 0.0:
                acc += ks * (DP_P[s, 0] * x + DP_P[s, 1] * x2 + DP_P[s, 2] * x3 + DP_P[s, 3] * x4)
        out[i] = y_old[i] + h * acc


@njit(inline="always", **KERNEL_OPTIONS)
def dp5_step(t, y, f, h, t_new, p, wind, rtol, atol, K, y_stage, y_new, f_new, tmp, work,
                 err_vec, scale):
    """One Dormand-Prince 5(4) step of size ``h`` from ``(t, y)`` with ``f = rhs(t, y)``.

    Fills the stages ``K`` (row 6 is ``f_new = rhs(t_new, y_new)``, first same as last),
    the 5th-order solution ``y_new`` and returns the scaled RMS error estimate (accept
    when < 1).  Six right-hand-side evaluations; ``t_new`` [s] is the end of the step
    (passed in so that the last step of a segment ends exactly on its end time).
    """
    n = y.shape[0]
    for i in range(n):
        K[0, i] = f[i]
    for s in range(1, 6):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += DP_A[s, j] * K[j, i]
            y_stage[i] = y[i] + h * acc
        if wind is None:
            closed_loop_rhs(t + DP_C[s] * h, y_stage, p, tmp, work)
        else:
            closed_loop_rhs_wind(t + DP_C[s] * h, y_stage, p, wind, tmp, work)
        for i in range(n):
            K[s, i] = tmp[i]
    for i in range(n):
        acc = 0.0
        for j in range(6):
            acc += DP_B[j] * K[j, i]
        y_new[i] = y[i] + h * acc
    if wind is None:
        closed_loop_rhs(t_new, y_new, p, f_new, work)
    else:
        closed_loop_rhs_wind(t_new, y_new, p, wind, f_new, work)
    for i in range(n):
        K[6, i] = f_new[i]
        acc = 0.0
        for j in range(7):
            acc += DP_E[j] * K[j, i]
        err_vec[i] = h * acc
        scale[i] = atol + max(abs(y[i]), abs(y_new[i])) * rtol
    return rms_scaled(err_vec, scale)
