"""``python -m clfstudy``: the command line."""
from .cli import main

main()
