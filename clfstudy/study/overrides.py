"""Overrides of a study: ``PATH=VALUE`` settings merged into the study mapping before it is checked.

The rules (one code path for ``clfstudy run STUDY PATH=VALUE`` and ``load_study(..., overrides=)``):

* a PATH into the case tree (``aircraft.CY_dm``, ``gains``, ``engine.failure``) given a number,
  a word or a mapping *sets* that input for every case (``base``, or the top-level
  ``simulation`` section for ``simulation.*``) and removes every axis over it (``grid``,
  ``zip``, ``sample.ranges``, ``seeds``), over its group, and over its alternative
  (``engine.thrust`` / ``engine.schedule``; ``engine.schedule`` / ``engine.failure``); a mapping
  sets its leaves one by one;
* given a list (or ``{linspace: [start, stop, num]}``) it *makes or replaces* the ``grid`` axis
  over that input; for ``engine.schedule``, whose value is itself a list, a list of schedules is
  the axis; for ``engine.failure``, a mapping with a list in it is the grid entry;
* any other PATH (``models``, ``adequacy.channels``, ``name``, ``output.trajectories``) is a
  setting of the study, set as given (a mapping merges key by key).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from .casetree import CASE_SCHEMA, SEED_LEAF
from .failure import FAILURE
from .generators import is_generator
from .messages import StudyError, describe
from .yamlread import dump_yaml, flow_yaml, read_value

__all__ = ["Override", "parse_override", "as_overrides", "apply_overrides", "merged_text"]

COMMAND_LINE = "the command line"
"""Where the overrides of the CLI come from (named in messages)."""
PYTHON = "overrides"
"""Where the overrides of :func:`clfstudy.load_study` come from."""
_LITERAL_KEYS = ("grid", "zip")
"""Sections whose keys are dotted paths themselves (``grid.aircraft.mass``: the key ``aircraft.mass``)."""


@dataclass(frozen=True)
class Override:
    """One override: a dotted ``path``, its ``value`` (parsed YAML) and how messages name it."""

    path: str
    value: Any
    label: str | None = None
    origin: str = PYTHON

    def label_of(self, path: str) -> str:
        """How messages name the override of ``path`` (the text given, else the path)."""
        return self.label or f"{path} (from {self.origin})"


def parse_override(text: str, *, origin: str = COMMAND_LINE) -> Override:
    """``PATH=VALUE`` -> :class:`Override`, VALUE read as YAML (the study reader's: YAML 1.2 numbers).

    Raises
    ------
    StudyError
        When there is no ``=``, PATH is empty, or VALUE is not valid YAML.
    """
    if not isinstance(text, str) or "=" not in text:
        raise StudyError(f"{text!r} (from {origin}): expected PATH=VALUE, e.g. aircraft.CY_dm=0.5 or "
                         f"engine.thrust=[44748, 45652]")
    path, raw = text.split("=", 1)
    path = path.strip()
    label = f"{text} (from {origin})"
    if not path or any(not part for part in path.split(".")) or any(ch.isspace() for ch in path):
        raise StudyError(f"{label}: expected PATH=VALUE with a dotted PATH such as aircraft.CY_dm; "
                         f"got the path {path!r}")
    return Override(path=path, value=read_value(raw, label), label=label, origin=origin)


def as_overrides(value: Any, *, origin: str = PYTHON) -> list[Override]:
    """The overrides of a mapping (``{path: value}``, paths dotted or nested) or of a sequence of
    ``"PATH=VALUE"`` strings."""
    if isinstance(value, Mapping):
        out = []
        for path, item in value.items():
            if not isinstance(path, str) or not path:
                raise StudyError(f"overrides: a key must be a dotted path such as 'aircraft.CY_dm', "
                                 f"got {describe(path)}")
            out.append(Override(path=path, value=copy.deepcopy(item), origin=origin))
        return out
    if isinstance(value, (list, tuple)):
        return [parse_override(item, origin=origin) for item in value]
    raise StudyError(f"overrides must be a mapping of path -> value or a list of 'PATH=VALUE' texts, "
                     f"got {describe(value)}")


# ---------------------------------------------------------------- the merge
def _target(key: Any) -> tuple[str, str | None] | None:
    """(group, key or None) of a dotted path into the case tree; None when it is not one."""
    if not isinstance(key, str):
        return None
    group, _, sub = key.partition(".")
    return (group, sub or None) if group in CASE_SCHEMA else None


_ALTERNATIVES = ({"thrust", "schedule"}, {"schedule", FAILURE})


def _overlaps(a: tuple[str, str | None] | None, b: tuple[str, str | None]) -> bool:
    """Whether an axis over ``a`` varies the input ``b`` sets (the same leaf, its group or an alternative)."""
    if a is None or a[0] != b[0]:
        return False
    if a[1] is None or b[1] is None or a[1] == b[1]:
        return True
    keys = {a[1].split(".")[0] if a[1].startswith(FAILURE + ".") else a[1],
            b[1].split(".")[0] if b[1].startswith(FAILURE + ".") else b[1]}
    return a[0] == "engine" and keys in _ALTERNATIVES


class _Merge:
    """The study mapping being overridden, and the labels of the paths the overrides set."""

    def __init__(self, data: Mapping):
        self.data = copy.deepcopy(dict(data))
        self.labels: dict[tuple, str] = {}

    def section(self, key: str) -> dict:
        if self.data.get(key) is None:
            self.data[key] = {}
        if not isinstance(self.data[key], dict):  # malformed in the file: the override replaces it
            self.data[key] = {}
        return self.data[key]

    def drop_axes(self, target: tuple[str, str | None], *, keep: str | None = None) -> None:
        """Remove every axis over ``target`` (but the grid key ``keep``)."""
        for name in ("grid", "zip"):
            section = self.data.get(name)
            if isinstance(section, dict):
                for key in [k for k in section if k != keep and _overlaps(_target(k), target)]:
                    del section[key]
                if not section and name == "zip":
                    del self.data[name]
        sample = self.data.get("sample")
        ranges = sample.get("ranges") if isinstance(sample, dict) else None
        if isinstance(ranges, dict):
            for key in [k for k in ranges if _overlaps(_target(k), target)]:
                del ranges[key]
            if not ranges:
                del self.data["sample"]
        if self.data.get("seeds") is not None and _overlaps(target, SEED_LEAF):
            del self.data["seeds"]

    def drop_alternatives(self, group: str, key: str) -> None:
        """Remove from ``base`` what cannot go beside ``group.key`` (``engine.thrust`` -> the schedule)."""
        if group != "engine":
            return
        engine = (self.data.get("base") or {}).get("engine") if isinstance(self.data.get("base"), dict) else None
        if not isinstance(engine, dict):
            return
        for other in [k for k in engine if k != key and {k, key} in _ALTERNATIVES]:
            del engine[other]

    def set_path(self, path: tuple, value: Any, label: str) -> None:
        """Set ``value`` at the nested ``path`` of the study mapping (a mapping merges key by key)."""
        node = self.data
        for i, part in enumerate(path[:-1]):
            if not isinstance(node.get(part), dict):
                node[part] = {}
                self.labels.setdefault(path[:i + 1], label)  # made by the override: its messages name it
            node = node[part]
        if isinstance(value, Mapping) and isinstance(node.get(path[-1]), dict):
            for key, item in value.items():
                self.set_path(path + (key,), item, label)
            return
        node[path[-1]] = copy.deepcopy(value)
        self.labels[path] = label

    def set_grid(self, key: str, value: Any, label: str) -> None:
        """Make or replace the grid axis ``key`` (keeping its place), dropping the axes it overlaps."""
        target = _target(key)
        if target is not None:
            self.drop_axes(target, keep=key)
        grid = self.section("grid")
        grid[key] = copy.deepcopy(value)
        self.labels[("grid", key)] = label


def _is_axis(group: str, key: str, value: Any) -> bool:
    """Whether an override's value of the leaf ``group.key`` is an axis (a list of its values)."""
    if key == FAILURE:
        return isinstance(value, Mapping) and any(isinstance(v, (list, tuple)) or is_generator(v)
                                                  for v in value.values())
    if is_generator(value):
        return True
    if not isinstance(value, (list, tuple)):
        return False
    if CASE_SCHEMA[group][key].rule == "schedule":  # one schedule is a list of [t, P] lists
        return bool(value) and all(isinstance(item, (list, tuple)) and item
                                   and all(isinstance(step, (list, tuple)) for step in item) for item in value)
    return True


def _apply_case(merge: _Merge, group: str, key: str, value: Any, item: Override) -> None:
    """An override of the case tree: the group (``key`` empty), a leaf, or a mapping above leaves."""
    leaves = CASE_SCHEMA[group]
    is_leaf = key in leaves or (group == "engine" and key == FAILURE)
    if not is_leaf and isinstance(value, Mapping):
        for sub in value:
            _apply_case(merge, group, f"{key}.{sub}" if key else str(sub), value[sub], item)
        return
    dotted = f"{group}.{key}" if key else group
    label = item.label_of(dotted)
    if (not key and isinstance(value, (list, tuple))) or (is_leaf and _is_axis(group, key, value)) \
            or (not is_leaf and isinstance(value, (list, tuple))):
        merge.set_grid(dotted, value, label)
        if is_leaf:
            merge.drop_alternatives(group, key)
        return
    if key:
        merge.drop_axes((group, key))
        merge.drop_alternatives(group, key)
    else:
        merge.drop_axes((group, None))
    if group == "simulation" and key:
        merge.set_path(("simulation", key), value, label)
        return
    parts = ("base", group) + (tuple(key.split(".")) if key and key != FAILURE else (key,) if key else ())
    base_group = merge.section("base").get(group)
    if isinstance(base_group, dict) and key in base_group and len(parts) > 3:
        del base_group[key]  # the same leaf written with its dotted key ("gust.w_max")
    if isinstance(base_group, dict) and key == FAILURE and FAILURE in base_group:
        del base_group[FAILURE]  # a failure is set whole, not merged with another
    merge.set_path(parts, value, label)


def apply_overrides(data: Mapping, overrides: Iterable[Override]) -> tuple[dict, dict]:
    """The study mapping with ``overrides`` applied in order (the rules of this module).

    Returns
    -------
    data : dict
        The merged study mapping (a copy).
    labels : dict
        ``{path tuple: label}`` of every path an override set, for the messages.
    """
    merge = _Merge(data)
    for item in overrides:
        parts = item.path.split(".")
        label = item.label_of(item.path)
        if parts[0] in CASE_SCHEMA:
            _apply_case(merge, parts[0], ".".join(parts[1:]), item.value, item)
        elif parts[0] in _LITERAL_KEYS and len(parts) > 1:
            merge.set_grid(".".join(parts[1:]), item.value, label) if parts[0] == "grid" else \
                merge.set_path((parts[0], ".".join(parts[1:])), item.value, label)
        elif parts[:2] == ["sample", "ranges"] and len(parts) > 2:
            merge.set_path(("sample", "ranges", ".".join(parts[2:])), item.value, label)
        else:
            merge.set_path(tuple(parts), item.value, label)
    return merge.data, merge.labels


def merged_text(data: Mapping, source: str, overrides: Iterable[Override]) -> str:
    """The merged study as YAML a user can read (and run again), with a header naming its origin."""
    said = "\n".join(f"#   {o.label or o.path + '=' + flow_yaml(o.value) + ' (from ' + o.origin + ')'}"
                     .replace("\n", " ") for o in overrides)
    return f"# {source}, with these overrides applied:\n{said}\n{dump_yaml(dict(data))}"
