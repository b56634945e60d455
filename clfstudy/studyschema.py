"""The JSON Schema of a study file, generated from the leaf table (``clfstudy schema``).

Editors that speak JSON Schema (e.g. through ``# yaml-language-server: $schema=...``)
validate and complete study files with it.  It is built from the same tables as the
validator (:data:`clfstudy.study.LEAVES`, the top-level and section keys, the
registries of models, sampling methods, tolerances and channels), so the two cannot
drift apart; the validator stays the authority (the schema cannot say, for instance,
that ``t_end`` must be a whole number of ``dt_out``).  A section this module does not
describe (a key added to the study file later) is accepted as anything.
"""
from __future__ import annotations

from typing import Any, Mapping

__all__ = ["study_schema", "leaf_schema", "SCHEMA_ID", "DIALECT"]

DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ID = "https://clfstudy.invalid/study.schema.json"
"""The schema's ``$id`` (an identifier, not a download location)."""

_RULE_BOUNDS = {  # rule -> JSON Schema keywords of the number
    "real": {},
    "positive": {"exclusiveMinimum": 0},
    "negative": {"exclusiveMaximum": 0},
    "nonnegative": {"minimum": 0},
    "nonzero": {"not": {"const": 0}},
    "unit_open": {"exclusiveMinimum": 0, "exclusiveMaximum": 1},
    "right_angle": {"exclusiveMinimum": 0, "maximum": 90},
    "count": {"type": "integer", "minimum": 0},
}


def _default(leaf: Any) -> Any:
    """The row's default as data (None for an absent or a following value)."""
    from .leaves import ABSENT

    value = getattr(leaf, "default", None)
    return None if value is ABSENT else value


def leaf_schema(path: tuple, leaf: Any) -> dict:
    """The schema of one leaf (its rule, unit, words and nominal default)."""
    rule = getattr(leaf, "rule", "")
    unit = getattr(leaf, "unit", "")
    where = ".".join(path)
    if rule == "schedule":
        step = {"type": "array", "prefixItems": [{"type": "number", "minimum": 0},
                                                 {"type": "number", "exclusiveMinimum": 0}],
                "minItems": 2, "maxItems": 2}
        out: dict = {"type": "array", "items": step, "minItems": 1,
                     "description": f"{where}: {getattr(leaf, 'doc', '')}; thrust steps "
                                    f"[[time s, thrust N], ...], the first at "
                                    f"t = 0, times increasing; replaces engine.thrust"}
    elif rule in _RULE_BOUNDS:
        number = {"type": "number", **_RULE_BOUNDS[rule]}
        words = tuple(getattr(leaf, "words", ()))
        out = {"anyOf": [number] + [{"const": w} for w in words]} if words else dict(number)
        also = "".join(f" or {w!r}" for w in words)
        out["description"] = f"{where} [{unit or '-'}]: {getattr(leaf, 'doc', '')}; a {rule} number{also}"
    elif rule == "choice":
        out = {"enum": list(getattr(leaf, "choices", ())),
               "description": f"{where}: {getattr(leaf, 'doc', '')}; one of these words"}
    else:
        return {"description": f"{where}"}
    default = _default(leaf)
    if default is not None:
        out["default"] = default
    return out


def _tree_schema(table: Mapping, prefix: tuple = ()) -> dict:
    """An object schema of a (partial) case tree or group: every key optional, none other."""
    props = {}
    for key, item in table.items():
        path = prefix + (key,)
        props[key] = _tree_schema(item, path) if isinstance(item, Mapping) else leaf_schema(path, item)
    out: dict = {"type": "object", "properties": props, "additionalProperties": False}
    if prefix == ("engine",) and {"thrust", "schedule"} <= set(props):
        props["failure"] = _failure_schema(lists=False)
        out["not"] = {"anyOf": [{"required": ["thrust", "schedule"]},  # alternatives
                                {"required": ["failure", "schedule"]}]}
    return out


LINSPACE_REF = {"$ref": "#/$defs/linspace"}
"""Where a list of numbers goes, the schema also accepts this (the generator, defined once)."""


