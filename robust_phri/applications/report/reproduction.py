"""The reproduction check: every published number beside ours, with its tolerance and verdict."""

from __future__ import annotations

from typing import TYPE_CHECKING, Mapping

import numpy as np
import pandas as pd

from ...methods.fronts.pareto import min_cost_at_margin
from ...methods.metrics.names import STABLE, TRANSPARENCY_COST, VECTOR_MARGIN

if TYPE_CHECKING:
    from .results import Comparison

__all__ = ["reproduction_table", "RESULTS"]

#: Verdicts of a row: within tolerance, outside it, outside it but a documented gap of the reference model.
RESULTS = ("pass", "FAIL", "known gap")


#: ``paper``: what the paper states, as it states it ("0.553", "≥ 2.3", "all stable"; missing, shown "—", where it
#: states nothing);
#: ``reference``: the number ours is compared with, ``reference_from``: "paper" or what of ours it is.
COLUMNS = ["item", "paper", "reference", "reference_from", "ours", "difference", "tolerance", "result"]
NOT_STATED = np.nan  # the paper states no value: empty in the CSV, "—" in the report


class _Rows:
    """The rows of the reproduction table, each judged against its tolerance as it is added."""

    def __init__(self) -> None:
        self.rows: list[dict] = []

    def add(self, item, paper, ours, tol, known_gap=False, diff=None, reference=None, reference_from="paper") -> None:
        """One row.

        ``paper`` a float (a value the paper states, also the reference) or a
        str (a statement) or :data:`NOT_STATED` (then ``reference`` is ours,
        named by ``reference_from``).  ``tol`` a float: |ours − reference|
        (or ``diff``) within it passes; a bool: the verdict itself.
        """
        if reference is None and isinstance(paper, float) and paper is not NOT_STATED:
            reference = paper
        ref = float(reference) if reference is not None else np.nan
        if diff is None:
            diff = ours - ref if isinstance(ours, float) and np.isfinite(ref) else np.nan
        if isinstance(tol, float):
            ok = bool(np.isfinite(diff) and abs(diff) <= tol + 1e-12)
        else:
            ok = bool(tol)
        res = RESULTS[0] if ok else (RESULTS[2] if known_gap else RESULTS[1])
        self.rows.append({"item": item, "paper": paper if paper is NOT_STATED else f"{paper:g}" if isinstance(paper, float) else paper,
                          "reference": ref, "reference_from": reference_from, "ours": ours, "difference": diff,
                          "tolerance": tol if isinstance(tol, float) else np.nan, "result": res})


def reproduction_table(comp: "Comparison", published: dict, selections: Mapping[str, pd.DataFrame] | None = None) -> pd.DataFrame:
    """Every published number beside ours: the columns of :data:`COLUMNS`.

    ``paper`` holds only what the paper states (a bound as a bound, checked
    as the inequality); a value the paper does not state (an independent
    ω_c, a count of designs) is in ``reference`` with ``reference_from``
    saying whose it is.

    ``result`` is ``pass``, ``FAIL`` or ``known gap`` (a documented
    discrepancy of the reference model, not counted as a failure).
    ``selections`` (rule → grid-front :func:`~robust_phri.applications.report.selection.selection_table`)
    adds the selected designs' parameters.
    """
    rows = _Rows()
    _points(rows, comp, published)
    _cutoffs(rows, comp, published)
    _boundaries(rows, comp, published)
    grid = comp.fronts("grid")
    _contact_stability(rows, comp, published, grid)
    _on_front(rows, comp, published, grid)
    _front_at_cost(rows, published, grid)
    _dominance(rows, published, grid)
    _selections(rows, published, selections or {})
    return pd.DataFrame(rows.rows, columns=COLUMNS)


def _where(p: Mapping) -> str:
    return f"{p['structure']} ({', '.join(f'{v:g}' for v in p['params'].values())})"


def _points(rows: _Rows, comp, published: dict) -> None:
    from ...methods.scan import evaluate

    ptol = published.get("point_tolerance", {})
    for p in published.get("point", []):
        if p["structure"] not in comp.problem.structures:  # published for a structure this problem lacks
            continue
        e = evaluate(comp.problem, p["structure"], p["params"])
        rows.add(f"rho at {_where(p)}", float(p[VECTOR_MARGIN]), e.vector_margin, float(ptol.get(VECTOR_MARGIN, 0.005)))
        rows.add(f"C at {_where(p)}", float(p[TRANSPARENCY_COST]), e.transparency_cost,
                 float(ptol.get(TRANSPARENCY_COST, 0.3)))


