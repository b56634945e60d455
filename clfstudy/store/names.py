"""The names of a results directory: its files and directories, batch ids, and the results format version."""
from __future__ import annotations

import errno
import os
from pathlib import Path
import re
import stat

from .durable import LOCK_FILE, NOFOLLOW, TMP_SUFFIX

__all__ = ["FORMAT_VERSION", "STUDY_FILE", "MANIFEST_FILE", "RUNS_FILE", "PAIRS_FILE", "TRAJECTORIES_DIR",
           "PARTS_DIR", "REPORT_DIR", "UNITS_FILE", "BOUNDARY_FILE", "SENSITIVITY_FILE", "SEARCH_FILE", "SESSION_FILE",
           "OLD_PARTS_DIR", "OWNED_ENTRIES", "REPORT_KEY_FILE", "REPORT_TMP_PREFIX", "REPORT_TMP_RE",
           "REPORT_FILE_TMP_RE",
           "STATUS_KILLED", "BATCH_METADATA_KEY", "HASH_COMMENT", "BATCH_ID_WIDTH", "batch_id",
           "is_store_file", "read_text"]

FORMAT_VERSION = 2
"""Version of the results format (this layout and the schemas of its files), recorded in the
manifest as ``format``.  Results of another version are refused, never converted: raise it
whenever a file name, the trajectory schema or the batch metadata changes."""

STUDY_FILE = "study.yaml"
MANIFEST_FILE = "manifest.json"
RUNS_FILE = "runs.parquet"
PAIRS_FILE = "pairs.parquet"
TRAJECTORIES_DIR = "trajectories"
PARTS_DIR = "parts"
REPORT_DIR = "report"
UNITS_FILE = "units.json"
BOUNDARY_FILE = "boundary.parquet"
"""The located crossings of a study with a ``refine`` block (:mod:`clfstudy.run.refine`)."""
SENSITIVITY_FILE = "sensitivity.parquet"
"""The sensitivity indices of a study with a ``sensitivity`` block (:mod:`clfstudy.run.sensitivity`)."""
SEARCH_FILE = "search.json"
"""The answer of a study with a ``search`` block (:mod:`clfstudy.run.search`)."""
SESSION_FILE = ".session"
OLD_PARTS_DIR = ".parts-old"
"""Where ``parts/`` goes to be removed at the end of a completed study."""
REPORT_KEY_FILE = ".report-key"
"""Hidden file of ``report/``: what the report was drawn from (the report's own)."""
REPORT_TMP_PREFIX = ".report-"
"""Prefix of the temp directories in ``report/`` where a report is drawn
(``.report-<pid>-<random>``); those of a process that is gone are removed."""
REPORT_TMP_RE = re.compile(r"^\.report-(\d+)-[a-z0-9_]{8}$")
"""The names of those temp directories, and only those: ``tempfile.mkdtemp`` with the prefix
``.report-<pid>-`` adds eight letters, digits or underscores.  (A user's ``.report-notes`` is
not the tool's.)"""
REPORT_FILE_TMP_RE = re.compile(r"^\.(?:report\.pdf|index\.html|\.report-key|[A-Za-z0-9_-]+\.(?:png|svg))"
                                r"\.(\d+)-[0-9a-f]+" + re.escape(TMP_SUFFIX) + "$")
"""The temp names of the files a report writes atomically beside :data:`REPORT_KEY_FILE`
(:func:`clfstudy.store.durable.atomic_file`: ``.<name>.<pid>-<hex>.tmp``)."""

OWNED_ENTRIES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, TRAJECTORIES_DIR, PARTS_DIR,
                 REPORT_DIR, UNITS_FILE, BOUNDARY_FILE, SENSITIVITY_FILE, SEARCH_FILE, OLD_PARTS_DIR)
"""What a results directory consists of.  ``force`` removes, inside these, only files the
store wrote (known by name: see :meth:`clfstudy.store.ResultsDir.wipe`), and nothing else."""
DIRECTORIES = (TRAJECTORIES_DIR, PARTS_DIR, REPORT_DIR, OLD_PARTS_DIR)
FILES = (STUDY_FILE, MANIFEST_FILE, RUNS_FILE, PAIRS_FILE, UNITS_FILE, BOUNDARY_FILE, SENSITIVITY_FILE,
         SEARCH_FILE, LOCK_FILE)
LOCK_RE = re.compile(r"^clfstudy run lock, pid \d+\n$")
OUR_TMP_RE = re.compile(r"^\.(manifest\.json|study\.yaml|runs\.parquet|pairs\.parquet|units\.json|search\.json)"
                        r"\.\d+-[0-9a-f]+" + re.escape(TMP_SUFFIX) + "$")
PART_RE = re.compile(r"^(runs|pairs|part)-(\d+)\.parquet$")
"""Part files: ``parts/runs-<batch>``, ``parts/pairs-<batch>``, ``trajectories/<model>/part-<batch>``
(the trajectory parts stay: they are the dataset of a completed study)."""

STATUS_KILLED = "killed"
"""Manifest status of a run that ended without recording its end (SIGKILL, crash, power cut):
written by the next run, and shown by :func:`clfstudy.store.load` while no run holds the lock."""
BATCH_METADATA_KEY = b"clfstudy.batch"
"""Schema metadata key of a runs part: JSON ``{"pairs": rows, "trajectories": {model: rows}}``,
what the batch's other parts hold (checked on resume)."""
HASH_COMMENT = "# clfstudy study_hash:"
"""Prefix of the trailing comment of ``study.yaml`` that records the study hash."""
BATCH_ID_WIDTH = 8
"""Digits of a batch id (the first case's index): file names sort in case order."""


def batch_id(first_index: int) -> str:
    """The id of the batch whose first case has index ``first_index``."""
    return f"{int(first_index):0{BATCH_ID_WIDTH}d}"


def is_store_file(name: str) -> bool:
    """Whether ``name`` is a file name the store writes inside ``parts/`` or a model directory
    (a part, the session marker or a temp file)."""
    return bool(PART_RE.match(name)) or name == SESSION_FILE or \
        (name.startswith(".") and name.endswith(TMP_SUFFIX))


def read_text(path: Path, limit: int = 16 * 1024 * 1024) -> str:
    """A small text file the store wrote, opened without following a link.

    Raises
    ------
    ValueError
        When ``path`` is a link, not a regular file or larger than ``limit`` bytes.
    OSError
        When it cannot be opened (``FileNotFoundError`` when absent).
    """
    try:
        fd = os.open(path, os.O_RDONLY | NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ValueError("it is a symbolic link") from None
        raise
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise ValueError("not a regular file")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit} bytes")
    return data.decode("utf-8")
