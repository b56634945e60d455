"""The command line behind a closed pipe (``clfstudy ... | head -1``): the run goes on, the
command ends quietly; and the first use's word on compiling the kernels."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import _cases

HERE = Path(__file__).resolve().parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)])}
CLOSED_PIPE_STATUSES = (0, 141)


def _closed_stdout(args: list[str], *, cwd: Path, stderr=subprocess.PIPE) -> tuple[int, str]:
    """Run ``python -m clfstudy ARGS`` with stdout a pipe whose read end is closed at once
    (the reader has gone before the first line: every write to stdout fails with EPIPE)."""
    proc = subprocess.Popen([sys.executable, "-m", "clfstudy", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=stderr, text=True)
    proc.stdout.close()
    err = proc.stderr.read() if proc.stderr is not None else ""
    if proc.stderr is not None:
        proc.stderr.close()
    return proc.wait(timeout=900), err


def test_validate_into_a_closed_pipe_ends_quietly(tmp_path):
    path = _cases.write_study(tmp_path)
    code, err = _closed_stdout(["validate", str(path)], cwd=tmp_path)
    assert code in CLOSED_PIPE_STATUSES and err == ""
    code, err = _closed_stdout(["validate", str(path), "--json"], cwd=tmp_path)
    assert code in CLOSED_PIPE_STATUSES and err == ""


def test_a_closed_pipe_never_stops_a_run(tmp_path):
    path = _cases.write_study(tmp_path, "closed", masses=(9300,), thrusts=(45200,))
    # stdout's reader gone (run ... | head -1): the run and its report finish, no message
    code, err = _closed_stdout(["run", str(path), "--out", "a", "--backend", "serial"],
                               cwd=tmp_path)
    assert code == 0, err
    assert "Error" not in err and "broken pipe" not in err.lower()
    assert "drawing the report (1 cases) ..." in err.splitlines()
    assert json.loads((tmp_path / "a" / "manifest.json").read_text())["status"] == "complete"
    assert (tmp_path / "a" / "report" / "report.pdf").stat().st_size > 0
    # both streams into the closed pipe (run ... 2>&1 | head -1): progress is dropped, not fatal
    code, _ = _closed_stdout(["run", str(path), "--out", "b", "--backend", "serial", "--no-report"],
                             cwd=tmp_path, stderr=subprocess.STDOUT)
    assert code == 0
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["status"] == "complete"


def test_cache_is_cold_until_the_kernels_are_compiled(tmp_path):
    probe = [sys.executable, "-c", "from clfstudy.sim._numba_cache import cache_is_cold; "
                                   "print(cache_is_cold())"]
    empty = subprocess.run(probe, env={**ENV, "NUMBA_CACHE_DIR": str(tmp_path)},
                           capture_output=True, text=True, check=True)
    assert empty.stdout.strip() == "True"
    # the session's cache (filled by conftest's warm-up) holds every kernel
    warm = subprocess.run(probe, env=ENV, capture_output=True, text=True, check=True)
    assert warm.stdout.strip() == "False"
