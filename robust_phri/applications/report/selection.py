"""Selection rules applied to the fronts: the design each rule picks, per structure and front kind.

The rules are those of ``[report.selection.<name>]``
(:class:`~robust_phri.methods.problem.report.SelectionRule`); the weights w
are those at which the paper's weighted-sum scan picks the selected grid
design (:func:`robust_phri.methods.fronts.selection.weight_of_design`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import pandas as pd

from ...methods.fronts.selection import add_cutoff, select_design, weight_of_design
from ...methods.metrics.names import STABLE, TRANSPARENCY_COST, VECTOR_MARGIN, stable_column
from ...methods.problem import Problem
from ...methods.problem.report import SelectionRule

if TYPE_CHECKING:  # the comparison imports this module
    from .results import Comparison

__all__ = ["rule_rho_min", "select", "selection_table", "scenario_verdicts", "cutoff_with_reason",
           "grid_selection", "selected_designs"]


def rule_rho_min(comp: "Comparison", rule: SelectionRule, kind: str) -> float | None:
    """ρ_min of ``rule`` on the ``kind`` fronts: its own, or the ρ of the design its ``rho_min_from`` rule picked."""
    if rule.rho_min_from is None:
        return rule.rho_min
    src_rule = next(r for r in comp.settings.rules if r.name == rule.rho_min_from[0])
    sid = rule.rho_min_from[1]
    # from the grid front whatever ``kind``: the ε-front table then answers "least C at
    # the robustness of the design the reference rule picked", comparable across fronts
    kind = "grid" if sid in comp.baselines else kind
    front = comp.fronts(kind).get(sid)
    if front is None:
        return None
    sel = select(comp, src_rule, sid, front, rule_rho_min(comp, src_rule, kind))
    return float(sel.design[VECTOR_MARGIN]) if sel.ok else None


def select(comp: "Comparison", rule: SelectionRule, sid: str, front: pd.DataFrame, rho_min):
    """:func:`~robust_phri.methods.fronts.selection.select_design` of ``rule`` on ``front`` (ω_c added when the rule bounds it)."""
    if rule.cutoff_min_hz is not None:
        front = add_cutoff(front, comp.problem, sid, rule.stiffness)
    return select_design(front, cost_max=rule.cost_max, rho_min=rho_min, cutoff_min_hz=rule.cutoff_min_hz,
                         objective=rule.objective)


def selection_table(comp: "Comparison", rule: SelectionRule, kind: str = "grid", published: dict | None = None) -> pd.DataFrame:
    """The design ``rule`` selects on each structure's ``kind`` front, one row per structure.

    Columns: ``structure``, ``front``, the parameters, ``vector_margin``,
    ``transparency_cost``, ``cutoff_hz`` (at the rule's stiffness, or the
    problem's selection stiffness), ``w_min``, ``w_max`` (weighted-sum
    weights picking the design, grid front only), ``note`` (why nothing is
    feasible); with ``published``, the published values (``paper_*``) and
    the differences (``d_*``) and ``pass``.
    """
    problem = comp.problem
    rho_min = rule_rho_min(comp, rule, kind)
    fronts = comp.fronts(kind)
    pnames = list(dict.fromkeys(n for sid in problem.structures for n in problem.structures[sid].param_names))
    pub = (published or {}).get("selection", {}).get(rule.name, {})
    tol = (published or {}).get("selection_tolerance", {}).get(rule.name, {})
    rows = []
    for sid in problem.structures:
        row: dict[str, Any] = {"structure": sid, "front": kind}
        for n in pnames:
            row[n] = np.nan
        row.update({VECTOR_MARGIN: np.nan, TRANSPARENCY_COST: np.nan})
        row.update({stable_column(sc): np.nan for sc in problem.stability_scenarios})
        row.update(cutoff_hz=np.nan, w_min=np.nan, w_max=np.nan, note="")
        front = fronts.get(sid)
        if rho_min is None and rule.rho_min_from is not None:
            row["note"] = f"no rho_min: rule {rule.rho_min_from[0]} selected nothing for {rule.rho_min_from[1]}"
        elif front is None or front.empty:
            row["note"] = "no front"
        else:
            _selected_row(row, comp, rule, kind, sid, select(comp, rule, sid, front, rho_min))
        if pub:
            _published_columns(row, pub.get(sid, {}), tol, pnames)
        rows.append(row)
    out = pd.DataFrame(rows)
    if pub:
        out = out.drop(columns=[c for c in out if c.startswith("d_w")], errors="ignore")
    return out


def _selected_row(row: dict, comp: "Comparison", rule: SelectionRule, kind: str, sid: str, sel) -> None:
    """Fill ``row`` of :func:`selection_table` with the design of selection ``sel`` (or why there is none)."""
    problem = comp.problem
    if not sel.ok:
        row["note"] = sel.message()
        return
    d = sel.design
    for n in problem.structures[sid].param_names:
        row[n] = float(d[n])
    row[VECTOR_MARGIN] = float(d[VECTOR_MARGIN])
    row[TRANSPARENCY_COST] = float(d[TRANSPARENCY_COST])
    k = rule.stiffness if rule.cutoff_min_hz is not None else problem.selection_stiffness
    th = np.array([[float(d[n]) for n in problem.structures[sid].param_names]])
    row.update(scenario_verdicts(problem, sid, th))
    hz, why = cutoff_with_reason(problem, sid, th, k)
    row["cutoff_hz"] = hz
    if why:
        row["note"] = why
    if kind == "grid" and sid in comp.baselines:  # the scan's weights refer to grid designs
        w = weight_of_design(comp.baselines[sid].front_weighted_sum, row[TRANSPARENCY_COST], row[VECTOR_MARGIN])
        row["w_min"], row["w_max"] = w["w_min"], w["w_max"]
        if not w["exact"]:
            row["note"] = "; ".join(x for x in (row["note"], "not a weighted-sum minimiser; w of the nearest "
                                                f"(distance {w['distance']:.3g})") if x)


def _published_columns(row: dict, p: Mapping, tol: Mapping, pnames: list[str]) -> None:
    """Add the published values ``p`` of one structure (``paper_*``), the differences (``d_*``) and ``pass`` to ``row``."""
    ok = True
    for key in [*pnames, VECTOR_MARGIN, TRANSPARENCY_COST, "w"]:
        if key not in p:
            continue
        ours = row["w_min"] if key == "w" else row[key]
        row[f"paper_{key}"] = float(p[key])
        row[f"d_{key}"] = ours - float(p[key]) if key != "w" else np.nan
        if key == "w":
            continue
        if key in tol and not (abs(ours - float(p[key])) <= float(tol[key])):
            ok = False
    # pass/fail on the keys the published file gives a tolerance for
    row["pass"] = bool(ok) if p and any(k in tol for k in p) else np.nan


def scenario_verdicts(problem: Problem, sid: str, theta: np.ndarray) -> dict[str, bool]:
    """``stable_<scenario>`` of one design (``theta`` shape (1, n)) for every stability scenario.

    The evaluator's own per-scenario columns (interface I1) where it gives
    them, else one evaluator per scenario.
    """
    r = problem.evaluator(sid).evaluate(theta)
    out = {}
    for sc in problem.stability_scenarios:
        key = stable_column(sc)
        v = r[key] if key in r else problem.evaluator(sid, stability_scenarios=(sc,)).evaluate(theta)[STABLE]
        out[key] = bool(np.asarray(v)[0])
    return out


def cutoff_with_reason(problem: Problem, sid: str, theta: np.ndarray, k_e: float) -> tuple[float, str]:
    """ω_c [Hz] of T_disp at ``k_e`` [N/m] of one design, NaN with the reason where that loop is unstable (I2)."""
    ev = problem.evaluator(sid)
    corner = np.array([[0.0, 0.0, float(k_e)]])
    stable = bool(np.asarray(ev.stable_at(theta, corner))[0])
    if not stable:
        return float("nan"), f"omega_c: none, the closed loop is unstable at k_e = {k_e:g} N/m"
    hz = float(ev.cutoff_hz(theta, k_e)[0])
    return hz, "" if math.isfinite(hz) else f"omega_c: not found at k_e = {k_e:g} N/m"


def grid_selection(selections, rule: str, sid: str | None = None) -> pd.DataFrame:
    """Rows of ``rule``'s grid-front selection table with a selected design (of ``sid`` only, if given)."""
    t = (selections.get(rule) or {}).get("grid")
    if t is None:
        return pd.DataFrame()
    keep = np.isfinite(t[TRANSPARENCY_COST].to_numpy(float))
    if sid is not None:
        keep &= (t["structure"] == sid).to_numpy()
    return t[keep]


def selected_designs(comp: "Comparison", selections) -> list:
    """(structure, params, label, ρ) of every distinct design a rule selected on a grid front."""
    problem, labels = comp.problem, comp.labels()
    picked: dict[tuple, list] = {}  # one curve per distinct design, naming every rule that picked it
    for rule in comp.settings.rules:
        for _, r in grid_selection(selections, rule.name).iterrows():
            sid = r["structure"]
            params = {n: float(r[n]) for n in problem.structures[sid].param_names}
            key = (sid, tuple(params.values()))
            picked.setdefault(key, [sid, params, [], float(r[VECTOR_MARGIN])])[2].append(rule.name)
    return [(sid, params, f"{', '.join(rules)}: {labels[sid]} ({', '.join(f'{n} = {v:.4g}' for n, v in params.items())})", rho)
            for sid, params, rules, rho in picked.values()]
