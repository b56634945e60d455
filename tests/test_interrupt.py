"""Ctrl-C (SIGINT) or SIGTERM in every phase of ``python -m clfstudy run``: exit 130 with the
resume line, a truthful manifest, nothing alarming on stderr, no process left behind, and the
resumed tables equal to those of an uninterrupted run.

The moments are chosen by what the run announces, watched in its own output as it comes: the
process catching SIGTERM (``python -m clfstudy`` does from its first line; a signal within the
interpreter's own start, before that, ends the process as Python does), each progress line (a
batch committed), the summary on stdout (the tables consolidated and compacted, the manifest
``complete``), the report's ``report:`` lines (the report written).  A first watched run, sent
SIGINT at its first ``report:`` line, gives the times between these announcements; every other
trial waits for one announcement in its own run, then for a fraction of that gap to the next:

====================  ========  =============================================================
after                 fraction  the phase hit
====================  ========  =============================================================
start                 0         imports, reading the study, before the run takes its directory
start                 0.5       the pool's start-up, the workers' kernel loading, first cases
first batch           0         a batch committed, the next ones being computed and written
last batch            0         every batch committed: the consolidation starting
last batch            0.5       consolidation, the complete manifest, compaction of the parts
summary               0         the report starting (the results complete)
summary               0.5       drawing the report's pages
report                0         the report recorded, the program ending (the first run)
====================  ========  =============================================================

``CLFSTUDY_INTERRUPT_TRIES`` (default 0) adds that many moments drawn (seeded by
``CLFSTUDY_INTERRUPT_SEED``) over the whole length of the first run, e.g.
``CLFSTUDY_INTERRUPT_TRIES=60 pytest tests/test_interrupt.py`` for the long randomized sweep.
"""
from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pandas.testing import assert_frame_equal

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import _cases  # noqa: E402

from clfstudy.run.runner import run_study  # noqa: E402
from clfstudy.study import load_study  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("compiled_kernels")]
"""The signal sweeps: long trials (a real study per phase, in a subprocess), the slow tier."""

TRIES = int(os.environ.get("CLFSTUDY_INTERRUPT_TRIES", "0"))
SEED = int(os.environ.get("CLFSTUDY_INTERRUPT_SEED", "17"))
OVERSHOOT = 1.1
"""Random moments are drawn up to this multiple of the first run's length (a few land after
its end: a finished run must stay finished)."""
ALARMS = ("Traceback", "Fatal Python error", "Segmentation fault", "core dumped", "Error:")
GROUP_GONE_S = 15.0
"""Seconds within which every process of the interrupted run (workers, fork server) is gone."""
ANNOUNCE_TIMEOUT_S = 600.0
"""Longest wait for one announcement of a run [s] (a loaded machine)."""
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)])}

ANNOUNCEMENTS = ("start", "first batch", "last batch", "summary", "report")
"""What a run announces, in order (see :meth:`Watched.announced`)."""
PROGRESS = re.compile(r"^\S+: (\d+)/(\d+) cases ")
"""A progress line on stderr (a line per batch: the study has fewer cases than ten)."""


def _command(study: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "clfstudy", "run", str(study), "--out", str(out), "--jobs", "2"]


