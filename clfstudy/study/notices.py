"""Warnings of a valid study: inputs that do nothing (a step or gust after t_end, seeds without turbulence,
a thrust step that looks like a fraction) or that cannot work (a reference beyond the departure limit)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from clfstudy.sim.wind import turbulence_settings

from .failure import FAILURE_LEAVES
from .messages import Context

__all__ = ["Notices", "failure_values", "FRACTION_LIKE_THRUST"]

FRACTION_LIKE_THRUST = 0.01
"""A schedule step to less than this fraction of the initial thrust is taken for a fraction
written as a thrust (``0.75`` meant as 75 %) and warned about."""
_SEED = "atmosphere.turbulence.seed"
REFERENCE_SAMPLES = 2001
"""Evenly spaced times over the horizon at which the reference's angle of attack is compared with
the departure limit (plus the extremes of the sine that fall inside the horizon)."""


def reference_alpha_max(tree: Mapping) -> float:
    """The largest ``|pitch_ref - theta_ref(t)|`` [deg] over ``[0, t_end]``: the angle of attack the
    reference itself needs (on the tracking manifold, in still air)."""
    man, t_end = tree["maneuver"], float(tree["simulation"]["t_end"])
    theta_m, omega, pitch_ref = (float(man[k]) for k in ("theta_m_deg", "omega", "pitch_ref_deg"))
    times = [t_end * k / (REFERENCE_SAMPLES - 1) for k in range(REFERENCE_SAMPLES)]
    if omega > 0:  # the extremes of sin(omega t) inside the horizon, exactly
        n_max = int(omega * t_end / math.pi + 0.5) + 1
        times += [(math.pi / 2 + k * math.pi) / omega for k in range(n_max)
                  if (math.pi / 2 + k * math.pi) / omega <= t_end]
    return max(abs(pitch_ref - theta_m * (1.0 + math.sin(omega * t))) for t in times)


@dataclass
class _Tally:
    """One kind of warning at one YAML path: the cases it concerns and the first one's details."""

    path: tuple
    text: str
    cases: int = 0
    first: dict = field(default_factory=dict)


class Notices:
    """Collects, case by case, the inputs of a study that do nothing; :meth:`warnings` says them."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.n_cases = 0
        self.tallies: dict[tuple, _Tally] = {}

    def _note(self, kind: str, path: tuple, text: str) -> None:
        while path and isinstance(path[-1], int):  # one warning per axis, not per value
            path = path[:-1]
        tally = self.tallies.setdefault((kind, path), _Tally(path=path, text=text))
        tally.cases += 1

    def case(self, tree: Mapping, origins: Mapping) -> None:
        """Look at one resolved case tree (``origins``: leaf -> the YAML path it came from)."""
        self.n_cases += 1
        t_end = tree["simulation"]["t_end"]
        schedule = tree["engine"].get("schedule") or []
        where = origins.get("engine.schedule", ("engine", "schedule"))
        for t, thrust in schedule[1:]:
            if t >= t_end:
                self._note("step_late", where, f"a thrust step at t = {t:g} s, at or after simulation.t_end "
                                               f"= {t_end:g} s, does nothing; move it before t_end or "
                                               f"remove it")
                break
        p0 = schedule[0][1] if schedule else None
        for t, thrust in schedule[1:]:
            if thrust < FRACTION_LIKE_THRUST * p0:
                self._note("fraction", where, f"the thrust steps to {thrust:g} N at t = {t:g} s, less than "
                                              f"{100 * FRACTION_LIKE_THRUST:g} % of the initial {p0:g} N: "
                                              f"if {thrust:g} is meant as a fraction of the thrust, write "
                                              f"engine.failure: {{t: {t:g}, fraction: {thrust:g}}}")
                break
        atm = tree["atmosphere"]
        if (atm["gust.w_max"] != 0 or atm["gust.u_max"] != 0) and atm["gust.t_start"] >= t_end:
            gust = origins.get("atmosphere.gust.t_start") or origins.get("atmosphere.gust.w_max") \
                or origins.get("atmosphere.gust.u_max") or ("atmosphere", "gust")
            self._note("gust_late", gust, f"the gust starts at t = {atm['gust.t_start']:g} s, at or after "
                                          f"simulation.t_end = {t_end:g} s, so it does nothing; start it "
                                          f"before t_end")
        limit = float(tree["limits"]["departure_alpha_deg"])
        needed = reference_alpha_max(tree)
        if needed > limit:
            where = (origins.get("limits.departure_alpha_deg") or origins.get("maneuver.pitch_ref_deg")
                     or origins.get("maneuver.theta_m_deg") or ("limits", "departure_alpha_deg"))
            self._note("reference_alpha", where,
                       f"the reference needs an angle of attack of up to {needed:.4g} deg (pitch_ref_deg - "
                       f"theta_ref(t)), beyond limits.departure_alpha_deg = {limit:g} deg: the run departs "
                       f"even while it tracks; raise limits.departure_alpha_deg (at most 90) or change "
                       f"the manoeuvre")
        if _SEED in origins:
            sigma_u, sigma_w, _, _ = turbulence_settings(
                h=tree["initial"]["h"], sigma_u=atm["turbulence.sigma_u"], sigma_w=atm["turbulence.sigma_w"],
                intensity=atm["turbulence.intensity"], L_u=atm["turbulence.L_u"], L_w=atm["turbulence.L_w"])
            if sigma_u == 0 and sigma_w == 0:
                self._note("seed", origins[_SEED], "the turbulence seed does nothing without turbulence; set "
                                                   "atmosphere.turbulence.intensity (e.g. light) or sigma_u / "
                                                   "sigma_w, or remove the seeds")

    def warnings(self, data: Any = None) -> tuple[str, ...]:
        """One line per kind and YAML path, in file order: where, how many cases, what to do."""
        out = []
        for tally in sorted(self.tallies.values(), key=lambda t: self.ctx.line(t.path)):
            share = "every case" if tally.cases == self.n_cases else f"{tally.cases} of {self.n_cases} cases"
            out.append(f"{self.ctx.source}: {self.ctx.where(tally.path) or 'the study: '}"
                       f"in {share}, {tally.text}")
        return tuple(out)


def failure_values(assignments: list, base_tree: Mapping) -> dict:
    """The ``failure.t`` and ``failure.fraction`` of one case (from its axis values, else ``base``)."""
    out = {k: base_tree["engine"][k] for k in FAILURE_LEAVES if k in base_tree["engine"]}
    for (group, key), value, _ in assignments:
        if group != "engine":
            continue
        if key is None and isinstance(value, Mapping):
            out = {k: value[k] for k in FAILURE_LEAVES if k in value}
        elif key in FAILURE_LEAVES:
            out[key] = value
    return {k: float(v) for k, v in out.items()}
