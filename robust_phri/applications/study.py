"""The study a problem file describes, written to disk: per structure, the grid baseline.

Files per structure, under ``OUT/<structure>/``:

``grid.parquet``
    The whole scan (:mod:`robust_phri.methods.scan` columns).
``front_grid.csv``
    Non-dominated stable grid points (:func:`robust_phri.methods.fronts.pareto.grid_front`).
``front_weighted_sum.csv``
    The paper's weight scan (:func:`robust_phri.methods.fronts.pareto.weighted_sum_front`).

and ``OUT/summary.csv``: one row per structure of the problem, failed ones
included (``status`` "ok", "empty front" (no stable design on the grid: a
result, the fronts' files are then empty), "failed" or "missing" (not
computed: the run was interrupted first), ``error`` the one-line message or
why it is missing).  It is written even when the run is interrupted (of what
exists).  It holds no timings, so that two runs of a problem write
byte-identical CSVs.  Every file is written atomically (:mod:`robust_phri.applications.files`).
"""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Callable

import pandas as pd

from ..methods.problem import Problem
from ..methods.studies.baseline import Baseline, StudySummary, baseline
from .files import write_csv, write_parquet

__all__ = ["output_path", "write_baseline", "write_summary", "run_study", "MISSING", "INTERRUPTED"]

#: ``status`` in ``summary.csv`` of a structure whose scan is not on disk.
MISSING = "missing"
#: Its ``error`` when the run was interrupted before it.
INTERRUPTED = "not computed: the run was interrupted"


def output_path(root: str | Path, *parts: str) -> Path:
    """``root / parts``, refused (``ValueError``, one line) when it leaves ``root``.

    """
    base = Path(root).resolve()
    path = base.joinpath(*parts).resolve()
    if path != base and base not in path.parents:
        raise ValueError(f"output path {str(Path(root).joinpath(*parts))!r} lies outside the output folder {str(root)!r}")
    return Path(root).joinpath(*parts)


def write_baseline(result: Baseline, out_dir: str | Path) -> list[Path]:
    """Write ``grid.parquet`` (first), ``front_grid.csv`` and ``front_weighted_sum.csv`` into ``out_dir``."""
    return [
        write_parquet(result.grid, output_path(out_dir, "grid.parquet")),
        write_csv(result.front_grid, output_path(out_dir, "front_grid.csv")),
        write_csv(result.front_weighted_sum, output_path(out_dir, "front_weighted_sum.csv")),
    ]


def write_summary(problem: Problem, summary: StudySummary, missing: str = INTERRUPTED) -> Path:
    """Write ``summary.csv`` of ``summary`` (see the module docstring); the structures in neither
    ``done`` nor ``failures`` are listed as :data:`MISSING`, with ``missing`` as their error."""
    table = summary.table(timing=False, failures=True)
    rest = [sid for sid in problem.structures if sid not in summary.done and sid not in summary.failures]
    rows = pd.DataFrame([{"structure": sid, "status": MISSING, "error": missing} for sid in rest])
    parts = [t for t in (table, rows) if len(t)]
    table = pd.concat(parts, ignore_index=True) if parts else table
    if len(table):
        table = table.set_index("structure").loc[list(problem.structures)].reset_index()  # the problem's order
    return write_csv(table, output_path(summary.out_dir, "summary.csv"))


def run_study(
    problem: Problem,
    out_dir: str | Path,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
    on_scan: Callable[[StudySummary], None] | None = None,
) -> StudySummary:
    """Run the grid baseline of every structure of the problem and write it under ``out_dir``.

    A failure in one structure is recorded and the others still run; files
    already written are kept.  ``on_scan(summary)``, optional, is called
    before the first scan and after each structure's files are written
    (e.g. to record what is on disk: at first nothing of this run).
    ``summary.csv`` is written at the end, and also when the run is
    interrupted (the structures not reached are "missing").
    """
    summary = StudySummary(Path(out_dir))
    if on_scan is not None:
        on_scan(summary)
    try:
        for sid in problem.structures:
            try:
                progress = progress_factory(f"scan {sid}") if progress_factory else None
                result = baseline(problem, sid, progress)
                write_baseline(result, output_path(summary.out_dir, sid))
                summary.done[sid] = result
            except Exception as exc:  # keep going: one broken structure must not lose the others
                summary.failures[sid] = f"{type(exc).__name__}: {exc}".splitlines()[0]
                summary.tracebacks[sid] = traceback.format_exc()
            if on_scan is not None and sid in summary.done:
                on_scan(summary)
    finally:  # an interrupted run still says what exists and what is missing
        write_summary(problem, summary)
    return summary
