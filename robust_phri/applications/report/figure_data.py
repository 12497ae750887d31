"""The data, caption and drawing function of every figure of the report, computed before anything is drawn.

Each builder of :data:`FIGURES` turns the comparison and the selection tables
into :class:`FigureData` (name → what to draw, its caption and the CSVs of
the data behind it); :mod:`.figures` draws it.  A figure that is not drawn
says why in ``comp.notes``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pandas as pd

from ...model.loop import equivalent_impedance
from ...methods.fronts.selection import add_cutoff
from ...methods.metrics.names import TRANSPARENCY_COST, VECTOR_MARGIN
from . import figures as F
from .results import Comparison, one_line
from .maps import map_tables
from .selection import grid_selection, selected_designs

__all__ = ["FigureData", "FIGURES", "figure_data", "cite"]


@dataclass
class FigureData:
    """One figure, not yet drawn: ``draw(*args)`` makes it (a function of :mod:`.figures`).

    Attributes
    ----------
    caption : str
    draw : callable returning a :class:`matplotlib.figure.Figure`
    args : tuple
        The precomputed data ``draw`` is called with.
    data : dict csv name → DataFrame
        The data behind the figure, written as ``data/<name>.csv``.
    """

    caption: str
    draw: Callable[..., Any]
    args: tuple = ()
    data: dict = field(default_factory=dict)


def cite(comp: Comparison, where: str) -> str:
    """``" (paper <where>)"`` when the problem asks for the paper's references (``[report] paper``), else ""."""
    return f" (paper {where})" if comp.settings.paper else ""


def _pareto(comp, selections) -> dict[str, FigureData]:
    st, problem = comp.settings, comp.problem
    grid, ws, eps = comp.fronts("grid"), comp.fronts("weighted_sum"), comp.fronts("epsilon")
    fr = {sid: {"grid": grid.get(sid), "weighted_sum": ws.get(sid), "epsilon": eps.get(sid)} for sid in problem.structures}
    first = st.rules[0] if st.rules else None
    sel_grid = {sid: grid_selection(selections, first.name, sid) for sid in problem.structures} if first else {}
    cmax = next((r.cost_max for r in st.rules if r.cost_max is not None), None)
    rmin = next((r.rho_min for r in st.rules if r.rho_min is not None), None)
    cap = ("Pareto fronts of every structure: ε-constraint fronts (lines), non-dominated grid points (dots), "
           "weighted-sum minimisers (open markers)" + (f"; filled: designs selected by rule {first.name}" if first else "")
           + cite(comp, "Figs. 5–6") + ".")
    return {"pareto_fronts": FigureData(cap, F.pareto_figure, (fr, comp.labels(), sel_grid, cmax, rmin))}


def _maps(comp, selections) -> dict[str, FigureData]:
    problem, st = comp.problem, comp.settings
    tables, slices, skipped = map_tables(comp, selections)
    for line in skipped:
        comp.notes.setdefault("maps", []).append(line)
    if not tables:
        return {}
    labels = comp.labels()
    labels = {sid: labels[sid] + (f"\n{slices[sid].split(': ', 1)[1].split(', through')[0]}" if sid in slices else "")
              for sid in tables}
    names = {sid: problem.structures[sid].param_names for sid in tables}
    units = {sid: [p.unit for p in problem.structures[sid].parameters] for sid in tables}
    bnd = {sid: {f"boundary k_eq = {problem.scenarios[sc].k_eq[1]:g} N/m ({sc})": comp.boundaries[(sid, sc)]
                 for sc in st.boundary_scenarios if (sid, sc) in comp.boundaries} for sid in tables}
    bdata = {f"boundary_{sid}_{sc}": b for (sid, sc), b in comp.boundaries.items()}
    sl = ("; " + "; ".join(slices.values())) if slices else ""
    drawn = [sc for sc in st.boundary_scenarios if any((sid, sc) in comp.boundaries for sid in tables)]
    c_cap = f"Transparency maps: C over the parameter grid{cite(comp, 'Fig. 2')}{sl}; data: <structure>/grid.parquet."
    r_cap = (f"Conservative robustness maps: ρ at k_eq = {problem.robustness.k_eq:g} N/m, blank where unstable in "
             f"{', '.join(problem.stability_scenarios)}"
             + (f"; dots: stability boundaries at the upper k_eq of {', '.join(drawn)}" if drawn else "")
             + f"{cite(comp, 'Fig. 4')}{sl}; data: <structure>/grid.parquet"
             + (" and the boundary CSVs." if bdata else "."))
    return {
        "transparency_maps": FigureData(c_cap, F.map_figure, (tables, names, units, labels, TRANSPARENCY_COST)),
        "robustness_maps": FigureData(r_cap, F.map_figure, (tables, names, units, labels, VECTOR_MARGIN, bnd), bdata),
    }


