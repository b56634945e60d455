"""Loop-at-a-time stability margins of a frozen-time closed loop, on the state space.

One control, ``dm`` or ``dP_rate``, is broken at the plant's input with the other loop closed.
With the linearisation of :mod:`clfstudy.sim.linear` (``x' = A_plant x + B u``, ``u = K x``), the
loop seen at control ``l`` (the other control ``o``) is, in the negative-feedback convention,

    L(s) = -K_l (s I - A_o)^-1 B_l,    A_o = A_plant + B_o K_o,

so that closing it (``u_l = -(-K_l x)``) gives back ``A_cl = A_o + B_l K_l``.

The frequency response is computed on the state space (in modal form, or one linear solve per
frequency near a defective matrix; never a transfer function: the 6-state loop's numerator and denominator nearly cancel, and
python-control's ``margin``, which converts to a transfer function, finds a spurious phase
crossover at 0 rad/s on the nominal loop at dm).  The grid spans two decades beyond the
loop's poles (:data:`GRID_DECADES`, :data:`GRID_PER_DECADE`), is widened where a crossover sits
in its first or last interval or the trend of ``|L|`` at an edge predicts a crossover beyond
it (down to :data:`FROZEN_FREQUENCY_FLOOR` for a frozen-time loop), and every crossing is
refined by root finding (Newton's method on ``ln |L|`` or ``Im L`` with ``dL/dw`` from the same
state space, safeguarded by bisection in the grid's bracket, all crossings at once):

* gain crossovers ``|L(j w)| = 1``: the phase margin ``PM_i = 180 deg + arg L`` (wrapped to
  (-180, 180]) at each; ``phase_margin_deg`` is the smallest, ``crossover_rad_s`` its frequency,
  and ``delay_margin_s = min_i PM_i / w_i`` (``PM_i`` in [0, 360) deg, in radians);
* phase crossovers ``Im L(j w) = 0`` with ``Re L < 0``: ``GM_i = -20 log10 |L|``;
  ``gain_margin_upper_db`` is the smallest positive one (inf where none),
  ``gain_margin_lower_db`` the largest negative one (-inf where none);
* the balanced disk margin (skew 0) ``alpha = min_w 2 |1 + L| / |1 - L|`` = ``1 / max_w
  |(S - T) / 2|``, on the grid and refined on a fine grid around its minimum.

python-control evaluates the same figures on a state space (:func:`loop_system` gives the loop
as its ``StateSpace``; its ``stability_margins`` on the frequency data and ``disk_margins`` agree
with these, as the tests check), but at about 20 ms for a 400-point response on this machine,
against under 1 ms here for the whole set, it would cost a study more than the simulation:
the per-run figures evaluate 12 loops a run.

None of these figures checks that the closed loop is stable (the Nyquist criterion's count of
encirclements): along this manoeuvre it is not (the speed mode), and the margins look good all
the same.  That is what the eigenvalue criterion (:mod:`clfstudy.sim.linear`) is for.

python-control is imported only in this module (:func:`loop_system`).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..trajectory import STATE_NAMES, RunResult
from ._numba_cache import (
    KERNEL_OPTIONS,  # keys the kernel cache by code version; before any @njit
)
from .aircraft import CaseParams
from .linear import CONTROL_NAMES, Linearization, LinearizedRun, linearize, linearize_at

__all__ = [
    "FROZEN_FREQUENCY_FLOOR",
    "GRID_DECADES",
    "GRID_PER_DECADE",
    "LOOPS",
    "LoopMargins",
    "batch_margins",
    "loop_margins",
    "loop_margins_at",
    "loop_matrices",
    "loop_system",
    "run_margins",
    "ss_margins",
]

LOOPS = CONTROL_NAMES
"""The loops that can be broken: ``dm`` (stabilizer), ``dP_rate`` (nozzle rate)."""
GRID_DECADES = 2.0
"""Decades of the frequency grid below the slowest and above the fastest pole of the loop
(open and closed; poles below :data:`POLE_FLOOR` ignored)."""
GRID_PER_DECADE = 24
"""Points per decade of the frequency grid (log-spaced); crossings are refined by root finding."""
POLE_FLOOR = 1e-6
"""Poles slower than this [rad/s] do not set the grid's lower end (integrators, the altitude)."""
GRID_LIMITS = (1e-7, 1e6)
"""The widest grid [rad/s] of :func:`ss_margins`."""
FROZEN_FREQUENCY_FLOOR = 1e-3
"""The lowest frequency of the loops of a frozen-time linearisation [rad/s] (a period of 105
minutes, beyond any horizon here).  Below it the phase of these loops is set by the altitude's
near-zero pole, whose sign changes along the run (about +-5e-4 1/s): a phase crossover there
(found at 7e-6 rad/s, |L| = 1e6, on the nominal S loop at dP_rate at t = 23.7 s) says nothing
about a run of a minute.  Crossovers between it and the manoeuvre's own frequency (0.2 rad/s)
are slower than the reference moves; read them with that in mind."""
EXTEND_DECADES = 2.0
"""Decades added at an edge where a crossover may lie beyond it."""
MAX_EXTENSIONS = 4
"""Widenings of the grid at most."""
ROOT_XTOL = 1e-12
"""Relative tolerance of the refined crossover frequencies [-]."""
REFINE_ITERATIONS = 80
"""Iterations of the safeguarded Newton refinement at most (bisection alone needs about 40)."""
DISK_POINTS = 33
"""Points of the fine grid around the coarse grid's smallest disk margin (then a parabola's
vertex): the margin is stationary there, so its error is of the order of the square of the
fine step (3e-3 decade) before the parabola."""


