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


def selection_marks(comp, selections) -> list[tuple[str, pd.Series, str]]:
    """(structure, design row, word) of every design a rule selected on a grid front; one mark per design.

    The word names the rules that picked it (e.g. ``"table1, table2"``).
    """
    marks: dict[tuple, list] = {}
    for rule in comp.settings.rules:
        for _, r in grid_selection(selections, rule.name).iterrows():
            sid = r["structure"]
            key = (sid, *(float(r[n]) for n in comp.problem.structures[sid].param_names))
            marks.setdefault(key, [sid, r, []])[2].append(rule.name)
    return [(sid, r, ", ".join(words)) for sid, r, words in marks.values()]


def _unselected(comp, selections) -> list[str]:
    """"<rule>: <structure> – <why>" for each structure a rule selected nothing for on its grid front."""
    out = []
    for rule in comp.settings.rules:
        t = (selections.get(rule.name) or {}).get("grid")
        if t is None:
            continue
        for _, r in t[~np.isfinite(t[TRANSPARENCY_COST].to_numpy(float))].iterrows():
            out.append(f"{rule.name}: none for {comp.labels()[r['structure']]} ({r['note'] or 'no feasible design'})")
    return out


def _pareto(comp, selections) -> dict[str, FigureData]:
    st, problem = comp.settings, comp.problem
    grid, ws, eps = comp.fronts("grid"), comp.fronts("weighted_sum"), comp.fronts("epsilon")
    fr = {sid: {"grid": grid.get(sid), "weighted_sum": ws.get(sid), "epsilon": eps.get(sid)} for sid in problem.structures}
    marks = selection_marks(comp, selections)
    cmax = next((r.cost_max for r in st.rules if r.cost_max is not None), None)
    rmins = sorted({r.rho_min for r in st.rules if r.rho_min is not None})
    none = _unselected(comp, selections)
    rules = (" with the selection rules' bounds (dashed lines) and the designs each rule selects on the grid front "
             "(filled marker, labelled with the rule)") if st.rules else ""
    cap = ("Pareto fronts of every structure. Left: ε-constraint fronts (lines with a few markers)" + rules
           + ". Right: the non-dominated grid points (dots, at most "
           f"{F.MAX_GRID_POINTS} per structure drawn; the CSVs hold all) and the weighted-sum minimisers (open markers)"
           + cite(comp, "Figs. 5–6") + "." + (" Not selected: " + "; ".join(none) + "." if none else ""))
    args = (fr, comp.labels(), marks, cmax, rmins, comp.styles())
    return {"pareto_fronts": FigureData(cap, F.pareto_figure, args)}


def _stable_side(problem, sid: str, scenario: str, b: pd.DataFrame, step: float = 0.02) -> int:
    """+1 when the larger second parameter is the stable side of boundary ``b``, −1 the smaller, 0 unknown.

    A majority over up to 7 boundary points, each moved by ``step`` (relative)
    in the second parameter, tested at the scenario's corners at its upper k_eq.
    """
    from ...methods.metrics import DesignEvaluator

    if b.empty:
        return 0
    spec = problem.structure(sid)
    names = list(spec.param_names)
    k_eq = problem.scenarios[scenario].k_eq[1]
    corners = problem.scenarios[scenario].corners_at_stiffness(k_eq)
    ev = DesignEvaluator(spec.structure, problem.plant, problem.robustness_corners(), corners,
                         problem.robustness.grid, problem.transparency)
    th = b[names].to_numpy(float)[np.unique(np.linspace(0, len(b) - 1, min(7, len(b))).round().astype(int))]
    d = np.zeros_like(th)
    d[:, -1] = step * np.maximum(np.abs(th[:, -1]), 1.0)
    up, down = ev.evaluate(th + d)["stable"], ev.evaluate(th - d)["stable"]
    vote = int(np.sum(up & ~down)) - int(np.sum(down & ~up))
    return int(np.sign(vote))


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
    bnd, sides = {}, {}
    for sid in tables:
        bnd[sid] = {}
        for sc in st.boundary_scenarios:
            if (sid, sc) in comp.boundaries:
                lab = f"boundary k_eq = {problem.scenarios[sc].k_eq[1]:g} N/m ({sc})"
                bnd[sid][lab] = b = comp.boundaries[(sid, sc)]
                sides[(sid, lab)] = _stable_side(problem, sid, sc, b) if sid not in slices else 0
    bdata = {f"boundary_{sid}_{sc}": b for (sid, sc), b in comp.boundaries.items()}
    sl = ("; " + "; ".join(slices.values())) if slices else ""
    drawn = [sc for sc in st.boundary_scenarios if any((sid, sc) in comp.boundaries for sid in tables)]
    marks = selection_marks(comp, selections)
    common = ("One colour scale for all panels (they compare structures); grey: unstable in "
              f"{', '.join(problem.stability_scenarios)}; stars: the selected designs (labelled with their rules); "
              "a parameter spanning two decades or more from a fine first step is on a log axis")
    c_cap = (f"Transparency maps: C over the parameter grid{cite(comp, 'Fig. 2')}{sl}. {common}; the colour scale "
             "starts at the 2nd percentile (C → −∞ towards the lower parameter bounds; lower values saturate). "
             "Data: <structure>/grid.parquet.")
    r_cap = (f"Conservative robustness maps: ρ at k_eq = {problem.robustness.k_eq:g} N/m{cite(comp, 'Fig. 4')}{sl}. "
             f"{common}"
             + (f"; lines: stability boundaries at the upper k_eq of {', '.join(drawn)}, ticked on their stable side"
                if drawn else "")
             + ". Data: <structure>/grid.parquet" + (" and the boundary CSVs." if bdata else "."))
    return {
        "transparency_maps": FigureData(c_cap, F.map_figure, (tables, names, units, labels, TRANSPARENCY_COST, None, marks)),
        "robustness_maps": FigureData(r_cap, F.map_figure, (tables, names, units, labels, VECTOR_MARGIN, bnd, marks, sides),
                                      bdata),
    }


