"""ε-constraint Pareto front: min C subject to ρ ≥ ε, traced downwards in ε.

For each level ε the design problem

    minimise   C(θ) = Σ_k W_k log_b(|Z_c(jω_k; θ)| / (|P(jω_k)| z_ref))
    subject to |Z_c(jω_j; θ) + g_ij| ≥ ε |Z_c(jω_j; θ)|   for every ω_j, corner i,
               lower ≤ θ ≤ upper,

(g_ij = P(jω_j) Z_eq,i(jω_j); the constraint is |1 + L| ≥ ε multiplied by
|Z_c|) is solved by a convex-concave procedure (CCP), or by sequential
convex programming (SCP) for structures without an affine form.  The parts,
one module each:

* :mod:`.backend` — the conic backends: Clarabel called directly (default),
  the same subproblem as a cvxpy problem (``backend="cvxpy"``), or any
  object with ``solve(problem)``;
* :mod:`.grid` — the constraint frequency grid, its rows (robustness and
  other stability corners, or the box's value set) and screening;
* :mod:`.models` — the linear models of Z_c on the cost and constraint grids
  (affine for CCP, linearised for SCP);
* :mod:`.blocks` — the subproblem as constraint blocks (box, cost, margin as
  half-planes or tangent cones, further :class:`EpsilonConstraint`\\ s);
* :mod:`.descent` — one descent from an anchor, returning a :class:`Descent`;
* :mod:`.level` — the level protocol: solve, verify, refine; :class:`LevelResult`;
* :mod:`.solver` — :class:`EpsilonSolver`, the parts of one structure together;
* :mod:`.front` — :class:`EpsilonFront`, the driver over the levels, and
  :func:`epsilon_front` returning an :class:`EpsilonFrontResult`.

The derivation (the disc and tangent convexifications, the box's zonotope,
the stability rows of other scenarios) is in the docstrings of those
modules; ``docs/extending.md`` ("A new ε-constraint") adds a constraint.  Everything here is
numerical: no printing, no I/O.
"""

from ..metrics.names import OK_STATUSES, LevelStatus
from .backend import ClarabelBackend, ConicProblem, CvxpyBackend, SubproblemError
from .blocks import Anchor, EpsilonConstraint, LinearBlock, NormBound, SocBlock, Subproblem
from .descent import EARLY_STOP_CAP, STOP_NOISE, Descent
from .front import EPSILON_COLUMNS, EpsilonFront, EpsilonFrontResult, epsilon_front, most_robust_design, solve_level
from .level import LevelResult
from .solver import STABILITY_MARGIN, EpsilonSolver

__all__ = [
    "EPSILON_COLUMNS", "OK_STATUSES", "LevelStatus", "LevelResult", "SubproblemError", "EpsilonSolver",
    "EpsilonFront", "EpsilonFrontResult", "epsilon_front", "solve_level", "most_robust_design",
    "ClarabelBackend", "CvxpyBackend", "ConicProblem", "Subproblem", "EpsilonConstraint", "Anchor",
    "LinearBlock", "SocBlock", "NormBound", "Descent", "STABILITY_MARGIN", "STOP_NOISE", "EARLY_STOP_CAP",
]
