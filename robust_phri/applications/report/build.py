"""The report's driver: compute (unless given), draw the figures, render the sections, write the files."""

from __future__ import annotations

import shlex
import time
from pathlib import Path
from typing import Mapping, Sequence

import pandas as pd

from ... import __version__
from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings, check_n_levels, validate_report_settings
from ..files import atomic_write, write_csv, write_figure
from ..study import output_path
from .comparison import ProgressFactory, compare
from .results import Comparison, one_line
from .compute import ReportData, compute_report
from .document import Document, write_document
from .figure_data import FigureData
from .sections import Context, Section, render_sections
from .stored import Stored, fingerprints, load_stored, scan_recorder, write_fingerprints
from .stored_parts import PartStore, boundaries_fingerprint

__all__ = ["build_report", "write_report", "outcome_messages", "draw_figures", "save_figure", "FIGURE_DPI"]


def write_report(problem: Problem, out_dir: str | Path, **options) -> Path:
    """Compute (unless given) and write the comparison report under ``out_dir``; its path.

    ``options`` are those of :func:`build_report`.
    """
    return build_report(problem, out_dir, **options).report_path


def outcome_messages(comp: Comparison, scans: bool = True) -> list[str]:
    """One line per failed part (scans too unless ``scans`` is False) and per empty front of a written report."""
    lines = [f"{what} failed: {msg}" for what, msg in comp.failures.items() if scans or not what.startswith("scan ")]
    lines += [f"structure {sid}: {msg}; everything else is written to {comp.report_path.parent}" for sid, msg in comp.empty.items()]
    return lines


