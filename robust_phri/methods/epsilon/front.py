"""The ε-front driver: levels from the most robust design down, warm starts, restarts, backtracking.

:class:`EpsilonFront` runs the levels in decreasing ε (:meth:`EpsilonFront.run`,
a loop in the style of pymoo's ``Algorithm``): each level is warm-started from
the extrapolation of the previous optima (:meth:`EpsilonSolver.predict`) or
the last verified point, which is feasible for every lower ε.  Because C can
have several local minima on ρ = ε (the front of foac-0.4 switches branch
near ρ ≈ 0.4–0.5), a level also descends from the best design of a coarse
candidate grid when that one is competitive (:meth:`EpsilonFront.restart`;
abandoned as soon as it cannot beat the warm-started result); a branch that
wins is carried back up to the levels above while it wins there
(:meth:`EpsilonFront.backtrack`: without it the 100-level foac-0.7 front
stayed 0.080 above the paper-resolution grid at ε = 0.038).  Near the
optimum CCP converges about quadratically on the paper fronts (ΔC contracts
by 1e-5…3e-3 per step), so a level started from a verified prediction stops
after one subproblem when the rate measured at the neighbouring levels says
the rest is below ``tol`` (``early_stop``).  The result is an
:class:`EpsilonFrontResult`: its ``levels`` and ``to_frame()``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..metrics import DesignEvaluator
from ..metrics.names import OK_STATUSES, LevelStatus
from ..problem import Problem, StructureSpec
from .descent import STOP_NOISE
from .level import LevelResult
from .polish import polish_level
from .solver import EpsilonSolver
from .threads import outer_thread_count, single_threaded

__all__ = ["EPSILON_COLUMNS", "EpsilonFront", "EpsilonFrontResult", "epsilon_front", "solve_level",
           "most_robust_design"]

#: Columns of :meth:`EpsilonFrontResult.to_frame`, parameters inserted after ``epsilon``.
EPSILON_COLUMNS = ("structure", "epsilon", "transparency_cost", "vector_margin", "stable",
                   "certificate", "optimality_residual", "iterations", "solve_time_s", "status")

ProgressCallback = Callable[[int, int], None]

#: A level's design rides a stability row when its |1 + L| there is below
#: BOUNDARY_BAND times the rows' requirement (:meth:`EpsilonFront.off_boundary`) [-].
BOUNDARY_BAND = 1.25
#: A level's design whose verified ρ exceeds ε by more than this is held by a stability boundary, not by ρ ≥ ε
#: (:meth:`EpsilonFront.off_boundary`; the paper's fronts: at most 9e-7) [-].
RHO_SLACK = 1e-4


def _candidate_points(n_p: int) -> int:
    """Points per axis of the restart candidates' grid: 41 for two parameters, the start grid's beyond (15³, 7⁴)."""
    return 41 if n_p <= 2 else _start_points(n_p)


def _grid_name(n: int, n_p: int) -> str:
    """"15 x 15" for n = 15 points on n_p = 2 axes."""
    return " x ".join([str(n)] * n_p)


def _start_points(n_p: int) -> int:
    """Points per axis of the start grid: 15 up to three parameters; beyond, as many points as 15³ (7⁴ for four)."""
    # each zoom evaluates the whole grid, and 15⁴ designs took minutes
    return 15 if n_p <= 3 else int(15 ** (3 / n_p))


def most_robust_design(evaluator: DesignEvaluator, bounds: np.ndarray, n: int = 15, zooms: int = 5,
                       enough: float = np.inf):
    """The stable design of largest ρ on a coarse grid, refined by zooming in.

    The first grid is log-spaced over each positive range (linear when the
    lower bound is ≤ 0), ``n`` points per parameter; each zoom re-grids
    ±2 cells around the best point, i.e. shrinks the window to 4/(n − 1) of
    the last (after 5 zooms of n = 15 the step is 2e-3 of the first grid's;
    ρ of foac-0.4's start differs from 8 zooms' by 1e-6).  The zooms stop
    once the best ρ reaches ``enough`` [-] (default: never).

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
        if best_r >= enough:
            break
        idx = np.unravel_index(i, mesh[0].shape)
        axes = [np.linspace(a[max(k - 2, 0)], a[min(k + 2, a.size - 1)], n) for a, k in zip(axes, idx)]
    return np.asarray(best_t, dtype=float), best_r, coarse


