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
        A plant set adds ``model`` (the plant model whose loop is marginal
        there; ``vector_margin`` stays the set's ρ).
    """
    spec = problem.structure(structure)
    if len(spec.parameters) != 2 or not spec.structure.is_affine:
        raise ProblemError(f"stability_boundary needs a two-parameter affine structure; {spec.id!r} is not")
    bounds = problem.scenarios[scenario or problem.robustness.scenario]
    corners = bounds.corners_at_stiffness(k_eq)
    grid = problem.robustness.grid
    omega = FrequencyGrid(grid.f_min_hz, grid.f_max_hz, points_per_decade).omega()
    basis = spec.structure.affine_basis(1j * omega)
    lim = spec.bounds()
    ev = problem.evaluator(structure)
    parts = []
    for name, plant in problem.plant_models.items():  # a few models; each is vectorised over ω and corners
        part = _model_boundary(problem, spec, plant, corners, omega, basis, lim, relative_step)
        if problem.is_plant_set:
            part.insert(3, "model", name)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    side = out.pop("_stable_side")
    if out.empty:
        return out.assign(vector_margin=np.array([], dtype=float))
    # ρ of the whole problem (every model) at the stable side of that model's boundary
    out["vector_margin"] = ev.evaluate(np.vstack(side.tolist()))["min_return_difference"]
    return out


def _model_boundary(problem, spec, plant, corners, omega, basis, lim, relative_step) -> pd.DataFrame:
    """Boundary samples of one plant model, with the stable side's design in column ``_stable_side``."""
    s = 1j * omega
    p = plant(s)
    blocks = []
    for m_eq, b_eq, k in corners:  # a few corners; each block is vectorised over ω
        theta = d_decomposition(omega, basis.phi, p * equivalent_impedance(s, m_eq, b_eq, k) + basis.phi0)
        inside = np.all(np.isfinite(theta), axis=1) & np.all((theta >= lim[:, 0]) & (theta <= lim[:, 1]), axis=1)
        n_in = int(inside.sum())
        blocks.append(np.column_stack([omega[inside], np.full(n_in, m_eq), np.full(n_in, b_eq), theta[inside]]))
    cols = ["omega", "m_eq", "b_eq", *spec.param_names]
    cand = pd.DataFrame(np.vstack(blocks), columns=cols)
    if cand.empty:
        return cand.assign(_stable_side=pd.Series([], dtype=object))
    th = cand[list(spec.param_names)].to_numpy()
    step = np.zeros_like(th)
    step[:, -1] = relative_step * np.maximum(np.abs(th[:, -1]), 1.0)
    grid = problem.robustness.grid
    ev_k = DesignEvaluator(spec.structure, plant, problem.robustness_corners(), corners, grid, problem.transparency)
    up, down = ev_k.evaluate(th + step)["stable"], ev_k.evaluate(th - step)["stable"]
    on = up != down
    out = cand[on].reset_index(drop=True)
    out["_stable_side"] = list(np.where(up[:, None], th + step, th - step)[on])
    return out
