"""The test session's shared set-up: the compiled kernels, loaded (or compiled) once, first,
and the results of studies that several test files read, run once per session."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

# The kernel cache away from the package tree (before any test imports the kernels; the
# subprocesses of the tests inherit it): a user's NUMBA_CACHE_DIR is kept.
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "clfstudy-test-kernels"))

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"
QUICK_5S = {"t_end": 5.0, "dt_out": 0.05}
"""The horizon and output step [s] of :func:`quick_5s`."""

_WARM_UP_S: list[float] = []


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> float:
    """Load every kernel a case runs from numba's cache, compiling what is missing, once per
    session and before the first test: the compile cost is paid here, not by whichever test
    comes first, and the worker processes of the parallel backends start from a filled cache.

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


def pytest_terminal_summary(terminalreporter) -> None:
    if _WARM_UP_S:
        terminalreporter.write_line(f"kernels loaded or compiled once: {_WARM_UP_S[0]:.1f} s")
