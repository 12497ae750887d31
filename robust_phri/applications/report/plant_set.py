"""Report section "Plant models" of a plant set: the models, the robust front beside each model's own, and the
selected designs on every model (Nyquist and |ΔZ| per model).

Only for a problem with several plant models (``[plants.*]``).  The robust
ε-front is the run's; each model's own ε-front is computed here at up to
:data:`MAX_LEVELS` of the robust front's levels (a single-model front is a
fraction of a second per level).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ...model.loop import Plant, equivalent_impedance
from ...methods.epsilon import epsilon_front
from ...methods.metrics.names import CUTOFF_HZ, STABLE, TRANSPARENCY_COST, VECTOR_MARGIN
from .figure_data import FigureData
from .figures import new_figure, nyquist_frame
from .results import Comparison
from .selection import selected_designs
from .styles import EXTRA_COLORS, PALETTE

__all__ = ["PlantSetData", "plant_set_data", "models_table", "render_plant_set", "single_model_levels", "MAX_LEVELS"]

#: Most levels of each single-model ε-front of the figure (evenly over the robust front's levels).
MAX_LEVELS = 20
#: Label of the robust front (over every model) in the tables and figures.
ROBUST = "(all models)"


@dataclass
class PlantSetData:
    """The section's tables and figures.

    Attributes
    ----------
    models : DataFrame
        ``model``, ``nominal`` (bool), ``kind``, ``delay_s`` (G + H dead time
        [s], empty for data), ``rhp_poles``, ``description``.
    fronts : DataFrame
        ``structure``, ``model`` (or ``"(all models)"``), ``epsilon``,
        ``transparency_cost`` [-] (C as the robust problem measures it: of
        the nominal or worst model), ``vector_margin`` [-] (of that model
        alone), ``stable``, ``model_transparency_cost`` [-] (the model's own
        C; empty on the robust rows).
    selected : DataFrame
        Each selected design on each model: ``design``, ``structure``,
        ``model``, ``stable``, ``vector_margin`` [-], ``transparency_cost``
        [-], ``cutoff_hz`` [Hz] (at the problem's selection stiffness).
    figures : dict name → FigureData
    """

    models: pd.DataFrame
    fronts: pd.DataFrame
    selected: pd.DataFrame
    figures: dict = field(default_factory=dict)


def models_table(problem) -> pd.DataFrame:
    """One row per plant model (see :class:`PlantSetData`)."""
    rows = []
    for name, plant in problem.plant_models.items():
        tf = isinstance(plant, Plant)
        rows.append({"model": name, "nominal": name == problem.nominal_model,
                     "kind": "transfer functions" if tf else "frequency-response data",
                     "delay_s": plant.G.delay + plant.H.delay if tf else np.nan,
                     "rhp_poles": int(plant.rhp_poles()), "description": problem.model_descriptions.get(name, "")})
    return pd.DataFrame(rows)


def single_model_levels(comp: Comparison) -> dict[str, list[float]]:
    """Structure → the levels of each model's own ε-front (up to :data:`MAX_LEVELS` of the robust front's)."""
    robust = comp.fronts("epsilon")
    return {sid: _levels(robust[sid]) for sid in comp.problem.structures if sid in robust and len(robust[sid])}


def _levels(front: pd.DataFrame) -> list[float]:
    eps = np.sort(front["epsilon"].dropna().unique()) if "epsilon" in front else np.array([])
    if eps.size > MAX_LEVELS:
        eps = eps[np.unique(np.linspace(0, eps.size - 1, MAX_LEVELS).round().astype(int))]
    return [float(e) for e in eps]


def _fronts(comp: Comparison, progress=None) -> pd.DataFrame:
    problem = comp.problem
    robust = comp.fronts("epsilon")
    sids = [sid for sid in problem.structures if sid in robust and len(robust[sid])]
    parts = [pd.DataFrame({"structure": sid, "model": ROBUST, "epsilon": robust[sid]["epsilon"],
                           TRANSPARENCY_COST: robust[sid][TRANSPARENCY_COST],
                           VECTOR_MARGIN: robust[sid][VECTOR_MARGIN], STABLE: robust[sid][STABLE]}) for sid in sids]
    todo = [(sid, m) for sid in sids for m in problem.plant_models]
    for i, (sid, m) in enumerate(todo):
        if progress is not None:
            progress(i, len(todo))
        f = epsilon_front(problem.model_problem(m), sid, levels=_levels(robust[sid])).to_frame()
        # C as the robust problem measures it (the nominal or worst model's): the models' own C differ
        # from it by a design-independent constant, so the single-model front is the same design set,
        # and only on one objective are the fronts comparable (the robust one at or above each)
        theta = f[list(problem.structure(sid).param_names)].to_numpy(float)
        cost = problem.evaluator(sid).transparency_cost(theta) if len(theta) else np.empty(0)
        parts.append(pd.DataFrame({"structure": sid, "model": m, "epsilon": f["epsilon"],
                                   TRANSPARENCY_COST: cost, VECTOR_MARGIN: f[VECTOR_MARGIN], STABLE: f[STABLE],
                                   "model_transparency_cost": f[TRANSPARENCY_COST]}))
    if progress is not None:
        progress(len(todo), len(todo))
    cols = ["structure", "model", "epsilon", TRANSPARENCY_COST, VECTOR_MARGIN, STABLE]
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    # the robust rows first, then per structure its models (the order the figure and the CSV read in)
    order = {sid: k for k, sid in enumerate(sids)}
    return out.sort_values("structure", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)


def _selected(comp: Comparison, designs) -> pd.DataFrame:
    problem = comp.problem
    rows = []
    for sid, params, lab, _ in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        ev = problem.evaluator(sid)
        per = ev.evaluate_models(th)
        wc = ev.cutoff_by_model(th, problem.selection_stiffness)
        for m, r in per.items():
            rows.append({"design": lab, "structure": sid, "model": m, STABLE: bool(r[STABLE][0]),
                         VECTOR_MARGIN: float(r[VECTOR_MARGIN][0]), TRANSPARENCY_COST: float(r[TRANSPARENCY_COST][0]),
                         CUTOFF_HZ: float(wc[m][0])})
    return pd.DataFrame(rows, columns=["design", "structure", "model", STABLE, VECTOR_MARGIN, TRANSPARENCY_COST,
                                       CUTOFF_HZ])


def _model_colors(models) -> dict[str, str]:
    colors = list(PALETTE[:-2]) + list(EXTRA_COLORS)  # no black (the robust front), no yellow
    return {m: colors[i % len(colors)] for i, m in enumerate(models)}


def _frequencies(problem, n: int = 401) -> np.ndarray:
    """0.01–100 Hz within every measured model's data range [Hz]."""
    lo, hi = 1e-2, 1e2
    for p in problem.plant_models.values():
        a, b = getattr(p, "frequency_range_hz", (lo, hi))
        lo, hi = max(lo, a), min(hi, b)
    return np.logspace(math.log10(lo), math.log10(hi), n)


