"""The checks of a case tree, driven by the table of inputs: leaves, groups, axis paths, a resolved case.

Every leaf is checked by its row of :data:`clfstudy.leaves.ROWS` (its rule, unit, words and
example); the rules across leaves of one resolved case (``t_end`` a whole number of
``dt_out``, the turbulence settings, one of ``engine.thrust`` / ``engine.schedule``) are
:func:`check_case_tree`.
"""
from __future__ import annotations

import difflib
from typing import Any, Mapping

import numpy as np

from clfstudy.sim.aircraft import ENGINE_ALTERNATIVES, NOMINAL_CASE, SUBGROUPS, flat_group
from clfstudy.leaves import RULES, Leaf, group_table, nested_table
from clfstudy.sim.wind import WindError, turbulence_settings

from .failure import FAILURE, check_failure, has_failure
from .limits import MAX_SAMPLES_PER_RUN, WHOLE_RATIO_RTOL
from .messages import Context, describe, is_real, real

__all__ = ["LEAVES", "CASE_SCHEMA", "CHOICE_RULE", "INTEGER_RULE", "SEED_LEAF", "check_leaf", "check_group",
           "check_tree", "check_path", "check_axis_value", "not_a_belief", "check_case_tree",
           "floatify", "map_leaves", "plain"]

SEED_LEAF = ("atmosphere", "turbulence.seed")
"""The leaf the ``seeds`` section varies."""
CHOICE_RULE = "choice"
"""The rule of leaves that take one of their words only (no numbers)."""
INTEGER_RULE = "count"
"""The rule of leaves kept as int in the case tree (every other number is a float)."""

CASE_SCHEMA: dict[str, dict[str, Leaf]] = group_table()
"""group -> key -> its row of the table of inputs (:mod:`clfstudy.leaves`); the key of a
sub-group leaf is dotted (``"gust.w_max"``, ``"aircraft.mass"`` in ``controller``)."""
LEAVES = nested_table()
"""The leaf table with the sub-groups nested as a study file writes them
(:func:`clfstudy.leaves.nested_table`, taken when the study package is imported)."""


def _example(group: str, key: str, *, numbers_only: bool = False) -> str:
    """An accepted value of a leaf, as text for messages (the row's example or its default)."""
    leaf = CASE_SCHEMA[group][key]
    value = leaf.default
    if leaf.rule == "schedule":
        return leaf.example
    if leaf.rule == CHOICE_RULE:
        return " or ".join(leaf.choices)
    if leaf.rule == INTEGER_RULE:
        return str(int(value))
    if value is None:
        return leaf.example
    if isinstance(value, str):
        return leaf.example if numbers_only else f"{leaf.example} or {value}"
    return repr(float(value))


_SCALARS = frozenset({float, int, str, bool, type(None)})
"""Leaf types tested first (the abstract-class checks below cost ten times more)."""