@dataclass(frozen=True)
class LoopMargins:
    """Loop-at-a-time stability margins of one loop at one time.

    Attributes
    ----------
    loop : str
        The broken control: ``dm`` or ``dP_rate``.
    gain_margin_upper_db : float
        Gain increase that reaches -1 at a phase crossover [dB] (> 0; inf where none).
    gain_margin_lower_db : float
        Gain decrease that reaches -1 [dB] (< 0; -inf where none).
    phase_margin_deg : float
        The smallest phase margin over the gain crossovers [deg] (inf where ``|L|`` never
        crosses 1).
    crossover_rad_s : float
        Its gain-crossover frequency [rad/s] (NaN where none).
    delay_margin_s : float
        Min over the gain crossovers of ``PM_i / w_i`` [s] (inf where none).
    disk_margin : float
        Balanced disk margin alpha [-] (skew 0).
    gain_crossovers_rad_s, phase_crossovers_rad_s : tuple of float
        Every crossover found [rad/s].
    t : float
        The time [s] (NaN when given no time).
    valid : bool
        The linearisation was valid (no limit active, phi feasible); every figure is NaN when not.
    """

    loop: str
    gain_margin_upper_db: float
    gain_margin_lower_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    delay_margin_s: float
    disk_margin: float
    gain_crossovers_rad_s: tuple = ()
    phase_crossovers_rad_s: tuple = ()
    t: float = math.nan
    valid: bool = True

    @property
    def gain_margin_db(self) -> float:
        """The gain margin smaller in magnitude [dB] (sign kept: negative is a lower margin)."""
        up, low = self.gain_margin_upper_db, self.gain_margin_lower_db
        return up if abs(up) <= abs(low) else low

    def __repr__(self) -> str:
        return (f"<LoopMargins {self.loop}: PM {self.phase_margin_deg:.4g} deg at "
                f"{self.crossover_rad_s:.4g} rad/s, GM {self.gain_margin_upper_db:.4g} / "
                f"{self.gain_margin_lower_db:.4g} dB, delay {self.delay_margin_s:.4g} s, "
                f"disk {self.disk_margin:.4g}>")


def _invalid(loop: str, t: float = math.nan) -> LoopMargins:
    nan = math.nan
    return LoopMargins(loop=loop, gain_margin_upper_db=nan, gain_margin_lower_db=nan, phase_margin_deg=nan,
                       crossover_rad_s=nan, delay_margin_s=nan, disk_margin=nan, t=t, valid=False)


MODAL_CONDITION_MAX = 1e8
"""The largest condition number of the eigenvector matrix for which ``L`` is evaluated in modal
form (a sum of first-order terms, microseconds a frequency); beyond it, near a defective matrix,
one linear solve per frequency."""


class _Loop:
    # L(j w) = C (j w I - A)^-1 B + D of a SISO state space: in modal form, sum_i r_i / (j w -
    # lambda_i) + D, where the eigenvectors are well conditioned; else by linear solves
    def __init__(self, A, B, C, D, closed_poles=None):
        self.A = np.ascontiguousarray(A, dtype=float)
        self.B = np.ascontiguousarray(B, dtype=float).reshape(-1)
        self.C = np.ascontiguousarray(C, dtype=float).reshape(-1)
        self.D = float(D)
        self.eye = np.eye(self.A.shape[0])
        if closed_poles is None:
            A_closed = self.A - np.outer(self.B, self.C) / (1.0 + self.D) if self.D != -1.0 else self.A
            closed_poles = np.linalg.eigvals(A_closed)
        n = self.A.shape[0]
        self.poles, self.residues, self.ends = np.empty(n, complex), np.empty(n, complex), np.empty(2)
        cond = modal_form(self.A, self.B, self.C, np.ascontiguousarray(closed_poles, dtype=complex),
                          POLE_FLOOR, GRID_DECADES, np.array(GRID_LIMITS), self.poles, self.residues,
                          self.ends)
        self.modal = bool(cond < MODAL_CONDITION_MAX)

    def response(self, w):
        w = np.asarray(w, dtype=float)
        if self.modal:
            return (self.residues[None, :] / (1j * w[:, None] - self.poles[None, :])).sum(axis=1) + self.D
        M = 1j * w[:, None, None] * self.eye[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B[:, None], (len(w), len(self.B), 1)).astype(complex))
        return x[:, :, 0] @ self.C + self.D

    def slope(self, w):
        # dL/dw at the frequencies w: -j C (j w I - A)^-2 B
        w = np.asarray(w, dtype=float)
        if self.modal:
            return (-1j * self.residues[None, :] / (1j * w[:, None] - self.poles[None, :]) ** 2).sum(axis=1)
        M = 1j * w[:, None, None] * self.eye[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B[:, None], (len(w), len(self.B), 1)).astype(complex))
        x = np.linalg.solve(M, x)
        return -1j * (x[:, :, 0] @ self.C)


