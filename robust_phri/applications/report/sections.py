"""The sections of the report: one ``render`` function each, listed in :data:`SECTIONS`.

A section renders precomputed data (:class:`~.compute.ReportData`) into the
document through a :class:`Context`; it writes nothing when it does not
apply.  A new section is one function ``render(ctx)`` plus one line in
:data:`SECTIONS` (or in the ``sections`` list given to
:func:`~.build.build_report`).  A section that raises is replaced by its
title and one-line reason, and named under "Failures".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import pandas as pd

from ...model.loop import Plant
from ...methods.fronts.selection import verdicts
from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings
from .results import Comparison, one_line
from .compute import FRONT_KINDS, ReportData
from .document import Document
from .figure_data import FigureData, cite
from .experiment import virtual_experiment_verdicts
from .implementation import render_implementation
from .plant_set import render_plant_set
from .reproduction import RESULTS

__all__ = ["Context", "Section", "SECTIONS", "render_sections"]


@dataclass
class Context:
    """What a section's ``render`` is given: the computed data, the document and the figures drawn."""

    data: ReportData
    doc: Document
    drawn: Mapping[str, FigureData]

    @property
    def comp(self) -> Comparison:
        return self.data.comp

    @property
    def problem(self) -> Problem:
        return self.data.comp.problem

    @property
    def settings(self) -> ReportSettings:
        return self.data.comp.settings

    def table(self, df: pd.DataFrame, name: str, dash: tuple[str, ...] = ()) -> None:
        """Show ``df``, written as ``data/<name>.csv`` with the report."""
        self.doc.table(df, f"data/{name}.csv", dash)

    def fig(self, name: str) -> None:
        """Show figure ``name``, or why it is not drawn."""
        comp = self.comp
        if name in self.drawn:
            self.doc.fig(f"figures/{name}.png", self.drawn[name].caption)
        elif name in comp.notes:
            self.doc.p(comp.notes[name])
        elif f"figure {name}" in comp.failures:
            self.doc.p(f"**Figure {name} failed**: {comp.failures[f'figure {name}']}")


@dataclass(frozen=True)
class Section:
    """A report section: its ``title`` (named when it fails) and ``render(ctx)``."""

    title: str
    render: Callable[[Context], None]


def render_problem(ctx: Context) -> None:
    """The problem as tables: plant, impedance bounds, grids and metric settings, structures, every setting."""
    problem, doc = ctx.problem, ctx.doc
    pt, st = ctx.data.get("problem_tables"), ctx.data.get("settings_table")
    doc.h(2, "Problem")
    if isinstance(problem.plant, Plant):
        doc.p(f"Rendered from the problem file `{problem.path}`. Plant P = G H; delays are input dead times.")
    else:
        doc.p(f"Rendered from the problem file `{problem.path}`. Plant P = G H given as frequency-response data: "
              "only P(jω) enters the metrics, so every frequency-domain result below is computed from the data; "
              "G, H and the dead time are not known separately, and the open-loop RHP pole count is as stated.")
    for key, title in (("plant", "Plant"), ("scenarios", "Impedance bounds per scenario"),
                       ("settings", "Frequency grids and metric settings"), ("structures", "Structures and parameter ranges")):
        doc.h(3, title)
        ctx.table(pt[key], f"problem_{key}")
    doc.h(3, "Settings")
    doc.p("Every setting that changes a number, with its value; \"(default)\": not in the problem file, the default used.")
    ctx.table(st, "settings")


