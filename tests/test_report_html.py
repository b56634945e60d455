"""report/index.html in a real headless browser, the unchanged-report cache."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import _cases
from clfstudy import report, store
from clfstudy.report import FIGURES, build_report, registry
from clfstudy.run.runner import run_study
from clfstudy.study import load_study

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"
CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
REQUIRE_ENV = "CLFSTUDY_REQUIRE_CHROMIUM"
"""Set by .ci/run: there a missing browser fails the test instead of skipping it."""


@pytest.fixture(scope="module")
def drawn(quick_5s, tmp_path_factory):
    """studies/quick.yaml on a 5 s horizon (a copy of the session's run) and its report."""
    out = _cases.copy_results(quick_5s, tmp_path_factory.mktemp("html"))
    return out, build_report(out, strict=True)


def _browser(page: Path, profile: Path) -> tuple[str, list[str]]:
    """(the DOM after load, the page's console messages) of ``page`` in headless chromium."""
    if CHROMIUM is None:
        if os.environ.get(REQUIRE_ENV):
            pytest.fail("chromium is required here (CI) but not installed")
        pytest.skip("chromium is not installed (.ci/run installs Debian's chromium)")
    proc = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", "--dump-dom",
         page.as_uri()], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    console = [ln for ln in proc.stderr.splitlines() if ":CONSOLE" in ln]
    return proc.stdout, console


def test_index_is_self_contained_with_every_figure_and_a_row_per_case(drawn):
    out, paths = drawn
    index = out / "report" / "index.html"
    assert index in paths
    text = index.read_text(encoding="utf-8")
    pngs = [p for p in paths if p.suffix == ".png"]
    assert text.count('src="data:image/png;base64,') == len(pngs) > 0
    assert not re.search(r"""(src|href)=["'](https?:)?//""", text)  # no network
    cases = store.load(out).runs["case_id"].unique()
    table = text.split('<table class="sortable">', 1)[1]
    assert table.count("<tr>") == len(cases) + 1  # a heading row, a row per case
    for cid in cases:
        assert cid in table


def test_index_loads_in_a_headless_browser_without_errors(drawn, tmp_path):
    out, paths = drawn
    n = sum(p.suffix == ".png" for p in paths)
    dom, console = _browser(out / "report" / "index.html", tmp_path / "profile")
    assert console == []
    assert f'data-images="{n}/{n}"' in dom


def test_the_browser_check_sees_a_broken_page(drawn, tmp_path):
    out, _ = drawn
    text = (out / "report" / "index.html").read_text(encoding="utf-8")
    broken = re.sub(r'src="data:image/png;base64,[^"]*"', 'src="missing.png"', text, count=1)
    broken = broken.replace("<script>", "<script>console.error('boom');", 1)
    page = tmp_path / "broken.html"
    page.write_text(broken, encoding="utf-8")
    dom, console = _browser(page, tmp_path / "profile")
    assert any("boom" in line for line in console)
    m = re.search(r'data-images="(\d+)/(\d+)"', dom)
    assert m and int(m.group(1)) == int(m.group(2)) - 1


def test_an_unchanged_report_is_not_redrawn(drawn, monkeypatch):
    out, paths = drawn
    before = {p: p.stat().st_mtime_ns for p in paths}
    store.ResultsDir(out).record_report(paths)  # the CLI lists the files in the manifest
    monkeypatch.setattr(registry, "FIGURES", {})  # drawing anything now would drop every page
    assert build_report(out) == paths
    assert {p: p.stat().st_mtime_ns for p in paths} == before
    monkeypatch.undo()
    assert build_report(out, force=True) == paths  # forced: drawn again, the same pages
    assert {p.name for p in paths} >= {f"{n}.png" for n in ("summary", "provenance")}
    assert all(p.stat().st_mtime_ns >= before[p] for p in paths)
    assert list(FIGURES)  # the registry is intact


def test_the_unchanged_short_cut_imports_no_plotting_library(drawn):
    """An unchanged report costs the store, not matplotlib, pandas or numba (a new process)."""
    out, paths = drawn
    build_report(out)  # the key of this code and these results
    code = ("import sys; from clfstudy.report import build_report; "
            f"paths = build_report({str(out)!r}); "
            "print(len(paths), *sorted(m for m in ('matplotlib', 'pandas', 'numba') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.split() == [str(len(paths))], proc.stdout + proc.stderr
