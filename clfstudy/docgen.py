"""The generated parts of ``docs/``: the study-file reference and the results schema.

The tables are built from the code's own tables (the table of inputs, the table of outputs
:mod:`clfstudy.store.schema`), between the markers
``<!-- generated: NAME -->`` and ``<!-- end generated -->`` of a page; the tests check
that the pages are current.  ``python -m clfstudy.docgen`` rewrites them.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any, Callable

__all__ = ["BLOCKS", "study_keys_table", "case_tree_table", "columns_table", "trajectory_table",
           "runs_table", "pairs_table", "boundary_table", "sensitivity_table", "render", "update"]

DOCS = Path(__file__).resolve().parents[1] / "docs"

def _row(*cells: Any) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float) and v == int(v) and abs(v) < 1e7:
        return f"`{int(v)}`" if abs(v) >= 1 or v == 0 else f"`{v!r}`"
    return f"`{v}`"


def _targets() -> list[str]:
    from .run.refine import TARGETS

    return list(TARGETS)


def refine_targets_table() -> str:
    """The refine targets of :data:`clfstudy.run.refine.TARGETS`."""
    from .run.refine import TARGETS

    lines = [_row("target", "models needed", "yes means"), _row("---", "---", "---")]
    for name, target in TARGETS.items():
        lines.append(_row(f"`{name}`", ", ".join(target.models), target.description))
    return "\n".join(lines)


def study_keys_table() -> str:
    """The top-level keys of a study file."""
    from . import study

    what = {
        "name": ("required", "names `results/<name>/`; letters, digits, `_` and `-`"),
        "description": ("empty", "free text of at most 10000 characters, shown in the report"),
        "base": ("nominal case", "a partial case tree (the groups below) over the nominal case; "
                                 "`engine: {failure: {t, fraction}}` for one thrust failure"),
        "grid": ("none", "dotted path (or a whole group) -> non-empty list of values (numbers also "
                         "as `{linspace: [start, stop, num]}`); the cartesian product, the first axis "
                         "slowest; `engine.failure: {t: [...], fraction: [...]}` a grid of thrust failures"),
        "zip": ("none", "dotted paths -> equal-length lists (or `linspace`), varied together (one axis)"),
        "sample": ("none", f"`method` ({', '.join(study.SAMPLE_METHODS)}), `n` (1..{study.MAX_CASES}), "
                           f"`seed` (>= 0), `ranges` (dotted path of a number -> `[low, high]` "
                           f"(uniform), `{{normal: [mean, sd]}}`, `{{truncnormal: [mean, sd, low, high]}}` or "
                           f"`{{lognormal: [mu, sigma]}}`); see Sampling"),
        "seeds": ("none", "`n` (>= 1) or `{n, first}` (first >= 0, default 1): an axis over "
                          "`atmosphere.turbulence.seed` with the seeds first .. first + n - 1, the "
                          "fastest axis (Monte Carlo over turbulence)"),
        "models": ("both", "non-empty list of `simplified`, `full`; a pair per case with both"),
        "simulation": ("nominal", "the simulation group for every case (under the axes)"),
        "adequacy": ("defaults", "`tolerances` (positive numbers), `channels` of the verdict "
                                 "(default theta, pitch, alpha, q, v), `enabled` (default true; "
                                 "false: no metrics, no pairs) and `margins` (default true; false: "
                                 "the runs' loop margins are null, the closed-loop eigenvalues are "
                                 "computed either way); see the adequacy and linear-analysis pages"),
        "refine": ("none", "`target` (a name or a list: " + ", ".join(f"`{t}`" for t in _targets())
                           + "), `axes` (numeric grid axes), `tolerance` (axis -> bracket width > 0, "
                             "the axis's unit), `max_cases` (> 0); see Boundary refinement"),
        "sensitivity": ("none", "`outputs` (run figures with the model as suffix, e.g. "
                                "`track_error_full`, `zero_dynamics_max_simplified`, numeric pair "
                                "columns); needs `sample.method` sobol or morris; see Sensitivity"),
        "search": ("none", "`over` (dotted path of a number -> [low, high]: the box), `maximize` or "
                           "`minimize` (a numeric column of pairs.parquet), `subject_to` (column -> "
                           "`{min, max}`), `budget` (cases, >= 10), `seed` (>= 0, default 0); alone with "
                           "`base` (no grid, zip, sample, seeds, refine, sensitivity); see Search"),
        "output": ("all samples", "`trajectories` (`all` or `none`: runs, pairs and the report only, the "
                                  "samples computed again when read) and `every` (>= 1, with `all`: every "
                                  "K-th sample, the first and last kept); see What is stored"),
    }
    lines = [_row("key", "default", "what"), _row("---", "---", "---")]
    for key in study.TOP_LEVEL_KEYS:
        default, text = what.get(key, ("", "see the issue that added it"))
        lines.append(_row(f"`{key}`", default, text))
    return "\n".join(lines)


def case_tree_table() -> str:
    """Every leaf of the case tree (a row of :data:`clfstudy.leaves.ROWS`): unit, default,
    allowed values, meaning, columns in the results."""
    from . import study
    from .inputs import MODE_SUFFIX, leaves
    from .leaves import ABSENT

    lines = [_row("key", "unit", "default", "allowed", "meaning", "results column(s)"),
             _row("---", "---", "---", "---", "---", "---")]
    for path, leaf in leaves(study.LEAVES):
        name = ".".join(path)
        rule = getattr(leaf, "rule", "")
        if rule == "schedule":
            allowed = "non-empty list of `[t s, P N]`, t from 0 strictly increasing, P > 0"
        else:
            allowed = study.RULES.get(rule, (None, rule))[1]
        words = getattr(leaf, "words", ())
        if words:
            allowed += " or " + " or ".join(f"`{w}` ({meaning})" for w, meaning in words.items())
        if getattr(leaf, "choices", ()):
            allowed = "one of " + ", ".join(f"`{w}`" for w in leaf.choices)
        columns = f"`{name}`" + (f", `{name}{MODE_SUFFIX}`" if words else "")
        unit = getattr(leaf, "unit", "") or ("s, N" if rule == "schedule" else "-")
        default = None if leaf.default is ABSENT else leaf.default
        shown = _value(default) if default is not None else leaf.default_text
        lines.append(_row(f"`{name}`", unit, shown, allowed, leaf.doc, columns))
        if name == "engine.schedule":  # the failure beside the schedule it makes
            for key, (unit, doc) in study.FAILURE_DOCS.items():
                lines.append(_row(f"`engine.failure.{key}`", unit or "-", "", doc,
                                  "with the other key, a thrust failure: the schedule [[0, P], [t, "
                                  "fraction P]] (instead of engine.schedule)",
                                  f"`engine.schedule`, and `engine.failure.{key}` in a study with one"))
    return "\n".join(lines)


def _type(kind: Any) -> str:
    return str(kind).replace("item: ", "").replace("element: ", "")


def columns_table(table: str, *, inputs: bool = True) -> str:
    """The columns of the output table ``table`` (the rows of :mod:`clfstudy.store.schema`):
    unit, Arrow type, whether it may be null, meaning.  A generated family (``B1_<ch>``,
    ``track_error_<model>``) is one row naming its members; ``inputs=False`` shows the input
    columns as one row (they are listed under runs.parquet)."""
    from .store import schema

    lines = [_row("column", "unit", "type", "null", "meaning"), _row("---", "---", "---", "---", "---")]
    input_names = set(schema.input_names())
    rows = list(schema.columns(table).values())
    members: dict[str, list[str]] = {}
    for col in rows:
        if col.family:
            members.setdefault(col.family, []).append(f"`{col.name}`")
    shown: set[str] = set()
    for col in rows:
        if col.name in input_names and not inputs:
            if "inputs" not in shown:
                shown.add("inputs")
                lines.append(_row("every input column", "as in runs.parquet", "", "yes",
                                  "the inputs of the case (see runs.parquet)"))
            continue
        if col.family:
            if col.family in shown:
                continue
            shown.add(col.family)
            name = ", ".join(members[col.family])
        else:
            name = f"`{col.name}`"
        lines.append(_row(name, col.unit or "-", _type(col.type), "yes" if col.nullable else "no", col.doc))
    return "\n".join(lines)


def trajectory_table() -> str:
    """The columns of a trajectory file."""
    return columns_table("trajectories")


def runs_table() -> str:
    """The columns of runs.parquet: the keys, the inputs (one schema for every study), the figures."""
    return columns_table("runs")


def pairs_table() -> str:
    """The columns of pairs.parquet (the inputs as one row)."""
    return columns_table("pairs", inputs=False)


def boundary_table() -> str:
    """The columns of boundary.parquet (the inputs as one row)."""
    return columns_table("boundary", inputs=False)


def sensitivity_table() -> str:
    """The columns of sensitivity.parquet."""
    return columns_table("sensitivity")


BLOCKS: dict[str, tuple[str, Callable[[], str]]] = {
    "study-keys": ("study-file.md", study_keys_table),
    "case-tree": ("study-file.md", case_tree_table),
    "refine-targets": ("study-file.md", refine_targets_table),
    "trajectories": ("results.md", trajectory_table),
    "runs": ("results.md", runs_table),
    "pairs": ("results.md", pairs_table),
    "boundary": ("results.md", boundary_table),
    "sensitivity": ("results.md", sensitivity_table),
}
"""Generated block name -> (page in docs/, generator)."""


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- generated: {re.escape(name)} -->\n)(.*?)(<!-- end generated -->)", re.S)


def render(text: str, name: str) -> str:
    """``text`` with the block ``name`` regenerated."""
    _, make = BLOCKS[name]
    body = make() + "\n"
    pattern = _pattern(name)
    if not pattern.search(text):
        raise ValueError(f"no block '<!-- generated: {name} -->' in the page")
    return pattern.sub(lambda m: m.group(1) + body + m.group(3), text)


SCHEMA_FILE = "study.schema.json"
"""The JSON Schema of a study file, shipped in docs/ for editors (``clfstudy schema`` prints it)."""


def schema_text() -> str:
    import json

    from .studyschema import study_schema

    return json.dumps(study_schema(), indent=2) + "\n"


def update(docs: Path = DOCS) -> list[Path]:
    """Rewrite every generated block of ``docs`` and the schema file; return the files changed."""
    changed = []
    schema = docs / SCHEMA_FILE
    if not schema.exists() or schema.read_text(encoding="utf-8") != schema_text():
        schema.write_text(schema_text(), encoding="utf-8")
        changed.append(schema)
    for page in sorted({p for p, _ in BLOCKS.values()}):
        path = docs / page
        text = path.read_text(encoding="utf-8")
        new = text
        for name, (p, _) in BLOCKS.items():
            if p == page:
                new = render(new, name)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


if __name__ == "__main__":
    for p in update():
        print(f"updated {p}", file=sys.stderr)
