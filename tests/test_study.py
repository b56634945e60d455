"""Tests of clfstudy.study: validation, expansion order, sampling, stable ids."""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfstudy import study as study_mod
from clfstudy.study import limits as study_limits
from clfstudy import version
from clfstudy.sim.aircraft import NOMINAL_CASE
from clfstudy.study import (
    DEFAULT_TOLERANCES, Case, StudyError, load_study, parse_study, study_from_mapping,
)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
HEX16 = re.compile(r"[0-9a-f]{16}")


def values(study, *paths):
    """Per case, the tuple of the given dotted inputs."""
    return [tuple(c.inputs[p] for p in paths) for c in study.cases]


# ---------------------------------------------------------------- expansion
def test_no_axes_gives_the_base_case_only():
    s = parse_study("name: one\nbase: {initial: {q: 0.01}}\n")
    assert len(s.cases) == 1
    (case,) = s.cases
    expected = json.loads(json.dumps(NOMINAL_CASE))
    expected["initial"]["q"] = 0.01
    assert case.tree == expected
    assert case.index == 0
    assert s.axes == {}
    assert s.models == ("simplified", "full")
    assert s.tolerances == DEFAULT_TOLERANCES
    assert s.channels == ("theta", "pitch", "alpha", "q", "v")
    assert s.adequacy is True
    assert s.description == ""
    assert s.path is None


def test_grid_is_a_product_with_the_first_axis_slowest():
    s = parse_study("name: g\ngrid:\n  aircraft.mass: [9000, 9300, 9600]\n  engine.thrust: [45000, 46000]\n")
    assert values(s, "aircraft.mass", "engine.thrust") == [
        (9000.0, 45000.0), (9000.0, 46000.0), (9300.0, 45000.0),
        (9300.0, 46000.0), (9600.0, 45000.0), (9600.0, 46000.0)]
    assert [c.index for c in s.cases] == list(range(6))
    assert s.axes == {"aircraft.mass": [9000.0, 9300.0, 9600.0], "engine.thrust": [45000.0, 46000.0]}


def test_zip_lists_vary_together_as_one_axis():
    s = parse_study("name: z\nzip:\n  aircraft.mass: [9000, 9300, 9600]\n  engine.thrust: [45000, 46000, 47000]\n")
    assert values(s, "aircraft.mass", "engine.thrust") == [
        (9000.0, 45000.0), (9300.0, 46000.0), (9600.0, 47000.0)]
    assert s.axes == {"zip(aircraft.mass, engine.thrust)":
                      [(9000.0, 45000.0), (9300.0, 46000.0), (9600.0, 47000.0)]}


def test_grid_and_zip_multiply_with_zip_after_the_grid_axes():
    s = parse_study("name: gz\ngrid: {aircraft.CY_dm: [0.0, 0.3]}\n"
                    "zip: {aircraft.mass: [9000, 9600], engine.thrust: [45000, 47000]}\n")
    assert values(s, "aircraft.CY_dm", "aircraft.mass", "engine.thrust") == [
        (0.0, 9000.0, 45000.0), (0.0, 9600.0, 47000.0),
        (0.3, 9000.0, 45000.0), (0.3, 9600.0, 47000.0)]
    assert list(s.axes) == ["aircraft.CY_dm", "zip(aircraft.mass, engine.thrust)"]


def test_empty_zip_and_grid_mappings_add_no_axis():
    assert len(parse_study("name: e\ngrid: {}\nzip: {}\n").cases) == 1


SAMPLE = ("name: s\nsample: {{method: {method}, n: {n}, seed: {seed}, ranges: "
          "{{aircraft.mass: [9200, 9400], initial.theta_deg: [4.0, 6.0]}}}}\n")


@pytest.mark.parametrize("method", ["uniform", "lhs"])
def test_sample_count_ranges_and_seed(method):
    s = parse_study(SAMPLE.format(method=method, n=40, seed=7))
    mass = np.array([c.inputs["aircraft.mass"] for c in s.cases])
    theta = np.array([c.inputs["initial.theta_deg"] for c in s.cases])
    assert len(s.cases) == 40
    assert mass.min() >= 9200 and mass.max() <= 9400
    assert theta.min() >= 4.0 and theta.max() <= 6.0
    assert len(set(mass)) == 40
    assert s.axes["aircraft.mass"] == list(mass)
    again = parse_study(SAMPLE.format(method=method, n=40, seed=7))
    assert [c.case_id for c in again.cases] == [c.case_id for c in s.cases]
    other = parse_study(SAMPLE.format(method=method, n=40, seed=8))
    assert not np.allclose(mass, [c.inputs["aircraft.mass"] for c in other.cases])


