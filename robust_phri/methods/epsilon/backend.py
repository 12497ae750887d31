"""Conic backends of the ε-subproblems: Clarabel called directly (the default) and cvxpy.

A backend is any object with ``solve(problem) -> x``, where ``problem`` is a
:class:`~robust_phri.methods.epsilon.blocks.Subproblem` or a
:class:`ConicProblem` (both give :meth:`conic` and :meth:`cvxpy`), and ``x``
the solution vector; it raises :class:`SubproblemError` when it cannot solve.
Tests pass recording or failing backends (``backend=`` of
:func:`~robust_phri.methods.epsilon.epsilon_front`, :func:`solve_level` and
:class:`~robust_phri.methods.epsilon.EpsilonSolver`).

:class:`ClarabelBackend` hands the assembled matrices to Clarabel;
:class:`CvxpyBackend` states the same subproblem as a readable cvxpy problem
(each constraint block writes its own cvxpy constraints) solved with
``cp.CLARABEL``.  The direct call is the default: on 298 subproblems of the
foac-0.4 front (23 variables, ≤ 182 linear rows + 21 SOC(3)) cvxpy with
``cp.Parameter`` built once (DPP) took a median 15.2 ms per subproblem, the
direct call 0.75 ms (``tests/benchmarks/bench_epsilon.py``), with the same
solutions to 2e-6; the cvxpy backend checks the hand-assembled matrices
(``tests/test_epsilon_backends.py``) and is where a new constraint is written
first.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from ..metrics.names import LevelStatus

__all__ = ["FEAS_TOL", "RESIDUAL_TOL", "TANGENT_REGULARIZATION", "ConicProblem", "SubproblemError",
           "ClarabelBackend", "CvxpyBackend", "resolve_backend"]

#: Allowed violation of |1 + L| ≥ ε at a constraint point by a returned
#: subproblem solution (Clarabel's default feasibility tolerance is 1e-8) [-].
FEAS_TOL = 1e-7

#: Largest violation of a cone by b − A x accepted from a solve without
#: iterative refinement (in the rows' O(1) scaling; a third of ``FEAS_TOL``,
#: so that accepted steps stay within the subproblem's own tolerance); a
#: larger one is solved again with refinement (about 1 in 10 subproblems).
RESIDUAL_TOL = 0.3 * FEAS_TOL

#: Relative duality-gap tolerance of both backends: C is only needed to a
#: relative 1e-6 (the CCP stopping rule); 1e-7 saves a few interior-point
#: iterations over Clarabel's default 1e-8.
GAP_TOL = 1e-7

#: Clarabel's static regularisation of the KKT system (its default 1e-8) for
#: subproblems with tangent margin cones (box mode's
#: :class:`~robust_phri.methods.epsilon.blocks.TangentBlock`; ``constraint =
#: "soc"``): neighbouring points' cones are nearly parallel, and the default
#: left the fast solve's residual above ``RESIDUAL_TOL`` in 69 of 99 and 54
#: of 98 subproblems of the 61-level box fronts of ioac and foac-0.7 (each
#: then solved again with refinement).  With 1e-9: 6 and 9, 1.3 fewer
#: interior-point iterations, 51 % and 37 % less Clarabel time, ξ nearer a
#: tightly solved reference (within 3.7e-7 and 3.9e-7 instead of 8.3e-7 and
#: 4.8e-7); box foac-0.4: 6 of 154 re-solved instead of 45, 27 % less time;
#: the corners' foac-0.4 front with ``constraint="soc"``: 4 of 178 instead
#: of 32, 20 % less [-].
TANGENT_REGULARIZATION = 1e-9

_OK = {clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved}
_INFEASIBLE = {clarabel.SolverStatus.PrimalInfeasible, clarabel.SolverStatus.AlmostPrimalInfeasible}


class SubproblemError(RuntimeError):
    """A convex subproblem that the backend did not solve.

    Parameters
    ----------
    status : LevelStatus
        ``INFEASIBLE`` or ``SOLVER_ERROR``.
    message : str
        Detail, e.g. the solver's status (``"PrimalInfeasible"``) or the
        exception raised (``"RuntimeError: boom"``).
    """

    def __init__(self, status: LevelStatus | str, message: str = "") -> None:
        status = LevelStatus(status)
        self.status, self.message = status, message
        super().__init__(f"{status}: {message}" if message else str(status))


@dataclass
class ConicProblem:
    """Clarabel data: min qᵀx s.t. b − A x ∈ K (``cones`` as Clarabel cone objects)."""

    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    cones: list
    #: what the problem is for (``"descent"``, ``"correction"``), for recording backends
    role: str = "descent"
    #: Clarabel's static KKT regularisation (None: its default; ``TANGENT_REGULARIZATION`` with tangent cones)
    static_regularization: float | None = None

    def conic(self) -> "ConicProblem":
        """Itself (the interface of :class:`~robust_phri.methods.epsilon.blocks.Subproblem`)."""
        return self

    def cvxpy(self):
        """(cvxpy problem, expression of x): the cones of b − A x as cvxpy constraints."""
        import cvxpy as cp

        x = cp.Variable(self.q.size)
        r = self.b - self.A @ x
        cons, k = [], 0
        for cone in self.cones:
            d = cone.dim
            if isinstance(cone, clarabel.NonnegativeConeT):
                cons.append(r[k : k + d] >= 0)
            elif isinstance(cone, clarabel.SecondOrderConeT):
                cons.append(cp.SOC(r[k], r[k + 1 : k + d]))
            else:
                raise TypeError(f"no cvxpy form of the cone {cone!r}")
            k += d
        return cp.Problem(cp.Minimize(self.q @ x), cons), x


@functools.lru_cache(maxsize=None)
def _settings(static_regularization: float | None = None) -> clarabel.DefaultSettings:
    """Clarabel settings, made once per regularisation (Clarabel copies them into each solver)."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = GAP_TOL
    if static_regularization is not None:
        settings.static_regularization_constant = static_regularization
    return settings


