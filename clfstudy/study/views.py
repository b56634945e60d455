"""Views of a study for people: the resolved study as a mapping, and the inputs that vary across its cases."""
from __future__ import annotations

from typing import Any

from .cases import Study, canonical
from .failure import FAILURE
from .generators import expand_numbers, is_generator
from .messages import Context
from .yamlread import load_yaml

__all__ = ["resolved_study", "varying_inputs"]


def _expanded(ctx: Context, path: tuple, value: Any) -> Any:
    if is_generator(value):
        return expand_numbers(ctx, path, value)
    if isinstance(value, dict) and path[-1] == f"engine.{FAILURE}":
        return {k: expand_numbers(ctx, path + (k,), v) for k, v in value.items()}
    return value


def resolved_study(study: Study) -> dict:
    """The study as a mapping, overrides applied and number generators (``linspace``) written out.

    Parameters
    ----------
    study : Study
        A loaded study (its :attr:`Study.source_text`, the merged study, is read again).

    Returns
    -------
    dict
        The top-level study mapping; ``grid``, ``zip`` and ``sample.ranges`` hold the values the
        cases take.
    """
    ctx = Context(study.path or "<study>")
    data, _ = load_yaml(study.source_text, ctx.source)
    data = dict(data or {})
    for section in ("grid", "zip"):
        if isinstance(data.get(section), dict):
            data[section] = {k: _expanded(ctx, (section, k), v) for k, v in data[section].items()}
    sample = data.get("sample")
    if isinstance(sample, dict) and isinstance(sample.get("ranges"), dict):
        sample["ranges"] = {k: _expanded(ctx, ("sample", "ranges", k), v) for k, v in sample["ranges"].items()}
    return data


def varying_inputs(study: Study) -> list[str]:
    """The input columns whose value differs between the cases of ``study``, in column order."""
    if len(study.cases) < 2:
        return []
    first = study.cases[0].inputs
    keys = list(first) + [k for c in study.cases for k in c.inputs if k not in first]
    out = []
    for key in dict.fromkeys(keys):
        values = {canonical(c.inputs.get(key)) for c in study.cases}
        if len(values) > 1:
            out.append(key)
    return out
