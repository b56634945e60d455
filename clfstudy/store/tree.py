"""Removing and moving directory trees of the store, touching only the files the store wrote (known by name)."""
from __future__ import annotations

import logging
import os
from pathlib import Path

from .names import is_store_file
from .tables import entry_problem

__all__ = ["remove_owned_tree", "move_foreign"]

log = logging.getLogger("clfstudy")


def remove_owned_tree(path: Path) -> bool:
    """Remove the directory ``path`` of the store (a compaction staging or old directory):
    its part, data, session and temp files, then every directory left empty.  Links and
    files of other names are left, and so is their directory (a warning names it).

    Returns
    -------
    bool
        Whether ``path`` is gone.
    """
    if not os.path.lexists(path) or entry_problem(path, directory=True):
        return not os.path.lexists(path)

    def walk(d: Path) -> bool:
        empty = True
        for entry in os.scandir(d):
            if entry.is_dir(follow_symlinks=False):
                empty = walk(Path(entry.path)) and empty
            elif entry.is_file(follow_symlinks=False) and is_store_file(entry.name):
                os.unlink(entry.path)
            else:
                empty = False
        if empty:
            os.rmdir(d)
        return empty

    gone = walk(Path(path))
    if not gone:
        log.warning("kept %s: it holds files clfstudy did not write", path)
    return gone


def move_foreign(old: Path, new: Path) -> None:
    """Move what the store did not write from the directory ``old`` to the same place under
    ``new`` (when that place is free): a swap of ``trajectories/`` keeps the user's files."""
    for entry in sorted(os.scandir(old), key=lambda e: e.name):
        target = new / entry.name
        if entry.is_dir(follow_symlinks=False):
            if os.path.lexists(target):
                if entry_problem(target, directory=True) is None:
                    move_foreign(Path(entry.path), target)
                continue
            os.rename(entry.path, target)  # a directory of the user's, whole
        elif not (entry.is_file(follow_symlinks=False) and is_store_file(entry.name)) \
                and not os.path.lexists(target):
            os.rename(entry.path, target)
