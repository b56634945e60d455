"""Property-based tests of the study loader: whatever the YAML, it returns a Study or raises a
StudyError, never anything else.

Two sources of input: random trees drawn from the study's own grammar (top-level keys, case
groups, dotted paths, lists, mappings, numbers of every kind, words), and random mutations of
the shipped studies' text (bytes inserted, deleted or replaced).  The case limit is lowered for
the test so that no example expands into a long computation; the examples are bounded so that
the file takes seconds.
"""
from __future__ import annotations

from pathlib import Path
from unittest import mock

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clfstudy import study as study_mod
from clfstudy.study import limits as study_limits
from clfstudy.study import Study, StudyError, parse_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
SHIPPED = {p.name: p.read_text() for p in sorted(STUDIES.glob("*.yaml"))}
CASE_LIMIT = 500
"""MAX_CASES during these tests: a drawn study is cheap to expand."""
SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])

GROUPS = {g: list(keys) for g, keys in study_mod.CASE_SCHEMA.items()}
LEAVES = [f"{g}.{k}" for g, keys in GROUPS.items() for k in keys]

numbers = st.one_of(
    st.integers(-10**6, 10**6), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e5, max_value=1e5), st.sampled_from([0, 1, -1, 0.05, 31.4, 9300, 45200, -2.0]))
words = st.one_of(st.sampled_from(["ref", "trim", "lhs", "uniform", "full", "simplified", "theta",
                                   "x", "", "nan", "1e3", "\x1b[31m"]), st.text(max_size=8))
scalars = st.one_of(st.none(), st.booleans(), numbers, words)


def _trees(leaf):
    return st.recursive(leaf, lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(words, st.sampled_from(LEAVES + list(GROUPS))), inner, max_size=4)),
        max_leaves=12)


values = _trees(scalars)
group_mappings = st.sampled_from(list(GROUPS)).flatmap(
    lambda g: st.dictionaries(st.sampled_from(GROUPS[g] + ["bogus"]), st.one_of(numbers, values),
                              max_size=4))
case_trees = st.dictionaries(st.sampled_from(list(GROUPS) + ["nope"]), st.one_of(group_mappings, values),
                             max_size=3)
axes = st.dictionaries(st.one_of(st.sampled_from(LEAVES + list(GROUPS)), words),
                       st.one_of(st.lists(st.one_of(numbers, group_mappings, values), max_size=4), values),
                       max_size=3)
samples = st.fixed_dictionaries({}, optional={
    "method": st.one_of(st.sampled_from(["lhs", "uniform", "sobol"]), values),
    "n": st.one_of(st.integers(-2, 40), values), "seed": st.one_of(st.integers(-1, 10**30), values),
    "ranges": st.one_of(st.dictionaries(st.sampled_from(LEAVES), st.lists(numbers, max_size=3), max_size=2),
                        values)})
studies = st.fixed_dictionaries({}, optional={
    "name": st.one_of(st.sampled_from(["ok", "a-b_1", "my study", "../x"]), scalars),
    "description": st.one_of(words, values),
    "base": st.one_of(case_trees, values), "grid": st.one_of(axes, values),
    "zip": st.one_of(axes, values), "sample": st.one_of(samples, values),
    "models": st.one_of(st.lists(st.sampled_from(["full", "simplified", "fast"]), max_size=3), values),
    "simulation": st.one_of(st.dictionaries(st.sampled_from(GROUPS["simulation"] + ["tend"]), numbers,
                                            max_size=4), values),
    "adequacy": st.one_of(st.fixed_dictionaries({}, optional={"tolerances": values, "channels": values}),
                          values),
    "extra": values,
})


def _loads_or_refuses(text: str) -> None:
    with mock.patch.object(study_limits, "MAX_CASES", CASE_LIMIT):
        try:
            result = parse_study(text, source="drawn.yaml")
        except StudyError as exc:
            message = str(exc)
            # every problem is said (in file order), each in a bounded line
            assert message.startswith("drawn.yaml: "), message
            assert exc.messages and all(m.startswith("drawn.yaml: ") and len(m) < 2000
                                        for m in exc.messages), message
        else:
            assert isinstance(result, Study) and 1 <= len(result.cases) <= CASE_LIMIT


@SETTINGS
@given(studies)
def test_random_studies_from_the_grammar_load_or_raise_the_tools_error(data):
    _loads_or_refuses(yaml.safe_dump(data, allow_unicode=True, sort_keys=False))


@SETTINGS
@given(st.sampled_from(sorted(SHIPPED)), st.lists(st.tuples(
    st.sampled_from(["insert", "delete", "replace"]), st.floats(0, 1, exclude_max=True),
    st.sampled_from(list(" \n\t:-[]{},&*!|>'\"#%@`?0123456789.e+x") + ["<<", "!!python/name:os.system",
                                                                       "*a", "&a", "\x00", "\x1b"])),
    min_size=1, max_size=4))
def test_mutated_shipped_studies_load_or_raise_the_tools_error(name, edits):
    text = SHIPPED[name]
    for op, where, piece in edits:
        at = int(where * len(text))
        if op == "insert":
            text = text[:at] + piece + text[at:]
        elif op == "delete":
            text = text[:at] + text[at + len(piece):]
        else:
            text = text[:at] + piece + text[at + 1:]
    _loads_or_refuses(text)


def test_the_shipped_studies_pass_the_property_unmutated():
    for text in SHIPPED.values():
        _loads_or_refuses(text)
