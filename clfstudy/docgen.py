"""The generated parts of ``docs/``: the study-file reference and the results schema.

The tables are built from the code's own tables (the leaf table, the input columns,
:data:`clfstudy.trajectory.TRAJECTORY_COLUMNS`, the run figures), between the markers
``<!-- generated: NAME -->`` and ``<!-- end generated -->`` of a page; the tests check
that the pages are current.  ``python -m clfstudy.docgen`` rewrites them.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any, Callable

__all__ = ["BLOCKS", "study_keys_table", "case_tree_table", "trajectory_table", "runs_table",
           "pairs_verdict_table", "render", "update"]

DOCS = Path(__file__).resolve().parents[1] / "docs"

TRAJECTORY_MEANINGS = {
    "t": "output time, `t_k = k dt_out`",
    "v": "airspeed (state)", "theta": "flight-path angle (state)", "alpha": "angle of attack (state)",
    "q": "pitch rate (state)", "h": "altitude (state)", "dP": "nozzle deflection (state)",
    "pitch": "pitch attitude `theta + alpha`",
    "dm": "stabilizer deflection applied (law (12), limited)",
    "dm_cmd": "stabilizer deflection commanded by law (12) before the limit",
    "dP_rate": "nozzle rate applied (law (10) after the rate and position limits)",
    "theta_ref": "the reference `theta_m (1 + sin(omega t))`",
    "phi": "the solution of (5) for alpha on the front-side branch",
    "e_theta": "`theta - theta_ref`", "e_alpha": "`alpha - phi`",
    "e_pitch": "`pitch - pitch_ref`", "e_q": "`q - a4 e_pitch`",
    "V_clf": "canonical Lyapunov function `e_theta^2 + e_pitch^2`",
    "u_g": "wind along the flight path, positive as a headwind (0 in still air)",
    "w_g": "wind perpendicular to the path in the vertical plane, positive upward (0 in still air)",
    "alpha_a": "aerodynamic angle of attack `alpha + atan2(w_g, v + u_g)` (alpha in still air)",
    "v_a": "airspeed relative to the air `sqrt((v + u_g)^2 + w_g^2)` (v in still air)",
    "infeasible": "(5) had no root on the branch (phi clamped)",
    "dm_limited": "the stabilizer limit was active", "dP_limited": "a nozzle limit was active (position or rate)",
    "dP_pos_limited": "the nozzle was held at its position limit (dP_limited without it: the rate limit)",
}

RUN_MEANINGS = {
    "status": "completed, departed, solver_failed or error",
    "message": "why a run did not complete (null when it did)",
    "method": "the integration method the run used (`simulation.method` with `auto` resolved; null for a run "
              "that never started)",
    "t_final": "time the integration reached (the envelope crossing for departed)",
    "n_rhs": "right-hand-side evaluations", "n_steps": "accepted steps",
    "n_rejected": "rejected steps", "wall_s": "wall-clock time of the integration",
    "max_abs_e_theta": "max over the samples of |e_theta|",
    "final_abs_e_theta": "|e_theta| at the last sample",
    "max_abs_e_pitch": "max over the samples of |e_pitch|",
    "final_abs_e_pitch": "|e_pitch| at the last sample",
    "frac_dm_limited": "fraction of the samples with dm limited",
    "frac_dP_limited": "fraction of the samples with dP limited",
    "frac_infeasible": "fraction of the samples with phi infeasible",
    "outcome": "tracking (completed, and the tracking error within the tolerances after the first "
               "10 % of the horizon), lost (completed, not tracking), departed (stopped at the "
               "envelope: the angle of attack beyond limits.departure_alpha_deg, v below "
               "limits.departure_v_ratio initial.v, or a numerical guard) or failed (solver_failed or error)",
    "track_error": "max over t >= 10 % of the horizon of max(|e_theta| / tol_theta, "
                   "|e_pitch| / tol_pitch): the figure behind `outcome` (<= 1: tracking)",
    "rms_error": "the RMS of the same quantity over the same window",
    "t_lost": "the first time after 10 % of the horizon when it exceeds 1 (null while tracking; "
              "horizon-free)",
    "t_departed": "the time the run left the envelope (the located crossing of the departure limit or "
                  "numerical guard; null unless departed)",
    "height_loss": "h(0) - min h over the samples: how much height the run lost (0 when it never "
                   "went below its start)",
    "t_first_limit": "first time any limit is active (dm, dP position, dP rate); null if none",
    "nozzle_margin": "min over t of 1 - |dP| / dP_max (0 at the limit)",
    "stabilizer_margin": "min over t of 1 - |dm| / dm_max (0 at the limit)",
    "fold_margin": "min over the valid canonical times of F_alpha, the slope of the residual of (5) "
                   "in alpha at phi (0 at the fold, where phi ceases to exist)",
    "zero_dynamics_max": "max over the valid canonical times of lambda_zd, the speed's eigenvalue on "
                         "the tracking manifold (`clfstudy.zero_dynamics`; > 0: unstable)",
    "zero_dynamics_growth": "exp(integral of lambda_zd) over the run's valid times (48 evenly spaced "
                            "samples): the factor by which the design multiplies a speed error",
    "zero_dynamics_coverage": "the share of the horizon the growth integral covers",
    "unstable_mode_max": "largest real part of the frozen closed-loop matrix A_cl over the valid "
                         "candidate times (24 in [5 %, 95 %] of the horizon; `clfstudy."
                         "closed_loop_eigenvalues`); > 0: an unstable mode",
    "time_to_double": "ln 2 / unstable_mode_max (null when it is <= 0): the time to double of the "
                      "fastest unstable mode",
    "eigen_criterion": "true when time_to_double is null or >= 55 s, MIL-F-8785C 3.2.1.2's Level 3 "
                       "floor (null without a valid time)",
    "phase_margin_dm": "smallest phase margin of the loop broken at dm (the nozzle loop closed) over "
                       "6 of the candidate times (`clfstudy.loop_margins`; null with "
                       "`adequacy.margins: false`)",
    "phase_margin_dP_rate": "the same, the loop broken at the nozzle rate",
    "gain_margin_dm": "the gain margin smaller in magnitude (upper > 0, lower < 0; inf where no "
                      "phase crossover) over the same times, loop at dm",
    "gain_margin_dP_rate": "the same, loop at dP_rate",
    "delay_margin_dm": "smallest delay margin (min over the gain crossovers of PM / omega) over the "
                       "same times, loop at dm",
    "delay_margin_dP_rate": "the same, loop at dP_rate",
    "kernel_hash": "the kernel code that computed the run (`clfstudy.version.kernel_hash`)",
    "metric_hash": "the metric code that computed the row (`clfstudy.version.metric_hash`)",
}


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


def trajectory_table() -> str:
    """The trajectory columns: unit, Arrow type, meaning."""
    from .store.tables import TRAJECTORY_SCHEMA

    lines = [_row("column", "unit", "type", "meaning"), _row("---", "---", "---", "---")]
    for f in TRAJECTORY_SCHEMA:
        unit = (f.metadata or {}).get(b"unit", b"").decode() or "-"
        meaning = {"case_id": "the case (16 hex digits)", "model": "simplified or full"}.get(
            f.name, TRAJECTORY_MEANINGS.get(f.name, ""))
        lines.append(_row(f"`{f.name}`", unit, str(f.type), meaning))
    return "\n".join(lines)


def runs_table() -> str:
    """The columns of runs.parquet: the inputs (one schema for every study), then the figures."""
    from .inputs import MODE_SUFFIX, input_arrow_types, input_columns
    from .store.tables import column_type, unit_of

    types = input_arrow_types()
    lines = [_row("column", "unit", "type", "meaning"), _row("---", "---", "---", "---"),
             _row("`case_id`", "-", "string", "the case (16 hex digits)"),
             _row("`model`", "-", "string", "simplified or full")]
    for name, kind, unit in input_columns():
        if kind == "mode":
            meaning = (f"how `{name[:-len(MODE_SUFFIX)]}` was given: the word (`ref`, `trim`) "
                       f"or `given`")
        elif kind == "schedule":
            meaning = "the thrust steps; null when the thrust is constant"
        elif name == "engine.thrust":
            meaning = "the initial thrust (also with a schedule)"
        else:
            meaning = "input (resolved number)" if f"{name}{MODE_SUFFIX}" in types else "input"
        lines.append(_row(f"`{name}`", unit or "-", str(types[name]), meaning))
    for name in RUN_MEANINGS:
        unit = unit_of(name) or "-"
        kind = column_type(name)
        lines.append(_row(f"`{name}`", unit, str(kind) if kind is not None else "double",
                          RUN_MEANINGS.get(name, "")))
    return "\n".join(lines)


PAIR_MEANINGS = {
    "transfer": "both_track, unconservative (S tracks, F does not), conservative (F tracks, S does not), "
                "neither, or failed (a run failed)",
    "verdict": "transfers (both track, adequate), transfers_differs (both track, not adequate), "
               "transfers_unchecked (both track, adequacy unknown), unconservative, conservative, "
               "fails_on_both, failed_run",
    "performance_ratio": "rms_error_full / max(rms_error_simplified, 0.001)",
    "B5": "same margin to the tolerance: abs(track_error_full - track_error_simplified); passes <= 0.5",
    "T2_first_limit_simplified": "the actuator limit the run reaches first: dm, dP (the nozzle's position), "
                                 "dP_rate (its rate), or null (none; T2); `T2_first_limit_full` alike",
    "T3_pass": "T3 passed; null (unknown) with fewer than 8 compared valid times",
    "T4_shift": "max over T3's compared times of abs(max Re lambda_F - max Re lambda_S) of A_cl; T4 passes "
                "when <= 0.25 max abs(max Re lambda_S) + 0.01 1/s",
    "T4_pass": "T4 passed; null (unknown) with fewer than 8 compared valid times",
    "canonical_shift": "diagnostic, not in the verdict: max abs(lambda_F - lambda_S) of the canonical J_e "
                       "over the times valid in both runs (also `canonical_times`, `canonical_eig_re_*`, "
                       "`canonical_eig_im_*`, `canonical_margin_*`, `canonical_n_times`)",
    "canonical_max_re_simplified": "diagnostic: the largest Re of J_e over the run's valid times; "
                                   "`canonical_max_re_full` alike",
    "near_fold": "min(fold_margin_simplified, fold_margin_full) < 0.02 1/s (reported, not in the verdict; "
                 "null without a fold margin)",
    "bounded": "B1 and B2 and B3 and B5 (false unless both runs completed)",
    "equivalent": "T1 and ... and T5 (null when a check is unknown and none failed)",
    "adequate": "bounded and equivalent (null when unknown)",
}


def pairs_verdict_table() -> str:
    """The v3 columns of pairs.parquet: each run figure per model, the transfer and the verdict."""
    from .adequacy import RUN_FIGURES
    from .trajectory import MODELS
    from .store.tables import column_type, unit_of

    lines = [_row("column", "unit", "type", "meaning"), _row("---", "---", "---", "---")]
    from .runsummary import LINEAR_FIGURE_UNITS

    names = [(f"{fig}_{MODELS[0]}`, `{fig}_{MODELS[1]}", f"{fig}_{MODELS[1]}",
              f"the run's `{fig}` (runs.parquet)") for fig in (*RUN_FIGURES, *LINEAR_FIGURE_UNITS)]
    names += [(name, name, meaning) for name, meaning in PAIR_MEANINGS.items()]
    for shown, name, meaning in names:
        kind = column_type(name)
        lines.append(_row(f"`{shown}`", unit_of(name) or "-", str(kind) if kind is not None else "double",
                          meaning))
    return "\n".join(lines)


BLOCKS: dict[str, tuple[str, Callable[[], str]]] = {
    "study-keys": ("study-file.md", study_keys_table),
    "case-tree": ("study-file.md", case_tree_table),
    "refine-targets": ("study-file.md", refine_targets_table),
    "trajectories": ("results.md", trajectory_table),
    "runs": ("results.md", runs_table),
    "pairs-verdict": ("results.md", pairs_verdict_table),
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