# ---- the modal path, compiled: a loop's every margin in one call (microseconds)

MAX_GRID = 512
"""Grid points at most of the compiled path (13 decades at :data:`GRID_PER_DECADE`)."""
MAX_CROSSINGS = 32
"""Crossovers of each kind reported at most."""


@njit(inline="always", **KERNEL_OPTIONS)
def _modal_value(poles, res, D, w):
    s = 1j * w
    L = D + 0j
    dL = 0j
    for i in range(poles.shape[0]):
        d = s - poles[i]
        q = res[i] / d
        L += q
        dL += -1j * q / d
    return L, dL


@njit(inline="always", **KERNEL_OPTIONS)
def _modal_L(poles, res, D, w):
    s = 1j * w
    L = D + 0j
    for i in range(poles.shape[0]):
        L += res[i] / (s - poles[i])
    return L


@njit(inline="always", **KERNEL_OPTIONS)
def _crossing_value(poles, res, D, w, gain):
    L, dL = _modal_value(poles, res, D, w)
    if gain:
        return math.log(max(abs(L), 1e-300)), (dL / L).real
    return L.imag, dL.imag


@njit(**KERNEL_OPTIONS)
def _refine_one(poles, res, D, a, b, gain, xtol, max_iter):
    # safeguarded Newton in the bracket [a, b] of a sign change
    side = _crossing_value(poles, res, D, a, gain)[0] > 0.0
    x = 0.5 * (a + b)
    for _ in range(max_iter):
        v, slope = _crossing_value(poles, res, D, x, gain)
        if v == 0.0:
            return x
        if (v > 0.0) == side:
            a = x
        else:
            b = x
        nx = x - v / slope if slope != 0.0 else math.nan
        if not (a < nx < b):
            nx = 0.5 * (a + b)
        if abs(nx - x) <= xtol * x or b - a <= xtol * x:
            return nx
        x = nx
    return x


@njit(inline="always", **KERNEL_OPTIONS)
def _alpha(L):
    below = abs(1.0 - L)
    return 2.0 * abs(1.0 + L) / below if below > 0.0 else math.inf


@njit(**KERNEL_OPTIONS)
def modal_form(A, B, C, closed_poles, pole_floor, decades, w_limits, poles, res, ends):
    """The modal form of ``C (sI - A)^-1 B``: writes ``poles`` and ``res`` (residues) and the grid's
    ends ``ends`` (``decades`` beyond the slowest and fastest of the loop's and the closed loop's
    poles, above ``pole_floor``, within ``w_limits``).  Returns the condition number of the
    eigenvector matrix (inf when not finite)."""
    Ac = A.astype(np.complex128)
    lam, V = np.linalg.eig(Ac)
    for i in range(lam.shape[0]):
        poles[i] = lam[i]
    slow, fast = math.inf, 0.0
    for group in (lam, closed_poles):
        for z in group:
            m = abs(z)
            if math.isfinite(m) and m > pole_floor:
                slow = min(slow, m)
                fast = max(fast, m)
    if not math.isfinite(slow):
        slow = fast = 1.0
    ends[0] = max(w_limits[0], slow * 10.0 ** -decades)
    ends[1] = min(w_limits[1], fast * 10.0 ** decades)
    for i in range(V.shape[0]):
        for j in range(V.shape[1]):
            if not (math.isfinite(V[i, j].real) and math.isfinite(V[i, j].imag)):
                return math.inf
    cond = np.linalg.cond(V)
    if not cond < 1e300:
        return math.inf
    right = np.linalg.solve(V, B.astype(np.complex128))
    left = C.astype(np.complex128) @ V
    for i in range(lam.shape[0]):
        res[i] = left[i] * right[i]
    return cond


