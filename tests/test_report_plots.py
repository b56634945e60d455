"""The plots a study needs: overlays along an axis, the thrust and wind panels and markers of the case
pages, captions in words, the case table of index.html, and a report drawn elsewhere (``--out``)."""
from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

from click.testing import CliRunner
import numpy as np
import pandas as pd
import pypdf
import pytest

from clfstudy import store
from clfstudy.cli import main
from clfstudy.report import FIGURES, ROLES, build_report, find_axes, make_context, registry
from clfstudy.report.context import ReportContext
from clfstudy.report.overlay import fixed_keys, overlay_cases
from clfstudy.run.runner import run_study
from clfstudy.study import study_from_mapping
from clfstudy.trajectory import MODELS

SHORT = {"t_end": 4.0, "dt_out": 0.05}
STEP = [[0, 45200], [2.0, 33900]]  # a partial engine failure at 2 s: dP saturates soon after
GUST = {"t_start": 1.0, "duration": 1.5}


def _markers(ax, kind: str) -> list:
    return [a for a in ax.get_children() if a.get_gid() == f"marker:{kind}"]


@pytest.fixture(scope="module")
def failure(tmp_path_factory):
    """An engine failure at 2 s, with and without the stabilizer's lift: 2 cases, both models."""
    study = study_from_mapping({"name": "failure", "base": {"engine": {"schedule": STEP}},
                                "grid": {"aircraft.CY_dm": [0.0, 0.3]}, "simulation": SHORT})
    out = tmp_path_factory.mktemp("plots") / "failure"
    run_study(study, out, jobs=1, backend="serial")
    return out


@pytest.fixture(scope="module")
def gust(tmp_path_factory):
    """A 1 - cos gust from 1 s to 2.5 s, down and up: 2 cases."""
    study = study_from_mapping({"name": "gust", "base": {"atmosphere": {"gust": GUST}},
                                "grid": {"atmosphere.gust.w_max": [-2.0, 2.0]}, "simulation": SHORT})
    out = tmp_path_factory.mktemp("plots") / "gust"
    run_study(study, out, jobs=1, backend="serial")
    return out


@pytest.fixture(scope="module")
def failure_report(failure):
    return build_report(failure, strict=True, force=True)


# ---------------------------------------------------------------- case pages
def test_engine_failure_case_page_has_the_thrust_panel_and_the_markers(failure):
    ctx = make_context(store.load(failure))
    fig = FIGURES["case_nominal"](ctx)
    by_title = {ax.get_title(): ax for ax in fig.axes}
    thrust = by_title["thrust P(t) (the schedule)"]
    (step,) = [ln for ln in thrust.get_lines() if ln.get_label() == "thrust P"]
    # the schedule's thrust in kN, held to t_end
    assert np.allclose(step.get_xdata(), [0.0, 2.0, SHORT["t_end"]])
    assert np.allclose(step.get_ydata(), [45.2, 33.9, 33.9])
    assert not any(t.startswith("wind") for t in by_title)  # still air: no wind panel
    time_panels = [ax for ax in fig.axes if ax.get_xlabel() == "t [s]"]
    assert len(time_panels) == 11  # ten trajectory panels and the thrust panel
    for ax in time_panels:
        (line,) = _markers(ax, "thrust step")
        assert np.allclose(line.get_xdata(), 2.0)
    runs = ctx.runs[ctx.runs["case_id"] == ctx.roles["nominal"]]
    onsets = runs["t_first_limit"].to_numpy(dtype=float)
    assert np.isfinite(onsets).all() and (onsets > 2.0).all()  # the failure drives dP to its limit
    onset_lines = _markers(time_panels[0], "first limit")
    assert sorted(float(ln.get_xdata()[0]) for ln in onset_lines) == sorted(onsets)
    texts = [t.get_text() for t in thrust.texts]
    assert any("thrust step 45.2→33.9 kN" in t for t in texts) and any("first limit" in t for t in texts)


