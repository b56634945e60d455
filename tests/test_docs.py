"""The documentation: generated pages current, links inside the repository, the JSON Schema."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from clfstudy import docgen, study
from clfstudy.cli import main
from clfstudy.inputs import leaves
from clfstudy.studyschema import study_schema

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
jsonschema = pytest.importorskip("jsonschema")


@pytest.mark.parametrize("name", list(docgen.BLOCKS))
def test_generated_blocks_are_current(name):
    page, _ = docgen.BLOCKS[name]
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    assert docgen.render(text, name) == text, f"run `python -m clfstudy.docgen` ({page}: {name})"


def test_the_shipped_schema_file_is_current():
    assert (ROOT / "docs" / docgen.SCHEMA_FILE).read_text(encoding="utf-8") == docgen.schema_text()


def test_the_references_name_every_leaf_and_column():
    text = (ROOT / "docs" / "study-file.md").read_text(encoding="utf-8")
    for path, _ in leaves():
        assert f"| `{'.'.join(path)}` |" in text
    for key in study.TOP_LEVEL_KEYS:
        assert f"| `{key}` |" in text


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_links_stay_inside_the_repository(page):
    text = page.read_text(encoding="utf-8")
    assert "shared/spec" not in text and "/work/" not in text
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        assert not re.match(r"[a-z]+://", target), f"{page.name}: external link {target}"
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f"{page.name}: broken link {target}"
        assert ROOT in resolved.parents or resolved == ROOT, f"{page.name}: {target} leaves the repository"
        if anchor:
            headings = re.findall(r"^#+ (.+)$", resolved.read_text(encoding="utf-8"), re.M)
            slugs = {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-") for h in headings}
            assert anchor in slugs, f"{page.name}: no heading for #{anchor}"


@pytest.fixture(scope="module")
def validator():
    schema = study_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_study_is_valid_under_the_schema(validator, path):
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert [e.message for e in validator.iter_errors(data)] == []
    study.load_study(path)  # and under the validator


@pytest.mark.parametrize("data, where", [
    ({"name": "x", "grid": {"aircraft.mas": [1]}}, "aircraft.mas"),
    ({"name": "x", "base": {"gains": {"a1": 1.0}}}, "maximum"),
    ({"name": "bad name"}, "does not match"),
    ({"name": "x", "sample": {"method": "sobolx", "n": 4, "seed": 1,
                              "ranges": {"aircraft.mass": [1, 2]}}}, "sobolx"),
    ({"name": "x", "base": {"engine": {"thrust": 1.0, "schedule": [[0, 1.0]]}}}, "should not be valid"),
    ({"name": "x", "base": {"initial": {"theta_deg": "reff"}}}, "reff"),
])
def test_the_schema_rejects_what_the_validator_rejects(validator, data, where):
    messages = [e.message for e in validator.iter_errors(data)]
    assert messages and any(where in m for m in messages), messages
    with pytest.raises(study.StudyError):
        study.study_from_mapping(data)


def test_schema_command_prints_the_schema(tmp_path):
    result = CliRunner().invoke(main, ["schema"])
    assert result.exit_code == 0
    assert json.loads(result.output) == study_schema()
    out = tmp_path / "s.json"
    assert CliRunner().invoke(main, ["schema", "--out", str(out)]).exit_code == 0
    assert json.loads(out.read_text()) == study_schema()
