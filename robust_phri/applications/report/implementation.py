"""Section "Implementation" (the problem has an ``[implementation]`` table): the selected designs on the robot.

For each design a selection rule picked on a grid front
(:func:`~.selection.selected_designs`): every discretisation method at the
problem's rate, hold and delay, with ρ, C and stability of the implemented
loop beside the ideal (:func:`robust_phri.methods.implementation.verify`),
and the one ``auto`` chooses; and a figure of ρ of the implemented loop
against the order (refined Oustaloup N, at the problem's rate) and against
the rate (125 … 1000 Hz, N = 4, band up to 0.4 × rate) for the fractional
designs.  Each verification is one evaluation of the implemented loop (a few
ms), so the section costs well under a second for the paper problem.

:func:`implementation_data` computes the table and the figure (a part of
:func:`~.compute.compute_report`, timed there); :func:`render_implementation`
shows them (registered in :data:`~.sections.SECTIONS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ...methods.implementation import implement, realise, verify
from ...methods.implementation.implement import band_rad_s, implementation_settings
from ...methods.implementation.realise import DEFAULT_ORDERS
from ...methods.metrics import names
from .figure_data import FigureData
from .figures import new_figure
from .selection import selected_designs

__all__ = ["ImplementationData", "implementation_data", "implementation_figure", "implementation_table",
           "render_implementation", "ORDERS", "RATES_HZ"]

#: Orders N of the refined (and plain) Oustaloup filter in the figure.
ORDERS = (1, 2, 3, 4, 5, 6, 8)
#: Control rates of the figure [Hz].
RATES_HZ = (125.0, 250.0, 500.0, 1000.0)
#: Order of the rate sweep (refined Oustaloup N).
RATE_ORDER = 4

_FIGURE = "implementation_rho"


def _designs(comp, selections) -> list[tuple[str, dict, str, float]]:
    """(structure, params, label, α) of the selected designs that have a time-domain form."""
    out = []
    for sid, params, label, _ in selected_designs(comp, selections):
        st = comp.problem.structures[sid].structure
        if not st.has_time_domain_form or not all(math.isfinite(v) for v in params.values()):
            continue
        try:
            alpha = st.time_domain_form(params)[0]
        except (ValueError, KeyError):
            continue
        out.append((sid, params, label, float(alpha)))
    return out


def _methods(alpha: float, k_F: float) -> list[tuple[str, int | None]]:
    """(method, order) shown for a design of order α (order None: the method's own)."""
    if alpha == 1.0:
        return [(m, None) for m in ("euler", "backward_euler", "zoh", "tustin")]
    if k_F != 0.0:
        return []
    out = [("oustaloup", DEFAULT_ORDERS["oustaloup"])]
    if 0.0 < alpha < 1.0:
        out += [(m, DEFAULT_ORDERS[m]) for m in ("oustaloup_refined", "cfe", "cfe_al_alaoui")]
    return out + [("grunwald", DEFAULT_ORDERS["grunwald"])]


def _row(label, sid, method, order, filt, v, chosen) -> dict:
    return {"design": label, "structure": sid, "method": method, "order": order, "states": filt.n_states,
            "rho_ideal": v.ideal[names.VECTOR_MARGIN], names.VECTOR_MARGIN: v.implemented[names.VECTOR_MARGIN],
            "delta_rho": v.delta_rho, "delta_cost": v.delta_cost, names.STABLE: v.stable, "chosen": chosen}


def implementation_table(comp, selections) -> pd.DataFrame:
    """One row per (selected design, method) at the problem's rate; ``chosen``: the ``auto`` choice.

    Columns: ``design``, ``structure``, ``method``, ``order``, ``states``,
    ``rho_ideal``, ``vector_margin`` (implemented, NaN when unstable),
    ``delta_rho``, ``delta_cost``, ``stable`` (every stability scenario), ``chosen``.
    """
    problem = comp.problem
    s = implementation_settings(problem)
    band = band_rad_s(problem, s)
    rows = []
    for sid, params, label, alpha in _designs(comp, selections):
        st = problem.structures[sid].structure
        methods = _methods(alpha, st.time_domain_form(params)[3])
        if not methods:
            continue
        auto = implement(problem, sid, params, method="auto")
        ideal, shown = auto.verification.ideal, set()
        word = ("auto" if auto.within else "auto (best, outside the tolerances)" if auto.verification.stable
                else "auto (none stable)")
        for method, order in methods:
            filt = realise(st, params, method, s.sample_time, order, band)
            v = verify(problem, sid, params, filt, s.delay_samples, s.hold, ideal)
            is_auto = (filt.method, filt.order) == (auto.filter.method, auto.filter.order)
            shown.add((filt.method, filt.order))
            rows.append(_row(label, sid, method, filt.order, filt, v, word if is_auto else ""))
        if (auto.filter.method, auto.filter.order) not in shown:
            rows.append(_row(label, sid, auto.filter.method, auto.filter.order, auto.filter, auto.verification, word))
    return pd.DataFrame(rows)


def _sweeps(comp, selections) -> pd.DataFrame:
    """ρ of the implemented loop of each fractional design: against N at the problem's rate, against the rate."""
    problem = comp.problem
    s = implementation_settings(problem)
    rows = []
    for sid, params, label, alpha in _designs(comp, selections):
        if not 0.0 < alpha < 1.0:
            continue
        st = problem.structures[sid].structure
        ideal = None
        for method in ("oustaloup", "oustaloup_refined"):
            for n in ORDERS:
                v = verify(problem, sid, params, realise(st, params, method, s.sample_time, n, band_rad_s(problem, s)),
                           s.delay_samples, s.hold, ideal)
                ideal = v.ideal
                rows.append({"design": label, "sweep": "order", "method": method, "order": n, "rate_hz": s.rate_hz,
                             names.VECTOR_MARGIN: v.implemented[names.VECTOR_MARGIN],
                             "rho_ideal": ideal[names.VECTOR_MARGIN], names.STABLE: v.stable})
        for rate in RATES_HZ:
            sr = replace(s, rate_hz=rate)
            band = (band_rad_s(problem, s)[0], 2 * np.pi * 0.4 * rate)
            v = verify(problem, sid, params, realise(st, params, "oustaloup_refined", sr.sample_time, RATE_ORDER, band),
                       s.delay_samples, s.hold, ideal)
            rows.append({"design": label, "sweep": "rate", "method": "oustaloup_refined", "order": RATE_ORDER,
                         "rate_hz": rate, names.VECTOR_MARGIN: v.implemented[names.VECTOR_MARGIN],
                         "rho_ideal": ideal[names.VECTOR_MARGIN], names.STABLE: v.stable})
    return pd.DataFrame(rows)


def draw_implementation(sweeps: pd.DataFrame):
    """Two panels: ρ against the Oustaloup order N (plain dashed, refined solid), ρ against the rate; ideal ρ dotted."""
    fig = new_figure(figsize=(10.0, 5.0))
    ax_n, ax_r = fig.subplots(1, 2, sharey=True)
    handles = []
    for i, (label, d) in enumerate(sweeps.groupby("design", sort=False)):
        color = f"C{i}"
        for method, style in (("oustaloup", "--"), ("oustaloup_refined", "-")):
            o = d[(d["sweep"] == "order") & (d["method"] == method)]
            ax_n.plot(o["order"], o[names.VECTOR_MARGIN], style, marker="o", markersize=4, color=color)
        r = d[d["sweep"] == "rate"]
        handles += ax_r.semilogx(r["rate_hz"], r[names.VECTOR_MARGIN], "-", marker="o", markersize=4, color=color,
                                 label=label)
        for ax in (ax_n, ax_r):
            ax.axhline(float(d["rho_ideal"].iloc[0]), color=color, linestyle=":", linewidth=1)
    ax_n.set_xlabel("Oustaloup order N [-] (dashed: plain, solid: refined)")
    ax_n.set_ylabel("ρ of the implemented loop [-]")
    ax_r.set_xlabel(f"control rate [Hz] (refined, N = {RATE_ORDER})")
    ax_r.set_xticks(list(RATES_HZ), [f"{r:g}" for r in RATES_HZ])
    ax_r.minorticks_off()
    rows = (len(handles) + 1) // 2
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.045 * rows, 1, 1))
    return fig


