"""``python -m clfstudy``: the command line."""
from . import interrupts

# (the package did this already while Python located this module: clfstudy/__init__.py)
interrupts.start_program()  # a signal from here on waits for the command to start: exit 130

from .cli import entry  # noqa: E402 - after the path / the signal handlers

entry()
