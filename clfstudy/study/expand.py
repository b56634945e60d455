"""The entry points: a study file, YAML text or mapping -> a validated, expanded :class:`Study`."""
from __future__ import annotations

import math
from typing import Any, Mapping

from clfstudy.sim.aircraft import NOMINAL_CASE, merge_case
from clfstudy.trajectory import MODELS

from .axes import Axis, count_cases, grid_axes, sample_axis, seeds_axis, zip_axis
from .caselist import CaseList, samples_along_axes
from .cases import Study, format_bytes, make_case, short_hash
from . import limits
from .casetree import check_case_tree, check_group, check_tree, floatify, plain
from .limits import BYTES_PER_SAMPLE
from .messages import Context, StudyError, describe, fmt_path
from .output_block import OutputSpec, check_output
from .refine_block import check_refine
from .sections import (TOP_LEVEL_KEYS, check_adequacy, check_margins, check_models, check_name,
                       top_level_message)
from .search_block import SEARCH_ROUND, check_search
from .sensitivity_block import check_sensitivity
from .failure import FAILURE_LEAVES, has_failure, resolve_failure
from .notices import Notices
from .overrides import PYTHON, apply_overrides, merged_text
from .overrides import as_overrides
from .yamlread import dump_yaml, load_yaml, read_study_file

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
    ctx.raise_problems()
    tree = floatify(merge_case(given))
    tree["engine"] = resolve_failure(tree["engine"])
    origins = {f"{g}.{k}": (g, *k.split(".")) for g, sub in given.items() for k in sub}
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


def load_study(path, *, overrides=None, overrides_from: str = PYTHON) -> Study:
    """Read, validate and expand a study file.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML study file.
    overrides : mapping or sequence of str, optional
        Settings applied to the file's study before it is checked, by the rules of
        :mod:`clfstudy.study.overrides` (those of ``clfstudy run STUDY PATH=VALUE``): a mapping of
        dotted path -> value (``{"aircraft.CY_dm": 0.5}``, ``{"engine.thrust": [44748, 45652]}``,
        ``{"simulation": {"t_end": 10.0}}``, ``{"models": ["full"]}``), or ``"PATH=VALUE"`` texts
        (VALUE read as YAML).  A number, word or mapping sets the input for every case and
        removes the axes over it; a list makes or replaces its grid axis.  The study's
        :attr:`Study.source_text` is then the merged study (what ``study.yaml`` stores).
    overrides_from : str, optional
        How messages name the origin of the overrides (``"overrides"``; the CLI says
        ``"the command line"``).

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        When the file is missing or unreadable, is not UTF-8 YAML, or the study is invalid (every
        problem found, in file order; a problem of an override names it).
    """
    source = str(path)
    text = read_study_file(path, source)
    data, lines = load_yaml(text, source)
    labels: dict = {}
    if overrides:
        items = as_overrides(overrides, origin=overrides_from)
        if not isinstance(data, Mapping):
            Context(source).fail((), top_level_message(data))
        data, labels = apply_overrides(data, items)
        text = merged_text(data, source, items)  # the stored study is the one that ran
    return build(data, Context(source, lines, labels), source_text=text, path=source)