@dataclass
class EpsilonFrontResult:
    """An ε-constraint front: one :class:`LevelResult` per level, ε decreasing.

    Attributes
    ----------
    structure : str
    param_names : tuple of str
    levels : list of LevelResult
    rho_max : float
        ρ of the start design [-].
    low_end : str or None
        Where the default lowest level came from (None: given).
    rho_min : float or None
        The lowest default level [-].
    kind : str or None
        Value of a ``kind`` column, when given.
    """

    structure: str
    param_names: tuple
    levels: list
    rho_max: float
    low_end: str | None = None
    rho_min: float | None = None
    kind: str | None = None

    def to_frame(self) -> pd.DataFrame:
        """The front as a table, one row per level, ε decreasing.

        Columns:


            ``structure`` (str), ``epsilon`` (ε [-]), each parameter by name
            (structure units; NaN when the level failed), ``transparency_cost``
            (verified C [-]), ``vector_margin`` (verified ρ [-], NaN if
            unstable), ``stable`` (bool), ``certificate`` and
            ``optimality_residual`` (the final polish's check of the design,
            :func:`~robust_phri.methods.epsilon.polish.certify`: ``"kkt"``, the
            KKT residual of min C s.t. ρ ≥ ε [-], where ρ is smooth;
            ``"trust_region"``, the largest relative decrease of C among
            feasible samples around it [-], at a kink of ρ; ``""`` and NaN
            when the level failed or was not polished), ``iterations`` (convex subproblems
            solved), ``solve_time_s`` (time in the solver [s]), ``status``
            (see :class:`LevelResult`; ``"unreachable"``: ε above the most
            robust design's ρ + ``MARGIN_TOLERANCE``, not solved).  ``attrs``:
            ``rho_max`` (ρ of the start design) and ``coverage`` (one line: the
            ρ range covered, where the default low end came from, and where the
        """
        res = self.levels
        n_p = len(self.param_names)
        out = pd.DataFrame({"structure": self.structure, "epsilon": np.array([r.epsilon for r in res], dtype=float)})
        thetas = np.array([r.theta for r in res]).reshape(len(res), n_p)
        for j, name in enumerate(self.param_names):
            out[name] = thetas[:, j]
        out["transparency_cost"] = [r.transparency_cost for r in res]
        out["vector_margin"] = [r.vector_margin for r in res]
        out["stable"] = np.array([r.stable for r in res], dtype=bool)
        out["certificate"] = [r.certificate for r in res]
        out["optimality_residual"] = np.array([r.optimality_residual for r in res], dtype=float)
        out["iterations"] = np.array([r.iterations for r in res], dtype=int)
        out["solve_time_s"] = [r.solve_time_s for r in res]
        out["status"] = [r.label for r in res]
        if self.kind is not None:
            out["kind"] = self.kind
        out.attrs["rho_max"] = float(self.rho_max)
        out.attrs["coverage"] = _coverage(out, self.low_end, self.rho_min)
        return out

    def plot(self, ax=None, **style):
        """Draw the verified levels, C against ρ, on ``ax`` (default: a new figure); returns the axes."""
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots()
        ok = [r for r in self.levels if r.success]
        ax.plot([r.vector_margin for r in ok], [r.transparency_cost for r in ok], **{"marker": ".", **style},
                label=style.get("label", f"ε-front {self.structure}"))
        ax.set_xlabel("vector margin ρ [-]")
        ax.set_ylabel("transparency cost C [-]")
        return ax


def _start_theta(spec: StructureSpec, start) -> np.ndarray:
    """The start design ``start`` (name → value, or values in column order) as an array."""
    if isinstance(start, dict):
        return np.array([float(start[n]) for n in spec.param_names])
    return np.asarray(start, dtype=float).reshape(len(spec.param_names))


