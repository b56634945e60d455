"""The events of a case over time (thrust steps, the gust window, the first limit onset, the loss
of tracking and the departure of each run), drawn as markers, and the case page's thrust P(t) and
wind panels.

Everything is read from the case's inputs (``engine.schedule``, ``atmosphere.gust.*``,
``atmosphere.turbulence.*``) and its runs (``t_first_limit``, ``t_lost``, ``t_departed``); the
wind panels draw the stored wind columns ``u_g``, ``w_g`` and ``alpha_a`` of the trajectories.
Every marker line carries a gid ``marker:<kind>`` (``thrust step``, ``gust window``, ``first
limit``, ``lost``, ``departed``) so that what a page marks can be read from its figure.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import pandas as pd

from .format import MODEL_COLORS, MODEL_STYLES, fmt_num, hashable, is_number, note

__all__ = ["MARKER_STYLES", "CaseEvents", "case_events", "draw_markers", "thrust_panel", "wind_panel",
           "alpha_a_panel"]

_DEG = 180.0 / math.pi

MARKER_STYLES: dict[str, dict] = {
    "thrust step": {"color": "#6a1b9a", "ls": "--", "lw": 1.1},
    "gust window": {"color": "#00838f", "alpha": 0.12},
    "first limit": {"color": "#b22222", "ls": ":", "lw": 1.2},
    "lost": {"color": "#444444", "ls": "-.", "lw": 1.4},
    "departed": {"color": "#000000", "ls": "-", "lw": 2.0},
}
"""How each kind of marker is drawn: thrust steps and limit onsets as vertical lines, the gust
window as a shaded span."""


@dataclass(frozen=True)
class CaseEvents:
    """What happens in a case, over time.

    Attributes
    ----------
    schedule : tuple of (float, float)
        The thrust schedule ``(t [s], P [N])`` steps; one step for a constant thrust.
    gust : tuple of (float, float) or None
        The gust window ``(start, end)`` [s], None without a gust.
    turbulence : bool
        Whether the case has Dryden turbulence.
    first_limit : dict of str to float
        Model -> time a limit first acted [s] (models in which none did are left out).
    lost, departed : dict of str to float
        Model -> the run's ``t_lost`` / ``t_departed`` [s] (models that kept tracking / did not
        depart are left out).
    """

    schedule: tuple
    gust: tuple | None
    turbulence: bool
    first_limit: dict
    lost: dict = field(default_factory=dict)
    departed: dict = field(default_factory=dict)

    @property
    def scheduled(self) -> bool:
        """Whether the thrust changes during the run (more than one step)."""
        return len(self.schedule) > 1

    @property
    def windy(self) -> bool:
        return self.gust is not None or self.turbulence

    @property
    def steps(self) -> tuple:
        """The thrust steps after t = 0: ``(t [s], P before [N], P after [N])``."""
        return tuple((t, p0, p1) for (_, p0), (t, p1) in zip(self.schedule, self.schedule[1:]))


def _number(row: Mapping[str, Any], key: str, default: float = 0.0) -> float:
    value = hashable(row.get(key))
    return float(value) if is_number(value) else default


def _schedule(row: Mapping[str, Any]) -> tuple:
    value = hashable(row.get("engine.schedule"))
    try:
        steps = json.loads(value) if isinstance(value, str) else value
        out = tuple((float(t), float(p)) for t, p in steps)
    except (TypeError, ValueError):
        out = ()
    if out:
        return out
    thrust = hashable(row.get("engine.thrust"))
    return ((0.0, float(thrust)),) if is_number(thrust) else ()


def case_events(row: Mapping[str, Any], runs: pd.DataFrame) -> CaseEvents:
    """The events of one case from its input row (flat columns) and its rows of runs.parquet."""
    w_max, u_max = _number(row, "atmosphere.gust.w_max"), _number(row, "atmosphere.gust.u_max")
    duration, start = _number(row, "atmosphere.gust.duration"), _number(row, "atmosphere.gust.t_start")
    gust = (start, start + duration) if (w_max != 0.0 or u_max != 0.0) and duration > 0.0 else None
    intensity = hashable(row.get("atmosphere.turbulence.intensity"))
    turbulence = (isinstance(intensity, str) and intensity not in ("", "none")) or any(
        _number(row, f"atmosphere.turbulence.{k}") > 0.0 for k in ("sigma_u", "sigma_w"))
    times: dict[str, dict] = {}
    for column in ("t_first_limit", "t_lost", "t_departed"):
        times[column] = {}
        if column in runs:
            for model, t in zip(runs["model"].astype(object), runs[column]):
                t = hashable(t)
                if is_number(t) and math.isfinite(float(t)):
                    times[column][str(model)] = float(t)
    return CaseEvents(schedule=_schedule(row), gust=gust, turbulence=turbulence,
                      first_limit=times["t_first_limit"], lost=times["t_lost"], departed=times["t_departed"])


def draw_markers(ax, events: CaseEvents, *, labels: bool = False) -> None:
    """The events on a time axis: a line per thrust step and limit onset, the gust window shaded.

    With ``labels`` each marker is named in words at the top of the axes.
    """
    trans = ax.get_xaxis_transform()
    if events.gust is not None:
        span = ax.axvspan(*events.gust, lw=0, zorder=0, **MARKER_STYLES["gust window"])
        span.set_gid("marker:gust window")
        if labels:
            ax.text(events.gust[0], 0.98, " gust", transform=trans, va="top", ha="left", fontsize=9,
                    color=MARKER_STYLES["gust window"]["color"], in_layout=False)
    for t, p0, p1 in events.steps:
        line = ax.axvline(t, zorder=1, **MARKER_STYLES["thrust step"])
        line.set_gid("marker:thrust step")
        if labels:
            ax.text(t, 0.02, f" thrust step {fmt_num(p0 / 1e3, 3)}→{fmt_num(p1 / 1e3, 3)} kN", rotation=90,
                    transform=trans, va="bottom", ha="right", fontsize=9,
                    color=MARKER_STYLES["thrust step"]["color"], in_layout=False)
    onsets: dict[float, list[str]] = {}
    for model, t in events.first_limit.items():
        line = ax.axvline(t, zorder=1, **{**MARKER_STYLES["first limit"], "color": MODEL_COLORS.get(model, "k")})
        line.set_gid("marker:first limit")
        onsets.setdefault(round(t, 9), []).append(model)
    if labels:  # one label per time: S and F often reach a limit at the same output time
        for t, models in onsets.items():
            who = ", ".join(m[0].upper() for m in models)
            ax.text(t, 0.98, f" first limit ({who})", rotation=90, transform=trans, va="top", ha="left",
                    fontsize=9, color=MODEL_COLORS.get(models[0], "k") if len(models) == 1 else "0.3",
                    in_layout=False)
    for kind, when in (("lost", events.lost), ("departed", events.departed)):
        for model, t in when.items():
            line = ax.axvline(t, zorder=2, **{**MARKER_STYLES[kind], "color": MODEL_COLORS.get(model, "k")})
            line.set_gid(f"marker:{kind}")
            if labels:
                ax.text(t, 0.5, f" {model[0].upper()} {kind} at {fmt_num(t, 3)} s", rotation=90, transform=trans,
                        va="center", ha="right", fontsize=9, color=MODEL_COLORS.get(model, "k"), in_layout=False)


def thrust_panel(ax, events: CaseEvents, t_end: float) -> None:
    """P(t) of the schedule [kN], a step function held to ``t_end`` [s]."""
    t = [s for s, _ in events.schedule]
    p = [q / 1e3 for _, q in events.schedule]
    end = t_end if math.isfinite(t_end) else max(t) + 1.0
    ax.step(t + [end], p + p[-1:], where="post", color="k", lw=1.6, label="thrust P")
    ax.set_ylim(0.0, 1.12 * max(p))
    ax.set_ylabel("P [kN]")
    ax.set_title("thrust P(t) (the schedule)")


def wind_panel(ax, frames: Mapping[str, pd.DataFrame]) -> None:
    """The wind u_g (headwind) and w_g (up) [m/s] over time; the same for both models."""
    g = next((f for f in frames.values() if "u_g" in f and "w_g" in f), None)
    ax.set_title("wind: u_g (headwind), w_g (up)")
    ax.set_ylabel("wind [m/s]")
    if g is None:
        note(ax, "no wind columns stored")
        return
    t = g["t"].to_numpy(dtype=float)
    ax.plot(t, g["u_g"].to_numpy(dtype=float), color="#455a64", lw=1.5, label="u_g")
    ax.plot(t, g["w_g"].to_numpy(dtype=float), color="#00838f", lw=1.5, ls="--", label="w_g")
    ax.legend(loc="lower right", fontsize=9)


def alpha_a_panel(ax, frames: Mapping[str, pd.DataFrame]) -> None:
    """The aerodynamic angle of attack alpha_a of each model [deg]."""
    ax.set_title("aerodynamic α_a (with the wind)")
    ax.set_ylabel("α_a [deg]")
    drawn = False
    for model, g in frames.items():
        if "alpha_a" in g:
            ax.plot(g["t"].to_numpy(dtype=float), g["alpha_a"].to_numpy(dtype=float) * _DEG,
                    color=MODEL_COLORS.get(model, "k"), **MODEL_STYLES.get(model, {}))
            drawn = True
    if not drawn:
        note(ax, "no α_a stored")
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