@dataclass
class ImplementationData:
    """The section's table (:func:`implementation_table`) and figures (name → FigureData)."""

    table: pd.DataFrame
    figures: dict


def implementation_data(comp, selections) -> ImplementationData | None:
    """The section's data (None without an ``[implementation]`` table)."""
    if comp.problem.implementation is None:
        return None
    return ImplementationData(implementation_table(comp, selections), implementation_figure(comp, selections))


def implementation_figure(comp, selections) -> dict[str, FigureData]:
    """The figure of ρ against order and rate: nothing without ``[implementation]`` or a fractional design."""
    if comp.problem.implementation is None:
        return {}
    sweeps = _sweeps(comp, selections)
    if sweeps.empty:
        comp.notes[_FIGURE] = "No selected design of fractional order 0 < α < 1: no figure of ρ against order and rate."
        return {}
    s = comp.problem.implementation
    caption = (f"ρ of the implemented loop of the selected fractional designs (dotted: the ideal design). Left: "
               f"against the order N of the Oustaloup filter (dashed plain, solid refined) at {s.rate_hz:g} Hz; "
               f"right: refined N = {RATE_ORDER} against the control rate, band up to 0.4 × rate; hold "
               f"\"{s.hold}\", delay {s.delay_samples} periods.")
    return {_FIGURE: FigureData(caption, draw_implementation, (sweeps,), {_FIGURE: sweeps})}


