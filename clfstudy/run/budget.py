"""The free-space budget of a run: the peak bytes it adds to its results directory, checked before it writes."""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any, Iterable, Sequence

from .. import store

__all__ = ["DISK_MARGIN", "TABLE_BYTES_PER_CASE", "FILE_BYTES_PER_BATCH", "FINISH_BYTES",
           "REPORT_BYTES", "disk_need", "check_disk_space"]

DISK_MARGIN = 1.1
"""Free space asked for, relative to :func:`disk_need`."""
TABLE_BYTES_PER_CASE = 8 * 1024
"""Bytes of runs and pairs rows per case, counted twice: the batches' parts and the
consolidated ``runs.parquet`` / ``pairs.parquet`` exist together at the end of a run (the
rows' uncompressed size: 2 runs of about 100 columns and a pair of about 250, 8 bytes each)."""
FILE_BYTES_PER_BATCH = 256 * 1024
"""Bytes of the part files of one batch beyond their rows (a Parquet footer with the schema
and units of every column, per file: about 60 kB for a pairs part, 30 kB for a runs part,
30 kB per trajectory part, measured)."""
FINISH_BYTES = 1024 * 1024
"""Bytes the end phase writes beyond the rows (runs.parquet, pairs.parquet, units.json and
the manifest, their footers)."""


REPORT_BYTES = 32 * 1024 * 1024
"""Bytes of the report ``run`` draws into ``report/`` (the PDF, a PNG per figure, the HTML page),
counted twice: the new files are drawn beside the old ones they replace.  The figures are a
fixed set whose size grows little with the cases (the shipped quick study's report: about
6.5 MB)."""


def _samples(cases: Sequence[Any], positions: Iterable[int], output: Any) -> int:
    """The stored samples of a run of each case at ``positions``, summed (``output``: the study's
    ``output`` block)."""
    from ..study import samples_per_run, stored_samples

    per_run = getattr(cases, "samples_per_run", None)  # a study's lazy list: no case built
    if per_run is None:
        def per_run(p):
            return samples_per_run(cases[p])
    return sum(stored_samples(per_run(p), output) for p in positions)


def disk_need(cases: Sequence[Any], models: Sequence[str], *, positions: Iterable[int] | None = None,
              n_batches: int = 1, output: Any = None, report: bool = False) -> int:
    """The peak bytes a run of ``cases`` (those at ``positions``, default all) in ``n_batches``
    batches adds to its results directory: the trajectories (:data:`clfstudy.study.
    BYTES_PER_SAMPLE` per stored output sample and run; ``output``: the study's ``output``
    block, default every sample), the batches' runs and pairs parts, and the consolidated
    tables the end phase writes beside them; with ``report``, also the report
    (:data:`REPORT_BYTES`, twice).

    Returns
    -------
    int
        Bytes [B], without the margin :data:`DISK_MARGIN`.
    """
    from ..study import BYTES_PER_SAMPLE

    positions = range(len(cases)) if positions is None else list(positions)
    drawn = 2 * REPORT_BYTES if report else 0
    if not len(positions):
        return drawn
    return drawn + (_samples(cases, positions, output) * len(models) * BYTES_PER_SAMPLE
            + len(positions) * TABLE_BYTES_PER_CASE + max(1, n_batches) * FILE_BYTES_PER_BATCH
            + FINISH_BYTES)


def check_disk_space(root: Path, cases: Sequence[Any], models: Sequence[str], *,
                     positions: Iterable[int] | None = None, n_batches: int = 1,
                     output: Any = None, report: bool = True) -> None:
    """Refuse (:class:`clfstudy.store.ResultsError`) when the peak a run of ``cases`` (those at
    ``positions``) reaches (:func:`disk_need`, with :data:`DISK_MARGIN`) would not fit in the
    free space of the file system of ``root`` (its nearest existing ancestor); ``report``: the
    report ``run`` draws at the end is counted too."""
    from ..study import format_bytes

    positions = range(len(cases)) if positions is None else list(positions)
    need = disk_need(cases, models, positions=positions, n_batches=n_batches, output=output,
                     report=report) * DISK_MARGIN
    where = Path(root)
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        free = shutil.disk_usage(where).free
    except OSError:
        return  # cannot tell: the writes will say so
    if need > free:
        raise store.ResultsError(
            f"{root}: the study needs about {format_bytes(need)} for its results "
            f"({len(positions)} cases to run: trajectories, tables and the end phase's copy of "
            f"the tables{', the report' if report else ''}, x{DISK_MARGIN} margin) but only {format_bytes(free)} is free on that "
            f"file system; free some space or choose another --out")
