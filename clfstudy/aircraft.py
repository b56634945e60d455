"""The nominal data set and the resolved, immutable parameter record.

This module is the one place where every default of a case lives.  A *case* is
the nested tree of the study contract (``aircraft``, ``engine``, ``atmosphere``,
``limits``, ``maneuver``, ``gains``, ``initial``, ``simulation``); a partial tree
is merged over :data:`NOMINAL_CASE`.  :func:`resolve` turns a full tree into a
:class:`CaseParams`, a frozen record in SI units with angles in radians, which
is what the simulation core consumes.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping

G = 9.81
"""Gravitational acceleration [m/s^2]."""
RHO0 = 1.2256
"""Sea-level density of the atmosphere model [kg/m^3]."""
RHO_LAPSE = 0.2257e-4
"""Linear coefficient of the density law [1/m]."""
RHO_EXPONENT = 4.256
"""Exponent of the density law [-]."""

# The nominal data set of the reference (model-and-control.md).  Keys are the
# contract's; values are SI, with angles in degrees where the key says _deg.
NOMINAL_CASE: dict[str, dict[str, Any]] = {
    "aircraft": {
        "mass": 9300.0,
        "wing_area": 27.87,
        "chord": 3.45,
        "Izz": 75674.0,
        "CY_alpha": 2.0,
        "CY_dm": 0.3,
        "CX0": 0.02,
        "k": 0.2,
        "Cm_alpha": -0.1,
        "Cm_dm": -1.2,
        "Cm_q": -5.0,
        "x_P": -2.0,
        "y_P": 0.0,
    },
    "engine": {"thrust": 45200.0},
    "atmosphere": {"rho_scale": 1.0},
    "limits": {"dm_max_deg": 30.0, "dP_max_deg": 20.0, "dP_rate_max_deg_s": 60.0},
    "maneuver": {"theta_m_deg": 5.0, "omega": 0.2, "pitch_ref_deg": 50.0},
    "gains": {"a1": -1.0, "a2": -2.0, "a3": -4.0, "a4": -1.0},
    "initial": {
        "v": 58.9,
        "h": 5000.0,
        "theta_deg": "ref",
        "alpha_deg": "ref",
        "q": 0.0,
        "dP": "trim",
    },
    "simulation": {"t_end": 31.4, "dt_out": 0.05, "rtol": 1.0e-8, "atol": 1.0e-10},
}

ENGINE_ALTERNATIVES = ("thrust", "schedule")
"""An engine is given by exactly one of these keys; setting one drops the other."""


def nominal_case() -> dict[str, dict[str, Any]]:
    """A fresh deep copy of the nominal case tree."""
    return copy.deepcopy(NOMINAL_CASE)


def merge_case(overrides: Mapping[str, Any] | None = None, base: Mapping | None = None) -> dict:
    """Merge a partial case tree over ``base`` (default: the nominal case); a deep copy.

    A mapping value merges key by key; any other value replaces.  Within
    ``engine``, setting ``thrust`` removes ``schedule`` and vice versa.
    Keys are not validated here (that is :mod:`clfstudy.study`'s job); an
    unknown top-level group raises ``KeyError``.
    """
    return copy.deepcopy(_merge_groups(overrides or {}, NOMINAL_CASE if base is None else base))


def _merge_groups(overrides: Mapping[str, Any], base: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    # The merge itself, sharing the leaves of both trees (resolve only reads them).
    out = {group: dict(values) for group, values in base.items()}
    for group, value in overrides.items():
        if group not in out:
            raise KeyError(f"unknown case group {group!r}; expected one of {sorted(out)}")
        if not isinstance(value, Mapping):
            raise TypeError(f"case group {group!r} must be a mapping, got {type(value).__name__}")
        sub = out[group]
        for key, item in value.items():
            if group == "engine" and key in ENGINE_ALTERNATIVES:
                for other in ENGINE_ALTERNATIVES:
                    sub.pop(other, None)
            sub[key] = item
    return out


@dataclass(frozen=True)
class CaseParams:
    """A resolved case: SI units, angles in radians, immutable.

    Attributes mirror the case tree.  ``schedule`` is a tuple of
    ``(t_start [s], thrust [N])`` pairs, the first at ``t = 0``; a constant
    thrust is a one-element schedule.  Initial values that the tree gives as
    ``"ref"`` or ``"trim"`` stay ``None`` here and are computed by
    :func:`clfstudy.control.initial_state`.
    """

    mass: float
    wing_area: float
    chord: float
    Izz: float
    CY_alpha: float
    CY_dm: float
    CX0: float
    k: float
    Cm_alpha: float
    Cm_dm: float
    Cm_q: float
    x_P: float
    y_P: float
    schedule: tuple[tuple[float, float], ...]
    rho_scale: float
    dm_max: float
    dP_max: float
    dP_rate_max: float
    theta_m: float
    omega: float
    pitch_ref: float
    a1: float
    a2: float
    a3: float
    a4: float
    v0: float
    h0: float
    theta0: float | None
    alpha0: float | None
    q0: float
    dP0: float | None
    t_end: float
    dt_out: float
    rtol: float
    atol: float

    def thrust_at(self, t: float) -> float:
        """Thrust in force at time ``t`` [N] (steps are right-continuous)."""
        value = self.schedule[0][1]
        for t_start, thrust in self.schedule:
            if t >= t_start:
                value = thrust
        return value


def _angle(value: Any) -> float | None:
    return None if isinstance(value, str) else math.radians(float(value))


def resolve(case: Mapping[str, Any]) -> CaseParams:
    """Turn a full (or partial) case tree into a :class:`CaseParams`.

    Parameters
    ----------
    case : mapping
        A case tree; missing entries take the nominal values.
    """
    c = _merge_groups(case, NOMINAL_CASE)
    ac, eng, lim, man, gains, ini, sim = (
        c["aircraft"], c["engine"], c["limits"], c["maneuver"], c["gains"], c["initial"], c["simulation"])
    if "schedule" in eng:
        schedule = tuple((float(t), float(p)) for t, p in eng["schedule"])
    else:
        schedule = ((0.0, float(eng["thrust"])),)
    dP0 = ini["dP"]
    return CaseParams(
        mass=float(ac["mass"]), wing_area=float(ac["wing_area"]), chord=float(ac["chord"]),
        Izz=float(ac["Izz"]), CY_alpha=float(ac["CY_alpha"]), CY_dm=float(ac["CY_dm"]),
        CX0=float(ac["CX0"]), k=float(ac["k"]), Cm_alpha=float(ac["Cm_alpha"]),
        Cm_dm=float(ac["Cm_dm"]), Cm_q=float(ac["Cm_q"]), x_P=float(ac["x_P"]), y_P=float(ac["y_P"]),
        schedule=schedule,
        rho_scale=float(c["atmosphere"]["rho_scale"]),
        dm_max=math.radians(float(lim["dm_max_deg"])),
        dP_max=math.radians(float(lim["dP_max_deg"])),
        dP_rate_max=math.radians(float(lim["dP_rate_max_deg_s"])),
        theta_m=math.radians(float(man["theta_m_deg"])),
        omega=float(man["omega"]),
        pitch_ref=math.radians(float(man["pitch_ref_deg"])),
        a1=float(gains["a1"]), a2=float(gains["a2"]), a3=float(gains["a3"]), a4=float(gains["a4"]),
        v0=float(ini["v"]), h0=float(ini["h"]),
        theta0=_angle(ini["theta_deg"]), alpha0=_angle(ini["alpha_deg"]), q0=float(ini["q"]),
        dP0=None if isinstance(dP0, str) else float(dP0),
        t_end=float(sim["t_end"]), dt_out=float(sim["dt_out"]),
        rtol=float(sim["rtol"]), atol=float(sim["atol"]),
    )