def map_leaves(value: Any, leaf: Any) -> Any:
    """A copy of a tree (mappings to dicts, tuples to lists) with ``leaf`` applied to every leaf."""
    if type(value) in _SCALARS:
        return leaf(value)
    if isinstance(value, Mapping):
        return {k: map_leaves(v, leaf) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [map_leaves(v, leaf) for v in value]
    return leaf(value)


def plain(value: Any) -> Any:
    """Mappings to dicts, tuples to lists, numpy scalars to Python numbers."""
    return map_leaves(value, lambda x: x.item() if isinstance(x, np.generic) else x)


def check_leaf(ctx: Context, path: tuple, group: str, key: str, value: Any, *,
                numbers_only: bool = False) -> Any:
    """Validate one leaf of the case tree; numbers come back as float."""
    leaf = CASE_SCHEMA[group][key]
    if leaf.rule == "schedule":
        return _check_schedule(ctx, path, value)
    if leaf.rule == CHOICE_RULE:
        if isinstance(value, str) and value in leaf.choices:
            return value
        if isinstance(value, str):
            ctx.unknown(path, value, leaf.choices, what="value")
        ctx.fail(path, f"expected one of {', '.join(leaf.choices)}, got {describe(value)}")
    test, says = RULES[leaf.rule]
    expected = says + (f" [{leaf.unit}]" if leaf.unit else "")
    words = () if numbers_only else leaf.words
    example = _example(group, key, numbers_only=numbers_only)
    if isinstance(value, str) and value in words:
        return value
    x = real(ctx, path, value, expected=expected, example=example, words=words)
    if not test(x):
        ctx.fail(path, f"got {describe(value)}; expected {expected}{''.join(f' or {w!r}' for w in words)}"
                       f", e.g. {example}")
    return int(x) if leaf.rule == INTEGER_RULE else x


def _check_schedule(ctx: Context, path: tuple, value: Any) -> list[list[float]]:
    fix = f"write [[t, P], ...] with t starting at 0 and increasing, e.g. {_example('engine', 'schedule')}"
    if not isinstance(value, (list, tuple)) or not value:
        ctx.fail(path, f"expected a non-empty list of [time s, thrust N] steps, got {describe(value)}; {fix}")
    out: list[list[float]] = []
    for i, step in enumerate(value):
        if not isinstance(step, (list, tuple)) or len(step) != 2:
            ctx.fail(path + (i,), f"expected a [time s, thrust N] pair, got {describe(step)}; {fix}")
        t = real(ctx, path + (i, 0), step[0], expected="a time [s]", example="10.0")
        p = real(ctx, path + (i, 1), step[1], expected="a positive thrust [N]", example="22600.0")
        if i == 0 and t != 0.0:
            ctx.fail(path + (i, 0), f"the first step must start at t = 0, got {describe(step[0])}; {fix}")
        if i > 0 and t <= out[-1][0]:
            ctx.fail(path + (i, 0), f"times must increase strictly: {describe(step[0])} follows "
                                    f"{out[-1][0]!r}; {fix}")
        if p <= 0:
            ctx.fail(path + (i, 1), f"got {describe(step[1])}; expected a positive thrust [N], e.g. 22600.0")
        out.append([t, p])
    return out


def check_group(ctx: Context, path: tuple, group: str, value: Any) -> dict:
    """Validate a partial mapping of one case group (keys and values)."""
    if not isinstance(value, Mapping):
        first = next(iter(NOMINAL_CASE[group]))
        ctx.fail(path, f"expected a mapping of {group} keys, got {describe(value)}; "
                       f"write e.g. {{{first}: {_example(group, first)}}}")
    allowed = tuple(CASE_SCHEMA[group]) + ((FAILURE,) if group == "engine" else ())
    out: dict = {}
    for key, item in flat_group(group, value).items():
        ctx.check(_check_key, ctx, path, group, key, item, allowed, out)
    if group == "engine" and all(k in out for k in ENGINE_ALTERNATIVES):
        ctx.fail(path, "give either engine.thrust or engine.schedule, not both; remove one of them")
    if group == "engine" and "schedule" in out and has_failure(out):
        ctx.fail(path + (FAILURE,), "engine.failure makes the thrust schedule, so it cannot go beside "
                                    "engine.schedule; remove one of them")
    return out


def _check_key(ctx: Context, path: tuple, group: str, key: Any, item: Any, allowed: tuple, out: dict) -> None:
    """Check one key of a group mapping and put its value (or values) into ``out``."""
    where = path + tuple(str(key).split("."))
    if group == "engine" and key == FAILURE:
        out.update(check_failure(ctx, where, item))
        return
    if key in SUBGROUPS.get(group, ()):
        first = next(k for k in allowed if k.startswith(f"{key}."))
        ctx.fail(where, f"{group}.{key} is a group of keys, got {describe(item)}; write e.g. "
                        f"{key}: {{{first.split('.', 1)[1]}: {_example(group, first)}}}")
    if key not in CASE_SCHEMA[group]:
        not_a_belief(ctx, where, group, key)
        ctx.unknown(where, key, allowed)
    out[key] = check_leaf(ctx, where, group, key, item)


def not_a_belief(ctx: Context, path: tuple, group: str, key: str) -> None:
    """Fail with the fix when a study sets ``controller.aircraft.CY_dm`` (the design takes it as 0)."""
    if group == "controller" and key == "aircraft.CY_dm":
        ctx.fail(path, "controller.aircraft.CY_dm is not a belief: the design takes CY_dm as 0 (the "
                       "simplified model); vary aircraft.CY_dm, the plant's, instead")


def check_tree(ctx: Context, path: tuple, value: Any) -> dict:
    """Validate a partial case tree ({group: {key: value}})."""
    if not isinstance(value, Mapping):
        ctx.fail(path, f"expected a mapping of case groups, got {describe(value)}; "
                       f"write e.g. {{initial: {{q: 0.0}}}}")
    out = {}
    for group, sub in value.items():
        if group not in CASE_SCHEMA:
            ctx.check(ctx.unknown, path + (group,), group, tuple(CASE_SCHEMA), what="group")
            continue
        out[group] = ctx.check(check_group, ctx, path + (group,), group, sub, default={})
    return out


def check_path(ctx: Context, ypath: tuple, key: Any, *, leaf_only: bool = False) -> tuple[str, str | None]:
    """Parse a dotted path (``group`` or ``group.key``) used as an axis name."""
    all_leaves = [f"{g}.{k}" for g in CASE_SCHEMA for k in CASE_SCHEMA[g]]
    if not isinstance(key, str):
        ctx.fail(ypath, f"expected a dotted path such as 'aircraft.mass', got {describe(key)}")
    parts = key.split(".", 1)
    group = parts[0]
    if group not in CASE_SCHEMA:
        near = difflib.get_close_matches(group, list(CASE_SCHEMA), n=1)
        if not near and len(parts) == 1:
            near = [p for p in all_leaves if p.split(".")[1] == group][:1]
        hint = f"did you mean {near[0]!r}? " if near else ""
        ctx.fail(ypath, f"unknown group {group!r}; {hint}Allowed groups: {', '.join(CASE_SCHEMA)}")
    sub = parts[1] if len(parts) == 2 else None
    if sub is not None and sub not in CASE_SCHEMA[group]:
        if sub in SUBGROUPS.get(group, ()):
            leaves = [f"{group}.{k}" for k in CASE_SCHEMA[group] if k.startswith(sub + ".")]
            ctx.fail(ypath, f"{key!r} is a group of keys, not an axis; vary its leaves, e.g. "
                            f"{', '.join(leaves[:3])}")
        not_a_belief(ctx, ypath, group, sub)
        ctx.unknown(ypath, sub, tuple(CASE_SCHEMA[group]))
    if leaf_only and sub is not None and (group, sub) == SEED_LEAF:
        ctx.fail(ypath, f"{key!r} is a whole-number seed and cannot be sampled from a range; "
                        f"use seeds: {{n: 50, first: 1}} (or a grid of seeds) instead")
    if leaf_only and (sub is None or CASE_SCHEMA[group][sub].rule in ("schedule", CHOICE_RULE)):
        numeric = [p for p in all_leaves if p.startswith(group + ".") and p != "engine.schedule"
                   and CASE_SCHEMA[group][p.split(".", 1)[1]].rule not in (CHOICE_RULE, INTEGER_RULE)]
        ctx.fail(ypath, f"{key!r} is not a numeric leaf; sample ranges need group.key of a number, "
                        f"e.g. {', '.join(numeric[:3])}")
    return group, sub


def check_axis_value(ctx: Context, ypath: tuple, target: tuple[str, str | None], value: Any) -> Any:
    """A leaf value, or for a group-level axis the validated partial mapping."""
    group, key = target
    if key is not None:
        return check_leaf(ctx, ypath, group, key, value)
    return check_group(ctx, ypath, group, value)


def check_case_tree(ctx: Context, index: int, tree: dict, origins: dict) -> None:
    """Checks that involve more than one leaf of a resolved case."""
    sim = tree["simulation"]
    t_end, dt_out = sim["t_end"], sim["dt_out"]
    where = origins.get("simulation.dt_out") or origins.get("simulation.t_end") or ()
    if dt_out > t_end:
        ctx.fail(where, f"case {index}: simulation.dt_out = {dt_out!r} is larger than simulation.t_end = "
                        f"{t_end!r}; make dt_out <= t_end")
    ratio = t_end / dt_out
    if round(ratio) + 1 > MAX_SAMPLES_PER_RUN:
        ctx.fail(where, f"case {index}: t_end / dt_out = {t_end!r} / {dt_out!r} gives {round(ratio) + 1} "
                        f"output samples per run, more than {MAX_SAMPLES_PER_RUN} (a run's memory and the "
                        f"Frechet check B4 grow with them); make dt_out at least "
                        f"{t_end / (MAX_SAMPLES_PER_RUN - 1):.3g} s or t_end shorter")
    if abs(ratio - round(ratio)) > WHOLE_RATIO_RTOL * max(1.0, ratio):
        ctx.fail(where, f"case {index}: simulation.t_end = {t_end!r} is not a whole number of "
                        f"dt_out = {dt_out!r} (ratio {ratio:.6g}); t_end must be an output time: "
                        f"choose dt_out = t_end / N for a whole N, e.g. {t_end / max(1, round(ratio)):.6g}")
    atm = tree["atmosphere"]
    try:
        turbulence_settings(h=tree["initial"]["h"], sigma_u=atm["turbulence.sigma_u"],
                            sigma_w=atm["turbulence.sigma_w"], intensity=atm["turbulence.intensity"],
                            L_u=atm["turbulence.L_u"], L_w=atm["turbulence.L_w"])
    except WindError as exc:
        keys = ("turbulence.intensity", "turbulence.sigma_u", "turbulence.sigma_w", "turbulence.L_u",
                "turbulence.L_w")
        origin = next((origins[f"atmosphere.{k}"] for k in keys if f"atmosphere.{k}" in origins),
                      origins.get("initial.h", ()))
        ctx.fail(origin, f"case {index}: {exc}")
    if sum(k in tree["engine"] for k in ENGINE_ALTERNATIVES) != 1:  # pragma: no cover - merge_case keeps one
        ctx.fail(where, f"case {index}: the engine needs exactly one of thrust, schedule")


def floatify(value: Any) -> Any:
    """Integers to floats throughout a tree, so 9300 and 9300.0 hash alike (whole-number leaves stay int)."""
    tree = map_leaves(value, lambda x: float(x) if is_real(x) else x)
    for group, sub in tree.items():
        for key, item in sub.items():
            if is_real(item) and getattr(CASE_SCHEMA.get(group, {}).get(key), "rule", "") == INTEGER_RULE:
                sub[key] = int(item)
    return tree

