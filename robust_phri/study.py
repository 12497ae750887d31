"""The study a problem file describes: per structure, the grid baseline (and its files).

:func:`baseline` computes (no I/O); :func:`write_baseline` and :func:`run_study`
write the results.  Files per structure, under ``OUT/<structure>/``:

``grid.parquet``
    The whole scan (:mod:`robust_phri.scan` columns).
``front_grid.csv``
    Non-dominated stable grid points (:func:`robust_phri.pareto.grid_front`).
``front_weighted_sum.csv``
    The paper's weight scan (:func:`robust_phri.pareto.weighted_sum_front`).

and ``OUT/summary.csv``: one row per structure of the problem, failed ones
included (``status`` "ok", "empty front" (no stable design on the grid: a
result, the fronts' files are then empty) or "failed", ``error`` the one-line
message).  It
holds no timings, so that two runs of a problem write byte-identical CSVs.
Every file is written atomically (:mod:`robust_phri.files`).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pandas as pd

from .files import write_csv, write_parquet
from .pareto import grid_front, weighted_sum_front
from .problem import Problem
from .scan import scan

__all__ = ["Baseline", "baseline", "write_baseline", "run_study", "StudySummary", "output_path", "EMPTY_FRONT"]

#: The one-line statement of a grid without a stable design.
EMPTY_FRONT = "no stable design on the grid (empty front)"


def output_path(root: str | Path, *parts: str) -> Path:
    """``root / parts``, refused (``ValueError``, one line) when it leaves ``root``.

    Uses :func:`robust_phri.files.safe_path` where it exists (issue 14, I5).
    """
    from . import files

    if hasattr(files, "safe_path"):
        return files.safe_path(root, *parts)
    base = Path(root).resolve()
    path = base.joinpath(*parts).resolve()
    if path != base and base not in path.parents:
        raise ValueError(f"output path {str(Path(root).joinpath(*parts))!r} lies outside the output folder {str(root)!r}")
    return Path(root).joinpath(*parts)


@dataclass(frozen=True)
class Baseline:
    """Grid baseline of one structure.

    Attributes
    ----------
    structure : str
    grid : DataFrame
        Scan table.
    front_grid : DataFrame
        Non-dominated stable grid points.
    front_weighted_sum : DataFrame
        Weighted-sum minimisers, one row per weight w.
    scan_time_s : float
        Wall time of the scan [s].
    """

    structure: str
    grid: pd.DataFrame
    front_grid: pd.DataFrame
    front_weighted_sum: pd.DataFrame
    scan_time_s: float

    @property
    def empty_front(self) -> bool:
        """No stable design on the grid: both fronts are empty (a result, not a failure)."""
        return self.front_grid.empty


def baseline(problem: Problem, structure: str, progress: Callable[[int, int], None] | None = None, **scan_options) -> Baseline:
    """Scan the structure's grid and extract its grid and weighted-sum fronts.

    ``scan_options`` go to :func:`robust_phri.scan.scan` (``workers``,
    ``scheduler``, ``chunk_dir``, ``resume``, ``chunk_size``).
    """
    t0 = time.perf_counter()
    table = scan(problem, structure, progress=progress, **scan_options)
    dt = time.perf_counter() - t0
    names = problem.structure(structure).param_names
    front = grid_front(table)
    if front.empty:  # no stable design: the weight scan has nothing to normalise by
        ws = pd.DataFrame(columns=["w", *names, "transparency_cost", "vector_margin", "cost_normalised", "margin_normalised"])
    else:
        ws = weighted_sum_front(table, names, problem.w_step)
    return Baseline(structure, table, front, ws, dt)


def write_baseline(result: Baseline, out_dir: str | Path) -> list[Path]:
    """Write ``grid.parquet`` (first), ``front_grid.csv`` and ``front_weighted_sum.csv`` into ``out_dir``."""
    return [
        write_parquet(result.grid, output_path(out_dir, "grid.parquet")),
        write_csv(result.front_grid, output_path(out_dir, "front_grid.csv")),
        write_csv(result.front_weighted_sum, output_path(out_dir, "front_weighted_sum.csv")),
    ]


@dataclass
class StudySummary:
    """What a study run produced, and what failed (structure → one-line error)."""

    out_dir: Path
    done: dict[str, Baseline] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    tracebacks: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def empty(self) -> list[str]:
        """Structures whose grid has no stable design."""
        return [sid for sid, b in self.done.items() if b.empty_front]

    def table(self, timing: bool = True, failures: bool = False) -> pd.DataFrame:
        """One row per structure: grid size, stable fraction, front size, ρ and C ranges, time.

        Parameters
        ----------
        timing : bool
            Include ``scan_time_s`` (not reproducible, so not in ``summary.csv``).
        failures : bool
            Also list the failed structures, with ``status`` and ``error`` columns.
        """
        rows = []
        for sid, b in self.done.items():
            fr = b.front_grid
            row = {"structure": sid}
            if failures:
                row.update(status="empty front" if b.empty_front else "ok", error=EMPTY_FRONT if b.empty_front else "")
            row.update(
                grid_points=len(b.grid),
                stable_fraction=float(b.grid["stable"].mean()) if len(b.grid) else float("nan"),
                front_points=len(fr),
                rho_max=float(fr["vector_margin"].max()) if len(fr) else float("nan"),
                cost_at_rho_max=float(fr["transparency_cost"].iloc[-1]) if len(fr) else float("nan"),
            )
            if timing:
                row["scan_time_s"] = round(b.scan_time_s, 2)
            rows.append(row)
        if failures:
            for sid, msg in self.failures.items():
                rows.append({"structure": sid, "status": "failed", "error": msg})
        return pd.DataFrame(rows)


def run_study(
    problem: Problem,
    out_dir: str | Path,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> StudySummary:
    """Run the grid baseline of every structure of the problem and write it under ``out_dir``.

    A failure in one structure is recorded and the others still run; files
    already written are kept.
    """
    summary = StudySummary(Path(out_dir))
    order = list(problem.structures)
    for sid in order:
        try:
            progress = progress_factory(f"scan {sid}") if progress_factory else None
            result = baseline(problem, sid, progress)
            write_baseline(result, output_path(summary.out_dir, sid))
            summary.done[sid] = result
        except Exception as exc:  # keep going: one broken structure must not lose the others
            summary.failures[sid] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            summary.tracebacks[sid] = traceback.format_exc()
    table = summary.table(timing=False, failures=True)
    if len(table):
        table = table.set_index("structure").loc[order].reset_index()  # the problem's order
    write_csv(table, output_path(summary.out_dir, "summary.csv"))
    return summary