def test_gust_case_page_has_the_wind_panels_and_the_gust_window(gust):
    res = store.load(gust)
    ctx = make_context(res)
    fig = FIGURES["case_nominal"](ctx)
    by_title = {ax.get_title(): ax for ax in fig.axes}
    assert "thrust P(t) (the schedule)" not in by_title  # a constant thrust: no thrust panel
    wind = by_title["wind: u_g (headwind), w_g (up)"]
    traj = ctx.trajectories(ctx.roles["nominal"])
    first = traj[traj["model"].astype(object) == MODELS[0]]
    lines = {ln.get_label(): ln for ln in wind.get_lines()}
    assert np.array_equal(lines["w_g"].get_ydata(), first["w_g"].to_numpy(dtype=float))
    assert np.array_equal(lines["u_g"].get_ydata(), first["u_g"].to_numpy(dtype=float))
    w = first["w_g"].to_numpy(dtype=float)
    t = first["t"].to_numpy(dtype=float)
    assert np.all(w[(t < GUST["t_start"]) | (t > GUST["t_start"] + GUST["duration"])] == 0.0)
    assert np.abs(w).max() > 1.9  # the 2 m/s peak, sampled near mid-gust
    alpha_a = by_title["aerodynamic α_a (with the wind)"]
    assert len(alpha_a.get_lines()) == len(MODELS)
    for ax in (a for a in fig.axes if a.get_xlabel() == "t [s]"):
        (span,) = _markers(ax, "gust window")
        xs = span.get_patch_transform().transform(span.get_path().vertices)[:, 0]  # data x
        assert np.isclose(xs.min(), GUST["t_start"]) and np.isclose(xs.max(), 2.5)
        assert not _markers(ax, "thrust step")


# ---------------------------------------------------------------- overlays
def test_overlay_draws_one_line_per_value_from_the_stored_trajectories(failure):
    ctx = make_context(store.load(failure))
    fig = FIGURES["overlay_1"](ctx)
    assert FIGURES["overlay_2"](ctx) is None  # one numeric axis
    panels = [ax for ax in fig.axes if ax.get_xlabel() == "t [s]" or ax.get_title().endswith("model")]
    titles = {ax.get_title() for ax in panels}
    assert titles == {f"{what}, {m} model" for m in MODELS
                      for what in ("pitch attitude θ", "pitch angle", "nozzle δP", "stabilizer δm")}
    cases = overlay_cases(ctx, ctx.axes["aircraft.CY_dm"])
    assert [k for k, _ in cases] == [0.0, 0.3]
    by_title = {ax.get_title(): ax for ax in panels}
    for model in MODELS:
        ax = by_title[f"nozzle δP, {model} model"]
        drawn = [ln for ln in ax.get_lines() if ln.get_label().startswith("aircraft.CY_dm")]
        assert len(drawn) == 2 and drawn[0].get_color() != drawn[1].get_color()
        for line, (_, cid) in zip(drawn, cases):
            traj = ctx.trajectories(cid)
            g = traj[traj["model"].astype(object) == model]
            assert np.allclose(line.get_ydata(), np.degrees(g["dP"].to_numpy(dtype=float)))
    bars = [ax for ax in fig.axes if ax.get_ylabel() == "aircraft.CY_dm [1/rad]"]
    assert len(bars) == 1  # the colour bar names the axis


def _grid_context(columns: dict) -> ReportContext:
    """A context over a table of cases only (the selection needs nothing else)."""
    grid = pd.MultiIndex.from_product(list(columns.values()), names=list(columns)).to_frame(index=False)
    grid.insert(0, "case_id", [f"c{i}" for i in range(len(grid))])
    return ReportContext(results=None, runs=grid.iloc[0:0], pairs=None, cases=grid, axes=find_axes(grid),
                         plot_axes=tuple(columns), roles={}, manifest={}, study=None, study_text="",
                         name="grid", description="", models=MODELS, tolerances={}, channels=())


def test_overlay_holds_the_other_axes_at_their_nominal_value_else_the_first():
    ctx = _grid_context({"aircraft.mass": [9207.0, 9300.0, 9393.0], "engine.thrust": [40000.0, 41000.0],
                         "aircraft.CY_dm": [0.0, 0.3, 0.6]})
    mass, thrust, cy = (ctx.axes[n] for n in ("aircraft.mass", "engine.thrust", "aircraft.CY_dm"))
    # 9300 kg and CY_dm 0.3 are the nominal data set's; neither thrust is, so the first
    assert fixed_keys(ctx, thrust) == {"aircraft.mass": 9300.0, "aircraft.CY_dm": 0.3}
    chosen = overlay_cases(ctx, thrust)
    assert [k for k, _ in chosen] == [40000.0, 41000.0]
    for key, cid in chosen:
        row = ctx.case_row(cid)
        assert (row["aircraft.mass"], row["engine.thrust"], row["aircraft.CY_dm"]) == (9300.0, key, 0.3)
    assert [k for k, _ in overlay_cases(ctx, mass)] == [9207.0, 9300.0, 9393.0]
    assert {ctx.case_row(c)["engine.thrust"] for _, c in overlay_cases(ctx, cy)} == {40000.0}


