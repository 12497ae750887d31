"""Fair-comparison tables of a front kind: best structure per ρ interval, dominance, gaps, hypervolumes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pandas as pd

from ...methods.fronts.selection import best_intervals, dominance_intervals, hypervolumes, largest_gap

if TYPE_CHECKING:
    from .results import Comparison

__all__ = ["comparison_tables"]


def comparison_tables(comp: "Comparison", kind: str) -> dict[str, pd.DataFrame]:
    """Fair-comparison tables of the ``kind`` fronts.

    Returns
    -------
    dict
        ``best`` (:func:`~robust_phri.methods.fronts.selection.best_intervals`),
        ``dominance`` (each structure against the first one, ρ intervals),
        ``gaps`` (largest envelope gap of each pair), ``hypervolume`` (with
        the reference point in the columns ``c_ref``, ``rho_ref``).
    """
    fronts = {k: v for k, v in comp.fronts(kind).items() if len(v)}
    names = list(fronts)
    out: dict[str, pd.DataFrame] = {}
    out["best"] = best_intervals(fronts)
    dom = []
    if names:
        ref = names[0]
        for sid in names[1:]:
            d = dominance_intervals(fronts[sid], fronts[ref], names=(sid, ref))
            d.insert(0, "pair", f"{sid} vs {ref}")
            dom.append(d)
    out["dominance"] = pd.concat(dom, ignore_index=True) if dom else pd.DataFrame(
        columns=["pair", "rho_from", "rho_to", "better", "max_gap", "rho_at_max_gap"])
    gaps = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            g = largest_gap(fronts[a], fronts[b])
            gaps.append({"front_a": a, "front_b": b, "largest_gap": g["gap"], "rho": g["rho"],
                         "cost_a": g["cost_a"], "cost_b": g["cost_b"]})
    out["gaps"] = pd.DataFrame(gaps, columns=["front_a", "front_b", "largest_gap", "rho", "cost_a", "cost_b"])
    if fronts:
        hv, ref_pt = hypervolumes(fronts)
        hv["c_ref"], hv["rho_ref"] = ref_pt
        out["hypervolume"] = hv
    else:
        out["hypervolume"] = pd.DataFrame(columns=["front", "hypervolume", "points", "c_ref", "rho_ref"])
    return out


