"""Two results directories compared case by case: :func:`diff`, the largest trajectory differences in tolerance units and the verdicts that changed."""
from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

from .shortrepr import clip

__all__ = ["diff", "StudyDiff", "CaseDiff", "TIME_DIGITS"]

TIME_DIGITS = 9
"""Output times are matched after rounding to this many decimals [s] (``k * dt_out`` computed
in two runs may differ in the last bits)."""


@dataclass(frozen=True)
class CaseDiff:
    """One case of A against its match in B.

    Attributes
    ----------
    case_a, case_b : str
        The case ids (equal when matched by id).
    key : dict
        The matched inputs (``{"case_id": id}`` when matched by id).
    differences : dict
        ``(model, channel) -> max_t |x_A(t) - x_B(t)| / tol`` over the common output times
        [tolerance units]; NaN when one of the two runs has no sample there.
    n_common : int
        Output times both cases have (over every model).
    same_times : bool
        Whether both cases have the same output times (else only the common ones are compared).
    verdict_a, verdict_b : str or None
        The pair's verdict in A and in B (``verdict``, else ``adequate``; None without pairs).
    """

    case_a: str
    case_b: str
    key: dict
    differences: dict
    n_common: int
    same_times: bool
    verdict_a: Any = None
    verdict_b: Any = None

    @property
    def verdict_changed(self) -> bool:
        return self.verdict_a != self.verdict_b

    @property
    def largest(self) -> float:
        """The largest difference of the case over its models and channels [tolerance units]."""
        finite = [d for d in self.differences.values() if not math.isnan(d)]
        return max(finite) if finite else math.nan


@dataclass(frozen=True)
class StudyDiff:
    """What :func:`diff` returns: every matched case, and the cases found on one side only.

    Attributes
    ----------
    a, b : str
        The two results directories.
    by : tuple of str or None
        The inputs the cases were matched by (None: by case id).
    channels : tuple of str
        The compared trajectory columns.
    models : tuple of str
        The models both directories hold.
    tolerances : dict
        channel -> tolerance in SI units (A's study) that divides the differences.
    cases : tuple of CaseDiff
        In A's case order.
    only_a, only_b : tuple of str
        Case ids with no match on the other side.
    """

    a: str
    b: str
    by: tuple[str, ...] | None
    channels: tuple[str, ...]
    models: tuple[str, ...]
    tolerances: dict
    cases: tuple[CaseDiff, ...]
    only_a: tuple[str, ...] = field(default=())
    only_b: tuple[str, ...] = field(default=())

    @property
    def changed(self) -> tuple[CaseDiff, ...]:
        """The cases whose verdict changed."""
        return tuple(c for c in self.cases if c.verdict_changed)

    @property
    def times_differ(self) -> int:
        """How many matched cases have different output times in A and B."""
        return sum(not c.same_times for c in self.cases)

    @property
    def largest(self) -> float:
        """The largest difference over every case, model and channel [tolerance units]."""
        finite = [c.largest for c in self.cases if not math.isnan(c.largest)]
        return max(finite) if finite else math.nan

    def to_pandas(self):
        """One row per matched case: the ids, the matched inputs, ``<channel>_<model>`` (the
        largest difference [tolerance units]), ``largest``, ``n_common_times``, ``same_times``,
        ``verdict_a``, ``verdict_b``, ``verdict_changed``; ``attrs["units"]`` per column."""
        import pandas as pd

        rows = []
        for c in self.cases:
            row = {"case_id_a": c.case_a, "case_id_b": c.case_b,
                   **({k: v for k, v in c.key.items()} if self.by else {})}
            for m in self.models:
                for ch in self.channels:
                    row[f"{ch}_{m}"] = c.differences.get((m, ch), math.nan)
            row.update(largest=c.largest, n_common_times=c.n_common, same_times=c.same_times,
                       verdict_a=c.verdict_a, verdict_b=c.verdict_b,
                       verdict_changed=c.verdict_changed)
            rows.append(row)
        frame = pd.DataFrame(rows)
        frame.attrs["units"] = {**{f"{ch}_{m}": "tolerance units" for m in self.models
                                   for ch in self.channels}, "largest": "tolerance units"}
        return frame

    def to_dict(self) -> dict:
        """The comparison as plain data (what ``clfstudy diff --json`` prints)."""
        frame = self.to_pandas()
        return {"a": self.a, "b": self.b, "by": list(self.by) if self.by else None,
                "channels": list(self.channels), "models": list(self.models),
                "tolerances": self.tolerances, "n_matched": len(self.cases),
                "only_a": list(self.only_a), "only_b": list(self.only_b),
                "largest": None if math.isnan(self.largest) else self.largest,
                "times_differ": self.times_differ,
                "verdicts_changed": [{"case_id_a": c.case_a, "case_id_b": c.case_b,
                                      "verdict_a": c.verdict_a, "verdict_b": c.verdict_b}
                                     for c in self.changed],
                "cases": [{k: (None if isinstance(v, float) and math.isnan(v) else _value(v))
                           for k, v in row.items()} for row in frame.to_dict("records")]}

    def __repr__(self) -> str:
        return clip(f"<StudyDiff {self.a!r} vs {self.b!r}: {len(self.cases)} cases matched by "
                    f"{', '.join(self.by) if self.by else 'case id'}, largest difference "
                    f"{self.largest:.3g} tolerance units, {len(self.changed)} verdicts changed, "
                    f"{len(self.only_a)} only in A, {len(self.only_b)} only in B>")


