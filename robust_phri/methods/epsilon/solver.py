"""The ε-constraint solver of one structure: settings, constraint grid, Z_c model, subproblem, descent, level.

:class:`EpsilonSolver` ties the parts together: the constraint grid
(:mod:`.grid`), the linear Z_c models (:mod:`.models`), the subproblem's
constraint blocks (:mod:`.blocks`), the conic backend (:mod:`.backend`), the
descent (:mod:`.descent`) and the level protocol (:mod:`.level`).
"""

from __future__ import annotations

import math

import numpy as np

from ..metrics import DesignEvaluator
from ..problem import Problem, StructureSpec
from .backend import resolve_backend
from .blocks import Anchor, BoxBlock, CostBlock, DiscBlock, Subproblem, TangentBlock
from .descent import DescentMixin
from .grid import ConstraintGrid
from .level import LevelMixin
from .models import linear_term, make_model

__all__ = ["EpsilonSolver", "STABILITY_MARGIN"]

#: Smallest |1 + L| required on the constraint grid at a stability corner that
#: is not a robustness corner (e.g. a contact scenario's), while ε ≥ it; below
#: that level such corners need ε, like the robustness corners [-].  These rows
#: keep the segment from a stable anchor off −1 at those corners on the
#: samples (as the ρ rows do at theirs), so that the verified design stays
#: stable in every stability scenario; the margin only needs to exceed the
#: linearisation error: 0.02 is well below the contact margins of the optimal
#: designs of problems/franka_contact.toml (it costs no C there).  Where it does
#: cost C (a level riding those rows), a standalone front also tries a quarter
#: of it (:meth:`~robust_phri.methods.epsilon.front.EpsilonFront.off_boundary`).
STABILITY_MARGIN = 0.02