@njit(**KERNEL_OPTIONS)
def modal_margins(poles, res, D, lo, hi, w_min, w_max, per_decade, extend, max_ext, xtol, max_iter,
                  disk_points, out, gain_w, phase_w):
    """Every margin of ``L(s) = sum_i res_i / (s - poles_i) + D`` (see the module docstring).

    Writes ``out`` = (PM [deg], its crossover [rad/s], delay margin [s], upper GM [dB], lower GM
    [dB], disk margin, number of gain crossovers, number of phase crossovers) and the crossover
    frequencies into ``gain_w``, ``phase_w`` (the first :data:`MAX_CROSSINGS`).
    """
    w = np.empty(MAX_GRID)
    mag = np.empty(MAX_GRID)
    im = np.empty(MAX_GRID)
    Lg = np.empty(MAX_GRID, dtype=np.complex128)
    n = 0
    for _ in range(max_ext + 1):
        decades = math.log10(hi / lo)
        n = min(max(int(math.ceil(per_decade * decades)), 2) + 1, MAX_GRID)  # noqa: RUF046 - numba's ceil
        ratio = 10.0 ** (decades / (n - 1))
        x = lo
        for k in range(n):
            w[k] = x
            x *= ratio
            L = _modal_L(poles, res, D, w[k])
            Lg[k] = L
            mag[k] = math.log10(max(abs(L), 1e-300))
            im[k] = L.imag
        edge_lo = (mag[0] * mag[1] < 0.0) or (im[0] * im[1] < 0.0)
        edge_hi = (mag[n - 2] * mag[n - 1] < 0.0) or (im[n - 2] * im[n - 1] < 0.0)
        slope_lo = (mag[1] - mag[0]) / (math.log10(w[1]) - math.log10(w[0]))
        slope_hi = (mag[n - 1] - mag[n - 2]) / (math.log10(w[n - 1]) - math.log10(w[n - 2]))
        trend_lo = abs(slope_lo) > 1e-3 and (mag[0] - slope_lo * extend) * mag[0] < 0.0
        trend_hi = abs(slope_hi) > 1e-3 and (mag[n - 1] + slope_hi * extend) * mag[n - 1] < 0.0
        widen_lo = lo > w_min and (edge_lo or trend_lo)
        widen_hi = hi < w_max and (edge_hi or trend_hi)
        if not (widen_lo or widen_hi) or n == MAX_GRID:
            break
        if widen_lo:
            lo = max(w_min, lo * 10.0 ** -extend)
        if widen_hi:
            hi = min(w_max, hi * 10.0 ** extend)
    pm, wc, delay = math.inf, math.nan, math.inf
    upper, lower = math.inf, -math.inf
    n_gain = 0
    n_phase = 0
    best = math.inf
    k_best = 0
    for k in range(n):
        a = _alpha(Lg[k])
        if a < best:
            best, k_best = a, k
        if k == n - 1:
            break
        if mag[k] * mag[k + 1] < 0.0:
            x = _refine_one(poles, res, D, w[k], w[k + 1], True, xtol, max_iter)
            Lx = _modal_L(poles, res, D, x)
            p = math.degrees(math.atan2(Lx.imag, Lx.real)) + 180.0  # (0, 360]
            if p > 180.0:
                p -= 360.0  # (-180, 180]
            if p < pm:
                pm, wc = p, x
            d = math.radians(p if p >= 0.0 else p + 360.0) / x
            delay = min(delay, d)
            if n_gain < gain_w.shape[0]:
                gain_w[n_gain] = x
            n_gain += 1
        if im[k] * im[k + 1] < 0.0:
            x = _refine_one(poles, res, D, w[k], w[k + 1], False, xtol, max_iter)
            Lx = _modal_L(poles, res, D, x)
            if Lx.real < 0.0:
                gm = -20.0 * math.log10(abs(Lx))
                if gm > 0.0:
                    upper = min(upper, gm)
                elif gm < 0.0:
                    lower = max(lower, gm)
                if n_phase < phase_w.shape[0]:
                    phase_w[n_phase] = x
                n_phase += 1
    # the disk margin: a fine grid between the coarse minimum's neighbours, then a parabola
    u_lo = math.log10(w[max(k_best - 1, 0)])
    u_hi = math.log10(w[min(k_best + 1, n - 1)])
    if u_hi > u_lo:
        du = (u_hi - u_lo) / (disk_points - 1)
        fine_best, j_best = math.inf, 0
        prev1 = math.inf
        a_m, a_0, a_p = math.inf, math.inf, math.inf
        for j in range(disk_points):
            a = _alpha(_modal_L(poles, res, D, 10.0 ** (u_lo + du * j)))
            if a < fine_best:
                fine_best, j_best = a, j
                a_m, a_0 = prev1, a
                a_p = math.inf
            elif j == j_best + 1:
                a_p = a
            prev1 = a
        best = min(best, fine_best)
        curvature = a_m - 2.0 * a_0 + a_p
        if 0 < j_best < disk_points - 1 and curvature > 0.0 and math.isfinite(curvature):
            vertex = u_lo + du * j_best + 0.5 * du * (a_m - a_p) / curvature
            best = min(best, _alpha(_modal_L(poles, res, D, 10.0 ** vertex)))
    out[0], out[1], out[2], out[3], out[4], out[5] = pm, wc, delay, upper, lower, best
    out[6], out[7] = n_gain, n_phase