def test_lhs_puts_one_point_in_each_bin_of_each_dimension():
    n = 50
    s = parse_study(SAMPLE.format(method="lhs", n=n, seed=3))
    for path, (lo, hi) in (("aircraft.mass", (9200, 9400)), ("initial.theta_deg", (4.0, 6.0))):
        x = np.array([c.inputs[path] for c in s.cases])
        bins = np.floor((x - lo) / (hi - lo) * n).astype(int)
        assert sorted(bins) == list(range(n))


def test_uniform_sample_is_not_stratified_but_lhs_is():
    # A uniform sample of 50 points leaves some of 50 bins empty (prob. 1 - 50!/50^50).
    s = parse_study(SAMPLE.format(method="uniform", n=50, seed=3))
    x = np.array([c.inputs["aircraft.mass"] for c in s.cases])
    assert len(set(np.floor((x - 9200) / 200 * 50).astype(int))) < 50


def test_sample_combines_with_the_grid_innermost():
    s = parse_study("name: sg\ngrid: {aircraft.CY_dm: [0.0, 0.3]}\n"
                    "sample: {method: uniform, n: 5, seed: 1, ranges: {aircraft.mass: [9200, 9400]}}\n")
    assert len(s.cases) == 10
    got = values(s, "aircraft.CY_dm", "aircraft.mass")
    assert [g[0] for g in got] == [0.0] * 5 + [0.3] * 5
    assert [g[1] for g in got[:5]] == [g[1] for g in got[5:]]
    assert list(s.axes) == ["aircraft.CY_dm", "aircraft.mass"]


def test_sample_points_follow_the_documented_generator():
    s = parse_study("name: u\nsample: {method: uniform, n: 4, seed: 11, ranges: {aircraft.mass: [9000, 9500]}}\n")
    expected = 9000 + np.random.default_rng(11).random((4, 1))[:, 0] * 500
    assert [c.inputs["aircraft.mass"] for c in s.cases] == pytest.approx(list(expected), rel=0, abs=1e-9)


# ---------------------------------------------------------------- resolution
def test_group_value_replaces_the_subtree_merged_over_nominal():
    s = parse_study("name: m\nbase: {gains: {a4: -3}, initial: {q: 0.02}}\n"
                    "grid:\n  gains:\n    - {a1: -2}\n    - {a1: -0.5, a2: -1, a3: -2, a4: -0.5}\n")
    assert s.cases[0].tree["gains"] == {"a1": -2.0, "a2": -2.0, "a3": -4.0, "a4": -1.0}
    assert s.cases[1].tree["gains"] == {"a1": -0.5, "a2": -1.0, "a3": -2.0, "a4": -0.5}
    assert s.cases[0].tree["initial"]["q"] == 0.02  # other base groups still apply
    assert s.axes["gains"] == [{"a1": -2.0}, {"a1": -0.5, "a2": -1.0, "a3": -2.0, "a4": -0.5}]


def test_schedule_replaces_thrust_and_is_a_list_input_with_the_initial_thrust():
    s = parse_study("name: f\nbase: {engine: {thrust: 45000}}\n"
                    "grid: {engine.schedule: [[[0, 45200], [10, 22600]]]}\n")
    (case,) = s.cases
    assert case.tree["engine"] == {"schedule": [[0.0, 45200.0], [10.0, 22600.0]]}
    assert case.inputs["engine.thrust"] == 45200.0  # the initial thrust, always present
    assert case.inputs["engine.schedule"] == [[0.0, 45200.0], [10.0, 22600.0]]
    (constant,) = parse_study("name: f\nbase: {engine: {schedule: [[0, 44000]]}}\n").cases
    assert constant.inputs["engine.schedule"] is None  # a constant thrust has no schedule
    assert constant.inputs["engine.thrust"] == 44000.0


def test_thrust_replaces_a_base_schedule():
    s = parse_study("name: f\nbase: {engine: {schedule: [[0, 45200], [10, 22600]]}}\n"
                    "grid: {engine.thrust: [44000]}\n")
    assert s.cases[0].tree["engine"] == {"thrust": 44000.0}


def test_simulation_section_applies_over_base_and_under_the_axes():
    s = parse_study("name: s\nbase: {simulation: {t_end: 10, rtol: 1.0e-6}}\n"
                    "simulation: {t_end: 20, atol: 1.0e-9}\ngrid: {simulation.rtol: [1.0e-5, 1.0e-7]}\n")
    assert [c.tree["simulation"] for c in s.cases] == [
        {"t_end": 20.0, "dt_out": 0.05, "rtol": 1e-5, "atol": 1e-9, "method": "auto"},
        {"t_end": 20.0, "dt_out": 0.05, "rtol": 1e-7, "atol": 1e-9, "method": "auto"}]