class EpsilonSolver(LevelMixin, DescentMixin):
    """Solver state for one structure of a problem: evaluator, grids, constraint set.

    Parameters
    ----------
    problem : Problem
    structure_id : str
    method : {"auto", "ccp", "scp"}
        ``"ccp"`` uses the exact affine form (affine structures only),
        ``"scp"`` the Jacobian linearisation with a trust region (any
        structure); ``"auto"`` picks ``"ccp"`` when the structure is affine.
    tol : float
        CCP/SCP stop when |ΔC| ≤ tol · max(1, |C|) [-].
    rho_tol : float
        Allowed shortfall of the verified ρ below ε [-].
    max_iter : int
        Subproblems per solve of a level.
    max_refine : int
        Constraint-grid refinements per level.
    stride : int
        The initial constraint grid is every ``stride``-th point of the
        robustness grid (plus the neighbourhood of each corner's minimum of
        |1 + L| at the first anchor).
    trust_radius : float
        Initial SCP trust-region half-width, as a fraction of each
        parameter's range [-].
    screen : float
        A constraint point enters a subproblem when its |1 + L| at the
        anchor is below ``screen`` · ε; the others are checked afterwards
        and added if violated (so this only affects speed).  Box mode first
        tries the points below ``BOX_SCREEN`` · max(ε, the anchor's smallest
        |1 + L|) (:mod:`.descent`).
    extrapolate : bool
        Safeguarded extrapolation of CCP steps (see ``_extrapolate``).
    track : float
        The local minima of |1 + L| below ``track`` · ε at each iterate are
        followed: their fine-grid samples (where the evaluator refines ρ)
        are added to the constraint grid.
    constraint : {"disc", "soc"}
        Convexification of |Z_c + g| ≥ ε|Z_c| (default ``"disc"``): ``"soc"`` replaces |Z_c + g| by
        its tangent at θ0 (a second-order cone); ``"disc"`` writes the
        constraint as "Z_c outside the disc of centre −g/(1−ε²), radius
        ε|g|/(1−ε²)" and keeps the supporting half-plane at the disc point
        nearest Z_c(θ0) (a linear row; the largest convex inner
        approximation, valid for ε < 1).  Both are exact at θ0.  The
        ``"disc"`` rows are cheaper for Clarabel than ``"soc"``'s cones
        (median 0.74 vs 1.80 ms per subproblem on the same 100-level front,
        0.81 vs 1.13 s in all), hence the default.
    backend : {"clarabel", "cvxpy"} or object, optional
        Conic backend (:mod:`~robust_phri.methods.epsilon.backend`): Clarabel
        called directly (default), the cvxpy form, or any object with
        ``solve(problem)``.
    constraints : sequence of EpsilonConstraint, optional
        Further constraints of every subproblem, each checked on the
        verified designs (:class:`~robust_phri.methods.epsilon.blocks.EpsilonConstraint`).
    """

    def __init__(self, problem: Problem, structure_id: str, *, method: str = "auto", tol: float = 1e-6,
                 rho_tol: float = 1e-6, max_iter: int = 200, max_refine: int = 5, stride: int = 4,
                 trust_radius: float = 0.05, screen: float = 1.05, extrapolate: bool = True,
                 constraint: str = "disc", track: float = 1.25,
                 stability_margin: float = STABILITY_MARGIN, backend=None, constraints=()) -> None:
        self.problem = problem
        self.spec: StructureSpec = problem.structure(structure_id)
        self.structure = self.spec.structure
        self.ev: DesignEvaluator = problem.evaluator(structure_id)
        if method == "auto":
            method = "ccp" if self.structure.is_affine else "scp"
        if method not in ("ccp", "scp"):
            raise ValueError(f"method must be 'auto', 'ccp' or 'scp', got {method!r}")
        if method == "ccp" and not self.structure.is_affine:
            raise ValueError(f"structure {structure_id!r} has no affine form: use method='scp'")
        self.method = method
        self.tol, self.rho_tol, self.max_iter, self.max_refine = tol, rho_tol, max_iter, max_refine
        self.stride, self.trust_radius, self.screen, self.track = stride, trust_radius, screen, track
        self.extrapolate = extrapolate
        #: an SCP descent may stop at slow linear convergence (the front sets it when its polish follows)
        self.handover = False
        if constraint not in ("soc", "disc"):
            raise ValueError(f"constraint must be 'soc' or 'disc', got {constraint!r}")
        self.constraint = constraint
        self.backend = resolve_backend(backend)
        self.constraints = tuple(constraints)
        self.bounds = self.spec.bounds()
        self.n_p = self.bounds.shape[0]
        self.grid = ConstraintGrid(problem, self.structure, self.ev, self.n_p, stride=stride,
                                   stability_margin=stability_margin)
        if self.grid.box:
            # the box constraint is the tangent of a convex distance (an SOC row); it has no disc form
            self.constraint = "soc"
        tr = problem.transparency
        self.cost_scale = tr.weights() / math.log(tr.log_base)
        self.s_cost = self.ev.s_cost
        self.model = make_model(method, self.structure, self.s_cost, self.grid)

    # ------------------------------------------------------------- the parts
    @property
    def box(self) -> bool:
        """``worst_case = "box"``: one constraint per frequency on the value set of P Z_eq over the box."""
        return self.grid.box

    @property
    def stab_rows(self) -> np.ndarray:
        """Stability corners that are not robustness corners (constraint rows after the ρ rows), shape (n, 3)."""
        return self.grid.stab_rows

    def set_level(self, epsilon: float) -> None:
        """Scale the grid's stability rows for level ``epsilon`` (:meth:`ConstraintGrid.set_level`)."""
        self.grid.set_level(epsilon)

    def init_constraint_grid(self, theta) -> None:
        """Every ``stride``-th robustness-grid point and the minima of |1 + L| at ``theta``."""
        self.grid.init(theta)

    def ratio(self, theta) -> np.ndarray:
        """|1 + L| on the constraint grid, κ-scaled, shape (n_rows, n_con) (:meth:`ConstraintGrid.ratio`)."""
        return self.grid.ratio(theta)

    def offending_frequencies(self, theta, epsilon: float) -> tuple:
        """:meth:`ConstraintGrid.offending_frequencies`."""
        return self.grid.offending_frequencies(theta, epsilon)

    def costs(self, theta) -> np.ndarray:
        """True C of designs ``theta`` (n_sets, n_params) [-], exactly as the evaluator computes it."""
        # the evaluator's own sum (fixed order, thread-count independent): one definition of C
        return self.ev.transparency_cost(theta)

    def cost(self, theta) -> float:
        """True C of one design [-], exactly as the evaluator computes it."""
        return float(self.costs(theta)[0])

    def meets_constraints(self, theta) -> bool:
        """Every further constraint's check holds at ``theta`` (True without any)."""
        return all(c.check(np.asarray(theta, dtype=float)) for c in self.constraints)

    # --------------------------------------------------------- subproblem
    def build(self, theta0: np.ndarray, epsilon: float, lower: np.ndarray, upper: np.ndarray,
              active: np.ndarray | None = None) -> Subproblem:
        """The convexified subproblem at anchor ``theta0`` for level ``epsilon`` (:mod:`.blocks`).

        Blocks: the box 0 ≤ ξ ≤ 1, the majorised cost's cones, the margin
        rows (``constraint="disc"``: half-planes, else tangent cones) and the
        further constraints.

        Parameters
        ----------
        active : ndarray of bool, shape (n_points,), optional
            Constraint points to include (default: all; :meth:`ConstraintGrid.point_ratio`'s order).
        """
        D = np.maximum(upper - lower, 1e-12)
        cc, Bc = self.model.cost(theta0)                           # (K,), (K, n_p)
        z0c = cc + Bc @ theta0
        cs, Bs = self.model.constraint(theta0)                     # (M,), (M, n_p)
        z0s = cs + linear_term(Bs, theta0)
        g_anchor = self.grid.anchor_points(z0s)
        pk = slice(None) if active is None else np.flatnonzero(active)
        ci, fi = self.grid.point_row[pk], self.grid.point_col[pk]
        g = g_anchor[pk]
        # each row's own level: ε on the ρ rows, ε/κ on the stability rows
        eps_row = epsilon / self.grid.kappa[ci] if self.grid.has_stability_rows else epsilon
        w = 1.0 / np.abs(z0s[fi])                                  # row scaling of each cone
        # Z_c = c + B θ = (c + B lower) + (B D) ξ
        c_s = (cs[fi] + linear_term(Bs[fi], lower)) * w
        B_s = Bs[fi] * D[None, :] * w[:, None]
        if self.constraint == "disc" and epsilon < 1.0:
            margin = DiscBlock(z0s[fi], c_s, B_s, g, eps_row, w)
        else:
            u = z0s[fi] + g
            margin = TangentBlock(np.conj(u) / np.abs(u), c_s, B_s, g, eps_row, w)
        wc = 1.0 / np.abs(z0c)
        cost = CostBlock((cc + Bc @ lower) * wc, Bc * D[None, :] * wc[:, None])
        blocks = [BoxBlock(self.n_p), cost, margin]
        if self.constraints:
            anchor = Anchor(np.asarray(theta0, dtype=float), lower, D, float(epsilon), self.model)
            blocks += [c.block(anchor) for c in self.constraints]
        return Subproblem(blocks, self.n_p, self.cost_scale)