class Watched:
    """``python -m clfstudy run`` in a process group of its own, its stdout and stderr read line
    by line as they come; each announcement timed [s] from the process's start."""

    def __init__(self, command: list[str]):
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(command, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        self.times: dict[str, float] = {}
        self.out: list[str] = []
        self.err: list[str] = []
        self.changed = threading.Condition()
        self.readers = [threading.Thread(target=self._read, args=(stream, lines), daemon=True)
                        for stream, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for reader in self.readers:
            reader.start()

    def _read(self, stream, lines: list[str]) -> None:
        for line in stream:
            with self.changed:
                lines.append(line)
                for name in self.announced(line):
                    self.times.setdefault(name, time.monotonic() - self.t0)
                self.changed.notify_all()
        with self.changed:
            self.changed.notify_all()

    @staticmethod
    def announced(line: str) -> list[str]:
        """The announcements a line of output makes."""
        progress = PROGRESS.match(line)
        if progress:
            done, total = int(progress.group(1)), int(progress.group(2))
            return ["first batch"] + ["last batch"] * (done == total)
        if line.startswith("study '") and " done: " in line:
            return ["summary"]
        return ["report"] if line.startswith("  report: ") else []

    def wait_for_start(self, timeout: float = 30.0) -> None:
        """Wait until the process catches SIGTERM (``python -m clfstudy`` does from its first
        line; the interpreter alone does not), read from ``/proc/<pid>/status``."""
        status = Path(f"/proc/{self.proc.pid}/status")
        while time.monotonic() - self.t0 < timeout and status.exists():
            try:
                caught = next((int(line.split()[1], 16) for line in status.read_text().splitlines()
                               if line.startswith("SigCgt:")), 0)
            except (OSError, StopIteration, ValueError):
                break
            if caught & (1 << (signal.SIGTERM - 1)):
                break
            time.sleep(0.002)
        self.times.setdefault("start", time.monotonic() - self.t0)

    def wait_for(self, name: str) -> bool:
        """Wait until the run announces ``name`` (True) or its output ends (False)."""
        if name == "start":
            self.wait_for_start()
            return True
        deadline = time.monotonic() + ANNOUNCE_TIMEOUT_S
        with self.changed:
            while name not in self.times and any(r.is_alive() for r in self.readers):
                assert time.monotonic() < deadline, f"no {name!r} in {ANNOUNCE_TIMEOUT_S} s"
                self.changed.wait(0.05)
            return name in self.times

    def signal(self, signum: int) -> bool:
        """Send ``signum`` to every process of the group, as a terminal does; False when the
        run had ended already."""
        if self.proc.poll() is not None:
            return False
        try:
            os.killpg(self.proc.pid, signum)
        except ProcessLookupError:  # ended (with every process of its group) just now
            return False
        return True

    def finish(self) -> tuple[int, str, bool]:
        """(exit status, stderr, whether every process of the group is gone in time)."""
        try:
            self.proc.wait(timeout=300)
        finally:
            gone = _wait_for_group_to_end(self.proc.pid)
            if not gone:
                os.killpg(self.proc.pid, signal.SIGKILL)
        for reader in self.readers:
            reader.join(timeout=30)
        return self.proc.returncode, "".join(self.err), gone


def _wait_for_group_to_end(pgid: int) -> bool:
    deadline = time.monotonic() + GROUP_GONE_S
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _check_interrupted(study_file: Path, out: Path, expected, ended: tuple[int, str, bool],
                       sent: bool, statuses: tuple = (None, "interrupted", "complete")) -> None:
    """The checks of every trial on how its run ``ended`` (:meth:`Watched.finish`): the
    processes gone, a clean stderr, the exit status and the manifest that the moment allows
    (``statuses``), then the resume reaching ``expected``."""
    returncode, err, gone = ended
    assert gone, "a process of the interrupted run outlived it"
    assert not [a for a in ALARMS if a in err], err
    manifest = out / "manifest.json"
    status = json.loads(manifest.read_text())["status"] if manifest.exists() else None
    if returncode == 0:  # finished: not signalled, or the signal came as the program ended
        assert status == "complete" and "interrupted" not in err, err
    else:
        assert sent and returncode == 130, err
        assert "resume with: clfstudy run" in err, err
        assert status in statuses, (status, statuses)
        if status is None:  # stopped before the run took the directory: nothing of it written
            assert "nothing written" in err, err
            assert not (out / "parts").exists()
    resumed = run_study(load_study(study_file), out, backend="serial")
    assert not resumed.interrupted and resumed.exit_code == 0
    for x, y in zip(expected, _cases.tables(out)):
        assert_frame_equal(x, y, check_exact=True)


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    """Six cases along one axis: six batches over two processes, and a report of fewer pages
    (no maps) than a two-axis grid's, which every trial after the summary draws."""
    return _cases.write_study(tmp_path_factory.mktemp("interrupt"), "ctrlc", masses=(9300,),
                              thrusts=(45000, 45100, 45200, 45300, 45400, 45500))


@pytest.fixture(scope="module")
def expected(study_file, tmp_path_factory):
    """The tables of an uninterrupted run (serial, in this process: the backends agree bit for
    bit, tests/test_runner.py)."""
    out = tmp_path_factory.mktemp("reference") / "ctrlc"
    summary = run_study(load_study(study_file), out, backend="serial")
    assert summary.exit_code == 0 and not summary.interrupted
    return _cases.tables(out)


@pytest.fixture(scope="module")
def first_run(study_file, tmp_path_factory) -> dict:
    """The first watched run, sent SIGINT at its first ``report:`` line (the program ending):
    its directory, whether the signal was sent, how it ended, and the times of its
    announcements [s from its start]."""
    out = tmp_path_factory.mktemp("first") / "ctrlc"
    run = Watched(_command(study_file, out))
    run.wait_for_start()
    sent = run.signal(signal.SIGINT) if run.wait_for("report") else False
    times = dict(run.times)
    return {"out": out, "sent": sent, "ended": run.finish(), "times": times}


def test_a_signal_as_the_run_ends_is_clean(study_file, expected, first_run):
    times = first_run["times"]
    assert list(times) == list(ANNOUNCEMENTS), times  # every announcement, in order
    _check_interrupted(study_file, first_run["out"], expected, first_run["ended"], first_run["sent"],
                       statuses=("complete",))


PHASES = [  # (after, fraction of the gap to the next announcement, signal, manifest allowed)
    ("start", 0.0, signal.SIGINT, (None, "interrupted")),
    ("start", 0.5, signal.SIGTERM, (None, "interrupted")),
    ("first batch", 0.0, signal.SIGINT, ("interrupted",)),
    ("last batch", 0.0, signal.SIGTERM, ("interrupted", "complete")),
    ("last batch", 0.5, signal.SIGINT, ("interrupted", "complete")),
    ("summary", 0.0, signal.SIGINT, ("complete",)),
    ("summary", 0.5, signal.SIGTERM, ("complete",)),
]


@pytest.mark.parametrize("after, fraction, signum, statuses", PHASES,
                         ids=[f"{s.name}-after-{a.replace(' ', '-')}+{f:.1f}" for a, f, s, _ in PHASES])
def test_a_signal_in_every_phase_is_clean_and_the_run_resumes(study_file, expected, first_run, tmp_path,
                                                              after, fraction, signum, statuses):
    times = first_run["times"]
    gap = times[ANNOUNCEMENTS[ANNOUNCEMENTS.index(after) + 1]] - times[after]
    out = tmp_path / "ctrlc"
    run = Watched(_command(study_file, out))
    run.wait_for_start()  # Python's own start-up is not clfstudy's to handle
    announced = run.wait_for(after)
    time.sleep(fraction * gap)
    sent = run.signal(signum) if announced else False
    _check_interrupted(study_file, out, expected, run.finish(), sent, statuses=statuses)


_rng = random.Random(SEED)
MOMENTS = [(round(_rng.uniform(0.0, OVERSHOOT), 3), signal.SIGTERM if k % 3 == 2 else signal.SIGINT)
           for k in range(TRIES)]


@pytest.mark.skipif(not MOMENTS, reason="the randomized sweep: set CLFSTUDY_INTERRUPT_TRIES")
@pytest.mark.parametrize("fraction, signum", MOMENTS or [(0.0, signal.SIGINT)],
                         ids=[f"{k}-{s.name}-at-{f:.3f}" for k, (f, s) in enumerate(MOMENTS)] or None)
def test_a_signal_at_a_random_moment_is_clean_and_the_run_resumes(study_file, expected, first_run,
                                                                   tmp_path, fraction, signum):
    out = tmp_path / "ctrlc"
    run = Watched(_command(study_file, out))
    run.wait_for_start()
    time.sleep(max(fraction * first_run["times"]["report"] - run.times["start"], 0.0))
    sent = run.signal(signum)
    _check_interrupted(study_file, out, expected, run.finish(), sent)


COMMIT_REPEATS = int(os.environ.get("CLFSTUDY_COMMIT_REPEATS", "1"))
"""How many times each batch-commit trial below runs (``CLFSTUDY_COMMIT_REPEATS=5`` for more)."""
COMMITS = [(k, signum, r) for k in range(1, 6) for signum in (signal.SIGINT, signal.SIGTERM)
           for r in range(COMMIT_REPEATS)]


def _wait_for_commits(run: Watched, count: int) -> bool:
    """Wait until the run has announced ``count`` committed batches (progress lines)."""
    deadline = time.monotonic() + ANNOUNCE_TIMEOUT_S
    with run.changed:
        while any(r.is_alive() for r in run.readers):
            if sum(bool(PROGRESS.match(line)) for line in run.err) >= count:
                return True
            assert time.monotonic() < deadline, f"no {count} batches in {ANNOUNCE_TIMEOUT_S} s"
            run.changed.wait(0.01)
    return False


@pytest.mark.slow
@pytest.mark.parametrize("commits, signum, repeat", COMMITS,
                         ids=[f"{s.name}-at-commit-{k}-{r}" for k, s, r in COMMITS])
def test_a_signal_as_a_batch_is_committed_is_clean_and_the_run_resumes(study_file, expected, tmp_path,
                                                                       commits, signum, repeat):
    """SIGINT or SIGTERM the moment the run announces its k-th committed batch (the parent then
    writes the next batch while the workers compute): exit 130, manifest ``interrupted``, no
    alarm, resume identical (never -11: the kernels box nothing through Python)."""
    out = tmp_path / "ctrlc"
    run = Watched(_command(study_file, out) + ["--no-report"])
    run.wait_for_start()
    sent = run.signal(signum) if _wait_for_commits(run, commits) else False
    ended = run.finish()
    assert ended[0] != -signal.SIGSEGV, ended
    _check_interrupted(study_file, out, expected, ended, sent, statuses=("interrupted", "complete"))


ROBUST = HERE.parent / "studies" / "robust.yaml"
ROBUST_TRIALS = int(os.environ.get("CLFSTUDY_ROBUST_TRIALS", "3"))
"""Random Ctrl-C trials on studies/robust.yaml (``CLFSTUDY_ROBUST_TRIALS=20`` for the full count)."""
ROBUST_SEED = int(os.environ.get("CLFSTUDY_ROBUST_SEED", "30"))


@pytest.fixture(scope="module")
def robust_expected(tmp_path_factory):
    """studies/robust.yaml's tables, uninterrupted (serial, in this process)."""
    out = tmp_path_factory.mktemp("robust-reference") / "robust"
    summary = run_study(load_study(ROBUST), out, backend="serial")
    assert summary.exit_code == 0
    return _cases.tables(out), summary.wall_s


@pytest.mark.slow
def test_random_ctrl_c_on_the_robust_study_is_clean(robust_expected, tmp_path):
    """``clfstudy run studies/robust.yaml --jobs 2 --no-report`` sent SIGINT at random moments
    (up to the length of an uninterrupted serial run): every trial ends within the time limit
    (no hang) with exit 130 (or 0 when the run had finished), the manifest ``interrupted``, no
    alarm on stderr, no process left, and the resumed tables identical."""
    expected, serial_s = robust_expected
    rng = random.Random(ROBUST_SEED)
    for trial in range(ROBUST_TRIALS):
        out = tmp_path / f"robust-{trial}"
        run = Watched(_command(ROBUST, out) + ["--no-report"])
        run.wait_for_start()
        time.sleep(rng.uniform(0.0, 0.6 * serial_s))
        sent = run.signal(signal.SIGINT)
        ended = run.finish()
        _check_interrupted(ROBUST, out, expected, ended, sent,
                           statuses=(None, "interrupted", "complete"))
