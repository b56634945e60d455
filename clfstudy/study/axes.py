"""The axes of a study (``grid``, ``zip``, ``sample``, ``seeds``): each a list of assignments to leaves."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from clfstudy.sim.aircraft import ENGINE_ALTERNATIVES, flat_group, merge_case

from .casetree import CASE_SCHEMA, SEED_LEAF, check_axis_value, check_leaf, check_path, plain
from . import limits
from .cases import canonical
from .messages import Context, StudyError, describe, fmt_path, is_int, real
from .failure import FAILURE, FAILURE_LEAVES, failure_count, failure_lists
from .generators import expand_numbers, generated_length, is_generator
from .sensitivity_block import check_design_size, design
from .yamlread import flow_yaml

__all__ = ["SAMPLE_METHODS", "SAMPLE_KEYS", "SEEDS_KEYS", "DISTRIBUTIONS", "inverse_cdf", "Axis", "grid_axes", "zip_axis", "sample_axis",
           "seeds_axis", "count_cases", "check_list", "claim"]

SAMPLE_METHODS = ("uniform", "lhs", "sobol", "morris")
"""Sampling methods of the ``sample`` section (``sobol`` and ``morris``: the designs of
:mod:`clfstudy.run.sensitivity`, built by SALib)."""
SEEDS_KEYS = ("n", "first")
SAMPLE_KEYS = ("method", "n", "seed", "ranges")


def _resolved_axis_value(target: tuple[str, str | None], value: Any) -> Any:
    """What an axis value sets: a leaf value, or the full group merged over nominal."""
    return merge_case({target[0]: value})[target[0]] if target[1] is None else value


def _conflict(a: tuple[str, str | None], b: tuple[str, str | None]) -> bool:
    if a[0] != b[0]:
        return False
    if a[1] is None or b[1] is None or a[1] == b[1]:
        return True
    return a[0] == "engine" and ({a[1], b[1]} == set(ENGINE_ALTERNATIVES)
                                 or ("schedule" in (a[1], b[1]) and bool({a[1], b[1]} & set(FAILURE_LEAVES))))


@dataclass(frozen=True)
class Axis:
    """One factor of the product: each value is a list of assignments."""

    values: list  # list of list of (target, value, origin ypath)


def check_list(ctx: Context, ypath: tuple, value: Any, what: str) -> list:
    """A non-empty list of an axis's values (a tuple becomes a list), else fail."""
    if not isinstance(value, (list, tuple)):
        ctx.fail(ypath, f"expected a list of values for {what}, got {describe(value)}; write e.g. [a, b, c]")
    if not value:
        ctx.fail(ypath, f"empty list; give at least one value for {what}, or remove the entry")
    return list(value)


def _no_repeats(ctx: Context, ypath: tuple, keys: list[str]) -> None:
    seen: dict[str, int] = {}
    for i, k in enumerate(keys):
        if k in seen:
            ctx.fail(ypath + (i,), f"value repeats {fmt_path(ypath + (seen[k],))}; every value of an axis "
                                   f"must differ: remove the repeat")
        seen[k] = i


def grid_axes(ctx: Context, grid: Any, claimed: list) -> tuple[list[Axis], dict]:
    """The ``grid`` section: one axis per dotted path, and the values as shown in :attr:`Study.axes`."""
    if grid is None:
        return [], {}
    if not isinstance(grid, Mapping):
        ctx.fail(("grid",), f"expected a mapping of dotted path -> list of values, got {describe(grid)}; "
                            f"write e.g. grid: {{aircraft.mass: [9207, 9300, 9393]}}")
    axes: list[Axis] = []
    shown: dict = {}
    for key, raw in grid.items():
        ctx.check(_grid_axis, ctx, key, raw, claimed, axes, shown)
    return axes, shown


def _grid_axis(ctx: Context, key: Any, raw: Any, claimed: list, axes: list, shown: dict) -> None:
    """One entry of ``grid``: its axis (or axes, for ``engine.failure``) appended to ``axes``."""
    ypath = ("grid", key)
    if key == f"engine.{FAILURE}":
        _failure_axes(ctx, ypath, raw, claimed, axes, shown)
        return
    if isinstance(key, str) and "." not in key and isinstance(raw, Mapping) and key in CASE_SCHEMA \
            and not is_generator(raw):
        _nested_grid(ctx, ypath, key, raw)
    target = check_path(ctx, ypath, key)
    claim(ctx, ypath, target, claimed)
    items = check_list(ctx, ypath, expand_numbers(ctx, ypath, raw), key)
    values = [ctx.check(check_axis_value, ctx, ypath + (i,), target, v) for i, v in enumerate(items)]
    if any(v is None for v in values):  # a value failed its check (kept): no axis to build
        return
    _no_repeats(ctx, ypath, [canonical(_resolved_axis_value(target, v)) for v in values])
    axes.append(Axis([[(target, _resolved_axis_value(target, v), ypath + (i,))]
                      for i, v in enumerate(values)]))
    shown[key] = values


