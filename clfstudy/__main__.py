"""``python -m clfstudy``: the command line."""
import signal
import sys

# From the first line on, SIGTERM stops the program as Ctrl-C does (until the command line
# installs its own handlers): a KeyboardInterrupt, not the default instant death.
signal.signal(signal.SIGTERM, signal.default_int_handler)

try:
    from .cli import entry
except KeyboardInterrupt:  # Ctrl-C while the command line itself loads: nothing started yet
    import shlex

    sys.stderr.write(f"clfstudy: interrupted before the run started (nothing written); resume "
                     f"with: clfstudy {shlex.join(sys.argv[1:])}\n")
    sys.exit(130)

entry()
