"""The table of inputs: one declarative row per leaf of the case tree.

Each :class:`Leaf` row says everything the code needs to know about one input: its
dotted path, the rule its value obeys, the unit a user writes it in and the factor to
SI, its default (the nominal data set of the seed paper), the words it accepts beside
numbers (``ref``, ``trim``) and what they mean, an example for messages, and a one-line
description.  Everything else is derived from :data:`ROWS`:

* the nominal case tree (:func:`nominal_tree`, :data:`clfstudy.sim.aircraft.NOMINAL_CASE`);
* the validator's table (:func:`group_table`, used by :mod:`clfstudy.study.casetree`, whose
  line-numbered messages take their examples from here);
* the SI conversion of :func:`clfstudy.sim.aircraft.resolve` (:func:`to_si`);
* the input columns of runs and pairs and their stored units (:mod:`clfstudy.inputs`);
* the study-file reference page (:mod:`clfstudy.docgen`) and the JSON Schema
  (:mod:`clfstudy.studyschema`, ``clfstudy schema``).

Adding a leaf is one row here plus its physics (the field of
:class:`clfstudy.sim.aircraft.CaseParams` and the equations that use it);
``tests/test_leaves.py`` walks the table and checks every row reaches each of these.
The rules across leaves (the axes, ``t_end`` a whole number of ``dt_out``, one of
``engine.thrust`` / ``engine.schedule``) stay code, in :mod:`clfstudy.study.casetree`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

__all__ = ["Leaf", "ROWS", "RULES", "ABSENT", "DEG", "BELIEF_KEYS", "nominal_tree",
           "group_table", "nested_table", "row", "to_si", "iter_rows"]

DEG = math.pi / 180.0
"""Factor degrees -> radians (``x * DEG`` is bit for bit ``math.radians(x)``)."""

RULES = {  # rule -> (test, what it says)
    "real": (lambda x: True, "a finite number"),
    "positive": (lambda x: x > 0, "a positive number"),
    "negative": (lambda x: x < 0, "a negative number"),
    "nonnegative": (lambda x: x >= 0, "a number >= 0"),
    "nonzero": (lambda x: x != 0, "a non-zero number"),
    "unit_open": (lambda x: 0 < x < 1, "a number between 0 and 1 (both excluded)"),
    "right_angle": (lambda x: 0 < x <= 90, "a number above 0 and at most 90"),
    "count": (lambda x: x >= 0 and x == int(x), "a whole number >= 0"),
}
"""The number rules a leaf's value may obey: rule -> (its test on a float, what it says in a
message).  Every rule here tests a number (:mod:`clfstudy.inputs` stores them as float64)."""


class _Absent:
    """Default of a leaf that is not in the nominal tree (``engine.schedule``)."""

    def __repr__(self) -> str:
        return "ABSENT"


ABSENT = _Absent()


@dataclass(frozen=True)
class Leaf:
    """One input: a row of the table.

    Attributes
    ----------
    path : str
        Dotted path in the case tree (``"aircraft.mass"``, ``"atmosphere.gust.w_max"``);
        the first part is the group, the rest the key within it.
    rule : str
        What the value obeys: a number rule of :data:`RULES` (``positive``,
        ``real``, ...), ``schedule`` (a list of ``[t s, P N]`` steps), ``choice`` (one of
        ``choices``) or ``count`` (a whole number >= 0, kept as int).
    default : object
        The nominal value, in the user's unit (None: the leaf follows another value, said
        by ``default_text``; :data:`ABSENT`: not in the nominal tree).
    unit : str
        The unit a user writes (and the results store) the value in; ``""`` dimensionless.
    si : float
        Factor from ``unit`` to SI (``DEG`` for the ``_deg`` leaves), applied by
        :func:`clfstudy.sim.aircraft.resolve`.
    words : mapping of str to str
        Words accepted beside numbers -> what they mean.
    choices : tuple of str
        The words a ``choice`` leaf takes (no numbers).
    example : str
        An accepted value for messages, when the default does not serve (a word, None).
    default_text : str
        How the docs state a default that is not a number (None: what it follows).
    doc : str
        One line: what the leaf is.
    """

    path: str
    rule: str
    default: Any
    unit: str = ""
    si: float = 1.0
    words: Mapping[str, str] = field(default_factory=dict)
    choices: tuple[str, ...] = ()
    example: str = ""
    default_text: str = ""
    doc: str = ""

    @property
    def group(self) -> str:
        return self.path.split(".", 1)[0]

    @property
    def key(self) -> str:
        """The key within the group (dotted for a sub-group leaf: ``"gust.w_max"``)."""
        return self.path.split(".", 1)[1]


def _rows() -> tuple[Leaf, ...]:
    L = Leaf
    aircraft = (
        L("aircraft.mass", "positive", 9300.0, "kg", doc="mass m"),
        L("aircraft.wing_area", "positive", 27.87, "m^2", doc="wing area S"),
        L("aircraft.chord", "positive", 3.45, "m", doc="mean aerodynamic chord c"),
        L("aircraft.Izz", "positive", 75674.0, "kg m^2", doc="pitch moment of inertia"),
        L("aircraft.CY_alpha", "real", 2.0, doc="lift slope CY_alpha [1/rad]"),
        L("aircraft.CY_dm", "real", 0.3, "1/rad",
          doc="lift of the stabilizer CY_dm (0 in the simplified model)"),
        L("aircraft.CX0", "real", 0.02, doc="zero-lift drag CX0"),
        L("aircraft.k", "real", 0.2, doc="induced-drag factor k (CX = CX0 + k CY^2)"),
        L("aircraft.Cm_alpha", "real", -0.1, doc="pitch stiffness Cm_alpha [1/rad]"),
        L("aircraft.Cm_dm", "nonzero", -1.2, doc="stabilizer pitch effectiveness Cm_dm [1/rad]"),
        L("aircraft.Cm_q", "real", -5.0, doc="pitch damping Cm_q"),
        L("aircraft.x_P", "real", -2.0, "m", doc="nozzle position along the body axis"),
        L("aircraft.y_P", "real", 0.0, "m", doc="nozzle position normal to the body axis"),
    )
    engine = (
        L("engine.thrust", "positive", 45200.0, "N",
          doc="constant thrust P (or the first step of a schedule)"),
        L("engine.schedule", "schedule", ABSENT, example="[[0, 45200], [10.0, 22600]]",
          default_text="", doc="thrust steps [[t s, P N], ...] instead of engine.thrust"),
    )
    atmosphere = (
        L("atmosphere.rho_scale", "positive", 1.0, doc="factor on the density law rho(h)"),
        L("atmosphere.gust.w_max", "real", 0.0, "m/s", doc="peak upward 1 - cos gust (0: none)"),
        L("atmosphere.gust.u_max", "real", 0.0, "m/s", doc="peak headwind 1 - cos gust (0: none)"),
        L("atmosphere.gust.t_start", "nonnegative", 5.0, "s", doc="start of the gust"),
        L("atmosphere.gust.duration", "positive", 2.0, "s", doc="length of the gust"),
        L("atmosphere.turbulence.intensity", "choice", "none",
          choices=("none", "light", "moderate", "severe"),
          doc="Dryden turbulence preset"),
        L("atmosphere.turbulence.sigma_u", "nonnegative", None, "m/s", example="1.5",
          default_text="from the intensity", doc="rms of the horizontal turbulence"),
        L("atmosphere.turbulence.sigma_w", "nonnegative", None, "m/s", example="1.5",
          default_text="from the intensity", doc="rms of the vertical turbulence"),
        L("atmosphere.turbulence.L_u", "positive", None, "m", example="533.4",
          default_text="533.4 (above 2000 ft)", doc="scale length of the horizontal turbulence"),
        L("atmosphere.turbulence.L_w", "positive", None, "m", example="533.4",
          default_text="533.4 (above 2000 ft)", doc="scale length of the vertical turbulence"),
        L("atmosphere.turbulence.seed", "count", 0, doc="seed of the turbulence noise"),
    )
    by_path = {leaf.path: leaf for leaf in aircraft + engine + atmosphere}

    def belief(plant: str) -> Leaf:
        # What the controller assumes of a plant leaf: its rule and unit; None = the plant's value.
        p = by_path[plant]
        return Leaf(f"controller.{plant}", p.rule, None, p.unit, p.si, example=repr(float(p.default)),
                    default_text="the plant's value", doc=f"the controller's belief of {plant}")

    controller = tuple(belief(f"aircraft.{k}") for k in BELIEF_KEYS) + (
        belief("engine.thrust"), belief("atmosphere.rho_scale"))
    rest = (
        L("limits.dm_max_deg", "positive", 30.0, "deg", DEG, doc="stabilizer deflection limit"),
        L("limits.dP_max_deg", "positive", 20.0, "deg", DEG, doc="nozzle deflection limit"),
        L("limits.dP_rate_max_deg_s", "positive", 60.0, "deg/s", DEG, doc="nozzle rate limit"),
        L("limits.departure_alpha_deg", "right_angle", 60.0, "deg", DEG,
          doc="departure: a run ends as departed when the angle of attack (in wind the air-relative alpha_a) "
              "exceeds it in magnitude"),
        L("limits.departure_v_ratio", "unit_open", 0.6,
          doc="departure: a run ends as departed when v falls below this fraction of initial.v"),
        L("maneuver.theta_m_deg", "real", 5.0, "deg", DEG,
          doc="amplitude theta_m of theta_ref = theta_m (1 + sin(omega t))"),
        L("maneuver.omega", "nonnegative", 0.2, "rad/s", doc="frequency omega of theta_ref"),
        L("maneuver.pitch_ref_deg", "real", 50.0, "deg", DEG, doc="commanded pitch angle"),
        *(L(f"gains.{k}", "negative", v, "1/s", doc=f"gain {k} of the error dynamics (a rate)")
          for k, v in (("a1", -1.0), ("a2", -2.0), ("a3", -4.0), ("a4", -1.0))),
        L("initial.v", "positive", 58.9, "m/s", doc="initial speed"),
        L("initial.h", "real", 5000.0, "m", doc="initial altitude"),
        L("initial.theta_deg", "real", "ref", "deg", DEG, words={"ref": "theta_ref(0)"}, example="5.0",
          doc="initial flight-path angle"),
        L("initial.alpha_deg", "real", "ref", "deg", DEG, words={"ref": "phi at t = 0 (on the reference)"},
          example="45.0", doc="initial angle of attack"),
        L("initial.q", "real", 0.0, "rad/s", doc="initial pitch rate"),
        L("initial.dP", "real", "trim", "rad", words={"trim": "the nozzle angle that trims the pitch moment"},
          example="-0.08", doc="initial nozzle angle"),
        L("simulation.t_end", "positive", 31.4, "s", doc="end of the run (a whole number of dt_out)"),
        L("simulation.dt_out", "positive", 0.05, "s", doc="spacing of the output samples"),
        L("simulation.rtol", "unit_open", 1.0e-8, doc="relative tolerance of the integrator"),
        L("simulation.atol", "positive", 1.0e-10, doc="absolute tolerance of the integrator"),
        L("simulation.method", "choice", "auto", choices=("auto", "dop853", "dp5"),
          doc="integration method: DOP853 (8th order), Dormand-Prince 5(4), or auto (DOP853, "
              "Dormand-Prince 5(4) in turbulence)"),
    )
    # the tree's group order: aircraft, engine, atmosphere, controller, limits, ...
    return aircraft + engine + atmosphere + controller + rest


BELIEF_KEYS = ("mass", "wing_area", "chord", "Izz", "CY_alpha", "CX0", "k", "Cm_alpha", "Cm_dm", "Cm_q",
               "x_P", "y_P")
"""The aircraft parameters the controller holds a belief of (all but CY_dm, which the design takes as 0)."""

ROWS: tuple[Leaf, ...] = _rows()
"""The table: every leaf of the case tree, in the tree's order."""