def _linspace_schema() -> dict:
    """``{linspace: [start, stop, num]}``: a list of numbers by its ends and length."""
    from .study import LINSPACE

    return {"type": "object", "additionalProperties": False, "required": [LINSPACE],
            "properties": {LINSPACE: {"type": "array", "minItems": 3, "maxItems": 3,
                                      "prefixItems": [{"type": "number"}, {"type": "number"},
                                                      {"type": "integer", "minimum": 1}]}},
            "description": "num numbers from start to stop, both included, evenly spaced (numpy.linspace)"}


def _failure_schema(*, lists: bool) -> dict:
    """``engine.failure: {t, fraction}``: one failure, or (``lists``) the grid over t x fraction."""
    from .study import FAILURE_DOCS

    bounds = {"t": {"type": "number", "exclusiveMinimum": 0},
              "fraction": {"type": "number", "exclusiveMinimum": 0, "maximum": 1}}
    props = {}
    for key, (unit, doc) in FAILURE_DOCS.items():
        one = {**bounds[key], "description": f"engine.failure.{key} [{unit or '-'}]: {doc}"}
        props[key] = {"anyOf": [one, {"type": "array", "minItems": 1, "items": bounds[key]},
                                LINSPACE_REF]} if lists else one
    return {"type": "object", "additionalProperties": False, "required": list(FAILURE_DOCS),
            "properties": props,
            "description": "a thrust step at t to fraction x engine.thrust (the schedule "
                           "[[0, P], [t, fraction P]]); not beside engine.schedule"}


def _axis_schemas(table: Mapping) -> tuple[dict, dict]:
    """(grid / zip value schemas by dotted path, sample range schemas by dotted path)."""
    from .inputs import leaves
    from .study.axes import DISTRIBUTIONS

    values, ranges = {}, {}
    for group, sub in table.items():
        if isinstance(sub, Mapping):
            values[group] = {"type": "array", "minItems": 1,
                             "items": _tree_schema(sub, (group,))}
    for path, leaf in leaves(table):
        name = ".".join(path)
        one = leaf_schema(path, leaf)
        values[name] = {"type": "array", "minItems": 1, "items": one}
        if getattr(leaf, "rule", "") in _RULE_BOUNDS:
            values[name] = {"anyOf": [values[name], LINSPACE_REF]}
            ranges[name] = {"anyOf": [
                {"type": "array", "minItems": 2, "maxItems": 2, "items": {"type": "number"},
                 "description": f"{name}: [low, high], low < high (uniform)"},
                *({"type": "object", "additionalProperties": False, "required": [kind],
                   "properties": {kind: {"type": "array", "minItems": len(params), "maxItems": len(params),
                                         "items": {"type": "number"}}},
                   "description": f"{name}: {{{kind}: [{', '.join(params)}]}}"}
                  for kind, params in DISTRIBUTIONS.items())]}
    values["engine.failure"] = _failure_schema(lists=True)
    return values, ranges