def render_comparison(ctx: Context) -> None:
    """The Pareto figure and, per front kind, the verdicts, dominance, gaps and hypervolumes."""
    comp, doc, problem = ctx.comp, ctx.doc, ctx.problem
    doc.h(2, "Fair comparison")
    doc.p("Every structure is evaluated with the same plant, the same impedance bounds, the same frequency grids "
          "and metric settings, the same parameter bounds and grid resolution, and the same selection rules "
          "(applied after the fronts are computed). Fronts are compared through their lower envelopes "
          "C(ρ) = least C with margin ≥ ρ (piecewise linear between front points) on 4001 ρ values over the range "
          "all fronts share; crossings are located by linear interpolation.")
    ctx.fig("pareto_fronts")
    tables = ctx.data.get("comparison")
    for kind, what in zip(FRONT_KINDS, ("ε-constraint fronts", "grid fronts")):
        doc.h(3, f"Verdicts on the {what}")
        ct = tables[kind]
        if ct is None:
            doc.p(f"No structure has one of the {what}: nothing to compare.")
            continue
        doc.items(verdicts(ct["best"], comp.labels()) or ["(fewer than two fronts share a ρ range)"])
        ctx.table(ct["best"], f"best_{kind}")
        doc.p(f"Dominance intervals of each structure against {next(iter(problem.structures))} "
              "(`better` has the lower C in the interval; `max_gap` the largest C difference there):")
        ctx.table(ct["dominance"], f"dominance_{kind}")
        doc.p("Largest C gap between the envelopes of each pair:")
        ctx.table(ct["gaps"], f"gaps_{kind}")
        hv = ct["hypervolume"]
        if len(hv):
            doc.p(f"Hypervolume (area of the (C, ρ) region a front dominates) with the common reference point "
                  f"(C_ref, ρ_ref) = ({hv['c_ref'].iloc[0]:.4g}, {hv['rho_ref'].iloc[0]:.4g}), the largest C and smallest ρ "
                  "over all these fronts; larger is better:")
        ctx.table(hv, f"hypervolume_{kind}")


def render_maps(ctx: Context) -> None:
    """The transparency and robustness maps and the most robust design on each stability boundary."""
    comp, doc = ctx.comp, ctx.doc
    doc.h(2, "Transparency and robustness maps")
    for line in comp.notes.get("maps", []):
        doc.p(f"Map skipped: {line}.")
    for name in ("transparency_maps", "robustness_maps"):
        ctx.fig(name)
    bs = ctx.data.get("boundary_summary")
    if len(bs):
        doc.p("Most robust design on each stability boundary (ρ at the robustness corners): a design with a larger ρ "
              f"is stable at that k_eq for IOAC{cite(comp, 'Sec. III-E')}.")
        ctx.table(bs, "boundary_summary")


def render_selection(ctx: Context) -> None:
    """Each rule's design on the grid front and on the ε-front, and the figures of the selected designs."""
    comp, doc, settings = ctx.comp, ctx.doc, ctx.settings
    doc.h(2, "Design selection")
    if not settings.rules:
        doc.p("The problem has no selection rule (`[report.selection.<name>]`): no design is selected, so the figures "
              "of selected designs below are not drawn.")
    else:
        doc.p("Constraints are applied after the fact, in the order: stable, C ≤ C_max, ρ ≥ ρ_min, ω_c ≥ ω_c,min "
              "(ω_c computed for the front's designs at the rule's k_e); then the rule's objective is optimised "
              "(maximise ρ, ties to lower C; or minimise C, ties to higher ρ). The first constraint that leaves no design "
              "is named in `note`. Each rule is applied to the grid front"
              + (" (the paper's tables come from its grid; this is the front the reproduction section checks)" if settings.paper else "")
              + " and to the ε-front (continuous parameters). `stable_<scenario>`: the selected design's closed-loop "
              "verdict in each stability scenario. `cutoff_hz`: ω_c of T_disp at the rule's k_e; — where that closed "
              "loop is unstable (the reason in `note`). `w_min`–`w_max`: the weights at which the weighted-sum scan "
              "picks the selected grid design.")
    for rule in settings.rules:
        doc.h(3, rule.title)
        if rule.name not in ctx.data.selections:
            doc.p(f"**Selection failed**: {comp.failures.get(f'selection {rule.name}', 'unknown error')}")
            continue
        for kind in ("grid", "epsilon"):
            t = ctx.data.selections[rule.name][kind]
            if kind == "epsilon":
                t = t.drop(columns=[c for c in t if c.startswith("w_")])
            doc.p(f"On the {'grid front' if kind == 'grid' else 'ε-front'}:")
            ctx.table(t, f"selection_{rule.name}_{kind}", dash=("cutoff_hz",))
    for name in ("cutoff_vs_rho", "parasitic_impedance", "nyquist"):
        ctx.fig(name)


