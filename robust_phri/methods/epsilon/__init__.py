"""ε-constraint Pareto front: min C subject to ρ ≥ ε, traced downwards in ε.

For each level ε the design problem

    minimise   C(θ) = Σ_k W_k log_b(|Z_c(jω_k; θ)| / (|P(jω_k)| z_ref))
    subject to |Z_c(jω_j; θ) + g_ij| ≥ ε |Z_c(jω_j; θ)|   for every ω_j, corner i,
               lower ≤ θ ≤ upper,

(g_ij = P(jω_j) Z_eq,i(jω_j); the constraint is |1 + L| ≥ ε multiplied by
|Z_c|) is solved by a convex-concave procedure (CCP).  At an anchor θ0:

* the constraint |Z_c + g| ≥ ε|Z_c| says "Z_c outside the disc of centre
  −g/(1−ε²), radius ε|g|/(1−ε²)"; by default (``constraint="disc"``) it is
  replaced by the supporting half-plane at the disc point nearest Z_c(θ0), a
  linear row and the largest convex inner approximation (ε < 1);
  ``constraint="soc"`` replaces the convex left side |Z_c + g| by its tangent
  at θ0 instead (an inner second-order cone);
* with ``worst_case = "box"`` the value set of g = P Z_eq over the box is a
  zonotope G per frequency, and the constraint is |Z_c + g| ≥ ε|Z_c| for
  all g ∈ G: with g* the point of G nearest −Z_c(θ0) and n0 = (Z_c(θ0) +
  g*)/|Z_c(θ0) + g*|, min_{g∈G} |Z_c + g| ≥ Re(conj(n0) Z_c) + min_{g∈G}
  Re(conj(n0) g) (the support function, = Re(conj(n0) g*)), the tangent
  of the convex distance from −Z_c to G; requiring it ≥ ε|Z_c| is one SOC
  per frequency (the nearest edge or vertex at the anchor), an inner
  approximation exact at θ0 (:meth:`EpsilonSolver._anchor_g`); the
  screening, refinement and verification use the box distance;
* log is concave, so C is majorised by Σ_k W_k |Z_c(jω_k; θ)| / |Z_c(jω_k; θ0)|
  / ln b + const, a sum of norms.

Each subproblem is an SOCP solved by Clarabel, called directly through
:func:`_solve` with matrices assembled by numpy (CSC built directly; the
affine model on the constraint grid is cached and only extended when the
grid grows).  The constraint set changes between solves (screening of
near-active points, grid refinement), so a fixed-size cvxpy DPP problem
must be padded: measured by ``tests/benchmarks/bench_epsilon.py`` on 298
subproblems of the foac-0.4 front (23 variables, padded to 182 linear rows
+ 21 SOC(3)), cvxpy with ``cp.Parameter`` built once (DPP) and re-solved
with ``solver=cp.CLARABEL`` took a median 15.2 ms per subproblem
(parameter update + solve), the direct call 0.75 ms (load 3.1 on 2 cores;
6.0 vs 0.70 ms at load 1.2), with the same solutions to 2e-6; hence no
cvxpy backend.  The ``"disc"`` rows are cheaper for Clarabel than
``"soc"``'s cones (median 0.74 vs 1.80 ms per subproblem on the same
100-level front at load 1.2, 0.81 vs 1.13 s in all), hence the default.

Only the constraint points with |1 + L| < ``screen`` · ε at the anchor
enter a subproblem; the rest are checked at its solution.  The true C can
only decrease from one CCP iterate to the next; iterations stop when its
relative change falls below ``tol``.  Structures without an affine form
(and, on request, affine ones: ``method="scp"``) are handled by sequential
convex programming: Z_c is linearised with :meth:`Structure.jacobian`, a
box trust region bounds the step, and a step is accepted only when the true
C decreases and the true constraint holds on the constraint grid.  The step
ends on the linearised constraint, which the curvature of Z_c misses; a
second-order correction (:meth:`EpsilonSolver._correct`, least-norm moves
onto the re-linearised constraints) puts it back before the test, so that
steps are not rejected for that (foac-free-alpha at ρ = 0.75 from the
α-sweep's best design, ``test_scp_reaches_the_free_alpha_optimum...`` in
tests/test_order.py: 44 subproblems, 16 steps and 28 correction solves, to
C = 21.03; without the correction the 200-iteration limit, at C = 21.42).

The constraint grid is a subset of the evaluator's robustness grid; every
accepted point is verified with :meth:`DesignEvaluator.evaluate` (dense
grid, argument-principle stability), and when the verified ρ falls short of
ε by more than ``rho_tol`` the offending frequencies are added and the level
is solved again.  Because C can have several local minima on ρ = ε (the
front of foac-0.4 switches branch near ρ ≈ 0.4–0.5), :func:`epsilon_front`
also descends from the best design of a coarse candidate grid when that
one is competitive (abandoned as soon as it cannot beat the warm-started
result).  In the smooth part of the front each level starts from the
extrapolation of the previous optima along ε, verified by the evaluator
(:meth:`EpsilonSolver.predict`), which saves about one subproblem per level.

Where ρ = ε is curved, CCP steps walk along it one constraint sample at a
time; :meth:`EpsilonSolver._extrapolate` extends such steps and moves them
back onto the constraint grid's ρ ≥ ε by Newton steps (verified by the
evaluator), and the constraint grid follows each minimum of |1 + L| on the
evaluator's fine refinement grid, so that verified designs are rarely short.

Near the optimum CCP converges about quadratically on the paper fronts
(ΔC contracts by 1e-5…3e-3 per step), so a level started from a verified
prediction stops after one subproblem when the rate measured at the
neighbouring levels says the rest is below ``tol`` (``early_stop`` of
:func:`epsilon_front`; capped so that the first step itself changed C by at
most ``EARLY_STOP_CAP`` · tol).  When a restart finds another branch, it is
carried back up to the levels above while it wins there (``backtrack``);
without that the 100-level foac-0.7 front stayed 0.080 above the
paper-resolution grid at ε = 0.038.  A level whose verified design is
unstable (the path crossed −1 between constraint samples, seen at ε = 0.001)
adds the fine samples where the path first lost stability; a level whose ε
must be raised (the evaluator's parabolic ρ below the samples) raises its
anchor onto it too, else the attempt would repeat.

Stability scenarios other than the robustness one (e.g. contact, k_eq up
to 3000 N/m in problems/franka_contact.toml) add constraint rows after the
ρ rows: at each of their corners that is not a robustness corner,
|1 + L| ≥ min(``STABILITY_MARGIN``, ε) on the constraint grid, linearised
at the anchor exactly like the ρ rows (so the segment from a stable anchor
stays off −1 on the samples), screened, and tracked at their local minima
(:meth:`EpsilonSolver.offending_frequencies`).  They are written as
κ|1 + L| ≥ ε with κ = max(1, ε/margin) (:meth:`EpsilonSolver.set_level`),
so that every comparison with ε holds for them unchanged; an anchor with
less contact margin than that lowers only their requirement
(:meth:`EpsilonSolver._fit_stability_rows`), never ε of the ρ rows.  The
verification (:meth:`DesignEvaluator.evaluate`) decides stability at every
stability corner.  A problem whose stability scenarios are the robustness
scenario (the paper's: S1) has no such rows: its fronts are bitwise those
without this.  On the contact problem every level from ρ ≈ 0.73 down was
``unstable`` before (the free-motion optimum is unstable in contact); now
each returns the least-C design stable in both scenarios, verified.

Speed: the ε-front evaluates one to a few designs at a time, for which a
parallel launch of the evaluator's numba kernels costs far more than the
work (11 ms vs 0.09 ms per one-design :meth:`DesignEvaluator.evaluate` on a
loaded 2-core machine), so :func:`epsilon_front` and :func:`solve_level`
run them on the calling thread (:func:`_one_thread`).  Everything here is
numerical: no printing, no I/O.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import clarabel
import numba
import numpy as np
import pandas as pd
import scipy.sparse as sp

from ..metrics.kernels import affine_offending
from ...model.loop import equivalent_impedance
from ..metrics import DesignEvaluator, box_terms, zonotope_distance, zonotope_nearest
from ..problem import Problem, StructureSpec

__all__ = [
    "EPSILON_COLUMNS",
    "LevelResult",
    "SubproblemError",
    "EpsilonSolver",
    "epsilon_front",
    "solve_level",
    "most_robust_design",
]

#: Columns of :func:`epsilon_front`, parameters inserted after ``epsilon``.
EPSILON_COLUMNS = ("structure", "epsilon", "transparency_cost", "vector_margin", "stable",
                   "iterations", "solve_time_s", "status")

ProgressCallback = Callable[[int, int], None]

#: Allowed violation of |1 + L| ≥ ε at a constraint point by a returned
#: subproblem solution (Clarabel's default feasibility tolerance is 1e-8) [-].
FEAS_TOL = 1e-7

#: Smallest |1 + L| required on the constraint grid at a stability corner that
#: is not a robustness corner (e.g. a contact scenario's), while ε ≥ it; below
#: that level such corners need ε, like the robustness corners [-].  These rows
#: keep the segment from a stable anchor off −1 at those corners on the
#: samples (as the ρ rows do at theirs), so that the verified design stays
#: stable in every stability scenario; the margin only needs to exceed the
#: linearisation error: 0.02 is well below the contact margins of the optimal
#: designs of problems/franka_contact.toml (it costs no C there).
STABILITY_MARGIN = 0.02

#: Relative size of C differences between descents that reach the same local
#: minimum (CCP stopping noise, measured on the paper fronts: up to ~1e-4 ·
#: max(1, |C|)); a restart counts as another branch only when it wins by more,
#: and a restart descent that cannot win by more is abandoned [-].
STOP_NOISE = 1e-4

#: A level may stop after its first CCP step only when that step changed C by
#: at most EARLY_STOP_CAP · tol · max(1, |C|) (see :func:`epsilon_front`'s
#: ``early_stop``) [-].
EARLY_STOP_CAP = 30.0

_OK = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}
_INFEASIBLE = {clarabel.SolverStatus.PrimalInfeasible, clarabel.SolverStatus.AlmostPrimalInfeasible}


@contextlib.contextmanager
def _one_thread():
    """Run the evaluator's compiled kernels on the calling thread only.

    The ε-front evaluates one to a few designs at a time; a parallel numba
    launch then costs far more than the work (measured 11 ms per one-design
    :meth:`DesignEvaluator.evaluate` with 2 OpenMP threads on a loaded
    2-core machine, 0.09 ms with one).  Results are identical: every design
    is an independent iteration of the kernels' ``prange``.  numba's thread
    count is per calling thread, and it is restored on exit.
    """
    n = numba.get_num_threads()
    _outer.counts.append(n)
    numba.set_num_threads(1)
    try:
        yield
    finally:
        _outer.counts.pop()
        numba.set_num_threads(n)


class _OuterThreads(threading.local):
    """Per Python thread: numba thread counts in force when :func:`_one_thread` was entered (innermost last)."""

    def __init__(self) -> None:
        self.counts: list[int] = []


_outer = _OuterThreads()


@contextlib.contextmanager
def _outer_thread_count():
    """Inside :func:`_one_thread`: the caller's thread count again, for a batch of designs.

    The start and candidate grids of :func:`epsilon_front` evaluate
    thousands of designs in one call, where the parallel kernels pay off
    (setup of the foac-0.4 front 0.062 → 0.040 s on 2 idle cores).
    """
    if not _outer.counts:
        yield
        return
    n = numba.get_num_threads()
    numba.set_num_threads(_outer.counts[-1])
    try:
        yield
    finally:
        numba.set_num_threads(n)


def _single_threaded(func):
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with _one_thread():
            return func(*args, **kwargs)
    return wrapper


class SubproblemError(RuntimeError):
    """A convex subproblem that the solver did not solve; ``status`` is the table status."""

    def __init__(self, status: str) -> None:
        super().__init__(status)
        self.status = status


@dataclass
class ConicProblem:
    """Clarabel data: min qᵀx s.t. b − A x ∈ K (``cones`` as Clarabel cone objects)."""

    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    cones: list


@functools.lru_cache(maxsize=None)
def _settings() -> clarabel.DefaultSettings:
    """Clarabel settings, made once (Clarabel copies them into each solver)."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # C is only needed to a relative 1e-6 (the CCP stopping rule): 1e-7 gaps
    # save a few interior-point iterations over Clarabel's default 1e-8
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-7
    return settings


