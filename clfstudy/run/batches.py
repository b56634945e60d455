"""How a study's pending cases are cut into batches: their sizes, the taper, the plan on the case ids."""
from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Sequence

__all__ = ["MAX_BATCH_SIZE", "BATCHES_PER_WORKER", "TAPER_BATCHES", "TAPER_FACTOR",
           "ROUND_BATCHES_PER_WORKER", "default_batch_size", "batch_starts", "plan_ranges",
           "case_ids", "plan_batches", "batch_count", "round_batch_size", "Tasks"]

MAX_BATCH_SIZE = 64
"""Upper bound of the default batch size [cases] (a batch of 64 cases is well under a second
of work, so little is lost to an interruption, and each batch costs a few fsyncs)."""
BATCHES_PER_WORKER = 4
"""Default full-size batches per worker: the taper (:func:`batch_starts`) balances the end, so a
few are enough, and each batch costs its commit (a few fsyncs, four files)."""


def default_batch_size(n_cases: int, jobs: int) -> int:
    """``max(1, min(MAX_BATCH_SIZE, n_cases // (jobs * BATCHES_PER_WORKER)))``."""
    return max(1, min(MAX_BATCH_SIZE, n_cases // (max(1, jobs) * BATCHES_PER_WORKER)))


TAPER_BATCHES = 2
"""The last ``TAPER_BATCHES * batch_size`` cases run in batches of a quarter of the size (when
that is 2 cases or more), so that the processes run out of work at about the same time."""
TAPER_FACTOR = 4


def batch_starts(n_cases: int, batch_size: int) -> set[int]:
    """The case positions where a batch starts: every ``batch_size`` cases, then (the taper)
    every ``batch_size // TAPER_FACTOR`` for the last ``TAPER_BATCHES`` batches' worth."""
    small = batch_size // TAPER_FACTOR
    if small < 2:
        return set(range(0, n_cases, batch_size))
    cut = max(0, (n_cases - TAPER_BATCHES * batch_size) // batch_size * batch_size)
    return set(range(0, cut, batch_size)) | set(range(cut, n_cases, small))


def plan_ranges(case_ids: Sequence[str], done: Iterable[str], batch_size: int) -> list[range]:
    """The positions of the pending cases cut into batches (:func:`plan_batches` on the ids
    alone: no case is built)."""
    done = set(done)
    starts = batch_starts(len(case_ids), batch_size)
    batches: list[range] = []
    first = None
    for pos, case_id in enumerate(case_ids):
        if case_id in done or (pos in starts and first is not None):
            if first is not None:
                batches.append(range(first, pos))
            first = None
        if case_id not in done and first is None:
            first = pos
    if first is not None:
        batches.append(range(first, len(case_ids)))
    return batches


def case_ids(cases: Sequence[Any]) -> list[str]:
    """The ids of ``cases`` in order (a study's lazy case list gives them without building a case)."""
    ids = getattr(cases, "case_ids", None)
    return list(ids) if ids is not None else [c.case_id for c in cases]


def plan_batches(cases: Sequence[Any], done: Iterable[str], batch_size: int) -> list[list[Any]]:
    """Pending cases cut into batches of consecutive cases on the fixed grid of
    :func:`batch_starts`: ``[(position, case), ...]`` per batch.

    Each batch is a contiguous range of case positions holding no finished case,
    so part files (named by a batch's first position) sort in case order.
    """
    return [[(p, cases[p]) for p in r] for r in plan_ranges(case_ids(cases), done, batch_size)]


def batch_count(n_cases: int, batch_size: int) -> int:
    """At most how many batches ``n_cases`` pending cases make (the taper's small ones included)."""
    return math.ceil(n_cases / max(1, batch_size)) + TAPER_BATCHES * TAPER_FACTOR


ROUND_BATCHES_PER_WORKER = 2
"""Batches per worker of a round of boundary refinement: a round is small (tens of cases), and
each batch costs its commit (a few fsyncs) and its verification in every later round."""


def round_batch_size(n_cases: int, jobs: int) -> int:
    """Cases per batch in a round of ``n_cases`` refinement cases."""
    return max(1, min(MAX_BATCH_SIZE, math.ceil(n_cases / (max(1, jobs) * ROUND_BATCHES_PER_WORKER))))


class Tasks(Sequence):
    """The tasks of a round, each built (with its cases) when it is taken."""

    def __init__(self, ranges: list[range], make: Callable[[range], Any]) -> None:
        self.ranges, self.make = ranges, make

    def __len__(self) -> int:
        return len(self.ranges)

    def __getitem__(self, index: int) -> Any:  # type: ignore[override]
        return self.make(self.ranges[index])