@njit(**KERNEL_OPTIONS)
def margins_kernel(A_plant, B, K, closed, valid, w_min, settings, out, gain_w, phase_w):
    """Both loops' margins at each of n linearisations, in one call.

    ``A_plant`` (n, 6, 6), ``B`` (n, 6, 2), ``K`` (n, 2, 6), ``closed`` (n, 6) the eigenvalues of
    ``A_cl``, ``valid`` (n,); ``settings`` = (pole floor, grid decades, lowest and highest grid
    frequency, points per decade, extension decades, extensions, root tolerance, iterations, disk
    points, largest modal condition number).  Writes ``out`` (n, 2, 9): :func:`modal_margins`'
    eight figures and 1.0 where the modal form was used (0.0: not computed here; the caller
    takes the linear-solve path), and the crossovers ``gain_w``, ``phase_w`` (n, 2, MAX_CROSSINGS).
    """
    m = A_plant.shape[1]
    poles = np.empty(m, dtype=np.complex128)
    res = np.empty(m, dtype=np.complex128)
    ends = np.empty(2)
    limits = np.array([settings[2], settings[3]])
    A_o = np.empty((m, m))
    b = np.empty(m)
    c = np.empty(m)
    for k in range(A_plant.shape[0]):
        for loop in range(2):
            out[k, loop, 8] = 0.0
            if not valid[k]:
                continue
            other = 1 - loop
            for i in range(m):
                b[i] = B[k, i, loop]
                c[i] = -K[k, loop, i]
                for j in range(m):
                    A_o[i, j] = A_plant[k, i, j] + B[k, i, other] * K[k, other, j]
            cond = modal_form(A_o, b, c, closed[k], settings[0], settings[1], limits, poles, res, ends)
            if not cond < settings[10]:
                continue
            modal_margins(poles, res, 0.0, max(ends[0], w_min), max(ends[1], 10.0 * w_min), w_min,
                          settings[3], settings[4], settings[5], int(settings[6]), settings[7],
                          int(settings[8]), int(settings[9]), out[k, loop], gain_w[k, loop], phase_w[k, loop])
            out[k, loop, 8] = 1.0


def _grid(lo: float, hi: float) -> np.ndarray:
    n = max(math.ceil(GRID_PER_DECADE * math.log10(hi / lo)), 2) + 1
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _sign_changes(f: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)


def _edge_trend(logmag: np.ndarray, logw: np.ndarray, at_low: bool) -> bool:
    # whether the log-log trend of |L| at an edge reaches |L| = 1 within EXTEND_DECADES beyond it
    if at_low:
        slope = (logmag[1] - logmag[0]) / (logw[1] - logw[0])
        ahead = logmag[0] - slope * EXTEND_DECADES
        return np.sign(ahead) != np.sign(logmag[0]) and abs(slope) > 1e-3
    slope = (logmag[-1] - logmag[-2]) / (logw[-1] - logw[-2])
    ahead = logmag[-1] + slope * EXTEND_DECADES
    return np.sign(ahead) != np.sign(logmag[-1]) and abs(slope) > 1e-3


def _crossings(loop: _Loop, lo: float, hi: float, w_min: float):
    # the grid, its response and the brackets of |L| = 1 and Im L = 0, widened until no bracket
    # sits in an edge interval and no edge trend predicts a gain crossover beyond the grid
    for _ in range(MAX_EXTENSIONS + 1):
        w = _grid(lo, hi)
        Lw = loop.response(w)
        logmag = np.log10(np.maximum(np.abs(Lw), 1e-300))
        gains = _sign_changes(logmag)
        phases = _sign_changes(Lw.imag)
        edges = np.concatenate([gains, phases])
        widen_lo = lo > w_min and ((edges == 0).any()
                                            or _edge_trend(logmag, np.log10(w), at_low=True))
        widen_hi = hi < GRID_LIMITS[1] and ((edges == len(w) - 2).any()
                                            or _edge_trend(logmag, np.log10(w), at_low=False))
        if not (widen_lo or widen_hi):
            break
        if widen_lo:
            lo = max(w_min, lo * 10.0 ** -EXTEND_DECADES)
        if widen_hi:
            hi = min(GRID_LIMITS[1], hi * 10.0 ** EXTEND_DECADES)
    return w, Lw, gains, phases


