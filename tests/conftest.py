"""The test session's shared set-up: the kernel cache outside the package, the compiled kernels
(loaded once, by the tests that run them), the results and the report of studies that several
test files read, one Dask cluster, and the check that no test wrote into the package tree.

The tiers: a test marked ``slow`` (a long trial rather than a unit check: the signal and kill
sweeps, the README end to end, the browser, the disk-full mount, the cluster starts) is left out
of ``python -m pytest -q`` (``addopts`` in ``pyproject.toml``); ``python -m pytest -q -m slow``
runs the slow tier, ``-m ''`` both.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "clfstudy"
QUICK = ROOT / "studies" / "quick.yaml"
QUICK_5S = {"t_end": 5.0, "dt_out": 0.05}
"""The horizon and output step [s] of :func:`quick_5s`."""

_WARM_UP_S: list[float] = []
_TREE: dict[str, int] = {}
_WRITTEN: list[str] = []


# ---------------------------------------------------------------- the package tree
def _package_files() -> dict[str, int]:
    """Path (relative to the package) -> mtime [ns] of every file of the package tree but
    Python's own bytecode (``__pycache__/*.pyc``)."""
    out = {}
    for path in PACKAGE.rglob("*"):
        if path.is_dir() or (path.parent.name == "__pycache__" and path.suffix == ".pyc"):
            continue
        try:
            out[str(path.relative_to(PACKAGE))] = path.stat().st_mtime_ns
        except FileNotFoundError:
            pass
    return out


def pytest_configure(config) -> None:
    """Point numba's kernel cache outside the package tree (unless ``NUMBA_CACHE_DIR`` is set):
    to pytest's cache directory (without pytest's cache, a directory of the system's temporary
    directory), so that later runs start from the compiled kernels.  Every subprocess a test
    starts inherits it.  Runs before any test module imports clfstudy."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        cache = getattr(config, "cache", None)  # absent with -p no:cacheprovider
        where = cache.mkdir("numba") if cache is not None else \
            Path(tempfile.gettempdir()) / f"clfstudy-tests-numba-{os.getuid()}"
        os.environ["NUMBA_CACHE_DIR"] = str(where)


def pytest_sessionstart(session) -> None:
    _TREE.update(_package_files())


def pytest_sessionfinish(session, exitstatus) -> None:
    """Fail the session when a file appeared in (or changed under) the package tree: no test
    writes there (kernel caches, results, reports go elsewhere)."""
    now = _package_files()
    _WRITTEN.extend(sorted(name for name, mtime in now.items() if _TREE.get(name) != mtime))
    if _WRITTEN and session.exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter) -> None:
    if _WARM_UP_S:
        terminalreporter.write_line(f"kernels loaded or compiled once: {_WARM_UP_S[0]:.1f} s")
    if _WRITTEN:
        shown = ", ".join(_WRITTEN[:10]) + (" ..." if len(_WRITTEN) > 10 else "")
        terminalreporter.write_line(f"FAILED: the tests wrote {len(_WRITTEN)} file(s) into the package "
                                    f"tree {PACKAGE}: {shown}", red=True)


# ---------------------------------------------------------------- shared fixtures
@pytest.fixture(scope="session")
def compiled_kernels() -> float:
    """Load every kernel a case runs from numba's cache, compiling what is missing, once per
    session: requested by the tests (and fixtures) that run the real pipeline, so that the
    compile cost is paid here, not by whichever test comes first, and the worker processes of
    the parallel backends start from a filled cache.  A test that runs no kernel loads none.

    Returns
    -------
    float
        Seconds the warm-up took (shown in the session's summary).
    """
    from clfstudy.run.pipeline import warm_up

    seconds = warm_up()
    _WARM_UP_S.append(seconds)
    return seconds


@pytest.fixture(scope="session")
def quick_5s(tmp_path_factory, compiled_kernels) -> Path:
    """studies/quick.yaml on a 5 s horizon (4 cases, both models, all completed), run once per
    session (serial, the real pipeline) for the test files that read it.  Nothing may write
    into it: a test that adds to a results directory (a report) works on a copy
    (:func:`_cases.copy_results`).

    Returns
    -------
    Path
        The results directory.
    """
    from clfstudy.run.runner import run_study
    from clfstudy.study import load_study

    study = load_study(QUICK, overrides={"simulation": QUICK_5S})
    out = tmp_path_factory.mktemp("quick-5s") / "quick"
    run_study(study, out, jobs=1, backend="serial")
    return out


@pytest.fixture(scope="session")
def quick_report(quick_5s, tmp_path_factory) -> tuple[Path, list[Path]]:
    """A copy of :func:`quick_5s` with its report in every format (``_cases.REPORT_FORMATS``),
    drawn once per session.  Nothing may write into it: a test file that redraws, records or
    adds to it works on its own copy (``_cases.copy_report``).

    Returns
    -------
    tuple of (Path, list of Path)
        The results directory and the files :func:`clfstudy.report.build_report` returned.
    """
    import _cases
    from clfstudy.report import build_report

    out = _cases.copy_results(quick_5s, tmp_path_factory.mktemp("quick-report"))
    return out, build_report(out, formats=_cases.REPORT_FORMATS, strict=True)


@pytest.fixture(scope="session")
def dask_scheduler() -> str:
    """The address of one Dask cluster (2 worker processes, 1 thread each, on this machine),
    started once per session for the tests that run on a running cluster
    (``run_study(..., backend="dask", scheduler=address)``).

    Returns
    -------
    str
        The scheduler's address.
    """
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        yield cluster.scheduler_address
