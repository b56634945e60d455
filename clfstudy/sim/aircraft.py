"""The nominal data set and the resolved, immutable parameter record.

The defaults come from the table of inputs (:mod:`clfstudy.leaves`).  A *case* is
the nested tree of the study contract (``aircraft``, ``engine``, ``atmosphere``,
``limits``, ``maneuver``, ``gains``, ``initial``, ``simulation``); a partial tree
is merged over :data:`NOMINAL_CASE`.  :func:`resolve` turns a full tree into a
:class:`CaseParams`, a frozen record in SI units with angles in radians, which
is what the simulation core consumes.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Mapping

from ..leaves import BELIEF_KEYS, nominal_tree, row, to_si

G = 9.81
"""Gravitational acceleration [m/s^2]."""
RHO0 = 1.2256
"""Sea-level density of the atmosphere model [kg/m^3]."""
RHO_LAPSE = 0.2257e-4
"""Linear coefficient of the density law [1/m]."""
RHO_EXPONENT = 4.256
"""Exponent of the density law [-]."""

NOMINAL_CASE: dict[str, dict[str, Any]] = nominal_tree()
"""The nominal case tree (the seed paper's data set), from the table of inputs
(:data:`clfstudy.leaves.ROWS`): group -> key -> value in the user's unit (angles in degrees
where the key says ``_deg``); ``None`` for a value that follows another (a belief: the
plant's; a turbulence sigma: the intensity's)."""

ENGINE_ALTERNATIVES = ("thrust", "schedule")
"""An engine is given by exactly one of these keys; setting one drops the other."""

SUBGROUPS = {"atmosphere": ("gust", "turbulence"), "controller": ("aircraft", "engine", "atmosphere")}
"""Groups whose keys are themselves grouped: ``atmosphere: {gust: {w_max: 3}}`` is the leaf
``atmosphere.gust.w_max``.  Inside the case tree such a leaf is the key ``"gust.w_max"`` of
its group (so every leaf of a tree is ``tree[group][key]``); :func:`flat_group` turns the
nested form a user writes into that one."""


def flat_group(group: str, value: Mapping[str, Any]) -> dict[str, Any]:
    """A group mapping with its sub-group mappings flattened to dotted keys.

    ``flat_group("controller", {"aircraft": {"mass": 9000}})`` is
    ``{"aircraft.mass": 9000}``; other keys, and groups without sub-groups, pass unchanged.
    """
    subs = SUBGROUPS.get(group)
    if not subs or not any(key in subs and isinstance(item, Mapping) for key, item in value.items()):
        return value if isinstance(value, dict) else dict(value)
    out: dict[str, Any] = {}
    for key, item in value.items():
        if key in subs and isinstance(item, Mapping):
            out.update({f"{key}.{k}": v for k, v in item.items()})
        else:
            out[key] = item
    return out


def merge_case(overrides: Mapping[str, Any] | None = None, base: Mapping | None = None, *,
               deep: bool = True) -> dict:
    """Merge a partial case tree over ``base`` (default: the nominal case); a deep copy.

    A mapping value merges key by key; any other value replaces.  Within
    ``engine``, setting ``thrust`` removes ``schedule`` and vice versa.
    Keys are not validated here (that is :mod:`clfstudy.study`'s job); an
    unknown top-level group raises ``KeyError``.  ``deep=False`` returns new group
    dicts that share the leaves of both trees (for a caller that copies them itself).
    """
    merged = _merge_groups(overrides or {}, NOMINAL_CASE if base is None else base)
    return copy.deepcopy(merged) if deep else merged


def _merge_groups(overrides: Mapping[str, Any], base: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    # The merge itself, sharing the leaves of both trees (resolve only reads them).
    out = {group: dict(values) for group, values in base.items()}
    for group, value in overrides.items():
        if group not in out:
            raise KeyError(f"unknown case group {group!r}; expected one of {sorted(out)}")
        if not isinstance(value, Mapping):
            raise TypeError(f"case group {group!r} must be a mapping, got {type(value).__name__}")
        sub = out[group]
        for key, item in flat_group(group, value).items():
            if group == "engine" and key in ENGINE_ALTERNATIVES:
                for other in ENGINE_ALTERNATIVES:
                    sub.pop(other, None)
            sub[key] = item
    return out



@dataclass(frozen=True)
class Beliefs:
    """What the controller assumes (phi, laws (10) and (12), the dP trim).

    Attributes are the aircraft parameters of :data:`BELIEF_KEYS` [SI], ``rho_scale`` [-]
    and ``thrust`` [N]: a constant belief, or None when the controller knows the
    plant's actual (scheduled) thrust.
    """

    mass: float
    wing_area: float
    chord: float
    Izz: float
    CY_alpha: float
    CX0: float
    k: float
    Cm_alpha: float
    Cm_dm: float
    Cm_q: float
    x_P: float
    y_P: float
    rho_scale: float
    thrust: float | None = None


@dataclass(frozen=True)
class Gust:
    """A discrete 1 - cos gust: peaks ``w_max`` (up) and ``u_max`` (headwind) [m/s] at mid-gust,
    starting at ``t_start`` [s], lasting ``duration`` [s]."""

    w_max: float = 0.0
    u_max: float = 0.0
    t_start: float = 5.0
    duration: float = 2.0


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence as given: a preset ``intensity`` (``none``, ``light``, ``moderate``,
    ``severe``) or ``sigma_u`` / ``sigma_w`` [m/s]; scale lengths ``L_u`` / ``L_w`` [m]
    (None: the presets' 533.4 m); the noise ``seed``.  :mod:`clfstudy.sim.wind` resolves it."""

    intensity: str = "none"
    sigma_u: float | None = None
    sigma_w: float | None = None
    L_u: float | None = None
    L_w: float | None = None
    seed: int = 0


@dataclass(frozen=True)
class CaseParams:
    """A resolved case: SI units, angles in radians, immutable.

    Attributes mirror the case tree.  ``schedule`` is a tuple of
    ``(t_start [s], thrust [N])`` pairs, the first at ``t = 0``; a constant
    thrust is a one-element schedule.  Initial values that the tree gives as
    ``"ref"`` or ``"trim"`` stay ``None`` here and are computed by
    :func:`clfstudy.sim.control.initial_state`.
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
    controller: Beliefs | None = None
    """The controller's beliefs; None: the plant's values throughout."""
    gust: Gust = Gust()
    turbulence: Turbulence = Turbulence()
    method: str = "auto"
    """The integration method (``simulation.method``: auto, dop853 or dp5)."""
    departure_alpha: float = to_si("limits.departure_alpha_deg", row("limits.departure_alpha_deg").default)
    """|alpha| [rad] (air-relative in wind) beyond which a run ends as departed."""
    departure_v_ratio: float = float(row("limits.departure_v_ratio").default)
    """The fraction of ``v0`` below which a run ends as departed [-]."""


STILL_GUST = Gust()
NO_TURBULENCE = Turbulence()
NOMINAL_ATMOSPHERE = NOMINAL_CASE["atmosphere"]
_WIND_KEYS = tuple(k for k in NOMINAL_ATMOSPHERE if k.startswith(("gust.", "turbulence.")))


def _optional(value: Any) -> float | None:
    return None if value is None else float(value)


def _angle(path: str, value: Any) -> float | None:
    return None if isinstance(value, str) else to_si(path, value)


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
    atm = c["atmosphere"]
    belief = c["controller"]
    controller = None  # no belief given: the plant's values (param_vector copies them)
    if any(value is not None for value in belief.values()):
        controller = Beliefs(
            **{key: float(ac[key]) if belief[f"aircraft.{key}"] is None else float(belief[f"aircraft.{key}"])
               for key in BELIEF_KEYS},
            rho_scale=float(atm["rho_scale"] if belief["atmosphere.rho_scale"] is None
                            else belief["atmosphere.rho_scale"]),
            thrust=None if belief["engine.thrust"] is None else float(belief["engine.thrust"]))
    gust = turbulence = None
    if any(atm[k] != NOMINAL_ATMOSPHERE[k] for k in _WIND_KEYS):
        gust = Gust(w_max=float(atm["gust.w_max"]), u_max=float(atm["gust.u_max"]),
                    t_start=float(atm["gust.t_start"]), duration=float(atm["gust.duration"]))
        turbulence = Turbulence(
            intensity=str(atm["turbulence.intensity"]), sigma_u=_optional(atm["turbulence.sigma_u"]),
            sigma_w=_optional(atm["turbulence.sigma_w"]), L_u=_optional(atm["turbulence.L_u"]),
            L_w=_optional(atm["turbulence.L_w"]), seed=int(atm["turbulence.seed"]))
    return CaseParams(
        mass=float(ac["mass"]), wing_area=float(ac["wing_area"]), chord=float(ac["chord"]),
        Izz=float(ac["Izz"]), CY_alpha=float(ac["CY_alpha"]), CY_dm=float(ac["CY_dm"]),
        CX0=float(ac["CX0"]), k=float(ac["k"]), Cm_alpha=float(ac["Cm_alpha"]),
        Cm_dm=float(ac["Cm_dm"]), Cm_q=float(ac["Cm_q"]), x_P=float(ac["x_P"]), y_P=float(ac["y_P"]),
        schedule=schedule,
        rho_scale=float(c["atmosphere"]["rho_scale"]),
        dm_max=to_si("limits.dm_max_deg", lim["dm_max_deg"]),
        dP_max=to_si("limits.dP_max_deg", lim["dP_max_deg"]),
        dP_rate_max=to_si("limits.dP_rate_max_deg_s", lim["dP_rate_max_deg_s"]),
        theta_m=to_si("maneuver.theta_m_deg", man["theta_m_deg"]),
        omega=float(man["omega"]),
        pitch_ref=to_si("maneuver.pitch_ref_deg", man["pitch_ref_deg"]),
        a1=float(gains["a1"]), a2=float(gains["a2"]), a3=float(gains["a3"]), a4=float(gains["a4"]),
        v0=float(ini["v"]), h0=float(ini["h"]),
        theta0=_angle("initial.theta_deg", ini["theta_deg"]),
        alpha0=_angle("initial.alpha_deg", ini["alpha_deg"]), q0=float(ini["q"]),
        dP0=None if isinstance(dP0, str) else float(dP0),
        t_end=float(sim["t_end"]), dt_out=float(sim["dt_out"]),
        rtol=float(sim["rtol"]), atol=float(sim["atol"]),
        controller=controller, gust=gust or STILL_GUST, turbulence=turbulence or NO_TURBULENCE,
        method=str(sim["method"]),
        departure_alpha=to_si("limits.departure_alpha_deg", lim["departure_alpha_deg"]),
        departure_v_ratio=float(lim["departure_v_ratio"]),
    )