# ---------------------------------------------------------------- building
def build(data: Any, ctx: Context, *, source_text: str, path: str | None) -> Study:
    """Validate a parsed study mapping and expand it to its cases (the work of every entry point).

    Every problem of the mapping is collected and raised at once, in file order (one
    :class:`StudyError`); the checks of the expanded cases follow when there is none.
    """
    if not isinstance(data, Mapping):
        ctx.fail((), top_level_message(data))
    try:
        parts = _check_sections(data, ctx)
    except StudyError as exc:  # a check that stops the others: kept with those found before it
        ctx.keep(exc)
    ctx.raise_problems()
    (name, description, models, tolerances, channels, adequacy, output, base_tree, origins, axes,
     shown, refine_spec, sensitivity_spec, search_spec, failure) = parts
    margins = check_margins(ctx, data.get("adequacy"))
    n_cases = search_spec.budget if search_spec is not None else math.prod(len(axis.values) for axis in axes)
    if n_cases > limits.MAX_CASES:
        ctx.fail((), f"the study expands to {n_cases} cases, more than {limits.MAX_CASES}; "
                     f"reduce the axes or sample.n")
    # the output budget from the axes alone (what the study's output stores): refused before any
    # case is built
    size = samples_along_axes(base_tree, axes, output=output) * len(models) * BYTES_PER_SAMPLE \
        * (search_spec.budget if search_spec is not None else 1)
    if size > limits.MAX_OUTPUT_BYTES:
        ctx.fail((), f"the study would write about {format_bytes(size)} of trajectories "
                     f"({n_cases} cases x {len(models)} models x their output samples x "
                     f"{BYTES_PER_SAMPLE} bytes), more than the {format_bytes(limits.MAX_OUTPUT_BYTES)} limit; "
                     f"use fewer cases or a larger simulation.dt_out")
    notes = Notices(ctx)
    if search_spec is not None:  # the search's first round: the evolution's initial population
        case_list, shown = _search_cases(ctx, base_tree, origins, search_spec, notes)
        case_ids = tuple(c.case_id for c in case_list)
    else:
        case_ids = _validate_cases(ctx, base_tree, origins, axes, notes)
        case_list = CaseList(base_tree, axes, case_ids, refine=refine_spec is not None, failure=failure)
    identity = {"case_ids": list(case_ids), "models": list(models),
                "tolerances": tolerances, "channels": list(channels), "adequacy": adequacy}
    if not margins:  # (absent otherwise: the hashes of other studies are unchanged)
        identity["margins"] = False
    if refine_spec is not None:  # (absent otherwise: the hashes of other studies are unchanged)
        identity["refine"] = refine_spec.as_dict()
    if sensitivity_spec is not None:
        identity["sensitivity"] = sensitivity_spec.as_dict()
    if search_spec is not None:
        identity["search"] = search_spec.as_dict()
    study_hash = short_hash(identity)
    if not source_text:
        source_text = dump_yaml(plain(data))
    return Study(name=name, description=description, source_text=source_text, path=path,
                 cases=case_list, axes=shown, models=models, tolerances=tolerances,
                 channels=channels, study_hash=study_hash, adequacy=adequacy, margins=margins,
                 refine=refine_spec, search=search_spec,
                 sensitivity=sensitivity_spec, warnings=notes.warnings(data), output=output)


def _check_sections(data: Mapping, ctx: Context) -> tuple:
    """The checks of every section of a study mapping, each problem kept and the next check run."""
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            ctx.check(_unknown_section, ctx, key)
    name = ctx.check(check_name, ctx, data, default="")
    description = data.get("description")
    if description is None:
        description = ""
    if not isinstance(description, str):
        ctx.check(ctx.fail, ("description",), f"expected text, got {describe(description)}; write e.g. "
                                              f"description: \"mass robustness\"")
    elif len(description) > limits.MAX_DESCRIPTION_LENGTH:
        ctx.check(ctx.fail, ("description",), f"the description has {len(description)} characters, more "
                                              f"than {limits.MAX_DESCRIPTION_LENGTH} (it is stored in the "
                                              f"manifest and shown in the report); shorten it")
    models = ctx.check(check_models, ctx, data.get("models"), default=tuple(MODELS))
    tolerances, channels, adequacy = ctx.check(check_adequacy, ctx, data.get("adequacy"),
                                               default=({}, (), True))
    output = ctx.check(check_output, ctx, data.get("output"), default=OutputSpec())  # not hashed

    base = ctx.check(check_tree, ctx, ("base",), data.get("base") or {}, default={})
    base_tree = merge_case(base)
    origins = {f"{g}.{k}": ("base", g, *k.split(".")) for g, sub in base.items() for k in sub}
    simulation = data.get("simulation")
    if simulation is not None:
        sim = ctx.check(check_group, ctx, ("simulation",), "simulation", simulation, default={})
        base_tree = merge_case({"simulation": sim}, base=base_tree)
        origins.update({f"simulation.{k}": ("simulation", k) for k in sim})

    count_cases(ctx, data)  # before any value of an axis is validated or expanded
    claimed: list = []
    axes: list[Axis] = []
    shown: dict = {}
    for section, check in (("grid", grid_axes), ("zip", zip_axis), ("sample", sample_axis),
                           ("seeds", seeds_axis)):
        found = ctx.check(check, ctx, data.get(section), claimed, default=([], {}))
        axes.extend(found[0])
        shown.update(found[1])
    failure = has_failure(base_tree["engine"]) or any(t[1] in FAILURE_LEAVES for t, _ in claimed
                                                      if t[0] == "engine")
    ctx.check(_failure_beside_schedule, ctx, base_tree, origins, claimed)

    refine_spec = sensitivity_spec = search_spec = None
    if data.get("search") is not None:
        search_spec = ctx.check(check_search, ctx, data["search"], data=data, models=models, pairs=adequacy)
    if data.get("refine") is not None:
        refine_spec = ctx.check(check_refine, ctx, data["refine"], grid=data.get("grid"), shown=shown,
                                models=models, pairs=adequacy)
        if failure and refine_spec is not None and "engine.thrust" in refine_spec.axes:
            ctx.check(ctx.fail, ("refine", "axes"), "cannot refine along engine.thrust in a study with "
                                                    "engine.failure (each case's thrust is inside its "
                                                    "schedule); refine along another axis")
    if data.get("sensitivity") is not None:
        sensitivity_spec = ctx.check(check_sensitivity, ctx, data["sensitivity"], sample=data.get("sample"),
                                     others=bool(data.get("grid") or data.get("zip")),
                                     models=models, pairs=adequacy)
    return (name, description, models, tolerances, channels, adequacy, output, base_tree, origins,
            axes, shown, refine_spec, sensitivity_spec, search_spec, failure)


