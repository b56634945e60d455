"""YAML -> validated study -> cases with stable ids.

A study file (see ``study-and-results.md``) names a set of cases: a ``base``
partial case tree merged over :data:`clfstudy.aircraft.NOMINAL_CASE`, and the
inputs that vary along ``grid`` axes, one ``zip`` axis, ``sample`` points and
turbulence ``seeds``.  Leaves of sub-groups (``controller.aircraft.mass``,
``atmosphere.gust.w_max``) are the keys ``"aircraft.mass"`` / ``"gust.w_max"`` of their
group (:data:`clfstudy.aircraft.SUBGROUPS`).
This module is where every input is validated: :func:`load_study`,
:func:`parse_study` and :func:`study_from_mapping` check the whole batch and
either return a :class:`Study` or raise one :class:`StudyError` whose message
names the YAML path (with its line when known), what came, what is allowed
and the fix.  Nothing here touches the disk except reading the study file,
and nothing simulates.

Resolution order of one case tree (later wins):
nominal <- ``base`` <- top-level ``simulation`` <- the case's axis values.
An axis on a whole group (e.g. ``gains``) takes mappings; each mapping is
merged over the *nominal* group, and the result replaces the group of the
case (so ``base`` settings of that group do not apply to it).  Setting
``engine.thrust`` removes ``engine.schedule`` and vice versa.
"""
from __future__ import annotations

import copy
import datetime as _dt
import difflib
import hashlib
import itertools
import json
import math
import numbers
import os
import re
import stat
import reprlib
from dataclasses import dataclass
from typing import Any, Mapping, NoReturn

import numpy as np
import yaml

from clfstudy.adequacy import ALL_CHANNELS, DEFAULT_CHANNELS, DEFAULT_TOLERANCES
from clfstudy.aircraft import ENGINE_ALTERNATIVES, NOMINAL_CASE, SUBGROUPS, flat_group, merge_case
from clfstudy.leaves import Leaf, group_table
from clfstudy.trajectory import MODELS
from clfstudy.wind import WindError, turbulence_settings

__all__ = [
    "CHANNELS", "DEFAULT_CHANNELS", "DEFAULT_TOLERANCES", "SAMPLE_METHODS",
    "Case", "Study", "StudyError", "load_study", "parse_study", "study_from_mapping", "check_case",
    "LEAVES", "REFINE_ROUND", "make_case", "format_bytes", "output_bytes", "samples_per_run",
]

# Adequacy tolerances (keys carry their unit), the channels that may enter the
# verdict and the default verdict channels are defined once, in adequacy.py.
CHANNELS = ALL_CHANNELS
SAMPLE_METHODS = ("uniform", "lhs", "sobol", "morris")
"""Sampling methods of the ``sample`` section (``sobol`` and ``morris``: the designs of
:mod:`clfstudy.sensitivity`, built by SALib)."""
TOP_LEVEL_KEYS = ("name", "description", "base", "grid", "zip", "sample", "seeds", "models",
                  "simulation", "adequacy", "refine", "sensitivity")
SEEDS_KEYS = ("n", "first")
SEED_LEAF = ("atmosphere", "turbulence.seed")
"""The leaf the ``seeds`` section varies."""
SAMPLE_KEYS = ("method", "n", "seed", "ranges")
ADEQUACY_KEYS = ("enabled", "tolerances", "channels")

MAX_CASES = 1_000_000
"""Largest number of cases a study may expand to (a guard against typos in ``n``)."""
MAX_STUDY_BYTES = 10 * 1024 * 1024
"""Largest study file read [bytes]; a larger one is refused before it is parsed."""
MAX_DEPTH = 32
"""Deepest nesting of YAML collections accepted (a study needs about 6 levels)."""
MAX_INTEGER_DIGITS = 30
"""Longest plain whole number accepted [digits] (a larger one is a typo, not an input)."""
MAX_NAME_LENGTH = 100
"""Longest study name [characters]: it names a directory, at most 255 bytes on most file systems."""
MAX_SAMPLES_PER_RUN = 20_001
"""Most output samples per run, round(t_end / dt_out) + 1: the discrete Frechet distance (B4)
costs the square of it, and a run's trajectory holds that many rows in memory."""
MAX_OUTPUT_BYTES = 50 * 1024 ** 3
"""Largest estimated size of a study's trajectories [bytes] (the limit stated in the README)."""
BYTES_PER_SAMPLE = 8 * 32
"""Estimated bytes per output sample of one run on disk: at most 32 columns of 8 bytes (float
samples barely compress, so the uncompressed size is the estimate)."""
REFINE_ROUND = "refine_round"
"""Input column of a study with a ``refine`` block: 0 for a grid case, k for a case of the
k-th round of boundary refinement."""
ID_HEX_DIGITS = 16
"""Length of case ids and study hashes (hex digits of a SHA-256)."""
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
# t_end must be an output time (t_k = k dt_out, t_end included); this is the
# relative slack allowed on t_end / dt_out being a whole number.
WHOLE_RATIO_RTOL = 1e-9


class StudyError(ValueError):
    """A study that cannot be run: the message names the YAML path and the fix."""


# ---------------------------------------------------------------- the schema
RULES = {  # rule -> (test, what it says)
    "real": (lambda x: True, "a finite number"),
    "positive": (lambda x: x > 0, "a positive number"),
    "negative": (lambda x: x < 0, "a negative number"),
    "nonnegative": (lambda x: x >= 0, "a number >= 0"),
    "nonzero": (lambda x: x != 0, "a non-zero number"),
    "unit_open": (lambda x: 0 < x < 1, "a number between 0 and 1 (both excluded)"),
    "count": (lambda x: x >= 0 and x == int(x), "a whole number >= 0"),
}
# Leaves that take one of their words only (no numbers).
_CHOICE_RULE = "choice"
# Leaves kept as int in the case tree (every other number is a float).
_INTEGER_RULE = "count"

_CASE_SCHEMA: dict[str, dict[str, Leaf]] = group_table()
"""group -> key -> its row of the table of inputs (:mod:`clfstudy.leaves`); the key of a
sub-group leaf is dotted (``"gust.w_max"``, ``"aircraft.mass"`` in ``controller``)."""


def _nested(table: Mapping) -> dict:
    """The leaf table with sub-group keys (``"aircraft.mass"``) as nested mappings."""
    out: dict = {}
    for group, sub in table.items():
        node = out.setdefault(group, {})
        for key, leaf in sub.items():
            *parents, last = key.split(".")
            target = node
            for part in parents:
                target = target.setdefault(part, {})
            target[last] = leaf
    return out


LEAVES = _nested(_CASE_SCHEMA)
"""The leaf table: group -> key -> what the leaf accepts (its rule, unit and words), with the
sub-groups of :data:`clfstudy.aircraft.SUBGROUPS` nested (``controller -> aircraft -> mass``,
as a study file writes them).  The input columns of runs and pairs (:mod:`clfstudy.inputs`)
and the study file's JSON Schema (:mod:`clfstudy.jsonschema`) are generated from it; the
validator and the case tree use the flat form (``_CASE_SCHEMA["controller"]["aircraft.mass"]``),
which gives the same dotted column names."""
def _example(group: str, key: str, *, numbers_only: bool = False) -> str:
    """An accepted value of a leaf, as text for messages (the row's example or its default)."""
    leaf = _CASE_SCHEMA[group][key]
    value = leaf.default
    if leaf.rule == "schedule":
        return leaf.example
    if leaf.rule == _CHOICE_RULE:
        return " or ".join(leaf.choices)
    if leaf.rule == _INTEGER_RULE:
        return str(int(value))
    if value is None:
        return leaf.example
    if isinstance(value, str):
        return leaf.example if numbers_only else f"{leaf.example} or {value}"
    return repr(float(value))


