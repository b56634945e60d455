"""A signal never meets Python code inside a compiled call: Ctrl-C (and SIGTERM turned into
one) in a loop of ``clfstudy.simulate`` / ``clfstudy.run_pair`` is a ``KeyboardInterrupt`` at a
safe point, never a dead interpreter, and the kernels return nothing whose boxing runs Python.

numba boxes a ``typing.NamedTuple`` returned by a compiled function by calling its class (Python
code); a signal handler that raises inside that call makes numba 0.68 call a null pointer
(exit -11).  A plain tuple of numbers, an array or a number is boxed by the C API alone.
"""
from __future__ import annotations

import importlib
import json
import os
import pkgutil
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
SENT = int(os.environ.get("CLFSTUDY_SIGNAL_SENDS", "150"))
"""Signals a thread of the looping process sends to it (each a KeyboardInterrupt)."""


def _compiled_kernels():
    """Every numba dispatcher defined in the package's modules, with its module."""
    from numba.core.registry import CPUDispatcher

    import clfstudy

    found = {}
    for info in pkgutil.walk_packages(clfstudy.__path__, "clfstudy."):
        if info.name.startswith(("clfstudy.cli", "clfstudy.report", "clfstudy.run.preload", "clfstudy.__main__")):
            continue  # no kernel there (preload warms up and __main__ runs on import)
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == info.name:
                found[f"{info.name}.{name}"] = value
    return found


def _boxed_without_python(typ) -> bool:
    """Whether numba boxes a value of type ``typ`` with the C API alone (no Python call)."""
    from numba.core import types

    if isinstance(typ, (types.NamedTuple, types.NamedUniTuple)):
        return False  # boxed by calling the class
    if isinstance(typ, types.BaseTuple):
        return all(_boxed_without_python(t) for t in typ.types)
    return isinstance(typ, (types.Number, types.Boolean, types.NoneType, types.Array))


def test_no_kernel_returns_a_value_whose_boxing_calls_python():
    import clfstudy

    clfstudy.run_pair({"simulation": {"t_end": 1.0, "dt_out": 0.05}})  # every kernel of a case
    clfstudy.canonical_spectrum({"simulation": {"t_end": 1.0, "dt_out": 0.05}}, "full", [0.5])
    clfstudy.zero_dynamics({"simulation": {"t_end": 1.0, "dt_out": 0.05}}, "full", [0.5])
    kernels = _compiled_kernels()
    checked = {f"{name}{tuple(sig.args)}": sig.return_type for name, kernel in kernels.items()
               for sig in kernel.nopython_signatures}
    assert "clfstudy.sim.engine.integrate" in kernels and any(k.startswith("clfstudy.sim.engine.integrate(")
                                                          for k in checked)
    assert len(checked) > 10, checked
    bad = {k: str(t) for k, t in checked.items() if not _boxed_without_python(t)}
    assert not bad, bad


LOOP = textwrap.dedent("""
    import os, signal, sys, threading, time, random
    import clfstudy

    CASE = {"simulation": {"t_end": 2.0, "dt_out": 0.05}}
    call = {"simulate": lambda: clfstudy.simulate(CASE, "full").n_rhs,
            "run_pair": lambda: clfstudy.run_pair(CASE).runs[1]["n_rhs"]}[sys.argv[1]]
    signum = getattr(signal, sys.argv[2])
    if signum == signal.SIGTERM:  # SIGTERM as Ctrl-C, as the command line does
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    expected = call()
    sends, rng = int(sys.argv[3]), random.Random(int(sys.argv[4]))
    state = {"sent": 0, "caught": 0, "entered": -1}  # (-1: the loop is not in its try yet)

    def sender():
        # one signal at a time, each sent once the loop is back inside its try after the last
        for _ in range(sends):
            while state["entered"] < state["sent"]:
                time.sleep(0.0005)
            time.sleep(rng.uniform(0.0, 0.02))
            state["sent"] += 1
            os.kill(os.getpid(), signum)

    threading.Thread(target=sender, daemon=True).start()
    while state["caught"] < sends:
        try:
            while True:
                state["entered"] = state["caught"]
                if state["caught"] == sends:
                    break
                value = call()
                assert value == expected, (value, expected)  # an interrupted loop computes as before
        except KeyboardInterrupt:
            state["caught"] += 1
    interrupted = state["caught"]
    print("interrupted", interrupted, "of", sends, flush=True)
    print("ready", flush=True)
    try:
        while True:  # until the test's own signal
            assert call() == expected
    except KeyboardInterrupt:
        sys.exit(130)
""")


