"""A case and a study as values: their records, the id rule and the estimated output size."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from clfstudy.inputs import flatten

from ..shortrepr import clip, listing

from .casetree import CASE_SCHEMA, floatify, plain
from .limits import BYTES_PER_SAMPLE, ID_HEX_DIGITS
from .output_block import OutputSpec

__all__ = ["Case", "Study", "REFINE_ROUND", "make_case", "canonical", "short_hash", "flatten_inputs",
           "format_bytes", "samples_per_run", "output_bytes"]

REFINE_ROUND = "refine_round"
"""Input column of a study with a ``refine`` block: 0 for a grid case, k for a case of the
k-th round of boundary refinement."""


def canonical(obj: Any) -> str:
    """Canonical JSON of ``obj`` (sorted keys, no spaces, no NaN): the text every hash is taken of."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def short_hash(obj: Any) -> str:
    """The first :data:`ID_HEX_DIGITS` hex digits of the SHA-256 of :func:`canonical` ``(obj)``."""
    return hashlib.sha256(canonical(obj).encode()).hexdigest()[:ID_HEX_DIGITS]


def flatten_inputs(tree: dict) -> dict:
    """The flat input columns of a case tree (:func:`clfstudy.inputs.flatten` over the leaf table)."""
    return flatten(tree, CASE_SCHEMA)


# ---------------------------------------------------------------- public API
@dataclass(frozen=True)
class Case:
    """One fully resolved case of a study.

    Attributes
    ----------
    case_id : str
        16 hex digits: SHA-256 of the canonical JSON of ``{"tree": tree}`` (sorted
        keys, numbers as float repr): the same case has the same id in every version
        of the code (what code computed a run is recorded beside it:
        :mod:`clfstudy.version`).
    index : int
        Position in the expansion order, from 0.
    tree : dict
        The full case tree (nominal <- base <- simulation <- axis values), numbers
        as float; the engine group holds exactly one of ``thrust``, ``schedule``.
    inputs : dict
        ``{"group.key": value}`` for every leaf of the leaf table, the same keys for
        every study (:func:`clfstudy.inputs.flatten`): numbers as float, a leaf given as
        a word (``ref``, ``trim``) as None plus ``<key>_mode`` (the word, or ``given``),
        the thrust schedule as a list of ``[t, P]`` (None when constant) and
        ``engine.thrust`` the initial thrust.
    """

    case_id: str
    index: int
    tree: dict
    inputs: dict

    def __hash__(self) -> int:
        return hash(self.case_id)

    def __repr__(self) -> str:
        inputs = listing((f"{k}={v!r}" for k, v in self.inputs.items()), budget=500)
        return clip(f"<Case {self.index} {self.case_id}: {inputs}>")


