"""Pareto tools for the two objectives: minimise C, maximise ρ.

Fronts are DataFrames with one row per design (pymoo style): the objective
columns ``transparency_cost`` [-] and ``vector_margin`` [-], the parameters
by name, and method-specific columns.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..metrics.names import STABLE, TRANSPARENCY_COST, VECTOR_MARGIN

__all__ = [
    "nondominated_mask",
    "grid_front",
    "weighted_sum_front",
    "hypervolume",
    "min_cost_at_margin",
]


def nondominated_mask(cost, margin) -> np.ndarray:
    """Mask of the points no other point dominates (lower C and higher ρ).

    Of several identical points only the first is kept.  NaN points are
    never non-dominated.

    >>> nondominated_mask([1.0, 2.0, 2.0, 3.0], [0.1, 0.5, 0.4, 0.5]).tolist()
    [True, True, False, False]
    """
    cost = np.asarray(cost, dtype=float)
    margin = np.asarray(margin, dtype=float)
    valid = np.isfinite(cost) & np.isfinite(margin)
    idx = np.flatnonzero(valid)
    # sort by C ascending, ρ descending, original order last: a point survives iff
    # its ρ beats every point of lower (or equal) C before it
    order = idx[np.lexsort((idx, -margin[idx], cost[idx]))]
    m = margin[order]
    best_before = np.maximum.accumulate(np.concatenate([[-np.inf], m[:-1]]))
    keep = m > best_before
    out = np.zeros(cost.shape, dtype=bool)
    out[order[keep]] = True
    return out


def grid_front(table: pd.DataFrame) -> pd.DataFrame:
    """The non-dominated stable rows of a scan, sorted by increasing ρ (and C)."""
    stable = table[table[STABLE]]
    mask = nondominated_mask(stable[TRANSPARENCY_COST].to_numpy(), stable[VECTOR_MARGIN].to_numpy())
    return stable[mask].sort_values(VECTOR_MARGIN, kind="stable").reset_index(drop=True)


def weighted_sum_front(table: pd.DataFrame, param_names, w_step: float = 0.001) -> pd.DataFrame:
    """The paper's weight scan (eq. 9): J = w C_n − (1 − w) ρ_n, minimised over the stable grid.

    C_n = C / max C and ρ_n = ρ / max ρ, maxima over the stable rows.  A
    linear objective attains its minimum over a finite set at a
    non-dominated point, so the scan runs over :func:`grid_front` only; ties
    go to the lowest C.

    Returns
    -------
    DataFrame
        One row per weight: ``w``, the parameters, ``transparency_cost``,
        ``vector_margin``, ``cost_normalised``, ``margin_normalised``.
    """
    stable = table[table[STABLE]]
    if stable.empty:
        raise ValueError("weighted sum: the scan has no stable parameter set")
    c_max = float(stable[TRANSPARENCY_COST].max())
    r_max = float(stable[VECTOR_MARGIN].max())
    front = grid_front(table).sort_values([TRANSPARENCY_COST, VECTOR_MARGIN], ascending=[True, False], kind="stable")
    cn = front[TRANSPARENCY_COST].to_numpy() / c_max
    rn = front[VECTOR_MARGIN].to_numpy() / r_max
    n_w = int(round(1.0 / w_step)) + 1
    w = np.round(np.linspace(0.0, 1.0, n_w), 12)
    j = w[:, None] * cn[None, :] - (1.0 - w[:, None]) * rn[None, :]
    pick = np.argmin(j, axis=1)
    rows = front.iloc[pick].reset_index(drop=True)
    out = pd.DataFrame({"w": w})
    for name in param_names:
        out[name] = rows[name].to_numpy()
    out[TRANSPARENCY_COST] = rows[TRANSPARENCY_COST].to_numpy()
    out[VECTOR_MARGIN] = rows[VECTOR_MARGIN].to_numpy()
    out["cost_normalised"] = cn[pick]
    out["margin_normalised"] = rn[pick]
    return out


def hypervolume(cost, margin, reference: tuple[float, float]) -> float:
    """2-D hypervolume dominated by the points, bounded by ``reference = (C_ref, ρ_ref)``.

    The area of the set {(C, ρ): C_i ≤ C ≤ C_ref, ρ_ref ≤ ρ ≤ ρ_i for some i};
    points with C > C_ref or ρ < ρ_ref contribute nothing.

    >>> hypervolume([1.0, 2.0], [0.5, 1.0], (3.0, 0.0))
    1.5
    """
    c_ref, r_ref = reference
    cost = np.asarray(cost, dtype=float)
    margin = np.asarray(margin, dtype=float)
    keep = nondominated_mask(cost, margin) & (cost <= c_ref) & (margin >= r_ref)
    c, r = cost[keep], margin[keep]
    order = np.argsort(c)
    c, r = c[order], r[order]
    # sweep in C: between c_i and c_{i+1} the best ρ is r_i (ρ increases with C on a front)
    widths = np.diff(np.concatenate([c, [c_ref]]))
    return float(np.sum(widths * (r - r_ref)))


def min_cost_at_margin(front: pd.DataFrame, rho) -> np.ndarray:
    """Smallest C among rows with ρ ≥ each level in ``rho`` (inf where none)."""
    rho = np.atleast_1d(np.asarray(rho, dtype=float))
    c = front[TRANSPARENCY_COST].to_numpy()
    r = front[VECTOR_MARGIN].to_numpy()
    ok = r[None, :] >= rho[:, None]
    return np.where(ok, c[None, :], np.inf).min(axis=1, initial=np.inf)
