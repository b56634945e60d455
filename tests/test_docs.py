"""The documentation: generated pages current, links inside the repository, the README's examples run, the JSON Schema."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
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


# ----------------------------------------------------------------- the README's examples
# In README.md, ```bash and ```python blocks are examples that run (this test runs them, in
# order, in one shell); a ```yaml block whose first line is "# save as NAME" is a file the
# next examples use; ```sh blocks are the set-up commands (install, run the whole suite) and
# ```text blocks are not commands.
README = ROOT / "README.md"
FENCE = re.compile(r"^( *)```(\w*)\n(.*?)^\1```$", re.M | re.S)
SAVE_AS = re.compile(r"# save as (\S+)\n")


def readme_blocks() -> list[tuple[str, str]]:
    """(language, dedented text) of every fenced block of the README, in order."""
    return [(lang, textwrap.dedent(body)) for _, lang, body in FENCE.findall(README.read_text("utf-8"))]


def readme_script(blocks: list[tuple[str, str]], python: str) -> str:
    """One bash script that runs the README's examples in order (python blocks through ``python``)."""
    lines = ["set -euo pipefail"]
    for lang, body in blocks:
        if lang == "bash":
            lines.append(body)
        elif lang == "python":
            lines.append(f"{python} - <<'README_PY'\n{body}README_PY")
        elif lang == "yaml" and SAVE_AS.match(body):
            name = SAVE_AS.match(body).group(1)
            lines.append(f"cat > {name} <<'README_YAML'\n{body}README_YAML")
    return "\n".join(lines) + "\n"


def test_the_readme_is_short_and_written_for_users():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) < 250
    for phrase in ("before this work", "this session", "helper", "issue ", "was 7.4", "compaction",
                   "byte for byte", "footer.py", "redraws"):
        assert phrase not in text.lower(), phrase
    blocks = readme_blocks()
    assert [lang for lang, _ in blocks].count("bash") >= 2
    assert [lang for lang, _ in blocks].count("python") >= 3
    assert all(lang in {"bash", "python", "sh", "text", "yaml"} for lang, _ in blocks), blocks


def test_the_two_setup_commands_match_ci():
    setup = [body.strip() for lang, body in readme_blocks() if lang == "sh"]
    assert len(setup) == 2, setup
    venv = "python3.11 -m venv .venv && . .venv/bin/activate && "
    assert setup[0] == venv + "pip install . && clfstudy run studies/robust.yaml"
    assert setup[1] == venv + "pip install '.[test]' && python -m pytest -q"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "pip install --quiet '.[test]'" in ci
    assert re.search(r"^python -m pytest -q$", ci, re.M)  # the same test command


def test_the_readme_synopsis_lists_every_option_of_every_command():
    synopsis = next(body for lang, body in readme_blocks() if lang == "text" and "clfstudy run" in body)
    for name, command in main.commands.items():
        line = next((ln for ln in synopsis.splitlines() if ln.startswith(f"clfstudy {name} ")), None)
        assert line is not None, name
        i = synopsis.index(line)
        block = synopsis[i:].split("\nclfstudy ", 1)[0]  # the command's line and its continuation
        for param in command.params:
            for opt in param.opts:
                if opt.startswith("--") and opt not in ("--verbose", "--quiet", "--help"):
                    assert opt in block, f"clfstudy {name}: {opt} missing from the README"


@pytest.mark.slow  # the README end to end: a clone, a real study, its report, in subprocesses
@pytest.mark.usefixtures("compiled_kernels")
def test_every_example_of_the_readme_runs(tmp_path):
    """The README's flow, run as a user would from a clone (the CLI and Python from this tree)."""
    clone = tmp_path / "clone"
    shutil.copytree(ROOT / "studies", clone / "studies")
    bindir = tmp_path / "bin"
    bindir.mkdir()
    shim = bindir / "clfstudy"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m clfstudy "$@"\n', encoding="utf-8")
    shim.chmod(0o755)
    env = dict(os.environ, PATH=f"{bindir}{os.pathsep}{os.environ['PATH']}", MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    script = readme_script(readme_blocks(), python=f'"{sys.executable}"')
    done = subprocess.run(["bash", "-c", script], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = done.stdout
    # The values the README's comments state.
    assert "completed 1951" in out
    counts = {verdict: int(n) for verdict, n in re.findall(r"^(\w+)[ \t]+(\d+)$", out, re.M)
              if verdict in ("transfers", "transfers_differs", "fails_on_both")}  # value_counts lines
    assert counts == {"transfers": 1, "transfers_differs": 1, "fails_on_both": 2}, out
    assert "s 629" in out
    heavier = re.findall(r"^\d\s+9\d{3}\.\d\s+tracking\s+tracking\s+(transfers\w*)$", out, re.M)
    assert heavier == ["transfers", "transfers", "transfers_differs"], out  # the README's words
    assert "unchanged" in done.stderr  # `clfstudy report` of unchanged results draws nothing
    work = tmp_path / "clf-work"
    assert (work / "results" / "quick" / "report" / "index.html").is_file()
    assert (work / "results" / "heavier" / "pairs.parquet").is_file()
    assert not (work / "results" / "heavier" / "report").exists()  # run with --no-report