_LINE_STYLES = ("solid", "dashed", "dotted", "dash-dotted")


def _cutoff_data(comp, lo: float | None) -> dict[str, pd.DataFrame]:
    """Grid-front designs with ρ ≥ ``lo`` of each structure, with ω_c at every cut-off stiffness."""
    out = {}
    for sid, g in comp.fronts("grid").items():
        d = (g if lo is None else g[g[VECTOR_MARGIN] >= lo]).copy()
        if d.empty:
            continue
        for k in comp.settings.cutoff_stiffness:
            d = add_cutoff(d, comp.problem, sid, k, F.cutoff_column(k))
        out[sid] = d
    return out


def _cutoff(comp, selections) -> dict[str, FigureData]:
    problem, st = comp.problem, comp.settings
    # ω_c against ρ on the grid front, from the cut-off rule's ρ_min upwards
    rule_c = next((r for r in st.rules if r.cutoff_min_hz is not None), None)
    lo = rule_c.rho_min if rule_c and rule_c.rho_min is not None else None
    cdata = _cutoff_data(comp, lo)
    if not cdata:
        comp.notes["cutoff_vs_rho"] = "Cut-off ω_c against ρ: not drawn, no structure has a grid front."
        return {}
    ks = st.cutoff_stiffness
    sel_c = {}
    if rule_c is not None:
        for sid in cdata:
            s = grid_selection(selections, rule_c.name, sid).copy()
            if len(s):
                s = add_cutoff(s, problem, sid, ks[0], F.cutoff_column(ks[0]))
            sel_c[sid] = s
    long = pd.concat([d.assign(structure=sid) for sid, d in cdata.items()], ignore_index=True)
    cols = ["structure", *dict.fromkeys(n for sid in cdata for n in problem.structures[sid].param_names),
            VECTOR_MARGIN, TRANSPARENCY_COST, *[F.cutoff_column(k) for k in ks]]
    styles = ", ".join(_LINE_STYLES[i % 4] for i in range(len(ks)))
    which = "all grid-front designs" if lo is None else f"the grid-front designs with ρ ≥ {lo:g}"
    cap = (f"Cut-off ω_c of T_disp against ρ for {which}, at k_e = {', '.join(f'{k:g}' for k in ks)} N/m "
           f"({styles}{'' if not st.paper else '; paper Fig. 7'}); gaps: the closed loop at that k_e is unstable (no ω_c)"
           + (f"; filled: designs selected by rule {rule_c.name}" if sel_c and any(len(v) for v in sel_c.values()) else "") + ".")
    args = (cdata, ks, comp.labels(), sel_c, rule_c.cutoff_min_hz if rule_c else None)
    return {"cutoff_vs_rho": FigureData(cap, F.cutoff_figure, args, {"cutoff_vs_rho": long[cols]})}


def _designs_or_note(comp, selections, name: str, what: str) -> list:
    """:func:`.selection.selected_designs`; when there are none, ``comp.notes[name]`` says why ``what`` is not drawn."""
    designs = selected_designs(comp, selections)
    if not designs:
        why = ("the problem has no selection rule ([report.selection.<name>])" if not comp.settings.rules else
               f"no rule ({', '.join(r.name for r in comp.settings.rules)}) selected a design on a grid front")
        comp.notes[name] = f"{what} of the selected designs: not drawn, {why}."
    return designs


