"""A results directory in a notebook: :class:`StudyResults`, the stored results that also draw a case's page."""
from __future__ import annotations

import difflib
from typing import Any

from .store import Results

__all__ = ["StudyResults"]


class StudyResults(Results):
    """:class:`clfstudy.store.Results` (what :func:`clfstudy.load` returns) that draws too:
    :meth:`plot_case` is the report's case page of one case."""

    def plot_case(self, case_id: str) -> Any:
        """The case page of ``case_id`` (the report's page: S against F over time, the runs'
        and the pair's figures) as a matplotlib Figure, drawn with the report's style.

        Parameters
        ----------
        case_id : str
            A case of this results directory (``.runs.case_id``).

        Returns
        -------
        matplotlib.figure.Figure
            Not attached to pyplot: a notebook shows it as the cell's value; save it with
            ``fig.savefig(path)``.

        Raises
        ------
        ValueError
            An unknown case id (with the nearest stored one).
        """
        ids = self.case_ids()
        if case_id not in set(ids):
            near = difflib.get_close_matches(str(case_id), ids, n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ValueError(f"{self.path}: no case {case_id!r}{hint} ({len(ids)} cases are stored; "
                             f"see .runs.case_id)")
        import matplotlib

        from .report import make_context
        from .report.cases import fig_case
        from .report.format import RC

        with matplotlib.rc_context(RC):
            return fig_case(make_context(self), "shown", case_id=case_id)
