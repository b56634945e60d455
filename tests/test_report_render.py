"""Drawing the report's figures: the PNG encoder, the lean text loop, serial against
parallel drawing, fixed margins that keep every label on the page."""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
from PIL import Image
import pytest

from clfstudy import store
from clfstudy.report import FIGURES, make_context
from clfstudy.report.format import PNG_DPI, RC, text_width_in
from clfstudy.report.pages import PlainLogFormatter
from clfstudy.report.registry import draw_pngs
from clfstudy.report.render import png_bytes, render_rgb
from clfstudy.runner import run_study
from clfstudy.study import load_study, study_from_mapping

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"


@pytest.fixture(scope="module")
def quick_ctx(tmp_path_factory):
    study = load_study(QUICK, overrides={"simulation": {"t_end": 5.0, "dt_out": 0.05}})
    out = tmp_path_factory.mktemp("render") / "quick"
    run_study(study, out, jobs=1, backend="serial")
    return make_context(store.load(out))


@pytest.mark.parametrize("shape", [(1, 1), (7, 13), (120, 91)])
def test_png_bytes_decode_to_the_pixels(shape):
    rgb = np.random.default_rng(sum(shape)).integers(0, 256, size=(*shape, 3), dtype=np.uint8)
    rgb[: shape[0] // 2] = (255, 255, 255)  # flat colour too, as in the plots
    with Image.open(io.BytesIO(png_bytes(rgb))) as im:
        assert im.mode == "RGB" and im.size == (shape[1], shape[0])
        np.testing.assert_array_equal(np.asarray(im), rgb)


def _text_figure() -> Figure:
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_title("θ, α — pitch angle [deg]")
    ax.set_ylabel("|e_theta| [deg]")
    ax.text(0.2, 0.5, "rotated 33°", rotation=33, fontsize=13)
    ax.text(0.1, 0.2, "mono\nblock", family="monospace", fontsize=9.5)
    ax.text(0.5, 0.8, "aliased", antialiased=False)
    ax.set_xlabel(r"$\alpha^2$ mathtext")  # drawn by the stock path
    return fig


def test_lean_text_loop_draws_the_stock_pixels():
    with matplotlib.rc_context(RC):
        lean = render_rgb(_text_figure())
        fig = _text_figure()
        fig.set_dpi(PNG_DPI)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        stock = np.asarray(canvas.buffer_rgba())[:, :, :3]
    assert lean.shape == stock.shape
    assert (stock != 255).any()
    np.testing.assert_array_equal(lean, stock)


def test_text_width_agrees_with_the_drawn_text():
    texts = ["45652", "T5: did not discriminate here", "a1 -0.5, a2 -1, a3 -2, a4 -0.5"]
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(8, 2), dpi=PNG_DPI)
        canvas = FigureCanvasAgg(fig)
        artists = [fig.text(0.01, 0.2 + 0.25 * i, t, fontsize=9.5) for i, t in enumerate(texts)]
        canvas.draw()
        drawn = [a.get_window_extent(canvas.get_renderer()).width / PNG_DPI for a in artists]
        for text, width in zip(texts, drawn):
            assert text_width_in([text], 9.5) == pytest.approx(width, rel=0.03), text
        assert text_width_in(texts, 9.5) == pytest.approx(max(drawn), rel=0.03)


def test_plain_log_labels_keep_the_sign_on_a_symlog_axis():
    fig = Figure()
    ax = fig.add_subplot()
    ax.set_xscale("symlog", linthresh=0.1)
    ax.xaxis.set_major_formatter(PlainLogFormatter(linthresh=0.1))
    ax.set_xlim(-1000, 1000)
    FigureCanvasAgg(fig).draw()
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert "\N{MINUS SIGN}100" in labels and "100" in labels and "0" in labels
    assert "\N{MINUS SIGN}0.1" in labels and "0.1" in labels
    assert not any("$" in s for s in labels)  # no mathtext


SOME = ("summary", "adequacy_map", "outcome_map", "case_nominal", "topology", "along_axis_1",
        "distributions")


def test_parallel_drawing_equals_serial(quick_ctx, tmp_path):
    figures = {n: FIGURES[n] for n in SOME}
    (tmp_path / "1").mkdir()
    (tmp_path / "2").mkdir()
    serial = draw_pngs(quick_ctx, figures, tmp_path / "1", strict=True, jobs=1)
    parallel = draw_pngs(quick_ctx, figures, tmp_path / "2", strict=True, jobs=2)
    assert serial == parallel and len(serial) >= 5
    for name in serial:
        assert (tmp_path / "1" / f"{name}.png").read_bytes() == (tmp_path / "2" / f"{name}.png").read_bytes(), name


