"""Design selection on Pareto fronts and comparison of fronts (numerical core, no I/O).

Selection (the paper's Sec. III-F): constraints are applied *after* the
front is computed, in this fixed order, to every structure alike:

1. ``stable``               rows whose ``stable_<scenario>`` columns (one per
                            stability scenario, :func:`add_stability`), then
                            ``stable`` column, are False are dropped (if present);
2. ``C <= cost_max``        transparency cost upper bound [-];
3. ``rho >= rho_min``       vector-margin lower bound [-], met within
                            :data:`MARGIN_TOLERANCE` (the ε-front's allowed
                            shortfall, so a level's row never fails a selection
                            at the same level);
4. ``omega_c >= cutoff_min_hz`` at the environment stiffness k_e [Hz]; a design
                            whose T_disp loop is unstable at k_e has no ω_c
                            (NaN, ``cutoff_stable`` False, :func:`add_cutoff`)
                            and is infeasible, named as such.

The first constraint that leaves no row is reported (``Selection.emptied_by``).
Among the remaining rows the rule is explicit: maximise ``vector_margin``
(ties → lower C) or minimise ``transparency_cost`` (ties → higher ρ); a
remaining tie goes to the first row.

Comparison of fronts: each front's *lower envelope* C_f(ρ) — the least C
with margin at least ρ — is evaluated on a fine common ρ grid
(:func:`envelope`), sign changes of the difference of two envelopes are
located by linear interpolation (:func:`dominance_intervals`), and
:func:`best_intervals` names the best structure per ρ range.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pandas as pd

from ..metrics.names import STABLE, STABLE_PREFIX, TRANSPARENCY_COST, VECTOR_MARGIN, stable_column

from .pareto import hypervolume, nondominated_mask

__all__ = [
    "CONSTRAINT_ORDER",
    "MARGIN_TOLERANCE",
    "add_stability",
    "Selection",
    "add_cutoff",
    "select_design",
    "weight_of_design",
    "envelope",
    "dominance_intervals",
    "best_intervals",
    "largest_gap",
    "hypervolumes",
    "verdicts",
]

#: Order in which :func:`select_design` applies the constraints.
CONSTRAINT_ORDER = (STABLE, "cost_max", "rho_min", "cutoff_min_hz")


#: Tolerance on ρ shared by ``front`` and ``select`` [-]: an ε level is met when
#: the verified ρ ≥ ε − MARGIN_TOLERANCE (the ε-solver's default ``rho_tol``),
#: and ``select --rho-min r`` keeps the rows with ρ ≥ r − MARGIN_TOLERANCE.
MARGIN_TOLERANCE = 1e-6


def add_stability(front: pd.DataFrame, problem, structure: str) -> pd.DataFrame:
    """A copy of ``front`` with one ``stable_<scenario>`` column per stability scenario of ``problem``.

    Columns already present are kept; rows with NaN parameters get False.
    """
    spec = problem.structure(structure)
    out = front.copy()
    names = [n for n in problem.stability_scenarios if stable_column(n) not in out]
    if not names:
        return out
    theta = out[list(spec.param_names)].to_numpy(dtype=float)
    ok = np.all(np.isfinite(theta), axis=1)
    cols = {n: np.zeros(len(out), dtype=bool) for n in names}
    if ok.any():
        r = problem.evaluator(structure).evaluate(theta[ok])
        for n in names:
            # the evaluator's own per-scenario verdict (I1), else one evaluator per scenario
            key = stable_column(n)
            cols[n][ok] = r[key] if key in r else problem.evaluator(structure, (n,)).evaluate(theta[ok])[STABLE]
    for n in names:
        out[stable_column(n)] = cols[n]
    return out


def add_cutoff(front: pd.DataFrame, problem, structure: str, stiffness: float, column: str = "cutoff_hz") -> pd.DataFrame:
    """A copy of ``front`` with the cut-off ω_c of each design at ``stiffness`` [Hz].

    Parameters
    ----------
    front : DataFrame
        Must hold the structure's parameter columns; rows with NaN
        parameters (failed ε levels) get NaN.
    problem : Problem
    structure : str
        Structure id whose parameters the rows are.
    stiffness : float
        Environment stiffness k_e [N/m].
    column : str
        Name of the new column.
    """
    spec = problem.structure(structure)
    out = front.copy()
    theta = out[list(spec.param_names)].to_numpy(dtype=float)
    ok = np.all(np.isfinite(theta), axis=1)
    wc = np.full(len(out), np.nan)
    closed = np.zeros(len(out), dtype=bool)
    if ok.any():
        ev = problem.evaluator(structure)
        closed[ok] = _stable_at_stiffness(ev, theta[ok], float(stiffness))
        wc[ok] = np.where(closed[ok], ev.cutoff_hz(theta[ok], float(stiffness)), np.nan)
    out[column] = wc
    # the T_disp loop's verdict at k_e: ω_c of an unstable loop means nothing
    out[_stable_column(column)] = closed
    return out


def _stable_column(cutoff_column: str) -> str:
    """Name of the T_disp stability column beside a cut-off column (``cutoff_hz`` → ``cutoff_stable``)."""
    return cutoff_column.replace("_hz", "") + "_stable" if cutoff_column.endswith("_hz") else cutoff_column + "_stable"


def _stable_at_stiffness(ev, theta: np.ndarray, k_e: float) -> np.ndarray:
    """Closed-loop stable with Z_eq = k_e/s (the T_disp loop), per design."""
    return np.asarray(ev.stable_at(theta, np.array([[0.0, 0.0, k_e]])), dtype=bool)


@dataclass
class Selection:
    """Outcome of :func:`select_design`.

    Attributes
    ----------
    design : Series or None
        The selected row (None when nothing is feasible).
    feasible : DataFrame
        Rows satisfying every constraint.
    remaining : list of (str, int)
        Rows left after each applied constraint, in :data:`CONSTRAINT_ORDER`.
    emptied_by : str or None
        The first constraint (text, e.g. ``"rho >= 0.55"``) that left no row.
    rule : str
        The rule in words.
    """

    design: pd.Series | None
    feasible: pd.DataFrame
    remaining: list = field(default_factory=list)
    emptied_by: str | None = None
    rule: str = ""

    @property
    def ok(self) -> bool:
        return self.design is not None

    def message(self) -> str:
        """One line: the selected design or why there is none."""
        if self.ok:
            return f"{self.rule}: selected C = {self.design[TRANSPARENCY_COST]:.4g}, rho = {self.design[VECTOR_MARGIN]:.4g}"
        steps = ", ".join(f"{c}: {n}" for c, n in self.remaining)
        if self.emptied_by and self.emptied_by.startswith("closed loop stable"):
            # ω_c is defined only for a stable T_disp loop: say so, not "cutoff_hz"
            why = self.emptied_by.replace("closed loop stable", "closed loop unstable", 1)
            return f"no feasible design: {why} for every remaining design, no omega_c (rows after each constraint: {steps})"
        return f"no feasible design: constraint '{self.emptied_by}' left no design (rows after each constraint: {steps})"


def select_design(
    front: pd.DataFrame,
    *,
    cost_max: float | None = None,
    rho_min: float | None = None,
    cutoff_min_hz: float | None = None,
    cutoff_column: str = "cutoff_hz",
    objective: str = "maximize_margin",
    stiffness: float | None = None,
) -> Selection:
    """Apply constraints after the fact and pick one design of a front.

    Parameters
    ----------
    front : DataFrame
        Columns ``transparency_cost``, ``vector_margin`` (and ``stable``,
        ``cutoff_column`` when a cut-off bound is given; see :func:`add_cutoff`).
    cost_max : float, optional
        Upper bound on C [-].
    rho_min : float, optional
        Lower bound on ρ [-].
    cutoff_min_hz : float, optional
        Lower bound on ω_c [Hz] (the column must be computed at the wanted k_e).
    objective : {"maximize_margin", "minimize_cost"}
        Maximise ρ (ties → lower C) or minimise C (ties → higher ρ).
    stiffness : float, optional
        k_e of the cut-off column [N/m], named in the reason when the T_disp
        loop is unstable there.

    Returns
    -------
    Selection

    Raises
    ------
    ValueError
        Unknown objective, or a cut-off bound without the cut-off column.
    """
    if objective not in ("maximize_margin", "minimize_cost"):
        raise ValueError(f"objective must be 'maximize_margin' or 'minimize_cost', got {objective!r}")
    if cutoff_min_hz is not None and cutoff_column not in front:
        raise ValueError(f"a cut-off bound needs the column {cutoff_column!r} (compute it with add_cutoff)")
    rows = front[np.isfinite(front[TRANSPARENCY_COST].to_numpy(float)) & np.isfinite(front[VECTOR_MARGIN].to_numpy(float))]
    remaining: list = []
    emptied = None
    # each scenario's verdict first (it names the scenario that empties the front), then the overall one
    names = [c for c in rows.columns if str(c).startswith(STABLE_PREFIX)] + ([STABLE] if STABLE in rows else [])
    for name in names:
        rows = rows[_bool_column(rows, name)]
        remaining.append((name, len(rows)))
        if rows.empty and emptied is None:
            emptied = name
    stable_col = _stable_column(cutoff_column)
    checks = [
        (cost_max, lambda r: r[TRANSPARENCY_COST].to_numpy(float) <= cost_max, f"C <= {cost_max:g}" if cost_max is not None else ""),
        (rho_min, lambda r: r[VECTOR_MARGIN].to_numpy(float) >= rho_min - MARGIN_TOLERANCE,
         f"rho >= {rho_min:g}" if rho_min is not None else ""),
    ]
    if cutoff_min_hz is not None and stable_col in rows:
        k_text = f" at k_e = {stiffness:g} N/m" if stiffness is not None else ""
        checks.append((cutoff_min_hz, lambda r: _bool_column(r, stable_col), f"closed loop stable{k_text}"))
    checks.append((cutoff_min_hz, lambda r: r[cutoff_column].to_numpy(float) >= cutoff_min_hz,
                   f"cutoff_hz >= {cutoff_min_hz:g}" if cutoff_min_hz is not None else ""))
    for bound, test, text in checks:
        if bound is None:
            continue
        if not rows.empty:
            rows = rows[test(rows)]
        remaining.append((text, len(rows)))
        if rows.empty and emptied is None:
            emptied = text
    if objective == "maximize_margin":
        rule = "maximise rho (ties: lower C)"
        order = rows.sort_values([VECTOR_MARGIN, TRANSPARENCY_COST], ascending=[False, True], kind="stable")
    else:
        rule = "minimise C (ties: higher rho)"
        order = rows.sort_values([TRANSPARENCY_COST, VECTOR_MARGIN], ascending=[True, False], kind="stable")
    cons = [t for b, _, t in checks if b is not None and not t.startswith("closed loop")]
    rule = (" and ".join(cons) + ", " if cons else "") + rule
    design = order.iloc[0] if len(order) else None
    if design is None and emptied is None:  # the front itself was empty
        emptied = "front is empty"
    return Selection(design, rows, remaining, emptied, rule)


def _bool_column(rows: pd.DataFrame, name: str) -> np.ndarray:
    """Column ``name`` as bool; a column that is not boolean is a ValueError naming it and its first bad value."""
    col = rows[name]
    if col.dtype == bool:
        return col.to_numpy()
    text = col.astype(str).str.strip().str.lower()
    good = text.isin(["true", "false", "1", "0", "1.0", "0.0"])
    if not good.all():
        raise ValueError(f"column {name!r}: not a boolean: {col[~good].iloc[0]!r}")
    return text.isin(["true", "1", "1.0"]).to_numpy()


def weight_of_design(weighted_sum: pd.DataFrame, cost: float, margin: float, rtol: float = 1e-9) -> dict:
    """The weights w at which the weighted-sum scan picks a design.

    When the scan picks a design with this (C, ρ) (relative ``rtol``), the
    answer is the range [w_min, w_max] of those weights on the scan's w
    grid (``exact=True``).  Otherwise (a design in a non-convex part of the
    front, or off the grid) it is the weight range of the scan row nearest
    in normalised objectives (C/C_max, ρ/ρ_max, the scan's own
    normalisation), with ``exact=False``.

    Parameters
    ----------
    weighted_sum : DataFrame
        :func:`robust_phri.methods.fronts.pareto.weighted_sum_front` output.
    cost, margin : float
        C [-] and ρ [-] of the design.

    Returns
    -------
    dict
        ``w_min``, ``w_max``, ``exact`` (bool), ``distance`` (normalised
        distance to the matched scan row [-]).
    """
    ws = weighted_sum
    c = ws[TRANSPARENCY_COST].to_numpy(float)
    r = ws[VECTOR_MARGIN].to_numpy(float)
    c_max = float(np.nanmedian(c / ws["cost_normalised"].to_numpy(float)))
    r_max = float(np.nanmedian(r / ws["margin_normalised"].to_numpy(float)))
    same = np.isclose(c, cost, rtol=rtol, atol=0) & np.isclose(r, margin, rtol=rtol, atol=0)
    d = np.hypot((c - cost) / c_max, (r - margin) / r_max)
    if same.any():
        pick, exact = same, True
    else:
        j = int(np.argmin(d))
        pick, exact = np.isclose(c, c[j], rtol=rtol, atol=0) & np.isclose(r, r[j], rtol=rtol, atol=0), False
    w = ws["w"].to_numpy(float)[pick]
    return {"w_min": float(w.min()), "w_max": float(w.max()), "exact": exact, "distance": float(d[pick].min())}


def envelope(front: pd.DataFrame, rho) -> np.ndarray:
    """Lower envelope of a front: least C with margin ≥ ρ, piecewise linear between its points.

    The non-dominated points, sorted by ρ, are joined by straight lines (a
    front's C grows with ρ); outside [ρ_min, ρ_max] of the front the
    envelope is NaN below ρ_min (the front says nothing there) and NaN above
    ρ_max (unreachable).

    Parameters
    ----------
    front : DataFrame
        Columns ``transparency_cost`` and ``vector_margin`` [-].
    rho : array_like
        Margins [-].
    """
    c = front[TRANSPARENCY_COST].to_numpy(float)
    r = front[VECTOR_MARGIN].to_numpy(float)
    keep = nondominated_mask(c, r)
    c, r = c[keep], r[keep]
    o = np.argsort(r)
    c, r = c[o], r[o]
    rho = np.asarray(rho, dtype=float)
    if r.size == 0:
        return np.full(rho.shape, np.nan)
    if r.size == 1:
        return np.where(rho == r[0], c[0], np.nan)
    out = np.interp(rho, r, c)
    return np.where((rho >= r[0]) & (rho <= r[-1]), out, np.nan)


def _common_grid(fronts, n: int) -> np.ndarray:
    lo = max(float(np.nanmin(f[VECTOR_MARGIN])) for f in fronts)
    hi = min(float(np.nanmax(f[VECTOR_MARGIN])) for f in fronts)
    if not hi > lo:
        return np.array([], dtype=float)
    return np.linspace(lo, hi, n)


def dominance_intervals(front_a: pd.DataFrame, front_b: pd.DataFrame, n: int = 4001,
                        names: tuple[str, str] = ("a", "b")) -> pd.DataFrame:
    """ρ ranges where one front's lower envelope is below the other's.

    Both envelopes are evaluated on ``n`` points spanning the ρ range the two
    fronts share; where the difference C_a − C_b changes sign between grid
    points the crossing is located by linear interpolation.

    Returns
    -------
    DataFrame
        One row per interval: ``rho_from``, ``rho_to`` [-], ``better``
        (name of the front with lower C, or ``"tie"``), ``max_gap`` (the
        largest |C_a − C_b| in the interval [-]) and ``rho_at_max_gap``.
    """
    cols = ["rho_from", "rho_to", "better", "max_gap", "rho_at_max_gap"]
    rho = _common_grid([front_a, front_b], n)
    if rho.size == 0:
        return pd.DataFrame(columns=cols)
    d = envelope(front_a, rho) - envelope(front_b, rho)
    sign = np.sign(np.round(d, 12))
    rows = []
    start_rho, start_i = rho[0], 0
    for i in range(1, rho.size + 1):
        if i < rho.size and sign[i] == sign[start_i]:
            continue
        # interval [start, crossing between i-1 and i]
        if i < rho.size:
            d0, d1 = d[i - 1], d[i]
            t = d0 / (d0 - d1) if d0 != d1 else 0.0
            end = rho[i - 1] + np.clip(t, 0.0, 1.0) * (rho[i] - rho[i - 1])
        else:
            end = rho[-1]
        seg = slice(start_i, i)
        k = start_i + int(np.argmax(np.abs(d[seg])))
        s = sign[start_i]
        better = names[0] if s < 0 else names[1] if s > 0 else "tie"
        if end > start_rho or rho.size == 1:
            rows.append((float(start_rho), float(end), better, float(abs(d[k])), float(rho[k])))
        start_rho, start_i = end, i
    return pd.DataFrame(rows, columns=cols)


def best_intervals(fronts: Mapping[str, pd.DataFrame], n: int = 4001) -> pd.DataFrame:
    """Which front has the least C at each ρ, as ρ ranges.

    On ``n`` points over the ρ range *all* fronts share, the best and second
    best envelopes are found; a change of the best front between grid points
    is placed at the interpolated crossing of the two envelopes.

    Returns
    -------
    DataFrame
        ``rho_from``, ``rho_to`` [-], ``best``, ``runner_up``,
        ``min_advantage`` and ``max_advantage`` (C of the runner-up minus C
        of the best over the range [-]).
    """
    cols = ["rho_from", "rho_to", "best", "runner_up", "min_advantage", "max_advantage"]
    names = list(fronts)
    rho = _common_grid(list(fronts.values()), n)
    if rho.size == 0 or len(names) < 2:
        return pd.DataFrame(columns=cols)
    env = np.vstack([envelope(fronts[k], rho) for k in names])
    order = np.argsort(env, axis=0)
    best, second = order[0], order[1]
    adv = env[second, np.arange(rho.size)] - env[best, np.arange(rho.size)]
    rows = []
    start_i, start_rho = 0, rho[0]
    for i in range(1, rho.size + 1):
        if i < rho.size and best[i] == best[start_i]:
            continue
        if i < rho.size:
            a, b = best[i - 1], best[i]
            d0 = env[a, i - 1] - env[b, i - 1]
            d1 = env[a, i] - env[b, i]
            t = d0 / (d0 - d1) if d0 != d1 else 0.0
            end = rho[i - 1] + np.clip(t, 0.0, 1.0) * (rho[i] - rho[i - 1])
        else:
            end = rho[-1]
        seg = slice(start_i, i)
        ru = np.bincount(second[seg], minlength=len(names)).argmax()
        rows.append((float(start_rho), float(end), names[best[start_i]], names[ru],
                     float(adv[seg].min()), float(adv[seg].max())))
        start_i, start_rho = i, end
    return pd.DataFrame(rows, columns=cols)


def largest_gap(front_a: pd.DataFrame, front_b: pd.DataFrame, n: int = 4001) -> dict:
    """Largest |C_a(ρ) − C_b(ρ)| of the envelopes over the shared ρ range.

    Returns
    -------
    dict
        ``gap`` [-] (NaN without overlap), ``rho`` where it occurs [-],
        ``cost_a``, ``cost_b`` there.
    """
    rho = _common_grid([front_a, front_b], n)
    if rho.size == 0:
        return {"gap": np.nan, "rho": np.nan, "cost_a": np.nan, "cost_b": np.nan}
    ca, cb = envelope(front_a, rho), envelope(front_b, rho)
    k = int(np.nanargmax(np.abs(ca - cb)))
    return {"gap": float(abs(ca[k] - cb[k])), "rho": float(rho[k]), "cost_a": float(ca[k]), "cost_b": float(cb[k])}


def hypervolumes(fronts: Mapping[str, pd.DataFrame], reference: tuple[float, float] | None = None) -> tuple[pd.DataFrame, tuple[float, float]]:
    """Hypervolume (area dominated in the (C, ρ) plane) of each front with one reference point.

    Parameters
    ----------
    fronts : mapping name → DataFrame
    reference : (C_ref, ρ_ref), optional
        Default: the largest C and the smallest ρ over all fronts' points, so
        every point of every front counts and the fronts are compared on the
        same box.

    Returns
    -------
    (DataFrame, reference)
        Columns ``front``, ``hypervolume`` [-], ``points``.
    """
    if reference is None:
        c_ref = max(float(np.nanmax(f[TRANSPARENCY_COST])) for f in fronts.values())
        r_ref = min(float(np.nanmin(f[VECTOR_MARGIN])) for f in fronts.values())
        reference = (c_ref, r_ref)
    rows = []
    for k, f in fronts.items():
        ok = np.isfinite(f[TRANSPARENCY_COST].to_numpy(float)) & np.isfinite(f[VECTOR_MARGIN].to_numpy(float))
        rows.append((k, hypervolume(f[TRANSPARENCY_COST].to_numpy(float)[ok], f[VECTOR_MARGIN].to_numpy(float)[ok], reference), int(ok.sum())))
    return pd.DataFrame(rows, columns=["front", "hypervolume", "points"]), reference


def verdicts(best: pd.DataFrame, labels: Mapping[str, str] | None = None, digits: int = 3) -> list[str]:
    """One line per row of :func:`best_intervals`: "<best> is best for ρ in [a, b]"."""
    labels = labels or {}
    out = []
    for r in best.itertuples():
        out.append(
            f"{labels.get(r.best, r.best)} is best for rho in [{r.rho_from:.{digits}f}, {r.rho_to:.{digits}f}] "
            f"(C lower than {labels.get(r.runner_up, r.runner_up)} by {r.min_advantage:.3g} to {r.max_advantage:.3g})"
        )
    return out