def _value(v: Any) -> Any:
    """A plain, hashable Python value of a table cell (lists as tuples, numpy scalars unboxed)."""
    import numpy as np

    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_value(x) for x in v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _keys(results: Any, by: Sequence[str] | None, label: str) -> dict:
    """key -> case id, in case order (a key: the case id, or the values of ``by``)."""
    cases = results.runs.drop_duplicates("case_id")
    ids = cases["case_id"].astype(str).tolist()
    if not by:
        return {(cid,): cid for cid in ids}
    missing = [p for p in by if p not in cases.columns]
    if missing:
        inputs = [c for c in cases.columns if "." in c]
        near = difflib.get_close_matches(missing[0], inputs, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ValueError(f"by: {missing[0]!r} is not an input of {label} ({results.path}){hint}")
    keys = [tuple(_value(v) for v in row) for row in cases[list(by)].itertuples(index=False)]
    out: dict = {}
    for key, cid in zip(keys, ids):
        if key in out:
            raise ValueError(f"by: {', '.join(by)} does not tell the cases of {label} apart "
                             f"({out[key]} and {cid} have {dict(zip(by, key))}); add the other "
                             f"inputs that vary")
        out[key] = cid
    return out


def _verdicts(results: Any) -> dict:
    pairs = results.pairs
    if pairs is None:
        return {}
    column = "verdict" if "verdict" in pairs else "adequate" if "adequate" in pairs else None
    if column is None:
        return {}
    import pandas as pd

    return {str(k): None if pd.isna(v) else _value(v) for k, v in zip(pairs["case_id"], pairs[column])}


def _by_run(results: Any, columns: list[str]) -> dict:
    if results.output["trajectories"] == "none":  # stores no samples: computed again, by case
        frame = results.trajectories(case_id=results.case_ids(), columns=["t", *columns])
    else:
        frame = results.trajectories(columns=["t", *columns])
    return {(str(cid), str(m)): g for (cid, m), g in frame.groupby(["case_id", "model"], sort=False,
                                                                     observed=True)}


def _compare(ra: Any, rb: Any, channels: Sequence[str], tol: dict) -> tuple[dict, int, bool]:
    """Per channel the largest difference over the common output times [tolerance units]."""
    import numpy as np

    if ra is None or rb is None:
        return {ch: math.nan for ch in channels}, 0, ra is None and rb is None
    ta = np.round(ra["t"].to_numpy(dtype=float), TIME_DIGITS)
    tb = np.round(rb["t"].to_numpy(dtype=float), TIME_DIGITS)
    common, ia, ib = np.intersect1d(ta, tb, assume_unique=True, return_indices=True)
    same = len(ta) == len(tb) == len(common)
    out = {}
    for ch in channels:
        if not len(common):
            out[ch] = math.nan
            continue
        d = np.abs(ra[ch].to_numpy(dtype=float)[ia] - rb[ch].to_numpy(dtype=float)[ib]) / tol[ch]
        out[ch] = float(np.nanmax(d)) if np.isfinite(d).any() else math.nan
    return out, len(common), same


def diff(a: str | os.PathLike, b: str | os.PathLike, *, by: Sequence[str] | None = None,
         channels: Sequence[str] | None = None) -> StudyDiff:
    """Compare two results directories case by case.

    Parameters
    ----------
    a, b : str or os.PathLike
        Results directories (``clfstudy run``'s).
    by : sequence of str, optional
        Match the cases by the values of these inputs (``aircraft.mass``, dotted as in the
        runs table) instead of by case id: the same grid run with another setting (another
        ``simulation.rtol``, say) has other ids but the same values of its axes.
    channels : sequence of str, optional
        Trajectory columns to compare; default A's verdict channels.  Each needs a
        tolerance (:data:`clfstudy.adequacy.ALL_CHANNELS`).

    Returns
    -------
    StudyDiff
        Per matched case, model and channel the largest ``|x_A - x_B| / tol`` over the output
        times both have (a case whose times differ says so), the verdicts of both, and the
        cases found on one side only.

    Raises
    ------
    clfstudy.store.ResultsError
        ``a`` or ``b`` is not a results directory.
    ValueError
        An input of ``by`` that a study does not have, values of ``by`` shared by two cases, or
        a channel without a tolerance.
    """
    from . import adequacy
    from .run.recompute import load_results

    ra, rb = load_results(a), load_results(b)
    by = tuple(by) if by else None
    chans = tuple(channels) if channels else tuple(ra.manifest.get("channels")
                                                    or adequacy.DEFAULT_CHANNELS)
    tol = adequacy.si_tolerances(ra.manifest.get("tolerances") or {})
    bad = [c for c in chans if c not in tol]
    if bad:
        raise ValueError(f"channels: {bad[0]!r} has no tolerance; expected some of {sorted(tol)}")
    keys_a, keys_b = _keys(ra, by, "A"), _keys(rb, by, "B")
    models = tuple(m for m in (ra.manifest.get("models") or ())
                   if m in (rb.manifest.get("models") or ()))
    runs_a, runs_b = _by_run(ra, list(chans)), _by_run(rb, list(chans))
    verdicts_a, verdicts_b = _verdicts(ra), _verdicts(rb)
    cases = []
    for key, ca in keys_a.items():
        cb = keys_b.get(key)
        if cb is None:
            continue
        differences, n_common, same = {}, 0, True
        for m in models:
            found, n, s = _compare(runs_a.get((ca, m)), runs_b.get((cb, m)), chans, tol)
            differences.update({(m, ch): v for ch, v in found.items()})
            n_common, same = n_common + n, same and s
        cases.append(CaseDiff(case_a=ca, case_b=cb,
                              key=dict(zip(by, key)) if by else {"case_id": ca},
                              differences=differences, n_common=n_common, same_times=same,
                              verdict_a=verdicts_a.get(ca), verdict_b=verdicts_b.get(cb)))
    return StudyDiff(a=str(ra.path), b=str(rb.path), by=by, channels=chans, models=models,
                     tolerances={c: tol[c] for c in chans}, cases=tuple(cases),
                     only_a=tuple(c for k, c in keys_a.items() if k not in keys_b),
                     only_b=tuple(c for k, c in keys_b.items() if k not in keys_a))