@pytest.fixture(scope="module")
def gains_results(tmp_path_factory):
    """Three axes, one with long labels (whole gain mappings): 8 cases on a 5 s horizon."""
    study = study_from_mapping({
        "name": "labels", "simulation": {"t_end": 5.0, "dt_out": 0.05},
        "grid": {"gains": [{"a1": -0.5, "a2": -1, "a3": -2, "a4": -0.5}, {"a1": -1, "a2": -2, "a3": -4, "a4": -1}],
                 "engine.thrust": [45200, 45652], "aircraft.CY_dm": [0.0, 0.3]}})
    out = tmp_path_factory.mktemp("render") / "labels"
    run_study(study, out, jobs=1, backend="serial")
    return store.load(out)


def _assert_labels_on_page(name: str, fig) -> None:
    from clfstudy.report.render import _Canvas  # noqa: PLC2701 - the renderer of the PNGs

    fig.set_dpi(PNG_DPI)
    canvas = _Canvas(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    width, height = canvas.get_width_height()
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in [*fig.texts]
             if t.get_visible() and t.get_text().strip()]
    boxes += [("legend", leg.get_window_extent(renderer)) for leg in fig.legends]
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis in (ax.xaxis, ax.yaxis):  # the drawn tick labels and the axis label
            box = axis.get_tightbbox(renderer)
            if box is not None:
                boxes.append((f"{ax.get_title()!r} {axis.axis_name} axis", box))
        boxes += [(t.get_text(), t.get_window_extent(renderer))
                  for t in (ax.title, ax._left_title, ax._right_title) if t.get_text()]
    assert len(boxes) > 3
    for what, box in boxes:
        assert box.x0 >= -1 and box.x1 <= width + 1 and box.y0 >= -1 and box.y1 <= height + 1, \
            (name, what, box.bounds, (width, height))
    for ax in panels:  # a panel's y labels and title stay clear of the other panels
        own = [b for b in (ax.yaxis.get_tightbbox(renderer), ax.title.get_window_extent(renderer)) if b is not None]
        for other in panels:
            if other is not ax:
                area = other.get_window_extent(renderer)
                assert not any(b.overlaps(area) for b in own), (name, ax.get_title(), other.get_title())


@pytest.mark.parametrize("axes", [None, ["engine.thrust", "gains"], ["gains", "aircraft.CY_dm", "engine.thrust"],
                                  ["aircraft.CY_dm", "gains", "engine.thrust"]])
def test_map_labels_stay_on_the_page_and_clear_of_the_panels(gains_results, axes):
    ctx = make_context(gains_results, axes=axes)
    with matplotlib.rc_context(RC):
        for name in ("adequacy_map", "outcome_map"):
            fig = FIGURES[name](ctx)
            assert fig is not None
            _assert_labels_on_page(name, fig)


def test_every_label_stays_on_the_page(quick_ctx):
    """The pages laid out by fixed margins leave room for every title and tick label."""
    with matplotlib.rc_context(RC):
        for name in SOME:
            fig = FIGURES[name](quick_ctx)
            if fig is not None:
                _assert_labels_on_page(name, fig)


def test_cell_table_equals_pandas_groupby():
    from clfstudy.report.maps import cell_table
    import pandas as pd

    rng = np.random.default_rng(3)
    n = 200
    frame = pd.DataFrame({"x": rng.integers(0, 4, n).astype(float), "y": rng.integers(0, 3, n).astype(float),
                          "b1": rng.lognormal(size=n), "ok": rng.random(n) < 0.6})
    frame.loc[::7, "b1"] = np.nan
    frame.loc[frame.index[(frame["x"] == 3) & (frame["y"] == 2)], "b1"] = np.nan  # a cell of NaN only
    frame.loc[5, "x"] = np.nan  # a case off the map
    got = cell_table(frame, b1=("b1", "max"), frac=("ok", "mean"), n=("ok", "size"), n_ok=("ok", "sum"))
    want = frame.groupby(["x", "y"], as_index=False).agg(
        b1=("b1", "max"), frac=("ok", "mean"), n=("ok", "size"), n_ok=("ok", "sum"))
    assert list(got.columns) == list(want.columns)
    for column in want.columns:
        np.testing.assert_allclose(got[column].to_numpy(dtype=float), want[column].to_numpy(dtype=float),
                                   equal_nan=True, err_msg=column)
    assert got["b1"].isna().any()
    with pytest.raises(ValueError, match="unknown aggregate 'median' for 'b1'"):
        cell_table(frame, b1=("b1", "median"))
