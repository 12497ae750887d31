"""The grid baseline of one structure: scan, grid front and weighted-sum front (no I/O).

:func:`baseline` computes the :class:`Baseline` of one structure;
:class:`StudySummary` gathers the baselines of a problem's structures and
their failures.  Writing them is :mod:`robust_phri.applications.study`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pandas as pd

from ..fronts.pareto import grid_front, weighted_sum_front
from ..metrics.names import STABLE, TRANSPARENCY_COST, VECTOR_MARGIN
from ..problem import Problem
from ..scan import scan

__all__ = ["Baseline", "baseline", "StudySummary", "EMPTY_FRONT"]

#: The one-line statement of a grid without a stable design.
EMPTY_FRONT = "no stable design on the grid (empty front)"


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

    ``scan_options`` go to :func:`robust_phri.methods.scan.scan` (``workers``,
    ``scheduler``, ``store``, ``chunk_size``).
    """
    t0 = time.perf_counter()
    table = scan(problem, structure, progress=progress, **scan_options)
    dt = time.perf_counter() - t0
    names = problem.structure(structure).param_names
    front = grid_front(table)
    if front.empty:  # no stable design: the weight scan has nothing to normalise by
        ws = pd.DataFrame(columns=["w", *names, TRANSPARENCY_COST, VECTOR_MARGIN, "cost_normalised", "margin_normalised"])
    else:
        ws = weighted_sum_front(table, names, problem.w_step)
    return Baseline(structure, table, front, ws, dt)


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
                stable_fraction=float(b.grid[STABLE].mean()) if len(b.grid) else float("nan"),
                front_points=len(fr),
                rho_max=float(fr[VECTOR_MARGIN].max()) if len(fr) else float("nan"),
                cost_at_rho_max=float(fr[TRANSPARENCY_COST].iloc[-1]) if len(fr) else float("nan"),
            )
            if timing:
                row["scan_time_s"] = round(b.scan_time_s, 2)
            rows.append(row)
        if failures:
            for sid, msg in self.failures.items():
                rows.append({"structure": sid, "status": "failed", "error": msg})
        return pd.DataFrame(rows)
