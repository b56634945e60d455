"""The entry points: a study file, YAML text or mapping -> a validated, expanded :class:`Study`."""
from __future__ import annotations

import math
from typing import Any, Mapping

import yaml

from clfstudy.aircraft import NOMINAL_CASE, merge_case

from .axes import Axis, count_cases, grid_axes, sample_axis, seeds_axis, zip_axis
from .caselist import CaseList, samples_along_axes
from .cases import Study, format_bytes, short_hash
from . import limits
from .casetree import CASE_SCHEMA, check_case_tree, check_group, check_tree, floatify, plain
from .limits import BYTES_PER_SAMPLE
from .messages import Context, StudyError, describe, fmt_path
from .refine_block import check_refine
from .sections import TOP_LEVEL_KEYS, check_adequacy, check_models, check_name, top_level_message
from .sensitivity_block import check_sensitivity
from .yamlread import deep_merge, load_yaml, read_study_file

__all__ = ["study_from_mapping", "check_case", "parse_study", "load_study", "build"]


def study_from_mapping(data: dict, *, source: str = "<mapping>", source_text: str = "") -> Study:
    """Validate and expand a study given as a mapping (the parsed YAML).

    Parameters
    ----------
    data : mapping
        The top-level study mapping (keys ``name``, ``description``, ``base``,
        ``grid``, ``zip``, ``sample``, ``models``, ``simulation``, ``adequacy``).
    source : str, optional
        Prefix of error messages (a file name).
    source_text : str, optional
        Text stored as :attr:`Study.source_text`; when empty, ``data`` dumped
        as YAML.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        On the first problem found; nothing is returned unless every case is valid.
    """
    return build(data, Context(source), source_text=source_text, path=None)


def check_case(case: Mapping[str, Any] | None, *, source: str = "case") -> dict:
    """Validate a partial case tree with the rules of the study file; return the full tree.

    Parameters
    ----------
    case : mapping or None
        ``{group: {key: value}}`` over the nominal case (the ``base`` of a study file),
        e.g. ``{"aircraft": {"CY_dm": 0.3}}``; None is the nominal case.
    source : str, optional
        Prefix of error messages.

    Returns
    -------
    dict
        The full case tree (nominal merged with ``case``), numbers as float.

    Raises
    ------
    StudyError
        With the same message as the study file would get, e.g. ``case: aircraft.CY_dmm:
        unknown key 'CY_dmm'; did you mean 'CY_dm'? ...``.
    """
    ctx = Context(source)
    given = check_tree(ctx, (), {} if case is None else case)
    tree = floatify(merge_case(given))
    origins = {f"{g}.{k}": (g, k) for g, sub in given.items() for k in sub}
    check_case_tree(ctx, 0, tree, origins)
    return tree


def parse_study(text: str, *, source: str = "<string>") -> Study:
    """Validate and expand a study given as YAML text (safe loader only).

    Parameters
    ----------
    text : str
        The YAML document.
    source : str, optional
        Prefix of error messages (a file name).

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        On YAML syntax errors (with their line) and on any invalid input.
    """
    data, lines = load_yaml(text, source)
    return build(data, Context(source, lines), source_text=text, path=None)


def load_study(path, *, overrides: dict | None = None) -> Study:
    """Read, validate and expand a study file.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML study file.
    overrides : mapping, optional
        Merged over the file's top-level mapping before validation: a mapping
        merges key by key (recursively), anything else replaces, e.g.
        ``{"simulation": {"t_end": 10.0}}`` or ``{"name": "robust_short"}``.
        Errors in overridden entries say ``(from overrides)``.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        When the file is missing or unreadable, is not UTF-8 YAML, or the study is invalid.
    """
    source = str(path)
    text = read_study_file(path, source)
    data, lines = load_yaml(text, source)
    overridden: set = set()
    if overrides:
        if not isinstance(data, Mapping):
            Context(source).fail((), top_level_message(data))
        if not isinstance(overrides, Mapping):
            raise StudyError(f"{source}: overrides must be a mapping, got {describe(overrides)}")
        data = deep_merge(data, overrides, (), overridden)
        # the stored study must be the one that ran: the file text, then what overrode it
        text = text.rstrip("\n") + "\n# overrides applied by the caller:\n# " + \
            yaml.safe_dump(overrides, default_flow_style=True, sort_keys=False).strip() + "\n"
    return build(data, Context(source, lines, overridden), source_text=text, path=source)