def iter_rows() -> Iterator[Leaf]:
    """The rows of :data:`ROWS` (looked up when called, so that a test may extend the table)."""
    return iter(ROWS)


def row(path: str) -> Leaf:
    """The row of a dotted path (KeyError when there is none)."""
    for leaf in iter_rows():
        if leaf.path == path:
            return leaf
    raise KeyError(path)


def nominal_tree() -> dict[str, dict[str, Any]]:
    """The nominal case tree: group -> key -> default (leaves :data:`ABSENT` left out)."""
    out: dict[str, dict[str, Any]] = {}
    for leaf in iter_rows():
        group = out.setdefault(leaf.group, {})
        if leaf.default is not ABSENT:
            group[leaf.key] = leaf.default
    return out


def group_table() -> dict[str, dict[str, Leaf]]:
    """group -> key -> row (sub-group leaves by their dotted key within the group)."""
    out: dict[str, dict[str, Leaf]] = {}
    for leaf in iter_rows():
        out.setdefault(leaf.group, {})[leaf.key] = leaf
    return out


def to_si(path: str, value: Any) -> float:
    """A number of the leaf ``path`` in SI (``value * si``)."""
    factor = row(path).si
    return float(value) if factor == 1.0 else float(value) * factor


def nested_table() -> dict:
    """The table as a study file writes it: group -> key -> row, with the sub-groups of
    :data:`clfstudy.sim.aircraft.SUBGROUPS` nested (``controller -> aircraft -> mass``).

    The input columns of runs and pairs (:mod:`clfstudy.inputs`) and the study file's JSON
    Schema (:mod:`clfstudy.studyschema`) are generated from it; the validator uses the flat
    form (:func:`group_table`), which gives the same dotted column names."""
    out: dict = {}
    for group, sub in group_table().items():
        node = out.setdefault(group, {})
        for key, leaf in sub.items():
            *parents, last = key.split(".")
            target = node
            for part in parents:
                target = target.setdefault(part, {})
            target[last] = leaf
    return out

