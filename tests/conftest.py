"""The test session's shared set-up: the compiled kernels, loaded (or compiled) once, first."""
from __future__ import annotations

import pytest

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
    from clfstudy.pipeline import warm_up

    seconds = warm_up()
    _WARM_UP_S.append(seconds)
    return seconds


def pytest_terminal_summary(terminalreporter) -> None:
    if _WARM_UP_S:
        terminalreporter.write_line(f"kernels loaded or compiled once: {_WARM_UP_S[0]:.1f} s")
