"""The end step of a completed study: the resume state (``parts/``) removed once the tables are durable, the batches' trajectory files kept as the dataset.

While a study runs, every batch writes one trajectory file per model,
``trajectories/<model>/part-<batch>.parquet``: its cases sorted by ``case_id`` (each
case's rows in ``t`` order), in row groups of whole cases of about
:data:`~clfstudy.store.writer.ROW_GROUP_BYTES`, with ``case_id`` statistics.  Those files
*are* the dataset of a completed study: they are not joined into fewer files
(``bench/compact.py`` measures a join by pyarrow at about twice the time of reading all
trajectories once, against readers 1.3-1.6x slower on the batches' files; the runner's
batch sizes keep them to a few files per worker).  So a reader filtering on ``case_id``
opens at most one row group per batch, and every byte of every file was written by
pyarrow.

:func:`compact` is called once ``runs.parquet`` / ``pairs.parquet`` and the ``complete``
manifest are written (or with what writes them as ``concurrently``); it then renames
``parts/`` to ``.parts-old/`` and removes it, so that a directory either holds the whole
resume state or none of it.  :func:`recover` removes a ``.parts-old/`` left by a cut.  A
completed directory without ``parts/`` (:func:`is_compacted`) is left as it is by a new
run of the same study.
"""
from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

from .directory import ResultsDir
from .durable import fsync_dir
from .names import OLD_PARTS_DIR, is_store_file
from .tables import entry_problem

__all__ = ["compact", "recover", "is_compacted", "remove_owned_tree"]

log = logging.getLogger("clfstudy")


def remove_owned_tree(path: Path) -> bool:
    """Remove the directory ``path`` of the store (``.parts-old/``):
    its part, session and temp files, then every directory left empty.  Links and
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


def is_compacted(rd: ResultsDir) -> bool:
    """Whether ``parts/`` (the resume state) is gone: a finished directory."""
    return not os.path.lexists(rd.parts)


def recover(rd: ResultsDir) -> None:
    """Finish an end step that was cut while removing the resume state (``.parts-old/``)."""
    remove_owned_tree(rd.root / OLD_PARTS_DIR)


def compact(rd: ResultsDir, concurrently: Any = None) -> dict[str, int]:
    """The end step of a completed study: ``concurrently()`` (what writes the tables and the
    ``complete`` manifest), then ``parts/`` removed.

    Call it only once ``runs.parquet`` / ``pairs.parquet`` and the ``complete`` manifest are
    written, or pass what writes them as ``concurrently``: the resume state goes only if it
    returns.

    Returns
    -------
    dict of str to int
        Model -> number of trajectory files of the completed study.
    """
    recover(rd)
    if concurrently is not None:
        concurrently()
    if rd.parts.exists():
        os.replace(rd.parts, rd.root / OLD_PARTS_DIR)
        fsync_dir(rd.root)
        remove_owned_tree(rd.root / OLD_PARTS_DIR)
    return {d.name: len(files) for d in rd.model_dirs(rd.trajectories)
            if (files := rd.trajectory_files(d.name))}
