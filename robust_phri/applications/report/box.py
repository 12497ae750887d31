"""Corners against the exact worst case over the impedance box: every front design re-evaluated with ``worst_case = "box"``."""

from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

from ...methods.metrics.names import STABLE, VECTOR_MARGIN
from ...methods.problem import Problem

__all__ = ["box_comparison"]


#: Designs evaluated on the box between two progress reports.
BLOCK = 256


def box_comparison(problem: Problem, fronts_by_kind: Mapping[str, Mapping[str, pd.DataFrame]],
                   progress=None) -> pd.DataFrame:
    """Corner-based ρ and stability against the exact box ones, for every design of every front.

    ``progress(done, total)``, optional, is called as the designs are
    evaluated on the box (in blocks of :data:`BLOCK`: the slow part).

    Returns
    -------
    DataFrame
        One row per (front kind, structure): ``designs``, ``stability_disagree``
        (designs whose corner and box verdicts differ), ``rho_diff_max``
        (largest corner ρ − box ρ, ≥ 0 by construction) with ``at_<param>``
        and ``at_rho`` where it occurs.  Empty when the problem already uses
        the box, or has no front.
    """
    import copy

    from ...methods.problem import parse_problem

    if problem.robustness.worst_case != "corners" or not problem.raw:
        return pd.DataFrame()
    raw = copy.deepcopy(dict(problem.raw))
    raw["robustness"] = {**raw["robustness"], "worst_case": "box"}
    boxed = parse_problem(raw, source=problem.path or problem.name)
    rows, jobs = [], []
    for kind, fronts in fronts_by_kind.items():
        for sid, fr in fronts.items():
            names = list(problem.structure(sid).param_names)
            theta = fr[names].to_numpy(dtype=float)
            theta = theta[np.all(np.isfinite(theta), axis=1)]
            if len(theta):
                jobs.append((kind, sid, names, theta))
    total, done = sum(len(j[3]) for j in jobs), 0
    for kind, sid, names, theta in jobs:
        rc = problem.evaluator(sid).evaluate(theta)
        parts = []
        for a in range(0, len(theta), BLOCK):
            parts.append(boxed.evaluator(sid).evaluate(theta[a:a + BLOCK]))
            done += len(parts[-1][STABLE])
            if progress is not None:
                progress(done, total)
        rb = {k: np.concatenate([r[k] for r in parts]) for k in (STABLE, "min_return_difference")}
        diff = rc["min_return_difference"] - rb["min_return_difference"]
        both = rc[STABLE] & rb[STABLE]
        i = int(np.argmax(np.where(both, diff, -np.inf))) if both.any() else 0
        row = {"front": kind, "structure": sid, "designs": len(theta),
               "stability_disagree": int(np.sum(rc[STABLE] != rb[STABLE])),
               "rho_diff_max": float(diff[i]) if both.any() else float("nan")}
        # "where" only means something when the box is strictly worse somewhere
        where = both.any() and diff[i] > 0
        row.update({f"at_{n}": float(theta[i, k]) if where else float("nan") for k, n in enumerate(names)})
        row["at_rho"] = float(rc[VECTOR_MARGIN][i]) if where else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)