# ---------------------------------------------------------------- building
def build(data: Any, ctx: Context, *, source_text: str, path: str | None) -> Study:
    """Validate a parsed study mapping and expand it to its cases (the work of every entry point)."""
    if not isinstance(data, Mapping):
        ctx.fail((), top_level_message(data))
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            if key in NOMINAL_CASE:  # a case group at the top level: it belongs under base
                ctx.fail((key,), f"{key!r} is a case group, not a study key; put it under base "
                                 f"(base: {{{key}: {{...}}}}) or vary it in grid (grid: {{{key}.<key>: "
                                 f"[...]}}). Study keys: {', '.join(TOP_LEVEL_KEYS)}")
            ctx.unknown((key,), key, TOP_LEVEL_KEYS)
    name = check_name(ctx, data)
    description = data.get("description")
    if description is None:
        description = ""
    if not isinstance(description, str):
        ctx.fail(("description",), f"expected text, got {describe(description)}; write e.g. "
                                   f"description: \"mass robustness\"")
    models = check_models(ctx, data.get("models"))
    tolerances, channels, adequacy = check_adequacy(ctx, data.get("adequacy"))

    base = check_tree(ctx, ("base",), data.get("base") or {})
    base_tree = merge_case(base)
    origins = {f"{g}.{k}": ("base", g, k) for g, sub in base.items() for k in sub}
    simulation = data.get("simulation")
    if simulation is not None:
        sim = check_group(ctx, ("simulation",), "simulation", simulation)
        base_tree = merge_case({"simulation": sim}, base=base_tree)
        origins.update({f"simulation.{k}": ("simulation", k) for k in sim})

    count_cases(ctx, data)  # before any value of an axis is validated or expanded
    claimed: list = []
    axes: list[Axis] = []
    shown: dict = {}
    for section in (grid_axes(ctx, data.get("grid"), claimed), zip_axis(ctx, data.get("zip"), claimed),
                    sample_axis(ctx, data.get("sample"), claimed), seeds_axis(ctx, data.get("seeds"), claimed)):
        axes.extend(section[0])
        shown.update(section[1])

    refine_spec = sensitivity_spec = None
    if data.get("refine") is not None:
        refine_spec = check_refine(ctx, data["refine"], grid=data.get("grid"), shown=shown,
                                   models=models, pairs=adequacy)
    if data.get("sensitivity") is not None:
        sensitivity_spec = check_sensitivity(ctx, data["sensitivity"], sample=data.get("sample"),
                                             others=bool(data.get("grid") or data.get("zip")),
                                             models=models, pairs=adequacy)
    n_cases = math.prod(len(axis.values) for axis in axes)
    if n_cases > limits.MAX_CASES:
        ctx.fail((), f"the study expands to {n_cases} cases, more than {limits.MAX_CASES}; "
                     f"reduce the axes or sample.n")
    # the output budget from the axes alone: refused before any case is built
    size = samples_along_axes(base_tree, axes) * len(models) * BYTES_PER_SAMPLE
    if size > limits.MAX_OUTPUT_BYTES:
        ctx.fail((), f"the study would write about {format_bytes(size)} of trajectories "
                     f"({n_cases} cases x {len(models)} models x their output samples x "
                     f"{BYTES_PER_SAMPLE} bytes), more than the {format_bytes(limits.MAX_OUTPUT_BYTES)} limit; "
                     f"use fewer cases or a larger simulation.dt_out")
    case_ids = _validate_cases(ctx, base_tree, origins, axes)
    case_list = CaseList(base_tree, axes, case_ids, refine=refine_spec is not None)
    identity = {"case_ids": list(case_ids), "models": list(models),
                "tolerances": tolerances, "channels": list(channels), "adequacy": adequacy}
    if refine_spec is not None:  # (absent otherwise: the hashes of other studies are unchanged)
        identity["refine"] = refine_spec.as_dict()
    if sensitivity_spec is not None:
        identity["sensitivity"] = sensitivity_spec.as_dict()
    study_hash = short_hash(identity)
    if not source_text:
        source_text = yaml.safe_dump(plain(data), sort_keys=False)
    return Study(name=name, description=description, source_text=source_text, path=path,
                 cases=case_list, axes=shown, models=models, tolerances=tolerances,
                 channels=channels, study_hash=study_hash, adequacy=adequacy,
                 refine=refine_spec,
                 sensitivity=sensitivity_spec)


def _validate_cases(ctx: Context, base_tree: dict, origins: dict, axes: list) -> tuple:
    """Check every case of the product of ``axes`` in one pass and return their ids.

    Each case tree is built, checked and hashed, then dropped: the pass holds the ids
    alone (and a set of them, to refuse two cases with the same tree), about 200 bytes per
    case, whatever the size of a tree.
    """
    builder = CaseList(base_tree, axes, ("",) * math.prod(len(a.values) for a in axes))
    case_ids: list[str] = []
    seen: set[str] = set()
    for index, assignments in enumerate(builder.all_assignments()):
        tree, case_origins = builder.resolve(assignments, origins)
        check_case_tree(ctx, index, tree, case_origins)
        case_id = short_hash({"tree": tree})  # the case alone: the same id in every code version
        if case_id in seen:  # the same tree (the id is the hash of its canonical text)
            first = case_ids.index(case_id)
            ctx.fail((), f"cases {first} and {index} resolve to the same case tree "
                         f"({_differences(builder.assignments(first), assignments)}); "
                         f"remove the values that repeat the other case")
        seen.add(case_id)
        case_ids.append(case_id)
    return tuple(case_ids)


def _differences(first: list, second: list) -> str:
    pairs = [f"{fmt_path(a[2])} vs {fmt_path(b[2])}" for a, b in zip(first, second) if a[2] != b[2]]
    return "; ".join(pairs) if pairs else "same values"