def test_inputs_hold_every_leaf_with_the_words_in_mode_columns():
    (case,) = parse_study("name: i\n").cases
    (given,) = parse_study("name: i\nbase: {initial: {theta_deg: 4.0}}\n").cases
    assert list(case.inputs) == list(given.inputs)  # one set of columns for every study
    # every leaf (37 of the plant and the run, 10 of wind, 14 controller beliefs), the engine's
    # alternatives both, and a mode column per word-accepting leaf
    assert len(case.inputs) == sum(len(group) for group in NOMINAL_CASE.values()) + 1 + 3 == 66
    assert case.inputs["aircraft.mass"] == 9300.0
    assert case.inputs["initial.theta_deg"] is None  # resolved by the run (inputs.resolve_initial)
    assert case.inputs["initial.theta_deg_mode"] == "ref"
    assert case.inputs["initial.dP_mode"] == "trim"
    assert given.inputs["initial.theta_deg"] == 4.0
    assert given.inputs["initial.theta_deg_mode"] == "given"


def test_exponent_without_dot_reads_as_a_number():
    (case,) = parse_study("name: x\nsimulation: {rtol: 1e-7, atol: 1E-9}\n").cases
    assert case.tree["simulation"]["rtol"] == 1e-7
    assert case.tree["simulation"]["atol"] == 1e-9


# ---------------------------------------------------------------- ids
def test_ids_are_stable_and_independent_of_number_spelling():
    a = parse_study("name: a\ngrid: {aircraft.mass: [9300, 9400]}\n")
    b = parse_study("name: b\ngrid: {aircraft.mass: [9300.0, 9.4e3]}\n")
    assert all(HEX16.fullmatch(c.case_id) for c in a.cases)
    assert [c.case_id for c in a.cases] == [c.case_id for c in b.cases]
    assert a.cases[0].case_id == parse_study("name: n\n").cases[0].case_id  # 9300 is nominal
    assert a.study_hash == b.study_hash and HEX16.fullmatch(a.study_hash)


def test_id_is_the_documented_hash():
    (case,) = parse_study("name: h\n").cases
    text = json.dumps({"tree": case.tree}, sort_keys=True, separators=(",", ":"))
    assert case.case_id == hashlib.sha256(text.encode()).hexdigest()[:16]


