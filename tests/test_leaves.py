"""The table of inputs: every row reaches validation, defaults, units, docs and schema, and a
new leaf is one row."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from clfstudy import docgen, leaves, studyschema
from clfstudy.sim.aircraft import NOMINAL_CASE
from clfstudy.store import unit_of
from clfstudy.study import StudyError, check_case

ROOT = Path(__file__).parent.parent

# A value each rule rejects (and so every leaf of that rule).
BAD = {"positive": -1.0, "negative": 1.0, "nonnegative": -1.0, "nonzero": 0.0, "unit_open": 2.0, "right_angle": 95.0,
       "real": "nope", "count": -1, "choice": "nope", "schedule": [[1.0, 45200.0]]}


def _partial(leaf: leaves.Leaf, value) -> dict:
    """The partial case tree that sets one leaf, nested as a study file writes it."""
    node: dict = {}
    tree = {leaf.group: node}
    *parents, last = leaf.key.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value
    return tree


def _good(leaf: leaves.Leaf):
    if leaf.rule == "schedule":
        return json.loads(leaf.example)
    if leaf.rule == "choice":
        return leaf.choices[-1]
    if leaf.default is None or isinstance(leaf.default, str):
        return float(leaf.example)
    return leaf.default


def _schema_at(schema: dict, path: str) -> dict:
    node = schema["properties"]["base"]
    for part in path.split("."):
        node = node["properties"][part]
    return node


PATHS = [leaf.path for leaf in leaves.ROWS]


@pytest.mark.parametrize("path", PATHS)
def test_every_row_reaches_validation_defaults_units_docs_and_schema(path):
    leaf = leaves.row(path)
    # validation: a value against the rule is refused with the leaf's path; a good one kept
    with pytest.raises(StudyError, match=rf"{leaf.key.split('.')[-1]}"):
        check_case(_partial(leaf, BAD[leaf.rule]))
    tree = check_case(_partial(leaf, _good(leaf)))
    assert tree[leaf.group][leaf.key] == _good(leaf)
    # defaults: the nominal case is the table's
    if leaf.default is leaves.ABSENT:
        assert leaf.key not in NOMINAL_CASE[leaf.group]
    else:
        assert NOMINAL_CASE[leaf.group][leaf.key] == leaf.default
    # units: the stored unit is the row's
    if leaf.rule not in ("schedule", "choice"):
        assert unit_of(path) == (leaf.unit or "1")
    # docs: the reference page names the leaf with its description
    assert any(line.startswith(f"| `{path}` |") and leaf.doc in line
               for line in docgen.case_tree_table().splitlines())
    # schema: the JSON Schema has the leaf, its description and its default
    node = _schema_at(studyschema.study_schema(), path)
    assert leaf.doc in node["description"]
    if leaf.default is not None and leaf.default is not leaves.ABSENT:
        assert node["default"] == leaf.default


def test_si_conversion_follows_the_row():
    from clfstudy.sim.aircraft import resolve

    params = resolve(check_case({"limits": {"dm_max_deg": 12.5}, "maneuver": {"omega": 0.3}}))
    assert params.dm_max == 12.5 * leaves.DEG and params.omega == 0.3
    assert leaves.DEG == __import__("math").radians(1.0)


_NEW_LEAF = r"""
import json
from clfstudy import leaves
leaves.ROWS = leaves.ROWS + (leaves.Leaf("aircraft.CZ_test", "positive", 0.75, "m", doc="a new test leaf"),)
from clfstudy import docgen, studyschema
from clfstudy.sim.aircraft import NOMINAL_CASE
from clfstudy.inputs import flatten
from clfstudy.store import unit_of
from clfstudy.study import StudyError, check_case, parse_study
try:
    check_case({"aircraft": {"CZ_test": -1}})
    refused = ""
except StudyError as e:
    refused = str(e)
study = parse_study("name: n\ngrid: {aircraft.CZ_test: [0.5, 1.0]}\n")
node = studyschema.study_schema()["properties"]["base"]["properties"]["aircraft"]["properties"]["CZ_test"]
print(json.dumps({
    "refused": refused, "default": NOMINAL_CASE["aircraft"]["CZ_test"], "unit": unit_of("aircraft.CZ_test"),
    "column": flatten(study.cases[1].tree)["aircraft.CZ_test"], "axes": list(study.axes),
    "docs": [l for l in docgen.case_tree_table().splitlines() if "CZ_test" in l],
    "schema": node}))
"""


def test_a_new_leaf_is_one_row():
    """One row added to the table (nothing else) is validated, defaulted, stored with its unit,
    documented and in the schema."""
    done = subprocess.run([sys.executable, "-c", _NEW_LEAF], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    out = json.loads(done.stdout)
    assert "aircraft.CZ_test" in out["refused"] and "positive" in out["refused"]
    assert out["default"] == 0.75 and out["unit"] == "m" and out["column"] == 1.0
    assert out["axes"] == ["aircraft.CZ_test"]
    assert len(out["docs"]) == 1 and "a new test leaf" in out["docs"][0] and "0.75" in out["docs"][0]
    assert out["schema"]["default"] == 0.75 and out["schema"]["exclusiveMinimum"] == 0
