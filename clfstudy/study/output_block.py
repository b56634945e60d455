"""The ``output`` block of a study file: which trajectory samples a study stores, and the block's check.

``output`` is part of the study, not of its cases: it changes neither a case id nor the
study hash, and what a study does not store is computed again on demand
(:mod:`clfstudy.run.recompute`), bit for bit the samples it would have stored.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from .messages import Context, describe, is_int

__all__ = ["OUTPUT_KEYS", "TRAJECTORY_CHOICES", "OutputSpec", "check_output", "kept_samples"]

OUTPUT_KEYS = ("trajectories", "every")
TRAJECTORY_CHOICES = {
    "all": "every run's samples are stored (default)",
    "none": "no trajectory is stored: runs, pairs and the report only; a case's samples are "
            "computed again when they are read",
}
"""The values of ``output.trajectories``: name -> what it stores."""


@dataclass(frozen=True)
class OutputSpec:
    """A validated ``output`` block.

    Attributes
    ----------
    trajectories : {"all", "none"}
        Whether the runs' samples are stored (:data:`TRAJECTORY_CHOICES`).
    every : int
        With ``all``: every ``every``-th output sample is stored, the first and the last
        always (1: every sample).
    """

    trajectories: str = "all"
    every: int = 1

    def as_dict(self) -> dict:
        return {"trajectories": self.trajectories, "every": self.every}

    def __str__(self) -> str:
        return f"{{trajectories: {self.trajectories}, every: {self.every}}}"


def kept_samples(n: int, every: int):
    """Indices of the stored samples of a run of ``n`` samples: ``0, every, 2 every, ...`` and
    the last one (``n - 1``), increasing, without repeats (an int64 array)."""
    import numpy as np

    if n <= 0:
        return np.empty(0, dtype=np.int64)
    index = np.arange(0, n, max(1, int(every)), dtype=np.int64)
    return index if index[-1] == n - 1 else np.append(index, n - 1)


def check_output(ctx: Context, value: Any) -> OutputSpec:
    """Validate an ``output`` block (``ctx``: the study's message context, whose ``fail`` and
    ``unknown`` raise :class:`clfstudy.study.StudyError` naming the YAML path); None: the
    default (``{trajectories: all, every: 1}``)."""
    if value is None:
        return OutputSpec()
    ypath = ("output",)
    example = "output: {trajectories: all, every: 10}"
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping with {', '.join(OUTPUT_KEYS)}, got {describe(value)}; "
                        f"write e.g. {example} or output: {{trajectories: none}}")
    for key in value:
        if key not in OUTPUT_KEYS:
            ctx.unknown(ypath + (key,), key, OUTPUT_KEYS)
    kind = value.get("trajectories", "all")
    if kind is False:  # YAML 1.1 reads an unquoted `none` as a string, but `no`/`off` as false
        kind = "none"
    if kind not in TRAJECTORY_CHOICES:
        if isinstance(kind, str):
            ctx.unknown(ypath + ("trajectories",), kind, tuple(TRAJECTORY_CHOICES), what="value")
        ctx.fail(ypath + ("trajectories",), f"expected one of {', '.join(TRAJECTORY_CHOICES)}, got "
                                            f"{describe(kind)}; write e.g. {example}")
    every = value.get("every", 1)
    if not is_int(every) or every < 1:
        ctx.fail(ypath + ("every",), f"expected a positive whole number of output samples, got "
                                     f"{describe(every)}; write e.g. {example} (every 10th sample, "
                                     f"the first and the last always kept)")
    if kind == "none" and every != 1:
        ctx.fail(ypath + ("every",), f"every: {every} thins the stored samples, but trajectories: none "
                                     f"stores none; remove every, or write trajectories: all")
    return OutputSpec(trajectories=str(kind), every=int(every))