def build_report(
    problem: Problem,
    out_dir: str | Path,
    *,
    comparison: Comparison | None = None,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: ProgressFactory | None = None,
    command: str | None = None,
    write_baselines: bool | None = None,
    scan_failures: Mapping[str, str] | None = None,
    settings: ReportSettings | None = None,
    sections: Sequence[Section] | None = None,
    reuse: bool = False,
    baselines_on_disk: bool = False,
) -> Comparison:
    """Compute (unless given) and write the comparison report under ``out_dir``; the comparison.

    Every result is on disk before the report's text is made: each
    structure's scan files as soon as its scan ends, each ε-front as soon as
    it is computed.  A section that fails is named in the report (with its
    one-line error, and under "Failures") and the other sections are still
    written.

    Parameters
    ----------
    problem : Problem
    out_dir : path
    comparison : Comparison, optional
        A finished :func:`~.comparison.compare` result.
    baselines : mapping, optional
        Grid baselines already computed (and written) by the study runner.
    n_levels : int, optional
        ε levels per structure.
    command : str, optional
        The command that regenerates the report (shown at its top).
    write_baselines : bool, optional
        Write ``<structure>/grid.parquet`` etc. of given baselines again; by
        default only the baselines this call computes are written (at once).
    scan_failures : mapping structure → one-line error, optional
        Structures whose scan already failed (not scanned again).
    settings : ReportSettings, optional
        Already validated ``[report]`` settings.
    sections : sequence of Section, optional
        The sections to render (default :data:`~.sections.SECTIONS`).
    reuse : bool
        Load the scans and ε-fronts already in ``out_dir`` whose problem
        fingerprint matches (:mod:`.stored`) instead of computing them; the
        others are computed.  Without ``comparison`` and ``baselines`` only.
    baselines_on_disk : bool
        The given ``baselines`` are already written in ``out_dir`` (by
        :func:`~robust_phri.applications.study.run_study`): their fingerprints
        are stored for a later ``reuse``.

    Returns
    -------
    Comparison
        With ``report_path`` = ``out_dir / "report.md"``, ``failures`` (the
        failed parts and sections) and ``empty`` (structures without a
        stable grid design).
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    given_scan_s = sum(b.scan_time_s for b in (baselines or {}).values()) if comparison is None else 0.0
    # computed here, or by the study runner into ``out``: its fingerprints are stored for a later ``reuse``
    on_disk = comparison is None and (baselines is None or baselines_on_disk or bool(write_baselines))
    store = PartStore(out, reuse=reuse and comparison is None and baselines is None) if on_disk else None
    comp = _comparison(problem, out, comparison, baselines, n_levels, progress_factory, write_baselines,
                       scan_failures, settings, reuse, on_disk, store)
    t_compute = sum(comp.timings.values())
    data = compute_report(comp, progress_factory, store)
    if store is not None and (comp.reused or store.reused):  # said only when something was reused
        comp.reused += store.lines
    body = Document()
    progress = progress_factory("figures") if progress_factory else None
    t0 = time.perf_counter()
    drawn = draw_figures(data, out, progress)
    comp.timings["figures"] = time.perf_counter() - t0
    render_sections(Context(data, body, drawn), sections)
    tail = _tail(comp)
    total = given_scan_s + (time.perf_counter() - t_start)  # scans done before this call (by the study runner) count too
    doc = _head(problem, comp, out, command, total, t_compute)
    doc.extend(body)
    doc.extend(tail)
    comp.report_path = write_document(doc, out, f"Comparison report: {problem.title}")
    return comp


def _comparison(problem, out: Path, comparison, baselines, n_levels, progress_factory, write_baselines,
                scan_failures, settings, reuse=False, on_disk=False, store: PartStore | None = None) -> Comparison:
    """The comparison of :func:`build_report`: given, or computed with every scan and ε-front written as it ends.

    Computed ones (``on_disk``: their files are in ``out``) store their
    fingerprints (``results.json``) once their files are written, and the
    stability boundaries go to ``store`` (loaded from it when stored with
    the same fingerprint).
    """
    from ..study import run_study, write_baseline

    if comparison is not None:
        settings = comparison.settings
    settings = settings or validate_report_settings(problem)
    check_n_levels(problem, n_levels)  # before the scans below
    stored = Stored()
    if comparison is None and baselines is None:
        prints = fingerprints(problem, settings, n_levels or settings.epsilon_levels)
        if reuse:
            stored = load_stored(out, prints)
        if stored.baselines:
            baselines, scan_failures = _scan_missing(problem, out, stored, prints, progress_factory, scan_failures)
        else:
            # scans first, each written (and recorded) as soon as it ends (run_study), so no report work can lose one
            study = run_study(problem, out, progress_factory, on_scan=scan_recorder(out, problem, prints))
            baselines, scan_failures = study.done, {**study.failures, **(scan_failures or {})}
    elif write_baselines:
        for b in (comparison.baselines if comparison is not None else baselines).values():
            write_baseline(b, output_path(out, b.structure))

    def save_epsilon(sid, front):
        write_csv(front, output_path(out, sid, "front_epsilon.csv"))

    if comparison is not None:
        for sid, e in comparison.epsilon.items():
            save_epsilon(sid, e)
        return comparison
    key = boundaries_fingerprint(problem, settings) if store is not None and settings.boundary_scenarios else None
    given = store.load("boundaries", key, "stability boundaries") if key is not None else None
    comp = compare(problem, baselines, n_levels, progress_factory, scan_failures=scan_failures,
                   on_epsilon=save_epsilon, settings=settings, epsilon=stored.epsilon, boundaries=given)
    # stored only complete: a structure without its boundaries (its scan failed) would never get them
    if key is not None and given is None and not any(k.startswith(("scan ", "boundary ")) for k in comp.failures):
        store.save("boundaries", key, comp.boundaries)
    comp.reused = stored.lines() if stored.baselines else []  # said only when something was reused
    for sid in stored.baselines:
        comp.timings[f"scan {sid}"] = 0.0
    if on_disk:
        write_fingerprints(out, fingerprints(problem, settings, n_levels or settings.epsilon_levels),
                           comp.baselines, comp.epsilon)
    return comp


def _scan_missing(problem, out: Path, stored: Stored, prints, progress_factory, scan_failures):
    """Baselines: the stored ones, and those not stored computed (each written and recorded as soon as it ends).

    ``summary.csv`` is written of all of them, also when interrupted (the
    structures not reached are "missing").
    """
    from ...methods.studies.baseline import StudySummary, baseline
    from ..study import write_baseline, write_summary

    summary = StudySummary(out, dict(stored.baselines), dict(scan_failures or {}))
    record = scan_recorder(out, problem, prints, stored.epsilon)
    record(summary)  # the entries of the files rewritten below are gone before they are
    try:
        for sid in problem.structures:
            if sid in summary.done or sid in summary.failures:
                continue
            try:
                progress = progress_factory(f"scan {sid}") if progress_factory else None
                result = baseline(problem, sid, progress)
                write_baseline(result, output_path(out, sid))
                summary.done[sid] = result
            except Exception as exc:  # one broken structure must not lose the others
                summary.failures[sid] = one_line(exc)
                continue
            record(summary)
    finally:
        write_summary(problem, summary)
    return summary.done, summary.failures


def draw_figures(data: ReportData, out: Path, progress=None) -> dict[str, FigureData]:
    """Draw every figure of ``data`` as ``out/figures/<name>.png`` (and ``.pdf``) and write its data as ``out/data/<csv>.csv``.

    Returns the figures drawn; one that fails is recorded in
    ``comp.failures`` (``figure <name>``) and left out.  ``progress(done,
    total)``, optional, as the figures are drawn (a report's figures take
    as long as its ε-fronts).
    """
    drawn = {}
    figures = data.all_figures()
    for i, (name, fd) in enumerate(figures.items()):
        if progress is not None:
            progress(i, len(figures))
        try:
            fig = fd.draw(*fd.args)
        except Exception as exc:  # one broken figure must not lose the others
            data.comp.failures[f"figure {name}"] = one_line(exc)
            continue
        save_figure(fig, output_path(out, "figures", f"{name}.png"))
        for dn, df in fd.data.items():
            write_csv(df, output_path(out, "data", f"{dn}.csv"))
        drawn[name] = fd
    if progress is not None:
        progress(len(figures), len(figures))
    return drawn


#: Resolution of the report's PNGs [dots per inch] (the PDFs beside them are vector, maps rasterised at it).
FIGURE_DPI = 200


def save_figure(fig, png: Path) -> Path:
    """``fig`` as ``png`` (:data:`FIGURE_DPI`) and as the PDF of the same name beside it; the PNG's path.

    The PDF has no creation date, so an unchanged figure gives an unchanged file.
    """
    write_figure(fig, png, dpi=FIGURE_DPI)
    atomic_write(png.with_suffix(".pdf"), lambda p: fig.savefig(p, format="pdf", dpi=FIGURE_DPI,
                                                                 metadata={"CreationDate": None}))
    return png


def _head(problem: Problem, comp: Comparison, out: Path, command: str | None, total: float, t_compute: float) -> Document:
    """Title, the command that regenerates the report, version and source, wall time, empty fronts."""
    doc = Document()
    doc.h(1, f"Comparison report: {problem.title}")
    cmd = command or shlex.join(["robust-phri", "compare", str(problem.path or "<problem file>"), "--out", str(out)])
    doc.p("Regenerate with:")
    doc.code(cmd)
    doc.p(f"robust_phri {__version__}. Source: {problem.source or 'not stated'}.")
    doc.p(f"Generating this report took {total:.0f} s wall time ({t_compute:.0f} s of it computing "
          f"scans, ε-fronts and boundaries; see Timings).")
    if comp.reused:
        doc.p("Results already in the output folder (reused where their problem fingerprint in `results.json`, "
              "or in `studies/<study>.json`, matches; `compare --recompute` computes everything again):")
        doc.items(comp.reused)
    if comp.empty:
        doc.p("**No stable design on the grid** of " + ", ".join(f"`{sid}`" for sid in comp.empty)
              + ": its fronts are empty (a result of the problem, not a failure); the sections below show the others.")
    return doc


def _tail(comp: Comparison) -> Document:
    """The failures (if any) and the timings."""
    doc = Document()
    if comp.failures:
        doc.h(2, "Failures")
        doc.items(f"{k}: {v}" for k, v in comp.failures.items())
    tt = pd.DataFrame([{"step": k, "time_s": round(v, 2)} for k, v in comp.timings.items()])
    doc.h(2, "Timings")
    doc.table(tt, "data/timings.csv")
    return doc
