"""Identity apart from version: case ids hash the case tree only; the kernel and metric code
are recorded apart, refuse a resume when they changed and key numba's cache (kernels alone)."""
from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

HERE = Path(__file__).parent
import _cases  # noqa: E402

from clfstudy import version  # noqa: E402
from clfstudy.cli import main  # noqa: E402
from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

pytestmark = pytest.mark.usefixtures("compiled_kernels")  # they run kernels in workers or subprocesses

ROOT = HERE.parent
PACKAGE = ROOT / "clfstudy"


def _code_record(package_parent: Path) -> dict:
    """``version.code_record()`` as computed by the package found under ``package_parent``."""
    out = subprocess.run(
        [sys.executable, "-c", "import json, clfstudy.version as v; print(json.dumps(v.code_record()))"],
        capture_output=True, text=True, check=True, cwd=package_parent,
        env={**os.environ, "PYTHONPATH": str(package_parent)})
    return json.loads(out.stdout)


def test_edits_outside_kernel_and_metrics_change_no_hash_and_a_metric_edit_names_its_module(tmp_path):
    # A real copy of the package, edited as a developer would edit it.
    copy = tmp_path / "clfstudy"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    original = _code_record(tmp_path)
    assert original == version.code_record()
    for name in ("report/pages.py", "cli/base.py", "store/directory.py", "study/expand.py", "__init__.py"):
        with open(copy / name, "a") as f:
            f.write("\n# an edit outside the kernel and metric code\n")
    assert _code_record(tmp_path) == original
    with open(copy / "adequacy" / "common.py", "a") as f:
        f.write("\n# an edited comment in a metric module\n")
    edited = _code_record(tmp_path)
    assert edited["kernel"] == original["kernel"]
    assert edited["metric"]["hash"] != original["metric"]["hash"]
    assert [m for m in original["metric"]["modules"]
            if edited["metric"]["modules"][m] != original["metric"]["modules"][m]] == ["adequacy/common.py"]
    with open(copy / "sim" / "model.py", "a") as f:
        f.write("\n# an edited comment in a kernel module\n")
    assert _code_record(tmp_path)["kernel"]["hash"] != original["kernel"]["hash"]


def test_every_compiled_kernel_lives_in_a_hashed_module():
    """A module with @njit outside both module sets would escape the cache key."""
    compiled = set()
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and any(
                    "njit" in ast.unparse(d) or "jit" in ast.unparse(d) for d in node.decorator_list):
                compiled.add(path.relative_to(PACKAGE).as_posix())
    assert compiled and compiled <= set(version.KERNEL_MODULES) | set(version.METRIC_MODULES)


def test_changed_modules_names_the_group_and_the_module():
    record = version.code_record()
    assert version.changed_modules(record) == {}
    edited = json.loads(json.dumps(record))
    edited["metric"]["hash"] = "0" * 16
    edited["metric"]["modules"]["adequacy/topology.py"] = "0" * 16
    assert version.changed_modules(edited) == {"metric": ["adequacy/topology.py"]}
    assert set(version.changed_modules(None)) == {"kernel", "metric"}


@pytest.fixture()
def fake_done(tmp_path):
    path = _cases.write_study(tmp_path, masses=(9200, 9300), thrusts=(45200,))
    out = tmp_path / "out"
    summary = run_study(load_study(path), out, backend="serial", case_fn=_cases.fake_case)
    assert summary.counts["completed"] == 4
    return path, out