@pytest.mark.slow
@pytest.mark.parametrize("call", ["simulate", "run_pair"])
@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_loop_of_simulate_or_run_pair_survives_many_interrupts(tmp_path, call, signame):
    """A thread sends the process many signals while it loops the library's calls, each caught
    as a KeyboardInterrupt; then the test sends one from outside: exit 130, never -11."""
    script = tmp_path / "loop.py"
    script.write_text(LOOP)
    proc = subprocess.Popen([sys.executable, str(script), call, signame, str(SENT),
                             str(random.randrange(1 << 30))], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.startswith("ready"):
            break
    time.sleep(random.uniform(0.0, 0.05))
    proc.send_signal(getattr(signal, signame))
    out, err = proc.communicate(timeout=120)
    lines.append(out)
    assert proc.returncode == 130, (proc.returncode, "".join(lines), err)
    interrupted = int("".join(lines).split("interrupted ")[1].split()[0])
    assert interrupted == SENT and "Traceback" not in err, (lines, err)


def test_a_held_block_turns_ctrl_c_into_a_keyboard_interrupt_at_its_end():
    from clfstudy import interrupts

    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    reached = []
    with pytest.raises(KeyboardInterrupt), interrupts.held():
        signal.raise_signal(signal.SIGINT)
        reached.append("after the signal")  # not cut here
        with interrupts.held():  # nested: still held
            reached.append("nested")
        reached.append("end of the block")
    assert reached == ["after the signal", "nested", "end of the block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    with pytest.raises(KeyboardInterrupt):  # outside a block: at once, as Python does
        signal.raise_signal(signal.SIGINT)
    with interrupts.held():  # no signal: nothing raised
        pass


def test_importing_the_package_installs_no_signal_handler():
    code = ("import signal, clfstudy; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler,"
            " signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)")
    out = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, check=False,
                         timeout=60)
    assert out.stdout.split() == ["True", "True"], out


CONSOLE_SCRIPT = "import sys\nfrom clfstudy.cli import entry\nsys.exit(entry())\n"
"""What pip writes as the ``clfstudy`` console script (``clfstudy.cli:entry``)."""


def _caught_sigterm(pid: int) -> bool:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    except OSError:
        pass
    return False


EARLY_DELAYS = (0.0, 0.002, 0.01, 0.03, 0.06, 0.1, 0.15)
"""Seconds after the program catches SIGTERM (its first act) when a trial sends its signal."""


@pytest.mark.slow
@pytest.mark.parametrize("program", ["python -m clfstudy", "console script"])
def test_a_signal_while_the_program_loads_exits_130_with_one_line(tmp_path, program):
    script = tmp_path / "clfstudy"
    script.write_text(CONSOLE_SCRIPT)
    study = ROOT / "studies" / "quick.yaml"
    command = ([sys.executable, "-m", "clfstudy"] if program == "python -m clfstudy"
               else [sys.executable, str(script)])
    for k, delay in enumerate(EARLY_DELAYS):
        signum = (signal.SIGINT, signal.SIGTERM)[k % 2]
        proc = subprocess.Popen([*command, "run", str(study), "--out", str(tmp_path / f"o{k}")],
                                env=ENV, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 30
        while not _caught_sigterm(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.0005)
        time.sleep(delay)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, (program, delay, signum, proc.returncode, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "interrupted" in lines[0] and "resume with: clfstudy run" in lines[0], \
            (program, delay, err)


GUARD_SCRIPT = """
import _cases
from clfstudy.run.runner import run_study
from clfstudy.study import load_study

study = load_study({study!r})
{guard}run_study(study, {out!r}, backend="loky", jobs=2, case_fn=_cases.fake_case)
"""


def _script_run(tmp_path, guarded: bool) -> tuple[subprocess.CompletedProcess, Path]:
    import _cases

    study = _cases.write_study(tmp_path, "guard", masses=(9300,), thrusts=(45000, 45100, 45200))
    out = tmp_path / "out"
    script = tmp_path / "myscript.py"
    script.write_text(GUARD_SCRIPT.format(study=str(study), out=str(out),
                                          guard='if __name__ == "__main__":\n    ' if guarded else ""))
    done = subprocess.run([sys.executable, str(script)], env=ENV, cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, check=False)
    return done, out


def test_run_study_at_a_scripts_top_level_without_the_main_guard_is_refused_by_name(tmp_path):
    from clfstudy.run.executors import MAIN_GUARD_HELP

    done, out = _script_run(tmp_path, guarded=False)
    assert done.returncode == 1 and "RunOptionError" in done.stderr, done.stderr
    assert f"myscript.py, line 7: {MAIN_GUARD_HELP}" in done.stderr, done.stderr
    assert "worker process died" not in done.stderr
    assert not out.exists()  # refused before anything was written


@pytest.mark.slow
def test_the_same_script_with_the_main_guard_runs(tmp_path):
    done, out = _script_run(tmp_path, guarded=True)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_the_guard_check_reads_the_calling_line_of_the_main_module(tmp_path, monkeypatch):
    """unguarded_main_call against a stand-in main module: a top-level call, a call inside the
    guard (either way round), a notebook (no file), ``python -m pkg`` (a package's __main__)."""
    import types

    from clfstudy.run.executors import unguarded_main_call

    script = tmp_path / "s.py"
    script.write_text("x = 1\nrun()\nif '__main__' == __name__:\n    run()\n")
    main = types.ModuleType("__main__")
    main.__file__ = str(script)
    monkeypatch.setitem(sys.modules, "__main__", main)

    def calls(line: int):
        frame = types.SimpleNamespace(f_code=types.SimpleNamespace(co_name="<module>"),
                                      f_globals=vars(main))
        return unguarded_main_call([types.SimpleNamespace(frame=frame, lineno=line)])

    assert calls(2) == f"{script}, line 2"
    assert calls(4) is None
    main.__spec__ = types.SimpleNamespace(name="pkg.__main__")
    assert calls(2) is None
    main.__spec__ = None
    del main.__file__
    assert calls(2) is None


SWALLOWED = """
import signal, weakref
from clfstudy import interrupts

interrupts.start_program()
interrupts.release_start()


class Thing:
    pass


def callback(ref):  # Python swallows an exception raised in a weakref's callback
    signal.raise_signal(signal.SIGINT)
    n = 1
    n += 1


thing = Thing()
ref = weakref.ref(thing, callback)
try:
    del thing
    for i in range(10 ** 8):
        pass
    print("lost")
except KeyboardInterrupt:
    print("interrupted")
"""


def test_an_interruption_swallowed_by_a_callback_is_delivered_again(tmp_path):
    """The program's Ctrl-C landing in a callback Python calls from C (a weakref's, a ctypes
    callback of numba's compiler) is not lost and prints nothing: it comes again, in the code
    that runs on."""
    script = tmp_path / "swallowed.py"
    script.write_text(SWALLOWED)
    done = subprocess.run([sys.executable, str(script)], env=ENV, capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.stdout.split() == ["interrupted"], (done.stdout, done.stderr)
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr
