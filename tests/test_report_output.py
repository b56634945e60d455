"""The report's files as matplotlib writes them: a vector PDF with selectable text and pages of
one size, SVG and PNG, ``report --format`` and ``show --out`` by suffix, no fork of the caller;
fixed margins that keep every label on the page."""
from __future__ import annotations

import os
from pathlib import Path

from click.testing import CliRunner
import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
import numpy as np
import pandas as pd
import pypdf
import pytest

import _cases
from clfstudy import store
from clfstudy.cli import main
from clfstudy.report import FIGURES, build_report, make_context, registry
from clfstudy.report.format import PAGE_SIZE, PNG_DPI, RC, text_width_in
from clfstudy.report.pages import PlainLogFormatter
from clfstudy.run.runner import run_study
from clfstudy.study import study_from_mapping

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"
PT_PER_IN = 72.0


@pytest.fixture(scope="module")
def quick(quick_report, tmp_path_factory):
    """studies/quick.yaml on a 5 s horizon (4 cases) and its report in every format: a copy of
    the session's (the tests draw into it)."""
    return _cases.copy_report(quick_report, tmp_path_factory.mktemp("output"))


@pytest.fixture(scope="module")
def quick_ctx(quick):
    return make_context(store.load(quick[0]))


def _pdf(quick) -> pypdf.PdfReader:
    out, paths = quick
    assert paths[0] == out / "report" / "report.pdf"
    return pypdf.PdfReader(paths[0])


# ---------------------------------------------------------------- the PDF
def test_pdf_text_is_selectable_with_the_study_name_case_ids_and_tables(quick):
    out, paths = quick
    pages = [page.extract_text() for page in _pdf(quick).pages]
    assert len(pages) == sum(p.suffix == ".png" for p in paths)  # one page per figure
    assert all(text.strip() for text in pages), "a page without text"
    text = "\n".join(pages)
    assert "clfstudy report: quick" in pages[0]
    for case_id in store.load(out).pairs["case_id"]:  # the summary's table of the worst pairs
        assert case_id in pages[0], case_id
    assert "runs by status" in pages[0] and "completed" in pages[0]
    assert "aircraft.CY_dm" in text and "Case page: the nominal case" in text


def test_pdf_fonts_are_embedded(quick):
    fonts = {}
    for page in _pdf(quick).pages:
        for name, font in page["/Resources"]["/Font"].get_object().items():
            fonts[str(font.get_object()["/BaseFont"])] = font.get_object()
    assert any("DejaVuSans" in name for name in fonts)
    for name, font in fonts.items():
        descendants = [d.get_object() for d in font.get("/DescendantFonts", [])] or [font]
        for d in descendants:
            descriptor = d["/FontDescriptor"].get_object()
            assert any(k in descriptor for k in ("/FontFile", "/FontFile2", "/FontFile3")), name


def test_pdf_is_vector_with_a_few_small_images_and_pages_of_one_size(quick):
    reader = _pdf(quick)
    sizes = {(float(p.mediabox.width), float(p.mediabox.height)) for p in reader.pages}
    assert sizes == {(PAGE_SIZE[0] * PT_PER_IN, PAGE_SIZE[1] * PT_PER_IN)}
    page_area = PAGE_SIZE[0] * PAGE_SIZE[1] * PT_PER_IN ** 2
    images = {}
    for page in reader.pages:
        xobjects = page["/Resources"].get("/XObject")
        for name, obj in (xobjects.get_object().items() if xobjects else ()):
            obj = obj.get_object()
            if obj.get("/Subtype") == "/Image":
                images[obj.indirect_reference.idnum] = (int(obj["/Width"]), int(obj["/Height"]))
    assert len(images) <= len(reader.pages)  # colour bars and the pass-fraction cells
    for width, height in images.values():  # none near a page's size (a page drawn as a picture)
        assert width * height < 0.05 * page_area, (width, height)


def test_pdf_of_the_same_report_is_smaller_than_its_pngs(quick):
    out, paths = quick
    pngs = sum(p.stat().st_size for p in paths if p.suffix == ".png")
    assert paths[0].stat().st_size < pngs