def _nested_grid(ctx: Context, ypath: tuple, group: str, raw: Mapping) -> None:
    """Fail for ``grid: {aircraft: {mass: [...]}}`` with the dotted paths it meant."""
    meant = [f"{group}.{sub}: {flow_yaml(plain(value))}" for sub, value in flat_group(group, raw).items()]
    ctx.fail(ypath, f"a grid key is the dotted path of the input that varies, not a group of them; "
                    f"write grid: {{{', '.join(meant) or group + '.<key>: [...]'}}}")


def _failure_axes(ctx: Context, ypath: tuple, raw: Any, claimed: list, axes: list, shown: dict) -> None:
    """``engine.failure: {t: [...], fraction: [...]}``: an axis per listed key (a number: fixed)."""
    for key, values, listed in failure_lists(ctx, ypath, raw):
        target = ("engine", f"{FAILURE}.{key}")
        claim(ctx, ypath, target, claimed)
        kpath = ypath + (key,)
        axes.append(Axis([[(target, v, kpath + ((i,) if listed else ()))] for i, v in enumerate(values)]))
        if listed:
            shown[f"engine.{FAILURE}.{key}"] = values


def claim(ctx: Context, ypath: tuple, target: tuple, claimed: list) -> None:
    """Record that ``target`` varies along the axis at ``ypath``; fail if another axis varies it."""
    for other, where in claimed:
        if _conflict(target, other):
            if target[1] != other[1] and target[1] is not None and other[1] is not None:
                ctx.fail(ypath, f"engine.thrust and engine.schedule are alternatives and "
                                f"{fmt_path(where)} already varies the other; vary only one of them")
            ctx.fail(ypath, f"overlaps {fmt_path(where)}: an input may vary along one axis only; "
                            f"merge the two into one axis or remove one")
    claimed.append((target, ypath))


def zip_axis(ctx: Context, zipped: Any, claimed: list) -> tuple[list[Axis], dict]:
    """The ``zip`` section: one axis whose k-th value sets the k-th item of every list."""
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
        if key == f"engine.{FAILURE}":
            ctx.fail(ypath, "engine.failure is a grid of its own (t x fraction); put it under grid: "
                            "grid: {engine.failure: {t: [8, 16], fraction: [0.75, 0.5]}}")
        target = check_path(ctx, ypath, key)
        claim(ctx, ypath, target, claimed)
        items = check_list(ctx, ypath, expand_numbers(ctx, ypath, raw), key)
        if first is None:
            first = (key, len(items))
        elif len(items) != first[1]:
            ctx.fail(ypath, f"has {len(items)} values but zip.{first[0]} has {first[1]}; "
                            f"all zip lists must have the same length")
        columns[key] = (target, [check_axis_value(ctx, ypath + (i,), target, v) for i, v in enumerate(items)])
    n = first[1]
    rows = [[(t, _resolved_axis_value(t, vals[i]), ("zip", key, i)) for key, (t, vals) in columns.items()]
            for i in range(n)]
    label = "zip(" + ", ".join(columns) + ")"
    _no_repeats(ctx, ("zip", first[0]), [canonical([v for _, v, _ in row]) for row in rows])
    shown = {label: [tuple(vals[i] for _, vals in columns.values()) for i in range(n)]}
    return [Axis(rows)], shown


DISTRIBUTIONS = {
    "normal": ("mean", "sd"),
    "truncnormal": ("mean", "sd", "low", "high"),
    "lognormal": ("mu", "sigma"),
}
"""The distributions a ``sample.ranges`` entry may name besides ``[low, high]`` (uniform): name ->
its parameters, in the input's unit (``lognormal``: ``mu`` and ``sigma`` of the natural log of
the value in the input's unit)."""
_UNIT_EDGE = 2.0 ** -53
"""The unit points are kept this far inside (0, 1), where every inverse CDF is finite."""


