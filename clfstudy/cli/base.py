"""The command group, its exit statuses and the mapping of what escapes a command to one line."""
from __future__ import annotations

import errno
import functools
import io
import json
import logging
import os
import shlex
import signal
import sys
import time
import traceback
import unicodedata

import click

from .. import interrupts
from ..version import __version__

EXIT_BAD_INPUT = 2
EXIT_ENVIRONMENT = 3
EXIT_INTERRUPTED = 130
EXIT_CLOSED_PIPE = 141
"""A printing command whose reader went away (``clfstudy validate X | head -1``): the status of
a process ended by SIGPIPE, without a message."""
_ENVIRONMENT_ERRNOS = {
    errno.ENOSPC: "no space left on the device (disk full)",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EIO: "input/output error",
}
_BAD_PATH_ERRNOS = {errno.ENAMETOOLONG, errno.ENOTDIR, errno.EEXIST, errno.ELOOP, errno.EISDIR}
"""Errors of a path the user gave (exit 2), not of the machine."""
AXES_SHOWN = 10
"""``validate`` lists at most this many values per axis."""


class BadInput(click.ClickException):
    """One clear message on stderr, exit status 2 (control characters escaped)."""

    exit_code = EXIT_BAD_INPUT

    def format_message(self) -> str:
        return printable(self.message)


class EnvironmentFailure(click.ClickException):
    """The environment failed (no dask worker): one message on stderr, exit status 3 (control
    characters escaped)."""

    exit_code = EXIT_ENVIRONMENT

    def format_message(self) -> str:
        return printable(self.message)


def global_options(command):
    """``-v`` / ``-q`` on a subcommand too (``clfstudy run STUDY -q``), adding to the group's."""
    @click.option("-v", "--verbose", "sub_verbose", count=True, help="More detail (a line per batch).")
    @click.option("-q", "--quiet", "sub_quiet", is_flag=True, help="Only errors and one summary line; no progress.")
    @functools.wraps(command)
    def wrapper(*args, sub_verbose: int = 0, sub_quiet: bool = False, **kwargs):
        ctx = click.get_current_context()
        obj = ctx.ensure_object(dict)
        obj["verbose"] = obj.get("verbose", 0) + sub_verbose
        obj["quiet"] = obj.get("quiet", False) or sub_quiet
        if sub_verbose or sub_quiet:
            _setup_logging(obj["verbose"], obj["quiet"])
        return command(*args, **kwargs)
    return wrapper


def echo(message: str = "", *, err: bool = False, nl: bool = True) -> None:
    """:func:`click.echo` that survives a closed pipe: once the reader of stdout (or stderr) has
    gone, the rest of that stream's output is dropped and the command goes on (a closed pipe
    never stops a run)."""
    name = "stderr" if err else "stdout"
    if name in _CLOSED:
        return
    try:
        click.echo(printable(message, lines=True), err=err, nl=nl)
    except BrokenPipeError:
        drop_stream(name)


_CLOSED: set[str] = set()
"""The standard streams whose reader has gone (their output is dropped)."""


def drop_stream(name: str) -> None:
    """Send what is still written to ``sys.<name>`` to the null device (its reader has gone), so
    that neither a later write nor the flush at exit raises or prints a message."""
    _CLOSED.add(name)
    stream = getattr(sys, name)
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, stream.fileno())
        os.close(null)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass  # not a file descriptor (a test's capture): the flag alone drops the output


def closed_pipe(exc: BaseException) -> bool:
    """Whether ``exc`` is a write to a pipe whose reader has gone (EPIPE)."""
    return isinstance(exc, BrokenPipeError) or (isinstance(exc, OSError)
                                                and exc.errno == errno.EPIPE)


def echo_json(payload: dict) -> None:
    echo(json.dumps(payload, indent=2, default=str))


def printable(text: str, *, lines: bool = False) -> str:
    """``text`` with control characters (terminal escape sequences, line breaks...) escaped;
    with ``lines``, line breaks and tabs are kept (a text of several lines)."""
    keep = ("\n", "\t") if lines else ()
    return "".join(ch.encode("unicode_escape").decode("ascii")
                   if unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp") and ch not in keep else ch
                   for ch in str(text))


