"""The best fractional integration order α*(ρ) of FOAC at each robustness level.

The paper leaves the optimal order open.  Three independent answers:

* :func:`optimal_order` — for FOAC, Z_c = m_F s^α + b_F is affine in
  (m_F, b_F) for fixed α, so the exact ε-constraint front of every fixed α is
  cheap (CCP); sweeping α and taking, at each level ε, the α of lowest C gives
  α*(ε) on the sweep's α grid and the envelope front C*(ε) = min_α C_α(ε).
* :func:`free_alpha_front` — the ε-front of ``foac-free-alpha`` (α a design
  variable, Z_c not affine: SCP with the Jacobian), each level started from
  the sweep's best (α, m_F, b_F) and from the previous level's optimum, so
  that SCP polishes α continuously.
* :func:`grid_order` — no optimiser at all: every α of a fine list on a
  coarse (m_F, b_F) grid, and at each level the best stable grid design with
  ρ ≥ ε (the grid envelope), the check of the other two.

Every design reported is verified by :class:`~robust_phri.methods.metrics.DesignEvaluator`
(ρ, C and stability as ``evaluate`` computes them).  Numerical only: no I/O.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..metrics.names import LevelStatus
from ..problem import Problem, ProblemError, StructureSpec
from ...model.structures.foac import FOAC
from ...model.structures.foac_free_alpha import FOACFreeAlpha

__all__ = ["optimal_order", "free_alpha_front", "grid_order", "order_study", "OrderSweep", "GridOrder", "OrderStudy",
           "FREE_ID", "FREE_ALPHA_COLUMNS", "COMPARED_ALPHAS"]

#: Structure id of the free-α FOAC in the problems made here.
FREE_ID = "_free_alpha"

#: Columns of :func:`free_alpha_front`.
FREE_ALPHA_COLUMNS = ("epsilon", "alpha", "m_F", "b_F", "transparency_cost", "vector_margin", "stable", "status",
                      "iterations", "solve_time_s", "start", "alpha_sweep", "cost_sweep", "gain_over_sweep",
                      "cost_reference", "gain", "on_bound")

#: Level statuses of a converged optimum (the order study counts only these).
_OK = frozenset({LevelStatus.OPTIMAL, LevelStatus.REFINED})

#: Fixed orders whose fronts :func:`order_study` lists beside the envelope (IOAC and the paper's FOACs).
COMPARED_ALPHAS = (1.0, 0.7, 0.4, 0.05)


def _foac_spec(problem: Problem, base: str, caller: str) -> StructureSpec:
    spec = problem.structure(base)
    if spec.type != "foac":
        raise ProblemError(f"{caller}: {base!r} is not a FOAC structure (type {spec.type!r})")
    return spec


def _problem_with(problem: Problem, structures: Mapping[str, StructureSpec]) -> Problem:
    """The problem with only ``structures``; plant, scenarios and metric settings are the problem's own.

    Made with :func:`dataclasses.replace`, so a problem changed in Python (a
    measured plant, other robustness settings) keeps its changes.  The
    derived problem has no source dict (``raw``) and no simulation: both
    describe the problem's own structures, and re-parsing the source would
    drop those changes.
    """
    return dataclasses.replace(problem, structures=dict(structures), raw={}, simulation=None)


def _foac_at(spec: StructureSpec, alpha: float, sid: str) -> StructureSpec:
    """FOAC(``alpha``) with the (m_F, b_F) ranges and steps of ``spec`` (a FOAC structure)."""
    return StructureSpec(sid, FOAC(alpha=alpha), spec.parameters, "foac")


def _free_problem(problem: Problem, base: str, alpha_range: tuple[float, float]) -> Problem:
    """The problem with one ``foac-free-alpha`` structure :data:`FREE_ID`: the (m_F, b_F) ranges of ``base``."""
    spec = problem.structure(base)
    lo, hi = float(alpha_range[0]), float(alpha_range[1])
    default = {p.name: p for p in FOACFreeAlpha.parameters}["alpha"]
    # α step = the whole range: the grid is never scanned here, only bounded
    alpha = default.with_range(lower=lo, upper=hi, step=max(hi - lo, 1e-6))
    free = StructureSpec(FREE_ID, FOACFreeAlpha(), (*spec.parameters, alpha), "foac-free-alpha")
    return _problem_with(problem, {FREE_ID: free})


def _swept(alphas: Sequence[float], reference_alpha: float) -> np.ndarray:
    """The orders :func:`optimal_order` sweeps: ``alphas`` and the reference, sorted, without repeats [-]."""
    return np.unique(np.round(np.concatenate([np.asarray(alphas, dtype=float), [reference_alpha]]), 10))


@dataclass
class OrderSweep:
    """α*(ε) on an α sweep (:func:`optimal_order`).

    Attributes
    ----------
    table : DataFrame
        One row per level, ε increasing: ``epsilon``, ``alpha_opt`` (best
        swept α), ``alpha_opt_refined`` (parabola through the three best),
        ``cost_opt`` (C* [-]), ``m_F``, ``b_F`` of the best design,
        ``cost_reference`` (C of the reference α at that level) and ``gain``
        = cost_reference − C*.  NaN where no α reaches the level.
    alphas : ndarray
        The swept orders, sorted [-].
    cost : ndarray, shape (n_alphas, n_levels)
        C [-] of every α at every level (levels as the table's rows; NaN where the level failed).
    params : ndarray, shape (n_alphas, n_levels, 2)
        (m_F, b_F) of every front point.
    reference_alpha : float
        The order compared with [-].
    """

    table: pd.DataFrame
    alphas: np.ndarray
    cost: np.ndarray
    params: np.ndarray
    reference_alpha: float


@dataclass
class GridOrder:
    """The grid envelope (:func:`grid_order`).

    Attributes
    ----------
    table : DataFrame
        One row per level, ε increasing: ``epsilon``, ``alpha_opt`` (α of
        the best grid design), ``cost_opt`` (its C [-]), ``m_F``, ``b_F``,
        ``vector_margin`` (its ρ [-]); NaN where no grid design reaches the
        level.
    alphas : ndarray
        The orders, sorted [-].
    cost : ndarray, shape (n_alphas, n_levels)
        Best grid C of every α at every level [-].
    steps : (float, float)
        (Δm_F, Δb_F) of the grid, 0 for a fixed parameter.
    n : (int, int)
        (n_m, n_b).
    """

    table: pd.DataFrame
    alphas: np.ndarray
    cost: np.ndarray
    steps: tuple
    n: tuple


def optimal_order(
    problem: Problem,
    base: str,
    alphas: Sequence[float],
    levels: Sequence[float],
    reference_alpha: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> OrderSweep:
    """α*(ε) on an α sweep: the FOAC order of lowest transparency cost at each robustness level.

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
    OrderSweep
    """
    from ..epsilon import epsilon_front

    spec = _foac_spec(problem, base, "optimal_order")
    ref = float(spec.structure.settings["alpha"]) if reference_alpha is None else float(reference_alpha)
    alphas = _swept(alphas, ref)
    levels = np.sort(np.asarray(levels, dtype=float))
    swept = _problem_with(problem, {f"_alpha_{a:g}": _foac_at(spec, a, f"_alpha_{a:g}") for a in alphas})
    cost = np.full((alphas.size, levels.size), np.nan)
    params = np.full((alphas.size, levels.size, 2), np.nan)
    for i, a in enumerate(alphas):
        fr = epsilon_front(swept, f"_alpha_{a:g}", levels=list(levels)).to_frame()
        # epsilon_front returns the levels in decreasing order
        fr = fr.iloc[::-1].reset_index(drop=True)
        ok = fr["status"].isin(_OK).to_numpy() & fr["stable"].to_numpy(dtype=bool)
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
    return OrderSweep(out, alphas, cost, params, ref)


def free_alpha_front(
    problem: Problem,
    base: str,
    sweep: OrderSweep,
    *,
    alpha_range: tuple[float, float] | None = None,
    progress: Callable[[int, int], None] | None = None,
    **options,
) -> pd.DataFrame:
    """α*(ε) from the ε-front of FOAC with α a design variable (``foac-free-alpha``, SCP).

    Each level (the levels of ``sweep``, solved in decreasing order) is
    solved from two anchors, the sweep's best design (α_opt, m_F, b_F) at
    that level and the previous level's optimum (feasible for every lower
    level); the better verified result is kept.  So the SCP only has to move
    α (and m_F, b_F with it) continuously between the sweep's orders.

    Parameters
    ----------
    problem : Problem
    base : str
        The FOAC structure whose (m_F, b_F) ranges are used (as for ``sweep``).
    sweep : OrderSweep
        :func:`optimal_order` of the same problem and base.
    alpha_range : (float, float), optional
        Bounds of α [-]; default the sweep's lowest and highest α.
    progress : callable, optional
        ``progress(done, total)`` as the levels are solved.
    **options
        Passed to :class:`~robust_phri.methods.epsilon.EpsilonSolver` (``tol``,
        ``trust_radius``, ...).

    Returns
    -------
    DataFrame
        One row per level, ε increasing, columns :data:`FREE_ALPHA_COLUMNS`:
        ``epsilon`` (ε [-]), ``alpha`` (α* [-]), ``m_F`` [kg s^(α−1)],
        ``b_F`` [N s/m], ``transparency_cost`` (verified C [-]),
        ``vector_margin`` (verified ρ [-]), ``stable``, ``status`` (see
        :class:`~robust_phri.methods.epsilon.LevelResult`), ``iterations`` (convex
        subproblems of both descents), ``solve_time_s`` (time in the solver
        [s]), ``start`` (anchor of the kept result: ``"sweep"`` or
        ``"previous"``), ``alpha_sweep``, ``cost_sweep`` (the sweep's best α
        and C* [-]), ``gain_over_sweep`` = cost_sweep − C, ``cost_reference``
        (C of the sweep's reference α [-]), ``gain`` = cost_reference − C,
        ``on_bound`` (names of the parameters on a range bound, ``"m_F=upper"``
        style, ``""`` if none; a fixed parameter, lower == upper, never).
    """
    from ..epsilon import EpsilonSolver
    from ..epsilon.threads import one_thread

    _foac_spec(problem, base, "free_alpha_front")
    alphas = np.asarray(sweep.alphas, dtype=float)
    if alpha_range is None:
        alpha_range = (float(alphas.min()), float(alphas.max()))
    free = _free_problem(problem, base, alpha_range)
    table = sweep.table.sort_values("epsilon", ascending=False).reset_index(drop=True)
    rows = []
    with one_thread():
        solver = EpsilonSolver(free, FREE_ID, method="scp", **options)
        bounds = solver.bounds
        previous = None
        for i, (_, lvl) in enumerate(table.iterrows()):
            if progress:  # before the level: a level can end in ``continue``
                progress(i, len(table))
            eps = float(lvl["epsilon"])
            anchors = []
            if np.isfinite(lvl["cost_opt"]):
                anchors.append(("sweep", np.clip([lvl["m_F"], lvl["b_F"], lvl["alpha_opt"]], bounds[:, 0], bounds[:, 1])))
            if previous is not None:
                anchors.append(("previous", previous))
            best, start, iters, t = None, "", 0, 0.0
            for name, theta0 in anchors:
                res = solver.solve_level(eps, theta0)
                iters, t = iters + res.iterations, t + res.solve_time_s
                if res.status in _OK and (best is None or res.transparency_cost < best.transparency_cost):
                    best, start = res, name
            if best is None:
                rows.append({"epsilon": eps, "status": res.label if anchors else "no_start",
                             "iterations": iters, "solve_time_s": t, "stable": False, "start": "", "on_bound": ""})
                continue
            previous = best.theta
            # within 1e-6 of the range: the SCP's steps end there up to solver round-off;
            # a fixed parameter (lower == upper) is not range-limited
            tol = 1e-6 * (bounds[:, 1] - bounds[:, 0])
            on = [f"{n}={'lower' if v <= lo + t else 'upper'}" for n, v, (lo, hi), t in
                  zip(("m_F", "b_F", "alpha"), best.theta, bounds, tol) if lo < hi and (v <= lo + t or v >= hi - t)]
            rows.append({"epsilon": eps, "alpha": best.theta[2], "m_F": best.theta[0], "b_F": best.theta[1],
                         "transparency_cost": best.transparency_cost, "vector_margin": best.vector_margin,
                         "stable": best.stable, "status": best.label, "iterations": iters, "solve_time_s": t,
                         "start": start, "on_bound": ", ".join(on)})
    if progress:
        progress(len(table), len(table))
    out = pd.DataFrame(rows).reindex(columns=FREE_ALPHA_COLUMNS)
    out["alpha_sweep"] = table["alpha_opt"].to_numpy()
    out["cost_sweep"] = table["cost_opt"].to_numpy()
    out["cost_reference"] = table["cost_reference"].to_numpy()
    out["gain_over_sweep"] = out["cost_sweep"] - out["transparency_cost"]
    out["gain"] = out["cost_reference"] - out["transparency_cost"]
    out["stable"] = out["stable"].astype(bool)
    return out.iloc[::-1].reset_index(drop=True)


def grid_order(
    problem: Problem,
    base: str,
    alphas: Sequence[float],
    levels: Sequence[float],
    n_m: int = 100,
    n_b: int = 101,
) -> GridOrder:
    """The grid envelope: at each level the best stable grid design with ρ ≥ ε over all α of a list.

    For every α the (m_F, b_F) grid ``linspace(lower, upper, n)`` of the
    base's ranges (bounds included: the optima sit there) is evaluated by
    the ``foac-free-alpha`` evaluator (compiled kernel per α, see
    :meth:`~robust_phri.methods.metrics.DesignEvaluator._evaluate_sections`).

    Parameters
    ----------
    problem : Problem
    base : str
        FOAC structure whose (m_F, b_F) ranges are used.
    alphas : sequence of float
        Orders, 0 < α < 2 [-].
    levels : sequence of float
        Robustness levels ε [-].
    n_m, n_b : int
        Grid points of m_F and b_F, at least 2; a parameter fixed by its
        range (lower == upper) has one.

    Returns
    -------
    GridOrder
    """
    spec = _foac_spec(problem, base, "grid_order")
    bounds = spec.bounds()
    for name, n, (lo, hi) in zip(("n_m", "n_b"), (n_m, n_b), bounds):
        if n < 2 and lo != hi:
            raise ValueError(f"grid_order: {name} must be at least 2 for the range [{lo:g}, {hi:g}], got {n}")
    # a fixed parameter (lower == upper) has one grid value, whatever n asks for
    n_m, n_b = (1 if lo == hi else n for n, (lo, hi) in zip((n_m, n_b), bounds))
    (m_lo, m_hi), (b_lo, b_hi) = bounds
    alphas = np.unique(np.asarray(alphas, dtype=float))
    levels = np.sort(np.asarray(levels, dtype=float))
    m, b = np.linspace(m_lo, m_hi, n_m), np.linspace(b_lo, b_hi, n_b)
    mm, bb = (x.ravel() for x in np.meshgrid(m, b, indexing="ij"))
    n = mm.size
    theta = np.column_stack([np.tile(mm, alphas.size), np.tile(bb, alphas.size), np.repeat(alphas, n)])
    ev = _free_problem(problem, base, (float(alphas.min()), float(alphas.max()))).evaluator(FREE_ID)
    r = ev.evaluate(theta)
    rho = np.where(r["stable"], r["vector_margin"], -np.inf).reshape(alphas.size, n)
    c = r["transparency_cost"].reshape(alphas.size, n)
    # (α, level, design): C where the design reaches the level
    masked = np.where(rho[:, None, :] >= levels[None, :, None], c[:, None, :], np.inf)
    k = np.argmin(masked, axis=2)
    best_c = np.take_along_axis(masked, k[:, :, None], axis=2)[:, :, 0]
    i = np.argmin(best_c, axis=0)
    cols = np.arange(levels.size)
    reached = np.isfinite(best_c[i, cols])
    kk = k[i, cols]

    def pick(x):
        return np.where(reached, x, np.nan)

    out = pd.DataFrame({
        "epsilon": levels,
        "alpha_opt": pick(alphas[i]),
        "cost_opt": pick(best_c[i, cols]),
        "m_F": pick(mm[kk]),
        "b_F": pick(bb[kk]),
        "vector_margin": pick(rho[i, kk]),
    })
    return GridOrder(out, alphas, np.where(np.isfinite(best_c), best_c, np.nan),
                     tuple(float(x[1] - x[0]) if x.size > 1 else 0.0 for x in (m, b)), (n_m, n_b))


@dataclass
class OrderStudy:
    """The three answers of :func:`order_study` and their comparison.

    Attributes
    ----------
    sweep : OrderSweep
        :func:`optimal_order` (fixed-α ε-fronts, CCP).
    free : DataFrame
        :func:`free_alpha_front` (α a design variable, SCP).
    grid : GridOrder
        :func:`grid_order` (grid envelope over a finer α list).
    fronts : DataFrame
        One row per level, ε increasing: ``epsilon``, ``cost_alpha_<α>`` (C
        [-] of the fixed-α fronts of ``compared_alphas`` that were
        swept), ``cost_envelope``, ``alpha_envelope`` (the sweep's C*, α*),
        ``cost_free``, ``alpha_free`` (free-α front), ``cost_grid``,
        ``alpha_grid`` (grid envelope).
    summary : dict
        Headline numbers (floats; ε [-], α [-], C [-]): ``reference_alpha``;
        at the level nearest ``at``: ``at_epsilon``, ``at_alpha``,
        ``at_cost``, ``at_cost_reference``, ``at_gain``, ``at_m_F``,
        ``at_b_F``, ``at_on_bound`` (str); over the solved levels:
        ``alpha_min``, ``alpha_max``, ``gain_min``, ``gain_max``,
        ``gain_mean``, ``gain_over_sweep_max`` (largest cost_sweep − C of the
        free-α front), ``grid_minus_sweep_min``, ``grid_minus_sweep_max``
        (grid C − ε-sweep C at the α both have, every level),
        ``free_minus_grid_max`` (largest C_free − C_grid envelope),
        ``alpha_grid_minus_free_max`` (largest |α_grid − α_free|),
        ``grid_alpha_step`` (smallest step of the grid's α list),
        ``n_levels``, ``n_failed`` (free-α levels not solved).
    """

    sweep: OrderSweep
    free: pd.DataFrame
    grid: GridOrder
    fronts: pd.DataFrame
    summary: dict


def order_study(
    problem: Problem,
    base: str,
    alphas: Sequence[float],
    levels: Sequence[float],
    grid_alphas: Sequence[float],
    *,
    at: float = 0.55,
    n_m: int = 100,
    n_b: int = 101,
    compared_alphas: Sequence[float] = COMPARED_ALPHAS,
    progress: Callable[[int, int], None] | None = None,
) -> OrderStudy:
    """Which FOAC order is optimal, by three methods, and how much it gains over the base's α.

    Parameters
    ----------
    problem : Problem
    base : str
        FOAC structure: its α is the reference, its (m_F, b_F) ranges are used.
    alphas : sequence of float
        Orders of the fixed-α ε-sweep [-].
    levels : sequence of float
        Robustness levels ε [-].
    grid_alphas : sequence of float
        Orders of the grid check [-].
    at : float
        Level of the headline numbers [-] (nearest level taken).
    n_m, n_b : int
        Grid points of m_F and b_F of the grid check.
    compared_alphas : sequence of float
        Orders listed as ``cost_alpha_<α>`` columns of ``fronts`` (those swept).
    progress : callable, optional
        ``progress(done, total)`` over the three parts: one step per swept α,
        one per free-α level, one for the grid check.

    Returns
    -------
    OrderStudy
    """
    # one total for the three parts, each reporting inside its own share of it
    n_sweep = _swept(alphas, float(_foac_spec(problem, base, "order_study").structure.settings["alpha"])).size
    total = n_sweep + len(levels) + 1

    def share(offset: int):
        return None if progress is None else (lambda done, _total: progress(offset + done, total))

    if progress:
        progress(0, total)
    sweep = optimal_order(problem, base, alphas, levels, progress=share(0))
    free = free_alpha_front(problem, base, sweep, progress=share(n_sweep))
    grid = grid_order(problem, base, grid_alphas, levels, n_m=n_m, n_b=n_b)
    if progress:
        progress(total, total)
    sa, ga = sweep.alphas, grid.alphas
    fronts = pd.DataFrame({"epsilon": sweep.table["epsilon"]})
    for a in compared_alphas:
        i = np.flatnonzero(np.isclose(sa, a))
        if i.size:
            fronts[f"cost_alpha_{a:g}"] = sweep.cost[i[0]]
    fronts["cost_envelope"] = sweep.table["cost_opt"]
    fronts["alpha_envelope"] = sweep.table["alpha_opt"]
    fronts["cost_free"] = free["transparency_cost"].to_numpy()
    fronts["alpha_free"] = free["alpha"].to_numpy()
    fronts["cost_grid"] = grid.table["cost_opt"].to_numpy()
    fronts["alpha_grid"] = grid.table["alpha_opt"].to_numpy()

    # grid vs ε-sweep at the orders both have: the ε-front is the exact optimum of
    # its α, so the grid's best can only be worse, by about its step's worth of C
    both = [(i, int(np.flatnonzero(np.isclose(ga, a))[0])) for i, a in enumerate(sa) if np.isclose(ga, a).any()]
    diff = np.array([grid.cost[j] - sweep.cost[i] for i, j in both]).reshape(-1, len(sweep.table))
    ok = free["status"].isin(_OK).to_numpy()
    k = int(np.argmin(np.abs(free["epsilon"].to_numpy() - at)))
    row = free.iloc[k]
    f = free[ok]
    summary = {
        "reference_alpha": float(sweep.reference_alpha),
        "at_epsilon": float(row["epsilon"]),
        "at_alpha": float(row["alpha"]),
        "at_cost": float(row["transparency_cost"]),
        "at_cost_reference": float(row["cost_reference"]),
        "at_gain": float(row["gain"]),
        "at_m_F": float(row["m_F"]),
        "at_b_F": float(row["b_F"]),
        "at_on_bound": str(row["on_bound"]),
        "alpha_min": float(f["alpha"].min()),
        "alpha_max": float(f["alpha"].max()),
        "gain_min": float(f["gain"].min()),
        "gain_max": float(f["gain"].max()),
        "gain_mean": float(f["gain"].mean()),
        "gain_over_sweep_max": float(f["gain_over_sweep"].max()),
        "grid_minus_sweep_min": float(np.nanmin(diff)) if diff.size else float("nan"),
        "grid_minus_sweep_max": float(np.nanmax(diff)) if diff.size else float("nan"),
        "free_minus_grid_max": float(np.nanmax(fronts["cost_free"] - fronts["cost_grid"])),
        "alpha_grid_minus_free_max": float(np.nanmax(np.abs(fronts["alpha_grid"] - fronts["alpha_free"]))),
        "grid_alpha_step": float(np.min(np.diff(ga))) if ga.size > 1 else float("nan"),
        "n_levels": int(len(free)),
        "n_failed": int((~ok).sum()),
    }
    return OrderStudy(sweep, free, grid, fronts, summary)