# ---------------------------------------------------------------- messages
def _fmt(path: tuple) -> str:
    out = ""
    for part in path:
        if isinstance(part, int) and not isinstance(part, bool):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


_SHORT = reprlib.Repr()  # bounded: a list in a message never expands an alias bomb
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxstring = 3, 4, 40


def describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({str(bool(value)).lower()})"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10 ** MAX_INTEGER_DIGITS:
        return f"a whole number of {len(str(abs(int(value))))} digits"
    if isinstance(value, numbers.Real):
        try:
            x = float(value)
        except OverflowError:
            return "a number too large for a float"
        if math.isnan(x):
            return ".nan"
        if math.isinf(x):
            return ".inf" if x > 0 else "-.inf"
        return repr(value)
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list {_SHORT.repr(list(value))}"
    return f"a {type(value).__name__}"


class _Context:
    """Where a study came from: prefixes messages and maps paths to lines."""

    def __init__(self, source: str, lines: dict | None = None, overridden: set | None = None):
        self.source = source
        self.lines = lines or {}
        self.overridden = overridden or set()

    def where(self, path: tuple) -> str:
        if not path:
            return ""
        if any(path[:len(p)] == p for p in self.overridden):
            return f"{_fmt(path)} (from overrides): "
        for cut in range(len(path), 0, -1):
            if path[:cut] in self.lines:
                return f"{_fmt(path)} (line {self.lines[path[:cut]]}): "
        return f"{_fmt(path)}: "

    def fail(self, path: tuple, message: str) -> NoReturn:
        raise StudyError(f"{self.source}: {self.where(path)}{message}")

    def unknown(self, path: tuple, key: Any, allowed: tuple | list, what: str = "key") -> NoReturn:
        near = difflib.get_close_matches(str(key), list(allowed), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        self.fail(path, f"unknown {what} {key!r}; {hint}Allowed: {', '.join(allowed)}")


# ---------------------------------------------------------------- primitives
_SCALARS = frozenset({float, int, str, bool, type(None)})
"""Leaf types tested first (the abstract-class checks below cost ten times more)."""


def _map_leaves(value: Any, leaf: Any) -> Any:
    """A copy of a tree (mappings to dicts, tuples to lists) with ``leaf`` applied to every leaf."""
    if type(value) in _SCALARS:
        return leaf(value)
    if isinstance(value, Mapping):
        return {k: _map_leaves(v, leaf) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_map_leaves(v, leaf) for v in value]
    return leaf(value)


def _plain(value: Any) -> Any:
    """Mappings to dicts, tuples to lists, numpy scalars to Python numbers."""
    return _map_leaves(value, lambda x: x.item() if isinstance(x, np.generic) else x)


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _hash(obj: Any) -> str:
    return hashlib.sha256(_canonical(obj).encode()).hexdigest()[:ID_HEX_DIGITS]


def _is_real(value: Any) -> bool:
    kind = type(value)
    if kind is float or kind is int:
        return True
    return kind is not bool and isinstance(value, numbers.Real) and not isinstance(value, np.bool_)


def is_int(value: Any) -> bool:
    kind = type(value)
    if kind is int:
        return True
    return kind is not bool and isinstance(value, numbers.Integral) and not isinstance(value, np.bool_)


def real(ctx: _Context, path: tuple, value: Any, *, expected: str, example: str,
          words: tuple[str, ...] = ()) -> float:
    """A finite real number as float (not bool, nan or inf), else fail."""
    also = "".join(f" or {w!r}" for w in words)
    if not _is_real(value):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (remove the quotes)"
            except ValueError:
                pass
        ctx.fail(path, f"expected {expected}{also}, got {describe(value)}; write e.g. {example}{hint}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        ctx.fail(path, f"got {describe(value)}, which is not finite; expected {expected}{also}, "
                       f"e.g. {example}")
    return x


def _check_leaf(ctx: _Context, path: tuple, group: str, key: str, value: Any, *,
                numbers_only: bool = False) -> Any:
    """Validate one leaf of the case tree; numbers come back as float."""
    leaf = _CASE_SCHEMA[group][key]
    if leaf.rule == "schedule":
        return _check_schedule(ctx, path, value)
    if leaf.rule == _CHOICE_RULE:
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
    return int(x) if leaf.rule == _INTEGER_RULE else x


def _check_schedule(ctx: _Context, path: tuple, value: Any) -> list[list[float]]:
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


def _check_group(ctx: _Context, path: tuple, group: str, value: Any) -> dict:
    """Validate a partial mapping of one case group (keys and values)."""
    if not isinstance(value, Mapping):
        first = next(iter(NOMINAL_CASE[group]))
        ctx.fail(path, f"expected a mapping of {group} keys, got {describe(value)}; "
                       f"write e.g. {{{first}: {_example(group, first)}}}")
    allowed = tuple(_CASE_SCHEMA[group])
    out = {}
    for key, item in flat_group(group, value).items():
        where = path + tuple(str(key).split("."))
        if key in SUBGROUPS.get(group, ()):
            first = next(k for k in allowed if k.startswith(f"{key}."))
            ctx.fail(where, f"{group}.{key} is a group of keys, got {describe(item)}; write e.g. "
                            f"{key}: {{{first.split('.', 1)[1]}: {_example(group, first)}}}")
        if key not in _CASE_SCHEMA[group]:
            _not_a_belief(ctx, where, group, key)
            ctx.unknown(where, key, allowed)
        out[key] = _check_leaf(ctx, where, group, key, item)
    if group == "engine" and all(k in out for k in ENGINE_ALTERNATIVES):
        ctx.fail(path, "give either engine.thrust or engine.schedule, not both; remove one of them")
    return out


def _not_a_belief(ctx: _Context, path: tuple, group: str, key: str) -> None:
    if group == "controller" and key == "aircraft.CY_dm":
        ctx.fail(path, "controller.aircraft.CY_dm is not a belief: the design takes CY_dm as 0 (the "
                       "simplified model); vary aircraft.CY_dm, the plant's, instead")


def _check_tree(ctx: _Context, path: tuple, value: Any) -> dict:
    """Validate a partial case tree ({group: {key: value}})."""
    if not isinstance(value, Mapping):
        ctx.fail(path, f"expected a mapping of case groups, got {describe(value)}; "
                       f"write e.g. {{initial: {{q: 0.0}}}}")
    out = {}
    for group, sub in value.items():
        if group not in _CASE_SCHEMA:
            ctx.unknown(path + (group,), group, tuple(_CASE_SCHEMA), what="group")
        out[group] = _check_group(ctx, path + (group,), group, sub)
    return out


def _check_path(ctx: _Context, ypath: tuple, key: Any, *, leaf_only: bool = False) -> tuple[str, str | None]:
    """Parse a dotted path (``group`` or ``group.key``) used as an axis name."""
    all_leaves = [f"{g}.{k}" for g in _CASE_SCHEMA for k in _CASE_SCHEMA[g]]
    if not isinstance(key, str):
        ctx.fail(ypath, f"expected a dotted path such as 'aircraft.mass', got {describe(key)}")
    parts = key.split(".", 1)
    group = parts[0]
    if group not in _CASE_SCHEMA:
        near = difflib.get_close_matches(group, list(_CASE_SCHEMA), n=1)
        if not near and len(parts) == 1:
            near = [p for p in all_leaves if p.split(".")[1] == group][:1]
        hint = f"did you mean {near[0]!r}? " if near else ""
        ctx.fail(ypath, f"unknown group {group!r}; {hint}Allowed groups: {', '.join(_CASE_SCHEMA)}")
    sub = parts[1] if len(parts) == 2 else None
    if sub is not None and sub not in _CASE_SCHEMA[group]:
        if sub in SUBGROUPS.get(group, ()):
            leaves = [f"{group}.{k}" for k in _CASE_SCHEMA[group] if k.startswith(sub + ".")]
            ctx.fail(ypath, f"{key!r} is a group of keys, not an axis; vary its leaves, e.g. "
                            f"{', '.join(leaves[:3])}")
        _not_a_belief(ctx, ypath, group, sub)
        ctx.unknown(ypath, sub, tuple(_CASE_SCHEMA[group]))
    if leaf_only and sub is not None and (group, sub) == SEED_LEAF:
        ctx.fail(ypath, f"{key!r} is a whole-number seed and cannot be sampled from a range; "
                        f"use seeds: {{n: 50, first: 1}} (or a grid of seeds) instead")
    if leaf_only and (sub is None or _CASE_SCHEMA[group][sub].rule in ("schedule", _CHOICE_RULE)):
        numeric = [p for p in all_leaves if p.startswith(group + ".") and p != "engine.schedule"
                   and _CASE_SCHEMA[group][p.split(".", 1)[1]].rule not in (_CHOICE_RULE, _INTEGER_RULE)]
        ctx.fail(ypath, f"{key!r} is not a numeric leaf; sample ranges need group.key of a number, "
                        f"e.g. {', '.join(numeric[:3])}")
    return group, sub


def _check_axis_value(ctx: _Context, ypath: tuple, target: tuple[str, str | None], value: Any) -> Any:
    """A leaf value, or for a group-level axis the validated partial mapping."""
    group, key = target
    if key is not None:
        return _check_leaf(ctx, ypath, group, key, value)
    return _check_group(ctx, ypath, group, value)


def _resolved_axis_value(target: tuple[str, str | None], value: Any) -> Any:
    """What an axis value sets: a leaf value, or the full group merged over nominal."""
    return merge_case({target[0]: value})[target[0]] if target[1] is None else value


def _conflict(a: tuple[str, str | None], b: tuple[str, str | None]) -> bool:
    if a[0] != b[0]:
        return False
    if a[1] is None or b[1] is None or a[1] == b[1]:
        return True
    return a[0] == "engine" and {a[1], b[1]} == set(ENGINE_ALTERNATIVES)


# ---------------------------------------------------------------- axes
@dataclass(frozen=True)
class _Axis:
    """One factor of the product: each value is a list of assignments."""

    values: list  # list of list of (target, value, origin ypath)


def _check_list(ctx: _Context, ypath: tuple, value: Any, what: str) -> list:
    if not isinstance(value, (list, tuple)):
        ctx.fail(ypath, f"expected a list of values for {what}, got {describe(value)}; write e.g. [a, b, c]")
    if not value:
        ctx.fail(ypath, f"empty list; give at least one value for {what}, or remove the entry")
    return list(value)


def _no_repeats(ctx: _Context, ypath: tuple, keys: list[str]) -> None:
    seen: dict[str, int] = {}
    for i, k in enumerate(keys):
        if k in seen:
            ctx.fail(ypath + (i,), f"value repeats {_fmt(ypath + (seen[k],))}; every value of an axis "
                                   f"must differ: remove the repeat")
        seen[k] = i


def _grid_axes(ctx: _Context, grid: Any, claimed: list) -> tuple[list[_Axis], dict]:
    if grid is None:
        return [], {}
    if not isinstance(grid, Mapping):
        ctx.fail(("grid",), f"expected a mapping of dotted path -> list of values, got {describe(grid)}; "
                            f"write e.g. grid: {{aircraft.mass: [9207, 9300, 9393]}}")
    axes, shown = [], {}
    for key, raw in grid.items():
        ypath = ("grid", key)
        target = _check_path(ctx, ypath, key)
        _claim(ctx, ypath, target, claimed)
        items = _check_list(ctx, ypath, raw, key)
        values = [_check_axis_value(ctx, ypath + (i,), target, v) for i, v in enumerate(items)]
        _no_repeats(ctx, ypath, [_canonical(_resolved_axis_value(target, v)) for v in values])
        axes.append(_Axis([[(target, _resolved_axis_value(target, v), ypath + (i,))]
                           for i, v in enumerate(values)]))
        shown[key] = values
    return axes, shown


def _claim(ctx: _Context, ypath: tuple, target: tuple, claimed: list) -> None:
    for other, where in claimed:
        if _conflict(target, other):
            if target[1] != other[1] and target[1] is not None and other[1] is not None:
                ctx.fail(ypath, f"engine.thrust and engine.schedule are alternatives and "
                                f"{_fmt(where)} already varies the other; vary only one of them")
            ctx.fail(ypath, f"overlaps {_fmt(where)}: an input may vary along one axis only; "
                            f"merge the two into one axis or remove one")
    claimed.append((target, ypath))


def _zip_axis(ctx: _Context, zipped: Any, claimed: list) -> tuple[list[_Axis], dict]:
    if zipped is None:
        return [], {}
    if not isinstance(zipped, Mapping):
        ctx.fail(("zip",), f"expected a mapping of dotted path -> list of values, got {describe(zipped)}; "
                           f"write e.g. zip: {{aircraft.mass: [9207, 9393], engine.thrust: [44748, 45652]}}")
    if not zipped:
        return [], {}
    columns, first = {}, None
    for key, raw in zipped.items():
        ypath = ("zip", key)
        target = _check_path(ctx, ypath, key)
        _claim(ctx, ypath, target, claimed)
        items = _check_list(ctx, ypath, raw, key)
        if first is None:
            first = (key, len(items))
        elif len(items) != first[1]:
            ctx.fail(ypath, f"has {len(items)} values but zip.{first[0]} has {first[1]}; "
                            f"all zip lists must have the same length")
        columns[key] = (target, [_check_axis_value(ctx, ypath + (i,), target, v) for i, v in enumerate(items)])
    n = first[1]
    rows = [[(t, _resolved_axis_value(t, vals[i]), ("zip", key, i)) for key, (t, vals) in columns.items()]
            for i in range(n)]
    label = "zip(" + ", ".join(columns) + ")"
    _no_repeats(ctx, ("zip", first[0]), [_canonical([v for _, v, _ in row]) for row in rows])
    shown = {label: [tuple(vals[i] for _, vals in columns.values()) for i in range(n)]}
    return [_Axis(rows)], shown


def _sample_unit(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """Points in the unit cube, shape (n, d): uniform, or Latin hypercube.

    LHS puts exactly one point in each of the n equal bins of every dimension,
    with an independent random permutation of the bins per dimension.
    """
    rng = np.random.default_rng(seed)
    if method == "uniform":
        return rng.random((n, d))
    unit = np.empty((n, d))
    for j in range(d):
        unit[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return unit


def _sample_axis(ctx: _Context, sample: Any, claimed: list) -> tuple[list[_Axis], dict]:
    if sample is None:
        return [], {}
    ypath = ("sample",)
    example = "{method: lhs, n: 100, seed: 7, ranges: {aircraft.mass: [9200, 9400]}}"
    if not isinstance(sample, Mapping):
        ctx.fail(ypath, f"expected a mapping, got {describe(sample)}; write e.g. sample: {example}")
    for key in sample:
        if key not in SAMPLE_KEYS:
            ctx.unknown(ypath + (key,), key, SAMPLE_KEYS)
    for key in SAMPLE_KEYS:
        if key not in sample:
            ctx.fail(ypath, f"missing key {key!r}; a sample needs {', '.join(SAMPLE_KEYS)}, e.g. {example}")
    method = sample["method"]
    if method not in SAMPLE_METHODS:
        if isinstance(method, str):
            ctx.unknown(ypath + ("method",), method, SAMPLE_METHODS, what="method")
        ctx.fail(ypath + ("method",), f"expected one of {', '.join(SAMPLE_METHODS)}, got {describe(method)}")
    n, seed = sample["n"], sample["seed"]
    if not is_int(n) or n <= 0:
        ctx.fail(ypath + ("n",), f"expected a positive whole number of points, got {describe(n)}; write e.g. n: 100")
    if n > MAX_CASES:
        ctx.fail(ypath + ("n",), f"{n} points is more than the {MAX_CASES} cases a study may have; "
                                 f"reduce n")
    if not is_int(seed) or seed < 0:
        ctx.fail(ypath + ("seed",), f"expected a whole number >= 0, got {describe(seed)}; write e.g. seed: 7")
    ranges = sample["ranges"]
    rpath = ypath + ("ranges",)
    if not isinstance(ranges, Mapping) or not ranges:
        ctx.fail(rpath, f"expected a non-empty mapping of dotted path -> [low, high], got {describe(ranges)}; "
                        f"write e.g. ranges: {{aircraft.mass: [9200, 9400]}}")
    targets, lows, highs = [], [], []
    for key, bounds in ranges.items():
        kpath = rpath + (key,)
        target = _check_path(ctx, kpath, key, leaf_only=True)
        _claim(ctx, kpath, target, claimed)
        if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
            ctx.fail(kpath, f"expected [low, high], got {describe(bounds)}; write e.g. [9200, 9400]")
        lo, hi = (_check_leaf(ctx, kpath + (i,), *target, b, numbers_only=True) for i, b in enumerate(bounds))
        if not lo < hi:
            ctx.fail(kpath, f"low {lo!r} is not below high {hi!r}; write [low, high] with low < high")
        targets.append((key, target))
        lows.append(lo)
        highs.append(hi)
    if method in ("sobol", "morris"):
        from .sensitivity import check_design_size, design

        problem = check_design_size(method, int(n), len(targets))
        if problem:
            ctx.fail(ypath + ("n",), problem)
        points = design(method, int(n), int(seed), [(lo, hi) for lo, hi in zip(lows, highs)])
        # a point two Morris trajectories share is one case (the analysis maps rows to cases)
        points = points[np.sort(np.unique(points, axis=0, return_index=True)[1])]
    else:
        unit = _sample_unit(method, int(n), len(targets), int(seed))
        points = np.asarray(lows) + unit * (np.asarray(highs) - np.asarray(lows))
    rows = [[(t, float(points[i, j]), rpath + (key,)) for j, (key, t) in enumerate(targets)]
            for i in range(len(points))]
    shown = {key: [float(x) for x in points[:, j]] for j, (key, _) in enumerate(targets)}
    return [_Axis(rows)], shown


def _seeds_axis(ctx: _Context, seeds: Any, claimed: list) -> tuple[list[_Axis], dict]:
    """``seeds: N`` or ``seeds: {n: N, first: F}``: the turbulence seeds F .. F + N - 1 (fastest axis)."""
    if seeds is None:
        return [], {}
    ypath = ("seeds",)
    example = "seeds: {n: 50, first: 1}"
    if is_int(seeds):
        seeds = {"n": seeds}
    if not isinstance(seeds, Mapping):
        ctx.fail(ypath, f"expected a number of seeds or a mapping with n (and first), got {describe(seeds)}; "
                        f"write e.g. {example}")
    for key in seeds:
        if key not in SEEDS_KEYS:
            ctx.unknown(ypath + (key,), key, SEEDS_KEYS)
    n, first = seeds.get("n"), seeds.get("first", 1)
    if not is_int(n) or n <= 0:
        ctx.fail(ypath + ("n",), f"expected a positive whole number of seeds, got {describe(n)}; write e.g. {example}")
    if n > MAX_CASES:
        ctx.fail(ypath + ("n",), f"{n} seeds is more than the {MAX_CASES} cases a study may have; reduce n")
    if not is_int(first) or first < 0:
        ctx.fail(ypath + ("first",), f"expected a whole number >= 0, got {describe(first)}; write e.g. {example}")
    _claim(ctx, ypath, SEED_LEAF, claimed)
    values = [int(first) + i for i in range(int(n))]
    key = ".".join(SEED_LEAF)
    return [_Axis([[(SEED_LEAF, v, ypath)] for v in values])], {key: values}


# ---------------------------------------------------------------- sections
def _check_name(ctx: _Context, data: Mapping) -> str:
    if "name" not in data:
        ctx.fail((), "missing required key 'name'; add e.g. name: my_study (it names results/<name>/)")
    name = data["name"]
    if isinstance(name, (numbers.Real, _dt.date)) and not isinstance(name, bool):
        text = str(name)
        quoted = text if NAME_PATTERN.fullmatch(text) else re.sub(r"[^A-Za-z0-9_-]+", "_", text)
        ctx.fail(("name",), f"expected text, got {describe(name)} (YAML reads an unquoted {text} as a "
                            f"{'date' if isinstance(name, _dt.date) else 'number'}); quote it: "
                            f"name: \"{quoted}\"")
    if isinstance(name, str) and len(name) > MAX_NAME_LENGTH:
        ctx.fail(("name",), f"the name has {len(name)} characters, more than {MAX_NAME_LENGTH} (it names "
                            f"the results directory); write a shorter name")
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        safe = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") if isinstance(name, str) else ""
        shown = repr(name) if isinstance(name, str) else describe(name)
        ctx.fail(("name",), f"unsafe name {shown}: only letters, digits, '_' and '-' are allowed "
                            f"(it names the results directory); write e.g. name: {safe or 'my_study'}")
    return name


def _check_models(ctx: _Context, value: Any) -> tuple[str, ...]:
    if value is None:
        return tuple(MODELS)
    items = _check_list(ctx, ("models",), value, "models")
    seen = set()
    for i, item in enumerate(items):
        if item not in MODELS:
            if isinstance(item, str):
                ctx.unknown(("models", i), item, MODELS, what="model")
            ctx.fail(("models", i), f"expected a model name ({', '.join(MODELS)}), got {describe(item)}")
        if item in seen:
            ctx.fail(("models", i), f"model {item!r} is listed twice; list each model once")
        seen.add(item)
    return tuple(m for m in MODELS if m in seen)


def _check_adequacy(ctx: _Context, value: Any) -> tuple[dict, tuple[str, ...], bool]:
    tolerances = dict(DEFAULT_TOLERANCES)
    if value is None:
        return tolerances, DEFAULT_CHANNELS, True
    ypath = ("adequacy",)
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping with {', '.join(ADEQUACY_KEYS)}, got {describe(value)}; "
                        f"write e.g. adequacy: {{tolerances: {{theta_deg: 1.5}}}}")
    for key in value:
        if key not in ADEQUACY_KEYS:
            ctx.unknown(ypath + (key,), key, ADEQUACY_KEYS)
    enabled = value.get("enabled", True)
    if not isinstance(enabled, (bool, np.bool_)):
        ctx.fail(ypath + ("enabled",), f"expected true or false, got {describe(enabled)}; write "
                                       f"adequacy: {{enabled: false}} to run the models without the "
                                       f"adequacy metrics")
    enabled = bool(enabled)
    given = value.get("tolerances")
    if given is not None:
        if not isinstance(given, Mapping):
            ctx.fail(ypath + ("tolerances",), f"expected a mapping of tolerance -> number, got {describe(given)}; "
                                              f"write e.g. {{theta_deg: 1.5}}")
        for key, tol in given.items():
            tpath = ypath + ("tolerances", key)
            if key not in DEFAULT_TOLERANCES:
                ctx.unknown(tpath, key, tuple(DEFAULT_TOLERANCES))
            x = real(ctx, tpath, tol, expected="a positive number", example=repr(DEFAULT_TOLERANCES[key]))
            if x <= 0:
                ctx.fail(tpath, f"got {describe(tol)}; expected a positive number, e.g. {DEFAULT_TOLERANCES[key]!r}")
            tolerances[key] = x
    channels = value.get("channels")
    if channels is None:
        return tolerances, DEFAULT_CHANNELS, enabled
    cpath = ypath + ("channels",)
    items = _check_list(ctx, cpath, channels, "adequacy.channels")
    for i, item in enumerate(items):
        if item not in CHANNELS:
            if isinstance(item, str):
                ctx.unknown(cpath + (i,), item, CHANNELS, what="channel")
            ctx.fail(cpath + (i,), f"expected a channel name ({', '.join(CHANNELS)}), got {describe(item)}")
        if item in items[:i]:
            ctx.fail(cpath + (i,), f"channel {item!r} is listed twice; list each channel once")
    return tolerances, tuple(items), enabled


def _check_case(ctx: _Context, index: int, tree: dict, origins: dict) -> None:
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


def _floatify(value: Any) -> Any:
    """Integers to floats throughout a tree, so 9300 and 9300.0 hash alike (whole-number leaves stay int)."""
    tree = _map_leaves(value, lambda x: float(x) if _is_real(x) else x)
    for group, sub in tree.items():
        for key, item in sub.items():
            if _is_real(item) and getattr(_CASE_SCHEMA.get(group, {}).get(key), "rule", "") == _INTEGER_RULE:
                sub[key] = int(item)
    return tree


def _flatten(tree: dict) -> dict:
    from clfstudy.inputs import flatten

    return flatten(tree, _CASE_SCHEMA)


# ---------------------------------------------------------------- public API
@dataclass(frozen=True)
class Case:
    """One fully resolved case of a study.

    Attributes
    ----------
    case_id : str
        16 hex digits: SHA-256 of the canonical JSON of ``{"tree": tree}`` (sorted
        keys, numbers as float repr): the same case has the same id in every version
        of the code (what code computed a run is recorded beside it:
        :mod:`clfstudy.version`).
    index : int
        Position in the expansion order, from 0.
    tree : dict
        The full case tree (nominal <- base <- simulation <- axis values), numbers
        as float; the engine group holds exactly one of ``thrust``, ``schedule``.
    inputs : dict
        ``{"group.key": value}`` for every leaf of the leaf table, the same keys for
        every study (:func:`clfstudy.inputs.flatten`): numbers as float, a leaf given as
        a word (``ref``, ``trim``) as None plus ``<key>_mode`` (the word, or ``given``),
        the thrust schedule as a list of ``[t, P]`` (None when constant) and
        ``engine.thrust`` the initial thrust.
    """

    case_id: str
    index: int
    tree: dict
    inputs: dict

    def __hash__(self) -> int:
        return hash(self.case_id)


@dataclass(frozen=True)
class Study:
    """A validated, expanded study.

    Attributes
    ----------
    name, description : str
        From the study file; ``name`` matches ``[A-Za-z0-9_-]+``.
    source_text : str
        The YAML as given.
    path : str or None
        The file it came from, if any.
    cases : tuple of Case
        In expansion order: grid axes in given order (the first slowest), then
        the zip axis, then the sample points, then the ``seeds`` (fastest).
    axes : dict
        What varies, in order: ``{"group.key": [values]}`` per grid axis (for
        a group-level axis ``{"group": [mappings as given]}``), one
        ``{"zip(p1, p2)": [(v1, v2), ...]}`` for the zip axis, and
        ``{"group.key": [n sampled values]}`` per sampled range, then
        ``{"atmosphere.turbulence.seed": [seeds]}`` for ``seeds``.  Numbers as float
        (seeds as int).
    models : tuple of str
        Models run per case, in registry order (:data:`clfstudy.trajectory.MODELS`).
    tolerances : dict
        :data:`DEFAULT_TOLERANCES` overridden by ``adequacy.tolerances``.
    channels : tuple of str
        Adequacy verdict channels.
    study_hash : str
        16 hex digits over the case ids, models, tolerances, channels and ``adequacy`` (and the
        ``refine`` and ``sensitivity`` blocks when given).
    refine : clfstudy.refine.RefineSpec or None
        The ``refine`` block: boundary refinement after the grid.
    sensitivity : clfstudy.sensitivity.SensitivitySpec or None
        The ``sensitivity`` block: indices of the ``sample`` design.
    adequacy : bool
        ``adequacy.enabled``: False runs the models without the adequacy metrics (no
        ``pairs.parquet``).
    """

    name: str
    description: str
    source_text: str
    path: str | None
    cases: tuple[Case, ...]
    axes: dict
    models: tuple[str, ...]
    tolerances: dict
    channels: tuple[str, ...]
    study_hash: str
    adequacy: bool = True
    refine: Any = None
    sensitivity: Any = None

    def __hash__(self) -> int:
        return hash(self.study_hash)


def study_from_mapping(data: dict, *, source: str = "<mapping>", source_text: str = "") -> Study:
    """Validate and expand a study given as a mapping (the parsed YAML).

    Parameters
    ----------
    data : mapping
        The top-level study mapping (keys ``name``, ``description``, ``base``,
        ``grid``, ``zip``, ``sample``, ``models``, ``simulation``, ``adequacy``).
    source : str, optional
        Prefix of error messages (a file name).
    source_text : str, optional
        Text stored as :attr:`Study.source_text`; when empty, ``data`` dumped
        as YAML.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        On the first problem found; nothing is returned unless every case is valid.
    """
    return _build(data, _Context(source), source_text=source_text, path=None)


def check_case(case: Mapping[str, Any] | None, *, source: str = "case") -> dict:
    """Validate a partial case tree with the rules of the study file; return the full tree.

    Parameters
    ----------
    case : mapping or None
        ``{group: {key: value}}`` over the nominal case (the ``base`` of a study file),
        e.g. ``{"aircraft": {"CY_dm": 0.3}}``; None is the nominal case.
    source : str, optional
        Prefix of error messages.

    Returns
    -------
    dict
        The full case tree (nominal merged with ``case``), numbers as float.

    Raises
    ------
    StudyError
        With the same message as the study file would get, e.g. ``case: aircraft.CY_dmm:
        unknown key 'CY_dmm'; did you mean 'CY_dm'? ...``.
    """
    ctx = _Context(source)
    given = _check_tree(ctx, (), {} if case is None else case)
    tree = _floatify(merge_case(given))
    origins = {f"{g}.{k}": (g, k) for g, sub in given.items() for k in sub}
    _check_case(ctx, 0, tree, origins)
    return tree


def parse_study(text: str, *, source: str = "<string>") -> Study:
    """Validate and expand a study given as YAML text (safe loader only).

    Parameters
    ----------
    text : str
        The YAML document.
    source : str, optional
        Prefix of error messages (a file name).

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        On YAML syntax errors (with their line) and on any invalid input.
    """
    data, lines = _load_yaml(text, source)
    return _build(data, _Context(source, lines), source_text=text, path=None)


def load_study(path, *, overrides: dict | None = None) -> Study:
    """Read, validate and expand a study file.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML study file.
    overrides : mapping, optional
        Merged over the file's top-level mapping before validation: a mapping
        merges key by key (recursively), anything else replaces, e.g.
        ``{"simulation": {"t_end": 10.0}}`` or ``{"name": "robust_short"}``.
        Errors in overridden entries say ``(from overrides)``.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        When the file is missing or unreadable, is not UTF-8 YAML, or the study is invalid.
    """
    source = str(path)
    text = _read_study_file(path, source)
    data, lines = _load_yaml(text, source)
    overridden: set = set()
    if overrides:
        if not isinstance(data, Mapping):
            _Context(source).fail((), _top_level_message(data))
        if not isinstance(overrides, Mapping):
            raise StudyError(f"{source}: overrides must be a mapping, got {describe(overrides)}")
        data = _deep_merge(data, overrides, (), overridden)
        # the stored study must be the one that ran: the file text, then what overrode it
        text = text.rstrip("\n") + "\n# overrides applied by the caller:\n# " + \
            yaml.safe_dump(overrides, default_flow_style=True, sort_keys=False).strip() + "\n"
    return _build(data, _Context(source, lines, overridden), source_text=text, path=source)


# ---------------------------------------------------------------- loading
_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def _read_study_file(path, source: str) -> str:
    """The text of a study file: a regular file of at most :data:`MAX_STUDY_BYTES`, UTF-8.

    Opened without blocking (a FIFO does not wait for a writer) and checked with
    ``fstat`` before anything is read, so a device or a pipe is refused at once.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise StudyError(f"{source}: cannot read the study file: no such file; check the path") from None
    except IsADirectoryError:
        raise StudyError(f"{source}: is a directory, not a study file; give the path of a .yaml file") from None
    except OSError as exc:
        raise StudyError(f"{source}: cannot read the study file: {exc.strerror or exc}; "
                         f"check the path and its permissions") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = next((what for test, what in _FILE_KINDS if test(info.st_mode)), "not a regular file")
            if kind == "a directory":
                raise StudyError(f"{source}: is a directory, not a study file; give the path of a .yaml file")
            raise StudyError(f"{source}: is {kind}, not a regular file; give the path of a .yaml file")
        if info.st_size > MAX_STUDY_BYTES:
            raise StudyError(f"{source}: the file has {info.st_size / 1e6:.1f} MB, more than the "
                             f"{MAX_STUDY_BYTES / 1e6:.1f} MB a study file may have; describe the cases "
                             f"with fewer values (grid axes multiply; sample: draws n points)")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= MAX_STUDY_BYTES:  # the size may grow while we read
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > MAX_STUDY_BYTES:
            raise StudyError(f"{source}: the file grew past {MAX_STUDY_BYTES / 1e6:.1f} MB while it was "
                             f"read; a study file may have at most that")
    except OSError as exc:
        raise StudyError(f"{source}: cannot read the study file: {exc.strerror or exc}; "
                         f"check the path and its permissions") from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StudyError(f"{source}: cannot read the study file: not UTF-8 text (byte {exc.start}); "
                         f"save it as UTF-8") from None


_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when present: faster, not recursive


class _StudyLoader(_BaseLoader):
    """The safe loader, also reading ``1e-7`` (no dot) as a float, as YAML 1.2 does."""


_StudyLoader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_StudyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))

_LONG_INTEGER = re.compile(r"[-+]?[0-9_]{%d,}" % (MAX_INTEGER_DIGITS + 1))
_OPEN_EVENTS = (yaml.MappingStartEvent, yaml.SequenceStartEvent)
_CLOSE_EVENTS = (yaml.MappingEndEvent, yaml.SequenceEndEvent)


def _yaml_failure(exc: yaml.YAMLError, source: str) -> StudyError:
    """The study's own error for an error of the YAML library."""
    if isinstance(exc, yaml.constructor.ConstructorError):
        if "unhashable" in (exc.problem or ""):
            return StudyError(f"{source}: unsupported YAML{_mark(exc)}: a key is a list or a mapping; "
                              f"keys must be plain words such as aircraft.mass")
        return StudyError(f"{source}: unsupported YAML{_mark(exc)}: {_problem(exc)}; "
                          f"use plain YAML (no tags such as !!python/...)")
    if isinstance(exc, yaml.MarkedYAMLError):
        return StudyError(f"{source}: YAML syntax error{_mark(exc)}: {_problem(exc)}; "
                          f"fix the YAML there")
    return StudyError(f"{source}: YAML error: {exc}; fix the YAML")


class _Frame:
    """An open collection of the event stream: what its next node is."""

    __slots__ = ("is_map", "expect_key", "key", "items", "axis")

    def __init__(self, is_map: bool, axis: bool = False):
        self.is_map, self.expect_key, self.key, self.items, self.axis = is_map, True, None, 0, axis


def _check_shape(text: str, source: str) -> None:
    """Refuse, from the event stream (no tree is built), YAML nested deeper than
    :data:`MAX_DEPTH`, plain integers longer than :data:`MAX_INTEGER_DIGITS` digits and a
    study of more than :data:`MAX_CASES` cases.

    The cases are counted as the lists of ``grid``, ``zip`` (its first list) and
    ``sample.n`` go by, and the stream stops as soon as their product is too large:
    no value is built or checked first.  Lists given by an alias are counted later,
    by :func:`_count_cases`.
    """
    loader = _StudyLoader(text)
    stack: list[_Frame] = []
    done = 1          # product of the finished axes
    first_zip = [True]

    def too_many(n: int, line: int) -> None:
        raise StudyError(f"{source}: line {line}: the study expands to more than {MAX_CASES} cases "
                         f"(counted {n} so far); reduce the axes or sample.n")

    try:
        while loader.check_event():
            event = loader.get_event()
            if type(event) is yaml.ScalarEvent and stack and not stack[-1].is_map:
                # the hot path: an item of a list (most of a large study)
                parent = stack[-1]
                parent.items += 1
                if parent.axis and done * parent.items > MAX_CASES:
                    too_many(done * parent.items, event.start_mark.line + 1)
                if not (event.implicit[0] and _LONG_INTEGER.fullmatch(event.value)):
                    continue
                parent.items -= 1  # counted again below, where the long number is refused
            line = event.start_mark.line + 1
            if isinstance(event, _CLOSE_EVENTS):
                frame = stack.pop()
                if frame.axis:
                    done *= max(1, frame.items)
                continue
            if not isinstance(event, (*_OPEN_EVENTS, yaml.ScalarEvent, yaml.AliasEvent)):
                continue
            is_key = False
            path = tuple(f.key for f in stack)  # the keys above this node
            if stack:
                parent = stack[-1]
                if parent.is_map:
                    is_key = parent.expect_key
                    parent.expect_key = not parent.expect_key
                else:
                    parent.items += 1
                    if parent.axis and done * parent.items > MAX_CASES:
                        too_many(done * parent.items, line)
            if isinstance(event, yaml.ScalarEvent):
                if event.implicit[0] and _LONG_INTEGER.fullmatch(event.value):
                    digits = sum(ch.isdigit() for ch in event.value)
                    raise StudyError(f"{source}: line {line}: a whole number of {digits} digits; numbers "
                                     f"have at most {MAX_INTEGER_DIGITS} digits: write it with an exponent "
                                     f"(e.g. 1.5e+20) or check the value")
                if is_key:
                    stack[-1].key = event.value
                elif path == ("sample", "n") and event.implicit[0] and event.value.isdigit():
                    if done * int(event.value) > MAX_CASES:
                        too_many(done * int(event.value), line)
                    done *= max(1, int(event.value))
            elif isinstance(event, _OPEN_EVENTS):
                if len(stack) >= MAX_DEPTH:
                    raise StudyError(f"{source}: line {line}: the YAML is nested more than {MAX_DEPTH} "
                                     f"levels deep; a study needs fewer than 10")
                axis = (isinstance(event, yaml.SequenceStartEvent) and len(path) == 2 and not is_key
                        and (path[0] == "grid" or (path[0] == "zip" and first_zip[0])))
                if axis and path[0] == "zip":
                    first_zip[0] = False
                stack.append(_Frame(isinstance(event, yaml.MappingStartEvent), axis=axis))
    except yaml.YAMLError as exc:
        raise _yaml_failure(exc, source) from None
    finally:
        loader.dispose()


def _load_yaml(text: str, source: str) -> tuple[Any, dict]:
    """Parse one YAML document; return the data and ``{path tuple: line}``."""
    if not isinstance(text, str):
        raise StudyError(f"{source}: expected YAML text (str), got {describe(text)}")
    _check_shape(text, source)
    loader = _StudyLoader(text)
    try:
        node = loader.get_single_node()
        lines: dict = {}
        if node is not None:
            # Before construction: constructing a mapping flattens its merge keys (<<: *x)
            # into it, which would make an override of a merged key look like a duplicate.
            _line_map(loader, node, (), lines, source, set())
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as exc:
        raise _yaml_failure(exc, source) from None
    finally:
        loader.dispose()
    return data, lines


def _mark(exc: yaml.MarkedYAMLError) -> str:
    mark = exc.problem_mark or exc.context_mark
    return f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""


def _problem(exc: yaml.MarkedYAMLError) -> str:
    return "; ".join(p for p in (exc.context, exc.problem) if p)


def _line_map(loader, node, path: tuple, out: dict, source: str, visited: set) -> None:
    # An aliased node is walked once only (its other paths fall back to the
    # alias's line): this keeps recursive aliases and alias bombs linear.
    if id(node) in visited:
        return
    visited.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first: dict = {}
        for knode, vnode in node.value:
            if not isinstance(knode, yaml.ScalarNode) or knode.tag == "tag:yaml.org,2002:merge":
                continue
            key = loader.construct_object(knode, deep=True)
            line = knode.start_mark.line + 1
            if key in first:
                raise StudyError(f"{source}: {_fmt(path + (key,))} (line {line}): duplicate key {key!r} "
                                 f"(first at line {first[key]}); keep only one")
            first[key] = line
            out[path + (key,)] = line
            _line_map(loader, vnode, path + (key,), out, source, visited)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out[path + (i,)] = item.start_mark.line + 1
            _line_map(loader, item, path + (i,), out, source, visited)


def _deep_merge(data: Mapping, overrides: Mapping, path: tuple, touched: set) -> dict:
    out = dict(data)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value, path + (key,), touched)
        else:
            out[key] = copy.deepcopy(value)
            touched.add(path + (key,))
    return out


def _top_level_message(data: Any) -> str:
    return (f"the study must be a mapping with keys such as name, base, grid; got {describe(data)}; "
            f"start the file with e.g. 'name: my_study'")


# ---------------------------------------------------------------- building
def _build(data: Any, ctx: _Context, *, source_text: str, path: str | None) -> Study:
    if not isinstance(data, Mapping):
        ctx.fail((), _top_level_message(data))
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            if key in NOMINAL_CASE:  # a case group at the top level: it belongs under base
                ctx.fail((key,), f"{key!r} is a case group, not a study key; put it under base "
                                 f"(base: {{{key}: {{...}}}}) or vary it in grid (grid: {{{key}.<key>: "
                                 f"[...]}}). Study keys: {', '.join(TOP_LEVEL_KEYS)}")
            ctx.unknown((key,), key, TOP_LEVEL_KEYS)
    name = _check_name(ctx, data)
    description = data.get("description")
    if description is None:
        description = ""
    if not isinstance(description, str):
        ctx.fail(("description",), f"expected text, got {describe(description)}; write e.g. "
                                   f"description: \"mass robustness\"")
    models = _check_models(ctx, data.get("models"))
    tolerances, channels, adequacy = _check_adequacy(ctx, data.get("adequacy"))

    base = _check_tree(ctx, ("base",), data.get("base") or {})
    base_tree = merge_case(base)
    origins = {f"{g}.{k}": ("base", g, k) for g, sub in base.items() for k in sub}
    simulation = data.get("simulation")
    if simulation is not None:
        sim = _check_group(ctx, ("simulation",), "simulation", simulation)
        base_tree = merge_case({"simulation": sim}, base=base_tree)
        origins.update({f"simulation.{k}": ("simulation", k) for k in sim})

    _count_cases(ctx, data)  # before any value of an axis is validated or expanded
    claimed: list = []
    axes: list[_Axis] = []
    shown: dict = {}
    for section in (_grid_axes(ctx, data.get("grid"), claimed), _zip_axis(ctx, data.get("zip"), claimed),
                    _sample_axis(ctx, data.get("sample"), claimed), _seeds_axis(ctx, data.get("seeds"), claimed)):
        axes.extend(section[0])
        shown.update(section[1])

    refine_spec = sensitivity_spec = None
    if data.get("refine") is not None:
        from .refine import check_refine

        refine_spec = check_refine(ctx, data["refine"], grid=data.get("grid"), shown=shown,
                                   models=models, pairs=adequacy)
    if data.get("sensitivity") is not None:
        from .sensitivity import check_sensitivity

        sensitivity_spec = check_sensitivity(ctx, data["sensitivity"], sample=data.get("sample"),
                                             others=bool(data.get("grid") or data.get("zip")),
                                             models=models, pairs=adequacy)
    n_cases = math.prod(len(axis.values) for axis in axes)
    if n_cases > MAX_CASES:
        ctx.fail((), f"the study expands to {n_cases} cases, more than {MAX_CASES}; "
                     f"reduce the axes or sample.n")
    cases, seen = [], {}
    for index, combo in enumerate(itertools.product(*(axis.values for axis in axes))):
        assignments = [a for value in combo for a in value]
        tree, case_origins = _resolve(base_tree, origins, assignments)
        _check_case(ctx, index, tree, case_origins)
        text = _canonical(tree)
        if text in seen:
            ctx.fail((), f"cases {seen[text]} and {index} resolve to the same case tree "
                         f"({_differences(cases[seen[text]][1], assignments)}); "
                         f"remove the values that repeat the other case")
        seen[text] = index
        case_id = _hash({"tree": tree})  # the case alone: the same id in every code version
        inputs = _flatten(tree)
        if refine_spec is not None:
            inputs[REFINE_ROUND] = 0  # a grid case
        cases.append((Case(case_id=case_id, index=index, tree=tree, inputs=inputs), assignments))

    case_list = tuple(case for case, _ in cases)
    size = output_bytes(case_list, models)
    if size > MAX_OUTPUT_BYTES:
        ctx.fail((), f"the study would write about {format_bytes(size)} of trajectories "
                     f"({len(case_list)} cases x {len(models)} models x their output samples x "
                     f"{BYTES_PER_SAMPLE} bytes), more than the {format_bytes(MAX_OUTPUT_BYTES)} limit; "
                     f"use fewer cases or a larger simulation.dt_out")
    identity = {"case_ids": [c.case_id for c in case_list], "models": list(models),
                "tolerances": tolerances, "channels": list(channels), "adequacy": adequacy}
    if refine_spec is not None:  # (absent otherwise: the hashes of other studies are unchanged)
        identity["refine"] = refine_spec.as_dict()
    if sensitivity_spec is not None:
        identity["sensitivity"] = sensitivity_spec.as_dict()
    study_hash = _hash(identity)
    if not source_text:
        source_text = yaml.safe_dump(_plain(data), sort_keys=False)
    return Study(name=name, description=description, source_text=source_text, path=path,
                 cases=case_list, axes=shown, models=models, tolerances=tolerances,
                 channels=channels, study_hash=study_hash, adequacy=adequacy,
                 refine=refine_spec,
                 sensitivity=sensitivity_spec)


def make_case(tree: Mapping[str, Any], index: int, *, extra: Mapping[str, Any] | None = None) -> Case:
    """A case built from a full case tree with the study's id rule (what the grid's cases get).

    Parameters
    ----------
    tree : mapping
        A full, validated case tree (e.g. a grid case's tree with one leaf changed).
    index : int
        Its position in the study.
    extra : mapping, optional
        Inputs beside the leaves (e.g. ``refine_round``), added to ``Case.inputs``.
    """
    tree = _floatify(_plain(tree))
    inputs = _flatten(tree)
    inputs.update(extra or {})
    return Case(case_id=_hash({"tree": tree}), index=index, tree=tree, inputs=inputs)


def format_bytes(n: float) -> str:
    """``n`` bytes as text with a decimal unit (``"3.2 MB"``)."""
    for unit in ("B", "kB", "MB", "GB"):
        if abs(n) < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"


def samples_per_run(case: Case) -> int:
    """Output samples of one run of ``case``: round(t_end / dt_out) + 1."""
    sim = case.tree["simulation"]
    return int(round(sim["t_end"] / sim["dt_out"])) + 1


def output_bytes(cases, models) -> int:
    """Estimated size of the trajectories of ``cases`` x ``models`` on disk [bytes]
    (:data:`BYTES_PER_SAMPLE` per output sample, an upper estimate)."""
    return sum(samples_per_run(c) for c in cases) * len(models) * BYTES_PER_SAMPLE


def _count_cases(ctx: _Context, data: Mapping) -> int:
    """The number of cases, from the lengths of the axis lists alone (values unchecked).

    Refuses a study of more than :data:`MAX_CASES` cases in time linear in the number
    of axes, however long the lists are.  Malformed sections count as one case here;
    their own checks explain them afterwards.
    """
    factors: list[int] = []
    grid, zipped, sample = data.get("grid"), data.get("zip"), data.get("sample")
    if isinstance(grid, Mapping):
        factors += [len(v) for v in grid.values() if isinstance(v, (list, tuple))]
    if isinstance(zipped, Mapping):
        factors += [len(v) for v in zipped.values() if isinstance(v, (list, tuple))][:1]
    if isinstance(sample, Mapping) and is_int(sample.get("n")) and sample["n"] > 0:
        if sample["n"] > MAX_CASES:
            ctx.fail(("sample", "n"), f"{describe(sample['n'])} points is more than the {MAX_CASES} "
                                      f"cases a study may have; reduce n")
        factors.append(int(sample["n"]))
    n_cases = math.prod(f for f in factors if f > 0)
    if n_cases > MAX_CASES:
        ctx.fail((), f"the study expands to {n_cases} cases, more than {MAX_CASES}; "
                     f"reduce the axes or sample.n")
    return n_cases


def _resolve(base_tree: dict, origins: dict, assignments: list) -> tuple[dict, dict]:
    """Apply a case's axis values over the base tree; also say where each leaf came from."""
    replaced, partial = {}, {}
    case_origins = dict(origins)
    for (group, key), value, where in assignments:
        if key is None:
            replaced[group] = value
            for k in _CASE_SCHEMA[group]:
                case_origins.pop(f"{group}.{k}", None)
            case_origins.update({f"{group}.{k}": where for k in value})  # the item names them all
        else:
            partial.setdefault(group, {})[key] = value
            case_origins[f"{group}.{key}"] = where
    tree = merge_case(partial, base={**base_tree, **replaced}, deep=False)
    return _floatify(tree), case_origins  # (_floatify copies every container)


def _differences(first: list, second: list) -> str:
    pairs = [f"{_fmt(a[2])} vs {_fmt(b[2])}" for a, b in zip(first, second) if a[2] != b[2]]
    return "; ".join(pairs) if pairs else "same values"