class _Trajectories:
    """A results stand-in that serves synthetic trajectories and records which cases were read."""

    def __init__(self, cases: pd.DataFrame):
        self.cases, self.read = cases, []

    def trajectories(self, case_id, columns=None):
        ids = [case_id] if isinstance(case_id, str) else list(case_id)
        self.read += ids
        t = np.linspace(0.0, 1.0, 5)
        frames = [pd.DataFrame({"case_id": cid, "model": m, "t": t, "theta": t * k, "pitch": 0.87 + 0 * t,
                                "dP": -t * k, "dm": 0 * t})
                  for cid, k in zip(ids, np.arange(len(ids)) + 1.0) for m in MODELS]
        return pd.concat(frames, ignore_index=True)


def test_overlay_of_a_long_axis_reads_and_draws_a_bounded_number_of_cases():
    from clfstudy.report.overlay import MAX_LINES, fig_overlay

    ctx = _grid_context({"aircraft.mass": list(np.linspace(9000.0, 9600.0, 30))})
    ctx.results = _Trajectories(ctx.cases)
    ctx.runs = pd.DataFrame({"case_id": np.repeat(ctx.cases["case_id"].to_numpy(), 2),
                             "model": MODELS * len(ctx.cases), "status": "completed"})
    fig = fig_overlay(ctx, index=0)
    read = set(ctx.results.read)
    assert len(read) == MAX_LINES  # only the cases drawn are read, each once
    masses = sorted(ctx.case_row(c)["aircraft.mass"] for c in read)
    assert masses[0] == 9000.0 and masses[-1] == 9600.0  # both ends of the axis
    panel = next(ax for ax in fig.axes if ax.get_title() == f"nozzle δP, {MODELS[0]} model")
    assert len([ln for ln in panel.get_lines() if ln.get_label().startswith("aircraft.mass")]) == MAX_LINES


# ---------------------------------------------------------------- captions, PDF, HTML
def test_pdf_pages_and_html_captions_are_words(failure, failure_report):
    pdf = next(p for p in failure_report if p.suffix == ".pdf")
    text = "\n".join(page.extract_text() for page in pypdf.PdfReader(pdf).pages)
    assert "Trajectories along aircraft.CY_dm" in text
    assert "Case page: the nominal case" in text
    assert "thrust P(t) (the schedule)" in text
    names = [p.stem for p in failure_report if p.suffix == ".png"]
    assert "overlay_1" in names
    page = (failure / "report" / "index.html").read_text(encoding="utf-8")
    parsed = _parse(page)
    ctx = make_context(store.load(failure))
    assert parsed.captions == [registry.caption(ctx, n) for n in names]
    assert not set(parsed.captions) & set(FIGURES)  # no slug as a caption
    assert parsed.captions[names.index("overlay_1")].startswith("Trajectories along aircraft.CY_dm")


class _Page(HTMLParser):
    """The figure captions, the case table's headings, rows and links, the filter box, every src."""

    def __init__(self):
        super().__init__()
        self.captions, self.head, self.rows, self.srcs = [], [], [], []
        self.filter = False
        self._in = {"figcaption": False, "cases": 0, "th": False, "td": False}
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "div" and a.get("id") == "cases":
            self._in["cases"] = 1
        elif tag == "div" and self._in["cases"]:
            self._in["cases"] += 1
        if tag == "input" and a.get("id") == "filter":
            self.filter = True
        if "src" in a:
            self.srcs.append(a["src"])
        if tag in ("figcaption", "th", "td"):
            self._in[tag], self._text = True, []
        if self._in["cases"] and tag == "tr":
            self.rows.append({"cells": [], "links": []})
        if self._in["cases"] and tag == "a":
            self.rows[-1]["links"].append(a["href"])

    def handle_endtag(self, tag):
        text = "".join(self._text).strip()
        if tag == "figcaption":
            self.captions.append(text)
        elif tag == "th" and self._in["cases"]:
            self.head.append(text)
        elif tag == "td" and self._in["cases"]:
            self.rows[-1]["cells"].append(text)
        elif tag == "div" and self._in["cases"]:
            self._in["cases"] -= 1
        if tag in ("figcaption", "th", "td"):
            self._in[tag] = False

    def handle_data(self, data):
        if any(self._in[t] for t in ("figcaption", "th", "td")):
            self._text.append(data)


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


