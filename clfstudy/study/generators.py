"""The number generator ``{linspace: [start, stop, num]}``: a list of numbers written by its ends and length."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from . import limits
from .messages import Context, describe, is_int, real

__all__ = ["GENERATORS", "LINSPACE", "is_generator", "generated_length", "expand_numbers"]

LINSPACE = "linspace"
"""``{linspace: [start, stop, num]}``: ``num`` numbers from ``start`` to ``stop``, both ends
included, evenly spaced (:func:`numpy.linspace`)."""
GENERATORS = (LINSPACE,)
"""The keys of the number generators, each a mapping of one key written where a list of numbers goes."""
_EXAMPLE = "{linspace: [9200, 9400, 5]}"


def is_generator(value: Any) -> bool:
    """Whether ``value`` is written as a number generator (a mapping whose one key is a generator's)."""
    return isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in GENERATORS


def generated_length(value: Any) -> int | None:
    """The number of values a well-formed generator gives (None when ``value`` is not one, or malformed)."""
    if not is_generator(value):
        return None
    args = value[LINSPACE]
    if isinstance(args, (list, tuple)) and len(args) == 3 and is_int(args[2]) and args[2] >= 1:
        return int(args[2])
    return None


def expand_numbers(ctx: Context, ypath: tuple, value: Any) -> Any:
    """``value`` with a number generator replaced by its list of floats; anything else unchanged.

    Parameters
    ----------
    ctx : Context
        Where the study came from (messages).
    ypath : tuple
        The YAML path of ``value`` (e.g. ``("grid", "aircraft.mass")``).
    value : object
        A list of values, or ``{linspace: [start, stop, num]}``.

    Raises
    ------
    StudyError
        When the generator is malformed: not three items, ends not finite numbers, ``num`` not a
        whole number >= 1, or more than :data:`~clfstudy.study.limits.MAX_CASES` values.
    """
    if not isinstance(value, Mapping) or LINSPACE not in value:
        return value
    if len(value) != 1:
        other = next(k for k in value if k != LINSPACE)
        ctx.fail(ypath + (other,), f"{LINSPACE} stands alone: unexpected key {other!r} beside it; "
                                   f"write e.g. {_EXAMPLE}")
    gpath = ypath + (LINSPACE,)
    args = value[LINSPACE]
    if not isinstance(args, (list, tuple)) or len(args) != 3:
        ctx.fail(gpath, f"expected [start, stop, num], got {describe(args)}; write e.g. {_EXAMPLE}")
    start = real(ctx, gpath + (0,), args[0], expected="a number (the first value)", example="9200")
    stop = real(ctx, gpath + (1,), args[1], expected="a number (the last value)", example="9400")
    num = args[2]
    if not is_int(num) or num < 1:
        ctx.fail(gpath + (2,), f"num must be a whole number >= 1 (how many values, both ends included), "
                               f"got {describe(num)}; write e.g. {_EXAMPLE}")
    if num > limits.MAX_CASES:
        ctx.fail(gpath + (2,), f"{num} values is more than the {limits.MAX_CASES} cases a study may have; "
                               f"reduce num")
    return [float(x) for x in np.linspace(start, stop, int(num))]