# ---------------------------------------------------------------- PNG, SVG, --format
def test_every_figure_is_written_as_png_and_svg(quick):
    out, paths = quick
    pngs = [p for p in paths if p.suffix == ".png"]
    svgs = [p for p in paths if p.suffix == ".svg"]
    assert [p.stem for p in pngs] == [p.stem for p in svgs] and len(pngs) >= 8
    for png in pngs:
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        assert (width, height) == (round(PAGE_SIZE[0] * PNG_DPI), round(PAGE_SIZE[1] * PNG_DPI)), png.name
    for svg in svgs:
        head = svg.read_text(encoding="utf-8")[:400]
        assert head.startswith("<?xml") and "<svg" in head, svg.name


def test_report_format_svg_through_the_cli(quick, monkeypatch):
    out, _ = quick
    # two pages (the files are what is tested, not every figure: test_every_figure_is_written_as_png_and_svg)
    monkeypatch.setattr(registry, "FIGURES", {n: FIGURES[n] for n in ("summary", "provenance")})
    got = CliRunner().invoke(main, ["report", str(out), "--format", "svg", "--force"])
    assert got.exit_code == 0, got.output
    listed = [Path(line) for line in got.output.split()]
    assert listed and all(p.suffix == ".svg" and p.exists() for p in listed)
    assert {p.stem for p in listed} >= {"summary", "provenance"}


def test_report_format_unknown_is_exit_2_naming_the_choices(quick):
    out, _ = quick
    key = (out / "report" / ".report-key").read_bytes()
    got = CliRunner().invoke(main, ["report", str(out), "--format", "pdf,tiff"])
    assert got.exit_code == 2
    assert "--format" in got.output and "'tiff'" in got.output
    assert "pdf, png, svg, html" in got.output
    assert (out / "report" / ".report-key").read_bytes() == key  # nothing redrawn
    with pytest.raises(ValueError, match=r"formats: 'jpeg' given; expected some of pdf, png, svg, html"):
        build_report(out, formats=("jpeg",))


# ---------------------------------------------------------------- show --out
@pytest.mark.parametrize("suffix, head", [(".svg", b"<?xml"), (".pdf", b"%PDF-"), (".png", b"\x89PNG")])
def test_show_writes_the_format_its_suffix_names(quick, tmp_path, suffix, head):
    out, _ = quick
    case_id = str(store.load(out).runs["case_id"].iloc[0])
    target = tmp_path / f"case{suffix}"
    got = CliRunner().invoke(main, ["show", str(out), case_id, "--out", str(target)])
    assert got.exit_code == 0, got.output
    assert got.output.strip() == str(target)
    assert target.read_bytes().startswith(head)
    assert [p.name for p in tmp_path.iterdir()] == [target.name]  # no temporary file left
    if suffix == ".pdf":
        assert case_id in pypdf.PdfReader(target).pages[0].extract_text()


def test_show_with_another_suffix_is_exit_2_and_writes_nothing(quick, tmp_path):
    out, _ = quick
    case_id = str(store.load(out).runs["case_id"].iloc[0])
    target = tmp_path / "case.txt"
    got = CliRunner().invoke(main, ["show", str(out), case_id, "--out", str(target)])
    assert got.exit_code == 2
    assert "--out" in got.output and "'.txt'" in got.output and ".png, .pdf, .svg" in got.output
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- no fork
@pytest.mark.slow  # a long trial (the slow tier)
def test_build_report_forks_nothing(quick):
    """The report is drawn in the calling process: no fork (``os.register_at_fork`` sees every
    ``os.fork``, including a fork-context process pool's)."""
    out, _ = quick
    forks: list[int] = []
    watching = [True]
    os.register_at_fork(before=lambda: forks.append(os.getpid()) if watching[0] else None)
    try:
        paths = build_report(out, formats=("pdf",), force=True)
    finally:
        watching[0] = False
    assert forks == []
    assert paths == [out / "report" / "report.pdf"]


# ---------------------------------------------------------------- text and labels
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
        assert text_width_in(["a\nlonger line"], 9.5) == pytest.approx(text_width_in(["longer line"], 9.5))
        assert text_width_in([], 9.5) == 0.0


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


