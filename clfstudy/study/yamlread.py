"""Safe reading of a study file: a bounded regular file, the safe YAML loader, the shape guards, the lines."""
from __future__ import annotations

import os
import re
import stat
from typing import Any

import yaml

from . import limits
from .limits import MAX_DEPTH, MAX_INTEGER_DIGITS, MAX_STUDY_BYTES
from .messages import StudyError, describe, fmt_path

__all__ = ["read_study_file", "load_yaml", "dump_yaml", "flow_yaml", "read_value"]

_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def read_study_file(path, source: str) -> str:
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
            mib = 1024 * 1024  # binary units, as the limit is stated
            raise StudyError(f"{source}: the file has {info.st_size / mib:.1f} MiB, more than the "
                             f"{MAX_STUDY_BYTES / mib:.1f} MiB a study file may have; describe the cases "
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
    """The safe loader with the YAML 1.2 core schema's plain scalars: ``1e-7`` is a float,
    ``010`` is ten, ``0o17`` octal; ``yes``, ``on``, ``1_000`` and ``1:30`` are text."""


_CORE_SCHEMA = (  # YAML 1.2.2, section 10.3.2 (the core schema's tag resolution)
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", "-+0123456789"),
    ("tag:yaml.org,2002:float", r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                                r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", "-+.0123456789"),
)
_REPLACED = {tag for tag, _, _ in _CORE_SCHEMA}
_StudyLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in _REPLACED]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _tag, _pattern, _first in _CORE_SCHEMA:
    _StudyLoader.add_implicit_resolver(_tag, re.compile(_pattern), list(_first))


def _construct_int(loader, node) -> int:
    """A YAML 1.2 integer: decimal (leading zeros included), ``0o`` octal or ``0x`` hex."""
    text = loader.construct_scalar(node)
    body = text.lstrip("+-")
    sign = -1 if text.startswith("-") else 1
    try:
        if body[:2] in ("0o", "0x"):
            return sign * int(body[2:], 8 if body[1] == "o" else 16)
        return sign * int(body, 10)
    except ValueError:  # an explicit !!int of another form: PyYAML's reading
        return yaml.constructor.SafeConstructor.construct_yaml_int(loader, node)


_StudyLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


class _StudyDumper(yaml.SafeDumper):
    """The safe dumper, quoting exactly the text that :class:`_StudyLoader` would not read as text."""


_StudyDumper.yaml_implicit_resolvers = {k: list(v) for k, v in _StudyLoader.yaml_implicit_resolvers.items()}


def dump_yaml(data: Any) -> str:
    """``data`` as YAML that the study reader reads back to equal values (lists of scalars on one line)."""
    return yaml.dump(data, Dumper=_StudyDumper, sort_keys=False, default_flow_style=None,
                     allow_unicode=True, width=100)


def flow_yaml(value: Any) -> str:
    """``value`` as YAML on one line (``{t: [8, 16], fraction: 0.5}``), as it would be given on a command line."""
    return yaml.dump(value, Dumper=_StudyDumper, default_flow_style=True, width=10 ** 6,
                     allow_unicode=True).strip().removesuffix("...").strip()


def read_value(text: str, source: str) -> Any:
    """One YAML value (the ``VALUE`` of ``PATH=VALUE``), read as a study file's values are."""
    try:
        _check_shape(text, source)
        loader = _StudyLoader(text)
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _yaml_failure(exc, source) from None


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
    study of more than :data:`~clfstudy.study.limits.MAX_CASES` cases.

    The cases are counted as the lists of ``grid``, ``zip`` (its first list) and
    ``sample.n`` go by, and the stream stops as soon as their product is too large:
    no value is built or checked first.  Lists given by an alias are counted later,
    by :func:`count_cases`.
    """
    loader = _StudyLoader(text)
    stack: list[_Frame] = []
    done = 1          # product of the finished axes
    first_zip = [True]

    def too_many(n: int, line: int) -> None:
        raise StudyError(f"{source}: line {line}: the study expands to more than {limits.MAX_CASES} cases "
                         f"(counted {n} so far); reduce the axes or sample.n")

    try:
        while loader.check_event():
            event = loader.get_event()
            if type(event) is yaml.ScalarEvent and stack and not stack[-1].is_map:
                # the hot path: an item of a list (most of a large study)
                parent = stack[-1]
                parent.items += 1
                if parent.axis and done * parent.items > limits.MAX_CASES:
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
                    if parent.axis and done * parent.items > limits.MAX_CASES:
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
                    if done * int(event.value) > limits.MAX_CASES:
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


def load_yaml(text: str, source: str) -> tuple[Any, dict]:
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
                raise StudyError(f"{source}: {fmt_path(path + (key,))} (line {line}): duplicate key {key!r} "
                                 f"(first at line {first[key]}); keep only one")
            first[key] = line
            out[path + (key,)] = line
            _line_map(loader, vnode, path + (key,), out, source, visited)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out[path + (i,)] = item.start_mark.line + 1
            _line_map(loader, item, path + (i,), out, source, visited)