def ss_margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float = 0.0, *,
               loop: str = "L", t: float = math.nan, w_min: float = GRID_LIMITS[0],
               closed_poles: np.ndarray | None = None) -> LoopMargins:
    """Stability margins of the SISO loop ``L(s) = C (sI - A)^-1 B + D`` (negative feedback).

    Parameters
    ----------
    A : ndarray (n, n)
    B : ndarray (n,) or (n, 1)
    C : ndarray (n,) or (1, n)
    D : float
    loop : str
        A name for the result.
    t : float
        The time it belongs to [s], for the result.
    w_min : float
        The lowest frequency considered [rad/s] (default :data:`GRID_LIMITS`' lower end).
    closed_poles : ndarray, optional
        The eigenvalues of the closed loop ``A - B C / (1 + D)``, when known (they bound the
        grid with the loop's own poles); default computed here.

    Returns
    -------
    LoopMargins
        See the module docstring for the definitions.

    Examples
    --------
    >>> import numpy as np
from numba import njit
    >>> from clfstudy.sim.margins import ss_margins
    >>> m = ss_margins(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, 1.0]), np.array([4.0, 5.0]))
    >>> round(m.phase_margin_deg, 1), round(m.crossover_rad_s, 2), round(m.delay_margin_s, 3)
    (81.0, 5.06, 0.279)
    """
    sys = _Loop(A, B, C, D, closed_poles)
    lo, hi = float(sys.ends[0]), float(sys.ends[1])
    if sys.modal:
        out, gain_w, phase_w = np.empty(8), np.empty(MAX_CROSSINGS), np.empty(MAX_CROSSINGS)
        modal_margins(sys.poles, sys.residues, sys.D, max(lo, w_min),
                      max(hi, 10.0 * w_min), w_min, GRID_LIMITS[1], float(GRID_PER_DECADE),
                      EXTEND_DECADES, MAX_EXTENSIONS, ROOT_XTOL, REFINE_ITERATIONS, DISK_POINTS, out,
                      gain_w, phase_w)
        n_gain, n_phase = min(int(out[6]), MAX_CROSSINGS), min(int(out[7]), MAX_CROSSINGS)
        return LoopMargins(loop=loop, gain_margin_upper_db=float(out[3]), gain_margin_lower_db=float(out[4]),
                           phase_margin_deg=float(out[0]), crossover_rad_s=float(out[1]),
                           delay_margin_s=float(out[2]), disk_margin=float(out[5]),
                           gain_crossovers_rad_s=tuple(gain_w[:n_gain].tolist()),
                           phase_crossovers_rad_s=tuple(phase_w[:n_phase].tolist()), t=t, valid=True)
    w, Lw, gains, phases = _crossings(sys, max(lo, w_min), max(hi, 10.0 * w_min), w_min)

    wg = _refine(sys, w[gains], w[gains + 1], gain=True)
    Lg = sys.response(wg)
    pms = (np.degrees(np.angle(Lg)) + 360.0) % 360.0 - 180.0  # (-180, 180]
    pms[pms == -180.0] = 180.0
    if len(wg):
        k = int(np.argmin(pms))
        pm, wc = float(pms[k]), float(wg[k])
        delay = float(np.min(np.radians(pms % 360.0) / wg))
    else:
        pm, wc, delay = math.inf, math.nan, math.inf
    wp = _refine(sys, w[phases], w[phases + 1], gain=False)
    upper, lower, crossings = math.inf, -math.inf, []
    for x, value in zip(wp.tolist(), sys.response(wp).tolist()):
        if value.real >= 0.0:
            continue
        crossings.append(x)
        gm = -20.0 * math.log10(abs(value))
        if gm > 0.0:
            upper = min(upper, gm)
        elif gm < 0.0:
            lower = max(lower, gm)
    disk = _disk_margin(sys, w, Lw)
    return LoopMargins(loop=loop, gain_margin_upper_db=upper, gain_margin_lower_db=lower,
                       phase_margin_deg=pm, crossover_rad_s=wc, delay_margin_s=delay, disk_margin=disk,
                       gain_crossovers_rad_s=tuple(float(x) for x in wg),
                       phase_crossovers_rad_s=tuple(float(x) for x in crossings), t=t, valid=True)