def test_ids_are_the_same_in_another_process():
    code = ("from clfstudy.study import load_study; "
            f"print(' '.join(c.case_id for c in load_study({str(STUDIES / 'quick.yaml')!r}).cases))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=STUDIES.parent, env={"PYTHONHASHSEED": "123", "PATH": ""})
    assert out.stdout.split() == [c.case_id for c in load_study(STUDIES / "quick.yaml").cases]


@pytest.mark.parametrize("base", [
    "{aircraft: {mass: 9300.000001}}", "{engine: {thrust: 45201}}", "{initial: {theta_deg: 5.0}}",
    "{initial: {dP: -0.08}}", "{gains: {a4: -1.5}}", "{simulation: {rtol: 1.0e-9}}",
    "{engine: {schedule: [[0, 45200]]}}", "{limits: {dP_max_deg: 21}}",
])
def test_ids_differ_when_any_value_differs(base):
    nominal = parse_study("name: n\n").cases[0].case_id
    changed = parse_study(f"name: n\nbase: {base}\n").cases[0].case_id
    assert changed != nominal


def test_ids_do_not_depend_on_the_code_version(monkeypatch):
    """The same case has the same id whatever code computes it (issue 12; it used to hash
    the simulation code too)."""
    before = parse_study("name: c\n").cases[0].case_id
    hashes = version.kernel_hash(), version.metric_hash()
    monkeypatch.setattr(version, "KERNEL_MODULES", version.KERNEL_MODULES + ("cli.py",))
    monkeypatch.setattr(version, "METRIC_MODULES", version.METRIC_MODULES + ("report/pages.py",))
    assert (version.kernel_hash(), version.metric_hash()) != hashes  # other code ...
    assert parse_study("name: c\n").cases[0].case_id == before  # ... the same case id


def test_study_hash_covers_models_tolerances_and_channels():
    hashes = {parse_study(text).study_hash for text in (
        "name: h\n", "name: h\nmodels: [full]\n", "name: h\nadequacy: {tolerances: {h: 31}}\n",
        "name: h\nadequacy: {channels: [theta, dm]}\n", "name: h\nadequacy: {enabled: false}\n")}
    assert len(hashes) == 5
    assert parse_study("name: h\n").study_hash == parse_study("name: other\n").study_hash


def test_models_adequacy_are_normalised():
    s = parse_study("name: m\nmodels: [full, simplified]\n"
                    "adequacy: {tolerances: {theta_deg: 2}, channels: [theta, dm, dP]}\n")
    assert s.models == ("simplified", "full")
    assert s.tolerances == {**DEFAULT_TOLERANCES, "theta_deg": 2.0}
    assert s.channels == ("theta", "dm", "dP")
    assert s.adequacy is True
    off = parse_study("name: m\nadequacy: {enabled: false}\n")
    assert off.adequacy is False and off.channels == ("theta", "pitch", "alpha", "q", "v")


def test_mapping_entry_point_round_trips_through_its_source_text():
    s = study_from_mapping({"name": "m", "grid": {"aircraft.mass": (9200, 9400)}})
    again = parse_study(s.source_text)
    assert [c.case_id for c in again.cases] == [c.case_id for c in s.cases]
    assert len(s.cases) == 2


def test_case_and_study_are_frozen_and_hashable():
    s = parse_study("name: f\n")
    case = s.cases[0]
    assert isinstance(case, Case) and {case, case} == {case}
    with pytest.raises(AttributeError):
        case.index = 3  # type: ignore[misc]
    assert hash(s) == hash(s.study_hash)


# ---------------------------------------------------------------- bad input
BAD = [
    # (yaml text, pinned message)
    ("name: a\ngird: {aircraft.mass: [1]}\n", r"<string>: gird \(line 2\): unknown key 'gird'; did you mean 'grid'\?"),
    ("name: a\ngrid:\n  aircraft.mas: [9300]\n",
     r"grid\.aircraft\.mas \(line 3\): unknown key 'mas'; did you mean 'mass'\? Allowed: mass, wing_area, "),
    ("name: a\nbase:\n  aircraft:\n    mas: 9300\n", r"base\.aircraft\.mas \(line 4\): unknown key 'mas'; did you mean 'mass'"),
    ("name: a\nbase: {aircaft: {mass: 1}}\n", r"base\.aircaft \(line 2\): unknown group 'aircaft'; did you mean 'aircraft'"),
    ("name: a\ngrid: {mass: [9300]}\n", r"grid\.mass \(line 2\): unknown group 'mass'; did you mean 'aircraft\.mass'"),
    ("name: a\ngrid: {aircraft.mass.x: [1]}\n", r"grid\.aircraft\.mass\.x .*unknown key 'mass\.x'; did you mean 'mass'"),
    ("name: a\ngrid: {aircraft.mass: [9300, heavy]}\n",
     r"grid\.aircraft\.mass\[1\] \(line 2\): expected a positive number \[kg\], got the string 'heavy'; write e\.g\. 9300\.0"),
    ("name: a\nbase: {aircraft: {mass: '9300'}}\n", r"base\.aircraft\.mass .*got the string '9300'.*remove the quotes"),
    ("name: a\nbase: {aircraft: {CX0: true}}\n", r"base\.aircraft\.CX0 .*got a boolean \(true\)"),
    ("name: a\nbase: {aircraft: {mass: .nan}}\n", r"base\.aircraft\.mass .*got \.nan, which is not finite"),
    ("name: a\ngrid: {engine.thrust: [.inf]}\n", r"grid\.engine\.thrust\[0\] .*got \.inf, which is not finite"),
    ("name: a\nbase: {initial: {h: -.inf}}\n", r"base\.initial\.h .*got -\.inf, which is not finite"),
    ("name: a\ngrid: {aircraft.mass: []}\n", r"grid\.aircraft\.mass \(line 2\): empty list"),
    ("name: a\ngrid: {aircraft.mass: 9300}\n", r"grid\.aircraft\.mass .*expected a list of values"),
    ("name: a\nzip: {aircraft.mass: [1, 2, 3], engine.thrust: [1, 2]}\n",
     r"zip\.engine\.thrust \(line 2\): has 2 values but zip\.aircraft\.mass has 3; all zip lists must have the same length"),
    ("name: a\ngrid: {gains.a1: [-1, 0.5]}\n",
     r"grid\.gains\.a1\[1\] .*got 0\.5; expected a negative number \[1/s\], e\.g\. -1\.0"),
    ("name: a\nbase: {gains: {a3: 0}}\n", r"base\.gains\.a3 .*expected a negative number"),
    ("name: a\ngrid: {gains: [{a1: -1, a2: 2}]}\n", r"grid\.gains\[0\]\.a2 .*expected a negative number"),
    ("name: a\ngrid: {gains: [-1]}\n", r"grid\.gains\[0\] .*expected a mapping of gains keys"),
    ("name: my study\n", r"name \(line 1\): unsafe name 'my study'.*e\.g\. name: my_study"),
    ("name: ../etc\n", r"unsafe name '\.\./etc'"),
    ("name: 12\n", r"name \(line 1\): expected text, got 12 \(YAML reads an unquoted 12 as a number\); "
                    r"quote it: name: \"12\""),
    ("name: 123\n", r"quote it: name: \"123\""),
    ("name: 2024-01-01\n", r"as a date\); quote it: name: \"2024-01-01\""),
    ("name: " + "a" * 300 + "\n", r"name \(line 1\): the name has 300 characters, more than 100"),
    ("name: a\n? [1, 2]\n: x\n", r"unsupported YAML \(line 2, column 3\): a key is a list or a mapping; keys "
                                 r"must be plain words such as aircraft\.mass$"),
    ("name: a\nbase: {aircraft: {mass: " + "9" * 400 + "}}\n",
     r"line 2: a whole number of 400 digits; numbers have at most 30 digits"),
    ("name: a\nsample: {method: lhs, n: 3, seed: " + "7" * 40 + ", ranges: {aircraft.mass: [1, 2]}}\n",
     r"line 2: a whole number of 40 digits"),
    ("name: a\nbase: " + "[" * 600 + "]" * 600 + "\n", r"line 2: the YAML is nested more than 32 levels deep"),
    ("name: a\nbase:\n" + "".join("  " * i + f"k{i}:\n" for i in range(1, 700)) + "  " * 700 + "x: 1\n",
     r"the YAML is nested more than 32 levels deep"),
    ("name: a\nsimulation: {t_end: 1.0, dt_out: 1.0e-9}\n",
     r"simulation\.dt_out \(line 2\): case 0: t_end / dt_out = 1\.0 / 1e-09 gives 1000000001 output samples "
     r"per run, more than 20001 .*make dt_out at least 5e-05 s"),
    ("name: a\nsimulation: {t_end: 31.4, dt_out: 1.0e-6}\n", r"gives 31400001 output samples per run"),
    ("description: x\n", r"missing required key 'name'"),
    ("name: a\ndescription: [1]\n", r"description .*expected text"),
    ("name: a\ngrid: {aircraft.mass: [1, 2}\n", r"YAML syntax error \(line 2, column \d+\)"),
    ("- name: a\n", r"the study must be a mapping .* got a list"),
    ("", r"the study must be a mapping .* got nothing \(null\)"),
    ("name: a\nname: b\n", r"name \(line 2\): duplicate key 'name' \(first at line 1\)"),
    ("name: a\nbase: !!python/object/apply:os.system [echo hi]\n", r"unsupported YAML \(line 2"),
    ("name: a\ngrid: {initial.theta_deg: [ref, Ref]}\n",
     r"grid\.initial\.theta_deg\[1\] .*expected a finite number \[deg\] or 'ref', got the string 'Ref'"),
    ("name: a\nbase: {initial: {dP: ref}}\n", r"base\.initial\.dP .*or 'trim', got the string 'ref'"),
    ("name: a\ngrid: {engine.schedule: [[[1, 45200]]]}\n", r"grid\.engine\.schedule\[0\]\[0\]\[0\] .*must start at t = 0"),
    ("name: a\ngrid: {engine.schedule: [[[0, 45200], [5, 1], [5, 2]]]}\n",
     r"grid\.engine\.schedule\[0\]\[2\]\[0\] .*times must increase strictly"),
    ("name: a\nbase: {engine: {schedule: [[0, 45200], [5, 0]]}}\n",
     r"base\.engine\.schedule\[1\]\[1\] .*expected a positive thrust"),
    ("name: a\nbase: {engine: {schedule: []}}\n", r"base\.engine\.schedule .*non-empty list"),
    ("name: a\nbase: {engine: {schedule: [45200]}}\n", r"base\.engine\.schedule\[0\] .*pair"),
    ("name: a\nbase: {engine: {thrust: 1, schedule: [[0, 1]]}}\n", r"base\.engine .*either engine\.thrust or engine\.schedule"),
    ("name: a\ngrid: {engine.thrust: [0]}\n", r"grid\.engine\.thrust\[0\] .*expected a positive number \[N\]"),
    ("name: a\nbase: {aircraft: {Izz: -1}}\n", r"base\.aircraft\.Izz .*positive"),
    ("name: a\nbase: {aircraft: {Cm_dm: 0}}\n", r"base\.aircraft\.Cm_dm .*non-zero"),
    ("name: a\nbase: {atmosphere: {rho_scale: 0}}\n", r"base\.atmosphere\.rho_scale .*positive"),
    ("name: a\nbase: {limits: {dP_max_deg: -20}}\n", r"base\.limits\.dP_max_deg .*positive number \[deg\]"),
    ("name: a\nbase: {maneuver: {omega: -0.2}}\n", r"base\.maneuver\.omega .*a number >= 0"),
    ("name: a\nbase: {initial: {v: 0}}\n", r"base\.initial\.v .*positive number \[m/s\]"),
    ("name: a\nsimulation: {t_end: 0}\n", r"simulation\.t_end .*positive"),
    ("name: a\nsimulation: {rtol: 1}\n", r"simulation\.rtol .*between 0 and 1"),
    ("name: a\nsimulation: {atol: 0}\n", r"simulation\.atol .*positive"),
    ("name: a\nsimulation: {t_end: 1.0, dt_out: 2.0}\n",
     r"simulation\.dt_out \(line 2\): case 0: simulation\.dt_out = 2\.0 is larger than simulation\.t_end = 1\.0"),
    ("name: a\ngrid: {simulation.dt_out: [0.05, 0.03]}\n",
     r"grid\.simulation\.dt_out\[1\] .*case 1: .*not a whole number of dt_out"),
    ("name: a\nsimulation: {tend: 3}\n", r"simulation\.tend .*did you mean 't_end'"),
    ("name: a\ngrid: {gains: [{a1: -2}], gains.a2: [-1]}\n",
     r"grid\.gains\.a2 .*overlaps grid\.gains: an input may vary along one axis only"),
    ("name: a\ngrid: {engine.thrust: [1]}\nzip: {engine.schedule: [[[0, 1]]]}\n",
     r"zip\.engine\.schedule .*alternatives"),
    ("name: a\ngrid: {aircraft.mass: [9300, 9300.0]}\n", r"grid\.aircraft\.mass\[1\] .*repeats grid\.aircraft\.mass\[0\]"),
    ("name: a\ngrid: {gains: [{a1: -1}, {a2: -2}]}\n", r"grid\.gains\[1\] .*repeats grid\.gains\[0\]"),
    ("name: a\nsample: {method: lsh, n: 3, seed: 1, ranges: {aircraft.mass: [1, 2]}}\n",
     r"sample\.method .*unknown method 'lsh'; did you mean 'lhs'"),
    ("name: a\nsample: {method: lhs, n: 0, seed: 1, ranges: {aircraft.mass: [1, 2]}}\n", r"sample\.n .*positive whole number"),
    ("name: a\nsample: {method: lhs, n: true, seed: 1, ranges: {aircraft.mass: [1, 2]}}\n", r"sample\.n .*boolean"),
    ("name: a\nsample: {method: lhs, n: 3, ranges: {aircraft.mass: [1, 2]}}\n", r"sample .*missing key 'seed'"),
    ("name: a\nsample: {method: lhs, n: 3, seed: -1, ranges: {aircraft.mass: [1, 2]}}\n", r"sample\.seed .*>= 0"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {aircraft.mass: [2, 1]}}\n",
     r"sample\.ranges\.aircraft\.mass .*low 2\.0 is not below high 1\.0"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {aircraft.mass: [1, .inf]}}\n",
     r"sample\.ranges\.aircraft\.mass\[1\] .*not finite"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {gains: [-2, -1]}}\n", r"sample\.ranges\.gains .*not a numeric leaf"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {engine.schedule: [1, 2]}}\n",
     r"sample\.ranges\.engine\.schedule .*not a numeric leaf"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {aircraft.mass: [1]}}\n", r"expected \[low, high\]"),
    ("name: a\ngrid: {aircraft.mass: [1, 2]}\nsample: {method: lhs, n: 3, seed: 1, ranges: {aircraft.mass: [1, 2]}}\n",
     r"sample\.ranges\.aircraft\.mass .*overlaps grid\.aircraft\.mass"),
    ("name: a\nsample: {method: lhs, n: 3, seed: 1, ranges: {aircraft.mass: [1, 2]}, size: 3}\n",
     r"sample\.size .*unknown key 'size'"),
    ("name: a\nmodels: [simple]\n", r"models\[0\] .*unknown model 'simple'; did you mean 'simplified'"),
    ("name: a\nmodels: [full, full]\n", r"models\[1\] .*listed twice"),
    ("name: a\nmodels: []\n", r"models .*empty list"),
    ("name: a\nadequacy: {tolerances: {theta: 1}}\n", r"adequacy\.tolerances\.theta .*did you mean 'theta_deg'"),
    ("name: a\nadequacy: {tolerances: {h: -1}}\n", r"adequacy\.tolerances\.h .*expected a positive number"),
    ("name: a\nadequacy: {channels: [theta, speed]}\n", r"adequacy\.channels\[1\] .*unknown channel 'speed'"),
    ("name: a\nadequacy: {tolerance: {h: 1}}\n", r"adequacy\.tolerance .*did you mean 'tolerances'"),
    ("name: a\nadequacy: {enabled: no_thanks}\n", r"adequacy\.enabled .*expected true or false, got the string"),
    ("name: a\nadequacy: {enable: false}\n", r"adequacy\.enable .*did you mean 'enabled'"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_input_is_refused_with_its_path(text, message):
    with pytest.raises(StudyError, match=message):
        parse_study(text)


def test_error_message_names_the_file_and_line(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("name: x\ngrid:\n  aircraft.CY_dm: [0.0]\n  aircraft.mas: [9300]\n")
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert str(info.value) == (
        f"{path}: grid.aircraft.mas (line 4): unknown key 'mas'; did you mean 'mass'? Allowed: mass, "
        "wing_area, chord, Izz, CY_alpha, CY_dm, CX0, k, Cm_alpha, Cm_dm, Cm_q, x_P, y_P")


def test_colliding_cases_are_refused_with_their_indices():
    tiny = math.nextafter(1.0, 2.0)
    with pytest.raises(StudyError, match=r"cases \d+ and \d+ resolve to the same case tree"):
        study_from_mapping({"name": "d", "sample": {"method": "uniform", "n": 20, "seed": 0,
                                                    "ranges": {"atmosphere.rho_scale": [1.0, tiny]}}})


def test_too_many_cases_are_refused_before_expansion():
    axes = {f"aircraft.{k}": [1.0 + i for i in range(10)] for k in ("mass", "chord", "Izz", "k", "x_P", "y_P")}
    with pytest.raises(StudyError, match=r"the study expands to 2000000 cases, more than 1000000; reduce"):
        study_from_mapping({"name": "big", "grid": {**axes, "aircraft.CX0": [0.0, 0.01]}})
    with pytest.raises(StudyError, match=r"sample\.n: 2000000 points is more than the 1000000 cases"):
        study_from_mapping({"name": "big", "sample": {"method": "lhs", "n": 2_000_000, "seed": 0,
                                                      "ranges": {"aircraft.mass": [9200, 9400]}}})


def test_case_count_comes_before_any_value_is_checked():
    # every value is wrong, but the count (10^7) is refused first: no value was looked at
    axes = {f"aircraft.{k}": ["bad"] * 10 for k in ("mass", "chord", "Izz", "k", "x_P", "y_P", "CX0")}
    with pytest.raises(StudyError, match=r"the study expands to 10000000 cases, more than 1000000"):
        study_from_mapping({"name": "big", "grid": axes})
    with pytest.raises(StudyError, match=r"the study expands to 2000000 cases"):
        study_from_mapping({"name": "big", "grid": {"aircraft.mass": ["x"] * 2000},
                            "zip": {"engine.thrust": [0] * 1000},
                            "sample": {"method": "?", "n": 1}})


def test_a_study_file_over_the_size_cap_is_refused_before_parsing(tmp_path):
    path = tmp_path / "huge.yaml"
    values = ", ".join(str(9000 + i % 1000 + i / 1e6) for i in range(950_000))  # about 12 MB
    path.write_text(f"name: huge\ngrid:\n  aircraft.mass: [{values}]\n")
    assert path.stat().st_size > 12e6
    with pytest.raises(StudyError, match=r"huge\.yaml: the file has 1\d\.\d MiB, more than the 10\.0 MiB a "
                                         r"study file may have"):
        load_study(path)


def test_output_budget_is_checked_before_running(monkeypatch):
    monkeypatch.setattr(study_limits, "MAX_OUTPUT_BYTES", 10_000_000)
    with pytest.raises(StudyError, match=r"the study would write about 30\.7 MiB of trajectories \(100 cases x "
                                         r"2 models x their output samples x 256 bytes\), more than the 9\.5 MiB"):
        parse_study("name: a\nsimulation: {t_end: 31.4, dt_out: 0.05}\n"
                    "grid: {aircraft.mass: [" + ", ".join(str(9000 + i) for i in range(100)) + "]}\n")
    s = parse_study("name: a\nsimulation: {t_end: 1.0, dt_out: 0.05}\n")
    assert study_mod.samples_per_run(s.cases[0]) == 21
    assert study_mod.output_bytes(s.cases, s.models) == 21 * 2 * 256


def test_yaml_merge_override_is_accepted_and_duplicates_still_refused():
    s = parse_study("name: a\nbase:\n  aircraft: &b {mass: 9300, chord: 2.0}\ngrid:\n  aircraft:\n"
                    "    - <<: *b\n      mass: 9400\n    - {mass: 9500}\n")
    assert [c.tree["aircraft"]["mass"] for c in s.cases] == [9400.0, 9500.0]
    assert s.cases[0].tree["aircraft"]["chord"] == 2.0
    with pytest.raises(StudyError, match=r"grid\.aircraft\[0\]\.mass \(line 8\): duplicate key 'mass' "
                                         r"\(first at line 7\)"):
        parse_study("name: a\nbase:\n  aircraft: &b {mass: 9300}\ngrid:\n  aircraft:\n"
                    "    - <<: *b\n      mass: 9400\n      mass: 9500\n")


def test_special_files_are_refused_at_once(tmp_path):
    with pytest.raises(StudyError, match=r"^/dev/zero: is a character device, not a regular file"):
        load_study("/dev/zero")
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # no writer: reading it would block forever
    with pytest.raises(StudyError, match=r"pipe\.yaml: is a FIFO \(named pipe\), not a regular file"):
        load_study(fifo)


def test_recursive_alias_is_refused_not_looped():
    with pytest.raises(StudyError, match=r"grid\.aircraft\.mass\[1\] \(line 2\): expected a positive number"):
        parse_study("name: a\ngrid: {aircraft.mass: &x [1, *x]}\n")


def test_mapping_errors_have_no_line():
    with pytest.raises(StudyError, match=r"^<mapping>: base\.gains\.a1: got 1\.0; expected a negative"):
        study_from_mapping({"name": "m", "base": {"gains": {"a1": 1.0}}})
    with pytest.raises(StudyError, match=r"expected a positive number \[kg\], got a boolean"):
        study_from_mapping({"name": "m", "base": {"aircraft": {"mass": np.bool_(True)}}})


def test_numpy_numbers_are_accepted_from_mappings():
    s = study_from_mapping({"name": "np", "grid": {"aircraft.mass": [np.int64(9200), np.float64(9400.0)]}})
    assert values(s, "aircraft.mass") == [(9200.0,), (9400.0,)]


def test_unreadable_files(tmp_path):
    with pytest.raises(StudyError, match=r"missing\.yaml: cannot read the study file: no such file"):
        load_study(tmp_path / "missing.yaml")
    with pytest.raises(StudyError, match=r"is a directory, not a study file"):
        load_study(tmp_path)
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(StudyError, match=r"not UTF-8 text \(byte 9\)"):
        load_study(bad)


def test_load_study_with_overrides(tmp_path):
    path = tmp_path / "o.yaml"
    path.write_text("name: o\nsimulation: {t_end: 31.4, rtol: 1.0e-7}\n")
    s = load_study(path, overrides={"simulation": {"t_end": 10.0}, "name": "o_short"})
    assert s.name == "o_short" and s.path == str(path)
    assert s.cases[0].tree["simulation"] == {"t_end": 10.0, "dt_out": 0.05, "rtol": 1e-7, "atol": 1e-10,
                                             "method": "auto"}
    # the stored text is the merged study: parsed again, it is the same study
    again = parse_study(s.source_text)
    assert again.study_hash == s.study_hash and again.name == "o_short"
    assert "simulation={t_end: 10.0} (from overrides)" in s.source_text
    with pytest.raises(StudyError, match=r"simulation\.t_end \(from overrides\): got -1"):
        load_study(path, overrides={"simulation": {"t_end": -1}})


# ---------------------------------------------------------------- shipped studies
SHIPPED = {"quick": 4, "robust": 324, "engine_failure": 16, "failure_sweep": 24, "initial_offsets": 45, "gains": 27,
           "calibration": 31, "mismatch": 225, "turbulence": 600, "gusts": 7, "horizon": 183, "boundary": 45,
           "sensitivity": 5120, "beliefs_mass": 3, "beliefs_thrust": 3, "beliefs_cy_alpha": 3,
           "band_speed": 303, "band_tolerance_1deg": 101, "band_tolerance_3deg": 101,
           "worst_case": 28}  # a search: its first round


def test_every_shipped_study_is_known():
    assert sorted(p.stem for p in STUDIES.glob("*.yaml")) == sorted(SHIPPED)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_study_loads(name):
    s = load_study(STUDIES / f"{name}.yaml")
    assert s.name == name
    assert len(s.cases) == SHIPPED[name]
    assert len({c.case_id for c in s.cases}) == len(s.cases)
    assert s.description
    assert s.models == ("simplified", "full")


def test_shipped_study_contents():
    quick = load_study(STUDIES / "quick.yaml")
    assert quick.cases[0].tree["simulation"] == {"t_end": 31.4, "dt_out": 0.05, "rtol": 1e-7, "atol": 1e-9,
                                                 "method": "auto"}
    robust = load_study(STUDIES / "robust.yaml")
    assert [len(v) for v in robust.axes.values()] == [3, 3, 3, 4, 3]
    assert robust.cases[0].tree["simulation"]["rtol"] == 1e-7
    failure = load_study(STUDIES / "engine_failure.yaml")
    schedules = {json.dumps(v) for v in failure.axes["engine.schedule"]}
    assert len(schedules) == 8
    assert {tuple(s[1]) for s in failure.axes["engine.schedule"]} == {
        (t, p) for t in (5.0, 10.0, 15.0, 20.0) for p in (22600.0, 33900.0)}
    assert all("thrust" not in c.tree["engine"] for c in failure.cases)
    gains = load_study(STUDIES / "gains.yaml")
    assert {c.tree["gains"]["a4"] for c in gains.cases} == {-1.0}
    offsets = load_study(STUDIES / "initial_offsets.yaml")
    assert offsets.cases[0].tree["initial"]["theta_deg"] == 4.5


def test_a_case_group_at_the_top_level_points_to_base():
    with pytest.raises(StudyError, match=r"gains \(line 2\): 'gains' is a case group, not a study key; "
                                         r"put it under base \(base: \{gains: \{\.\.\.\}\}\)"):
        parse_study("name: a\ngains: {a1: -2}\n", source="s.yaml")