def render_box(ctx: Context) -> None:
    """Corners vs the exact box (nothing when the problem already uses the box, or has no front)."""
    box = ctx.data.get("box")
    if box.empty:
        return
    doc = ctx.doc
    doc.h(2, "Corners vs the exact worst case over the impedance box")
    doc.p(("The paper's ρ" if ctx.settings.paper else "The corner ρ")
          + " is the minimum of |1 + L| over the four (m_eq, b_eq) corners at the robustness stiffness, "
          "and its stability is checked at the scenario's corners. Here every design of each front is re-evaluated "
          "with `worst_case = \"box\"`: ρ is the exact distance from 0 of the value set of 1 + L over the whole "
          "(m_eq, b_eq) box (a zonotope per frequency), and stability needs 0 outside the value set over the whole "
          "stability box along the contour (zero exclusion). `rho_diff_max` is the largest corner ρ − box ρ on the "
          "front and `at_*` the design where it occurs; `stability_disagree` counts designs whose verdicts differ.")
    ctx.table(box, "box_vs_corners")


def render_order(ctx: Context) -> None:
    """Section "Optimal fractional order" (``[report.optimal_order]``): α*(ρ) from the free-α ε-front, the α sweep and the grid check."""
    if ctx.settings.optimal_order is None:
        return
    r, doc = ctx.data.get("order"), ctx.doc
    st, levels, base = r.study, r.levels, r.settings.base
    alphas, grid_alphas = r.settings.alphas, r.settings.grid_alphas
    sm = st.summary
    ref = sm["reference_alpha"]
    n_m, n_b = st.grid.n
    dm, db = st.grid.steps
    bound = "".join(f", {b.split('=')[0]} on its {b.split('=')[1]} bound" for b in sm["at_on_bound"].split(", ") if b)
    doc.h(2, "Optimal fractional order")
    doc.p(f"Which order α of FOAC (Z_c = m_F s^α + b_F, (m_F, b_F) ranges of `{base}`) gives the lowest transparency cost C "
          f"at each robustness level ρ = {levels[0]:g} … {levels[-1]:g}? Three independent answers: (1) the exact ε-front of "
          f"FOAC with fixed α (convex-concave procedure) for α = {alphas[0]:g}, {alphas[1]:g}, …, {alphas[-1]:g}, and at each "
          f"level the α of lowest C (the envelope); (2) the ε-front of `foac-free-alpha`, α a design variable (sequential convex "
          f"programming with a second-order correction), each level started from the sweep's best design and from the previous "
          f"level's optimum; (3) no optimiser: every α = {grid_alphas[0]:g}, {grid_alphas[1]:g}, …, {grid_alphas[-1]:g} on a "
          f"{n_m} × {n_b} (m_F, b_F) grid (steps {dm:.3g}, {db:.3g}) and at each level the best stable grid design with ρ ≥ ε. "
          "Every design is verified by the evaluator (ρ, C, stability as `evaluate` reports them).")
    doc.p(f"**Answer.** At ρ = {sm['at_epsilon']:g} the optimal order is α* = {sm['at_alpha']:.3f} (m_F = {sm['at_m_F']:.4g}, "
          f"b_F = {sm['at_b_F']:.4g}{bound}) with C = {sm['at_cost']:.2f}, against C = {sm['at_cost_reference']:.2f} for "
          f"α = {ref:g}: a gain of {sm['at_gain']:.2f}. Over ρ = {levels[0]:g} … {levels[-1]:g}, α* lies in "
          f"[{sm['alpha_min']:.3f}, {sm['alpha_max']:.3f}] and the gain over α = {ref:g} in "
          f"[{sm['gain_min']:.2f}, {sm['gain_max']:.2f}] (mean {sm['gain_mean']:.2f}); the free-α front is below the "
          f"α-sweep envelope by up to {sm['gain_over_sweep_max']:.3f} (α between the swept orders). "
          f"{sm['n_failed']} of {sm['n_levels']} free-α levels failed.")
    lo, hi = sm["grid_minus_sweep_min"], sm["grid_minus_sweep_max"]
    side = ("never below it: the ε-fronts are optimal for their α, and the excess is the grid's step" if lo >= -1e-6
            else f"**below it by up to {-lo:.3g}: an ε-front missed its optimum there**")
    fg = sm["free_minus_grid_max"]
    doc.p(f"**Grid check.** At every swept α and level the grid's best C exceeds the exact ε-front's by "
          f"{lo:.3g} … {hi:.3g} ({side}). The free-α front is "
          + (f"below the grid envelope over the finer α list at every level (by at least {-fg:.3g})" if fg <= 0
             else f"at most {fg:.3g} above the grid envelope over the finer α list")
          + f", and the grid's α* (`alpha_grid`) differs from the free-α front's by at most "
          f"{sm['alpha_grid_minus_free_max']:.3f} (grid α step {sm['grid_alpha_step']:.3g}).")
    on = st.free.loc[st.free["on_bound"] != "", ["epsilon", "on_bound"]]
    if not on.empty:
        groups = on.groupby("on_bound", sort=False)["epsilon"]
        doc.p("**Range-limited.** The optimum sits on a parameter range bound: "
              + "; ".join(f"{b.replace('=', ' on its ')} bound at ρ = {', '.join(f'{e:g}' for e in eps)}" for b, eps in groups)
              + ". There a wider range would lower C further; α* is the best order within the problem's ranges.")
    doc.h(3, "α*(ρ) from the free-α ε-front")
    ctx.table(st.free, "optimal_order_free")
    doc.h(3, "Fronts: fixed α, the α-sweep envelope, the free-α front and the grid envelope")
    ctx.table(st.fronts, "optimal_order_fronts")
    doc.h(3, "α sweep (fixed-α ε-fronts) and grid envelope")
    ctx.table(st.sweep.table, "optimal_order")
    ctx.table(st.grid.table, "optimal_order_grid")
    ctx.fig("optimal_order")