def _refine(sys: _Loop, lo: np.ndarray, hi: np.ndarray, *, gain: bool) -> np.ndarray:
    """The crossings in the brackets ``[lo, hi]``, all at once: ``|L| = 1`` (``gain``) or
    ``Im L = 0``, by Newton's method on ``ln |L|`` or ``Im L`` (their slopes from ``dL/dw``),
    safeguarded by bisection inside each bracket, to a relative :data:`ROOT_XTOL`."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    if not len(lo):
        return lo

    def g(x):
        L = sys.response(x)
        dL = sys.slope(x)
        if gain:
            return np.log(np.maximum(np.abs(L), 1e-300)), (dL / L).real
        return L.imag, dL.imag

    g_lo = np.sign(g(lo)[0])
    x = 0.5 * (lo + hi)
    for _ in range(REFINE_ITERATIONS):
        value, slope = g(x)
        same = np.sign(value) == g_lo
        lo, hi = np.where(same, x, lo), np.where(same, hi, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = x - value / slope
        inside = np.isfinite(newton) & (newton > lo) & (newton < hi)
        new = np.where(inside, newton, 0.5 * (lo + hi))
        done = (np.abs(new - x) <= ROOT_XTOL * x) | (hi - lo <= ROOT_XTOL * x) | (value == 0.0)
        x = np.where(value == 0.0, x, new)
        if done.all():
            break
    return x


def _disk_alpha(L: np.ndarray) -> np.ndarray:
    # balanced disk margin at each frequency: 1 / |(S - T) / 2| = 2 |1 + L| / |1 - L|
    with np.errstate(divide="ignore"):
        return 2.0 * np.abs(1.0 + L) / np.abs(1.0 - L)


def _disk_margin(sys: _Loop, w: np.ndarray, Lw: np.ndarray) -> float:
    # the grid's minimum, then a fine grid between its neighbours and a parabola through the
    # three best points of that (in log w; the minimum is stationary there)
    alpha = _disk_alpha(Lw)
    k = int(np.argmin(alpha))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    if hi <= lo:
        return float(alpha[k])
    u = np.linspace(math.log10(lo), math.log10(hi), DISK_POINTS)
    fine = _disk_alpha(sys.response(10.0 ** u))
    j = int(np.clip(np.argmin(fine), 1, len(u) - 2))
    a, b, c = fine[j - 1], fine[j], fine[j + 1]
    best = float(min(alpha[k], fine.min()))
    curvature = a - 2.0 * b + c
    if curvature > 0.0 and np.isfinite(curvature):
        vertex = u[j] + 0.5 * (u[1] - u[0]) * (a - c) / curvature
        best = min(best, float(_disk_alpha(sys.response(np.array([10.0 ** vertex])))[0]))
    return best


def loop_matrices(lin: Linearization, loop: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A_o, B_l, C_l)`` of the loop broken at control ``loop``: ``L(s) = C_l (sI - A_o)^-1 B_l``.

    Parameters
    ----------
    lin : Linearization
        A linearisation (:func:`clfstudy.linearize`).
    loop : {"dm", "dP_rate"}

    Returns
    -------
    A_o : ndarray (6, 6)
        ``A_plant + B_o K_o`` (the other loop closed).
    B_l : ndarray (6,)
        The broken control's column of ``B``.
    C_l : ndarray (6,)
        ``-K_l`` (negative-feedback convention).
    """
    if loop not in LOOPS:
        raise ValueError(f"loop: unknown loop {loop!r}; expected one of {', '.join(LOOPS)}")
    c = LOOPS.index(loop)
    o = 1 - c
    A_o = lin.A_plant + np.outer(lin.B[:, o], lin.K[o])
    return A_o, lin.B[:, c].copy(), -lin.K[c].copy()


def loop_margins_at(lin: Linearization, loop: str, *, closed_poles: np.ndarray | None = None) -> LoopMargins:
    """The margins of one loop of a linearisation (no simulation).

    Parameters
    ----------
    lin : Linearization
    loop : {"dm", "dP_rate"}
    closed_poles : ndarray, optional
        The eigenvalues of ``lin.A`` when already computed (they bound the frequency grid).

    Returns
    -------
    LoopMargins
        Every figure NaN where ``lin`` is not valid.
    """
    A_o, B_l, C_l = loop_matrices(lin, loop)
    if not lin.valid:
        return _invalid(loop, lin.t)
    return ss_margins(A_o, B_l, C_l, loop=loop, t=lin.t, w_min=FROZEN_FREQUENCY_FLOOR,
                      closed_poles=lin.eigenvalues if closed_poles is None else closed_poles)


def loop_system(lin: Linearization, loop: str):
    """The loop ``L(s)`` broken at ``loop`` as a python-control ``StateSpace`` (for further analysis).

    Parameters
    ----------
    lin : Linearization
    loop : {"dm", "dP_rate"}

    Returns
    -------
    control.StateSpace
        Inputs ``loop``, outputs ``-K_l x``, states :data:`clfstudy.trajectory.STATE_NAMES`.
    """
    import control  # the optional analysis package, imported here only

    A_o, B_l, C_l = loop_matrices(lin, loop)
    return control.ss(A_o, B_l[:, None], C_l[None, :], 0.0, inputs=[loop], outputs=[f"-K_{loop} x"],
                      states=list(STATE_NAMES))


