"""The problem as tables, rendered from the parsed problem (nothing retyped), and the table of its settings."""

from __future__ import annotations

import math
from typing import Any, Mapping

import pandas as pd

from ...model.loop import Plant
from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings, report_paper

__all__ = ["problem_tables", "settings_table"]


def _poly(c) -> str:
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        p = n - i
        if a == 0:
            continue
        s = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        terms.append(f"{a:g}" + (f" {s}" if s else ""))
    return " + ".join(terms) or "0"


def problem_tables(problem: Problem, settings: ReportSettings | None = None) -> dict[str, pd.DataFrame]:
    """The problem as tables, rendered from the parsed problem file (nothing retyped).

    Returns
    -------
    dict
        ``plant`` (G, H: numerator, denominator, delay [s]; for a plant given
        as frequency-response data one row of P: ``data`` file, ``points``,
        ``f_min_hz``, ``f_max_hz`` [Hz], ``rhp_poles``, ``interpolation``),
        ``scenarios`` (bounds of m_eq [kg], b_eq [N s/m], k_eq [N/m], role),
        ``settings`` (frequency grids and metric settings), ``structures``
        (type, fixed settings, parameter ranges and steps).  ``settings``: the
        validated ``[report]`` settings (their ``paper`` words a line).
    """
    pl = problem.plant
    paper = settings.paper if settings is not None else report_paper(problem)
    if isinstance(pl, Plant):
        plant = pd.DataFrame([
            {"block": n, "numerator": _poly(tf.num), "denominator": _poly(tf.den), "delay_s": tf.delay}
            for n, tf in (("G (robot velocity loop)", pl.G), ("H (force filter)", pl.H))
        ])
    else:  # measured: only P = G H is known, G, H and the dead time not separately
        lo, hi = pl.frequency_range_hz
        raw = problem.raw.get("plant", {}) if problem.raw else {}
        plant = pd.DataFrame([{"block": "P = G H (frequency-response data)",
                               "data": raw.get("frd") or getattr(pl, "source", "") or "(Python object)",
                               "points": int(pl.f_hz.size), "f_min_hz": lo, "f_max_hz": hi,
                               "rhp_poles": pl.rhp_poles(), "interpolation": pl.INTERPOLATION}])
    sc = []
    for name, b in problem.scenarios.items():
        role = []
        if name == problem.robustness.scenario:
            role.append(f"rho {'box' if problem.robustness.worst_case == 'box' else 'corners'} at k_eq = {problem.robustness.k_eq:g} N/m")
        if name in problem.stability_scenarios:
            role.append("stability")
        sc.append({"scenario": name, "description": problem.scenario_descriptions.get(name, ""),
                   "m_eq_kg": f"[{b.m_eq[0]:g}, {b.m_eq[1]:g}]", "b_eq_Ns_per_m": f"[{b.b_eq[0]:g}, {b.b_eq[1]:g}]",
                   "k_eq_N_per_m": f"[{b.k_eq[0]:g}, {b.k_eq[1]:g}]", "role": "; ".join(role)})
    g, tr = problem.robustness.grid, problem.transparency
    settings = pd.DataFrame([
        {"setting": "rho / stability grid", "value": f"{g.f_min_hz:g}–{g.f_max_hz:g} Hz, {g.points_per_decade} points/decade ({g.hz().size} points)"},
        {"setting": "transparency grid", "value": f"{tr.f_min_hz:g}–{tr.f_max_hz:g} Hz, {tr.n_points} log-spaced points"},
        {"setting": "transparency weight", "value": f"Butterworth order {tr.weight_order}, cut-off {tr.weight_cutoff_hz:g} Hz"},
        {"setting": "transparency reference", "value": f"Z_ref = {tr.z_ref:g} N s/m, log base {tr.log_base:g}"},
        {"setting": "cut-off stiffness k_e", "value": f"{problem.selection_stiffness:g} N/m"},
        {"setting": "weighted-sum step", "value": f"w step {problem.w_step:g}"},
        {"setting": "worst case", "value": "box (exact over the impedance box)" if problem.robustness.worst_case == "box"
         else ("corners (the paper's conservative rho)" if paper
               else "corners (conservative rho over the robustness corners)")},
    ])
    st = []
    for sid, spec in problem.structures.items():
        for p in spec.parameters:
            st.append({"structure": sid, "type": spec.type,
                       "settings": ", ".join(f"{k}={v:g}" for k, v in spec.structure.settings.items()),
                       "parameter": p.name, "unit": p.unit, "lower": p.lower, "upper": p.upper, "step": p.step,
                       "spacing": p.spacing, "grid_points": p.grid().size})
    return {"plant": plant, "scenarios": pd.DataFrame(sc), "settings": settings, "structures": pd.DataFrame(st)}


def _raw_has(raw: Mapping, path: str) -> bool:
    node = raw
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return True


def _problem_setting_rows(problem: Problem) -> list[tuple[str, Any, bool]]:
    """``(field path, value, defaulted)`` of every problem setting that changes a number.

    ``Problem.settings`` (interface I4) where the problem has it; else built
    from the parsed fields, "defaulted" meaning absent from the file.
    """
    rows = getattr(problem, "settings", None)
    if rows is not None:
        return [(str(f), v, bool(d)) for f, v, d in rows]
    rb, g, tr = problem.robustness, problem.robustness.grid, problem.transparency
    values = [
        ("robustness.scenario", rb.scenario), ("robustness.k_eq", rb.k_eq), ("robustness.worst_case", rb.worst_case),
        ("robustness.f_min_hz", g.f_min_hz), ("robustness.f_max_hz", g.f_max_hz),
        ("robustness.points_per_decade", g.points_per_decade),
        ("stability.scenarios", ", ".join(problem.stability_scenarios)),
        ("transparency.f_min_hz", tr.f_min_hz), ("transparency.f_max_hz", tr.f_max_hz),
        ("transparency.n_points", tr.n_points), ("transparency.log_base", tr.log_base), ("transparency.z_ref", tr.z_ref),
        ("transparency.weight_order", tr.weight_order), ("transparency.weight_cutoff_hz", tr.weight_cutoff_hz),
        ("selection.stiffness", problem.selection_stiffness), ("weighted_sum.w_step", problem.w_step),
    ]
    raw = problem.raw or {}
    return [(f, v, not _raw_has(raw, f)) for f, v in values]


def settings_table(problem: Problem, settings: ReportSettings | None = None) -> pd.DataFrame:
    """Every setting that changes a number: ``setting`` (field path), ``value``, ``default`` ("(default)" or "").

    The problem's settings (:func:`_problem_setting_rows`), then the
    ``[report]`` ones (ε levels, cut-off stiffnesses, boundary scenarios).
    """
    rows = _problem_setting_rows(problem)
    if settings is not None:
        rows += [("report.epsilon_levels", settings.epsilon_levels, "report.epsilon_levels" in settings.defaulted),
                 ("report.cutoff_stiffness", ", ".join(f"{k:g}" for k in settings.cutoff_stiffness),
                  "report.cutoff_stiffness" in settings.defaulted),
                 ("report.boundary_scenarios", ", ".join(settings.boundary_scenarios) or "(none)",
                  "report.boundary_scenarios" in settings.defaulted)]

    def fmt(v):
        if isinstance(v, float):
            return "e" if v == math.e else f"{v:g}"
        if isinstance(v, (tuple, list)):
            return ", ".join(map(str, v))
        return str(v)

    return pd.DataFrame([{"setting": f, "value": fmt(v), "default": "(default)" if d else ""} for f, v, d in rows],
                        columns=["setting", "value", "default"])