def render_experiment(ctx: Context) -> None:
    """The virtual experiment (nothing when the problem has no ``[simulation]`` table)."""
    if ctx.problem.simulation is None:
        return
    from ...methods.simulation import METRIC_UNITS

    ex, doc = ctx.data.get("experiment"), ctx.doc
    paper = bool(ctx.settings.paper)
    title = "Virtual experiment" + (" (paper Sec. IV)" if paper else "")
    sim = ex.simulation
    if ex.skipped is not None:
        doc.h(2, title)
        doc.p(f"**Skipped** ({ex.skipped}). The time-domain simulation needs "
              "G and H as transfer functions with their dead times; no model is fitted to the data here.")
        return
    table = ex.table
    doc.h(2, title)
    doc.p(f"Time-domain simulation of the two-stage spring task: spring 1 k1 = {sim.k1:g} N/m from x = 0, spring 2 "
          f"k2 = {sim.k2:g} N/m beyond {sim.engage_mm:g} mm; the cursor ramps at {sim.speed_mm_s:g} mm/s to "
          f"{sim.target_mm:g} mm (ramp phase, {sim.ramp_s:g} s), then holds for {sim.hold_s:g} s. Loop" + (" of Fig. 1" if paper else "") + ": "
          "F_int = F_h − F_e → H → Y → v_ref → G e^(−Ts) → v, x = ∫v. Human model (an assumption"
          + ("; the paper has none" if paper else "") + "): "
          f"F_h = {'F_e(x_ref) + ' if sim.feedforward else ''}k_h (x_ref − x) + b_h (v_c − v) − m_h a with "
          f"m_h = {sim.m_h:g} kg, b_h = {sim.b_h:g} N s/m, k_h = {sim.k_h:g} N/m (inside the {sim.human_scenario} "
          f"bounds), so k_eq = {sim.k_h + sim.k1:g} … {sim.k_h + sim.k1 + sim.k2:g} N/m. Numerics: step "
          f"dt = {sim.dt:g} s, plant dead time as an exact delay buffer, G and H discretised exactly (zero-order hold), "
          f"s^α by Grünwald–Letnikov with {sim.gl_memory_s:g} s of memory (full memory for the "
          f"{sim.duration_s:g} s trial). Metrics" + (" as the paper defines them" if paper else "") + ": means of |F_int|, |F_h| over the ramp, "
          "E_int and W_h = ∫ F_h v dt over the trial, FFT peak amplitudes (mean removed) in the hold phase. Units: "
          + ", ".join(f"{k} [{u}]" for k, u in METRIC_UNITS.items()) + ".")
    if not len(table):
        doc.p("No designs to simulate (neither `[simulation].designs` nor a selection).")
        return
    doc.items(virtual_experiment_verdicts(table, paper=paper))
    ctx.table(table, "virtual_experiment")
    for name in ex.figures:
        ctx.fig(name)