def _classify(exc: BaseException, command: str | None = None) -> tuple[int, str]:
    """(exit status, one line) for an exception that escaped ``command``."""
    from ..run.runner import EnvironmentFailure as RunnerFailure

    if isinstance(exc, OSError) and exc.errno is None:  # a library's message-only OSError
        text = " ".join(str(a) for a in exc.args) or type(exc).__name__
        return EXIT_ENVIRONMENT, f"{text}; fix it and run the same command again"
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else ""
        what = _ENVIRONMENT_ERRNOS.get(exc.errno) or exc.strerror or str(exc)
        if exc.errno in _BAD_PATH_ERRNOS:
            return EXIT_BAD_INPUT, f"{where}: {what}; choose another path (--out)"
        return EXIT_ENVIRONMENT, (f"{where}: {what}" if where else what) + \
            "; fix it and run the same command again (a run resumes where it stopped)"
    if isinstance(exc, RunnerFailure):
        return EXIT_ENVIRONMENT, str(exc)
    if isinstance(exc, MemoryError):
        hint = "fewer --jobs or a smaller study" if command == "run" else "a smaller study"
        return EXIT_ENVIRONMENT, f"out of memory; use {hint}"
    if isinstance(exc, RecursionError):
        return EXIT_BAD_INPUT, "the input is nested too deeply"
    return EXIT_ENVIRONMENT, (f"internal error ({type(exc).__name__}: {exc}); rerun with -v for the "
                              f"traceback and please report it")


class _Main(click.Group):
    """The command group: maps what escapes a command to one line and an exit status."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[_ARGV] = list(args)  # the command line, for the resume hint of an early Ctrl-C
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context):
        previous = {}
        try:
            for signum in interrupts.STOP_SIGNALS:  # SIGTERM as Ctrl-C: keep what is finished
                previous[signum] = signal.signal(signum, interrupts.once)
        except ValueError:  # not the main thread
            previous = {}
        started = False
        try:
            interrupts.release_start()  # a signal while the program loaded: stop here
            started = True
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except KeyboardInterrupt:  # before a command could say more (``run`` does)
            command_line = [a for a in ctx.meta.get(_ARGV, []) if a not in ("-v", "-q")]
            again = (f"; resume with: clfstudy {shlex.join(command_line)}"
                     if command_line[:1] == ["run"] else "")
            when = "" if started else " before the command started (nothing written)"
            echo(f"clfstudy: interrupted{when}{again}", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback
            if closed_pipe(exc):  # the reader has gone (| head): end quietly, as by SIGPIPE
                drop_stream("stdout")
                ctx.exit(EXIT_CLOSED_PIPE)
            code, message = _classify(exc, ctx.invoked_subcommand)
            if (ctx.obj or {}).get("verbose"):
                traceback.print_exc(file=sys.stderr)
            echo(f"Error: {printable(' '.join(message.split()))}", err=True)
            ctx.exit(code)
        finally:
            for signum, handler in previous.items():
                # the program (entry) is ending: a late signal must not kill it by the signal
                signal.signal(signum, signal.SIG_IGN if _AS_PROGRAM else handler)


_ARGV = "clfstudy.argv"
_AS_PROGRAM = False
"""Set by :func:`entry`: this process is the ``clfstudy`` program, not a caller of :func:`main`."""


class _PrintableFormatter(logging.Formatter):
    """Log lines with control characters escaped (a path or id never reaches the terminal raw)."""

    def format(self, record: logging.LogRecord) -> str:
        return printable(super().format(record), lines=True)


def _setup_logging(verbose: int, quiet: bool) -> None:
    logger = logging.getLogger("clfstudy")
    for handler in [h for h in logger.handlers if getattr(h, "_clfstudy_cli", False)]:
        logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_PrintableFormatter("clfstudy: %(message)s"))
    handler._clfstudy_cli = True
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def read_study_file(path: str, overrides: tuple[str, ...] = ()):
    from ..study import StudyError, load_study

    try:
        return load_study(path, overrides=list(overrides), overrides_from="the command line")
    except StudyError as exc:
        raise BadInput(str(exc)) from None


def split_axes(values: tuple[str, ...]) -> list[str] | None:
    """``--axes A,B`` (repeatable); commas inside parentheses (``zip(a, b)``) do not split."""
    out: list[str] = []
    for value in values:
        depth, item = 0, ""
        for ch in value:
            depth += (ch == "(") - (ch == ")")
            if ch == "," and depth == 0:
                out.append(item.strip())
                item = ""
            else:
                item += ch
        out.append(item.strip())
    out = [a for a in out if a]
    return out or None


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="clfstudy")
@click.option("-v", "--verbose", count=True, help="More detail (a line per batch).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors and one summary line; no progress.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Batch studies of the CLF tracking controller: simplified vs full model adequacy."""
    _setup_logging(verbose, quiet)
    _CLOSED.clear()  # a new command (several may run in one process: tests, notebooks)
    ctx.obj = {"verbose": verbose, "quiet": quiet, "t0": time.perf_counter()}


def entry() -> None:
    """The ``clfstudy`` program (the console script and ``python -m clfstudy``): :func:`main`,
    after which Ctrl-C and SIGTERM are ignored while the interpreter shuts down (the command has
    finished and said how; a late signal must not end the process by the signal instead)."""
    global _AS_PROGRAM
    interrupts.start_program()  # (the package did, when it saw the program start)
    _AS_PROGRAM = True
    main()
