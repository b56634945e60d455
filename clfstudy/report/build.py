"""The entry point :func:`build_report`: the unchanged-report short cut, then the drawing.

A report whose key (:data:`KEY_FILE`: the results' manifest entries and file stamps, the
axes, the formats, the report's code) matches the one it was drawn from is not drawn again.
That check needs the store and nothing of the drawing: this module imports matplotlib and
the figures (:mod:`.registry`, :mod:`.context`) only when it draws, so that an unchanged
report costs Python's start-up and the store, not the plotting libraries.
"""
from __future__ import annotations

from contextlib import contextmanager
import errno
import hashlib
import json
import logging
import os
from pathlib import Path
import re
import shutil
import tempfile
from typing import Any, Iterator, Sequence

from .. import store
from ..run.recompute import load_results
from ..version import __version__

__all__ = ["FORMATS", "DEFAULT_FORMATS", "PDF_NAME", "HTML_NAME", "KEY_FILE", "build_report", "source_hash",
           "preload", "is_report_dir", "check_out"]

log = logging.getLogger(__name__)


FORMATS = ("pdf", "png", "svg", "html")
"""Output formats of :func:`build_report`: ``report/report.pdf``, ``report/<name>.png``,
``report/<name>.svg``, ``report/index.html``."""
DEFAULT_FORMATS = ("pdf", "png", "html")
"""What :func:`build_report` writes unless told otherwise."""


def preload() -> None:
    """Import the drawing (matplotlib and the figures) now, e.g. in a thread while a study
    writes its results, so that :func:`build_report` starts drawing at once."""
    from . import context, output, registry  # noqa: F401


def source_hash() -> str:
    """A hash of the report's code (a change redraws an unchanged study's report)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


PDF_NAME = "report.pdf"
HTML_NAME = "index.html"
KEY_FILE = store.REPORT_KEY_FILE
"""Hidden file of the report directory: what the report was drawn from.  A report whose key
matches (same results, axes, formats and report code) is not drawn again."""


_REPORT_ENTRY = re.compile(r"^[A-Za-z0-9_-]+\.(?:png|svg)$")
"""Names the report writes beside :data:`PDF_NAME`, :data:`HTML_NAME` and :data:`KEY_FILE`: a
figure's PNG or SVG; and the temp names of a drawing that was interrupted
(:data:`clfstudy.store.names.REPORT_TMP_RE`, :data:`~clfstudy.store.names.REPORT_FILE_TMP_RE`)."""
_READ_ONLY = (errno.EACCES, errno.EPERM, errno.EROFS)


def is_report_dir(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a directory of a report drawn by this tool: a readable :data:`KEY_FILE`
    and nothing but the report's own files (never a link)."""
    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        return False
    try:
        stored = json.loads((path / KEY_FILE).read_text(encoding="utf-8"))
        names = os.listdir(path)
    except (OSError, ValueError):
        return False
    if not isinstance(stored, dict) or "key" not in stored or not isinstance(stored.get("files"), list):
        return False
    return all(n in (PDF_NAME, HTML_NAME, KEY_FILE) or _REPORT_ENTRY.match(n)
               or store.REPORT_TMP_RE.match(n) or store.REPORT_FILE_TMP_RE.match(n) for n in names)


def check_out(results_dir: str | os.PathLike, out: str | os.PathLike) -> Path:
    """The directory a report of ``results_dir`` may be drawn into instead of its ``report/``.

    ``out`` must not exist yet (it is created when the drawing starts), be an empty directory,
    or be a directory of an earlier report (:func:`is_report_dir`); it must lie outside
    ``results_dir``, which the report never writes to.

    Raises
    ------
    ValueError
        Naming ``out`` and what to give instead.
    """
    target = Path(out)
    source = Path(results_dir).resolve()
    where = target.resolve()
    if where == source or source in where.parents:
        raise ValueError(f"out: {out} is inside the results directory {results_dir}, which a report "
                         f"drawn elsewhere never writes to; give a directory outside it, or leave out "
                         f"--out to draw into {Path(results_dir) / store.REPORT_DIR}")
    if target.is_symlink():
        raise ValueError(f"out: {out} is a symbolic link (never followed); give a new directory")
    if target.exists():
        if not target.is_dir():
            raise ValueError(f"out: {out} is not a directory; give a new directory or an earlier "
                             f"report's")
        if any(target.iterdir()) and not is_report_dir(target):
            raise ValueError(f"out: {out} holds files that are not a clfstudy report (no {KEY_FILE}); "
                             f"give a new directory, an empty one, or an earlier report's")
    return target