def fronts_figure(fronts: pd.DataFrame, labels: dict, colors: dict):
    """C against ρ per structure: the robust ε-front (black) and each model's own ε-front."""
    sids = list(dict.fromkeys(fronts["structure"]))
    fig = new_figure(figsize=(4.6 * len(sids), 4.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(sids), squeeze=False)[0])
    for ax, sid in zip(axes, sids):
        f = fronts[fronts["structure"] == sid]
        for m, g in f.groupby("model", sort=False):
            g = g[g[STABLE].astype(bool)].sort_values(VECTOR_MARGIN)
            robust = m == ROBUST
            ax.plot(g[VECTOR_MARGIN], g[TRANSPARENCY_COST], color="k" if robust else colors.get(m, "0.5"),
                    lw=2.4 if robust else 1.1, ls="-" if robust else "--", label=m, zorder=3 if robust else 2)
        ax.set_title(labels.get(sid, sid), fontsize=10)
        ax.set_xlabel("vector margin ρ [-]")
        ax.set_ylabel("transparency cost C [-]")
        ax.grid(True, alpha=0.3)
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 4), fontsize=8)
    return fig


def nyquist_models_figure(panels, colors: dict):
    """Per selected design: L of each model at its worst robustness corner, and the circle |1 + L| = ρ."""
    n = len(panels)
    cols = min(n, 3)
    fig = new_figure(figsize=(4.3 * cols, 4.1 * math.ceil(n / cols)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(math.ceil(n / cols), cols, squeeze=False).ravel())
    t = np.linspace(0, 2 * np.pi, 400)
    for ax, (lab, rho, curves) in zip(axes, panels):
        for m, corner, L in curves:
            ax.plot(L.real, L.imag, color=colors.get(m, "0.5"), lw=1.2, label=m)
            ax.plot(L.real, -L.imag, color=colors.get(m, "0.5"), lw=0.5, ls=":")
        if np.isfinite(rho):
            ax.plot(-1 + rho * np.cos(t), rho * np.sin(t), "k--", lw=1, label="|1 + L| = ρ over all models")
        nyquist_frame(ax, lab, 8)
    for ax in axes[n:]:
        ax.set_visible(False)
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 4), fontsize=8)
    return fig


