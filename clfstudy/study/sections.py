"""The top-level sections of a study file: the table of its keys, and the checks of name, models, adequacy."""
from __future__ import annotations

import datetime as _dt
import numbers
import re
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from clfstudy.adequacy import ALL_CHANNELS, DEFAULT_CHANNELS, DEFAULT_TOLERANCES
from clfstudy.trajectory import MODELS

from .axes import SAMPLE_KEYS, SEEDS_KEYS, check_list
from .limits import MAX_NAME_LENGTH, NAME_PATTERN
from .messages import Context, describe, real
from .output_block import OUTPUT_KEYS
from .refine_block import REFINE_KEYS
from .search_block import SEARCH_KEYS
from .sensitivity_block import SENSITIVITY_KEYS

__all__ = ["Section", "SECTIONS", "TOP_LEVEL_KEYS", "ADEQUACY_KEYS", "CHANNELS", "check_name",
           "check_models", "check_adequacy", "top_level_message"]

CHANNELS = ALL_CHANNELS
"""The channels that may enter the verdict (:data:`clfstudy.adequacy.ALL_CHANNELS`)."""
ADEQUACY_KEYS = ("enabled", "tolerances", "channels", "margins")


@dataclass(frozen=True)
class Section:
    """One top-level key of a study file: a row of :data:`SECTIONS`.

    Attributes
    ----------
    key : str
        The key as the study file writes it.
    keys : tuple of str
        The keys a mapping section accepts (empty: not a mapping of fixed keys).
    required : bool
        Whether every study file has it.
    doc : str
        One line: what it says.
    """

    key: str
    doc: str
    keys: tuple = ()
    required: bool = False


SECTIONS: tuple[Section, ...] = (
    Section("name", "names results/<name>/; letters, digits, '_' and '-'", required=True),
    Section("description", "free text of at most 10000 characters, shown in the report"),
    Section("base", "a partial case tree over the nominal case"),
    Section("grid", "cartesian product: dotted path -> list of values"),
    Section("zip", "equal-length lists varied together (one axis)"),
    Section("sample", "n points drawn over ranges of numeric leaves", keys=SAMPLE_KEYS),
    Section("seeds", "an axis over the turbulence seed, the fastest", keys=SEEDS_KEYS),
    Section("models", "the models run per case"),
    Section("simulation", "the simulation group for every case"),
    Section("adequacy", "tolerances, verdict channels, whether the metrics run", keys=ADEQUACY_KEYS),
    Section("refine", "boundary refinement after the grid", keys=REFINE_KEYS),
    Section("sensitivity", "sensitivity indices of a sobol or morris sample", keys=SENSITIVITY_KEYS),
    Section("search", "the worst case in a box of inputs, by differential evolution", keys=SEARCH_KEYS),
    Section("output", "which trajectory samples are stored (all, none, every K-th)", keys=OUTPUT_KEYS),
)
"""The table of top-level sections, in the order of the study-file reference; the unknown-key
check, the JSON Schema (:mod:`clfstudy.studyschema`) and the reference page read it."""
TOP_LEVEL_KEYS = tuple(s.key for s in SECTIONS)


def check_name(ctx: Context, data: Mapping) -> str:
    """The study's ``name``: text that can name a directory (refused with the fix otherwise)."""
    if "name" not in data:
        ctx.fail((), "missing required key 'name'; add e.g. name: my_study (it names results/<name>/)")
    name = data["name"]
    if isinstance(name, (numbers.Real, _dt.date)) and not isinstance(name, bool):
        text = str(name)
        quoted = text if NAME_PATTERN.fullmatch(text) else re.sub(r"[^A-Za-z0-9_-]+", "_", text)
        ctx.fail(("name",), f"expected text, got {describe(name)} (YAML reads an unquoted {text} as a "
                            f"{'date' if isinstance(name, _dt.date) else 'number'}); quote it: "
                            f"name: \"{quoted}\"")
    if isinstance(name, str) and len(name) > MAX_NAME_LENGTH:
        ctx.fail(("name",), f"the name has {len(name)} characters, more than {MAX_NAME_LENGTH} (it names "
                            f"the results directory); write a shorter name")
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        safe = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") if isinstance(name, str) else ""
        shown = repr(name) if isinstance(name, str) else describe(name)
        ctx.fail(("name",), f"unsafe name {shown}: only letters, digits, '_' and '-' are allowed "
                            f"(it names the results directory); write e.g. name: {safe or 'my_study'}")
    return name