def render_implementation(ctx) -> None:
    """The section (nothing without an ``[implementation]`` table)."""
    s = ctx.problem.implementation
    if s is None:
        return
    doc = ctx.doc
    doc.h(2, "Implementation")
    doc.p(f"Each design a selection rule picked on a grid front, discretised at the problem's control rate "
          f"{s.rate_hz:g} Hz (T = {1e3 / s.rate_hz:g} ms; {s.source or 'no source given'}), hold \"{s.hold}\", "
          f"computation delay {s.delay_samples} periods, fractional band "
          + (f"{s.band_hz[0]:g} – {s.band_hz[1]:g} Hz" if s.band_hz else "f_min/100 – 0.4 × rate")
          + ". ρ, C and stability of the implemented loop come from its exact discrete frequency response with the "
          "sampled-data model of `robust-phri implement` (valid below the Nyquist frequency), by the same evaluator "
          "as the ideal design. `chosen`: what `--method auto` picks, the cheapest realisation that is stable with "
          f"|Δρ| ≤ {s.rho_tolerance:g} and |ΔC| ≤ {s.cost_tolerance:g}. `order`: Oustaloup N, CFE n, "
          "Grünwald–Letnikov memory taps; `states`: the filter's states (taps).")
    f_top = max(ctx.problem.robustness.grid.f_max_hz, ctx.problem.transparency.f_max_hz)
    if f_top > s.rate_hz / 2:
        doc.p(f"The frequency grids reach {f_top:g} Hz, above the Nyquist frequency {s.rate_hz / 2:g} Hz: there the "
              "sampled-data model keeps only the fundamental (aliases ignored), which holds where the loop (G, H) "
              "rolls off below the Nyquist frequency.")
    table = ctx.data.get("implementation").table
    if table.empty:
        doc.p("No selected design with a time-domain form (Z_c = m_F s^α + b_F + k_F/s): nothing to implement.")
    else:
        ctx.table(table, "implementation")
    ctx.fig(_FIGURE)