class EpsilonFront:
    """ε-constraint Pareto front of one structure: min C s.t. ρ ≥ ε for decreasing ε.

    The trace starts at the most robust stable design (``start``, or
    :func:`most_robust_design`: coarse grid plus zooming) and goes down in
    ε; each level is warm-started from the last verified point, which is
    feasible for every lower ε.  :meth:`run` solves the levels and returns
    the :class:`EpsilonFrontResult`.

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
        coarse start grid and of the candidate grid (see ``restarts``; the grid front
        itself reaches the stability boundary, where ρ → 0; e.g. IOAC of the
        paper: 0.044, the paper's grid front 0.002, the 15 × 15 start grid
        alone 0.364), below which the levels go on while the front still
        falls (``extend``; IOAC of the paper: one more level, 0.036).
    start : dict or array_like, optional
        Most robust design to start from (name → value or column order).
    progress : callable, optional
        ``progress(done, total)`` after each level.
    method : {"auto", "ccp", "scp"}
        See :class:`EpsilonSolver`.
    restarts : bool
        Also descend, at each level, from the lowest-C stable design with
        ρ ≥ ε of a candidate grid (log-spaced over the bounds; 41 × 41, for
        more parameters the start grid's 15³ or 7⁴), and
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
    backend : {"clarabel", "cvxpy"} or object, optional
        Conic backend of the subproblems (see :class:`EpsilonSolver`).
    candidate_dense_factors : tuple of int
        ``dense_factors`` of the evaluator of the restart candidates (default
        none: the dense re-sampling of undecided designs, next to the
        stability boundary, would take 3/4 of the time, 0.08 vs 0.03 s for
        foac-0.4; they are poor anchors, simply left out: 1 of 1681).
    polish : bool
        After the last level, polish every verified level, ε decreasing, to a
        local optimum of C on ρ = ε of the evaluator itself (SLSQP from the
        level's design or the polished design of the level above, when
        cheaper; :func:`~.polish.polish_level`) and state its KKT residual
        (columns ``certificate``, ``optimality_residual``).  Kept only when verified and cheaper: a
        polish never makes a level worse.  With it, an SCP descent stops where it converges only
        linearly at a smooth level and leaves the rest to the polish
        (:meth:`~.descent.DescentMixin._slow`).
    boundary_starts : int
        A level whose design rides the stability boundary of a scenario other
        than the robustness one (less |1 + L| at its rows than they ask for)
        is also descended from the most robust design and from the
        ``boundary_starts`` − 1 cheapest candidates with ρ ≥ ε that keep that
        margin, and the cheaper verified result kept
        (:meth:`off_boundary`; 0: never; not with a ``baseline``, which
        already keeps every level at or below it).  Problems without such
        scenarios nor a design with ρ slack above ε (the paper's) are
        unaffected.
    extend : bool
        With the default levels (no ``levels``, ``rho_min`` nor
        ``baseline``), go on below the estimated low end, with the same
        spacing, while the front still falls there (:meth:`extend`; the
        extra levels are rows of the table like the others, and ``coverage``
        says how many).
    **options
        Passed to :class:`EpsilonSolver` (``tol``, ``rho_tol``, ``max_iter``,
        ``max_refine``, ``stride``, ``trust_radius``, ``constraints``).
    """

    def __init__(self, problem: Problem, structure_id: str, levels: Sequence[float] | None = None,
                 n_levels: int = 100, rho_min: float | None = None, start=None,
                 progress: ProgressCallback | None = None, method: str = "auto", restarts: bool = True,
                 restart_window: float = 0.05, restart_every: int = 4, predict: bool = True,
                 early_stop: bool = True, rate_age: int = 8, kind: str | None = None,
                 baseline: pd.DataFrame | None = None, candidate_dense_factors: tuple = (), polish: bool = True,
                 boundary_starts: int = 2, extend: bool = True, **options) -> None:
        self.polish, self.boundary_starts, self.extend_levels = polish, int(boundary_starts), bool(extend)
        self.problem, self.structure_id = problem, structure_id
        self.levels_given, self.n_levels, self.rho_min, self.start = levels, n_levels, rho_min, start
        self.progress, self.kind, self.baseline = progress, kind, baseline
        self.restarts, self.restart_window, self.restart_every = restarts, restart_window, restart_every
        self.predict, self.early_stop, self.rate_age = predict, early_stop, rate_age
        self.candidate_dense_factors = tuple(candidate_dense_factors)
        self.solver = EpsilonSolver(problem, structure_id, method=method, **options)
        # the polish finishes what a slowly converging SCP descent leaves (:meth:`DescentMixin._slow`)
        self.solver.handover = self.polish

    # ------------------------------------------------------------ setup
    def _start(self):
        """(θ, ρ, coarse start grid or None) of the most robust design."""
        solver, sid = self.solver, self.structure_id
        if self.start is None:
            with outer_thread_count():
                theta, rho, coarse = most_robust_design(solver.ev, solver.bounds, n=_start_points(solver.n_p),
                                                        enough=self._start_enough())
            if not np.isfinite(rho):
                raise ValueError(f"structure {sid!r}: no stable design on the start grid")
            return theta, rho, coarse
        theta = _start_theta(solver.spec, self.start)
        r = solver.ev.evaluate(theta[None, :])
        if not r["stable"][0]:
            raise ValueError(f"structure {sid!r}: the start design is not stable")
        return theta, float(r["vector_margin"][0]), None

    def _start_enough(self) -> float:
        """ρ at which the start search may stop zooming: the highest level asked for, with three or more parameters.

        The zooms of the start grid (five more grids of 15³ designs: 5/6 of
        the search, 0.5 s of a 3-s free-α front) only raise ρ of the first
        anchor; a design of the first grid that already meets every level
        given anchors the first level as well (no level is then unreachable
        either way).  Default levels start at the most robust design's ρ,
        and two-parameter grids are cheap: they zoom as always (inf).
        """
        if self.levels_given is None or self.solver.n_p <= 2 or not len(self.levels_given):
            return np.inf
        return float(np.max(np.asarray(self.levels_given, dtype=float)))

    def setup(self) -> None:
        """Start design, baseline, restart candidates and the levels (ε decreasing)."""
        solver = self.solver
        theta_start, rho_start, coarse = self._start()
        levels, rho_min, low_end = self.levels_given, self.rho_min, None
        self.b_theta = self.b_rho = self.b_cost = None
        baseline = self.baseline
        if baseline is not None:
            b_ok = baseline["stable"].to_numpy(bool) & np.isfinite(baseline["transparency_cost"].to_numpy(float))
            self.b_theta = baseline.loc[b_ok, list(solver.spec.param_names)].to_numpy(float)
            self.b_rho = baseline.loc[b_ok, "vector_margin"].to_numpy(float)
            self.b_cost = baseline.loc[b_ok, "transparency_cost"].to_numpy(float)
            if levels is None and rho_min is None and self.b_rho.size:
                rho_min, low_end = float(self.b_rho.min()), "the smallest rho of the baseline front"
        if levels is None and rho_min is None:
            if coarse is None:
                with outer_thread_count():
                    _, _, coarse = most_robust_design(solver.ev, solver.bounds, n=_start_points(solver.n_p), zooms=0)
            ok = coarse["stable"]
            rho_min = float(coarse["vector_margin"][ok][np.argmin(coarse["transparency_cost"][ok])])
            low_end = (f"the lowest-C stable design of the {_grid_name(_start_points(solver.n_p), solver.n_p)} start "
                       "grid, an estimate of the grid front's low end")
        solver.init_constraint_grid(theta_start)
        self.c_theta = self.c_rho = self.c_cost = None  # the restart candidates, when made
        if self.restarts or (low_end is not None and baseline is None):
            rho_min, low_end = self._candidates(rho_min, low_end, coarse)
        if levels is None:
            if rho_min > rho_start:
                raise ValueError(f"rho_min = {rho_min:g} is above the largest rho of structure {self.structure_id!r}, "
                                 f"{rho_start:.6g} (its most robust design)")
            levels = np.linspace(rho_start, rho_min, self.n_levels)
        levels = np.sort(np.asarray(levels, dtype=float))[::-1]
        from ..fronts.selection import MARGIN_TOLERANCE

        # a level above the most robust design's ρ cannot be met from any anchor
        n_above = int(np.sum(levels > rho_start + MARGIN_TOLERANCE))
        self.above, self.levels = levels[:n_above], levels[n_above:]
        self.theta_start, self.rho_start, self.low_end, self.rho_min_used = theta_start, rho_start, low_end, rho_min
        self.anchor = theta_start
        # default levels down to an estimated low end: extended while the front goes on (:meth:`extend`)
        self.extend_low = self.extend_levels and self.levels_given is None and self.rho_min is None and baseline is None
        self.extended = 0
        self.lost: set[int] = set()  # candidates whose descent already lost at a higher level
        self.results: list[LevelResult] = []
        self.trace: list[tuple[float, np.ndarray]] = []  # (ε, θ) of the last consecutive verified levels
        self.pending: list[int] = []  # smooth levels whose restart was deferred
        self.rates: list[tuple[int, float]] = []  # (level, ΔC contraction per CCP step)
        self.d_first = 0.0  # first-step decrease of C at the previous level

    def _candidates(self, rho_min, low_end, coarse=None):
        """The restart candidates, evaluated once; (rho_min, low_end), lowered when they reach further.

        Two parameters: a 41 × 41 grid.  More: the start grid's points (15³,
        7⁴: as many as 41² within a factor of two; 41³ took 70 % of a free-α
        front and gave the same C within 2e-6 · max(1, |C|), msd and
        msd-free-alpha the same within 1e-9), taken from ``coarse`` (the
        start search's first grid, with its dense re-sampling) when given.
        """
        solver = self.solver
        n = _candidate_points(solver.n_p)
        cand = coarse if n == _start_points(solver.n_p) else None
        if cand is None:
            # an evaluator of its own (sharing the solver's caches), without the
            # dense re-sampling of undecided designs by default
            ev = copy.copy(solver.ev)
            ev.dense_factors = self.candidate_dense_factors
            with outer_thread_count():
                _, _, cand = most_robust_design(ev, solver.bounds, n=n, zooms=0)
        c_ok = cand["stable"]
        self.c_theta, self.c_rho, self.c_cost = cand["theta"][c_ok], cand["vector_margin"][c_ok], cand["transparency_cost"][c_ok]
        if low_end is not None and self.baseline is None and c_ok.any():
            # the denser candidate grid reaches further down the front's low-C end
            r_low = float(self.c_rho[np.argmin(self.c_cost)])
            if r_low < rho_min:
                rho_min, low_end = r_low, (f"the lowest-C stable design of the {_grid_name(n, solver.n_p)} candidate "
                                           "grid, an estimate of the grid front's low end")
        return rho_min, low_end

    # ------------------------------------------------------------ the loop
    @single_threaded
    def run(self) -> "EpsilonFrontResult":
        """Solve every level, ε decreasing; the :class:`EpsilonFrontResult`."""
        self.setup()
        i = 0
        while i < self.levels.size:
            self.next(i)
            if i == self.levels.size - 1:
                self.extend()
            if self.progress:
                self.progress(i + 1, self.levels.size)
            i += 1
        if self.polish:
            self.polish_levels()
        return self.result()

    def extend(self) -> None:
        """Append a default level below the last, with the same spacing, while the front goes on there.

        The default low end is an estimate (the start and candidate grids'
        lowest-C designs), often above the grid front's: rev_b's IOAC stopped
        at ρ = 0.877, its grid front reaches 0.864.  The front goes on while
        C still falls (by more than the CCP's stopping noise: at the front's
        low end, the lowest C of all, it stops) and the last level's descent
        converged (``optimal`` or ``refined``); at most ``n_levels`` levels are added,
        never at ε ≤ 0.  Only for default levels without a baseline.
        """
        res, lv = self.results, self.levels
        if not self.extend_low or len(res) < 2 or self.extended >= self.n_levels:
            return
        last, prev = res[-1], res[-2]
        e = 2.0 * float(lv[-1]) - float(lv[-2])
        # (a level that needed its path's best, not a converged descent, is where the front
        # gets hard, next to the stability boundary: the paper's IOAC spent 1.2 s polishing
        # three such levels below 0.036, as long as its other 100 levels took)
        # (ρ may be slack at a level where C still fell, held by a bound: cobot_resonance's
        # foac-0.5 at m_F = 40; at the front's true low end C stops falling)
        if not (last.status in (LevelStatus.OPTIMAL, LevelStatus.REFINED) and prev.success and e > 0.0
                and prev.transparency_cost - last.transparency_cost > STOP_NOISE * max(1.0, abs(prev.transparency_cost))):
            return
        self.levels = np.append(lv, e)
        self.extended += 1

    def polish_levels(self) -> None:
        """Polish every verified level, ε decreasing, also from the polished design above (:func:`polish_level`)."""
        above = None
        for k, res in enumerate(self.results):
            starts = () if above is None else (above,)
            polish_level(self.solver, res, starts=starts)
            if res.success and res.handed_over and res.certificate == "trust_region":
                self.results[k] = res = self._converge(res, starts)
            if res.success:
                above = res.theta

    def _converge(self, res: LevelResult, starts) -> LevelResult:
        """``res`` or, when cheaper, its level descended to ``tol`` from its design and polished again.

        For a level whose SCP descent handed over to the polish
        (:meth:`~.descent.DescentMixin._slow`) and whose design turned out to
        sit at a kink of ρ: there the sampled trust-region check can miss the
        thin cone of cheaper feasible designs (foac-free-alpha at ε = 0.58:
        residual 0 at a design 8.7e-5 · C above the converged descent's).
        """
        solver = self.solver
        handover, solver.handover = solver.handover, False
        try:
            alt = solver.solve_level(float(res.epsilon), res.theta)
        finally:
            solver.handover = handover
        alt = _keep_better(res, alt)
        if alt is not res:
            polish_level(solver, alt, starts=(*starts, res.theta))
        return alt

    def next(self, i: int) -> None:
        """Solve level ``i``: warm start, restart (now or deferred), baseline, carry-down; append its result."""
        solver, eps = self.solver, float(self.levels[i])
        predicted = False
        solver.set_level(eps)
        if self.predict:
            previous = self.anchor
            self.anchor = solver.predict(self.trace, eps, self.anchor)
            predicted = self.anchor is not previous
        # the contraction rate measured last, within ``rate_age`` levels, lets the
        # level stop after one CCP step; older ones expire, so that every few
        # levels a confirming step measures it again
        rates = self.rates
        r_hint = rates[-1][1] if rates and i - rates[-1][0] <= self.rate_age else None
        # (only from a predicted anchor: a step from elsewhere is long and the
        # neighbours' rate says nothing about it)
        hint = (r_hint, self.d_first) if self.early_stop and predicted and r_hint is not None and self.d_first > 0 else None
        res = warm = solver.solve_level(eps, self.anchor, rate_hint=hint)
        d = -np.diff(warm.cost_history)
        self.d_first = float(d[0]) if warm.status == LevelStatus.OPTIMAL and d.size else 0.0
        if warm.status == LevelStatus.OPTIMAL and d.size >= 2 and np.all(d[:-1] > 0):
            # (floored: a second step that changed nothing says "fast", not "exact")
            r = max(float(np.max(d[1:] / d[:-1])), 1e-4)
            if r < 0.1:
                rates.append((i, r))
        warm_iterations = warm.iterations
        smooth = warm.status == LevelStatus.OPTIMAL and warm_iterations <= 5
        if self.restarts and (not smooth or len(self.pending) + 1 >= self.restart_every or i == self.levels.size - 1):
            res = self.restart(eps, res)
            if res is not warm and res.success and (not warm.success or (
                    warm.transparency_cost - res.transparency_cost > STOP_NOISE * max(1.0, abs(warm.transparency_cost)))):
                # another branch won by more than the CCP's stopping noise (or
                # where the warm start failed): it may have been lower at the
                # deferred levels and at the levels above too
                for j in self.pending:
                    self.results[j] = self.restart(float(self.levels[j]), self.results[j])
                self.backtrack(i, res.theta)
            self.pending = []
        elif self.restarts:
            self.pending.append(i)
        if self.boundary_starts and self.b_theta is None:
            # (with a baseline, beat_baseline already keeps the level at or below it; the
            # report's fronts are then those before)
            off = self.off_boundary(eps, res)
            if off is not res and off.success and (not res.success or res.transparency_cost - off.transparency_cost
                                                   > STOP_NOISE * max(1.0, abs(res.transparency_cost))):
                # (another branch: it may be lower at the levels above too)
                self.backtrack(i, off.theta)
            res = off
        if self.b_theta is not None:
            res = self.beat_baseline(eps, res)
        res = self.carry_down(eps, res)
        self.results.append(res)
        if res.success:
            self.anchor = res.theta
        if (res is warm and res.status in (LevelStatus.OPTIMAL, LevelStatus.REFINED)
                and warm_iterations <= 5 * (1 + res.refinements)):
            # smooth part of the front: extrapolate the next anchor along it
            self.trace = (self.trace + [(eps, res.theta)])[-3:]
        else:
            self.trace = []

    def restart(self, eps: float, res: LevelResult) -> LevelResult:
        """The better of ``res`` and a descent from the best candidate with ρ ≥ ε."""
        c_rho, c_cost = self.c_rho, self.c_cost
        feas = np.flatnonzero(c_rho >= eps)
        if not feas.size:
            return res
        k2 = int(feas[np.argmin(c_cost[feas])])
        t2 = self.c_theta[k2]
        # a candidate whose descent already lost at a higher level leads
        # into the warm-started branch (or a worse one): not again
        near = (res.success and np.allclose(t2, res.theta, rtol=0.05, atol=0.0)) or k2 in self.lost
        # a candidate much worse than the warm-started result is not
        # near a competitive local minimum: skip it (saves half the time)
        close = c_cost[feas].min() <= res.transparency_cost + self.restart_window * max(1.0, abs(res.transparency_cost))
        if near or (res.success and not close):
            return res
        # C has several local minima along ρ = ε (the front switches
        # branches); also descend from the best candidate, keep the better;
        # abandoned early when it cannot beat the warm-started result
        kept = _keep_better(res, self.solver.solve_level(eps, t2, beat=res if res.success else None))
        if kept is res and res.success:
            self.lost.add(k2)
        return kept

    def off_boundary(self, eps: float, res: LevelResult) -> LevelResult:
        """The better of ``res`` and descents from designs with stability margin, when ``res`` rides a stability boundary.

        A level's design rides a stability boundary when its |1 + L| at a
        stability row (e.g. the contact scenario's) is below
        ``BOUNDARY_BAND`` times the rows' requirement min(``stability_margin``,
        ε), or when its ρ exceeds ε by more than ``RHO_SLACK`` (then neither
        ρ nor those rows hold it: the stability boundary of a corner that
        only the verification checks does).  Carried down, such a design
        cannot move along the boundary (the crossing frequency moves between
        samples), and the front's cheaper branch lies off it (gantry_frd
        foac-0.6 at ε = 0.390: the design carried from ε = 0.405, C = 6.386,
        against 5.518 from the most robust design; the grid front has 5.790).
        So the level is also descended from the most robust design and from
        the ``boundary_starts`` − 1 lowest-C candidates with ρ ≥ ε and that
        margin, with the stability rows' requirement as set and a quarter of
        it (it can cost C: cobot_resonance foac-0.5 at ε = 0.655, −3.120
        against −3.456 from the most robust design; every result is verified
        stable in every scenario all the same); each descent is abandoned as
        soon as it cannot beat ``res``.
        """
        grid = self.solver.grid
        if not res.success:
            return res
        need = min(grid.stability_margin, eps)
        rows = grid.has_stability_rows and grid.stability_rows_margin(res.theta) < BOUNDARY_BAND * need
        if not (rows or res.vector_margin - eps > RHO_SLACK):
            return res
        starts = [self.theta_start]
        feas = np.flatnonzero(self.c_rho >= eps) if self.c_rho is not None else np.empty(0, dtype=int)
        order = feas[np.argsort(self.c_cost[feas], kind="stable")] if feas.size else feas
        # (the cheapest first; at most 50 looked at: each is one |1 + L| on the robustness grid)
        for k in order[:50]:
            if len(starts) >= self.boundary_starts:
                break
            t = self.c_theta[k]
            if not any(np.allclose(t, u, rtol=0.05, atol=0.0) for u in (*starts, res.theta)) and (
                    grid.stability_rows_margin(t) >= need):
                starts.append(t)
        margin = grid.stability_margin
        try:
            for m in (margin, 0.25 * margin) if grid.has_stability_rows else (margin,):
                grid.stability_margin = m
                for t in starts:
                    res = _keep_better(res, self.solver.solve_level(eps, t, beat=res))
        finally:
            grid.stability_margin = margin
            grid.set_level(eps)
        return res

    def beat_baseline(self, eps: float, res: LevelResult) -> LevelResult:
        """The better of ``res`` and a descent from the baseline's best design with ρ ≥ ε, when that is cheaper.

        When neither reaches the baseline design's C (a descent from a design
        next to the stability boundary can fail), that design itself, verified
        by the evaluator, is the level's result (status ``path_best``: the
        start of the descent's path), so a level is never above its baseline.
        """
        feas = np.flatnonzero(self.b_rho >= eps)
        if not feas.size:
            return res
        k = int(feas[np.argmin(self.b_cost[feas])])
        if res.success and self.b_cost[k] >= res.transparency_cost:
            return res
        res = _keep_better(res, self.solver.solve_level(eps, self.b_theta[k]))
        if res.success and res.transparency_cost <= self.b_cost[k]:
            return res
        theta = np.asarray(self.b_theta[k], dtype=float)
        v = self.solver.ev.evaluate(theta[None, :])
        if not (v["stable"][0] and v["vector_margin"][0] >= eps - self.solver.rho_tol):
            return res
        return LevelResult(eps, theta.copy(), status=LevelStatus.PATH_BEST, iterations=res.iterations,
                           solve_time_s=res.solve_time_s, transparency_cost=float(v["transparency_cost"][0]),
                           vector_margin=float(v["vector_margin"][0]), stable=True)

    def carry_down(self, eps: float, res: LevelResult) -> LevelResult:
        """``res``, or the last verified level's design where that is cheaper (feasible here: ε falls).

        C at the front's optimum never rises as ε falls; a descent that ends
        in a worse local minimum than the level above (by more than
        ``STOP_NOISE`` · max(1, |C|)) is replaced by that level's design
        (status ``path_best``).
        """
        prev = next((r for r in reversed(self.results) if r.success), None)
        # (a rise within the CCP's stopping noise is no worse minimum; a failed
        # subproblem, infeasible or a solver error, stays a stated failure)
        if prev is None or (res.success and res.transparency_cost - prev.transparency_cost
                            <= STOP_NOISE * max(1.0, abs(prev.transparency_cost))):
            return res
        if not res.success and res.status not in (LevelStatus.UNSTABLE, LevelStatus.SHORT):
            return res
        return LevelResult(eps, prev.theta.copy(), status=LevelStatus.PATH_BEST, iterations=res.iterations,
                           solve_time_s=res.solve_time_s, transparency_cost=prev.transparency_cost,
                           vector_margin=prev.vector_margin, stable=True)

    def backtrack(self, i: int, theta) -> None:
        """Carry a branch that won at level ``i`` up to the levels above while it wins there.

        Its design is feasible only for ε ≤ ε_i: it is moved onto ρ ≥ ε_j
        on the constraint grid (:meth:`EpsilonSolver._restore`), verified,
        and the level is solved again from it; kept when it beats the
        level's result by more than the CCP's stopping noise.
        """
        solver = self.solver
        if not solver.structure.is_affine or solver.method != "ccp":
            return
        for j in range(i - 1, -1, -1):
            e, old = float(self.levels[j]), self.results[j]
            solver.set_level(e)
            start = None
            for target in (e * (1 + 1e-3), e * (1 + 1e-2)):
                back = solver._verified_restore(theta, target, steps=12, rho_min=e)
                if back is not None:
                    start = back[0]
                    break
            if start is None:
                return
            alt = solver.solve_level(e, start, beat=old if old.success else None)
            alt.iterations += old.iterations
            alt.solve_time_s += old.solve_time_s
            if not (alt.success and (not old.success or old.transparency_cost - alt.transparency_cost
                                > STOP_NOISE * max(1.0, abs(old.transparency_cost)))):
                old.iterations, old.solve_time_s = alt.iterations, alt.solve_time_s
                return
            self.results[j] = alt
            theta = alt.theta

    def result(self) -> EpsilonFrontResult:
        """The :class:`EpsilonFrontResult` of the levels solved (the unreachable ones first)."""
        solver = self.solver
        unreachable = [LevelResult(float(e), np.full(solver.n_p, np.nan), status=LevelStatus.UNREACHABLE)
                       for e in self.above]
        low_end = self.low_end
        if self.extended:
            n = f"{self.extended} level{'s' if self.extended > 1 else ''}"
            low_end = f"{low_end}; {n} added below it, the front's C still falling there, down to {float(self.levels[-1]):.4g}"
        return EpsilonFrontResult(solver.spec.id, tuple(solver.spec.param_names), unreachable + self.results,
                                  float(self.rho_start), low_end, self.rho_min_used, self.kind)