@dataclass(frozen=True)
class Study:
    """A validated, expanded study.

    Attributes
    ----------
    name, description : str
        From the study file; ``name`` matches ``[A-Za-z0-9_-]+``.
    source_text : str
        The YAML as given; with overrides, the merged study as YAML (what ``study.yaml`` stores).
    path : str or None
        The file it came from, if any.
    cases : sequence of Case
        In expansion order: grid axes in given order (the first slowest), then
        the zip axis, then the sample points, then the ``seeds`` (fastest).
    axes : dict
        What varies, in order: ``{"group.key": [values]}`` per grid axis (for
        a group-level axis ``{"group": [mappings as given]}``), one
        ``{"zip(p1, p2)": [(v1, v2), ...]}`` for the zip axis, and
        ``{"group.key": [n sampled values]}`` per sampled range, then
        ``{"atmosphere.turbulence.seed": [seeds]}`` for ``seeds``.  Numbers as float
        (seeds as int).
    models : tuple of str
        Models run per case, in registry order (:data:`clfstudy.trajectory.MODELS`).
    tolerances : dict
        :data:`DEFAULT_TOLERANCES` overridden by ``adequacy.tolerances``.
    channels : tuple of str
        Adequacy verdict channels.
    study_hash : str
        16 hex digits over the case ids, models, tolerances, channels and ``adequacy`` (and the
        ``refine`` and ``sensitivity`` blocks when given).
    refine : clfstudy.run.refine.RefineSpec or None
        The ``refine`` block: boundary refinement after the grid.
    search : clfstudy.study.search_block.SearchSpec or None
        The ``search`` block: the worst case in a box (``cases`` then holds the search's first
        round; the runner adds the others).
    sensitivity : clfstudy.run.sensitivity.SensitivitySpec or None
        The ``sensitivity`` block: indices of the ``sample`` design.
    adequacy : bool
        ``adequacy.enabled``: False runs the models without the adequacy metrics (no
        ``pairs.parquet``).
    margins : bool
        ``adequacy.margins``: False leaves the runs' loop margins null (the closed-loop
        eigenvalues of the linear analysis are computed either way).
    warnings : tuple of str
        Inputs that do nothing (a thrust step or a gust at or after ``t_end``, turbulence seeds
        without turbulence, a thrust step below 1 % of the initial thrust), one line each in
        file order; the study runs as it is (the CLI prints them, the library does not).
    output : clfstudy.study.output_block.OutputSpec
        The ``output`` block: which trajectory samples are stored (not part of the study hash:
        the same study with another ``output`` has the same cases and results).
    """

    name: str
    description: str
    source_text: str
    path: str | None
    cases: Sequence[Case]
    axes: dict
    models: tuple[str, ...]
    tolerances: dict
    channels: tuple[str, ...]
    study_hash: str
    adequacy: bool = True
    margins: bool = True
    refine: Any = None
    sensitivity: Any = None
    search: Any = None
    warnings: tuple[str, ...] = ()
    output: OutputSpec = OutputSpec()

    def __hash__(self) -> int:
        return hash(self.study_hash)

    def __repr__(self) -> str:
        axes = listing(f"{name} ({len(list(values))})" for name, values in self.axes.items())
        return clip(f"<Study {self.name!r}: {len(self.cases)} cases x {len(self.models)} models "
                    f"({', '.join(self.models)}), axes: {axes or 'none (the base case)'}; "
                    f"hash {self.study_hash}>")


def make_case(tree: Mapping[str, Any], index: int, *, extra: Mapping[str, Any] | None = None) -> Case:
    """A case built from a full case tree with the study's id rule (what the grid's cases get).

    Parameters
    ----------
    tree : mapping
        A full, validated case tree (e.g. a grid case's tree with one leaf changed).
    index : int
        Its position in the study.
    extra : mapping, optional
        Inputs beside the leaves (e.g. ``refine_round``), added to ``Case.inputs``.
    """
    tree = floatify(plain(tree))
    inputs = flatten_inputs(tree)
    inputs.update(extra or {})
    return Case(case_id=short_hash({"tree": tree}), index=index, tree=tree, inputs=inputs)


def format_bytes(n: float) -> str:
    """``n`` bytes as text in binary units, as the limits are stated (``"3.2 MiB"``, ``"50.0 GiB"``)."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def samples_per_run(case: Case) -> int:
    """Output samples of one run of ``case``: round(t_end / dt_out) + 1."""
    sim = case.tree["simulation"]
    return int(round(sim["t_end"] / sim["dt_out"])) + 1


def stored_samples(n: int, output: OutputSpec | None = None) -> int:
    """Stored samples of a run of ``n`` output samples under the study's ``output`` block: all,
    none, or every ``every``-th with the first and the last (ceil((n - 1) / every) + 1)."""
    output = output or OutputSpec()
    if output.trajectories == "none":
        return 0
    return -(-(n - 1) // output.every) + 1 if n > 1 else n


def output_bytes(cases, models, *, output: OutputSpec | None = None) -> int:
    """Estimated size of the trajectories of ``cases`` x ``models`` on disk [bytes]
    (:data:`BYTES_PER_SAMPLE` per stored output sample, an upper estimate; ``output``: the
    study's ``output`` block, default every sample)."""
    return sum(stored_samples(samples_per_run(c), output) for c in cases) * len(models) * BYTES_PER_SAMPLE