def study_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a study file, as a dict."""
    from . import study
    from .adequacy import ALL_CHANNELS, DEFAULT_TOLERANCES
    from .trajectory import MODELS

    table = study.LEAVES
    values, ranges = _axis_schemas(table)
    axes = {"type": "object", "properties": values, "additionalProperties": False}
    known: dict[str, dict] = {
        "name": {"type": "string", "pattern": f"^{study.NAME_PATTERN.pattern}$",
                 "description": "names results/<name>/; letters, digits, '_' and '-'"},
        "description": {"type": "string"},
        "base": {**_tree_schema(table), "description": "a partial case tree over the nominal case"},
        "grid": {**axes, "description": "cartesian product: dotted path -> list of values"},
        "zip": {**axes, "description": "equal-length lists varied together (one axis)"},
        "sample": {"type": "object", "additionalProperties": False,
                   "required": list(study.SAMPLE_KEYS),
                   "properties": {
                       "method": {"enum": list(study.SAMPLE_METHODS)},
                       "n": {"type": "integer", "minimum": 1, "maximum": study.MAX_CASES},
                       "seed": {"type": "integer", "minimum": 0},
                       "ranges": {"type": "object", "minProperties": 1, "properties": ranges,
                                  "additionalProperties": False}}},
        "models": {"type": "array", "minItems": 1, "uniqueItems": True,
                   "items": {"enum": list(MODELS)}, "default": list(MODELS)},
        "simulation": _tree_schema(table["simulation"], ("simulation",)),
        "adequacy": {"type": "object",
                     "properties": {
                         "enabled": {"type": "boolean", "default": True},
                         "margins": {"type": "boolean", "default": True,
                                     "description": "the runs' loop-at-a-time stability margins "
                                                    "(false: null columns; the eigenvalues are "
                                                    "computed either way)"},
                         "tolerances": {"type": "object", "additionalProperties": False,
                                        "properties": {k: {"type": "number", "exclusiveMinimum": 0,
                                                           "default": v}
                                                       for k, v in DEFAULT_TOLERANCES.items()}},
                         "channels": {"type": "array", "minItems": 1, "uniqueItems": True,
                                      "items": {"enum": list(ALL_CHANNELS)}}}},
    }
    from .study.refine_block import REFINE_KEYS, TARGETS
    from .study.sensitivity_block import SENSITIVITY_KEYS, output_names
    from .trajectory import MODELS

    target = {"enum": list(TARGETS)}
    known["refine"] = {
        "type": "object", "additionalProperties": False, "required": list(REFINE_KEYS),
        "description": "boundary refinement after the grid (the study-file reference)",
        "properties": {
            "target": {"oneOf": [target, {"type": "array", "minItems": 1, "uniqueItems": True,
                                          "items": target}]},
            "axes": {"type": "array", "minItems": 1, "uniqueItems": True, "items": {"type": "string"}},
            "tolerance": {"type": "object", "additionalProperties": {"type": "number",
                                                                     "exclusiveMinimum": 0}},
            "max_cases": {"type": "integer", "minimum": 1}}}
    known["sensitivity"] = {
        "type": "object", "additionalProperties": False, "required": list(SENSITIVITY_KEYS),
        "description": "sensitivity indices of a sobol or morris sample",
        "properties": {"outputs": {"type": "array", "minItems": 1, "uniqueItems": True,
                                   "items": {"enum": output_names(MODELS)}}}}
    from .study.search_block import LIMIT_KEYS, objective_columns
    from .study.search_design import MIN_BUDGET

    column = {"enum": objective_columns()}
    known["search"] = {
        "type": "object", "additionalProperties": False, "required": ["over", "budget"],
        "description": "the worst case in a box of inputs, by differential evolution and a local polish",
        "oneOf": [{"required": ["maximize"]}, {"required": ["minimize"]}],
        "properties": {
            "over": {"type": "object", "minProperties": 1,
                     "additionalProperties": {"type": "array", "minItems": 2, "maxItems": 2,
                                              "items": {"type": "number"}}},
            "maximize": column, "minimize": column,
            "subject_to": {"type": "object", "propertyNames": column,
                           "additionalProperties": {"type": "object", "additionalProperties": False,
                                                    "minProperties": 1,
                                                    "properties": {k: {"type": "number"} for k in LIMIT_KEYS}}},
            "budget": {"type": "integer", "minimum": MIN_BUDGET, "maximum": study.MAX_CASES},
            "seed": {"type": "integer", "minimum": 0, "default": 0}}}
    from .study.output_block import TRAJECTORY_CHOICES

    known["output"] = {
        "type": "object", "additionalProperties": False,
        "description": "which trajectory samples are stored; what is not stored is computed again "
                       "when read",
        "properties": {"trajectories": {"enum": list(TRAJECTORY_CHOICES), "default": "all"},
                       "every": {"type": "integer", "minimum": 1, "default": 1}}}
    known["adequacy"]["additionalProperties"] = not set(study.ADEQUACY_KEYS) <= set(
        known["adequacy"]["properties"])
    props = {key: known.get(key, {"description": f"{key} (see the study-file reference)"})
             for key in study.TOP_LEVEL_KEYS}
    return {"$schema": DIALECT, "$id": SCHEMA_ID, "title": "clfstudy study file",
            "type": "object", "required": ["name"], "properties": props,
            "additionalProperties": False, "$defs": {"linspace": _linspace_schema()}}