@functools.lru_cache(maxsize=None)
def _fast_settings(static_regularization: float | None = None) -> clarabel.DefaultSettings:
    """:func:`_settings` without iterative refinement of the KKT solves.

    The subproblems are small with O(1) entries (see
    :mod:`~robust_phri.methods.epsilon.blocks`): refinement took a third of
    the solve time (0.120 → 0.076 s over the 202 subproblems of the foac-0.4
    front, same interior-point iterations, solutions within 3e-6).
    :meth:`ClarabelBackend.solve` checks the solution's residual and solves
    again with refinement when it is not clean.
    """
    settings = _settings(static_regularization)
    fast = clarabel.DefaultSettings()
    for name in ("verbose", "tol_gap_abs", "tol_gap_rel", "static_regularization_constant"):
        setattr(fast, name, getattr(settings, name))
    fast.iterative_refinement_enable = False
    return fast


def residual_ok(problem: ConicProblem, x: np.ndarray) -> bool:
    """b − A x in the cones (nonnegative and second-order) to within ``RESIDUAL_TOL``."""
    r = problem.b - problem.A @ x
    tol = RESIDUAL_TOL
    cones = problem.cones
    n_lin = cones[0].dim if isinstance(cones[0], clarabel.NonnegativeConeT) else -1
    if n_lin >= 0 and r.size - n_lin == 3 * (len(cones) - 1):
        # the layout of the ε-subproblems: nonnegative rows, then SOC(3) blocks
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


class ClarabelBackend:
    """Clarabel called directly on the assembled matrices (the default backend)."""

    name = "clarabel"

    def solve(self, problem) -> np.ndarray:
        """Solve one SOCP and return x.

        Raises
        ------
        SubproblemError
            ``INFEASIBLE``, or ``SOLVER_ERROR`` with Clarabel's status as the message.
        """
        p = problem.conic()
        n = p.q.size
        reg = p.static_regularization
        sol = clarabel.DefaultSolver(_zero_p(n), p.q, p.A, p.b, p.cones, _fast_settings(reg)).solve()
        if sol.status in _OK:
            x = np.asarray(sol.x, dtype=float)
            if residual_ok(p, x):
                return x
        sol = clarabel.DefaultSolver(_zero_p(n), p.q, p.A, p.b, p.cones, _settings(reg)).solve()
        if reg is not None and sol.status not in _OK and sol.status not in _INFEASIBLE:
            # (not seen on the box fronts, where 1e-9 solved every subproblem) Clarabel's own has the last word
            sol = clarabel.DefaultSolver(_zero_p(n), p.q, p.A, p.b, p.cones, _settings()).solve()
        if sol.status in _OK:
            return np.asarray(sol.x, dtype=float)
        if sol.status in _INFEASIBLE:
            raise SubproblemError(LevelStatus.INFEASIBLE)
        raise SubproblemError(LevelStatus.SOLVER_ERROR, str(sol.status))


class CvxpyBackend:
    """The subproblem as a readable cvxpy problem (its blocks' own constraints), solved with ``cp.CLARABEL``.

    Parameters
    ----------
    **solver_options
        Passed to ``cp.Problem.solve`` (default: the gap tolerances of
        :class:`ClarabelBackend`).
    """

    name = "cvxpy"

    def __init__(self, **solver_options) -> None:
        self.options = {"tol_gap_abs": GAP_TOL, "tol_gap_rel": GAP_TOL, **solver_options}

    def solve(self, problem) -> np.ndarray:
        """Solve one SOCP and return x (same layout as :class:`ClarabelBackend`'s)."""
        import cvxpy as cp

        prob, x = problem.cvxpy()
        try:
            prob.solve(solver=cp.CLARABEL, **self.options)
        except cp.error.SolverError as exc:
            raise SubproblemError(LevelStatus.SOLVER_ERROR, f"cvxpy: {exc}") from exc
        if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise SubproblemError(LevelStatus.INFEASIBLE)
        if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
            raise SubproblemError(LevelStatus.SOLVER_ERROR, f"cvxpy {prob.status}")
        return np.asarray(x.value, dtype=float).ravel()


def resolve_backend(backend=None):
    """The backend object of ``backend``: None or ``"clarabel"``, ``"cvxpy"``, or an object with ``solve``."""
    if backend is None or backend == "clarabel":
        return ClarabelBackend()
    if backend == "cvxpy":
        return CvxpyBackend()
    if callable(getattr(backend, "solve", None)):
        return backend
    raise ValueError(f"backend must be 'clarabel', 'cvxpy' or an object with a solve(problem) method, got {backend!r}")