def epsilon_front(problem: Problem, structure_id: str, levels: Sequence[float] | None = None, **settings
                  ) -> EpsilonFrontResult:
    """ε-constraint Pareto front of one structure: ``EpsilonFront(problem, structure_id, levels, **settings).run()``.

    See :class:`EpsilonFront` for the settings.

    Returns
    -------
    EpsilonFrontResult
        ``.levels`` (one :class:`LevelResult` per level, ε decreasing),
        ``.to_frame()`` (the table), ``.plot()``.
    """
    return EpsilonFront(problem, structure_id, levels, **settings).run()


@single_threaded
def solve_level(problem: Problem, structure_id: str, epsilon: float, start=None, *, method: str = "auto",
                polish: bool = True, **options) -> LevelResult:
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
    polish : bool
        Polish the result to a local optimum on ρ = ε and state its
        ``certificate``, ``optimality_residual`` (see :class:`EpsilonFront`).
    **options
        Passed to :class:`EpsilonSolver` (``tol``, ``rho_tol``, ``backend``, ...).

    Returns
    -------
    LevelResult
    """
    solver = EpsilonSolver(problem, structure_id, method=method, **options)
    if start is None:
        theta0, _, _ = most_robust_design(solver.ev, solver.bounds)
    else:
        theta0 = _start_theta(solver.spec, start)
    res = solver.solve_level(epsilon, theta0)
    return polish_level(solver, res) if polish else res


def _keep_better(res: LevelResult, alt: LevelResult) -> LevelResult:
    """The cheaper verified one of ``res`` and ``alt`` (a second descent at the same level), with the work of both."""
    alt.iterations += res.iterations
    alt.solve_time_s += res.solve_time_s
    if alt.success and (not res.success or alt.transparency_cost < res.transparency_cost):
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