@functools.lru_cache(maxsize=None)
def _fast_settings() -> clarabel.DefaultSettings:
    """:func:`_settings` without iterative refinement of the KKT solves.

    The subproblems are small with O(1) entries (see ``EpsilonSolver.build``):
    refinement took a third of the solve time (0.120 → 0.076 s over the 202
    subproblems of the foac-0.4 front, same interior-point iterations,
    solutions within 3e-6).  :func:`_solve` checks the solution's residual
    and solves again with refinement when it is not clean.
    """
    settings = _settings()
    fast = clarabel.DefaultSettings()
    for name in ("verbose", "tol_gap_abs", "tol_gap_rel"):
        setattr(fast, name, getattr(settings, name))
    fast.iterative_refinement_enable = False
    return fast


#: Largest violation of a cone by b − A x accepted from a solve without
#: iterative refinement (in the rows' O(1) scaling; a third of ``FEAS_TOL``,
#: so that accepted steps stay within the subproblem's own tolerance); a
#: larger one is solved again with refinement (about 1 in 10 subproblems).
RESIDUAL_TOL = 0.3 * FEAS_TOL


def _residual_ok(problem: ConicProblem, x: np.ndarray) -> bool:
    """b − A x in the cones (nonnegative and second-order) to within ``RESIDUAL_TOL``."""
    r = problem.b - problem.A @ x
    tol = RESIDUAL_TOL
    cones = problem.cones
    n_lin = cones[0].dim if isinstance(cones[0], clarabel.NonnegativeConeT) else -1
    if n_lin >= 0 and r.size - n_lin == 3 * (len(cones) - 1):
        # the layout of ``EpsilonSolver.build``: nonnegative rows, then SOC(3) blocks
        soc = r[n_lin:].reshape(-1, 3)
        return bool(r[:n_lin].min(initial=np.inf) >= -tol
                    and np.all(soc[:, 0] - np.hypot(soc[:, 1], soc[:, 2]) >= -tol))
    k = 0
    for cone in cones:
        d = cone.dim
        part = r[k : k + d]
        if isinstance(cone, clarabel.NonnegativeConeT):
            ok = part.min(initial=np.inf) >= -tol
        elif isinstance(cone, clarabel.SecondOrderConeT):
            ok = part[0] - np.linalg.norm(part[1:]) >= -tol
        else:  # a cone this check does not know: refine
            return False
        if not ok:
            return False
        k += d
    return True


@functools.lru_cache(maxsize=8)
def _zero_p(n: int) -> sp.csc_matrix:
    """The zero quadratic term (the subproblems are linear-conic)."""
    return sp.csc_matrix((n, n))


def _solve(problem: ConicProblem) -> np.ndarray:
    """Solve one SOCP with Clarabel and return x.

    Module level so that tests can monkeypatch it to inject failures.

    Raises
    ------
    SubproblemError
        ``"infeasible"`` or ``"solver_error: <Clarabel status>"``.
    """
    n = problem.q.size
    sol = clarabel.DefaultSolver(_zero_p(n), problem.q, problem.A, problem.b, problem.cones, _fast_settings()).solve()
    if sol.status in _OK:
        x = np.asarray(sol.x, dtype=float)
        if _residual_ok(problem, x):
            return x
    sol = clarabel.DefaultSolver(_zero_p(n), problem.q, problem.A, problem.b, problem.cones, _settings()).solve()
    if sol.status in _OK:
        return np.asarray(sol.x, dtype=float)
    if sol.status in _INFEASIBLE:
        raise SubproblemError("infeasible")
    raise SubproblemError(f"solver_error: {sol.status}")


#: Level statuses of a verified design with ρ ≥ ε − rho_tol (every other status is a failed level).
OK_STATUSES = ("optimal", "refined", "max_iterations", "path_best")


@dataclass
class LevelResult:
    """Outcome of one ε level.

    Attributes
    ----------
    epsilon : float
        Required vector margin ε [-].
    theta : ndarray, shape (n_params,)
        Design (NaN when the level failed), in the structure's units.
    cost_history : list of float
        True C [-] of the accepted iterates of the last solve, anchor first;
        non-increasing.
    status : str
        ``"optimal"``, ``"refined"`` (constraint grid was refined),
        ``"max_iterations"`` (verified, but CCP/SCP hit ``max_iter``),
        ``"path_best"`` (verified, ρ ≥ ε − rho_tol, not a converged
        optimum: the descent left the stable or ρ ≥ ε region between
        constraint samples and no refinement helped, or ended above its
        anchor's C or above the C of the level above; the lowest-C verified
        design on its path, or the level above's design),
        ``"short"`` (verified ρ < ε − rho_tol even after refinement),
        ``"unstable"`` (verification found the loop unstable),
        ``"infeasible"`` or ``"solver_error: ..."`` (subproblem failed),
        ``"abandoned"`` (internal: a restart descent that could not beat
        the warm-started result; never in a front table).
    iterations : int
        Convex subproblems solved for this level (all refinements).
    solve_time_s : float
        Time spent inside the solver for this level [s].
    transparency_cost, vector_margin : float
        Verified C and ρ [-] (NaN when failed; ρ NaN when unstable).
    stable : bool
        Verified closed-loop stability.
    refinements : int
        Times the constraint grid was refined for this level.
    """

    epsilon: float
    theta: np.ndarray
    cost_history: list = field(default_factory=list)
    status: str = "optimal"
    iterations: int = 0
    solve_time_s: float = 0.0
    transparency_cost: float = math.nan
    vector_margin: float = math.nan
    stable: bool = False
    refinements: int = 0

    @property
    def ok(self) -> bool:
        """True for a verified point that satisfies ρ ≥ ε − rho_tol."""
        return self.status in OK_STATUSES


def _local_minima(y: np.ndarray, level: float) -> np.ndarray:
    """Mask of the samples of each row that are local minima below ``level`` (ends compared with their one neighbour)."""
    idx = y < level
    idx[:, 1:] &= y[:, 1:] <= y[:, :-1]
    idx[:, :-1] &= y[:, :-1] <= y[:, 1:]
    return idx


