"""A signal never meets Python code inside a compiled call: Ctrl-C (and SIGTERM turned into
one) in a loop of ``clfstudy.simulate`` / ``clfstudy.run_pair`` is a ``KeyboardInterrupt`` at a
safe point, never a dead interpreter, and the kernels return nothing whose boxing runs Python.

numba boxes a ``typing.NamedTuple`` returned by a compiled function by calling its class (Python
code); a signal handler that raises inside that call makes numba 0.68 call a null pointer
(exit -11).  A plain tuple of numbers, an array or a number is boxed by the C API alone.
"""
from __future__ import annotations

import importlib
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
        if info.name.startswith(("clfstudy.cli", "clfstudy.report", "clfstudy.preload", "clfstudy.__main__")):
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
    assert "clfstudy.engine.integrate" in kernels and any(k.startswith("clfstudy.engine.integrate(")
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
    state = {"sent": 0, "caught": 0, "entered": 0}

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
