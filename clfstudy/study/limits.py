"""The bounds a study must keep (cases, file size, nesting, samples, output size) and the id length."""
from __future__ import annotations

import re

__all__ = ["MAX_CASES", "MAX_STUDY_BYTES", "MAX_DEPTH", "MAX_INTEGER_DIGITS", "MAX_NAME_LENGTH",
           "MAX_DESCRIPTION_LENGTH",
           "MAX_SAMPLES_PER_RUN", "MAX_OUTPUT_BYTES", "BYTES_PER_SAMPLE", "ID_HEX_DIGITS",
           "NAME_PATTERN", "WHOLE_RATIO_RTOL"]

MAX_CASES = 1_000_000
"""Largest number of cases a study may expand to (a guard against typos in ``n``)."""
MAX_STUDY_BYTES = 10 * 1024 * 1024
"""Largest study file read [bytes]; a larger one is refused before it is parsed."""
MAX_DEPTH = 32
"""Deepest nesting of YAML collections accepted (a study needs about 6 levels)."""
MAX_INTEGER_DIGITS = 30
"""Longest plain whole number accepted [digits] (a larger one is a typo, not an input)."""
MAX_NAME_LENGTH = 100
"""Longest study name [characters]: it names a directory, at most 255 bytes on most file systems."""
MAX_DESCRIPTION_LENGTH = 10_000
"""Longest study description [characters]: it is shown in the report and stored in the
manifest, whose readers cap what they read (a few pages of text are plenty)."""
MAX_SAMPLES_PER_RUN = 20_001
"""Most output samples per run, round(t_end / dt_out) + 1: the discrete Frechet distance (B4)
costs the square of it, and a run's trajectory holds that many rows in memory."""
MAX_OUTPUT_BYTES = 50 * 1024 ** 3
"""Largest estimated size of a study's trajectories [bytes] (the limit stated in the README)."""
BYTES_PER_SAMPLE = 8 * 32
"""Estimated bytes per output sample of one run on disk: at most 32 columns of 8 bytes (float
samples barely compress, so the uncompressed size is the estimate)."""
ID_HEX_DIGITS = 16
"""Length of case ids and study hashes (hex digits of a SHA-256)."""
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
# t_end must be an output time (t_k = k dt_out, t_end included); this is the
# relative slack allowed on t_end / dt_out being a whole number.
WHOLE_RATIO_RTOL = 1e-9
