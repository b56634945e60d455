"""The cases of a grid study placed on the grid of its axes: trajectories as arrays (*axes, model, t)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["GridArrays", "axis_columns", "grid_arrays"]


@dataclass(frozen=True)
class GridArrays:
    """Trajectory columns on the grid of a study's axes (what :meth:`Results.to_xarray` wraps).

    Attributes
    ----------
    dims : tuple of str
        The axes in the study's order, then ``model`` and ``t``.
    coords : dict
        name -> ``(dims, values[, attrs])`` for every axis, ``model`` and ``case_id``.
    t : ndarray, shape (n_t,)
        The output times of every case together [s].
    values : dict of str to ndarray, shape (*axis lengths, n_models, n_t)
        Each column as float, NaN where a run has no sample (it stopped early).
    """

    dims: tuple[str, ...]
    coords: dict
    t: np.ndarray
    values: dict


def axis_columns(name: str, columns: Sequence[str]) -> list[str]:
    """The input columns that an axis of the study sets: the leaf itself (``aircraft.mass``),
    every leaf of a group axis (``gains`` -> ``gains.a1``, ...), each path of a zip axis."""
    if name in columns:
        return [name]
    if name.startswith("zip(") and name.endswith(")"):
        return [c for part in name[4:-1].split(",") for c in axis_columns(part.strip(), columns)]
    return [c for c in columns if c.startswith(name + ".")]


def _hashable(value: Any) -> Any:
    if isinstance(value, (list, tuple, np.ndarray)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def grid_arrays(runs: Any, frame: Any, *, axes: Sequence[str], sections: Sequence[str],
                models: Sequence[str], columns: Sequence[str]) -> GridArrays:
    """Place every case's trajectory at its point of the grid.

    Parameters
    ----------
    runs : pandas.DataFrame
        The runs table (one row per run, the inputs as flat columns).
    frame : pandas.DataFrame
        Trajectory rows (``case_id``, ``model``, ``t`` and ``columns``).
    axes : sequence of str
        The study's axes, in order (the manifest's).
    sections : sequence of str
        The study's ``refine`` / ``sensitivity`` sections (a study with one is not a grid).
    models : sequence of str
        The models of the study, in registry order.
    columns : sequence of str
        The trajectory columns to place.

    Raises
    ------
    ValueError
        When the cases do not fill the grid of the axes exactly once (a sampled study, a
        refined one), or an axis sets no input column.
    """
    if sections:
        raise ValueError(f"to_xarray: the study has a {' and a '.join(sections)} section, whose "
                         f"cases are not a grid; read .trajectories() instead")
    cases = runs.drop_duplicates("case_id")
    ids = cases["case_id"].astype(str).tolist()
    present = list(cases.columns)
    shape, positions, coords = [], [], {}
    for name in axes:
        cols = axis_columns(name, present)
        if not cols:
            raise ValueError(f"to_xarray: the axis {name!r} sets no input column of the runs")
        keys = [tuple(_hashable(v) for v in row) for row in cases[cols].itertuples(index=False)]
        order = {k: i for i, k in enumerate(dict.fromkeys(keys))}
        shape.append(len(order))
        positions.append([order[k] for k in keys])
        labels = [k[0] if len(cols) == 1 else dict(zip(cols, k)) for k in order]
        if len(cols) == 1 and all(_is_number(v) for v in labels):
            coords[name] = (name, np.asarray(labels, dtype=float))
        else:
            coords[name] = (name, np.arange(len(order)), {"labels": [str(v) for v in labels]})
    if math.prod(shape) != len(ids):
        raise ValueError(f"to_xarray: {len(ids)} cases do not fill the grid of the axes "
                         f"{dict(zip(axes, shape))} ({math.prod(shape)} points): the study is not a "
                         f"full grid (samples, refinement); read .trajectories() instead")
    flat = (np.ravel_multi_index(tuple(np.asarray(p) for p in positions), tuple(shape))
            if axes else np.zeros(len(ids), dtype=int))
    if len(set(flat.tolist())) != len(ids):
        raise ValueError("to_xarray: two cases fall on the same point of the grid of the axes; "
                         "read .trajectories() instead")
    grid_ids = np.empty(max(1, math.prod(shape)), dtype=object)
    grid_ids[flat] = ids
    coords["case_id"] = (tuple(axes), grid_ids.reshape(tuple(shape)))
    coords["model"] = ("model", list(models))
    t = np.unique(frame["t"].to_numpy(dtype=float)) if len(frame) else np.zeros(0)
    where = dict(zip(ids, flat.tolist()))
    model_index = {m: i for i, m in enumerate(models)}
    ci = frame["case_id"].astype(str).map(where).to_numpy(dtype=int)
    mi = frame["model"].astype(str).map(model_index).to_numpy(dtype=int)
    ti = np.searchsorted(t, frame["t"].to_numpy(dtype=float))
    values = {}
    for name in columns:
        out = np.full((len(grid_ids), len(models), len(t)), np.nan)
        out[ci, mi, ti] = frame[name].to_numpy(dtype=float)
        values[name] = out.reshape((*shape, len(models), len(t)))
    return GridArrays(dims=(*axes, "model", "t"), coords=coords, t=t, values=values)