def impedance_models_figure(panels, f_hz, band_hz, z_ref, colors: dict):
    """Per selected design: the parasitic impedance |ΔZ| = |Z_c|/|P_m| of each model."""
    n = len(panels)
    cols = min(n, 3)
    fig = new_figure(figsize=(4.3 * cols, 3.8 * math.ceil(n / cols)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(math.ceil(n / cols), cols, squeeze=False).ravel())
    for ax, (lab, curves) in zip(axes, panels):
        for m, dz in curves:
            ax.loglog(f_hz, dz, color=colors.get(m, "0.5"), lw=1.2, label=m)
        ax.axvspan(*band_hz, color="0.94", zorder=0)
        ax.axhline(z_ref, color="k", ls="-.", lw=1, label=f"Z_ref = {z_ref:g} N s/m")
        ax.set_title(lab, fontsize=8)
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel("|ΔZ| = |Z_c|/|P_m| [N s/m]")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 4), fontsize=8)
    return fig


def _design_figures(comp: Comparison, designs, colors) -> dict[str, FigureData]:
    problem = comp.problem
    g = problem.robustness.grid
    omega = 2 * np.pi * np.logspace(math.log10(g.f_min_hz), math.log10(g.f_max_hz), 401)
    s = 1j * omega
    corners = problem.robustness_corners()
    f_hz = _frequencies(problem)
    s_b = 2j * np.pi * f_hz
    nyq, imp, rows, bode = [], [], [], pd.DataFrame({"f_hz": f_hz})
    for sid, params, lab, _ in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        zc, zc_b = spec.structure.impedance(s, th)[0], spec.structure.impedance(s_b, th)[0]
        r = problem.evaluator(sid).evaluate(th)
        curves, dzs = [], []
        for m, plant in problem.plant_models.items():
            Ls = [plant(s) * equivalent_impedance(s, *c) / zc for c in corners]
            j = int(np.argmin([np.min(np.abs(1 + L)) for L in Ls]))  # the model's worst corner on this grid
            curves.append((m, corners[j], Ls[j]))
            rows.append(pd.DataFrame({"design": lab, "model": m, "m_eq": corners[j][0], "b_eq": corners[j][1],
                                      "k_eq": corners[j][2], "omega": omega, "re_L": Ls[j].real, "im_L": Ls[j].imag}))
            dz = np.abs(zc_b) / np.abs(plant(s_b))
            dzs.append((m, dz))
            bode[f"{lab} | {m}"] = dz
        nyq.append((lab, float(r[VECTOR_MARGIN][0]), curves))
        imp.append((lab, dzs))
    tr = problem.transparency
    cap_n = ("Nyquist plots of L = P_m Z_eq / Z_c of the selected designs, one curve per plant model at that model's "
             "worst robustness corner (dotted: negative frequencies); dashed circle: |1 + L| = ρ around −1, with ρ the "
             "design's margin over all models: the worst model's curve touches it.")
    cap_i = ("Parasitic impedance |ΔZ| = |Z_c|/|P_m| of the selected designs on each plant model; shaded: the band of "
             "the cost C; dash-dotted: Z_ref. The models' curves differ by the plant alone (same Z_c).")
    return {
        "plant_set_nyquist": FigureData(cap_n, nyquist_models_figure, (nyq, colors),
                                        {"plant_set_nyquist": pd.concat(rows, ignore_index=True)}),
        "plant_set_impedance": FigureData(cap_i, impedance_models_figure,
                                          (imp, f_hz, (tr.f_min_hz, tr.f_max_hz), tr.z_ref, colors),
                                          {"plant_set_impedance": bode}),
    }