def _bode_frequencies(plant, n: int = 401) -> np.ndarray:
    """Frequencies of the parasitic-impedance figure [Hz], shape (n,), increasing.

    0.01–100 Hz, within a measured plant's data range (never extrapolated);
    the data range itself when it lies outside 0.01–100 Hz.
    """
    lo, hi = getattr(plant, "frequency_range_hz", (1e-2, 1e2))
    f_lo, f_hi = max(lo, 1e-2), min(hi, 1e2)
    if not f_lo < f_hi:
        f_lo, f_hi = lo, hi
    return np.logspace(math.log10(f_lo), math.log10(f_hi), n)


def _bode(comp, selections) -> dict[str, FigureData]:
    problem = comp.problem
    designs = _designs_or_note(comp, selections, "parasitic_impedance", "Parasitic impedance |ΔZ|")
    if not designs:
        return {}
    f_hz = _bode_frequencies(problem.plant)
    s = 2j * np.pi * f_hz
    p_abs = np.abs(problem.plant(s))
    curves = []
    for sid, params, lab, _ in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        curves.append((lab, np.abs(spec.structure.impedance(s, th)[0]) / p_abs))
    bode = pd.DataFrame({"f_hz": f_hz})
    for lab, dz in curves:
        bode[lab] = dz
    tr = problem.transparency
    cap = "Parasitic impedance |ΔZ| = |Z_c|/|P| of the selected designs; shaded: the band of the cost C."
    args = (curves, f_hz, (tr.f_min_hz, tr.f_max_hz), tr.weight_cutoff_hz)
    return {"parasitic_impedance": FigureData(cap, F.bode_figure, args, {"parasitic_impedance": bode})}


def _nyquist(comp, selections) -> dict[str, FigureData]:
    problem = comp.problem
    designs = _designs_or_note(comp, selections, "nyquist", "Nyquist plots")
    if not designs:
        return {}
    g = problem.robustness.grid
    omega = 2 * np.pi * np.logspace(math.log10(g.f_min_hz), math.log10(g.f_max_hz), 401)
    s = 1j * omega
    corners = problem.robustness_corners()
    p = problem.plant(s)
    rows, panels = [], []
    for sid, params, lab, rho in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        zc = spec.structure.impedance(s, th)[0]
        curves = []
        for m, b, k in corners:
            L = p * equivalent_impedance(s, m, b, k) / zc
            curves.append((m, b, L))
            rows.append(pd.DataFrame({"design": lab, "m_eq": m, "b_eq": b, "k_eq": k, "omega": omega,
                                      "re_L": L.real, "im_L": L.imag, "rho": rho}))
        panels.append((lab, rho, corners[0, 2], curves))
    touch = ("The curves touch the circle at the worst corner." if problem.robustness.worst_case == "corners" else
             "ρ is the exact worst case over the whole box (worst_case = \"box\"): the corner curves touch the "
             "circle only where a corner is the box's nearest point.")
    cap = ("Nyquist plots of L at the robustness corners for the selected designs (dotted: negative "
           "frequencies); dashed circle: |1 + L| = ρ around −1. " + touch)
    return {"nyquist": FigureData(cap, F.nyquist_figure, (panels,), {"nyquist": pd.concat(rows, ignore_index=True)})}


#: The figure builders, in the report's order: name → ``builder(comp, selections)`` → {figure name → FigureData}.
FIGURES = {
    "pareto_fronts": _pareto,
    "maps": _maps,
    "cutoff_vs_rho": _cutoff,
    "parasitic_impedance": _bode,
    "nyquist": _nyquist,
}


def figure_data(comp: Comparison, selections) -> dict[str, FigureData]:
    """Every figure of :data:`FIGURES`: name → :class:`FigureData`.

    ``selections`` maps rule → {front kind → selection table}.  A builder
    that fails is recorded in ``comp.failures`` (``figure <name>``) and the
    others are still built.
    """
    out: dict[str, FigureData] = {}
    for name, build in FIGURES.items():
        try:
            out.update(build(comp, selections))
        except Exception as exc:  # one broken figure must not lose the others
            comp.failures[f"figure {name}"] = one_line(exc)
    return out
