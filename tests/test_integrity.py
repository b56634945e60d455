"""Damaged bytes never pass (issue 32): page checksums and file digests of every Parquet file
the store writes, checked by the resume scan, the check of a completed directory and the
readers; and the other integrity items of the issue (owned names, hard links, bounded
footers, the manifest's size)."""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import _cases

from clfstudy import store
from clfstudy.run.runner import run_study
from clfstudy.study import load_study

BATCH = 2


def _run(study, out, **kw):
    return run_study(study, out, backend="serial", batch_size=BATCH, case_fn=_cases.fake_case, **kw)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return load_study(_cases.write_study(tmp_path_factory.mktemp("study")))


@pytest.fixture(scope="module")
def reference(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "quick"
    _run(study, out)
    return out


@pytest.fixture(scope="module")
def interrupted_ref(study, tmp_path_factory):
    """Results interrupted (Ctrl-C) at case 4: two batches committed, the third to run."""
    out = tmp_path_factory.mktemp("interrupted") / "quick"

    def stop_at_4(case, **kw):
        if case.index == 4:
            raise KeyboardInterrupt
        return _cases.fake_case(case, **kw)

    assert run_study(study, out, backend="serial", batch_size=BATCH, case_fn=stop_at_4).interrupted
    return out


def _copy(src: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(src, out, symlinks=True)
    return out


def _flip(path: Path, offset: int, bit: int = 0) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 1 << bit
    path.write_bytes(bytes(data))


def _regions(path: Path) -> dict[str, list[int]]:
    """Byte offsets to damage: every few bytes of the pages, the first page header of each
    column chunk, and the footer (the Thrift metadata before its length and ``PAR1``)."""
    size = path.stat().st_size
    meta = pq.read_metadata(path)
    footer_len = int.from_bytes(path.read_bytes()[-8:-4], "little")
    footer_start = size - 8 - footer_len
    headers = sorted({int(meta.row_group(g).column(c).data_page_offset)
                      for g in range(meta.num_row_groups) for c in range(meta.num_columns)})
    pages = list(range(4, footer_start, max(1, (footer_start - 4) // 40)))
    footer = list(range(footer_start, size - 8, max(1, footer_len // 25)))
    return {"pages": pages, "page headers": headers[:12], "footer": footer}


def _scan(out: Path, study) -> set:
    rd = store.ResultsDir(out)
    done, _, _ = rd.prune_and_scan([c.case_id for c in study.cases], study.models)
    return done


def test_every_written_parquet_file_carries_page_checksums(reference):
    """The page CRC is on in every file the tool writes (the trajectory files and the tables):
    a flipped bit anywhere in the pages either fails the checked read or leaves every value
    as it was (a bit the decoder never uses), never another value; and most flips fail."""
    import pyarrow as pa

    files = [reference / "runs.parquet", reference / "pairs.parquet",
             *sorted((reference / "trajectories").rglob("*.parquet"))[:2]]
    for path in files:
        raw = path.read_bytes()
        want = pq.read_table(path, page_checksum_verification=True)
        footer_start = len(raw) - 8 - int.from_bytes(raw[-8:-4], "little")
        failed = unchanged = 0
        for offset in range(4, footer_start, max(1, footer_start // 60)):
            data = bytearray(raw)
            data[offset] ^= 1 << (offset % 8)
            try:
                got = pq.read_table(pa.BufferReader(bytes(data)), page_checksum_verification=True)
            except (pa.ArrowException, OSError):
                failed += 1
                continue
            assert got.equals(want), f"{path.name}: a flip at byte {offset} decoded to other values"
            unchanged += 1
        assert failed > 3 * unchanged, (path.name, failed, unchanged)


@pytest.mark.slow
@pytest.mark.parametrize("region", ["pages", "page headers", "footer"])
def test_a_flipped_bit_in_a_trajectory_part_makes_its_batch_run_again(study, interrupted_ref, tmp_path,
                                                                      region):
    """Each flip (bytes across the pages, the page headers, the footer) of a committed
    trajectory part of an interrupted directory: the resume scan drops that batch, never
    the others."""
    base = _copy(interrupted_ref, tmp_path)
    sound = _scan(_copy(interrupted_ref, tmp_path / "sound"), study)
    part = min((base / "trajectories" / "full").glob("part-*.parquet"))
    original = part.read_bytes()
    bid_cases = {study.cases[0].case_id, study.cases[1].case_id}
    assert bid_cases <= sound
    for offset in _regions(part)[region]:
        out = _copy(base, tmp_path / f"{region.replace(' ', '-')}-{offset}")
        target = out / part.relative_to(base)
        _flip(target, offset, bit=offset % 8)
        assert target.read_bytes() != original
        done = _scan(out, study)
        assert not (done & bid_cases), f"a flip at byte {offset} ({region}) passed the scan"
        assert done == sound - bid_cases
        shutil.rmtree(out)


def test_a_resumed_study_with_a_damaged_part_equals_the_uninterrupted_run(study, reference,
                                                                           interrupted_ref, tmp_path):
    """End to end: a flipped bit in a trajectory page and one in a pairs part's page header;
    the run warns, recomputes those batches and ends with tables identical to a run that was
    never interrupted (the promise "its batch runs again" is kept)."""
    out = _copy(interrupted_ref, tmp_path)
    part = min((out / "trajectories" / "full").glob("part-*.parquet"))
    chunk = pq.read_metadata(part).row_group(0).column(8)  # a float column (not case_id)
    _flip(part, int(chunk.data_page_offset) + int(chunk.total_compressed_size) // 2, bit=3)
    pairs = max((out / "parts").glob("pairs-*.parquet"))
    header = int(pq.read_metadata(pairs).row_group(0).column(6).data_page_offset)  # not case_id's
    _flip(pairs, header + 2, bit=1)
    summary = _run(study, out)
    assert summary.exit_code == 0
    got, want = _cases.tables(out), _cases.tables(reference)
    pd.testing.assert_frame_equal(got[0], want[0])
    pd.testing.assert_frame_equal(got[1], want[1])
    pd.testing.assert_frame_equal(got[2], want[2])


@pytest.mark.parametrize("name", ["runs.parquet", "pairs.parquet"])
def test_a_flipped_bit_in_a_complete_table_is_refused_by_load_and_rebuilt_by_run(study, reference,
                                                                                  tmp_path, name):
    base = _copy(reference, tmp_path)
    manifest = store.load(base).manifest
    regions = _regions(base / name)
    case_order = [c.case_id for c in study.cases]
    for region, offsets in regions.items():
        for offset in offsets:
            out = _copy(base, tmp_path / f"{region.replace(' ', '-')}-{offset}")
            _flip(out / name, offset, bit=(offset * 5) % 8)
            problem = store.ResultsDir(out).verify_complete(case_order, study.models, manifest)
            assert problem is not None and name in problem, (region, offset)
            results = store.load(out)
            with pytest.raises(store.ResultsError, match=rf"{name} is damaged"):
                _ = results.runs if name == "runs.parquet" else results.pairs
            shutil.rmtree(out)
    out = _copy(base, tmp_path / "rerun")
    _flip(out / name, regions["footer"][3])
    assert _run(study, out).exit_code == 0  # the study runs again
    got, want = _cases.tables(out), _cases.tables(reference)
    pd.testing.assert_frame_equal(got[0], want[0])
    pd.testing.assert_frame_equal(got[1], want[1])
    assert store.ResultsDir(out).verify_complete(case_order, study.models, store.load(out).manifest) is None


def test_a_flipped_bit_in_a_complete_trajectory_file_is_refused_by_the_reader(study, reference, tmp_path):
    out = _copy(reference, tmp_path)
    results = store.load(out)
    case = results.case_ids()[0]
    part = min((out / "trajectories" / "full").glob("part-*.parquet"))
    for offset in _regions(part)["footer"][::4] + _regions(part)["pages"][::8]:
        original = part.read_bytes()
        _flip(part, offset, bit=2)
        with pytest.raises(store.ResultsError, match=rf"{part.name} is damaged"):
            store.load(out).trajectories(case_id=case, model="full")
        case_order = [c.case_id for c in study.cases]
        problem = store.ResultsDir(out).verify_complete(case_order, study.models, results.manifest)
        assert problem is not None and part.name in problem
        part.write_bytes(original)
    assert len(store.load(out).trajectories(case_id=case, model="full"))


# --------------------------------------------------------------------------- R3, R6: the report's temp names
@pytest.fixture
def one_page(monkeypatch):
    """The report cut to its provenance page (where the files go is the question here)."""
    from clfstudy.report import registry

    monkeypatch.setattr(registry, "FIGURES", {"provenance": registry.FIGURES["provenance"]})


def _dead_pid() -> int:
    import subprocess

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    return dead.pid


def test_the_tools_temp_names_are_the_ones_tempfile_makes(tmp_path):
    import tempfile

    made = Path(tempfile.mkdtemp(prefix=f"{store.REPORT_TMP_PREFIX}{os.getpid()}-", dir=tmp_path))
    assert store.REPORT_TMP_RE.match(made.name)
    for name in (".report-notes", ".report-k9q2", ".report-2024-draft", ".report-12-abcdefghi"):
        assert not store.REPORT_TMP_RE.match(name)


@pytest.mark.slow
def test_a_users_report_dot_entry_survives_report_show_and_run(study, reference, tmp_path, one_page):
    """``report/.report-notes/thesis.tex`` is the user's: report, show, run and run --force
    leave it (issue 32, R3)."""
    from clfstudy.casework import show_case
    from clfstudy.report import build_report

    out = _copy(reference, tmp_path)
    notes = out / "report" / ".report-notes"
    notes.mkdir(parents=True)
    (notes / "thesis.tex").write_text("my thesis\n")
    stale = out / "report" / f".report-{_dead_pid()}-abcd_123"  # a killed report's: the tool's
    stale.mkdir()
    (stale / "summary.png").write_bytes(b"half")
    build_report(out)
    assert not stale.exists()
    show_case(out, store.load(out).case_ids()[0])
    _run(study, out)
    _run(study, out, force=True)
    assert (notes / "thesis.tex").read_text() == "my thesis\n"


def test_a_report_elsewhere_works_after_a_killed_one(reference, tmp_path, one_page):
    """A report drawn with ``--out O`` killed mid-drawing leaves the tool's temp names in O;
    the next report into O draws (issue 32, R6) and removes them."""
    from clfstudy.report import build_report

    out = _copy(reference, tmp_path)
    target = tmp_path / "elsewhere"
    build_report(out, out=target)
    pid = _dead_pid()
    tmp_dir = target / f".report-{pid}-x1y2z3_4"
    tmp_dir.mkdir()
    (tmp_dir / "provenance.png").write_bytes(b"half")
    tmp_key = target / f"..report-key.{pid}-0123abcd.tmp"
    tmp_key.write_text("{")
    paths = build_report(out, out=target, force=True)
    assert paths and all(p.exists() for p in paths)
    assert not tmp_dir.exists() and not tmp_key.exists()
    build_report(out, out=target)  # again, without --force


# --------------------------------------------------------------------------- R5: footers bounded
def test_a_small_file_that_would_decode_to_gigabytes_is_refused_from_its_footer(study, reference, tmp_path):
    """A trajectory file of about 100 KB with the right row count whose model column is one
    4 MiB string (dictionary encoded: each row decodes to the whole string): refused by name
    before any value is decoded; ``run`` finds the file is not the one written and runs the
    study again (issue 32, R5)."""
    import pyarrow as pa

    out = _copy(reference, tmp_path)
    case = store.load(out).case_ids()[0]
    part = min((out / "trajectories" / "full").glob("part-*.parquet"))
    n = pq.read_metadata(part).num_rows
    huge = "x" * (4 << 20)
    columns = {}
    for f in store.TRAJECTORY_SCHEMA:
        if f.name == "case_id":
            columns[f.name] = pa.array([case] * n, f.type)
        elif f.name == "model":
            columns[f.name] = pa.DictionaryArray.from_arrays(pa.array([0] * n, pa.int32()),
                                                             pa.array([huge])).cast(f.type)
        else:
            columns[f.name] = pa.nulls(n, f.type)
    pq.write_table(pa.table(columns, schema=store.TRAJECTORY_SCHEMA), part, compression="zstd",
                   compression_level=19)
    assert part.stat().st_size < 200_000
    with pytest.raises(store.ResultsError, match=rf"{part.name} is damaged \(column model .* may decode to"):
        store.load(out).trajectories(case_id=case, model="full")
    with pytest.raises(store.ResultsError, match=rf"{part.name} is damaged"):
        store.load(out).trajectories()
    problem = store.ResultsDir(out).verify_complete([c.case_id for c in study.cases], study.models,
                                                    store.load(out).manifest)
    assert problem is not None and part.name in problem


# --------------------------------------------------------------------------- R4: hard-linked snapshots
def _snapshot(src: Path, dst: Path) -> Path:
    """``cp -al``: the same tree, every file a hard link to the original's."""
    shutil.copytree(src, dst, copy_function=os.link, symlinks=True)
    return dst


def _contents(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("shared", [".session", ".lock"])
def test_a_hard_linked_snapshot_never_rewrites_the_originals_files(study, interrupted_ref, reference,
                                                                  tmp_path, shared):
    """A ``cp -al`` snapshot of an interrupted directory: ``parts/.session`` and a stale ``.lock``
    are shared with the original, so a run in the snapshot is refused naming the file; once
    the user removes it there, the run resumes in the snapshot, writing every file new and
    renaming it into place: the original's files keep their bytes (issue 32, R4)."""
    original = _copy(interrupted_ref, tmp_path / "original")
    if shared == ".lock":
        (original / ".lock").write_text("clfstudy run lock, pid 999999\n")  # a killed run's
    before = _contents(original)
    snap = _snapshot(original, tmp_path / "snap")
    name = snap / ("parts/.session" if shared == ".session" else ".lock")
    with pytest.raises(store.ResultsError, match=rf"{name} has 2 hard links .*remove"):
        _run(study, snap)
    assert _contents(original) == before
    for path in (snap / "parts/.session", snap / ".lock"):
        path.unlink(missing_ok=True)
    assert _run(study, snap).exit_code == 0
    assert _contents(original) == before
    got, want = _cases.tables(snap), _cases.tables(reference)
    pd.testing.assert_frame_equal(got[0], want[0])
    pd.testing.assert_frame_equal(got[2], want[2])


# --------------------------------------------------------------------------- R12, R13: the CLI
ESC = "\x1b[2J"


def test_control_characters_of_the_users_strings_never_reach_the_terminal(tmp_path):
    """A study path, ``--out`` and overrides with escape sequences: every line the CLI prints
    (progress, summary, errors, log lines) has them escaped (issue 32, R12)."""
    from click.testing import CliRunner

    from clfstudy.cli import main

    study = tmp_path / f"s{ESC}.yaml"
    study.write_text("name: tiny\ngrid:\n  aircraft.mass: [9200]\nsimulation: {t_end: 0.1, dt_out: 0.05}\n")
    out = tmp_path / f"o{ESC}"
    runs = [["run", str(study), "--out", str(out), "--no-report", "--backend", "serial", "-v"],
            ["run", str(study), "--out", str(out), "--no-report", "--backend", "serial", "--force"],
            ["run", str(study), "--out", str(tmp_path / "o2"), "--no-report", f"aircraft.ma{ESC}ss=9300"],
            ["run", str(study), "--out", str(tmp_path / "o3"), "--no-report", f"aircraft.mass={ESC}"],
            ["validate", str(tmp_path / f"none{ESC}.yaml")],
            ["report", str(tmp_path / f"none{ESC}")],
            ["report", str(out), "--out", str(out / f"r{ESC}")]]
    for args in runs:
        result = CliRunner().invoke(main, args)
        text = result.output + (result.stderr if result.stderr_bytes is not None else "")
        assert "\x1b" not in text, (args, text)
        assert "\\x1b" in text, (args, text)


def test_a_report_error_inside_run_is_bad_input_exit_2(study, reference, tmp_path, monkeypatch):
    """The report step of ``run`` refusing (a ``ResultsError``) exits 2 with its message, not
    "internal error" exit 3 (issue 32, R13)."""
    from click.testing import CliRunner

    import clfstudy.report
    from clfstudy.cli import main

    out = _copy(reference, tmp_path)
    study_file = _cases.write_study(tmp_path)

    def refuse(*args, **kwargs):
        raise store.ResultsError(f"{out}/runs.parquet is damaged (planted); run the same command again")

    monkeypatch.setattr(clfstudy.report, "build_report", refuse)
    result = CliRunner().invoke(main, ["run", str(study_file), "--out", str(out), "--backend", "serial"])
    assert result.exit_code == 2, result.output
    assert "runs.parquet is damaged (planted)" in result.stderr
    assert "internal error" not in result.stderr and "Traceback" not in result.stderr


# --------------------------------------------------------------------------- R8: the manifest's size
def test_a_long_description_is_refused_at_validate_with_the_cap(tmp_path):
    from clfstudy.study import StudyError
    from clfstudy.study.limits import MAX_DESCRIPTION_LENGTH

    path = tmp_path / "long.yaml"
    path.write_text(_cases.study_yaml().replace("description: a tiny test study",
                                                "description: " + "é" * (MAX_DESCRIPTION_LENGTH + 1)),
                    encoding="utf-8")
    with pytest.raises(StudyError, match=rf"description.*{MAX_DESCRIPTION_LENGTH + 1} characters, more than "
                                         rf"{MAX_DESCRIPTION_LENGTH}"):
        load_study(path)


def test_the_manifest_stores_non_ascii_text_as_utf8(tmp_path):
    """A description of non-ASCII text at the cap takes about its UTF-8 size in the manifest,
    not six bytes per character (issue 32, R8)."""
    from clfstudy.study.limits import MAX_DESCRIPTION_LENGTH

    path = tmp_path / "wide.yaml"
    text = "ü" * MAX_DESCRIPTION_LENGTH
    path.write_text(_cases.study_yaml().replace("description: a tiny test study", f"description: {text}"),
                    encoding="utf-8")
    out = tmp_path / "out"
    _run(load_study(path), out)
    raw = (out / "manifest.json").read_text(encoding="utf-8")
    assert store.load(out).manifest["description"] == text
    assert text in raw and "\\u00fc" not in raw  # two bytes a character, not six


# --------------------------------------------------------------------------- R7: diff of a "none" study
def test_diff_of_a_study_that_stores_no_samples_compares_the_recomputed_samples(tmp_path):
    """``diff`` of two runs of a ``trajectories: none`` study: the samples are computed again
    (bit for bit the stored ones of an ``all`` study), no UserWarning, every case compared
    with all its samples in common and no difference (issue 32, R7)."""
    import math
    import warnings

    from clfstudy.diff import diff
    from clfstudy.study import parse_study

    text = ("name: none\ngrid: {aircraft.mass: [9207, 9393]}\nsimulation: {t_end: 0.5, dt_out: 0.05}\n"
            "output: {trajectories: none}\n")
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert run_study(parse_study(text), out, backend="serial").exit_code == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = diff(a, b)
    frame = result.to_pandas()
    assert len(frame) == 2
    assert result.times_differ == 0
    assert all(c.n_common >= 11 and c.same_times for c in result.cases)  # 11 output times a run
    assert not math.isnan(result.largest) and result.largest == 0.0


# --------------------------------------------------------------------------- R10: the report's space
def test_the_free_space_check_counts_the_report(tmp_path, monkeypatch):
    """Free space for the results but not for the report ``run`` draws: refused before
    anything is written, the report named in the message (issue 32, R10)."""
    from collections import namedtuple

    from clfstudy.run import budget

    study = load_study(_cases.write_study(tmp_path))
    without = budget.disk_need(study.cases, study.models, n_batches=3) * budget.DISK_MARGIN
    assert budget.disk_need(study.cases, study.models, n_batches=3, report=True) - \
        budget.disk_need(study.cases, study.models, n_batches=3) == 2 * budget.REPORT_BYTES
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(budget.shutil, "disk_usage", lambda path: usage(10**12, 0, int(without) + 1))
    out = tmp_path / "out"
    with pytest.raises(store.ResultsError, match=r"the report, x1.1 margin\) but only"):
        _run(study, out)
    assert not out.exists()


def test_a_full_disk_while_run_draws_the_report_names_the_path_and_says_the_results_are_complete(
        reference, tmp_path, monkeypatch):
    import errno

    from click.testing import CliRunner

    import clfstudy.report
    from clfstudy.cli import main

    out = _copy(reference, tmp_path)
    study_file = _cases.write_study(tmp_path)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")  # (matplotlib's: no file name)

    monkeypatch.setattr(clfstudy.report, "build_report", full)
    result = CliRunner().invoke(main, ["run", str(study_file), "--out", str(out), "--backend", "serial"])
    assert result.exit_code == 3, result.output
    assert f"{out / 'report'}: no space left on the device" in result.stderr
    assert f"results are complete in {out}" in result.stderr and "clfstudy report" in result.stderr


# --------------------------------------------------------------------------- R14: links mid-run
@pytest.mark.parametrize("swapped", ["parts", "trajectories/full"])
def test_a_directory_swapped_for_a_link_mid_run_is_refused_at_the_commit(study, tmp_path, swapped):
    """After the first batch, ``parts/`` (or a model directory) is replaced by a link to a
    copy elsewhere (the same session token, so only the link itself can stop the commit):
    the next commit is refused naming it, and nothing is written into the link's target
    (issue 32, R14)."""
    out = tmp_path / "out"
    target = tmp_path / "target"

    def swap_at_2(case, **kw):
        if case.index == 2:
            inner = out / swapped
            shutil.copytree(inner, target)
            inner.rename(inner.with_name(inner.name + "-real"))
            inner.symlink_to(target, target_is_directory=True)
        return _cases.fake_case(case, **kw)

    with pytest.raises(store.ResultsError, match=rf"{out / swapped} is a symbolic link"
                                                 rf"{' or not a directory .it changed' if swapped == 'parts' else ''}"):
        run_study(study, out, backend="serial", batch_size=BATCH, case_fn=swap_at_2)
    assert sorted(p.name for p in target.iterdir()) == sorted(
        p.name for p in (out / (swapped + "-real")).iterdir()), "a file was written into the link's target"


# --------------------------------------------------------------------------- R15: what run would repair
def _manifest(out: Path) -> dict:
    import json

    return json.loads((out / "manifest.json").read_text())


def _write_manifest(out: Path, manifest: dict) -> None:
    import json

    (out / "manifest.json").write_text(json.dumps(manifest))


def test_a_deleted_trajectory_file_is_refused_by_the_reader(study, reference, tmp_path):
    out = _copy(reference, tmp_path)
    results = store.load(out)
    case = results.case_ids()[-1]  # in the last batch
    part = max((out / "trajectories" / "full").glob("part-*.parquet"))
    part.unlink()
    with pytest.raises(store.ResultsError, match=rf"{part.name} is damaged \(missing"):
        store.load(out).trajectories(case_id=case, model="full")
    with pytest.raises(store.ResultsError, match=rf"{part.name} is damaged \(missing"):
        store.load(out).trajectories()
    assert _run(study, out).exit_code == 0  # run repairs it (the study runs again)
    assert len(store.load(out).trajectories(case_id=case, model="full"))


@pytest.mark.parametrize("damage", ["trajectory case ids", "pairs case ids", "model zzz", "status"])
def test_foreign_values_are_refused_by_the_reader_even_without_digests(study, reference, tmp_path, damage):
    """The values are checked against the runs and the declared domains on their own (a
    directory whose manifest records no digests, as an older clfstudy wrote): foreign case ids
    in the trajectories or pairs, a model ``zzz``, an unknown status are refused; ``run``
    repairs each (issue 32, R15)."""
    import pyarrow as pa

    out = _copy(reference, tmp_path)
    manifest = _manifest(out)
    manifest.pop("digests", None)
    _write_manifest(out, manifest)
    if damage == "trajectory case ids":
        part = min((out / "trajectories" / "full").glob("part-*.parquet"))
        table = pq.read_table(part)
        table = table.set_column(0, "case_id", pa.array(["0123456789abcdef"] * table.num_rows))
        pq.write_table(table.cast(store.TRAJECTORY_SCHEMA), part)
        with pytest.raises(store.ResultsError, match="hold 1 case id.* the runs do not hold"):
            store.load(out).trajectories()
    else:
        name = "pairs.parquet" if damage == "pairs case ids" else "runs.parquet"
        table = pq.read_table(out / name)
        column, value = {"pairs case ids": ("case_id", "0123456789abcdef"), "model zzz": ("model", "zzz"),
                         "status": ("status", "exploded")}[damage]
        values = table.column(column).to_pylist()
        values[-1] = value
        table = table.set_column(table.schema.get_field_index(column), column, pa.array(values))
        pq.write_table(table, out / name)
        with pytest.raises(store.ResultsError, match=rf"{name} is damaged"):
            _ = store.load(out).pairs if name == "pairs.parquet" else store.load(out).runs
    assert _run(study, out).exit_code == 0  # run repairs it
    results = store.load(out)
    assert len(results.runs) and len(results.trajectories())


@pytest.mark.parametrize("entry, value", [("output", []), ("trajectory_rows", [1, 2]), ("models", ["zzz"]),
                                          ("models", {"full": 1}), ("n_cases", "6")])
def test_a_manifest_entry_of_the_wrong_kind_is_refused_by_load_and_repaired_by_run(
        study, reference, tmp_path, entry, value):
    out = _copy(reference, tmp_path)
    manifest = _manifest(out)
    manifest[entry] = value
    _write_manifest(out, manifest)
    with pytest.raises(store.ResultsError, match=r"manifest.json is damaged \(its "):
        store.load(out)
    assert _run(study, out).exit_code == 0
    assert len(store.load(out).runs) == len(study.cases) * len(study.models)