def plant_set_data(comp: Comparison, selections, progress=None, fronts: pd.DataFrame | None = None) -> PlantSetData | None:
    """The section's data (None for a problem with one plant model); ``fronts``: the fronts table stored earlier."""
    problem = comp.problem
    if not problem.is_plant_set:
        return None
    colors = _model_colors(problem.plant_models)
    if fronts is None:
        fronts = _fronts(comp, progress)
    designs = selected_designs(comp, selections)
    figures = {}
    if len(fronts):
        over = "nominal" if problem.cost_over == "nominal" else "worst"
        cap = ("ε-constraint fronts: the robust front over all plant models (black) beside each model's own front "
               f"(dashed, at up to {MAX_LEVELS} of the robust front's levels: ρ ≥ ε on that model alone), every C "
               f"measured as the robust problem's ({over} model's C; the models' own C differ from it by a "
               "design-independent constant, in the CSV). The robust front lies at or above every model's: its "
               "feasible set is the intersection of theirs.")
        figures["plant_set_fronts"] = FigureData(cap, fronts_figure, (fronts, comp.labels(), colors),
                                                 {"plant_set_fronts": fronts})
    if designs:
        figures.update(_design_figures(comp, designs, colors))
    else:
        comp.notes["plant_set_nyquist"] = ("Nyquist and |ΔZ| plots per plant model of the selected designs: not drawn, "
                                           "no rule selected a design on a grid front.")
    return PlantSetData(models_table(problem), fronts, _selected(comp, designs), figures)


def render_plant_set(ctx) -> None:
    """Section "Plant models" (nothing for one plant model)."""
    data = ctx.data.get("plant_set")
    if data is None:
        return
    problem, doc = ctx.problem, ctx.doc
    doc.h(2, "Plant models")
    over = ("the nominal model's" if problem.cost_over == "nominal" else
            "the worst model's (the models' C differ by a design-independent constant: one model is the worst for "
            "every design)")
    doc.p(f"The design must hold for {len(problem.plant_models)} plant models (nominal: `{problem.nominal_model}`). "
          "Every ρ, stability verdict and ω_c in this report is over all of them: ρ is the smallest over the models "
          "(and their corners), a design is stable only when it is stable for every model in every stability scenario, "
          f"ω_c is the lowest over the models; C is {over} C. Figures of single designs elsewhere in the report "
          "(Nyquist, |ΔZ|) show the nominal model; those below show every model.")
    ctx.table(data.models, "plant_models", dash=("delay_s",))
    ctx.fig("plant_set_fronts")
    if len(data.selected):
        doc.p("The selected designs on each model alone (ρ, C, stability and ω_c of that model; the design's ρ and "
              "ω_c over the set are the worst of these):")
        ctx.table(data.selected, "plant_set_selected", dash=("cutoff_hz", "vector_margin"))
    for name in ("plant_set_nyquist", "plant_set_impedance"):
        ctx.fig(name)

