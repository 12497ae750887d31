"""The descent of one level: CCP (affine structures) or SCP (any), from an anchor.

At an anchor θ0 the level's constraint |Z_c + g| ≥ ε|Z_c| is convexified
(:mod:`~robust_phri.methods.epsilon.blocks`) and log|Z_c| majorised by its
tangent, so each subproblem is an SOCP whose solution lowers the true C
(CCP).  Structures without an affine form (and, on request, affine ones:
``method="scp"``) use the Jacobian linearisation with a box trust region; a
step is accepted only when the true C decreases and the true constraint
holds on the constraint grid, after a second-order correction
(:meth:`DescentMixin._correct`) that puts a step ending on the linearised
constraint back onto the curved one.  Where ρ = ε is curved, CCP steps are
extended and moved back onto the constraint (:meth:`DescentMixin._extrapolate`).
A descent returns a :class:`Descent`; the subproblems it solved are counted
in a :class:`Work`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import clarabel

from ..metrics.names import LevelStatus
from .backend import FEAS_TOL, ConicProblem, SubproblemError
from .models import linear_term

__all__ = ["Descent", "Work", "SolverCrash", "DescentMixin", "STOP_NOISE", "EARLY_STOP_CAP", "SCP_STILL", "SCP_HANDOVER",
           "SCP_SLOW", "BOX_SCREEN"]

#: Relative size of C differences between descents that reach the same local
#: minimum (CCP stopping noise, measured on the paper fronts: up to ~1e-4 ·
#: max(1, |C|)); a restart counts as another branch only when it wins by more,
#: and a restart descent that cannot win by more is abandoned [-].
STOP_NOISE = 1e-4

#: A level may stop after its first CCP step only when that step changed C by
#: at most EARLY_STOP_CAP · tol · max(1, |C|) (see :func:`epsilon_front`'s
#: ``early_stop``) [-].
EARLY_STOP_CAP = 30.0

#: An SCP step that moves no parameter by more than SCP_STILL of its range
#: and changes C by at most ``tol`` · max(1, |C|) ends the descent, also when
#: C rose (round-off): the subproblem's optimum is the anchor [-].
SCP_STILL = 1e-4

#: With ``handover`` (the front's final polish follows), an SCP descent stops
#: once a step lowers C by at most SCP_HANDOVER · max(1, |C|) and by at least
#: SCP_SLOW times the step before (linear convergence; :meth:`DescentMixin._slow`) [-].
SCP_HANDOVER = 1e-4
SCP_SLOW = 0.3

#: Box mode: a step's first subproblem holds only the points with
#: |1 + L| < BOX_SCREEN · max(ε, the anchor's smallest |1 + L|) at the
#: anchor (when below ``screen`` · ε); when its check finds a left-out point
#: violated, every point below ``screen`` · ε joins the re-solve.  The box's
#: worst-case |1 + L| is flat around its minima, so ``screen`` = 1.05 held
#: many points no step reaches: on the box fronts of foac-0.4, ioac and
#: foac-0.7 at 61, 41 and 51 levels the subproblems had 191 rows instead of
#: 314 on average, for 2.5 % more subproblems and 34 % less Clarabel time
#: (1.01: 221 rows, 6 % more, 27 % less); ``tests/benchmarks/bench_box.py``
#: times the front [-].
BOX_SCREEN = 1.005


class SolverCrash(SubproblemError):
    """The backend raised something other than :class:`SubproblemError`: status ``solver_error``."""


@dataclass
class Work:
    """Convex subproblems solved and the time spent in the backend, for one level."""

    iterations: int = 0
    solve_time_s: float = 0.0

    def solve(self, backend, problem) -> np.ndarray:
        """``backend.solve(problem)``, counted; a crash becomes :class:`SolverCrash` (never a lost level)."""
        t = time.perf_counter()
        try:
            return backend.solve(problem)
        except SubproblemError:
            raise
        except Exception as exc:
            raise SolverCrash(LevelStatus.SOLVER_ERROR, f"{type(exc).__name__}: {exc}") from exc
        finally:
            self.solve_time_s += time.perf_counter() - t
            self.iterations += 1


@dataclass
class Descent:
    """Outcome of one descent (:meth:`DescentMixin.descend`).

    Attributes
    ----------
    theta : ndarray, shape (n_params,)
        Last accepted iterate.
    history : list of float
        True C of the accepted iterates, anchor first; non-increasing.
    path : list of ndarray
        The accepted iterates (for locating a lost stability, and the path's best design).
    maxed : bool
        The iteration limit was reached.
    abandoned : bool
        With ``beat``: the descent could not get below it.
    verified : dict
        Evaluator results of the last extrapolation's trials, by ``theta.tobytes()``
        (reused when one is the result: the same call's numbers).
    """

    theta: np.ndarray
    history: list
    path: list = field(default_factory=list)
    maxed: bool = False
    abandoned: bool = False
    verified: dict = field(default_factory=dict)
    #: stopped at slow linear convergence, for the polish to finish (:meth:`DescentMixin._slow`)
    handed_over: bool = False

    def end(self, theta, maxed: bool = False) -> "Descent":
        """Itself, ended at ``theta``."""
        self.theta, self.maxed = theta, maxed
        return self


class DescentMixin:
    """The descent methods of :class:`~robust_phri.methods.epsilon.EpsilonSolver`.

    Uses the solver's ``grid`` (:class:`ConstraintGrid`), ``model``,
    ``backend``, ``ev``, ``bounds``, ``build``, ``cost`` and settings.
    """

    def _step(self, theta0, epsilon, lower, upper, active, work: Work):
        """One convex subproblem; returns the new θ (clipped to the box against solver round-off)."""
        x = work.solve(self.backend, self.build(theta0, epsilon, lower, upper, active))
        xi = x[: self.n_p]
        if not np.all(np.isfinite(xi)):
            raise SubproblemError(LevelStatus.SOLVER_ERROR, "non-finite solution")
        return np.clip(lower + np.maximum(upper - lower, 1e-12) * xi, lower, upper)

    def _screened_step(self, theta, eps_it, lower, upper, r0, work: Work):
        """Subproblem with only the near-active constraint points (ratio < screen·ε).

        At the solution, the left-out points are checked against their
        *tangent* (convexified) constraint; violated ones are added and the
        subproblem is solved again from the same anchor.  The tangent
        constraints of all points define a convex set containing the anchor,
        so the returned θ is the solution of the full subproblem and the
        whole segment anchor → θ satisfies |1 + L| ≥ ε on the constraint grid
        (checking only the end point would let a step jump over an
        instability).  Box mode starts from fewer points (``BOX_SCREEN``).
        """
        first = self.screen * eps_it
        if self.grid.box:
            # an anchor off the level has its first contacts near its own minimum ratio
            first = min(first, BOX_SCREEN * max(eps_it, float(r0.min(initial=np.inf))))
        active = r0 < first
        grid = self.grid
        col = grid.point_col
        cs, Bs = self.model.constraint(theta)
        z0 = cs + linear_term(Bs, theta)
        z0p, a0p = z0[col], np.abs(z0)[col]
        g_anchor = grid.anchor_points(z0)
        u = z0p + g_anchor
        uh = np.conj(u) / np.abs(u)
        e = eps_it / grid.point_kappa() if grid.stab_rows.size else eps_it
        disc = self.constraint == "disc" and eps_it < 1.0
        if disc:
            centre = -grid.point_g / (1.0 - e**2)
            radius = e * np.abs(grid.point_g) / (1.0 - e**2)
            nrm = z0p - centre
            nh = np.conj(nrm) / np.abs(nrm)
        while True:
            new = self._step(theta, eps_it, lower, upper, active, work)
            z = cs + linear_term(Bs, new)
            zp = z[col]
            if disc:
                slack = np.real(nh * (zp - centre)) - radius
            else:
                slack = np.real(uh * (zp + g_anchor)) - e * np.abs(z)[col]
            viol = (slack / a0p < -FEAS_TOL) & ~active
            r_new = grid.point_ratio(new)
            if not viol.any():
                return new, r_new
            active |= viol | (r_new < self.screen * eps_it) | (r0 < self.screen * eps_it)

    def _restore(self, theta, eps_target, steps: int = 6):
        """Move ``theta`` back onto |1 + L| ≥ ``eps_target`` on the constraint grid (affine structures).

        Newton steps on the smallest ratio |1 + L| of the grid along its
        gradient (exact, from the affine model).  Returns (θ, ratio) or
        None when ``steps`` steps do not reach the target.
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        grid = self.grid
        c, B = grid.con_model
        col, n_rob = grid.point_col, grid._n_rob_points
        kappa = grid.point_kappa()[n_rob:] if grid.stab_rows.size else None
        th = theta
        for _ in range(steps + 1):
            z = c + linear_term(B, th)
            u = z[col] + grid.anchor_points(z)
            r = np.abs(u) / np.abs(z)[col]
            k_i = 1.0
            if kappa is not None:
                r_plain = r.copy()
                r[n_rob:] *= kappa
            k = int(np.argmin(r))
            if r[k] >= eps_target:
                return th, r
            j = col[k]
            zj, uj = z[j], u[k]
            if not abs(uj) > 0:  # 0 on the value set (box): no gradient direction
                return None
            r_ij = r[k]
            if kappa is not None:
                k_i, r_ij = grid.kappa[grid.point_row[k]], r_plain[k]
            # d|u|/dθ = Re(conj(u) B)/|u|, d|z|/dθ = Re(conj(z) B)/|z| (times κ on a stability row)
            grad = (np.real(np.conj(uj) * B[j]) / abs(uj) - r_ij * np.real(np.conj(zj) * B[j]) / abs(zj)) / abs(zj)
            if k_i != 1.0:
                grad = k_i * grad
            g2 = float(grad @ grad)
            if not g2 > 0:
                return None
            # aim a little above the target: the step is exact only to first order
            th = np.minimum(np.maximum(th + (eps_target - r[k] + 1e-9 * eps_target) * grad / g2, lo), up)
        return None

    def _verified_restore(self, theta, eps_target, steps: int = 6, rho_min: float = -np.inf):
        """:meth:`_restore`, kept only when the evaluator verifies the design stable with ρ ≥ ``rho_min``.

        Returns (θ, ratio on the constraint grid) or None.
        """
        back = self._restore(theta, eps_target, steps)
        if back is None or not self.meets_constraints(back[0]):
            return None
        v = self.ev.evaluate(back[0][None, :])
        return back if v["stable"][0] and v["vector_margin"][0] >= rho_min else None

    def _correct(self, theta, eps_target, work: Work, steps: int = 4):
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
        SolverCrash
            When the backend crashes (as in :meth:`_step`: a recorded
            failure of the level).
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        D = np.maximum(up - lo, 1e-12)
        n = self.n_p
        th = theta
        # steps + 1 checks, the last one of the last solve's result
        for k in range(steps + 1):
            c, B = self.model.constraint(th)
            z = c + linear_term(B, th)
            col = self.grid.point_col
            u = z[col] + self.grid.anchor_points(z)
            r = np.abs(u) / np.abs(z)[col]
            r = r * self.grid.point_kappa() if self.grid.stab_rows.size else r
            if float(r.min(initial=np.inf)) >= eps_target:
                return th, r
            if k == steps:
                break
            # (a sample inside the value set, |u| = 0, has no gradient direction)
            pk = np.flatnonzero((r < self.screen * eps_target) & (np.abs(u) > 0))
            if not pk.size:
                break
            fj = col[pk]
            uk, zk, Bk = u[pk], z[fj], B[fj]
            kk = self.grid.kappa[self.grid.point_row[pk]] if self.grid.stab_rows.size else 1.0
            # d|1 + L|/dθ = (Re(conj(u) B)/|u| − r Re(conj(z) B)/|z|) / |z|, u = Z_c + g (times κ on a stability row)
            grad = (np.real(np.conj(uk)[:, None] * Bk) / np.abs(uk)[:, None]
                    - (r[pk] / kk / np.abs(zk))[:, None] * np.real(np.conj(zk)[:, None] * Bk)) / np.abs(zk)[:, None]
            if self.grid.stab_rows.size:
                grad = grad * kk[:, None]
            # aim a little above the target: the step is exact only to first order
            need = eps_target - r[pk] + 1e-9 * eps_target
            # x = (ξ, t), move D ξ: min t s.t. grad D ξ ≥ need, bounds, ‖ξ‖ ≤ t
            G = grad * D[None, :]
            eye = np.eye(n + 1)
            A = np.vstack([np.hstack([-G, np.zeros((G.shape[0], 1))]),
                           np.hstack([-np.eye(n), np.zeros((n, 1))]), np.hstack([np.eye(n), np.zeros((n, 1))]),
                           -eye[[n, *range(n)]]])
            b = np.concatenate([-need, (th - lo) / D, (up - th) / D, np.zeros(n + 1)])
            cones = [clarabel.NonnegativeConeT(G.shape[0] + 2 * n), clarabel.SecondOrderConeT(n + 1)]
            try:
                x = work.solve(self.backend, ConicProblem(eye[n], sp.csc_matrix(A), b, cones, role="correction"))
            except SolverCrash:
                raise  # a crash is a recorded failure of the level, as in the main subproblem
            except SubproblemError:
                return None  # no correction: the step is rejected and the trust region shrinks
            th = np.minimum(np.maximum(th + D * x[:n], lo), up)
        return None

    def _extrapolate(self, theta, new, r_new, c_new, eps_it, epsilon, out: Descent):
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
            r_t = self.grid.point_ratio(trial)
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
        out.verified = {t[0].tobytes(): {k: a[i : i + 1] for k, a in v.items()} for i, t in enumerate(trials)}
        good = v["stable"] & (v["vector_margin"] >= min(epsilon, eps_it) - self.rho_tol)
        if self.constraints:
            good &= np.array([self.meets_constraints(t[0]) for t in trials])
        n_ok = int(np.argmin(good)) if not good.all() else good.size
        if n_ok:
            new, r_new, c_new = trials[n_ok - 1]
        return new, r_new, c_new

    def descend(self, theta0, epsilon, work: Work, beat=None, beat_theta=None, rate_hint=None) -> Descent:
        """CCP (or SCP) from ``theta0`` at level ``epsilon``: the :class:`Descent` (θ, C history, path, ...).

        (About 90 lines: one loop whose bookkeeping of the iterate, grid
        tracking and stopping rules the CCP and SCP steps share.)

        ``rate_hint`` (r, d): the contraction of ΔC per CCP step measured at
        the neighbouring levels and the previous level's first decrease of C
        [-]; with it the descent may stop after its first step (see
        :func:`epsilon_front`'s ``early_stop``).

        With ``beat`` (a C to improve on) the descent is abandoned
        (``Descent.abandoned``) once C − beat + ``STOP_NOISE`` · max(1, |beat|)
        exceeds ten times the last decrease: C decreases monotonically and,
        converging at least linearly with rate ≤ 0.9, the remaining decrease
        is below that, so it cannot win by more than the stopping noise.  It
        is also abandoned when the iterate comes within 0.1 % of
        ``beat_theta`` (the design that has C = beat) with C ≥ beat: it is
        descending into the same minimum.
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        theta = np.asarray(theta0, dtype=float).copy()
        c_old = self.cost(theta)
        hist = [c_old]
        out = Descent(theta, hist, path=[theta])  # path: accepted iterates, for locating a lost stability
        r_theta = self.grid.fit_stability_rows(self.grid.point_ratio(theta), epsilon)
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
                new, r_new = self._screened_step(theta, eps_it, lo, up, r_theta, work)
                c_new = self.cost(new)
                if not c_new <= c_old:  # the majoriser guarantees descent; a rise is solver noise
                    return out.end(theta)
            else:
                verdict, new, r_new, c_new, radius = self._scp_step(theta, eps_it, r_theta, c_old, radius, work)
                if verdict == "stalled":
                    return out.end(theta)
                if verdict == "rejected":
                    continue
                if verdict == "limited":  # by the trust region: not converged, go on from there
                    theta, r_theta, c_old = new, r_new, c_new
                    out.path.append(theta)
                    hist.append(c_new)
                    continue
            converged = abs(c_old - c_new) <= self.tol * max(1.0, abs(c_old))
            if not converged and self.method == "scp" and self.handover and len(hist) >= 2:
                converged = out.handed_over = self._slow(hist[-2] - hist[-1], c_old - c_new, c_old, r_new, eps_it)
            if (not converged and len(hist) == 1 and beat is None and rate_hint is not None
                    and self.method == "ccp"):
                converged = self._early_stop(c_old, c_new, rate_hint)
            if self.method == "ccp" and self.extrapolate and not converged:
                # only a step that still makes progress is extended: otherwise
                # solver round-off, amplified and moved back onto ρ = ε by
                # _restore, would creep along the boundary instead of stopping
                new, r_new, c_new = self._extrapolate(theta, new, r_new, c_new, eps_it, epsilon, out)
            previous = theta
            theta = new
            out.path.append(theta)
            # follow the minimum of |1 + L| between grid samples, where the
            # evaluator's refined ρ sits (ratio is recomputed on the grown grid)
            if self.grid.add_frequencies(self.grid.offending_frequencies(theta, self.track * eps_it)):
                r_new = self.grid.fit_stability_rows(self.grid.point_ratio(theta), eps_level)
                if not float(r_new.min(initial=np.inf)) > 0:
                    # a new sample lies in the value set of 1 + L (box mode):
                    # no descent can go on from there; the last iterate stands
                    out.path.pop()
                    return out.end(previous)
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
                        out.path.append(theta)
            r_theta = r_new
            hist.append(c_new)
            done = converged or abs(c_old - c_new) <= self.tol * max(1.0, abs(c_old))
            if beat is not None and (c_new - beat > 10.0 * (c_old - c_new) - STOP_NOISE * max(1.0, abs(beat)) or (
                    c_new >= beat and np.allclose(theta, beat_theta, rtol=1e-3, atol=1e-3 * (up - lo)))):
                out.abandoned = True
                done = True
            c_old = c_new
            if done:
                return out.end(theta)
        return out.end(theta, maxed=True)

    def _scp_step(self, theta, eps_it, r_theta, c_old, radius, work: Work):
        """One SCP step in the trust region ``radius``: (verdict, θ, ratio, C, new radius).

        Verdict ``"accepted"`` (C fell and the true constraint holds on the
        grid), ``"limited"`` (accepted, but the step reached the trust region,
        which is doubled), ``"rejected"`` (the region is quartered) or
        ``"stalled"`` (the region has shrunk to nothing, or a feasible step
        moved by at most ``SCP_STILL`` of each range with C within ``tol``).
        """
        lo, up = self.bounds[:, 0], self.bounds[:, 1]
        box_lo, box_up = np.maximum(lo, theta - radius), np.minimum(up, theta + radius)
        new, r_new = self._screened_step(theta, eps_it, box_lo, box_up, r_theta, work)
        if float(r_new.min(initial=np.inf)) < eps_it:
            # the step ends on the linearised constraint, which the
            # curvature of Z_c(θ) (s^α in α) makes the true one miss
            back = self._correct(new, eps_it, work)
            if back is not None:
                new, r_new = back
        c_new = self.cost(new)
        # no FEAS_TOL here: accepting such shortfalls step after step
        # would ratchet eps_it (and the level) down
        feasible = float(r_new.min(initial=np.inf)) >= eps_it
        if not (c_new <= c_old and feasible):
            if feasible and c_new - c_old <= self.tol * max(1.0, abs(c_old)) and np.all(
                    np.abs(new - theta) <= SCP_STILL * (up - lo)):
                # the subproblem's optimum is the anchor, up to C's round-off:
                # converged (shrinking the region only repeated that, 3-4
                # subproblems at the end of most free-α descents)
                return "stalled", new, r_new, c_new, radius
            radius = radius * 0.25
            return ("stalled" if np.all(radius <= 1e-10 * (up - lo)) else "rejected"), new, r_new, c_new, radius
        # a fixed parameter (lower == upper) has radius 0, which |Δ| = 0 always meets
        free = radius > 0
        if np.any(np.isclose(np.abs(new - theta)[free], radius[free], rtol=1e-3)):
            return "limited", new, r_new, c_new, radius * 2.0
        return "accepted", new, r_new, c_new, radius

    def _slow(self, d_prev: float, d: float, c: float, r: np.ndarray, eps_it: float) -> bool:
        """Whether an SCP descent hands over to the final polish: ΔC small and contracting only linearly.

        Near a smooth level's optimum (one active frequency, a bound held)
        SCP steps shrink by a factor of ~0.7 (the subproblem's cost model is
        more curved along ρ = ε than C is): 10-30 steps from ΔC = 1e-4 · C to
        ``tol``, where the polish's SLSQP on the evaluator converges in a few
        batches.  Only when ΔC ≤ ``SCP_HANDOVER`` · max(1, |C|), ΔC ≥
        ``SCP_SLOW`` · the previous ΔC and a single minimum of |1 + L| is
        active at the new iterate ``r`` (ratios within 1e-5 of ``eps_it``):
        at a kink of ρ SLSQP stalls and the polish's sampled search is slow
        and coarse (foac-free-alpha at ε = 0.58, handed over at a kink,
        ended 8.7e-5 · C above the converged descent).
        """
        if not (0.0 < d <= SCP_HANDOVER * max(1.0, abs(c)) and d >= SCP_SLOW * d_prev):
            return False
        return self.grid.active_minima(r, eps_it * (1.0 + 1e-5)) <= 1

    def _early_stop(self, c_old: float, c_new: float, rate_hint) -> bool:
        """Whether a level may stop after its first CCP step, from the neighbours' contraction ``rate_hint``.

        CCP contracts ΔC by about r per step here (measured at the
        neighbouring levels): the decrease still to come after this first
        step, ΔC·r/(1 − r), with a safety factor of 10, must be below the
        tolerance, and the first decrease small (≤ ``EARLY_STOP_CAP`` · tol)
        and at most twice the previous level's: the neighbours' rate
        describes the local convergence; a larger step may change the active
        constraints, e.g. where the front switches branch (seen on a 16-level
        foac-0.4 front at ε = 0.467, first decrease 1.5e-3 · C; and at
        ε = 0.443 of the 100-level front a decrease of 2.6e-5 · C was
        followed by 9e-5 · C more).
        """
        r, d_prev = rate_hint
        scale = self.tol * max(1.0, abs(c_old))
        return (10.0 * r / (1.0 - r) * (c_old - c_new) <= scale
                and c_old - c_new <= min(2.0 * d_prev, EARLY_STOP_CAP * scale))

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
        if self.constraints and not self.meets_constraints(pred):
            return fallback
        # the minima of |1 + L| at the new anchor lie between the grid's
        # samples (the level's tangents must be taken there)
        self.grid.add_frequencies(self.grid.offending_frequencies(pred, self.track * epsilon))
        return pred