class EpsilonSolver:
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
        and added if violated (so this only affects speed).
    extrapolate : bool
        Safeguarded extrapolation of CCP steps (see ``_extrapolate``).
    track : float
        The local minima of |1 + L| below ``track`` · ε at each iterate are
        followed: their fine-grid samples (where the evaluator refines ρ)
        are added to the constraint grid.
    constraint : {"disc", "soc"}
        Convexification of |Z_c + g| ≥ ε|Z_c| (default ``"disc"``, see the
        module docstring for the timings): ``"soc"`` replaces |Z_c + g| by
        its tangent at θ0 (a second-order cone); ``"disc"`` writes the
        constraint as "Z_c outside the disc of centre −g/(1−ε²), radius
        ε|g|/(1−ε²)" and keeps the supporting half-plane at the disc point
        nearest Z_c(θ0) (a linear row; the largest convex inner
        approximation, valid for ε < 1).  Both are exact at θ0.
    """

    def __init__(self, problem: Problem, structure_id: str, *, method: str = "auto", tol: float = 1e-6,
                 rho_tol: float = 1e-6, max_iter: int = 200, max_refine: int = 5, stride: int = 4,
                 trust_radius: float = 0.05, screen: float = 1.05, extrapolate: bool = True,
                 constraint: str = "disc", track: float = 1.25,
                 stability_margin: float = STABILITY_MARGIN) -> None:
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
        if constraint not in ("soc", "disc"):
            raise ValueError(f"constraint must be 'soc' or 'disc', got {constraint!r}")
        self.constraint = constraint
        #: ``worst_case = "box"``: one constraint per frequency on the value set of P Z_eq over the box
        self.box = self.ev.worst_case == "box"
        if self.box:
            # the box constraint is the tangent of a convex distance (an SOC row); it has no disc form
            self.constraint = "soc"
        self.bounds = self.spec.bounds()
        self.n_p = self.bounds.shape[0]

        ev = self.ev
        rob = ev.corners[ev.rob_idx]
        # a corner with Z_eq ≡ 0 has |1 + L| ≡ 1: no constraint for ε ≤ 1
        self.rob = rob[np.any(rob != 0, axis=1)]
        # the corners of the stability scenarios other than the robustness one
        # (e.g. contact) that are not robustness corners: constraint rows
        # |1 + L| ≥ min(stability_margin, ε) after the ρ rows.  The robustness
        # scenario's own other corners stay with the verification, as before
        # (its fronts are unchanged); the box mode's stability is its zero
        # exclusion, verified.
        others = tuple(n for n in problem.stability_scenarios if n != problem.robustness.scenario)
        stab = problem.stability_corners(others) if others and not self.box else np.empty((0, 3))
        stab = stab[np.any(stab != 0, axis=1)]
        self.stab_rows = stab[~(stab[:, None, :] == self.rob[None, :, :]).all(axis=2).any(axis=1)]
        self.n_rob = self.rob.shape[0]
        self.stability_margin = float(stability_margin)
        #: per constraint row, the factor κ of the scaled ratio κ|1 + L| ≥ ε (1 on the ρ rows)
        self._kappa = np.ones(self.n_rob + self.stab_rows.shape[0])
        self._stab_req = self.stability_margin  # |1 + L| required at those rows at the current level
        self.omega_dense = ev.omega
        self._log_omega_dense = np.log(ev.omega)
        # the evaluator refines ρ on a grid refine_factor times denser (its
        # samples at every refine_factor-th point are the dense grid's, checked
        # below); the constraint grid follows the minima on that fine grid
        self._fine_factor = int(getattr(ev, "refine_factor", 32))
        fine = ev.robustness_grid.denser(self._fine_factor).omega()
        aligned = fine.size == (ev.omega.size - 1) * self._fine_factor + 1 and np.allclose(
            fine[:: self._fine_factor], ev.omega, rtol=1e-12)
        self._omega_fine = fine if aligned else None
        self._fine_cache = None  # (g, affine model) on the fine grid, built on first use
        self._dense_basis = self.structure.affine_basis(1j * self.omega_dense) if self.structure.is_affine else None
        # evaluator results of the designs verified last (extrapolation trials),
        # reused when one of them is the level's result: the same call's numbers
        self._verified: dict = {}
        self.g_dense = self._g(1j * self.omega_dense)
        tr = problem.transparency
        self.cost_scale = tr.weights() / math.log(tr.log_base)
        self.s_cost = ev.s_cost
        self._cost_basis = self.structure.affine_basis(self.s_cost) if self.structure.is_affine else None
        if self._cost_basis is not None:
            cb = self._cost_basis
            self._cost_model = (cb.phi0, cb.phi.T)
        self._p_zero = {}
        self.omega_con = np.empty(0)
        self._con_sorted = np.empty(0)
        self.g_con = np.empty((self.g_dense.shape[0], 0), dtype=complex)
        self._reset_con_model()

    # ------------------------------------------------------------- helpers
    def _g(self, s: np.ndarray) -> np.ndarray:
        """P(s) Z_eq,i(s) for every constraint corner, shape (n_corners, n_s).

        Box mode: the centre and the generators of the value set of P Z_eq
        over the robustness box (:func:`robust_phri.methods.metrics.box_terms`),
        shape (1 + n_gen, n_s).
        """
        if self.box:
            a0, a = box_terms(self.problem.plant(s), s, self.ev.robustness_box)
            return np.vstack([a0[None, :], a])
        c = np.vstack([self.rob, self.stab_rows]) if self.stab_rows.size else self.rob
        return self.problem.plant(s)[None, :] * equivalent_impedance(s, c[:, 0], c[:, 1], c[:, 2])

    def _fit_stability_rows(self, r: np.ndarray, epsilon: float) -> np.ndarray:
        """Lower the stability rows' requirement to what the current iterate has, when it has less.

        ``r``: :meth:`ratio` at the iterate (rescaled in place and returned).
        The iterate (a stable anchor, or reached from one inside the convex
        set) keeps its contact margin; without this its shortfall at a
        stability row would lower ε of the ρ rows too (``_iterate`` never asks
        more than the anchor has), and the level would slide.
        """
        if not self.stab_rows.size or self.box:
            return r
        m = float(r[self.n_rob :].min(initial=np.inf))
        if 0.0 < m < epsilon:
            f = m / epsilon
            self._kappa[self.n_rob :] /= f
            self._stab_req *= f
            r[self.n_rob :] /= f
        return r

    def set_level(self, epsilon: float) -> None:
        """Scale the stability rows for level ``epsilon``: κ|1 + L| ≥ ε ⇔ |1 + L| ≥ min(stability_margin, ε)."""
        self._stab_req = min(self.stability_margin, float(epsilon))
        self._kappa[self.n_rob :] = max(1.0, float(epsilon) / self.stability_margin)

    def costs(self, theta) -> np.ndarray:
        """True C of designs ``theta`` (n_sets, n_params) [-], exactly as the evaluator computes it."""
        # the evaluator's own sum (fixed order, thread-count independent): one definition of C
        return self.ev.transparency_cost(theta)

    def cost(self, theta) -> float:
        """True C of one design [-], exactly as the evaluator computes it."""
        return float(self.costs(theta)[0])

    def _reset_con_model(self) -> None:
        # affine model c + B θ of Z_c on the constraint grid (CCP): it only
        # changes when the grid grows, so it is extended, never rebuilt
        self._con_model = (np.empty(0, dtype=complex), np.empty((0, self.n_p), dtype=complex))

    def add_frequencies(self, omega) -> int:
        """Add frequencies [rad/s] to the constraint grid; returns how many were new."""
        omega = np.asarray(omega, dtype=float).ravel()
        # membership by binary search in a sorted copy of the grid: setdiff1d
        # (sort and unique of the whole grid) cost more than the rest of a
        # step's bookkeeping
        known = self._con_sorted
        k = np.minimum(np.searchsorted(known, omega), max(known.size - 1, 0))
        new = np.unique(omega[known[k] != omega] if known.size else omega)
        if new.size:
            self._con_sorted = np.sort(np.concatenate([known, new]))
        if new.size:
            self.omega_con = np.concatenate([self.omega_con, new])
            self.g_con = np.concatenate([self.g_con, self._g(1j * new)], axis=1)
            if self.structure.is_affine:
                basis = self.structure.affine_basis(1j * new)
                c0, B0 = self._con_model
                self._con_model = (np.concatenate([c0, basis.phi0]), np.vstack([B0, basis.phi.T]))
        return int(new.size)

    def init_constraint_grid(self, theta) -> None:
        """Every ``stride``-th robustness-grid point and the minima of |1 + L| at ``theta``."""
        self.omega_con = np.empty(0)
        self._con_sorted = np.empty(0)
        self.g_con = np.empty((self.g_dense.shape[0], 0), dtype=complex)
        self._reset_con_model()
        self.add_frequencies(self.omega_dense[:: self.stride])
        self.add_frequencies(self.offending_frequencies(theta, np.inf))

    def _z_con(self, theta) -> np.ndarray:
        """Z_c on the constraint grid, shape (n_con,) or (n_sets, n_con) for 2-D ``theta``."""
        theta = np.asarray(theta, dtype=float)
        if self.structure.is_affine:
            c, B = self._con_model
            return c + theta @ B.T
        return self.structure.impedance(1j * self.omega_con, theta)

    def ratio(self, theta) -> np.ndarray:
        """|Z_c + g| / |Z_c| = |1 + L| on the constraint grid, shape (n_corners, n_con).

        The stability rows (after the ρ rows) are scaled by κ (:meth:`set_level`),
        so that every row's constraint reads ratio ≥ ε.
        """
        z = self._z_con(theta)
        if self.box:
            return self._box_ratio(z, self.g_con)[None, :]
        r = np.abs(z[None, :] + self.g_con) / np.abs(z)[None, :]
        if self.stab_rows.size:
            r[self.n_rob :] *= self._kappa[self.n_rob :, None]
        return r

    def dense_ratio(self, theta) -> np.ndarray:
        """|1 + L| on the evaluator's robustness grid, shape (n_corners, n_omega) (stability rows unscaled)."""
        theta = np.asarray(theta, dtype=float)
        if self._dense_basis is not None:
            b = self._dense_basis
            z = b.phi0 + theta @ b.phi
        else:
            z = self.structure.impedance(1j * self.omega_dense, theta)
        if self.box:
            return self._box_ratio(z, self.g_dense)[None, :]
        return np.abs(1.0 + self.g_dense / z[None, :])

    def _ratio_at(self, omega: np.ndarray, theta) -> np.ndarray:
        """|1 + L| (ρ corners) or its box minimum at frequencies ``omega`` [rad/s], shape (n_rows, n_omega)."""
        z = self.structure.impedance(1j * omega, theta)
        if self.box:
            return self._box_ratio(z, self._g(1j * omega))[None, :]
        return np.abs(1.0 + self._g(1j * omega)[: self.n_rob] / z[None, :])

    # --------------------------------------------------------- box worst case
    @staticmethod
    def _box_ratio(z: np.ndarray, g: np.ndarray) -> np.ndarray:
        """min over the box of |Z_c + P Z_eq| / |Z_c| = min |1 + L|, shape of ``z``.

        ``g`` holds the centre and the generators of P Z_eq over the box
        (rows of :meth:`_g`), broadcast against ``z`` along the last axes.
        """
        return zonotope_distance(1.0 + g[0] / z, g[1:] / z[None])

    def _anchor_g(self, z0: np.ndarray) -> np.ndarray:
        """The values of P Z_eq whose constraints |Z_c + g| ≥ ε|Z_c| are linearised at Z_c = ``z0`` (constraint grid).

        Corners: every corner's P Z_eq (``g_con``).  Box: per frequency the
        point g* of the value set G nearest −Z_c(θ0), shape (1, n_con): with
        n0 = (z0 + g*)/|z0 + g*|, Re(conj(n0) g*) = min_{g ∈ G} Re(conj(n0) g)
        (support function), so the corners' tangent row Re(conj(n0)(Z_c +
        g*)) ≥ ε|Z_c| is min_{g ∈ G} |Z_c + g| ≥ … linearised: an inner
        approximation valid for every g ∈ G, exact at θ0 (the tangent of the
        convex distance from −Z_c to G).
        """
        if not self.box:
            return self.g_con
        g = self.g_con
        return (zonotope_nearest(z0 + g[0], g[1:]) - z0)[None, :]

    def offending_frequencies(self, theta, epsilon: float) -> np.ndarray:
        """Dense-grid frequencies near each local minimum of |1 + L| below ``epsilon`` [rad/s].

        For each such minimum the sample, its two neighbours and the vertex of
        the parabola in ln ω (where the evaluator's refined ρ sits) are returned.
        Each corner's global minimum is always included (the evaluator
        refines ρ there); with ``epsilon = inf`` only those.  The stability
        rows are treated alike, unscaled (|1 + L| below ``epsilon``): the
        samples must follow the minima where a contact loop could cross −1
        between them, not only those near its requirement.
        """
        return self._offending(np.asarray(theta, dtype=float), float(epsilon), None, True)

    def _offending(self, theta, epsilon: float, rows, always: bool) -> np.ndarray:
        """:meth:`offending_frequencies` of constraint rows ``rows`` (None: all) [rad/s].

        ``always``: each row's global minimum too (the compiled pass always
        includes it, so rows without a minimum below ``epsilon`` must not be
        passed with ``always=False``).
        """
        w = self.omega_dense
        # (the compiled pass computes the corners' |1 + L|: the box takes the numpy path)
        if self._omega_fine is not None and self._dense_basis is not None and not self.box:
            g_f, basis_f = self._fine_terms()
            g_d = self.g_dense
            if rows is not None:
                g_d, g_f = np.ascontiguousarray(g_d[rows]), np.ascontiguousarray(g_f[rows])
            b = self._dense_basis
            near, vertex = affine_offending(theta, b.phi0, b.phi, g_d,
                                            basis_f.phi0, basis_f.phi, g_f, self._fine_factor, float(epsilon) ** 2)
            return np.unique(np.concatenate([w[near], self._omega_fine[vertex]]))
        y = self.dense_ratio(theta) ** 2
        row_id = np.arange(y.shape[0])
        if rows is not None:
            y, row_id = y[rows], row_id[rows]
        idx = np.zeros_like(y, dtype=bool) if np.isinf(epsilon) else _local_minima(y, epsilon**2)
        if always:
            # each corner's smallest sample always: the evaluator refines ρ around
            # it, where a dip between samples can be far deeper than the samples
            idx[np.arange(y.shape[0]), np.argmin(y, axis=1)] = True
        rows_i, cols = np.nonzero(idx)
        inner = (cols > 0) & (cols < w.size - 1)
        r, c = rows_i[inner], cols[inner]
        y0, y1, y2 = y[r, c - 1], y[r, c], y[r, c + 1]
        curv = y0 - 2 * y1 + y2
        lw = self._log_omega_dense
        h = lw[1] - lw[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(curv > 0, 0.5 * h * (y0 - y2) / curv, 0.0)
        near = np.concatenate([cols, np.clip(cols - 1, 0, w.size - 1), np.clip(cols + 1, 0, w.size - 1)])
        q = self._fine_factor
        if self._omega_fine is not None and c.size:
            # the smallest fine-grid sample within one coarse step of each
            # minimum, and its neighbours: where the evaluator's refinement
            # finds ρ, so that a design feasible on the constraint grid is
            # rarely short when verified
            wf = self._omega_fine
            J = np.clip(c[:, None] * q + np.arange(-q, q + 1)[None, :], 0, wf.size - 1)
            yf = self._fine_ratio2(theta, row_id[r][:, None], J)
            j = J[np.arange(J.shape[0]), np.argmin(yf, axis=1)]
            vertex = wf[np.clip(np.concatenate([j - 1, j, j + 1]), 0, wf.size - 1)]
        else:
            # quantised so that the vertices of successive iterates mostly
            # coincide and the constraint grid grows slowly
            k = np.round(np.clip(off, -h, h) * q / h).astype(int)
            vertex = np.exp(lw[c] + k * h / q)
        return np.unique(np.concatenate([w[near], vertex]))

    def _crossing(self) -> np.ndarray:
        """First design found unstable along the last descent's path of iterates (32 steps per segment)."""
        path = np.array(self._path)
        k = int(np.argmin(self.ev.evaluate(path)["stable"]))
        if k == 0:
            return path[-1]
        seg = path[k - 1][None, :] + np.linspace(0.0, 1.0, 33)[1:, None] * (path[k] - path[k - 1])[None, :]
        return seg[int(np.argmin(self.ev.evaluate(seg)["stable"]))]

    def _fine_window(self, theta, level: float) -> np.ndarray:
        """Fine-grid frequencies within one dense step of each local minimum of |1 + L| below ``level`` [rad/s]."""
        if self._omega_fine is None:
            return self.offending_frequencies(theta, level)
        cols = np.unique(np.nonzero(_local_minima(self.dense_ratio(theta), level))[1])
        q = self._fine_factor
        J = np.clip(cols[:, None] * q + np.arange(-q, q + 1)[None, :], 0, self._omega_fine.size - 1)
        return self._omega_fine[np.unique(J)]

    def _fine_terms(self):
        """(P Z_eq per constraint corner, affine basis or None) on the fine grid, built on first use."""
        if self._fine_cache is None:
            s = 1j * self._omega_fine
            basis = self.structure.affine_basis(s) if self.structure.is_affine else None
            self._fine_cache = (self._g(s), basis)
        return self._fine_cache

    def _fine_ratio2(self, theta, corner, idx) -> np.ndarray:
        """|1 + L|² at fine-grid indices ``idx`` for constraint corners ``corner`` (broadcast)."""
        g, basis = self._fine_terms()
        theta = np.asarray(theta, dtype=float)
        if basis is not None:
            # only the samples asked for (a product over the whole fine grid
            # would cost more than everything else here)
            z = basis.phi0[idx] + sum(t * basis.phi[k][idx] for k, t in enumerate(theta))
        else:
            z = self.structure.impedance(1j * self._omega_fine[idx.ravel()], theta).reshape(idx.shape)
        if self.box:
            return self._box_ratio(z, g[:, idx]) ** 2
        f = 1.0 + g[corner, idx] / z
        return f.real**2 + f.imag**2

    # --------------------------------------------------------- subproblem
    def _model(self, s: np.ndarray, theta0: np.ndarray):
        """Z_c(s; θ) ≈ c + B θ: exact (affine basis) for CCP, Jacobian linearisation for SCP."""
        if self.method == "ccp":
            if s is self.s_cost:
                return self._cost_model
            if s is None:
                return self._con_model
            basis = self.structure.affine_basis(s)
            return basis.phi0, basis.phi.T
        if s is None:
            s = 1j * self.omega_con
        z0 = self.structure.impedance(s, theta0)
        B = self.structure.jacobian(s, theta0).T
        return z0 - B @ theta0, B

    def build(self, theta0: np.ndarray, epsilon: float, lower: np.ndarray, upper: np.ndarray,
              active: np.ndarray | None = None) -> ConicProblem:
        """The convexified subproblem at anchor ``theta0`` for level ``epsilon``.

        Variables x = (ξ, t_1..t_K) with θ = lower + D ξ, D = diag(upper −
        lower), so that 0 ≤ ξ ≤ 1; t_k ≥ |Z_c(jω_k; θ)| / |Z_c(jω_k; θ0)| are
        the epigraph variables of the majorised cost.  Every cone is divided
        by |Z_c(θ0)| at its frequency, which leaves it unchanged but makes all
        entries O(1) (Clarabel then needs about half the iterations).

        Parameters
        ----------
        active : ndarray of bool, shape (n_corners, n_con), optional
            Constraint points to include (default: all).
        """
        n_p = self.n_p
        D = np.maximum(upper - lower, 1e-12)
        cc, Bc = self._model(self.s_cost, theta0)                 # (K,), (K, n_p)
        K = cc.size
        z0c = cc + Bc @ theta0
        cs, Bs = self._model(None, theta0)                         # (M,), (M, n_p)
        z0s = cs + Bs @ theta0
        g_anchor = self._anchor_g(z0s)
        if active is None:
            active = np.ones(g_anchor.shape, dtype=bool)
        ci, fi = np.nonzero(active)
        g = g_anchor[ci, fi]
        # each row's own level: ε on the ρ rows, ε/κ on the stability rows
        eps_row = epsilon / self._kappa[ci] if self.stab_rows.size else epsilon
        u = z0s[fi] + g
        uh = np.conj(u) / np.abs(u)
        w = 1.0 / np.abs(z0s[fi])                                  # row scaling of each cone
        # Z_c = c + B θ = (c + B lower) + (B D) ξ
        c_s = (cs[fi] + Bs[fi] @ lower) * w
        B_s = Bs[fi] * D[None, :] * w[:, None]
        disc = self.constraint == "disc" and epsilon < 1.0
        if disc:
            # |Z_c + g| ≥ ε|Z_c|  ⇔  Z_c outside the disc of centre −g/(1−ε²) and
            # radius ε|g|/(1−ε²); its supporting half-plane at the point nearest
            # Z_c(θ0) is the largest convex inner approximation: a linear row
            # Re(conj(n)(Z_c − centre)) − radius ≥ 0, n = unit normal
            centre = -g / (1.0 - eps_row**2)
            radius = eps_row * np.abs(g) / (1.0 - eps_row**2)
            nrm = z0s[fi] - centre
            nh = np.conj(nrm) / np.abs(nrm)
            lin_b = np.real(nh * (c_s - centre * w)) - radius * w
            lin_A = -np.real(nh[:, None] * B_s)
        else:
            # tangent of |Z_c + g| at θ0, scaled: ℓ(ξ) = lc + lB ξ
            lc = np.real(uh * (c_s + g * w))
            lB = np.real(uh[:, None] * B_s)
        wc = 1.0 / np.abs(z0c)
        c_c = (cc + Bc @ lower) * wc
        B_c = Bc * D[None, :] * wc[:, None]

        # rows: 2 n_p box rows, K cost cones, n_con constraint cones (3 rows each)
        box_A = np.vstack([-np.eye(n_p), np.eye(n_p)])
        box_b = np.concatenate([np.zeros(n_p), np.ones(n_p)])
        cost_A = np.zeros((K, 3, n_p))
        cost_A[:, 1] = -B_c.real
        cost_A[:, 2] = -B_c.imag
        cost_b = np.stack([np.zeros(K), c_c.real, c_c.imag], axis=1)
        if disc:
            n_lin = 2 * n_p + ci.size
            A_theta = np.vstack([box_A, lin_A, cost_A.reshape(-1, n_p)])
            b = np.concatenate([box_b, lin_b, cost_b.ravel()])
            cones = [clarabel.NonnegativeConeT(n_lin)] + [clarabel.SecondOrderConeT(3)] * K
        else:
            n_lin = 2 * n_p
            e = eps_row[:, None] if self.stab_rows.size else epsilon
            con_A = np.stack([-lB, -e * B_s.real, -e * B_s.imag], axis=1)
            con_b = np.stack([lc, eps_row * c_s.real, eps_row * c_s.imag], axis=1)
            A_theta = np.vstack([box_A, cost_A.reshape(-1, n_p), con_A.reshape(-1, n_p)])
            b = np.concatenate([box_b, cost_b.ravel(), con_b.ravel()])
            cones = [clarabel.NonnegativeConeT(n_lin)] + [clarabel.SecondOrderConeT(3)] * (K + ci.size)
        # CSC assembled directly (scipy's hstack/vstack cost more than the
        # arithmetic above): n_p dense columns, then one −1 per t_k column
        n_rows = A_theta.shape[0]
        t_rows = n_lin + 3 * np.arange(K)
        # (int32 indices: scipy would otherwise check and convert them)
        data = np.concatenate([A_theta.T.ravel(), -np.ones(K)])
        indices = np.concatenate([np.tile(np.arange(n_rows, dtype=np.int32), n_p), t_rows.astype(np.int32)])
        indptr = np.concatenate([np.arange(n_p + 1, dtype=np.int32) * n_rows,
                                 n_p * n_rows + np.arange(1, K + 1, dtype=np.int32)])
        A = sp.csc_matrix((data, indices, indptr), shape=(n_rows, n_p + K))
        q = np.concatenate([np.zeros(n_p), self.cost_scale])
        return ConicProblem(q, A, b, cones)

    def _step(self, theta0, epsilon, lower, upper, active):
        """One convex subproblem; returns the new θ (clipped to the box against solver round-off)."""
        t = time.perf_counter()
        try:
            x = _solve(self.build(theta0, epsilon, lower, upper, active))
        except SubproblemError:
            raise
        except Exception as exc:  # a solver crash is a recorded failure, never a lost level
            raise SubproblemError(f"solver_error: {type(exc).__name__}: {exc}") from exc
        finally:
            self._solve_time += time.perf_counter() - t
            self._iters += 1
        xi = x[: self.n_p]
        if not np.all(np.isfinite(xi)):
            raise SubproblemError("solver_error: non-finite solution")
        return np.clip(lower + np.maximum(upper - lower, 1e-12) * xi, lower, upper)

    def _screened_step(self, theta, eps_it, lower, upper, r0):
        """Subproblem with only the near-active constraint points (ratio < screen·ε).

        At the solution, the left-out points are checked against their
        *tangent* (convexified) constraint; violated ones are added and the
        subproblem is solved again from the same anchor.  The tangent
        constraints of all points define a convex set containing the anchor,
        so the returned θ is the solution of the full subproblem and the
        whole segment anchor → θ satisfies |1 + L| ≥ ε on the constraint grid
        (checking only the end point would let a step jump over an
        instability).
        """
        active = r0 < self.screen * eps_it
        cs, Bs = self._model(None, theta)
        z0 = cs + Bs @ theta
        g_anchor = self._anchor_g(z0)
        u = z0[None, :] + g_anchor
        uh = np.conj(u) / np.abs(u)
        while True:
            new = self._step(theta, eps_it, lower, upper, active)
            z = cs + Bs @ new
            e = eps_it / self._kappa[:, None] if self.stab_rows.size else eps_it
            if self.constraint == "disc" and eps_it < 1.0:
                centre = -self.g_con / (1.0 - e**2)
                radius = e * np.abs(self.g_con) / (1.0 - e**2)
                nrm = z0[None, :] - centre
                slack = np.real(np.conj(nrm) / np.abs(nrm) * (z[None, :] - centre)) - radius
            else:
                slack = np.real(uh * (z[None, :] + g_anchor)) - e * np.abs(z)[None, :]
            viol = (slack / np.abs(z0)[None, :] < -FEAS_TOL) & ~active
            if not viol.any():
                return new, self.ratio(new)
            active |= viol | (self.ratio(new) < self.screen * eps_it)

    def _restore(self, theta, eps_target, steps: int = 6):
        """Move ``theta`` back onto |1 + L| ≥ ``eps_target`` on the constraint grid (affine structures).

        Newton steps on the smallest ratio |1 + L| of the grid along its
        gradient (exact, from the affine model).  Returns (θ, ratio) or
        None when ``steps`` steps do not reach the target.
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        c, B = self._con_model
        th = theta
        for _ in range(steps + 1):
            z = c + B @ th
            u = z[None, :] + self._anchor_g(z)
            r = np.abs(u) / np.abs(z)[None, :]
            kappa = 1.0
            if self.stab_rows.size:
                r_plain = r.copy()
                r[self.n_rob :] *= self._kappa[self.n_rob :, None]
            i, j = np.unravel_index(np.argmin(r), r.shape)
            if r[i, j] >= eps_target:
                return th, r
            zj, uj = z[j], u[i, j]
            if not abs(uj) > 0:  # 0 on the value set (box): no gradient direction
                return None
            r_ij = r[i, j]
            if self.stab_rows.size:
                kappa, r_ij = self._kappa[i], r_plain[i, j]
            # d|u|/dθ = Re(conj(u) B)/|u|, d|z|/dθ = Re(conj(z) B)/|z| (times κ on a stability row)
            grad = (np.real(np.conj(uj) * B[j]) / abs(uj) - r_ij * np.real(np.conj(zj) * B[j]) / abs(zj)) / abs(zj)
            if kappa != 1.0:
                grad = kappa * grad
            g2 = float(grad @ grad)
            if not g2 > 0:
                return None
            # aim a little above the target: the step is exact only to first order
            th = np.minimum(np.maximum(th + (eps_target - r[i, j] + 1e-9 * eps_target) * grad / g2, lo), up)
        return None

    def _verified_restore(self, theta, eps_target, steps: int = 6, rho_min: float = -np.inf):
        """:meth:`_restore`, kept only when the evaluator verifies the design stable with ρ ≥ ``rho_min``.

        Returns (θ, ratio on the constraint grid) or None.
        """
        back = self._restore(theta, eps_target, steps)
        if back is None:
            return None
        v = self.ev.evaluate(back[0][None, :])
        return back if v["stable"][0] and v["vector_margin"][0] >= rho_min else None

    def _correct(self, theta, eps_target, steps: int = 4):
        """SCP second-order correction: move ``theta`` onto |1 + L| ≥ ``eps_target`` on the constraint grid.

        Each step is the least-norm move (in units of each parameter's
        range, within the bounds) that satisfies the linearisation at the
        current point of every constraint point below ``screen`` · target, a
        small SOCP; the Jacobian is re-evaluated at each step.  (Moving one
        point at a time zig-zags between corners whose minima are active
        together; a least-squares step over the violated points misses when
        they outnumber the parameters.)  Each solve counts as a subproblem
        (``iterations``).

        Parameters
        ----------
        theta : ndarray, shape (n_params,)
            Design to correct, in the structure's units.
        eps_target : float
            Required |1 + L| on the constraint grid [-].
        steps : int
            Largest number of correction solves.

        Returns
        -------
        tuple or None
            (θ, ratio): the corrected design and |1 + L| on the constraint
            grid, shape (n_corners, n_con) [-]; None when ``steps`` solves do
            not reach the target or one is infeasible.

        Raises
        ------
        SubproblemError
            ``"solver_error: ..."`` when the solver crashes (as in
            :meth:`_step`: a recorded failure of the level).
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        D = np.maximum(up - lo, 1e-12)
        n = self.n_p
        th = theta
        # steps + 1 checks, the last one of the last solve's result
        for k in range(steps + 1):
            c, B = self._model(None, th)
            z = c + B @ th
            u = z[None, :] + self._anchor_g(z)
            r = np.abs(u) / np.abs(z)[None, :]
            kap = self._kappa[:, None] if self.stab_rows.size else 1.0
            r = r * kap if self.stab_rows.size else r
            if float(r.min(initial=np.inf)) >= eps_target:
                return th, r
            if k == steps:
                break
            # (a sample inside the value set, |u| = 0, has no gradient direction)
            ci, fj = np.nonzero((r < self.screen * eps_target) & (np.abs(u) > 0))
            if not ci.size:
                break
            uk, zk, Bk = u[ci, fj], z[fj], B[fj]
            kk = self._kappa[ci] if self.stab_rows.size else 1.0
            # d|1 + L|/dθ = (Re(conj(u) B)/|u| − r Re(conj(z) B)/|z|) / |z|, u = Z_c + g (times κ on a stability row)
            grad = (np.real(np.conj(uk)[:, None] * Bk) / np.abs(uk)[:, None]
                    - (r[ci, fj] / kk / np.abs(zk))[:, None] * np.real(np.conj(zk)[:, None] * Bk)) / np.abs(zk)[:, None]
            if self.stab_rows.size:
                grad = grad * kk[:, None]
            # aim a little above the target: the step is exact only to first order
            need = eps_target - r[ci, fj] + 1e-9 * eps_target
            # x = (ξ, t), move D ξ: min t s.t. grad D ξ ≥ need, bounds, ‖ξ‖ ≤ t
            G = grad * D[None, :]
            eye = np.eye(n + 1)
            A = np.vstack([np.hstack([-G, np.zeros((G.shape[0], 1))]),
                           np.hstack([-np.eye(n), np.zeros((n, 1))]), np.hstack([np.eye(n), np.zeros((n, 1))]),
                           -eye[[n, *range(n)]]])
            b = np.concatenate([-need, (th - lo) / D, (up - th) / D, np.zeros(n + 1)])
            cones = [clarabel.NonnegativeConeT(G.shape[0] + 2 * n), clarabel.SecondOrderConeT(n + 1)]
            t0 = time.perf_counter()
            try:
                x = _solve(ConicProblem(eye[n], sp.csc_matrix(A), b, cones))
            except SubproblemError:
                return None  # no correction: the step is rejected and the trust region shrinks
            except Exception as exc:  # a solver crash is a recorded failure, never a lost level
                raise SubproblemError(f"solver_error: {type(exc).__name__}: {exc}") from exc
            finally:
                self._solve_time += time.perf_counter() - t0
                self._iters += 1
            th = np.minimum(np.maximum(th + D * x[:n], lo), up)
        return None

    def _extrapolate(self, theta, new, r_new, c_new, eps_it, epsilon):
        """Safeguarded extrapolation of a CCP step along new − theta (speeds up slow CCP).

        Tries theta + 2^k (new − theta), k = 1, 2, ...  When ρ = ε is curved
        the extended step leaves the feasible set: it is then moved back onto
        the constraint grid's |1 + L| ≥ ε by Newton steps along the gradient
        of the smallest ratio (:meth:`_restore`), which turns a walk of many
        short CCP steps along the curved boundary (one constraint sample per
        step) into a few long ones.  A trial is taken only if its true C is
        lower than the last one taken, the true constraint holds on the
        constraint grid and the evaluator verifies it stable with
        ρ ≥ ε − rho_tol (an extrapolated step is not covered by the convex
        inner approximation, so it might jump over an instability; the
        argument principle rules that out).  The trials are verified together
        in one evaluator call; the longest run of verified trials is kept.
        The iterate stays a verified, feasible design and C still decreases
        monotonically.
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        d = new - theta
        trials = []
        c_last = c_new
        for k in range(1, 11):
            trial = np.minimum(np.maximum(theta + 2.0**k * d, lo), up)
            r_t = self.ratio(trial)
            if float(r_t.min(initial=np.inf)) < eps_it - FEAS_TOL:
                back = self._restore(trial, eps_it) if self.structure.is_affine else None
                if back is None:
                    break
                trial, r_t = back
            c_t = self.cost(trial)
            if not c_t < c_last:
                break
            trials.append((trial, r_t, c_t))
            c_last = c_t
        if not trials:
            return new, r_new, c_new
        v = self.ev.evaluate(np.array([t[0] for t in trials]))
        self._verified = {t[0].tobytes(): {k: a[i : i + 1] for k, a in v.items()} for i, t in enumerate(trials)}
        good = v["stable"] & (v["vector_margin"] >= min(epsilon, eps_it) - self.rho_tol)
        n_ok = int(np.argmin(good)) if not good.all() else good.size
        if n_ok:
            new, r_new, c_new = trials[n_ok - 1]
        return new, r_new, c_new

    def _iterate(self, theta0, epsilon, beat=None, beat_theta=None, rate_hint=None):
        """CCP (or SCP) from ``theta0`` at level ``epsilon``; returns (θ, C history, hit max_iter).

        ``rate_hint`` (r, d): the contraction of ΔC per CCP step measured at
        the neighbouring levels and the previous level's first decrease of C
        [-]; with it the descent may stop after its first step (see
        :func:`epsilon_front`'s ``early_stop``).

        With ``beat`` (a C to improve on) the descent is abandoned
        (``self._abandoned``) once C − beat + ``STOP_NOISE`` · max(1, |beat|)
        exceeds ten times the last decrease: C decreases monotonically and,
        converging at least linearly with rate ≤ 0.9, the remaining decrease
        is below that, so it cannot win by more than the stopping noise.  It
        is also abandoned when the iterate comes within 0.1 % of
        ``beat_theta`` (the design that has C = beat) with C ≥ beat: it is
        descending into the same minimum.
        """
        self._abandoned = False
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        theta = np.asarray(theta0, dtype=float).copy()
        c_old = self.cost(theta)
        hist = [c_old]
        self._path = [theta]  # accepted iterates, for locating a lost stability
        r_theta = self._fit_stability_rows(self.ratio(theta), epsilon)
        # never ask for more margin than the anchor has on the grid: the anchor
        # must be feasible for the subproblem
        eps_level = min(epsilon, float(r_theta.min(initial=np.inf)))
        radius = self.trust_radius * (up - lo)
        for _ in range(self.max_iter):
            # the anchor's shortfall within the solver's tolerance is no reason
            # to lower ε: step after step that would slide the level down
            r_min = float(r_theta.min(initial=np.inf))
            eps_it = eps_level if r_min >= eps_level - FEAS_TOL else r_min
            if self.method == "ccp":
                new, r_new = self._screened_step(theta, eps_it, lo, up, r_theta)
                c_new = self.cost(new)
                if not c_new <= c_old:  # the majoriser guarantees descent; a rise is solver noise
                    return theta, hist, False
            else:
                box_lo, box_up = np.maximum(lo, theta - radius), np.minimum(up, theta + radius)
                new, r_new = self._screened_step(theta, eps_it, box_lo, box_up, r_theta)
                if float(r_new.min(initial=np.inf)) < eps_it:
                    # the step ends on the linearised constraint, which the
                    # curvature of Z_c(θ) (s^α in α) makes the true one miss
                    back = self._correct(new, eps_it)
                    if back is not None:
                        new, r_new = back
                c_new = self.cost(new)
                # no FEAS_TOL here: accepting such shortfalls step after step
                # would ratchet eps_it (and the level) down
                feasible = float(r_new.min(initial=np.inf)) >= eps_it
                if not (c_new <= c_old and feasible):
                    radius = radius * 0.25
                    if np.all(radius <= 1e-10 * (up - lo)):
                        return theta, hist, False
                    continue
                # a fixed parameter (lower == upper) has radius 0, which |Δ| = 0 always meets
                free = radius > 0
                if np.any(np.isclose(np.abs(new - theta)[free], radius[free], rtol=1e-3)):
                    # the step was limited by the trust region: not converged, enlarge
                    radius = radius * 2.0
                    theta, r_theta, c_old = new, r_new, c_new
                    self._path.append(theta)
                    hist.append(c_new)
                    continue
            converged = abs(c_old - c_new) <= self.tol * max(1.0, abs(c_old))
            if (not converged and len(hist) == 1 and beat is None and rate_hint is not None
                    and self.method == "ccp"):
                # CCP contracts ΔC by about rate_hint per step here (measured at
                # the neighbouring levels): the decrease still to come after
                # this first step, ΔC·r/(1 − r), with a safety factor of 10, is
                # below the tolerance, so the confirming subproblem is skipped
                # (only for a small first decrease, ≤ 30 tol, in line with the
                # previous level's: the neighbours' rate describes the local
                # convergence; a larger step may change the active constraints,
                # e.g. where the front switches branch — seen on a 16-level
                # foac-0.4 front at ε = 0.467, first decrease 1.5e-3 · C; and at
                # ε = 0.443 of the 100-level front a decrease of 2.6e-5 · C
                # was followed by 9e-5 · C more)
                r, d_prev = rate_hint
                scale = self.tol * max(1.0, abs(c_old))
                converged = (10.0 * r / (1.0 - r) * (c_old - c_new) <= scale
                             and c_old - c_new <= min(2.0 * d_prev, EARLY_STOP_CAP * scale))
            if self.method == "ccp" and self.extrapolate and not converged:
                # only a step that still makes progress is extended: otherwise
                # solver round-off, amplified and moved back onto ρ = ε by
                # _restore, would creep along the boundary instead of stopping
                new, r_new, c_new = self._extrapolate(theta, new, r_new, c_new, eps_it, epsilon)
            previous = theta
            theta = new
            self._path.append(theta)
            # follow the minimum of |1 + L| between grid samples, where the
            # evaluator's refined ρ sits (ratio is recomputed on the grown grid)
            if self.add_frequencies(self.offending_frequencies(theta, self.track * eps_it)):
                r_new = self._fit_stability_rows(self.ratio(theta), eps_level)
                if not float(r_new.min(initial=np.inf)) > 0:
                    # a new sample lies in the value set of 1 + L (box mode):
                    # no descent can go on from there; the last iterate stands
                    self._path.pop()
                    return previous, hist, False
                if (self.method == "ccp" and float(r_new.min(initial=np.inf)) < eps_level - FEAS_TOL
                        and not converged):
                    # the new samples show the iterate below the level (the
                    # minimum moved between samples during a long step): the
                    # next anchor would have to lower ε for good; move it back
                    # onto the level instead when that keeps C below the last
                    # iterate's and the evaluator verifies it stable
                    back = self._verified_restore(theta, eps_level)
                    if back is not None and self.cost(back[0]) <= c_old:
                        theta, r_new, c_new = back[0], back[1], self.cost(back[0])
                        self._path.append(theta)
            r_theta = r_new
            hist.append(c_new)
            done = converged or abs(c_old - c_new) <= self.tol * max(1.0, abs(c_old))
            if beat is not None and (c_new - beat > 10.0 * (c_old - c_new) - STOP_NOISE * max(1.0, abs(beat)) or (
                    c_new >= beat and np.allclose(theta, beat_theta, rtol=1e-3, atol=1e-3 * (up - lo)))):
                self._abandoned = True
                done = True
            c_old = c_new
            if done:
                return theta, hist, False
        return theta, hist, True

    def predict(self, trace, epsilon: float, fallback) -> np.ndarray:
        """Anchor for level ``epsilon`` extrapolated along the front, or ``fallback``.

        Along the smooth part of the front θ*(ε) is smooth: the Lagrange
        polynomial through the last verified (ε, θ) (``trace``, at most
        three, quadratic) is within O(Δε³) of θ*(ε), so the CCP from there
        usually stops after one subproblem instead of three.  The prediction
        (clipped to the bounds) is used only when the evaluator verifies it
        stable with ρ ≥ ε, so the anchor stays feasible; otherwise the
        ``fallback`` (the last verified design, feasible for every lower ε)
        is returned.  The prediction is an anchor only: the level is still
        solved and verified from it.
        """
        fallback = np.asarray(fallback, dtype=float)
        if len(trace) < 2:
            return fallback
        # (a repeated level would make the Lagrange weights divide by zero)
        trace = list({t[0]: t for t in trace}.values())
        if len(trace) < 2:
            return fallback
        e = np.array([t[0] for t in trace])
        th = np.array([t[1] for t in trace])
        # Lagrange weights of the nodes e at epsilon
        def poly(x: float) -> np.ndarray:
            wts = np.array([np.prod([(x - e[m]) / (e[j] - e[m]) for m in range(e.size) if m != j])
                            for j in range(e.size)])
            return np.clip(wts @ th, self.bounds[:, 0], self.bounds[:, 1])

        pred = poly(epsilon)
        if not np.all(np.isfinite(pred)):
            return fallback
        # the prediction lies on ρ ≈ ε, on either side: also try points pulled
        # back towards the fallback, all verified in one evaluator call
        t = np.array([1.0, 0.995, 0.98, 0.95, 0.9, 0.75, 0.5])
        cand = fallback[None, :] + t[:, None] * (pred - fallback)[None, :]
        # the prediction itself first (usually feasible), the pulled-back
        # points only when it is not: the same choice, mostly a smaller call
        r = self.ev.evaluate(cand[:1])
        excess = float(r["vector_margin"][0]) - epsilon
        ok = np.flatnonzero(r["stable"] & (r["vector_margin"] >= epsilon))
        if not ok.size:
            r = self.ev.evaluate(cand[1:])
            ok = 1 + np.flatnonzero(r["stable"] & (r["vector_margin"] >= epsilon))
        if not ok.size:
            return fallback
        pred = cand[ok[0]]
        if ok[0] == 0 and excess > 0:
            # the polynomial is on the feasible side, ρ(pred) = ε + δ: along
            # the front dρ/dε = 1, so the polynomial at ε − δ lies nearer
            # ρ = ε, i.e. nearer the level's optimum (the CCP from there often
            # converges in one subproblem); used only when verified ρ ≥ ε
            c2 = np.array([poly(epsilon - f * excess) for f in (1.0, 0.5)])
            if np.all(np.isfinite(c2)):
                r2 = self.ev.evaluate(c2)
                ok2 = np.flatnonzero(r2["stable"] & (r2["vector_margin"] >= epsilon))
                if ok2.size:
                    pred = c2[ok2[0]]
        # the minima of |1 + L| at the new anchor lie between the grid's
        # samples (the level's tangents must be taken there)
        self.add_frequencies(self.offending_frequencies(pred, self.track * epsilon))
        return pred

    def solve_level(self, epsilon: float, theta0, rate_hint: tuple[float, float] | None = None) -> LevelResult:
        """Solve one level from the anchor ``theta0`` (feasible: ρ(θ0) ≥ ε), verify, refine.

        ``rate_hint``: see :meth:`_iterate` (None: every descent is confirmed
        by a second step).

        Returns
        -------
        LevelResult
        """
        return self._solve_level(epsilon, theta0, rate_hint=rate_hint)

    def _solve_level(self, epsilon: float, theta0, beat=None, rate_hint=None) -> LevelResult:
        """:meth:`solve_level`; with ``beat`` (a :class:`LevelResult`), status
        ``"abandoned"`` when the descent cannot get below its C (see :meth:`_iterate`)."""
        self._solve_time, self._iters = 0.0, 0
        theta0 = anchor = np.asarray(theta0, dtype=float)
        self.set_level(epsilon)
        if self.omega_con.size == 0:
            self.init_constraint_grid(theta0)
        res = LevelResult(float(epsilon), np.full(self.n_p, np.nan))
        eps_solve = float(epsilon)
        last = None  # (ε asked for, verified ρ) of the last raise
        for attempt in range(self.max_refine + 1):
            try:
                theta, hist, maxed = self._iterate(
                    theta0, eps_solve, *((beat.transparency_cost, beat.theta) if beat is not None else (None, None)),
                    rate_hint=rate_hint)
            except SubproblemError as exc:
                res.status = exc.status
                break
            if self._abandoned:
                res.status, res.cost_history = "abandoned", hist
                break
            r = self._verified.get(theta.tobytes()) or self.ev.evaluate(theta[None, :])
            res.theta, res.cost_history = theta, hist
            res.transparency_cost = float(r["transparency_cost"][0])
            res.vector_margin = float(r["vector_margin"][0])
            res.stable = bool(r["stable"][0])
            res.refinements = attempt
            if res.stable and res.vector_margin >= epsilon - self.rho_tol:
                res.status = "max_iterations" if maxed else ("refined" if attempt else "optimal")
                break
            res.status = "short" if res.stable else "unstable"
            if not res.stable:
                # the path crossed −1 between constraint samples (possible when
                # ε is small against the curve's motion per sample): the
                # fine-grid samples around the deep minima of |1 + L| where it
                # first crossed join the grid; when there is nothing to add,
                # retrying would repeat the path
                if not self.add_frequencies(self._fine_window(self._crossing(), max(10.0 * epsilon, 0.1))):
                    break
                continue
            # the minima of |1 + L| at the short design (fine-grid samples at
            # their vertices) may be missing from the constraint grid, or were
            # added only after the last subproblem: then the grid, not ε, is
            # what needs refining
            if (self.add_frequencies(self.offending_frequencies(theta, self.track * epsilon))
                    and float(self.ratio(theta).min(initial=np.inf)) < eps_solve - FEAS_TOL):
                continue
            w_bad = self.offending_frequencies(theta, epsilon)
            exact = float(self._ratio_at(w_bad, theta).min(initial=np.inf))
            if res.stable and exact >= epsilon - self.rho_tol:
                # |1 + L| meets ε at the minimum's samples and at the parabola's
                # vertex: only the evaluator's parabolic estimate falls short,
                # so demand that much more margin; from the second raise on by
                # the secant of ρ against the ε asked for (ρ follows a raise
                # only in part where a dip is sharp)
                step = 1.5 * (epsilon - res.vector_margin)
                if last is not None and res.vector_margin > last[1] and eps_solve > last[0]:
                    # (at most 5 times the plain raise: ρ that barely moves
                    # would otherwise ask for an ε no anchor can reach)
                    step = min(max(step, 1.2 * (epsilon - res.vector_margin) * (eps_solve - last[0])
                                   / (res.vector_margin - last[1])), 5.0 * step)
                last = (eps_solve, res.vector_margin)
                eps_solve = min(eps_solve + step, 0.5 * (eps_solve + 1.0))
            self.add_frequencies(w_bad)
            if self.method == "ccp" and float(self.ratio(theta0).min(initial=np.inf)) < eps_solve:
                # the descent never asks for more than its anchor has, so a
                # raised ε needs an anchor raised onto it (else the attempt
                # repeats the last one); verified stable, as every anchor
                back = self._verified_restore(theta0, eps_solve)
                if back is None:
                    break
                theta0 = back[0]
        if beat is None and (not res.ok and res.status in ("unstable", "short")
                             or res.ok and res.transparency_cost > self.cost(anchor)):
            # (a raised ε moves the anchor up the front: the result can then cost more than the anchor)
            self._path_best(res, epsilon, anchor)
        res.iterations, res.solve_time_s = self._iters, self._solve_time
        return res

    def _path_best(self, res: LevelResult, epsilon: float, theta0) -> None:
        """Make ``res`` the lowest-C verified design with ρ ≥ ε − rho_tol on the descent's path, if it is not.

        For a failed level, and for a verified one that costs more than its
        anchor.  The anchor is such a design, so a level never needs to fail
        nor to cost more than its anchor; the path (accepted iterates, each
        segment subdivided in 32 steps, where it crosses the stability
        boundary bisected further) usually holds a cheaper one.  Status ``"path_best"`` when found below the anchor's C.
        """
        path = np.array([np.asarray(theta0, dtype=float), *self._path])
        seg = np.linspace(0.0, 1.0, 33)[1:, None]
        pts = np.concatenate([path[:1], *[a[None, :] + seg * (b - a)[None, :] for a, b in zip(path[:-1], path[1:])]])
        r = self.ev.evaluate(pts)
        ok = r["stable"] & (r["vector_margin"] >= epsilon - self.rho_tol)
        if not ok.any():
            return
        k = int(np.flatnonzero(ok)[np.argmin(r["transparency_cost"][ok])])
        best, c_best, rho_best = pts[k], float(r["transparency_cost"][k]), float(r["vector_margin"][k])
        if k + 1 < len(pts) and not ok[k + 1]:
            lo, hi = pts[k], pts[k + 1]
            for _ in range(20):  # the boundary between the last good and the first bad sample
                mid = 0.5 * (lo + hi)
                rm = self.ev.evaluate(mid[None, :])
                if rm["stable"][0] and rm["vector_margin"][0] >= epsilon - self.rho_tol:
                    lo = mid
                    if rm["transparency_cost"][0] < c_best:
                        best, c_best, rho_best = mid, float(rm["transparency_cost"][0]), float(rm["vector_margin"][0])
                else:
                    hi = mid
        if res.ok and not c_best < res.transparency_cost:
            return
        res.theta, res.stable = best, True
        res.transparency_cost, res.vector_margin = c_best, rho_best
        res.status = "path_best"


def most_robust_design(evaluator: DesignEvaluator, bounds: np.ndarray, n: int = 15, zooms: int = 5):
    """The stable design of largest ρ on a coarse grid, refined by zooming in.

    The first grid is log-spaced over each positive range (linear when the
    lower bound is ≤ 0), ``n`` points per parameter; each zoom re-grids
    ±2 cells around the best point, i.e. shrinks the window to 4/(n − 1) of
    the last (after 5 zooms of n = 15 the step is 2e-3 of the first grid's;
    ρ of foac-0.4's start differs from 8 zooms' by 1e-6).

    Returns
    -------
    theta : ndarray, shape (n_params,)
    rho : float
        Its verified ρ [-] (NaN when no grid point is stable).
    table : dict of ndarray
        ``theta``, ``stable``, ``vector_margin``, ``transparency_cost`` of the
        first (coarse) grid.
    """
    bounds = np.asarray(bounds, dtype=float)
    axes = [np.geomspace(lo, up, n) if lo > 0 else np.linspace(lo, up, n) for lo, up in bounds]
    coarse = None
    best_t, best_r = None, -np.inf
    for z in range(zooms + 1):
        mesh = np.meshgrid(*axes, indexing="ij")
        theta = np.column_stack([m.ravel() for m in mesh])
        r = evaluator.evaluate(theta)
        rho = np.where(r["stable"], r["vector_margin"], -np.inf)
        if coarse is None:
            coarse = {"theta": theta, **{k: r[k] for k in ("stable", "vector_margin", "transparency_cost")}}
        i = int(np.argmax(rho))
        if rho[i] > best_r:
            best_t, best_r = theta[i], float(rho[i])
        if not np.isfinite(best_r):
            return np.full(bounds.shape[0], np.nan), math.nan, coarse
        idx = np.unravel_index(i, mesh[0].shape)
        axes = [np.linspace(a[max(k - 2, 0)], a[min(k + 2, a.size - 1)], n) for a, k in zip(axes, idx)]
    return np.asarray(best_t, dtype=float), best_r, coarse


def _start_theta(spec: StructureSpec, start) -> np.ndarray:
    if isinstance(start, dict):
        return np.array([float(start[n]) for n in spec.param_names])
    return np.asarray(start, dtype=float).reshape(len(spec.param_names))


@_single_threaded
def solve_level(problem: Problem, structure_id: str, epsilon: float, start=None, *, method: str = "auto",
                **options) -> LevelResult:
    """Solve one ε level: min C subject to ρ ≥ ε, from ``start``.

    Parameters
    ----------
    problem : Problem
    structure_id : str
    epsilon : float
        Required vector margin ε [-].
    start : dict or array_like, optional
        Anchor design with ρ ≥ ε (parameter name → value, or values in
        column order).  Default: :func:`most_robust_design`.
    method : {"auto", "ccp", "scp"}
    **options
        Passed to :class:`EpsilonSolver` (``tol``, ``rho_tol``, ...).

    Returns
    -------
    LevelResult
    """
    solver = EpsilonSolver(problem, structure_id, method=method, **options)
    if start is None:
        theta0, _, _ = most_robust_design(solver.ev, solver.bounds)
    else:
        theta0 = _start_theta(solver.spec, start)
    return solver.solve_level(epsilon, theta0)


@_single_threaded
def epsilon_front(
    problem: Problem,
    structure_id: str,
    levels: Sequence[float] | None = None,
    n_levels: int = 100,
    rho_min: float | None = None,
    start=None,
    progress: ProgressCallback | None = None,
    method: str = "auto",
    restarts: bool = True,
    restart_window: float = 0.05,
    restart_every: int = 4,
    predict: bool = True,
    early_stop: bool = True,
    rate_age: int = 8,
    kind: str | None = None,
    baseline: pd.DataFrame | None = None,
    **options,
) -> pd.DataFrame:
    """ε-constraint Pareto front of one structure: min C s.t. ρ ≥ ε for decreasing ε.

    The trace starts at the most robust stable design (``start``, or
    :func:`most_robust_design`: coarse grid plus zooming) and goes down in
    ε; each level is warm-started from the last verified point, which is
    feasible for every lower ε.

    Parameters
    ----------
    problem : Problem
    structure_id : str
    levels : sequence of float, optional
        ε levels [-]; solved in decreasing order.  Default: ``n_levels``
        evenly spaced from ρ(start) down to ``rho_min``.
    n_levels : int
        Number of default levels.
    rho_min : float, optional
        Lowest default level [-].  Default: an estimate of the low end of
        the grid front, the smallest ρ of the lowest-C stable designs of the
        coarse start grid and of the 41 × 41 candidate grid (the grid front
        itself reaches the stability boundary, where ρ → 0; e.g. IOAC of the
        paper: 0.044, the paper's grid front 0.002, the 15 × 15 start grid
        alone 0.364).
    start : dict or array_like, optional
        Most robust design to start from (name → value or column order).
    progress : callable, optional
        ``progress(done, total)`` after each level.
    method : {"auto", "ccp", "scp"}
        See :class:`EpsilonSolver`.
    restarts : bool
        Also descend, at each level, from the lowest-C stable design with
        ρ ≥ ε of a 41 × 41 candidate grid (log-spaced over the bounds), and
        keep the better verified result: C can have several local minima on
        ρ = ε (the front switches branch), and a warm start alone follows one.
        ``iterations`` and ``solve_time_s`` then include both descents.
    restart_window : float
        The restart is tried only when the candidate's C is within
        ``restart_window`` · max(1, |C|) of the warm-started result [-].
    restart_every : int
        Where the front is smooth (the warm-started level converged in at
        most five subproblems without refinement) the restart is tried only
        at every ``restart_every``-th level (and at the last); at the other
        levels always.  When a restart wins by more than ``STOP_NOISE`` · max(1, |C|)
        (a branch switch, not CCP stopping noise) the deferred levels since
        the previous restart are tried too.  ``1``: at every level.
    predict : bool
        Warm-start each level from the polynomial extrapolation in ε of the
        last (up to three) verified designs when the evaluator verifies it
        stable with ρ ≥ ε (:meth:`EpsilonSolver.predict`); otherwise from
        the last verified design.
    early_stop : bool
        Stop a level after its first CCP step when the contraction rate r of
        ΔC per step measured last (at most ``rate_age`` levels ago) predicts
        a remaining decrease 10 · r/(1 − r) · ΔC below ``tol`` · max(1, |C|)
        and ΔC is at most twice the previous level's first decrease and at
        most ``EARLY_STOP_CAP`` (30) · ``tol`` · max(1, |C|), and the anchor
        is a verified prediction
        (on the smooth part of the paper fronts r ≈ 1e-5…3e-3: CCP converges
        about quadratically there); otherwise, and for restarts, a level
        stops only when a step changes C by less than that.
    rate_age : int
        Levels after which a measured rate expires (then a level is again
        confirmed by a second step, which measures it anew).
    kind : str, optional
        When given, a ``kind`` column with this value (e.g. ``"front"`` for
        the requested levels, ``"selection"`` for levels a report adds).
    baseline : DataFrame, optional
        Designs the front must not lose to, e.g. the grid front (columns:
        the parameters, ``vector_margin``, ``transparency_cost``, ``stable``).
        At each level whose result costs more than the baseline's best
        stable design with ρ ≥ ε, the level is also descended from that
        design and the better verified result kept (a descent never raises
        C, so the level is then at most the baseline's C).  With
        ``rho_min`` unset the default levels go down to the baseline's
        smallest ρ.
    **options
        Passed to :class:`EpsilonSolver` (``tol``, ``rho_tol``, ``max_iter``,
        ``max_refine``, ``stride``, ``trust_radius``).

    Returns
    -------
    DataFrame
        One row per level, ε decreasing:

        ``structure`` (str), ``epsilon`` (ε [-]), each parameter by name
        (structure units; NaN when the level failed), ``transparency_cost``
        (verified C [-]), ``vector_margin`` (verified ρ [-], NaN if
        unstable), ``stable`` (bool), ``iterations`` (convex subproblems
        solved), ``solve_time_s`` (time in the solver [s]), ``status``
        (see :class:`LevelResult`; ``"unreachable"``: ε above the most
        robust design's ρ + ``MARGIN_TOLERANCE``, not solved).  ``attrs``:
        ``rho_max`` (ρ of the start design) and ``coverage`` (one line: the
        ρ range covered, where the default low end came from, and where the
        front stops early and why).
    """
    solver = EpsilonSolver(problem, structure_id, method=method, **options)
    coarse = None
    if start is None:
        with _outer_thread_count():
            theta_start, rho_start, coarse = most_robust_design(solver.ev, solver.bounds)
        if not np.isfinite(rho_start):
            raise ValueError(f"structure {structure_id!r}: no stable design on the start grid")
    else:
        theta_start = _start_theta(solver.spec, start)
        r = solver.ev.evaluate(theta_start[None, :])
        rho_start = float(r["vector_margin"][0])
        if not r["stable"][0]:
            raise ValueError(f"structure {structure_id!r}: the start design is not stable")
    low_end = None
    b_theta = b_rho = b_cost = None
    if baseline is not None:
        b_ok = baseline["stable"].to_numpy(bool) & np.isfinite(baseline["transparency_cost"].to_numpy(float))
        b_theta = baseline.loc[b_ok, list(solver.spec.param_names)].to_numpy(float)
        b_rho = baseline.loc[b_ok, "vector_margin"].to_numpy(float)
        b_cost = baseline.loc[b_ok, "transparency_cost"].to_numpy(float)
        if levels is None and rho_min is None and b_rho.size:
            rho_min, low_end = float(b_rho.min()), "the smallest rho of the baseline front"
    if levels is None and rho_min is None:
        if coarse is None:
            with _outer_thread_count():
                _, _, coarse = most_robust_design(solver.ev, solver.bounds, zooms=0)
        ok = coarse["stable"]
        rho_min = float(coarse["vector_margin"][ok][np.argmin(coarse["transparency_cost"][ok])])
        low_end = "the lowest-C stable design of the 15 x 15 start grid, an estimate of the grid front's low end"
    levels_given = levels is not None

    solver.init_constraint_grid(theta_start)
    if restarts or (low_end is not None and baseline is None):
        # candidate anchors: a 41 × 41 grid evaluated once, without the dense
        # re-sampling of undecided designs (those next to the stability
        # boundary: poor anchors, simply left out), which would take 3/4 of
        # the time (0.08 vs 0.03 s for foac-0.4; 1 of 1681 designs dropped)
        dense, solver.ev.dense_factors = solver.ev.dense_factors, ()
        try:
            with _outer_thread_count():
                _, _, cand = most_robust_design(solver.ev, solver.bounds, n=41, zooms=0)
        finally:
            solver.ev.dense_factors = dense
        c_ok = cand["stable"]
        c_theta, c_rho, c_cost = cand["theta"][c_ok], cand["vector_margin"][c_ok], cand["transparency_cost"][c_ok]
        if low_end is not None and baseline is None and c_ok.any():
            # the denser candidate grid reaches further down the front's low-C end
            r_low = float(c_rho[np.argmin(c_cost)])
            if r_low < rho_min:
                rho_min, low_end = r_low, ("the lowest-C stable design of the 41 x 41 candidate grid, an estimate of "
                                           "the grid front's low end")
    if not levels_given:
        if rho_min > rho_start:
            raise ValueError(f"rho_min = {rho_min:g} is above the largest rho of structure {structure_id!r}, "
                             f"{rho_start:.6g} (its most robust design)")
        levels = np.linspace(rho_start, rho_min, n_levels)
    levels = np.sort(np.asarray(levels, dtype=float))[::-1]
    from ..fronts.selection import MARGIN_TOLERANCE

    # a level above the most robust design's ρ cannot be met from any anchor
    n_above = int(np.sum(levels > rho_start + MARGIN_TOLERANCE))
    above, levels = levels[:n_above], levels[n_above:]
    anchor = theta_start
    lost: set[int] = set()
    results = []
    trace: list[tuple[float, np.ndarray]] = []  # (ε, θ) of the last consecutive verified levels
    def restart(eps: float, res: LevelResult) -> LevelResult:
        """The better of ``res`` and a descent from the best candidate with ρ ≥ ε."""
        feas = np.flatnonzero(c_rho >= eps)
        if not feas.size:
            return res
        k2 = int(feas[np.argmin(c_cost[feas])])
        t2 = c_theta[k2]
        # a candidate whose descent already lost at a higher level leads
        # into the warm-started branch (or a worse one): not again
        near = (res.ok and np.allclose(t2, res.theta, rtol=0.05, atol=0.0)) or k2 in lost
        # a candidate much worse than the warm-started result is not
        # near a competitive local minimum: skip it (saves half the time)
        close = c_cost[feas].min() <= res.transparency_cost + restart_window * max(1.0, abs(res.transparency_cost))
        if near or (res.ok and not close):
            return res
        # C has several local minima along ρ = ε (the front switches
        # branches); also descend from the best candidate, keep the better;
        # abandoned early when it cannot beat the warm-started result
        kept = _keep_better(res, solver._solve_level(eps, t2, res if res.ok else None))
        if kept is res and res.ok:
            lost.add(k2)
        return kept

    def beat_baseline(eps: float, res: LevelResult) -> LevelResult:
        """The better of ``res`` and a descent from the baseline's best design with ρ ≥ ε, when that is cheaper."""
        feas = np.flatnonzero(b_rho >= eps)
        if not feas.size:
            return res
        k = int(feas[np.argmin(b_cost[feas])])
        if res.ok and b_cost[k] >= res.transparency_cost:
            return res
        return _keep_better(res, solver._solve_level(eps, b_theta[k]))

    def carry_down(eps: float, res: LevelResult) -> LevelResult:
        """``res``, or the last verified level's design where that is cheaper (feasible here: ε falls).

        C at the front's optimum never rises as ε falls; a descent that ends
        in a worse local minimum than the level above (by more than
        ``STOP_NOISE`` · max(1, |C|)) is replaced by that level's design
        (status ``"path_best"``).
        """
        prev = next((r for r in reversed(results) if r.ok), None)
        # (a rise within the CCP's stopping noise is no worse minimum; a failed
        # subproblem, infeasible or a solver error, stays a stated failure)
        if prev is None or (res.ok and res.transparency_cost - prev.transparency_cost
                            <= STOP_NOISE * max(1.0, abs(prev.transparency_cost))):
            return res
        if not res.ok and res.status not in ("unstable", "short"):
            return res
        return LevelResult(eps, prev.theta.copy(), status="path_best", iterations=res.iterations,
                           solve_time_s=res.solve_time_s, transparency_cost=prev.transparency_cost,
                           vector_margin=prev.vector_margin, stable=True)

    def backtrack(i: int, theta) -> None:
        """Carry a branch that won at level ``i`` up to the levels above while it wins there.

        Its design is feasible only for ε ≤ ε_i: it is moved onto ρ ≥ ε_j
        on the constraint grid (:meth:`EpsilonSolver._restore`), verified,
        and the level is solved again from it; kept when it beats the
        level's result by more than the CCP's stopping noise.
        """
        if not solver.structure.is_affine or solver.method != "ccp":
            return
        for j in range(i - 1, -1, -1):
            e, old = float(levels[j]), results[j]
            solver.set_level(e)
            start = None
            for target in (e * (1 + 1e-3), e * (1 + 1e-2)):
                back = solver._verified_restore(theta, target, steps=12, rho_min=e)
                if back is not None:
                    start = back[0]
                    break
            if start is None:
                return
            alt = solver._solve_level(e, start, old if old.ok else None)
            alt.iterations += old.iterations
            alt.solve_time_s += old.solve_time_s
            if not (alt.ok and (not old.ok or old.transparency_cost - alt.transparency_cost
                                > STOP_NOISE * max(1.0, abs(old.transparency_cost)))):
                old.iterations, old.solve_time_s = alt.iterations, alt.solve_time_s
                return
            results[j] = alt
            theta = alt.theta

    pending: list[int] = []  # smooth levels whose restart was deferred
    rates: list[tuple[int, float]] = []  # (level, ΔC contraction per CCP step)
    d_first = 0.0  # first-step decrease of C at the previous level
    for i, eps in enumerate(levels):
        predicted = False
        solver.set_level(float(eps))
        if predict:
            previous = anchor
            anchor = solver.predict(trace, float(eps), anchor)
            predicted = anchor is not previous
        # the contraction rate measured last, within ``rate_age`` levels, lets the
        # level stop after one CCP step; older ones expire, so that every few
        # levels a confirming step measures it again
        r_hint = rates[-1][1] if rates and i - rates[-1][0] <= rate_age else None
        # (only from a predicted anchor: a step from elsewhere is long and the
        # neighbours' rate says nothing about it)
        hint = (r_hint, d_first) if early_stop and predicted and r_hint is not None and d_first > 0 else None
        res = warm = solver.solve_level(float(eps), anchor, rate_hint=hint)
        d = -np.diff(warm.cost_history)
        d_first = float(d[0]) if warm.status == "optimal" and d.size else 0.0
        if warm.status == "optimal" and d.size >= 2 and np.all(d[:-1] > 0):
            # (floored: a second step that changed nothing says "fast", not "exact")
            r = max(float(np.max(d[1:] / d[:-1])), 1e-4)
            if r < 0.1:
                rates.append((i, r))
        warm_iterations = warm.iterations
        smooth = warm.status == "optimal" and warm_iterations <= 5
        if restarts and (not smooth or len(pending) + 1 >= restart_every or i == levels.size - 1):
            res = restart(float(eps), res)
            if res is not warm and res.ok and (not warm.ok or (
                    warm.transparency_cost - res.transparency_cost > STOP_NOISE * max(1.0, abs(warm.transparency_cost)))):
                # another branch won by more than the CCP's stopping noise (or
                # where the warm start failed): it may have been lower at the
                # deferred levels and at the levels above too
                for j in pending:
                    results[j] = restart(float(levels[j]), results[j])
                backtrack(i, res.theta)
            pending = []
        elif restarts:
            pending.append(i)
        if b_theta is not None:
            res = beat_baseline(float(eps), res)
        res = carry_down(float(eps), res)
        results.append(res)
        if res.ok:
            anchor = res.theta
        if res is warm and res.status in ("optimal", "refined") and warm_iterations <= 5 * (1 + res.refinements):
            # smooth part of the front: extrapolate the next anchor along it
            trace = (trace + [(float(eps), res.theta)])[-3:]
        else:
            trace = []
        if progress:
            progress(i + 1, levels.size)

    results = [LevelResult(float(e), np.full(solver.n_p, np.nan), status="unreachable") for e in above] + results
    levels = np.concatenate([above, levels])
    out = pd.DataFrame({"structure": solver.spec.id, "epsilon": levels})
    thetas = np.array([r.theta for r in results]).reshape(levels.size, solver.n_p)
    for j, name in enumerate(solver.spec.param_names):
        out[name] = thetas[:, j]
    out["transparency_cost"] = [r.transparency_cost for r in results]
    out["vector_margin"] = [r.vector_margin for r in results]
    out["stable"] = np.array([r.stable for r in results], dtype=bool)
    out["iterations"] = np.array([r.iterations for r in results], dtype=int)
    out["solve_time_s"] = [r.solve_time_s for r in results]
    out["status"] = [r.status for r in results]
    if kind is not None:
        out["kind"] = kind
    out.attrs["rho_max"] = float(rho_start)
    out.attrs["coverage"] = _coverage(out, low_end, rho_min)
    return out


def _keep_better(res: LevelResult, alt: LevelResult) -> LevelResult:
    """The cheaper verified one of ``res`` and ``alt`` (a second descent at the same level), with the work of both."""
    alt.iterations += res.iterations
    alt.solve_time_s += res.solve_time_s
    if alt.ok and (not res.ok or alt.transparency_cost < res.transparency_cost):
        return alt
    res.iterations, res.solve_time_s = alt.iterations, alt.solve_time_s
    return res


def _coverage(out: pd.DataFrame, low_end: str | None, rho_min: float) -> str:
    """One line: the ρ range a front covers, where its default low end came from, and where it stops early."""
    ok = out["status"].isin(OK_STATUSES).to_numpy()
    sid = out["structure"].iloc[0] if len(out) else ""
    if not ok.any():
        return f"{sid}: no level solved"
    rho = out["vector_margin"].to_numpy(float)[ok]
    text = f"{sid}: covers rho in [{rho.min():.4g}, {rho.max():.4g}]"
    if low_end is not None:
        text += f", levels down to {rho_min:.4g} ({low_end})"
    last = int(np.flatnonzero(ok)[-1])
    tail = out["status"].iloc[last + 1 :]
    if len(tail):
        counts = ", ".join(f"{n} {s}" for s, n in tail.value_counts().items())
        text += (f"; stops early at epsilon = {out['epsilon'].iloc[last]:.4g}: the {len(tail)} levels below "
                 f"failed ({counts})")
    return text
