"""``python -m clfstudy``: the command line."""
import sys

try:
    from .cli import entry
except KeyboardInterrupt:  # Ctrl-C while the command line itself loads: nothing started yet
    import shlex

    sys.stderr.write(f"clfstudy: interrupted before the run started (nothing written); resume "
                     f"with: clfstudy {shlex.join(sys.argv[1:])}\n")
    sys.exit(130)

entry()
