"""YAML -> validated study -> cases with stable ids: the study package and its public names.

A study file (see ``study-and-results.md``) names a set of cases: a ``base``
partial case tree merged over :data:`clfstudy.sim.aircraft.NOMINAL_CASE`, and the
inputs that vary along ``grid`` axes, one ``zip`` axis, ``sample`` points and
turbulence ``seeds``.  Leaves of sub-groups (``controller.aircraft.mass``,
``atmosphere.gust.w_max``) are the keys ``"aircraft.mass"`` / ``"gust.w_max"`` of their
group (:data:`clfstudy.sim.aircraft.SUBGROUPS`).
This package is where every input is validated: :func:`load_study`,
:func:`parse_study` and :func:`study_from_mapping` check the whole batch and
either return a :class:`Study` or raise one :class:`StudyError` whose message
names the YAML path (with its line when known), what came, what is allowed
and the fix.  Nothing here touches the disk except reading the study file,
and nothing simulates.

Resolution order of one case tree (later wins):
nominal <- ``base`` <- top-level ``simulation`` <- the case's axis values.
An axis on a whole group (e.g. ``gains``) takes mappings; each mapping is
merged over the *nominal* group, and the result replaces the group of the
case (so ``base`` settings of that group do not apply to it).  Setting
``engine.thrust`` removes ``engine.schedule`` and vice versa.

Modules, each importing only those above it:

* :mod:`.limits` — the bounds a study must keep;
* :mod:`.messages` — :class:`StudyError` and the messages (YAML path, line, what came);
* :mod:`.casetree` — the checks of a case tree, driven by the table of inputs
  (:mod:`clfstudy.leaves`);
* :mod:`.sensitivity_block`, :mod:`.refine_block`, :mod:`.output_block` — the ``sensitivity``,
  ``refine`` and ``output`` blocks (and the SALib designs of ``sample``);
* :mod:`.cases` — :class:`Case`, :class:`Study`, the id rule;
* :mod:`.axes` — ``grid``, ``zip``, ``sample``, ``seeds``;
* :mod:`.sections` — the table of top-level sections and their checks;
* :mod:`.yamlread` — safe reading of a study file (the YAML 1.2 core schema's scalars);
* :mod:`.generators` — ``{linspace: [start, stop, num]}`` where a list of numbers goes;
* :mod:`.failure` — ``engine.failure: {t, fraction}`` and the thrust schedule it makes;
* :mod:`.overrides` — ``PATH=VALUE`` settings merged into the study before it is checked;
* :mod:`.notices` — warnings for inputs that do nothing;
* :mod:`.expand` — the entry points: a file, text or mapping -> a :class:`Study`;
* :mod:`.views` — the resolved study and the inputs that vary, for people.
"""
from __future__ import annotations

from clfstudy.adequacy import DEFAULT_CHANNELS, DEFAULT_TOLERANCES
from clfstudy.leaves import RULES

from .axes import SAMPLE_KEYS, SAMPLE_METHODS, SEEDS_KEYS
from .cases import (REFINE_ROUND, Case, Study, format_bytes, make_case, output_bytes, samples_per_run,
                    stored_samples)
from .casetree import CASE_SCHEMA, LEAVES, SEED_LEAF
from .expand import check_case, load_study, parse_study, study_from_mapping
from .failure import FAILURE_DOCS, FAILURE_KEYS
from .generators import GENERATORS, LINSPACE
from .notices import FRACTION_LIKE_THRUST
from .overrides import Override, apply_overrides, as_overrides, parse_override
from .views import resolved_study, varying_inputs
from .yamlread import dump_yaml
from .limits import (BYTES_PER_SAMPLE, ID_HEX_DIGITS, MAX_CASES, MAX_DEPTH, MAX_INTEGER_DIGITS,
                     MAX_NAME_LENGTH, MAX_OUTPUT_BYTES, MAX_SAMPLES_PER_RUN, MAX_STUDY_BYTES,
                     NAME_PATTERN)
from .messages import StudyError, describe, is_int, real
from .output_block import OUTPUT_KEYS, OutputSpec
from .sections import ADEQUACY_KEYS, CHANNELS, SECTIONS, TOP_LEVEL_KEYS

__all__ = [
    "CHANNELS", "DEFAULT_CHANNELS", "DEFAULT_TOLERANCES", "SAMPLE_METHODS", "SAMPLE_KEYS", "SEEDS_KEYS",
    "SEED_LEAF", "ADEQUACY_KEYS", "SECTIONS", "TOP_LEVEL_KEYS", "RULES", "CASE_SCHEMA",
    "Case", "Study", "StudyError", "load_study", "parse_study", "study_from_mapping", "check_case",
    "LEAVES", "REFINE_ROUND", "make_case", "format_bytes", "output_bytes", "samples_per_run", "stored_samples",
    "describe", "is_int", "real", "BYTES_PER_SAMPLE", "ID_HEX_DIGITS", "MAX_CASES", "MAX_DEPTH",
    "MAX_INTEGER_DIGITS", "MAX_NAME_LENGTH", "MAX_OUTPUT_BYTES", "MAX_SAMPLES_PER_RUN",
    "MAX_STUDY_BYTES", "NAME_PATTERN", "FAILURE_DOCS", "FAILURE_KEYS", "GENERATORS", "LINSPACE",
    "FRACTION_LIKE_THRUST", "Override", "apply_overrides", "as_overrides", "parse_override",
    "resolved_study", "varying_inputs", "dump_yaml", "OUTPUT_KEYS", "OutputSpec",
]