def _unknown_section(ctx: Context, key: Any) -> None:
    if key in NOMINAL_CASE:  # a case group at the top level: it belongs under base
        ctx.fail((key,), f"{key!r} is a case group, not a study key; put it under base "
                         f"(base: {{{key}: {{...}}}}) or vary it in grid (grid: {{{key}.<key>: "
                         f"[...]}}). Study keys: {', '.join(TOP_LEVEL_KEYS)}")
    ctx.unknown((key,), key, TOP_LEVEL_KEYS)


def _failure_beside_schedule(ctx: Context, base_tree: dict, origins: dict, claimed: list) -> None:
    """Refuse ``engine.failure`` beside an explicit ``engine.schedule`` (in ``base`` or on an axis)."""
    failures = [where for t, where in claimed if t[0] == "engine" and t[1] in FAILURE_LEAVES]
    schedules = [where for t, where in claimed if t == ("engine", "schedule")]
    if has_failure(base_tree["engine"]):
        failures.append(origins.get("engine.failure.t", ("base", "engine", "failure"))[:3])
    if "schedule" in base_tree["engine"]:
        schedules.append(origins.get("engine.schedule", ("base", "engine", "schedule")))
    if failures and schedules:
        ctx.fail(failures[0], f"engine.failure makes the thrust schedule of every case, so it cannot go "
                              f"beside engine.schedule ({fmt_path(schedules[0])}); remove one of them")


def _validate_cases(ctx: Context, base_tree: dict, origins: dict, axes: list, notes: Notices) -> tuple:
    """Check every case of the product of ``axes`` in one pass (``notes`` collects the inputs
    that do nothing) and return their ids.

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
        notes.case(tree, case_origins)
        case_id = short_hash({"tree": tree})  # the case alone: the same id in every code version
        if case_id in seen:  # the same tree (the id is the hash of its canonical text)
            first = case_ids.index(case_id)
            ctx.fail((), f"cases {first} and {index} resolve to the same case tree "
                         f"({_differences(builder.assignments(first), assignments)}); "
                         f"remove the values that repeat the other case")
        seen.add(case_id)
        case_ids.append(case_id)
    return tuple(case_ids)


def search_tree(base_tree: dict, names: tuple, point: Any) -> dict:
    """``base_tree`` with each searched input (a dotted leaf path of ``names``) set to its
    coordinate of ``point`` (the group's sub-groups are flat: ``controller.aircraft.mass`` is
    ``tree["controller"]["aircraft.mass"]``)."""
    tree = {g: dict(sub) for g, sub in base_tree.items()}
    for name, x in zip(names, point):
        group, key = name.split(".", 1)
        tree[group][key] = float(x)
    return tree


def _search_cases(ctx: Context, base_tree: dict, origins: dict, spec: Any, notes: Notices) -> tuple:
    """The cases of the search's first round (each checked like a grid case) and the values
    shown as the study's axes."""
    from .search_design import replay

    points = replay(spec.bounds, {}, maximize=spec.maximize, limits=spec.limits, budget=spec.budget,
                    seed=spec.seed).rounds[0]
    case_origins = {**origins, **{name: ("search", "over", name) for name in spec.names}}
    cases = []
    for index, point in enumerate(points):
        tree = floatify(search_tree(base_tree, spec.names, point))
        check_case_tree(ctx, index, tree, case_origins)
        if not index:
            notes.case(tree, case_origins)
        cases.append(make_case(tree, index, extra={SEARCH_ROUND: 1}))
    shown = {name: [float(p[j]) for p in points] for j, name in enumerate(spec.names)}
    return tuple(cases), shown


def _differences(first: list, second: list) -> str:
    pairs = [f"{fmt_path(a[2])} vs {fmt_path(b[2])}" for a, b in zip(first, second) if a[2] != b[2]]
    return "; ".join(pairs) if pairs else "same values"