def _cutoffs(rows: _Rows, comp, published: dict) -> None:
    from ...methods.scan import evaluate

    ctol = float(published.get("cutoff_tolerance", {}).get("hz", 0.01))
    for c in published.get("cutoff", []):
        if c["structure"] not in comp.problem.structures:  # published for a structure this problem lacks
            continue
        e = evaluate(comp.problem, c["structure"], c["params"])
        bound = float(c["bound_hz"])
        # the paper states a bound: checked as the inequality it is (2.27 fails ≥ 2.3) ...
        rows.add(f"omega_c [Hz] at {_where(c)} meets the published bound", f"≥ {bound:g}", e.cutoff_hz,
                 bool(np.isfinite(e.cutoff_hz) and e.cutoff_hz >= bound), reference=bound, reference_from="paper (bound)",
                 known_gap=bool(c.get("known_gap", False)))
        # ... and the value is compared with an independent implementation of T_disp (not the paper's)
        rows.add(f"omega_c [Hz] at {_where(c)} vs an independent T_disp", NOT_STATED, e.cutoff_hz, ctol,
                 reference=float(c["expected_hz"]), reference_from="ours: independent T_disp")


def _boundaries(rows: _Rows, comp, published: dict) -> None:
    from ...methods.scan import stability_boundary

    problem = comp.problem
    btol = float(published.get("boundary_tolerance", {}).get(VECTOR_MARGIN, 0.02))
    for b in published.get("boundary", []):
        if b["structure"] not in problem.structures:  # published for a structure this problem lacks
            continue
        key = next((k for k in comp.boundaries if k[0] == b["structure"]
                    and problem.scenarios[k[1]].k_eq[1] == float(b["k_eq"])), None)
        bnd = stability_boundary(problem, b["structure"], float(b["k_eq"])) if key is None else comp.boundaries[key]
        ours = float(bnd[VECTOR_MARGIN].max()) if len(bnd) else np.nan
        rows.add(f"{b['structure']}: max rho on the k_eq = {b['k_eq']:g} N/m boundary", float(b[VECTOR_MARGIN]), ours, btol)


def _contact_stability(rows: _Rows, comp, published: dict, grid: Mapping[str, pd.DataFrame]) -> None:
    problem = comp.problem
    for cs in published.get("contact_stability", []):
        for sid in cs["structures"]:
            fr = grid.get(sid)
            if fr is None:
                continue
            th = fr.loc[fr[VECTOR_MARGIN] >= cs["rho_min"], list(problem.structures[sid].param_names)].to_numpy()
            st = problem.evaluator(sid, stability_scenarios=(cs["scenario"],)).evaluate(th)[STABLE] if len(th) else np.array([])
            rows.add(f"{sid}: grid-front designs with rho >= {cs['rho_min']:g} stable in {cs['scenario']} (count stable/all)",
                     "all stable", float(st.sum()), bool(len(th) and st.all()), diff=float(st.sum() - len(th)),
                     reference=float(len(th)), reference_from="ours: designs counted")


def _on_front(rows: _Rows, comp, published: dict, grid: Mapping[str, pd.DataFrame]) -> None:
    from ...methods.scan import evaluate

    of = published.get("on_front")
    if not of:
        return
    for p in published.get("point", []):
        fr = grid.get(p["structure"])
        if fr is None:
            continue
        e = evaluate(comp.problem, p["structure"], p["params"])
        best = float(min_cost_at_margin(fr, e.vector_margin)[0])
        rows.add(f"{_where(p)} on the grid front: front min C at its rho vs its C", "on the front", best,
                 float(of["tolerance"]), reference=e.transparency_cost, reference_from="ours: C of the published design")


def _front_at_cost(rows: _Rows, published: dict, grid: Mapping[str, pd.DataFrame]) -> None:
    fc = published.get("front_at_cost")
    if fc and fc["structure"] in grid:
        fr = grid[fc["structure"]]
        ours = float(fr.loc[fr[TRANSPARENCY_COST] <= fc["cost"], VECTOR_MARGIN].max())
        rows.add(f"{fc['structure']} grid front: max rho with C <= {fc['cost']:g}", float(fc[VECTOR_MARGIN]), ours,
                 float(fc["tolerance"]), known_gap=bool(fc.get("known_gap", False)))


def _dominance(rows: _Rows, published: dict, grid: Mapping[str, pd.DataFrame]) -> None:
    dm = published.get("dominance")
    if not dm:
        return
    levels = np.asarray(dm["rho"], dtype=float)
    for a, b in dm["order"]:
        if a in grid and b in grid:
            ca, cb = min_cost_at_margin(grid[a], levels), min_cost_at_margin(grid[b], levels)
            n_ok = int(np.sum(ca < cb))
            rows.add(f"grid front C({a}) < C({b}) at rho = {levels[0]:g} … {levels[-1]:g} (count of levels)",
                     f"C({a}) < C({b})", float(n_ok), n_ok == levels.size, diff=float(n_ok - levels.size),
                     reference=float(levels.size), reference_from="ours: levels counted")


def _selections(rows: _Rows, published: dict, selections: Mapping[str, pd.DataFrame]) -> None:
    for rule, tab in selections.items():
        pub = published.get("selection", {}).get(rule, {})
        tol = published.get("selection_tolerance", {}).get(rule, {})
        for _, r in tab.iterrows():
            p = pub.get(r["structure"])
            if not p:
                continue
            for key in [k for k in p if k in tab.columns and k in tol]:
                rows.add(f"{rule}: {key} selected for {r['structure']} (grid front)", float(p[key]), float(r[key]),
                         float(tol.get(key, 0.0)))