@pytest.fixture(scope="module")
def gains_results(tmp_path_factory):
    """Three axes, one with long labels (whole gain mappings): 8 cases on a 5 s horizon."""
    study = study_from_mapping({
        "name": "labels", "simulation": {"t_end": 5.0, "dt_out": 0.05},
        "grid": {"gains": [{"a1": -0.5, "a2": -1, "a3": -2, "a4": -0.5}, {"a1": -1, "a2": -2, "a3": -4, "a4": -1}],
                 "engine.thrust": [45200, 45652], "aircraft.CY_dm": [0.0, 0.3]}})
    out = tmp_path_factory.mktemp("output") / "labels"
    run_study(study, out, jobs=1, backend="serial")
    return store.load(out)


def _assert_labels_on_page(name: str, fig) -> None:
    fig.set_dpi(PNG_DPI)
    canvas = FigureCanvasAgg(fig)  # the renderer of the PNGs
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
        titles = [c for c in ax.get_children()  # the left, centre and right titles
                  if isinstance(c, Text) and c not in ax.texts and c.get_text()]
        boxes += [(t.get_text(), t.get_window_extent(renderer)) for t in titles]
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
    from clfstudy.report.mapgrid import cell_table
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


# ---------------------------------------------------------------- the answer first
def test_first_page_and_index_lead_with_the_verdicts_and_the_outcome_table(quick):
    out, paths = quick
    pairs = store.load(out).pairs
    first = _pdf(quick).pages[0].extract_text()
    assert "does the design made on S hold on F" in first
    for cls in ("unconservative", "transfers", "conservative", "fails_on_both", "failed_run"):
        assert cls in first, cls
    assert first.index("unconservative") < first.index("runs by status")  # the answer before the counts
    assert "run outcomes, S (rows) x F (columns)" in first
    counts = pairs["verdict"].astype(object).value_counts()
    page = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert "Run outcomes: simplified (rows)" in page
    for cls, k in counts.items():  # each class's count stands in its row of the page's table
        assert f"<td class=\"t\">{cls}</td><td>{k}</td>" in page, cls
    assert (out / "report" / "verdict_map.png").exists()


def test_verdict_cells_are_the_class_shares_of_their_pairs():
    from clfstudy.report.verdictmap import cell_fractions
    frame = pd.DataFrame({"x": [0, 0, 0, 0, 1, 1, np.nan], "y": [0, 0, 0, 0, 0, 0, 0],
                          "verdict": ["transfers", "unconservative", "transfers", "fails_on_both", "unconservative", "unconservative",
                                      "transfers"]})
    cells = cell_fractions(frame)
    first = cells[cells["x"] == 0]
    assert list(first["verdict"]) == ["unconservative", "fails_on_both", "transfers"]  # the severity order
    assert list(first["k"]) == [1, 1, 2] and set(first["n"]) == {4}
    assert first["fraction"].sum() == pytest.approx(1.0)
    second = cells[cells["x"] == 1]
    assert list(second["verdict"]) == ["unconservative"] and second["fraction"].iloc[0] == 1.0
    assert cells["n"].groupby(cells["x"]).first().sum() == 6  # the unplaced pair is left out


def test_tracking_shares_and_jaccard_along_an_axis():
    from clfstudy.report.answer_along import along_values
    pairs = pd.DataFrame({"engine.thrust": [1.0, 1.0, 2.0, 2.0, 3.0],
                          "outcome_simplified": ["tracking", "tracking", "tracking", "lost", "lost"],
                          "outcome_full": ["tracking", "lost", "lost", "tracking", "departed"]})
    table = along_values(pairs, "engine.thrust")
    assert list(table["value"]) == [1.0, 2.0, 3.0] and list(table["n"]) == [2, 2, 1]
    assert list(table["track_simplified"]) == [1.0, 0.5, 0.0]
    assert list(table["track_full"]) == [0.5, 0.5, 0.0]
    assert table["jaccard"].iloc[0] == pytest.approx(0.5)   # {a, b} vs {a}
    assert table["jaccard"].iloc[1] == pytest.approx(0.0)   # disjoint sets
    assert np.isnan(table["jaccard"].iloc[2])               # nobody tracks