def test_index_case_table_has_the_verdict_columns_links_and_a_filter(failure, failure_report):
    page = _parse((failure / "report" / "index.html").read_text(encoding="utf-8"))
    res = store.load(failure)
    for column in ("aircraft.CY_dm", "outcome simplified", "outcome full", "transfer", "verdict",
                   "bounded", "equivalent", "adequate", "B1", "B2", "pages"):
        assert column in page.head, column
    rows = [r for r in page.rows if r["cells"]]  # the heading row has no td
    assert len(rows) == len(res.pairs)
    col = {name: page.head.index(name) for name in page.head}
    pairs = res.pairs.set_index("case_id")
    for row in rows:
        cid = row["cells"][col["case id"]]
        assert row["cells"][col["verdict"]] == pairs.loc[cid, "verdict"]
        assert row["cells"][col["outcome full"]] == pairs.loc[cid, "outcome_full"]
        assert row["cells"][col["adequate"]] == ("yes" if pairs.loc[cid, "adequate"] else "no")
    ctx = make_context(res)
    linked = {}
    for row in rows:
        for href in row["links"]:
            assert (failure / "report" / href).is_file(), href  # every link resolves to a file
            linked.setdefault(row["cells"][col["case id"]], []).append(href)
    assert linked == {cid: [f"case_{r}.png" for r, c in ctx.roles.items() if c == cid]
                      for cid in set(ctx.roles.values())}
    assert page.filter
    assert all(src.startswith("data:image/png;base64,") for src in page.srcs)  # nothing fetched


# ---------------------------------------------------------------- --out
def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def few_figures(monkeypatch):
    """Two pages of the registry (what --out draws is the same code as the full report)."""
    monkeypatch.setattr(registry, "FIGURES", {n: FIGURES[n] for n in ("summary", "overlay_1")})


def test_report_out_draws_elsewhere_and_leaves_the_results_unchanged(gust, tmp_path, few_figures):
    build_report(gust, formats=("png",), strict=True)  # the first report, in gust/report
    before, manifest = _snapshot(gust), (gust / store.MANIFEST_FILE).read_bytes()
    other = tmp_path / "other"
    result = CliRunner().invoke(main, ["report", str(gust), "--out", str(other), "--format", "pdf,html"])
    assert result.exit_code == 0, result.output
    assert {p.name for p in other.iterdir()} == {"report.pdf", "index.html", ".report-key"}
    assert _snapshot(gust) == before and (gust / store.MANIFEST_FILE).read_bytes() == manifest
    assert not (gust / store.LOCK_FILE).exists()
    # an earlier report directory of the tool's is accepted: unchanged, then redrawn with --force
    again = CliRunner().invoke(main, ["report", str(gust), "--out", str(other), "--format", "pdf,html"])
    assert again.exit_code == 0 and "unchanged" in again.output
    assert {str(other / "report.pdf"), str(other / "index.html")} <= set(again.output.split())
    forced = CliRunner().invoke(main, ["report", str(gust), "--out", str(other), "--force", "--format", "png"])
    assert forced.exit_code == 0, forced.output
    assert (other / "overlay_1.png").is_file()
    assert _snapshot(gust) == before


@pytest.mark.parametrize("where", ["foreign", "file", "inside", "results"])
def test_report_out_refuses_anything_but_a_new_empty_or_report_directory(gust, tmp_path, where):
    target = {"foreign": tmp_path / "mine", "file": tmp_path / "notes.txt",
              "inside": gust / "elsewhere", "results": gust}[where]
    if where == "foreign":
        target.mkdir()
        (target / "thesis.tex").write_text("mine")
    elif where == "file":
        target.write_text("mine")
    before = _snapshot(gust)
    kept = _snapshot(tmp_path)
    result = CliRunner().invoke(main, ["report", str(gust), "--out", str(target)])
    assert result.exit_code == 2, result.output
    assert "--out" in result.output and str(target) in result.output
    assert _snapshot(gust) == before and _snapshot(tmp_path) == kept
    assert not (gust / "elsewhere").exists()


def test_report_out_reads_the_results_under_their_lock(gust, tmp_path, monkeypatch):
    seen = []
    def probe(ctx) -> None:  # could a run take the results now? (it would wait, here 0 s)
        try:
            store.RunLock(gust, wait_s=0).acquire().release()
            seen.append(False)
        except store.ResultsError:
            seen.append(True)

    monkeypatch.setattr(registry, "FIGURES", {"probe": probe, "case_nominal": FIGURES["case_nominal"]})
    build_report(gust, out=tmp_path / "locked", formats=("pdf",), strict=True)
    assert seen == [True]  # held (shared, as by a report) while the figures read the trajectories
    assert not store.RunLock.held(gust)
    with store.RunLock(gust):  # a run in progress: refused, nothing drawn
        with pytest.raises(store.ResultsError, match="in use by a clfstudy run"):
            build_report(gust, out=tmp_path / "busy", formats=("pdf",))
    assert not (tmp_path / "busy").exists()


def test_role_words_cover_every_case_page():
    assert {registry.caption(_grid_context({"aircraft.mass": [9300.0, 9400.0]}), f"case_{r}")
            for r in ROLES} == {f"Case page: {w}" for w in ROLES.values()}