@contextmanager
def _read_lock(results_dir: Path) -> Iterator[None]:
    """The results directory's run lock, held while its tables and trajectories are read (no run
    starts or writes meanwhile).  A directory nobody may write to is read without it: no run can
    take its lock there either."""
    try:
        lock = store.RunLock(results_dir, shared=True).acquire()  # beside other reports
    except OSError as exc:
        if isinstance(exc, store.ResultsError) or exc.errno not in _READ_ONLY:
            raise
        log.info("%s is read-only: read without its lock", results_dir)
        yield
        return
    try:
        yield
    finally:
        lock.release()


def _check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    out = tuple(dict.fromkeys(formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ValueError(f"formats: {', '.join(map(repr, bad)) or 'nothing'} given; "
                         f"expected some of {', '.join(FORMATS)}")
    return out


def _report_key(results_dir: Path, axes: Sequence[str] | None, formats: Sequence[str], *,
                source: bool = False) -> str:
    parts: dict = {"version": __version__, "code": source_hash(), "axes": list(axes or []),
                   "formats": list(formats)}
    if source:  # a report drawn elsewhere: which results it shows
        parts["source"] = str(results_dir.resolve())
    try:  # what the results are; not the manifest's other entries (e.g. the report's files)
        manifest = json.loads((results_dir / store.MANIFEST_FILE).read_text(encoding="utf-8"))
        parts["results"] = {k: manifest.get(k) for k in
                            ("study_hash", "code", "status", "finished", "counts", "sessions")}
    except (OSError, ValueError):
        parts["results"] = None
    for name in (store.RUNS_FILE, store.PAIRS_FILE, store.STUDY_FILE, store.BOUNDARY_FILE,
                 store.SENSITIVITY_FILE, store.SEARCH_FILE):
        path = results_dir / name
        if path.exists():
            st = path.stat()
            parts[name] = [st.st_size, st.st_mtime_ns]
    # the trajectories (and parts) the case pages are drawn from: every file's size and time
    rd = store.ResultsDir(results_dir)
    parts["files"] = sorted([str(p.relative_to(results_dir)), *_stamp(p)] for _, _, p in rd.part_files())
    return json.dumps(parts, sort_keys=True, default=str)


def _stamp(path: Path) -> list[int]:
    try:
        st = path.stat()
    except OSError:
        return [-1, -1]
    return [st.st_size, st.st_mtime_ns]


def _unchanged(out_dir: Path, key: str) -> list[Path] | None:
    """The files of a report drawn from the same key, if they are all there."""
    try:
        stored = json.loads((out_dir / KEY_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if stored.get("key") != key:
        return None
    paths = [out_dir / f for f in stored.get("files", [])]
    return paths if paths and all(p.exists() for p in paths) else None


def build_report(results_dir: str | os.PathLike, *, axes: Sequence[str] | None = None,
                 formats: Sequence[str] = DEFAULT_FORMATS, strict: bool = False,
                 force: bool = False, study: Any = None,
                 out: str | os.PathLike | None = None) -> list[Path]:
    """Draw the report of a results directory.

    The figures are drawn one after the other in this process (:mod:`.output`).

    Parameters
    ----------
    results_dir : path
        A results directory (:func:`clfstudy.store.load`).
    axes : sequence of str, optional
        The axes of the maps: x, then y and facets (one to three names of the study's
        axes, e.g. ``["aircraft.mass", "engine.thrust"]``); default the first two.
    formats : sequence of {"pdf", "png", "svg", "html"}
        What to write (:data:`FORMATS`; default :data:`DEFAULT_FORMATS`).  The PDF is
        vector with selectable text; the HTML page embeds the PNG drawings.
    strict : bool
        Raise when a figure fails instead of drawing a page that says so.
    force : bool
        Draw even when the report was drawn from the same results, axes and formats
        already (otherwise those files are returned as they are).
    study : clfstudy.study.Study, optional
        The study of the results, when the caller has it (spares parsing ``study.yaml``
        again); ignored unless its hash is the one of the results.
    out : path, optional
        Draw into this directory instead of ``results_dir/report`` (e.g. with other
        ``axes``, keeping the first report): a new directory (created), an empty one or an
        earlier report's (:func:`check_out`), outside ``results_dir``.  The results are then
        read under their run lock (:class:`clfstudy.store.RunLock`: no run writes meanwhile)
        and nothing is written into ``results_dir``.

    Returns
    -------
    list of Path
        ``report/report.pdf`` (one page per drawn figure, in :data:`.registry.FIGURES` order),
        ``report/<name>.png`` per drawn figure, ``report/<name>.svg`` likewise, then
        ``report/index.html`` (each when its format is asked for).  Files are written into
        a temporary directory and moved into place one by one (each replace is atomic);
        PNGs and SVGs of registry figures not drawn this time are removed.

    Raises
    ------
    ValueError
        Unknown ``axes`` or ``formats``; an ``out`` that is not a new, empty or report directory.
    clfstudy.store.ResultsError
        ``results_dir`` is not a results directory or holds no runs; with ``out``, a run
        holds its lock.
    RuntimeError
        With ``strict``, a figure that failed.
    """

    formats = _check_formats(formats)
    if out is None:
        return _draw(results_dir, None, axes=axes, formats=formats, strict=strict, force=force,
                     study=study)
    target = check_out(results_dir, out)
    if not store.ResultsDir(results_dir).owned():
        store.load(results_dir)  # says why it is not a results directory; the lock would make it one
    with _read_lock(Path(results_dir)):
        return _draw(results_dir, target, axes=axes, formats=formats, strict=strict, force=force,
                     study=study)


def _draw(results_dir: str | os.PathLike, target: Path | None, *, axes: Sequence[str] | None,
          formats: tuple[str, ...], strict: bool, force: bool, study: Any) -> list[Path]:
    """:func:`build_report` into ``target`` (None: the results' ``report/``)."""
    results = load_results(results_dir)
    if target is not None:  # elsewhere: the caller holds the results' lock; nothing is written there
        return _build(results, target, target, axes=axes, formats=formats, strict=strict, force=force,
                      study=study)
    # the directory's lock, shared: reports side by side, never beside a run's writes
    with results.dir.reporting() as study_hash:
        root = Path(results.path)
        paths = _build(results, root / store.REPORT_DIR, root, axes=axes, formats=formats, strict=strict,
                       force=force, study=study)
        results.dir.record_report(paths, study_hash=study_hash)
    return paths


def _build(results: Any, out_dir: Path, root: Path, *, axes: Sequence[str] | None,
           formats: Sequence[str], strict: bool, force: bool, study: Any) -> list[Path]:
    """:func:`build_report` into ``out_dir`` once the lock is held (``root``: the directory that
    every written file lies inside, with no link on the way)."""
    elsewhere = out_dir != Path(results.path) / store.REPORT_DIR
    key = _report_key(Path(results.path), axes, formats, source=elsewhere)
    if not force and (same := _unchanged(out_dir, key)) is not None:
        # the same results, axes and formats were drawn (and the axes validated) already
        log.info("report of %s unchanged: not redrawn", results.path)
        return same
    from . import registry
    from .context import make_context
    from .html import write_index
    from .output import draw_figures

    ctx = make_context(results, axes=axes, study=study)
    ctx.preload(list(ctx.roles.values()))  # the case pages' trajectories, read once
    if elsewhere:
        out_dir.mkdir(parents=True, exist_ok=True)
        store.remove_report_temps(out_dir)  # those of a report killed there
    else:
        store.ResultsDir(root).make_dir(out_dir)
    # no key while drawing (an interrupted drawing is drawn again), but still the mark of a
    # report directory, so that --out accepts it next time
    store.write_bytes_atomic(json.dumps({"key": None, "files": []}).encode(), out_dir / KEY_FILE,
                             root=root)
    tmp = Path(tempfile.mkdtemp(prefix=f"{store.REPORT_TMP_PREFIX}{os.getpid()}-", dir=out_dir))
    try:
        drawn = draw_figures(
            ctx, registry.FIGURES, tmp, formats=[f for f in formats if f != "html"],
            pdf_name=PDF_NAME, keep_png="html" in formats, strict=strict,
            metadata={"Title": f"clfstudy report: {ctx.name}", "Creator": f"clfstudy {__version__}",
                      "Subject": ctx.description or ctx.name})
        produced: list[str] = []
        if "pdf" in formats:
            produced.append(PDF_NAME)
        for kind in ("png", "svg"):
            if kind in formats:
                produced += [f"{n}.{kind}" for n in drawn.names]
        if "html" in formats:
            write_index(ctx, drawn.png, tmp / HTML_NAME, png_files="png" in formats)
            produced.append(HTML_NAME)
        for fname in produced:
            store.check_inside(out_dir / fname, root)  # report/ is no link (a rename replaces a file's)
            os.replace(tmp / fname, out_dir / fname)
        for kind in ("png", "svg"):
            if kind in formats:
                for name in registry.FIGURES:
                    if name not in drawn.names:
                        (out_dir / f"{name}.{kind}").unlink(missing_ok=True)
        store.write_bytes_atomic(json.dumps({"key": key, "files": produced}).encode(),
                                 out_dir / KEY_FILE, root=root)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [out_dir / f for f in produced]
