"""The best fractional integration order α*(ρ) of FOAC at each robustness level.

The paper leaves the optimal order open.  For FOAC, Z_c = m_F s^α + b_F is
affine in (m_F, b_F) for fixed α, so the exact ε-constraint front of every
fixed α is cheap; sweeping α on a fine grid and taking, at each level ε, the
α of lowest C gives α*(ε) and the envelope front C*(ε) = min_α C_α(ε).  A
parabola through the three best α of each level refines α* between grid
values (reported separately; C* is always a value some α attains).
"""

from __future__ import annotations

import copy
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from .problem import Problem, ProblemError, parse_problem

__all__ = ["optimal_order"]


def optimal_order(
    problem: Problem,
    base: str,
    alphas: Sequence[float],
    levels: Sequence[float],
    reference_alpha: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """α*(ε): the FOAC order of lowest transparency cost at each robustness level.

    Parameters
    ----------
    problem : Problem
    base : str
        A FOAC structure of the problem whose parameter ranges are used.
    alphas : sequence of float
        Orders to sweep, 0 < α < 2 [-].
    levels : sequence of float
        Robustness levels ε [-].
    reference_alpha : float, optional
        Order to compare with (default: the base structure's α).
    progress : callable, optional
        ``progress(done, total)`` after each α.

    Returns
    -------
    DataFrame
        One row per level: ``epsilon``, ``alpha_opt`` (best grid α),
        ``alpha_opt_refined`` (parabola through the three best), ``cost_opt``
        (C*), ``m_F``, ``b_F`` of the best design, ``cost_reference`` (C of
        the reference α at that level) and ``gain`` = cost_reference − C*.
        NaN where no α reaches the level.
    """
    from .epsilon import epsilon_front

    spec = problem.structure(base)
    if spec.type != "foac":
        raise ProblemError(f"optimal_order: {base!r} is not a FOAC structure (type {spec.type!r})")
    ref = float(spec.structure.settings["alpha"]) if reference_alpha is None else float(reference_alpha)
    alphas = np.unique(np.round(np.concatenate([np.asarray(alphas, dtype=float), [ref]]), 10))
    levels = np.sort(np.asarray(levels, dtype=float))[::-1]
    raw = copy.deepcopy(dict(problem.raw))
    base_t = raw["structures"][base]
    raw["structures"] = {f"_alpha_{a:g}": {**base_t, "alpha": float(a)} for a in alphas}
    # the report and simulation tables refer to the problem's own structures
    raw.pop("report", None)
    raw.pop("simulation", None)
    swept = parse_problem(raw, source=problem.path or problem.name)
    cost = np.full((alphas.size, levels.size), np.nan)
    params = np.full((alphas.size, levels.size, 2), np.nan)
    for i, a in enumerate(alphas):
        fr = epsilon_front(swept, f"_alpha_{a:g}", levels=list(levels))
        ok = fr["status"].isin(["optimal", "refined"]).to_numpy() & fr["stable"].to_numpy(dtype=bool)
        # epsilon_front returns levels in decreasing order, as given
        cost[i, ok] = fr["transparency_cost"].to_numpy()[ok]
        params[i, ok] = fr[["m_F", "b_F"]].to_numpy()[ok]
        if progress:
            progress(i + 1, alphas.size)
    filled = np.where(np.isfinite(cost), cost, np.inf)
    best = np.argmin(filled, axis=0)
    cols = np.arange(levels.size)
    reached = np.isfinite(filled[best, cols])
    c_opt = np.where(reached, filled[best, cols], np.nan)
    refined = alphas[best].astype(float)
    inner = (best > 0) & (best < alphas.size - 1) & reached
    for j in np.flatnonzero(inner):
        y = filled[best[j] - 1 : best[j] + 2, j]
        x = alphas[best[j] - 1 : best[j] + 2]
        if np.all(np.isfinite(y)):
            a2, a1, _ = np.polyfit(x, y, 2)
            if a2 > 0:
                refined[j] = float(np.clip(-a1 / (2 * a2), x[0], x[2]))
    i_ref = int(np.flatnonzero(np.isclose(alphas, ref))[0])
    out = pd.DataFrame(
        {
            "epsilon": levels,
            "alpha_opt": np.where(reached, alphas[best], np.nan),
            "alpha_opt_refined": np.where(reached, refined, np.nan),
            "cost_opt": c_opt,
            "m_F": np.where(reached, params[best, cols, 0], np.nan),
            "b_F": np.where(reached, params[best, cols, 1], np.nan),
            "cost_reference": cost[i_ref],
        }
    )
    out["gain"] = out["cost_reference"] - out["cost_opt"]
    out.attrs["alphas"] = alphas
    out.attrs["cost"] = cost
    out.attrs["reference_alpha"] = ref
    return out.sort_values("epsilon").reset_index(drop=True)