def check_models(ctx: Context, value: Any) -> tuple[str, ...]:
    """The ``models`` list, in registry order (:data:`clfstudy.trajectory.MODELS`); None: all."""
    if value is None:
        return tuple(MODELS)
    items = check_list(ctx, ("models",), value, "models")
    seen = set()
    for i, item in enumerate(items):
        if item not in MODELS:
            if isinstance(item, str):
                ctx.unknown(("models", i), item, MODELS, what="model")
            ctx.fail(("models", i), f"expected a model name ({', '.join(MODELS)}), got {describe(item)}")
        if item in seen:
            ctx.fail(("models", i), f"model {item!r} is listed twice; list each model once")
        seen.add(item)
    return tuple(m for m in MODELS if m in seen)


def check_adequacy(ctx: Context, value: Any) -> tuple[dict, tuple[str, ...], bool]:
    """The ``adequacy`` section: (tolerances over the defaults, verdict channels, enabled)."""
    tolerances = dict(DEFAULT_TOLERANCES)
    if value is None:
        return tolerances, DEFAULT_CHANNELS, True
    ypath = ("adequacy",)
    if not isinstance(value, Mapping):
        ctx.fail(ypath, f"expected a mapping with {', '.join(ADEQUACY_KEYS)}, got {describe(value)}; "
                        f"write e.g. adequacy: {{tolerances: {{theta_deg: 1.5}}}}")
    for key in value:
        if key not in ADEQUACY_KEYS:
            ctx.unknown(ypath + (key,), key, ADEQUACY_KEYS)
    enabled = value.get("enabled", True)
    if not isinstance(enabled, (bool, np.bool_)):
        ctx.fail(ypath + ("enabled",), f"expected true or false, got {describe(enabled)}; write "
                                       f"adequacy: {{enabled: false}} to run the models without the "
                                       f"adequacy metrics")
    enabled = bool(enabled)
    given = value.get("tolerances")
    if given is not None:
        if not isinstance(given, Mapping):
            ctx.fail(ypath + ("tolerances",), f"expected a mapping of tolerance -> number, got {describe(given)}; "
                                              f"write e.g. {{theta_deg: 1.5}}")
        for key, tol in given.items():
            tpath = ypath + ("tolerances", key)
            if key not in DEFAULT_TOLERANCES:
                ctx.unknown(tpath, key, tuple(DEFAULT_TOLERANCES))
            x = real(ctx, tpath, tol, expected="a positive number", example=repr(DEFAULT_TOLERANCES[key]))
            if x <= 0:
                ctx.fail(tpath, f"got {describe(tol)}; expected a positive number, e.g. {DEFAULT_TOLERANCES[key]!r}")
            tolerances[key] = x
    channels = value.get("channels")
    if channels is None:
        return tolerances, DEFAULT_CHANNELS, enabled
    cpath = ypath + ("channels",)
    items = check_list(ctx, cpath, channels, "adequacy.channels")
    for i, item in enumerate(items):
        if item not in CHANNELS:
            if isinstance(item, str):
                ctx.unknown(cpath + (i,), item, CHANNELS, what="channel")
            ctx.fail(cpath + (i,), f"expected a channel name ({', '.join(CHANNELS)}), got {describe(item)}")
        if item in items[:i]:
            ctx.fail(cpath + (i,), f"channel {item!r} is listed twice; list each channel once")
    return tolerances, tuple(items), enabled


def check_margins(ctx: Context, value: Any) -> bool:
    """``adequacy.margins``: whether the runs' loop margins are computed (default true; the
    closed-loop eigenvalues are computed either way).  ``value`` is the ``adequacy`` section."""
    if not isinstance(value, Mapping):
        return True  # no section, or one that check_adequacy reports
    margins = value.get("margins", True)
    if not isinstance(margins, (bool, np.bool_)):
        ctx.fail(("adequacy", "margins"), f"expected true or false, got {describe(margins)}; write "
                                          f"adequacy: {{margins: false}} to leave the loop margins of "
                                          f"the linear analysis out (null columns)")
    return bool(margins)


def top_level_message(data: Any) -> str:
    """The message for a study that is not a mapping."""
    return (f"the study must be a mapping with keys such as name, base, grid; got {describe(data)}; "
            f"start the file with e.g. 'name: my_study'")
