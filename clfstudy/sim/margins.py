"""Loop-at-a-time stability margins of a frozen-time closed loop, on the state space.

One control, ``dm`` or ``dP_rate``, is broken at the plant's input with the other loop closed.
With the linearisation of :mod:`clfstudy.sim.linear` (``x' = A_plant x + B u``, ``u = K x``), the
loop seen at control ``l`` (the other control ``o``) is, in the negative-feedback convention,

    L(s) = -K_l (s I - A_o)^-1 B_l,    A_o = A_plant + B_o K_o,

so that closing it (``u_l = -(-K_l x)``) gives back ``A_cl = A_o + B_l K_l``.

The frequency response is computed on the state space (one linear solve per frequency, never
a transfer function: the 6-state loop's numerator and denominator nearly cancel, and
python-control's ``margin``, which converts to a transfer function, finds a spurious phase
crossover at 0 rad/s on the nominal loop at dm).  The grid spans two decades beyond the
loop's poles (:data:`GRID_DECADES`, :data:`GRID_PER_DECADE`), is widened where a crossover sits
in its first or last interval or the trend of ``|L|`` at an edge predicts a crossover beyond
it (down to :data:`FROZEN_FREQUENCY_FLOOR` for a frozen-time loop), and every crossing is
refined by root finding (``scipy.optimize.brentq``):

* gain crossovers ``|L(j w)| = 1``: the phase margin ``PM_i = 180 deg + arg L`` (wrapped to
  (-180, 180]) at each; ``phase_margin_deg`` is the smallest, ``crossover_rad_s`` its frequency,
  and ``delay_margin_s = min_i PM_i / w_i`` (``PM_i`` in [0, 360) deg, in radians);
* phase crossovers ``Im L(j w) = 0`` with ``Re L < 0``: ``GM_i = -20 log10 |L|``;
  ``gain_margin_upper_db`` is the smallest positive one (inf where none),
  ``gain_margin_lower_db`` the largest negative one (-inf where none);
* the balanced disk margin (skew 0) ``alpha = min_w 2 |1 + L| / |1 - L|`` = ``1 / max_w
  |(S - T) / 2|``, on the grid and refined by a bounded scalar minimisation.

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
from scipy.optimize import brentq, minimize_scalar

from .aircraft import CaseParams
from .linear import CONTROL_NAMES, Linearization, LinearizedRun, linearize, linearize_at
from ..trajectory import STATE_NAMES, RunResult

__all__ = [
    "GRID_DECADES",
    "GRID_PER_DECADE",
    "LOOPS",
    "LoopMargins",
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


class _Loop:
    # L(j w) = C (j w I - A)^-1 B + D of a SISO state space, evaluated by linear solves
    def __init__(self, A, B, C, D):
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float).reshape(-1)
        self.C = np.asarray(C, dtype=float).reshape(-1)
        self.D = float(D)
        self.eye = np.eye(self.A.shape[0])

    def response(self, w):
        w = np.asarray(w, dtype=float)
        M = 1j * w[:, None, None] * self.eye[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B[:, None], (len(w), len(self.B), 1)).astype(complex))
        return x[:, :, 0] @ self.C + self.D

    def at(self, w):
        return complex(self.C @ np.linalg.solve(1j * w * self.eye - self.A, self.B.astype(complex)) + self.D)


def _grid_ends(A: np.ndarray, A_closed: np.ndarray) -> tuple[float, float]:
    mags = np.abs(np.concatenate([np.linalg.eigvals(A), np.linalg.eigvals(A_closed)]))
    mags = mags[np.isfinite(mags) & (mags > POLE_FLOOR)]
    slow = float(mags.min()) if len(mags) else 1.0
    fast = float(mags.max()) if len(mags) else 1.0
    lo = max(GRID_LIMITS[0], slow * 10.0 ** -GRID_DECADES)
    hi = min(GRID_LIMITS[1], fast * 10.0 ** GRID_DECADES)
    return lo, hi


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
               loop: str = "L", t: float = math.nan, w_min: float = GRID_LIMITS[0]) -> LoopMargins:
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

    Returns
    -------
    LoopMargins
        See the module docstring for the definitions.

    Examples
    --------
    >>> import numpy as np
    >>> from clfstudy.sim.margins import ss_margins
    >>> m = ss_margins(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, 1.0]), np.array([4.0, 5.0]))
    >>> round(m.phase_margin_deg, 1), round(m.crossover_rad_s, 2), round(m.delay_margin_s, 3)
    (81.0, 5.06, 0.279)
    """
    sys = _Loop(A, B, C, D)
    A_closed = sys.A - np.outer(sys.B, sys.C) / (1.0 + sys.D) if sys.D != -1.0 else sys.A
    lo, hi = _grid_ends(sys.A, A_closed)
    w, Lw, gains, phases = _crossings(sys, max(lo, w_min), max(hi, 10.0 * w_min), w_min)

    def logmag(x):
        return math.log10(max(abs(sys.at(x)), 1e-300))

    def imag(x):
        return sys.at(x).imag

    wg = [brentq(logmag, w[i], w[i + 1], xtol=1e-300, rtol=ROOT_XTOL) for i in gains]
    pms = [(math.degrees(np.angle(sys.at(x))) + 360.0) % 360.0 - 180.0 for x in wg]  # (-180, 180]
    pms = [180.0 if p == -180.0 else p for p in pms]
    if wg:
        k = int(np.argmin(pms))
        pm, wc = float(pms[k]), float(wg[k])
        delay = min(math.radians(p % 360.0) / x for p, x in zip(pms, wg))
    else:
        pm, wc, delay = math.inf, math.nan, math.inf
    wp = [brentq(imag, w[i], w[i + 1], xtol=1e-300, rtol=ROOT_XTOL) for i in phases]
    upper, lower, crossings = math.inf, -math.inf, []
    for x in wp:
        value = sys.at(x)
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


def _disk_alpha(L: np.ndarray | complex) -> np.ndarray | float:
    # balanced disk margin at each frequency: 1 / |(S - T) / 2| = 2 |1 + L| / |1 - L|
    with np.errstate(divide="ignore"):
        return 2.0 * np.abs(1.0 + L) / np.abs(1.0 - L)


def _disk_margin(sys: _Loop, w: np.ndarray, Lw: np.ndarray) -> float:
    alpha = _disk_alpha(Lw)
    k = int(np.argmin(alpha))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    if hi <= lo:
        return float(alpha[k])
    best = minimize_scalar(lambda u: float(_disk_alpha(sys.at(10.0 ** u))),
                           bounds=(math.log10(lo), math.log10(hi)), method="bounded",
                           options={"xatol": 1e-10})
    return float(min(alpha[k], best.fun))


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


def loop_margins_at(lin: Linearization, loop: str) -> LoopMargins:
    """The margins of one loop of a linearisation (no simulation).

    Parameters
    ----------
    lin : Linearization
    loop : {"dm", "dP_rate"}

    Returns
    -------
    LoopMargins
        Every figure NaN where ``lin`` is not valid.
    """
    A_o, B_l, C_l = loop_matrices(lin, loop)
    if not lin.valid:
        return _invalid(loop, lin.t)
    return ss_margins(A_o, B_l, C_l, loop=loop, t=lin.t, w_min=FROZEN_FREQUENCY_FLOOR)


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
    return {loop: [loop_margins_at(lin[i], loop) for i in range(len(index))] for loop in LOOPS}
