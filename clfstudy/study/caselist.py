"""The cases of a study as a sequence built on demand from its axes (only the case ids are held)."""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, Iterator

from clfstudy.sim.aircraft import merge_case

from .cases import REFINE_ROUND, Case, flatten_inputs, stored_samples
from .casetree import CASE_SCHEMA, floatify
from .failure import has_failure, resolve_failure
from .notices import failure_values
from .limits import MAX_SAMPLES_PER_RUN

__all__ = ["CaseList", "resolve_assignments", "samples_along_axes"]


def _copy_containers(value: Any) -> Any:
    """A copy of the lists and mappings inside a leaf (a thrust schedule); a scalar as it is."""
    if type(value) is list:
        return [_copy_containers(v) for v in value]
    if type(value) is dict:
        return {k: _copy_containers(v) for k, v in value.items()}
    return value


def floatify_axes(axes: Sequence[Any]) -> tuple:
    """The axes with every value as :func:`~clfstudy.study.casetree.floatify` makes it in a
    case tree (a leaf with its group's rules, a whole group over nominal), once per value."""
    out = []
    for axis in axes:
        values = []
        for value in axis.values:
            items = []
            for (group, key), item, where in value:
                if key is None:
                    item = floatify({group: item})[group]
                else:
                    item = floatify({group: {key: item}})[group][key]
                items.append(((group, key), item, where))
            values.append(items)
        out.append(type(axis)(values=values))
    return tuple(out)


def resolve_assignments(base_tree: dict, origins: dict, assignments: list) -> tuple[dict, dict]:
    """Apply a case's axis values over the base tree; also say where each leaf came from.

    Parameters
    ----------
    base_tree : dict
        The full tree of nominal <- ``base`` <- ``simulation``, already through
        :func:`~clfstudy.study.casetree.floatify`.
    origins : dict
        ``{"group.key": YAML path}`` of the leaves ``base`` and ``simulation`` set.
    assignments : list
        ``((group, key or None), value, YAML path)`` of the case's axis values, already
        through :func:`floatify_axes`.

    Returns
    -------
    tree, origins : dict, dict
        The case tree (numbers as float, every container a copy: the tree
        ``floatify(merge_case(...))`` would give) and where each of its given leaves came from.
    """
    replaced, partial = {}, {}
    case_origins = dict(origins)
    for (group, key), value, where in assignments:
        if key is None:
            replaced[group] = value
            for k in CASE_SCHEMA[group]:
                case_origins.pop(f"{group}.{k}", None)
            case_origins.update({f"{group}.{k}": where for k in value})  # the item names them all
        else:
            partial.setdefault(group, {})[key] = value
            case_origins[f"{group}.{key}"] = where
    tree = merge_case(partial, base={**base_tree, **replaced}, deep=False)  # new group dicts
    for sub in tree.values():
        for k, v in sub.items():
            if type(v) is list or type(v) is dict:
                sub[k] = _copy_containers(v)
    if has_failure(tree["engine"]):  # engine.failure: the schedule it makes (stored and hashed)
        tree["engine"] = resolve_failure(tree["engine"])
        where = case_origins.get("engine.failure.t") or case_origins.get("engine.failure.fraction")
        if where is not None:
            case_origins["engine.schedule"] = where
    return tree, case_origins


def samples_along_axes(base_tree: dict, axes: Sequence[Any], *, output: Any = None) -> int:
    """The stored output samples per run summed over every case, from the axes alone (no case
    built); ``output``: the study's ``output`` block (:func:`~clfstudy.study.cases.stored_samples`).

    Only the axes that set ``simulation.t_end`` or ``simulation.dt_out`` (or the whole
    ``simulation`` group) are walked, the others multiply: the cost is the product of the
    lengths of those axes, not the number of cases.

    Returns
    -------
    int
        ``sum over cases of min(round(t_end / dt_out) + 1, MAX_SAMPLES_PER_RUN)`` [samples]
        (a case over the per-run limit is refused by its own check).
    """
    def touches(value: list) -> bool:
        return any(group == "simulation" and key in (None, "t_end", "dt_out")
                   for (group, key), _, _ in value)

    timed = [a for a in axes if any(touches(v) for v in a.values)]
    others = math.prod(len(a.values) for a in axes if a not in timed)
    sim = base_tree["simulation"]
    totals = {(sim["t_end"], sim["dt_out"]): 1}  # (t_end, dt_out) -> cases so far
    for axis in timed:
        grown: dict = {}
        for (t_end, dt_out), count in totals.items():
            for value in axis.values:
                t, d = t_end, dt_out
                for (group, key), item, _ in value:
                    if group != "simulation":
                        continue
                    if key is None:
                        t, d = item.get("t_end", t), item.get("dt_out", d)
                    elif key == "t_end":
                        t = item
                    elif key == "dt_out":
                        d = item
                grown[(t, d)] = grown.get((t, d), 0) + count
        totals = grown
    # a case over the per-run limit is refused by its own check, with its own message: here
    # it counts at the limit
    per_case = sum(count * stored_samples(min(MAX_SAMPLES_PER_RUN, int(round(t / d)) + 1 if d > 0 else 1),
                                          output)
                   for (t, d), count in totals.items())
    return per_case * others


