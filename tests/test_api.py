"""The public API: validated inputs with the study file's messages, types, docs (the README's examples: tests/test_docs.py)."""
from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

import clfstudy
from clfstudy.study import StudyError, parse_study

ROOT = Path(__file__).resolve().parents[1]


def test_simulate_rejects_a_typo_like_the_study_file():
    with pytest.raises(StudyError, match=r"case: aircraft\.CY_dmm: unknown key 'CY_dmm'; "
                                         r"did you mean 'CY_dm'\?"):
        clfstudy.simulate({"aircraft": {"CY_dmm": 0.3}})
    # the same typo in a study file's base gets the same words
    with pytest.raises(StudyError, match=r"base\.aircraft\.CY_dmm .*unknown key 'CY_dmm'; "
                                         r"did you mean 'CY_dm'\?"):
        parse_study("name: s\nbase: {aircraft: {CY_dmm: 0.3}}\n")


@pytest.mark.parametrize("case, message", [
    ({"gains": {"a1": 1.0}}, r"case: gains\.a1: got 1\.0; expected a negative number"),
    ({"engine": {"thrust": 45000, "schedule": [[0, 45000]]}}, "give either engine.thrust or engine.schedule"),
    ({"simulation": {"dt_out": 0.07}}, r"t_end must be an output time"),
    ({"wing": {}}, r"unknown group 'wing'"),
    ({"aircraft": {"mass": "heavy"}}, r"expected a positive number \[kg\], got the string 'heavy'"),
])
def test_simulate_validates_every_rule(case, message):
    with pytest.raises(StudyError, match=message):
        clfstudy.simulate(case)


def test_simulate_rejects_bad_model_and_options():
    with pytest.raises(ValueError, match=r"unknown model 'ful'; did you mean 'full'\?"):
        clfstudy.simulate(None, "ful")
    with pytest.raises(ValueError, match=r"rtol: expected a positive number, got -1"):
        clfstudy.simulate(None, rtol=-1)
    with pytest.raises(TypeError, match="unexpected keyword argument 'rtoll'"):
        clfstudy.simulate(None, rtoll=1e-6)


def test_simulate_of_a_partial_case_is_the_merged_case():
    short = {"simulation": {"t_end": 2.0, "dt_out": 0.1}}
    a = clfstudy.simulate({**short, "aircraft": {"CY_dm": 0.0}}, "full")
    b = clfstudy.simulate({**short, "aircraft": {"CY_dm": 0.0}}, "simplified")
    # with CY_dm = 0 the full model is the simplified one: the same trajectory
    assert a.status == b.status == "completed"
    assert (a["theta"] == b["theta"]).all()
    c = clfstudy.simulate(short, "full")
    assert not (a["theta"] == c["theta"]).all()  # the nominal CY_dm 0.3 is not 0


@pytest.mark.parametrize("name", clfstudy.__all__[1:])
def test_public_functions_are_typed_and_documented(name):
    fn = getattr(clfstudy, name)
    sig = inspect.signature(fn)
    assert sig.return_annotation is not inspect.Signature.empty, name
    for p in sig.parameters.values():
        assert p.annotation is not inspect.Parameter.empty, f"{name}({p.name})"
    doc = inspect.getdoc(fn)
    assert "Parameters\n----------" in doc and "Returns\n-------" in doc
    for p in sig.parameters:
        assert re.search(rf"^({p}|\w+(, \w+)*, {p})\b", doc, re.M), f"{name}: {p} undocumented"


def test_package_ships_py_typed():
    assert (Path(clfstudy.__file__).parent / "py.typed").is_file()
    assert '"py.typed"' in (ROOT / "pyproject.toml").read_text()