def _listing(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_unchanged_code_resumes_and_recomputes_nothing(fake_done):
    path, out = fake_done
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["code"] == version.code_record()
    before = _listing(out)
    calls = []

    def counting_case(case, **kwargs):
        calls.append(case.case_id)
        return _cases.fake_case(case, **kwargs)

    summary = run_study(load_study(path), out, backend="serial", case_fn=counting_case)
    assert calls == [] and summary.counts["completed"] == 4
    after = _listing(out)
    assert {k: v for k, v in after.items() if k != "manifest.json"} == \
        {k: v for k, v in before.items() if k != "manifest.json"}


@pytest.mark.parametrize("group, module", [("metric", "adequacy/common.py"), ("kernel", "engine.py")])
def test_resume_into_results_of_other_code_is_refused_with_the_module_named(fake_done, group, module):
    path, out = fake_done
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    # what a directory made by other code records: another digest for that module
    manifest["code"][group]["modules"][module] = "f" * 16
    manifest["code"][group]["hash"] = "f" * 16
    manifest_path.write_text(json.dumps(manifest))
    before = _listing(out)
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(out), "--backend", "serial",
                                       "--no-report"])
    assert result.exit_code == 2
    assert f"computed by other {group} code (changed: {module})" in result.output
    assert "--force" in result.output
    assert _listing(out) == before  # nothing written
    summary = run_study(load_study(path), out, backend="serial", case_fn=_cases.fake_case, force=True)
    assert summary.counts["completed"] == 4
    assert json.loads(manifest_path.read_text())["code"] == version.code_record()


# A tiny real study (one case, adequacy off so that no metric kernel needs compiling).
_REAL_STUDY = """name: ident
base: {aircraft: {CY_dm: 0.3}}
simulation: {t_end: 1.0, dt_out: 0.1}
adequacy: {enabled: false}
"""
_SCRIPT = r"""
import json, sys
import clfstudy.version as version
if sys.argv[3]:
    # Stand-in for an edit of a metric module: one more source file in the metric set (its
    # text enters the metric hash exactly as an edited adequacy module's would).
    version.METRIC_MODULES = version.METRIC_MODULES + (sys.argv[3],)
from clfstudy.sim import _numba_cache, engine
from clfstudy.run.runner import run_study
from clfstudy.study import load_study
study = load_study(sys.argv[1])
summary = run_study(study, sys.argv[2], backend="serial")
kernels = [engine.integrate, engine.closed_loop_rhs]
print(json.dumps({
    "case_ids": [c.case_id for c in study.cases], "counts": summary.counts,
    "kernel_dir": _numba_cache.CACHE_DIR,
    "hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
    "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels),
    "metric_hash": version.metric_hash()}))
"""


def test_a_metric_edit_keeps_the_case_ids_and_reuses_the_compiled_kernels(tmp_path):
    study = tmp_path / "ident.yaml"
    study.write_text(_REAL_STUDY)
    edit = tmp_path / "edited_metric.py"
    edit.write_text(f"# a metric edit {tmp_path.name}\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def run(out: str, extra: str) -> dict:
        done = subprocess.run([sys.executable, "-c", _SCRIPT, str(study), str(tmp_path / out), extra],
                              capture_output=True, text=True, env=env, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.splitlines()[-1])

    before = run("before", "")  # compiles the kernels if this is the first run of this code
    after = run("after", str(edit))
    assert after["case_ids"] == before["case_ids"]
    assert before["counts"]["completed"] == after["counts"]["completed"] == 2
    assert after["metric_hash"] != before["metric_hash"]
    assert after["kernel_dir"] == before["kernel_dir"] and after["kernel_dir"]
    # the edited code loaded every kernel it ran from the cache: nothing compiled
    assert after["hits"] > 0 and after["misses"] == 0
    import pandas as pd

    runs = {name: pd.read_parquet(tmp_path / name / "runs.parquet") for name in ("before", "after")}
    assert list(runs["before"]["case_id"]) == list(runs["after"]["case_id"])
    assert set(runs["after"]["metric_hash"]) == {after["metric_hash"]}
    assert set(runs["before"]["kernel_hash"]) == set(runs["after"]["kernel_hash"])


def test_error_rows_record_the_code_and_a_stopped_outcome(tmp_path):
    """A case whose function raised is still a runs row with the code that produced it."""
    import pandas as pd

    path = _cases.write_study(tmp_path, masses=(_cases.FAIL_MASS,), thrusts=(_cases.FAIL_THRUST,))
    run_study(load_study(path), tmp_path / "out", backend="serial", case_fn=_cases.flaky_case)
    runs = pd.read_parquet(tmp_path / "out" / "runs.parquet")
    assert list(runs["status"]) == ["error", "error"]
    assert set(runs["outcome"]) == {"failed"}
    assert set(runs["kernel_hash"]) == {version.kernel_hash()}
    assert set(runs["metric_hash"]) == {version.metric_hash()}