_LINE_STYLES = ("solid", "dashed", "dotted", "dash-dotted")


def _cutoff_data(comp, lo: float | None, kind: str = "grid") -> dict[str, pd.DataFrame]:
    """``kind``-front designs with ρ ≥ ``lo`` of each structure, with ω_c at every cut-off stiffness."""
    out = {}
    for sid, g in comp.fronts(kind).items():
        d = (g if lo is None else g[g[VECTOR_MARGIN] >= lo]).copy()
        if d.empty:
            continue
        for k in comp.settings.cutoff_stiffness:
            d = add_cutoff(d, comp.problem, sid, k, F.cutoff_column(k))
        out[sid] = d
    return out


def _cutoff(comp, selections) -> dict[str, FigureData]:
    problem, st = comp.problem, comp.settings
    # ω_c against ρ from the cut-off rule's ρ_min upwards: the ε-front as lines (smooth: a continuous
    # optimum per level), the grid front as dots (its designs jump between grid cells: a staircase)
    rule_c = next((r for r in st.rules if r.cutoff_min_hz is not None), None)
    lo = rule_c.rho_min if rule_c and rule_c.rho_min is not None else None
    gdata = _cutoff_data(comp, lo, "grid")
    edata = _cutoff_data(comp, lo, "epsilon")
    lines = {sid: edata.get(sid, gdata.get(sid)) for sid in problem.structures if sid in edata or sid in gdata}
    if not lines:
        comp.notes["cutoff_vs_rho"] = "Cut-off ω_c against ρ: not drawn, no structure has a front."
        return {}
    ks = st.cutoff_stiffness
    sel_c = {}
    if rule_c is not None:
        for sid in lines:
            s = grid_selection(selections, rule_c.name, sid).copy()
            if len(s):
                s = add_cutoff(s, problem, sid, ks[0], F.cutoff_column(ks[0]))
            sel_c[sid] = s
    long = pd.concat([d.assign(structure=sid, front="epsilon" if sid in edata else "grid") for sid, d in lines.items()]
                     + [d.assign(structure=sid, front="grid") for sid, d in gdata.items() if sid in edata],
                     ignore_index=True)
    cols = ["structure", "front", *dict.fromkeys(n for sid in lines for n in problem.structures[sid].param_names),
            VECTOR_MARGIN, TRANSPARENCY_COST, *[F.cutoff_column(k) for k in ks]]
    styles = ", ".join(_LINE_STYLES[i % 4] for i in range(len(ks)))
    which = " of all ε-front and all grid-front designs" if lo is None else f" with ρ ≥ {lo:g}"
    grid_only = [sid for sid in lines if sid not in edata]
    cap = (f"Cut-off ω_c of T_disp against ρ{which}, at k_e = {', '.join(f'{k:g}' for k in ks)} N/m "
           f"({styles}{'' if not st.paper else '; paper Fig. 7'}): lines: the ε-front designs; dots: the grid-front "
           "designs (a staircase: they jump between grid cells)"
           + (f"; grid front only (no ε-front): {', '.join(grid_only)}" if grid_only else "")
           + "; gaps: the closed loop at that k_e is unstable (no ω_c)"
           + (f"; filled: designs selected by rule {rule_c.name}" if sel_c and any(len(v) for v in sel_c.values()) else "") + ".")
    args = (lines, ks, comp.labels(), sel_c, rule_c.cutoff_min_hz if rule_c else None, comp.styles(),
            {sid: gdata[sid] for sid in edata if sid in gdata})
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
    curves, styles = [], comp.styles()
    for sid, params, lab, _ in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        curves.append((lab, np.abs(spec.structure.impedance(s, th)[0]) / p_abs, styles.get(sid)))
    bode = pd.DataFrame({"f_hz": f_hz})
    for lab, dz, _ in curves:
        bode[lab] = dz
    tr = problem.transparency
    cap = ("Parasitic impedance |ΔZ| = |Z_c|/|P| of the selected designs (legend: rules, structure, "
           f"({', '.join(dict.fromkeys(n for sid, *_ in designs for n in problem.structures[sid].param_names))})); "
           "shaded: the band of the cost C; dash-dotted: the cost's reference Z_ref; the y-axis spans the curves up to twice "
           "the weight cut-off, where the designs differ (the CSV holds the whole range).")
    args = (curves, f_hz, (tr.f_min_hz, tr.f_max_hz), tr.weight_cutoff_hz, tr.z_ref)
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
