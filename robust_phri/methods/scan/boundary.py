"""Stability boundaries of two-parameter affine structures by D-decomposition."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ...model.loop import equivalent_impedance
from ...model.stability import d_decomposition
from ..metrics import DesignEvaluator, FrequencyGrid
from ..problem import Problem, ProblemError

__all__ = ["stability_boundary"]


def stability_boundary(
    problem: Problem,
    structure: str,
    k_eq: float,
    *,
    scenario: str | None = None,
    points_per_decade: int = 400,
    relative_step: float = 1e-3,
) -> pd.DataFrame:
    """Designs on the boundary of the region stable at every (m_eq, b_eq) corner at ``k_eq``.

    D-decomposition (two-parameter affine structures): at each corner the
    loop has a pole at s = jω exactly when Z_c(jω; θ) = −P(jω) Z_eq(jω), two
    real linear equations in θ.  A solution θ(ω) inside the parameter
    bounds is on the stable region's boundary when, perturbed by
    ``relative_step`` in the last parameter, one side is stable at every
    corner and the other is not (checked by the argument principle).

    Parameters
    ----------
    problem : Problem
    structure : str
        Structure id (two parameters, affine Z_c).
    k_eq : float
        Stiffness of the corners [N/m] (paper: 1210 for S2, 1610 for S3).
    scenario : str, optional
        Scenario giving the (m_eq, b_eq) corners; default the robustness scenario.
    points_per_decade : int
        Density of ω along the boundary curve [1/decade].
    relative_step : float
        Relative perturbation used to decide which side is stable.

    Returns
    -------
    DataFrame
        One row per boundary sample: the parameters, ``omega`` [rad/s] of the
        imaginary-axis pole, ``m_eq``, ``b_eq`` of the corner that is marginal,
        and ``vector_margin``, the problem's conservative ρ at the stable side.
    """
    spec = problem.structure(structure)
    if len(spec.parameters) != 2 or not spec.structure.is_affine:
        raise ProblemError(f"stability_boundary needs a two-parameter affine structure; {spec.id!r} is not")
    bounds = problem.scenarios[scenario or problem.robustness.scenario]
    corners = bounds.corners_at_stiffness(k_eq)
    grid = problem.robustness.grid
    omega = FrequencyGrid(grid.f_min_hz, grid.f_max_hz, points_per_decade).omega()
    s = 1j * omega
    basis = spec.structure.affine_basis(s)
    lim = spec.bounds()
    p = problem.plant(s)
    blocks = []
    for m_eq, b_eq, k in corners:  # a few corners; each block is vectorised over ω
        theta = d_decomposition(omega, basis.phi, p * equivalent_impedance(s, m_eq, b_eq, k) + basis.phi0)
        inside = np.all(np.isfinite(theta), axis=1) & np.all((theta >= lim[:, 0]) & (theta <= lim[:, 1]), axis=1)
        n_in = int(inside.sum())
        blocks.append(np.column_stack([omega[inside], np.full(n_in, m_eq), np.full(n_in, b_eq), theta[inside]]))
    cols = ["omega", "m_eq", "b_eq", *spec.param_names]
    cand = pd.DataFrame(np.vstack(blocks), columns=cols)
    if cand.empty:
        return cand.assign(vector_margin=np.array([], dtype=float))
    th = cand[list(spec.param_names)].to_numpy()
    step = np.zeros_like(th)
    step[:, -1] = relative_step * np.maximum(np.abs(th[:, -1]), 1.0)
    ev = problem.evaluator(structure)
    ev_k = DesignEvaluator(spec.structure, problem.plant, problem.robustness_corners(), corners, grid, problem.transparency)
    up, down = ev_k.evaluate(th + step)["stable"], ev_k.evaluate(th - step)["stable"]
    on = up != down
    stable_side = np.where(up[:, None], th + step, th - step)[on]
    out = cand[on].reset_index(drop=True)
    out["vector_margin"] = ev.evaluate(stable_side)["min_return_difference"]
    return out