def _sample_unit(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """Points in the unit cube, shape (n, d): uniform, or Latin hypercube.

    LHS (:class:`scipy.stats.qmc.LatinHypercube`) puts exactly one point in each of the n
    equal bins of every dimension, with an independent random permutation of the bins per
    dimension.
    """
    rng = np.random.default_rng(seed)
    if method == "uniform":
        return rng.random((n, d))
    from scipy.stats import qmc

    return qmc.LatinHypercube(d=d, rng=rng).random(n)


def _distribution(ctx: Context, kpath: tuple, target: tuple, given: Any) -> tuple[str, tuple]:
    """A ``sample.ranges`` entry: ``("uniform", (low, high))`` for ``[low, high]``, else the
    distribution named by a one-key mapping and its checked parameters."""
    example = "[9200, 9400], {normal: [9300, 30]}, {truncnormal: [9300, 30, 9200, 9400]} or {lognormal: [9.14, 0.003]}"
    if isinstance(given, Mapping):
        if len(given) != 1:
            ctx.fail(kpath, f"expected one distribution ({', '.join(DISTRIBUTIONS)}), got {describe(given)}; "
                            f"write e.g. {example}")
        (kind, params), = given.items()
        if kind not in DISTRIBUTIONS:
            ctx.unknown(kpath + (kind,), kind, tuple(DISTRIBUTIONS), what="distribution")
        names = DISTRIBUTIONS[kind]
        ppath = kpath + (kind,)
        if not isinstance(params, (list, tuple)) or len(params) != len(names):
            ctx.fail(ppath, f"expected [{', '.join(names)}], got {describe(params)}; write e.g. {example}")
        values = [real(ctx, ppath + (i,), v, expected="a number", example="1.0") for i, v in enumerate(params)]
        spread = values[1]
        if not spread > 0:
            ctx.fail(ppath + (1,), f"{names[1]} must be positive, got {describe(params[1])}")
        if kind == "truncnormal":
            if not values[2] < values[3]:
                ctx.fail(ppath, f"low {values[2]!r} is not below high {values[3]!r}; write low < high")
            for i in (2, 3):
                check_leaf(ctx, ppath + (i,), *target, values[i], numbers_only=True)
        return kind, tuple(values)
    bounds = given
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
        ctx.fail(kpath, f"expected [low, high] or a distribution, got {describe(bounds)}; write e.g. {example}")
    lo, hi = (check_leaf(ctx, kpath + (i,), *target, b, numbers_only=True) for i, b in enumerate(bounds))
    if not lo < hi:
        ctx.fail(kpath, f"low {lo!r} is not below high {hi!r}; write [low, high] with low < high")
    return "uniform", (lo, hi)


def _valid_draw(ctx: Context, kpath: tuple, target: tuple, kind: str, x: float) -> None:
    """Fail when a draw of an unbounded distribution is not a valid value of its input."""
    try:
        check_leaf(ctx, kpath, *target, x, numbers_only=True)
    except StudyError as exc:
        reason = str(exc).split(": got ", 1)[-1]
        ctx.fail(kpath, f"the {kind} distribution draws {x!r}, not a valid value ({reason}); narrow it, "
                        f"or bound it with {{truncnormal: [mean, sd, low, high]}}")


def inverse_cdf(kind: str, params: tuple, unit: np.ndarray) -> np.ndarray:
    """The values of the distribution ``kind`` at the probabilities ``unit`` (its inverse CDF)."""
    if kind == "uniform":
        lo, hi = params
        return lo + unit * (hi - lo)
    from scipy import stats

    u = np.clip(unit, _UNIT_EDGE, 1.0 - _UNIT_EDGE)
    if kind == "normal":
        return stats.norm(loc=params[0], scale=params[1]).ppf(u)
    if kind == "truncnormal":
        mean, sd, lo, hi = params
        return stats.truncnorm((lo - mean) / sd, (hi - mean) / sd, loc=mean, scale=sd).ppf(u)
    if kind == "lognormal":
        return stats.lognorm(s=params[1], scale=np.exp(params[0])).ppf(u)
    raise ValueError(f"unknown distribution {kind!r}; expected uniform or one of {list(DISTRIBUTIONS)}")


def sample_axis(ctx: Context, sample: Any, claimed: list) -> tuple[list[Axis], dict]:
    """The ``sample`` section: one axis of ``n`` points (uniform, LHS, or a SALib design) over the ranges."""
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
    if n > limits.MAX_CASES:
        ctx.fail(ypath + ("n",), f"{n} points is more than the {limits.MAX_CASES} cases a study may have; "
                                 f"reduce n")
    if not is_int(seed) or seed < 0:
        ctx.fail(ypath + ("seed",), f"expected a whole number >= 0, got {describe(seed)}; write e.g. seed: 7")
    ranges = sample["ranges"]
    rpath = ypath + ("ranges",)
    if not isinstance(ranges, Mapping) or not ranges:
        ctx.fail(rpath, f"expected a non-empty mapping of dotted path -> [low, high] or a distribution, got {describe(ranges)}; "
                        f"write e.g. ranges: {{aircraft.mass: [9200, 9400]}}")
    targets, laws = [], []
    for key, given in ranges.items():
        kpath = rpath + (key,)
        target = check_path(ctx, kpath, key, leaf_only=True)
        claim(ctx, kpath, target, claimed)
        law = _distribution(ctx, kpath, target, given if isinstance(given, Mapping) and not is_generator(given)
                            else expand_numbers(ctx, kpath, given))
        if law[0] != "uniform" and method in ("sobol", "morris"):
            ctx.fail(kpath, f"a {method} design samples [low, high] ranges only; give {key} as "
                            f"[low, high] or use method uniform or lhs for a distribution")
        targets.append((key, target))
        laws.append(law)
    if method in ("sobol", "morris"):
        problem = check_design_size(method, int(n), len(targets))
        if problem:
            ctx.fail(ypath + ("n",), problem)
        points = design(method, int(n), int(seed), [params for _, params in laws])
        # a point two Morris trajectories share is one case (the analysis maps rows to cases)
        points = points[np.sort(np.unique(points, axis=0, return_index=True)[1])]
    else:
        unit = _sample_unit(method, int(n), len(targets), int(seed))
        points = np.column_stack([inverse_cdf(kind, params, unit[:, j]) for j, (kind, params) in enumerate(laws)])
        for j, ((key, target), (kind, _)) in enumerate(zip(targets, laws)):
            if kind in ("normal", "lognormal"):  # an unbounded draw must still be a valid input
                for i in (int(np.argmin(points[:, j])), int(np.argmax(points[:, j]))):
                    _valid_draw(ctx, rpath + (key,), target, kind, float(points[i, j]))
    rows = [[(t, float(points[i, j]), rpath + (key,)) for j, (key, t) in enumerate(targets)]
            for i in range(len(points))]
    shown = {key: [float(x) for x in points[:, j]] for j, (key, _) in enumerate(targets)}
    return [Axis(rows)], shown


def seeds_axis(ctx: Context, seeds: Any, claimed: list) -> tuple[list[Axis], dict]:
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
    if n > limits.MAX_CASES:
        ctx.fail(ypath + ("n",), f"{n} seeds is more than the {limits.MAX_CASES} cases a study may have; reduce n")
    if not is_int(first) or first < 0:
        ctx.fail(ypath + ("first",), f"expected a whole number >= 0, got {describe(first)}; write e.g. {example}")
    claim(ctx, ypath, SEED_LEAF, claimed)
    values = [int(first) + i for i in range(int(n))]
    key = ".".join(SEED_LEAF)
    return [Axis([[(SEED_LEAF, v, ypath)] for v in values])], {key: values}


def count_cases(ctx: Context, data: Mapping) -> int:
    """The number of cases, from the lengths of the axis lists alone (values unchecked).

    Refuses a study of more than :data:`~clfstudy.study.limits.MAX_CASES` cases in time linear in the number
    of axes, however long the lists are.  Malformed sections count as one case here;
    their own checks explain them afterwards.
    """
    factors: list[int] = []
    grid, zipped, sample = data.get("grid"), data.get("zip"), data.get("sample")
    def length(value: Any) -> int:
        return len(value) if isinstance(value, (list, tuple)) else generated_length(value) or 0

    if isinstance(grid, Mapping):
        factors += [failure_count(v) if k == f"engine.{FAILURE}" else length(v) for k, v in grid.items()]
    if isinstance(zipped, Mapping):
        factors += [length(v) for v in zipped.values() if length(v)][:1]
    if isinstance(sample, Mapping) and is_int(sample.get("n")) and sample["n"] > 0:
        if sample["n"] > limits.MAX_CASES:
            ctx.fail(("sample", "n"), f"{describe(sample['n'])} points is more than the {limits.MAX_CASES} "
                                      f"cases a study may have; reduce n")
        factors.append(int(sample["n"]))
    n_cases = math.prod(f for f in factors if f > 0)
    if n_cases > limits.MAX_CASES:
        ctx.fail((), f"the study expands to {n_cases} cases, more than {limits.MAX_CASES}; "
                     f"reduce the axes or sample.n")
    return n_cases

