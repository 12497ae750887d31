"""The level protocol: one ε level solved from an anchor, verified, refined; its :class:`LevelResult`.

Every accepted point is verified with :meth:`DesignEvaluator.evaluate`
(dense grid, argument-principle stability); when the verified ρ falls short
of ε by more than ``rho_tol`` the offending frequencies join the constraint
grid and the level is solved again (up to ``max_refine`` times).  A level
whose verified design is unstable (the path crossed −1 between constraint
samples) adds the fine samples where the path first lost stability; a level
whose ε must be raised (the evaluator's parabolic ρ below the samples)
raises its anchor onto it too.  A failed level, or one costlier than its
anchor, returns the lowest-C verified design on the descent's path
(``path_best``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..metrics.names import OK_STATUSES, LevelStatus
from .backend import FEAS_TOL, SubproblemError
from .descent import Work

__all__ = ["LevelResult", "LevelMixin"]


@dataclass
class LevelResult:
    """Outcome of one ε level, in the style of scipy's ``OptimizeResult``.

    Attributes
    ----------
    epsilon : float
        Required vector margin ε [-].
    theta : ndarray, shape (n_params,)
        Design (NaN when the level failed), in the structure's units.
    cost_history : list of float
        True C [-] of the accepted iterates of the last solve, anchor first;
        non-increasing.
    status : LevelStatus
        ``optimal``, ``refined`` (constraint grid was refined),
        ``max_iterations`` (verified, but CCP/SCP hit ``max_iter``),
        ``path_best`` (verified, ρ ≥ ε − rho_tol, not a converged optimum:
        the descent left the stable or ρ ≥ ε region between constraint
        samples and no refinement helped, or ended above its anchor's C or
        above the C of the level above; the lowest-C verified design on its
        path, or the level above's design), ``short`` (verified ρ < ε −
        rho_tol even after refinement, or a further constraint fails),
        ``unstable`` (verification found the loop unstable), ``infeasible``
        or ``solver_error`` (subproblem failed; ``message`` says why),
        ``abandoned`` (internal: a restart descent that could not beat the
        warm-started result; never in a front table), ``unreachable`` (ε
        above the most robust design).
    message : str
        Detail of the status (the solver's status or the exception of a
        ``solver_error``; the failed constraints of a ``short``), else "".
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
    certificate : str
        How ``optimality_residual`` was found after the final polish
        (:mod:`.polish`): ``"kkt"``, ``"trust_region"``, or ``""`` (not polished).
    optimality_residual : float
        ``"kkt"``: the KKT residual of min C s.t. ρ ≥ ε; ``"trust_region"``:
        the largest relative decrease of C among verified feasible designs
        sampled around ``theta`` [-]; NaN when not polished.
    handed_over : bool
        (Internal) the last SCP descent stopped at slow convergence, for the
        final polish to finish (:meth:`~.descent.DescentMixin._slow`).
    """

    epsilon: float
    theta: np.ndarray
    cost_history: list = field(default_factory=list)
    status: LevelStatus = LevelStatus.OPTIMAL
    iterations: int = 0
    solve_time_s: float = 0.0
    transparency_cost: float = math.nan
    vector_margin: float = math.nan
    stable: bool = False
    refinements: int = 0
    message: str = ""
    certificate: str = ""
    optimality_residual: float = math.nan
    handed_over: bool = False

    @property
    def success(self) -> bool:
        """A verified design with ρ ≥ ε − rho_tol (status in ``OK_STATUSES``)."""
        return self.status in OK_STATUSES

    @property
    def label(self) -> str:
        """The status as a front table writes it: ``"solver_error: <detail>"`` keeps its detail."""
        if self.status == LevelStatus.SOLVER_ERROR and self.message:
            return f"{self.status}: {self.message}"
        return str(self.status)


class LevelMixin:
    """The level methods of :class:`~robust_phri.methods.epsilon.EpsilonSolver` (uses its descent and grid)."""

    def solve_level(self, epsilon: float, theta0, rate_hint: tuple[float, float] | None = None,
                    beat: LevelResult | None = None) -> LevelResult:
        """Solve one level from the anchor ``theta0`` (feasible: ρ(θ0) ≥ ε), verify, refine.

        Parameters
        ----------
        epsilon : float
            Required vector margin ε [-].
        theta0 : array_like, shape (n_params,)
            Anchor design.
        rate_hint : (float, float), optional
            See :meth:`descend` (None: every descent is confirmed by a second step).
        beat : LevelResult, optional
            A result to improve on: status ``abandoned`` when the descent
            cannot get below its C (see :meth:`descend`); no path's best.

        Returns
        -------
        LevelResult

        Notes
        -----
        (About 90 lines: one loop over the refinement attempts, whose three
        repairs, unstable, grid and raised ε, share its state.)
        """
        work = Work()
        descent = None
        theta0 = anchor = np.asarray(theta0, dtype=float)
        self.grid.set_level(epsilon)
        if self.grid.omega_con.size == 0:
            self.grid.init(theta0)
        res = LevelResult(float(epsilon), np.full(self.n_p, np.nan))
        eps_solve = float(epsilon)
        last = None  # (ε asked for, verified ρ) of the last raise
        for attempt in range(self.max_refine + 1):
            if attempt and self.method == "scp":
                # (SCP converges linearly near the end: repeating the path from the anchor took
                # 8-13 subproblems per refinement at the free-α front's low levels)
                theta0 = self._resume(descent.path, theta0, eps_solve, epsilon)
            try:
                descent = self.descend(
                    theta0, eps_solve, work, *((beat.transparency_cost, beat.theta) if beat is not None else (None, None)),
                    rate_hint=rate_hint)
            except SubproblemError as exc:
                res.status, res.message = exc.status, exc.message
                break
            theta, hist = descent.theta, descent.history
            if descent.abandoned:
                res.status, res.cost_history = LevelStatus.ABANDONED, hist
                break
            r = descent.verified.get(theta.tobytes()) or self.ev.evaluate(theta[None, :])
            res.theta, res.cost_history = theta, hist
            res.transparency_cost = float(r["transparency_cost"][0])
            res.vector_margin = float(r["vector_margin"][0])
            res.stable = bool(r["stable"][0])
            res.refinements = attempt
            res.handed_over = descent.handed_over
            if res.stable and res.vector_margin >= epsilon - self.rho_tol:
                res.status = (LevelStatus.MAX_ITERATIONS if descent.maxed
                              else LevelStatus.REFINED if attempt else LevelStatus.OPTIMAL)
                break
            res.status = LevelStatus.SHORT if res.stable else LevelStatus.UNSTABLE
            if not res.stable:
                # the path crossed −1 between constraint samples (possible when
                # ε is small against the curve's motion per sample): the
                # fine-grid samples around the deep minima of |1 + L| where it
                # first crossed join the grid; when there is nothing to add,
                # retrying would repeat the path
                if not self.grid.add_frequencies(self.grid.fine_window(self._crossing(descent.path), max(10.0 * epsilon, 0.1))):
                    break
                continue
            # the minima of |1 + L| at the short design (fine-grid samples at
            # their vertices) may be missing from the constraint grid, or were
            # added only after the last subproblem: then the grid, not ε, is
            # what needs refining
            if (self.grid.add_frequencies(self.grid.offending_frequencies(theta, self.track * epsilon))
                    and float(self.grid.point_ratio(theta).min(initial=np.inf)) < eps_solve - FEAS_TOL):
                continue
            w_bad = self.grid.offending_frequencies(theta, epsilon)
            exact = self.grid.min_ratio_at(w_bad, theta)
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
            self.grid.add_frequencies(w_bad)
            if self.method == "ccp" and float(self.grid.point_ratio(theta0).min(initial=np.inf)) < eps_solve:
                # the descent never asks for more than its anchor has, so a
                # raised ε needs an anchor raised onto it (else the attempt
                # repeats the last one); verified stable, as every anchor
                back = self._verified_restore(theta0, eps_solve)
                if back is None:
                    break
                theta0 = back[0]
        if beat is None and (not res.success and res.status in (LevelStatus.UNSTABLE, LevelStatus.SHORT)
                             or res.success and res.transparency_cost > self.cost(anchor)):
            # (a raised ε moves the anchor up the front: the result can then cost more than the anchor)
            self._path_best(res, epsilon, anchor, descent.path)
        if res.success and self.constraints and not self.meets_constraints(res.theta):
            failed = [c.name for c in self.constraints if not c.check(res.theta)]
            res.status, res.message = LevelStatus.SHORT, f"fails {', '.join(failed)}"
        res.iterations, res.solve_time_s = work.iterations, work.solve_time_s
        return res

    def _resume(self, path, anchor, eps_target: float, epsilon: float, looks: int = 3):
        """Anchor of a refinement's descent: the last iterate of ``path`` that the refined grid and the evaluator accept.

        The latest of the last ``looks`` iterates (after ``path``'s first, the
        anchor) with |1 + L| ≥ ``eps_target`` on the constraint grid, now
        refined, and verified stable with ρ ≥ ε − ``rho_tol`` (one evaluator
        call), meeting the further constraints; else ``anchor``.  Its C is at
        most the anchor's (C falls along the path).
        """
        cands = [th for th in list(path[1:])[::-1][:looks]
                 if float(self.grid.point_ratio(th).min(initial=np.inf)) >= eps_target]
        if not cands:
            return anchor
        v = self.ev.evaluate(np.array(cands))
        for k in np.flatnonzero(v["stable"] & (v["vector_margin"] >= epsilon - self.rho_tol)):
            if self.meets_constraints(cands[k]):
                return cands[k]
        return anchor

    def _path_best(self, res: LevelResult, epsilon: float, theta0, descent_path) -> None:
        """Make ``res`` the lowest-C verified design with ρ ≥ ε − rho_tol on the descent's path, if it is not.

        For a failed level, and for a verified one that costs more than its
        anchor.  The anchor is such a design, so a level never needs to fail
        nor to cost more than its anchor; the path (accepted iterates, each
        segment subdivided in 32 steps, where it crosses the stability
        boundary bisected further) usually holds a cheaper one.  Status ``"path_best"`` when found below the anchor's C.
        """
        path = np.array([np.asarray(theta0, dtype=float), *descent_path])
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
        if res.success and not c_best < res.transparency_cost:
            return
        res.theta, res.stable = best, True
        res.transparency_cost, res.vector_margin = c_best, rho_best
        res.status = LevelStatus.PATH_BEST


    def _crossing(self, path) -> np.ndarray:
        """First design found unstable along a descent's ``path`` of iterates (32 steps per segment)."""
        path = np.array(path)
        k = int(np.argmin(self.ev.evaluate(path)["stable"]))
        if k == 0:
            return path[-1]
        seg = path[k - 1][None, :] + np.linspace(0.0, 1.0, 33)[1:, None] * (path[k] - path[k - 1])[None, :]
        return seg[int(np.argmin(self.ev.evaluate(seg)["stable"]))]