def render_reproduction(ctx: Context) -> None:
    """Every published number beside ours (nothing without ``[report] published``)."""
    settings, doc = ctx.settings, ctx.doc
    published = settings.published_data
    if published is None:
        return
    rep = ctx.data.get("reproduction")
    doc.h(2, "Reproduction of the published numbers")
    doc.p(f"Published values from `{settings.published.name}` ({published.get('source', {}).get('citation', '')}) "
          "beside ours. `paper`: what the paper states, as stated (a bound as a bound, checked as the inequality; "
          "— where it states no number); `reference`: the number ours is compared with, `reference_from`: the paper's, "
          "or which of ours (e.g. an independent T_disp, a count of designs). "
          "`known gap`: a documented discrepancy of the reference model, not counted as a failure.")
    n = {res: int((rep["result"] == res).sum()) for res in RESULTS}
    doc.p(f"**{n['pass']} pass, {n['FAIL']} fail, {n['known gap']} known gap.**")
    ctx.table(rep, "reproduction")


#: The sections of the report, in order.  A section may write nothing (not asked for, or not applicable).
SECTIONS: list[Section] = [
    Section("Problem", render_problem),
    Section("Plant models", render_plant_set),
    Section("Fair comparison", render_comparison),
    Section("Transparency and robustness maps", render_maps),
    Section("Design selection", render_selection),
    Section("Corners vs the exact worst case over the impedance box", render_box),
    Section("Optimal fractional order", render_order),
    Section("Virtual experiment", render_experiment),
    Section("Implementation", render_implementation),
    Section("Reproduction of the published numbers", render_reproduction),
]




def render_sections(ctx: Context, sections: Sequence[Section] | None = None) -> None:
    """Render ``sections`` (default :data:`SECTIONS`) into ``ctx.doc``.

    A section that raises leaves only its title and one-line reason, recorded
    in ``ctx.comp.failures`` as ``section <title>``.
    """
    doc = ctx.doc
    for section in SECTIONS if sections is None else sections:
        n = len(doc.blocks)
        try:
            section.render(ctx)
        except Exception as exc:  # a failing section never loses the others
            del doc.blocks[n:]
            msg = one_line(exc)
            ctx.comp.failures[f"section {section.title}"] = msg
            doc.h(2, section.title)
            doc.p(f"**This section failed**: {msg}")
