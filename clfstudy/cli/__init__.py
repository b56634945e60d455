"""The ``clfstudy`` command line: click commands, each a thin adapter over one library call.

The group and the exit statuses are in :mod:`.base`; each command module registers its
commands on :data:`main`.

Exit status, one meaning each: 0 success (runs that departed or lost tracking are results;
``run --strict`` makes them 1), 1 when some run failed (solver_failed or error), 2 on bad input (study file, options,
results directory; nothing is written), 3 when the environment failed (disk
full, read-only, permission denied, a worker process died, no dask worker, out
of memory: one line saying what and where), 130 when interrupted (Ctrl-C or
SIGTERM; run the same command again to resume).  A printing command whose reader has gone
(``| head -1``) ends quietly with 141; a run goes on without its output.  No traceback
reaches the user; ``-v`` adds it.

The global options ``-v`` / ``-q`` are accepted before and after the subcommand;
``--json`` makes ``validate`` and ``run`` print one JSON object on stdout (and
nothing else there).  Shell completion: ``eval "$(_CLFSTUDY_COMPLETE=bash_source
clfstudy)"`` (``zsh_source`` for zsh; ``_CLFSTUDY_COMPLETE=fish_source clfstudy |
source`` for fish).
"""
from .base import EXIT_BAD_INPUT, EXIT_ENVIRONMENT, EXIT_INTERRUPTED, BadInput, EnvironmentFailure, entry, main
from . import check, diff, results, run  # noqa: F401 - registers the commands
from .run import ProgressView

__all__ = ["main", "entry", "ProgressView", "BadInput", "EnvironmentFailure", "EXIT_BAD_INPUT",
           "EXIT_ENVIRONMENT", "EXIT_INTERRUPTED"]
