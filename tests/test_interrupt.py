"""Ctrl-C at random moments of ``python -m clfstudy run``: exit 130 with the resume line, a
truthful manifest, nothing alarming on stderr, no process left behind, and the resumed tables
equal to those of the uninterrupted run.

The moments are drawn (seeded) over the whole length of an uninterrupted run of the same
study on this machine: start-up, kernel loading, the first batches, writing, consolidation
and the report, each counted from the moment the process catches SIGTERM (``python -m clfstudy``
does from its first line; a signal within the interpreter's own start, before that, ends the
process as Python does).
``CLFSTUDY_INTERRUPT_TRIES`` (default 10) and ``CLFSTUDY_INTERRUPT_SEED``
set how many and which; e.g. ``CLFSTUDY_INTERRUPT_TRIES=60 pytest tests/test_interrupt.py``.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import _cases  # noqa: E402

from clfstudy.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

TRIES = int(os.environ.get("CLFSTUDY_INTERRUPT_TRIES", "10"))
SEED = int(os.environ.get("CLFSTUDY_INTERRUPT_SEED", "17"))
OVERSHOOT = 1.1
"""Moments are drawn up to this multiple of the uninterrupted run's length (a few land after
its end: a finished run must stay finished)."""
ALARMS = ("Traceback", "Fatal Python error", "Segmentation fault", "core dumped", "Error:")
GROUP_GONE_S = 15.0
"""Seconds within which every process of the interrupted run (workers, fork server) is gone."""
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)])}


def _command(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "clfstudy", "run", str(study), "--out", str(out), "--jobs", "2"]


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    return _cases.write_study(tmp_path_factory.mktemp("interrupt"), "ctrlc",
                              masses=(9200, 9300, 9400), thrusts=(45000, 45200))


@pytest.fixture(scope="module")
def reference(study_file, tmp_path_factory) -> tuple[Path, float]:
    """The uninterrupted run (with its report) and how long it took [s]."""
    out = tmp_path_factory.mktemp("reference") / "ctrlc"
    start = time.monotonic()
    done = subprocess.run(_command(study_file, out), env=ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return out, time.monotonic() - start


def _wait_for_clfstudy_code(pid: int, timeout: float = 30.0) -> float:
    """Wait until the process catches SIGTERM (``python -m clfstudy`` does from its first line;
    the interpreter alone does not), read from ``/proc/<pid>/status``; seconds waited."""
    start = time.monotonic()
    status = Path(f"/proc/{pid}/status")
    while time.monotonic() - start < timeout and status.exists():
        try:
            caught = next((int(line.split()[1], 16) for line in status.read_text().splitlines()
                           if line.startswith("SigCgt:")), 0)
        except (OSError, StopIteration, ValueError):
            break
        if caught & (1 << (signal.SIGTERM - 1)):
            break
        time.sleep(0.002)
    return time.monotonic() - start


def _wait_for_group_to_end(pgid: int) -> bool:
    deadline = time.monotonic() + GROUP_GONE_S
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


_rng = random.Random(SEED)
MOMENTS = [(round(_rng.uniform(0.0, OVERSHOOT), 3), signal.SIGTERM if k % 3 == 2 else signal.SIGINT)
           for k in range(TRIES)]


@pytest.mark.parametrize("fraction, signum", MOMENTS,
                         ids=[f"{k}-{s.name}-at-{f:.3f}" for k, (f, s) in enumerate(MOMENTS)])
def test_a_signal_at_a_random_moment_is_clean_and_the_run_resumes(study_file, reference, tmp_path,
                                                                   fraction, signum):
    ref, length = reference
    out = tmp_path / "ctrlc"
    proc = subprocess.Popen(_command(study_file, out), env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    waited = _wait_for_clfstudy_code(proc.pid)  # Python's own start-up is not clfstudy's to handle
    time.sleep(max(fraction * length - waited, 0.0))
    sent = proc.poll() is None
    if sent:
        os.killpg(proc.pid, signum)  # as a terminal does: every process of the group
    try:
        _, err = proc.communicate(timeout=300)
    finally:
        gone = _wait_for_group_to_end(proc.pid)
        if not gone:
            os.killpg(proc.pid, signal.SIGKILL)
    assert gone, "a process of the interrupted run outlived it"
    assert not [a for a in ALARMS if a in err], err
    manifest = out / "manifest.json"
    status = json.loads(manifest.read_text())["status"] if manifest.exists() else None
    if proc.returncode == 0:  # finished: not signalled, or the signal came as the program ended
        assert status == "complete" and "interrupted" not in err, err
    else:
        assert sent and proc.returncode == 130, err
        assert "resume with: clfstudy run" in err, err
        if status is None:  # stopped before the run took the directory: nothing of it written
            assert "nothing written" in err, err
            assert not (out / "parts").exists()
        else:
            assert status in ("interrupted", "complete"), status
    resumed = run_study(load_study(study_file), out, backend="serial")
    assert not resumed.interrupted and resumed.exit_code == 0
    for x, y in zip(_cases.tables(ref), _cases.tables(out)):
        assert_frame_equal(x, y, check_exact=True)