def loop_margins(params: CaseParams, model: str, t: float, loop: str) -> LoopMargins:
    """The margins of one loop of a simulated closed loop at time ``t`` (see :func:`clfstudy.loop_margins`).

    Parameters
    ----------
    params : CaseParams
    model : {"simplified", "full"}
    t : float
        Time [s] in ``[0, t_end]``.
    loop : {"dm", "dP_rate"}

    Returns
    -------
    LoopMargins
    """
    if loop not in LOOPS:
        raise ValueError(f"loop: unknown loop {loop!r}; expected one of {', '.join(LOOPS)}")
    return loop_margins_at(linearize(params, model, t), loop)


def batch_margins(lin: LinearizedRun, positions: Sequence[int] | np.ndarray,
                  closed_poles: np.ndarray | None = None) -> dict[str, list[LoopMargins]]:
    """Both loops' margins at the given positions of a run's linearisations, in one compiled call.

    Parameters
    ----------
    lin : LinearizedRun
    positions : sequence of int
        Positions among ``lin``'s times.
    closed_poles : ndarray (len(lin), 6), optional
        The eigenvalues of ``lin.A`` when already computed.

    Returns
    -------
    dict of str to list of LoopMargins
        ``{"dm": [...], "dP_rate": [...]}``, one per position (NaN figures where not valid).
    """
    positions = np.asarray(positions, dtype=int).reshape(-1)
    eig = lin.eigenvalues() if closed_poles is None else closed_poles
    n = len(positions)
    out = np.zeros((n, 2, 9))
    gain_w = np.zeros((n, 2, MAX_CROSSINGS))
    phase_w = np.zeros((n, 2, MAX_CROSSINGS))
    valid = np.ascontiguousarray(lin.valid[positions])
    settings = np.array([POLE_FLOOR, GRID_DECADES, GRID_LIMITS[0], GRID_LIMITS[1], GRID_PER_DECADE,
                         EXTEND_DECADES, MAX_EXTENSIONS, ROOT_XTOL, REFINE_ITERATIONS, DISK_POINTS,
                         MODAL_CONDITION_MAX], dtype=float)
    if n:
        margins_kernel(np.ascontiguousarray(lin.A_plant[positions]), np.ascontiguousarray(lin.B[positions]),
                       np.ascontiguousarray(lin.K[positions]),
                       np.ascontiguousarray(np.nan_to_num(eig[positions]), dtype=complex), valid,
                       FROZEN_FREQUENCY_FLOOR, settings, out, gain_w, phase_w)
    found: dict[str, list[LoopMargins]] = {loop: [] for loop in LOOPS}
    for row, k in enumerate(positions.tolist()):
        for c, loop in enumerate(LOOPS):
            if not valid[row]:
                found[loop].append(_invalid(loop, float(lin.t[k])))
            elif out[row, c, 8] == 0.0:  # near a defective matrix: the linear-solve path
                found[loop].append(loop_margins_at(lin[k], loop, closed_poles=eig[k]))
            else:
                f = out[row, c]
                ng, nph = min(int(f[6]), MAX_CROSSINGS), min(int(f[7]), MAX_CROSSINGS)
                found[loop].append(LoopMargins(
                    loop=loop, gain_margin_upper_db=float(f[3]), gain_margin_lower_db=float(f[4]),
                    phase_margin_deg=float(f[0]), crossover_rad_s=float(f[1]), delay_margin_s=float(f[2]),
                    disk_margin=float(f[5]), gain_crossovers_rad_s=tuple(gain_w[row, c, :ng].tolist()),
                    phase_crossovers_rad_s=tuple(phase_w[row, c, :nph].tolist()), t=float(lin.t[k]),
                    valid=True))
    return found


def run_margins(params: CaseParams, run: RunResult, index: Sequence[int] | np.ndarray, *,
                wind: np.ndarray | None = None, lin: LinearizedRun | None = None) -> dict[str, list[LoopMargins]]:
    """Both loops' margins of a run at its own output samples ``index`` (no simulation).

    Parameters
    ----------
    params : CaseParams
    run : RunResult
    index : sequence of int
        Output samples (time ``k dt_out``); samples past the run's end are not valid.
    wind : ndarray, optional
        The case's wind table (default: built from ``params``).
    lin : LinearizedRun, optional
        The run's linearisation at exactly these samples, when already computed.

    Returns
    -------
    dict of str to list of LoopMargins
        ``{"dm": [...], "dP_rate": [...]}``, one per sample.
    """
    index = np.asarray(index, dtype=int).reshape(-1)
    if lin is None:
        k = np.minimum(index, max(len(run) - 1, 0))
        states = (np.column_stack([run[name][k] for name in STATE_NAMES]) if len(run)
                  else np.full((len(index), len(STATE_NAMES)), np.nan))
        states[index >= len(run)] = np.nan
        lin = linearize_at(params, run.model, index * params.dt_out, states, wind=wind)
    return batch_margins(lin, np.arange(len(index)))