class CaseList(Sequence):
    """The cases of a study in expansion order, each built when it is asked for.

    A study of a million cases holds a million ids (about 80 bytes each), not a million case
    trees: ``cases[i]`` rebuilds case ``i`` from the axes (the same tree, id and inputs every
    time), so the runner builds the cases of a batch when it sends the batch.

    Parameters
    ----------
    base_tree : dict
        The full tree of nominal <- ``base`` <- ``simulation``.
    axes : sequence of Axis
        The factors of the product, the first slowest.
    case_ids : tuple of str
        The id of every case, in order (computed by the validation pass).
    refine : bool
        The study has a ``refine`` block: the cases carry ``refine_round`` 0.
    failure : bool
        The study sweeps ``engine.failure``: the cases carry its ``engine.failure.t`` and
        ``engine.failure.fraction`` beside the schedule they make (axes of the report).
    """

    def __init__(self, base_tree: dict, axes: Sequence[Any], case_ids: tuple, *, refine: bool = False,
                 failure: bool = False):
        self._base = floatify(base_tree)
        self._axes = floatify_axes(axes)
        self._sizes = tuple(len(a.values) for a in self._axes)
        self.case_ids = tuple(case_ids)
        self._refine = refine
        self._failure = failure
        self._raw_base = base_tree
        if math.prod(self._sizes) != len(self.case_ids):
            raise ValueError(f"{len(self.case_ids)} case ids for {math.prod(self._sizes)} cases")

    def resolve(self, assignments: list, origins: dict) -> tuple[dict, dict]:
        """:func:`resolve_assignments` over this list's base tree."""
        return resolve_assignments(self._base, origins, assignments)

    def all_assignments(self) -> Iterator[list]:
        """The axis values of every case, in order (one product, no case built)."""
        for combo in itertools.product(*(axis.values for axis in self._axes)):
            yield [a for value in combo for a in value]

    def assignments(self, index: int) -> list:
        """The axis values of case ``index`` (its digits in the mixed radix of the axis lengths)."""
        digits = []
        for size in reversed(self._sizes):
            index, digit = divmod(index, size)
            digits.append(digit)
        return [a for axis, d in zip(self._axes, reversed(digits)) for a in axis.values[d]]

    def samples_per_run(self, index: int) -> int:
        """Output samples of one run of case ``index``, round(t_end / dt_out) + 1, from its
        axis values (no tree built)."""
        sim = self._base["simulation"]
        t_end, dt_out = sim["t_end"], sim["dt_out"]
        for (group, key), value, _ in self.assignments(index):
            if group == "simulation":
                if key is None:
                    t_end, dt_out = value.get("t_end", t_end), value.get("dt_out", dt_out)
                elif key == "t_end":
                    t_end = value
                elif key == "dt_out":
                    dt_out = value
        return int(round(t_end / dt_out)) + 1

    def tree(self, index: int) -> dict:
        """The case tree of case ``index``."""
        return self.resolve(self.assignments(index), {})[0]

    def _case(self, index: int) -> Case:
        assignments = self.assignments(index)
        tree = self.resolve(assignments, {})[0]
        inputs = flatten_inputs(tree)
        if self._refine:
            inputs[REFINE_ROUND] = 0  # a grid case
        if self._failure:  # the failure's own values beside the schedule they made
            inputs.update({f"engine.{k}": v for k, v in failure_values(assignments, self._raw_base).items()})
        return Case(case_id=self.case_ids[index], index=index, tree=tree, inputs=inputs)

    def __len__(self) -> int:
        return len(self.case_ids)

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            return tuple(self._case(i) for i in range(*index.indices(len(self))))
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"case {index} of a study of {n} cases")
        return self._case(index % n)

    def __iter__(self) -> Iterator[Case]:
        return (self._case(i) for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, CaseList):
            return self.case_ids == other.case_ids and self._refine == other._refine
        if isinstance(other, tuple):
            return len(other) == len(self) and all(a == b for a, b in zip(self, other))
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.case_ids)

    def __add__(self, other: Any) -> tuple:
        return tuple(self) + tuple(other)

    def __repr__(self) -> str:
        return f"CaseList({len(self)} cases)"
