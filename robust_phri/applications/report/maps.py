"""What the maps show: the 2-D tables of each structure's grid (whole, or a slice) and the stability boundaries."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ...methods.metrics.names import VECTOR_MARGIN
from .selection import grid_selection

if TYPE_CHECKING:
    from .results import Comparison

__all__ = ["map_tables", "boundary_summary"]


def boundary_summary(comp: "Comparison") -> pd.DataFrame:
    """The most robust design on each stability boundary: one row per (structure, scenario); empty without boundaries."""
    rows = []
    for (sid, sc), b in comp.boundaries.items():
        rows.append({"structure": sid, "scenario": sc, "k_eq_N_per_m": comp.problem.scenarios[sc].k_eq[1],
                     "boundary_points": len(b), "max_rho_on_boundary": float(b[VECTOR_MARGIN].max()) if len(b) else np.nan,
                     "csv": f"data/boundary_{sid}_{sc}.csv"})
    return pd.DataFrame(rows)


def _slice_design(comp: "Comparison", selections, sid: str) -> tuple[pd.Series | None, str]:
    """The design a map slice of ``sid`` goes through: the first rule's grid selection, else the most robust grid design."""
    for rule in comp.settings.rules:
        t = grid_selection(selections, rule.name, sid)
        if len(t):
            return t.iloc[0], f"design selected by rule {rule.name}"
    fr = comp.fronts("grid").get(sid)
    if fr is None or fr.empty:
        return None, "no stable grid design"
    return fr.iloc[int(np.argmax(fr[VECTOR_MARGIN].to_numpy()))], "most robust stable grid design"


def map_tables(comp: "Comparison", selections) -> tuple[dict[str, pd.DataFrame], dict[str, str], list[str]]:
    """The 2-D tables the maps show: the whole grid of 2-parameter structures, a slice of the others.

    A structure with more than two parameters is shown over its first two,
    the others fixed at the grid values nearest the design of
    :func:`_slice_design` (the selected, else the most robust, design).

    Returns
    -------
    tables : dict structure → scan rows of the map
    slices : dict structure → the slice, in words (structures with > 2 parameters)
    skipped : list of "structure: reason"
    """
    problem = comp.problem
    tables, slices, skipped = {}, {}, []
    for sid, b in comp.baselines.items():
        spec = problem.structures[sid]
        names = list(spec.param_names)
        if len(names) < 2:
            skipped.append(f"{sid}: one parameter, nothing to map")
            continue
        if len(names) == 2:
            tables[sid] = b.grid
            continue
        design, why = _slice_design(comp, selections, sid)
        if design is None:
            skipped.append(f"{sid}: {len(names)} parameters and {why}, so no design to slice through")
            continue
        t, keep, fixed = b.grid, np.ones(len(b.grid), bool), []
        for p in spec.parameters[2:]:
            col = t[p.name].to_numpy(float)
            axis = np.unique(col)
            v = axis[int(np.argmin(np.abs(axis - float(design[p.name]))))]
            keep &= col == v
            fixed.append(f"{p.name} = {v:.4g}" + (f" {p.unit}" if p.unit not in ("", "-") else ""))
        tables[sid] = t[keep]
        slices[sid] = (f"{sid}: slice at {', '.join(fixed)}, through the {why} "
                       f"({', '.join(f'{n} = {float(design[n]):.4g}' for n in names)})")
    return tables, slices, skipped


