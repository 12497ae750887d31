"""Figures of the comparison report: each draws precomputed data (no computation, no file I/O here).

Every function returns a :class:`matplotlib.figure.Figure` made without
pyplot, with its own Agg canvas: no global backend is chosen or needed, and
nothing is registered with pyplot (so nothing has to be closed).  The caller
saves it.  Axis labels carry units; ε-fronts are lines, grid and
weighted-sum fronts markers, selected designs filled markers.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...methods.metrics.names import TRANSPARENCY_COST, VECTOR_MARGIN

__all__ = ["pareto_figure", "map_figure", "cutoff_figure", "bode_figure", "nyquist_figure", "order_figure",
           "experiment_figure", "cutoff_column", "new_figure", "COLORS"]

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]
_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def new_figure(**options) -> Figure:
    """A :class:`~matplotlib.figure.Figure` (``options`` as its constructor's) on its own Agg canvas."""
    fig = Figure(**options)
    FigureCanvasAgg(fig)
    return fig


def pareto_figure(
    fronts: Mapping[str, Mapping[str, pd.DataFrame]],
    labels: Mapping[str, str],
    selected: Mapping[str, pd.DataFrame] | None = None,
    cost_max: float | None = None,
    rho_min: float | None = None,
) -> Figure:
    """Pareto fronts of all structures in the (ρ, C) plane (paper Figs. 5–6).

    Parameters
    ----------
    fronts : mapping structure → {"grid": df, "weighted_sum": df, "epsilon": df}
        Any of the three may be missing.
    labels : mapping structure → legend label
    selected : mapping structure → DataFrame of selected designs (filled markers)
    cost_max, rho_min : float, optional
        Constraint lines (dashed).
    """
    fig = new_figure(figsize=(8.0, 5.5), layout="constrained")
    ax = fig.subplots()
    for i, (sid, fr) in enumerate(fronts.items()):
        c = _color(i)
        g = fr.get("grid")
        if g is not None and len(g):
            ax.plot(g[VECTOR_MARGIN], g[TRANSPARENCY_COST], ".", ms=2.5, color=c, alpha=0.5,
                    label=f"{labels[sid]}: grid front")
        ws = fr.get("weighted_sum")
        if ws is not None and len(ws):
            u = ws.drop_duplicates([TRANSPARENCY_COST, VECTOR_MARGIN])
            ax.plot(u[VECTOR_MARGIN], u[TRANSPARENCY_COST], _MARKERS[i % 8], mfc="none", ms=5, color=c,
                    label=f"{labels[sid]}: weighted sum")
        e = fr.get("epsilon")
        if e is not None and len(e):
            e = e[np.isfinite(e[TRANSPARENCY_COST]) & np.isfinite(e[VECTOR_MARGIN])].sort_values(VECTOR_MARGIN)
            ax.plot(e[VECTOR_MARGIN], e[TRANSPARENCY_COST], "-", lw=1.6, color=c, label=f"{labels[sid]}: ε-front")
        if selected and sid in selected and len(selected[sid]):
            s = selected[sid]
            ax.plot(s[VECTOR_MARGIN], s[TRANSPARENCY_COST], _MARKERS[i % 8], ms=9, color=c, mec="k",
                    label=f"{labels[sid]}: selected", zorder=5)
    if cost_max is not None:
        ax.axhline(cost_max, ls="--", color="0.3", lw=1)
        ax.annotate(f"C = {cost_max:g}", (0.01, cost_max), xycoords=("axes fraction", "data"),
                    va="bottom", fontsize=8, color="0.3")
    if rho_min is not None:
        ax.axvline(rho_min, ls="--", color="0.3", lw=1)
        ax.annotate(f"ρ = {rho_min:g}", (rho_min, 0.98), xycoords=("data", "axes fraction"), ha="right",
                    va="top", rotation=90, fontsize=8, color="0.3")
    ax.set_xlabel("conservative vector margin ρ [-]")
    ax.set_ylabel("transparency cost C [-]")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # no front at all: nothing to label
        ax.legend(fontsize=7, ncol=2, loc="upper left")
    return fig


def _panel_grid(n: int, width: float = 5.0, height: float = 4.0, max_cols: int = 2):
    ncol = min(n, max_cols)
    nrow = int(np.ceil(n / ncol))
    fig = new_figure(figsize=(width * ncol, height * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def map_figure(
    tables: Mapping[str, pd.DataFrame],
    param_names: Mapping[str, Sequence[str]],
    param_units: Mapping[str, Sequence[str]],
    labels: Mapping[str, str],
    value: str,
    boundaries: Mapping[str, Mapping[str, pd.DataFrame]] | None = None,
) -> Figure:
    """Transparency (C) or conservative robustness (ρ) maps over the parameter grid (Figs. 2, 4).

    Parameters
    ----------
    tables : mapping structure → scan rows over two parameters (the first two of
        ``param_names``; any others constant: a slice, see
        :func:`robust_phri.applications.report.map_tables`)
    value : {"transparency_cost", "vector_margin"}
        ρ is NaN (white) where the design is unstable in the stability scenario.
    boundaries : mapping structure → {legend label → :func:`robust_phri.methods.scan.stability_boundary` table}
        Drawn as dots (black, then grey, ...).
    """
    fig, axes = _panel_grid(len(tables))
    what = "transparency cost C [-]" if value == TRANSPARENCY_COST else "conservative ρ [-]"
    cmap = "viridis" if value == TRANSPARENCY_COST else "magma"
    # bright markers: the boundaries lie in the dark (low-ρ) part of the colour map
    styles = [dict(color="lime", marker="o", s=3), dict(color="cyan", marker="x", s=6), dict(color="white", marker="+", s=6)]
    for ax, (sid, t) in zip(axes, tables.items()):
        p0, p1 = param_names[sid][:2]
        others = [n for n in param_names[sid][2:] if t[n].nunique() > 1]
        if others:
            raise ValueError(f"map of {sid}: {', '.join(others)} not fixed (a map shows two parameters; pass a slice)")
        # pivot, not reshape: the rows may come in any order
        grid = t.pivot(index=p0, columns=p1, values=value).sort_index().sort_index(axis=1)
        a0, a1 = grid.index.to_numpy(float), grid.columns.to_numpy(float)
        z = grid.to_numpy(float)
        # C → −∞ towards m_F, b_F → 0: a colour scale from the 2nd percentile keeps the contrast
        # where the designs are (lower values saturate, shown by the colour bar's arrow)
        lo = float(np.nanpercentile(z, 2)) if value == TRANSPARENCY_COST else None
        im = ax.pcolormesh(a0, a1, z.T, shading="nearest", cmap=cmap, rasterized=True, vmin=lo)
        fig.colorbar(im, ax=ax, label=what, extend="min" if lo is not None else "neither")
        for j, (lab, b) in enumerate((boundaries or {}).get(sid, {}).items()):
            if len(b):
                ax.scatter(b[p0], b[p1], label=lab, **styles[j % len(styles)])
        if boundaries and boundaries.get(sid):
            ax.legend(fontsize=7, loc="upper right", markerscale=2)
        u0, u1 = param_units[sid][:2]
        ax.set_xlabel(f"{p0} [{u0}]")
        ax.set_ylabel(f"{p1} [{u1}]")
        ax.set_title(labels[sid], fontsize=10)
        ax.set_xlim(a0[0], a0[-1])
        ax.set_ylim(a1[0], a1[-1])
    return fig


def cutoff_figure(
    data: Mapping[str, pd.DataFrame],
    stiffness: Sequence[float],
    labels: Mapping[str, str],
    selected: Mapping[str, pd.DataFrame] | None = None,
    cutoff_min_hz: float | None = None,
) -> Figure:
    """ω_c of T_disp against ρ for the front designs, one line style per k_e (Fig. 7).

    Parameters
    ----------
    data : mapping structure → front with columns ``vector_margin`` and
        ``cutoff_hz_k<k_e>`` for every ``stiffness``
    stiffness : environment stiffnesses k_e [N/m] (first: solid, then dashed, dotted)
    selected : mapping structure → selected designs (filled markers at the first stiffness)
    cutoff_min_hz : bound drawn as a horizontal line [Hz]
    """
    fig = new_figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    ls = ["-", "--", ":", "-."]
    for i, (sid, d) in enumerate(data.items()):
        d = d.sort_values(VECTOR_MARGIN)
        for j, k in enumerate(stiffness):
            ax.plot(d[VECTOR_MARGIN], d[cutoff_column(k)], ls[j % 4], color=_color(i), lw=1.4,
                    label=f"{labels[sid]}, k_e = {k:g} N/m")
        if selected and sid in selected and len(selected[sid]):
            s = selected[sid]
            ax.plot(s[VECTOR_MARGIN], s[cutoff_column(stiffness[0])], _MARKERS[i % 8], ms=9, color=_color(i),
                    mec="k", zorder=5)
    if cutoff_min_hz is not None:
        ax.axhline(cutoff_min_hz, color="0.3", ls="--", lw=1)
        ax.annotate(f"ω_c = {cutoff_min_hz:g} Hz", (0.99, cutoff_min_hz), xycoords=("axes fraction", "data"),
                    ha="right", va="bottom", fontsize=8, color="0.3")
    ax.set_xlabel("conservative vector margin ρ [-]")
    ax.set_ylabel("cut-off frequency ω_c of T_disp [Hz]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def cutoff_column(k_e: float) -> str:
    """Column name of ω_c at stiffness ``k_e`` in the report's tables."""
    return f"cutoff_hz_k{k_e:g}"


def bode_figure(curves: Sequence[tuple[str, np.ndarray]], f_hz: np.ndarray, band_hz: tuple[float, float],
                weight_cutoff_hz: float) -> Figure:
    """|ΔZ(jω)| = |Z_c| / |P| of each design (parasitic impedance felt by the human).

    Parameters
    ----------
    curves : sequence of (label, |ΔZ| at ``f_hz``) [N s/m]
    f_hz : frequencies [Hz]
    band_hz : (f_min, f_max) of the cost C [Hz], shaded
    weight_cutoff_hz : cut-off of the cost's weight [Hz], dotted
    """
    fig = new_figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    for i, (lab, dz) in enumerate(curves):
        ax.loglog(f_hz, dz, color=_color(i), lw=1.5, label=lab)
    lo, hi = band_hz
    ax.axvspan(lo, hi, color="0.94", zorder=0, label=f"cost band {lo:g}–{hi:g} Hz")
    ax.axvline(weight_cutoff_hz, color="0.5", ls=":", lw=1, label=f"weight cut-off {weight_cutoff_hz:g} Hz")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("parasitic impedance |ΔZ| = |Z_c|/|P| [N s/m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def nyquist_figure(panels: Sequence[tuple[str, float, float, Sequence[tuple[float, float, np.ndarray]]]]) -> Figure:
    """Nyquist plots of L = P Z_eq / Z_c at the robustness corners, with the circle |1 + L| = ρ.

    Parameters
    ----------
    panels : sequence of (label, ρ, k_eq, corners), one panel per design
        ``corners``: (m_eq, b_eq, L at the positive frequencies) per robustness
        corner; the mirror image is drawn dotted.
    """
    fig, axes = _panel_grid(len(panels), 4.2, 4.0, max_cols=3)
    t = np.linspace(0, 2 * np.pi, 400)
    for ax, (lab, rho, k_eq, corners) in zip(axes, panels):
        for j, (m, b, L) in enumerate(corners):
            ax.plot(L.real, L.imag, color=_color(j), lw=1.2, label=f"m_eq={m:g} kg, b_eq={b:g} N s/m")
            ax.plot(L.real, -L.imag, color=_color(j), lw=0.6, ls=":")
        ax.plot(-1 + rho * np.cos(t), rho * np.sin(t), "k--", lw=1, label="|1 + L| = ρ (selected design's margin)")
        ax.plot([-1], [0], "k+", ms=10)
        ax.set_xlim(-2.6, 1.0)
        ax.set_ylim(-1.8, 1.8)
        ax.set_aspect("equal")
        ax.set_xlabel("Re L [-]")
        ax.set_ylabel("Im L [-]")
        ax.set_title(f"{lab}\n(k_eq = {k_eq:g} N/m)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.annotate(f"ρ = {rho:.3f}", (-1, rho), xytext=(0, 3), textcoords="offset points", ha="center",
                    va="bottom", fontsize=8)
    # one legend for all panels (the corners are the same), below them: no curve is hidden
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def order_figure(fronts: pd.DataFrame, free: pd.DataFrame, reference_alpha: float) -> Figure:
    """The optimal-order figure: C against ρ per method, α*(ρ), and the gain over ``reference_alpha``.

    Parameters
    ----------
    fronts : the ``fronts`` table of :func:`robust_phri.methods.studies.order.order_study`
    free : its ``free`` table (α*(ρ) of the free-α ε-front, with ``gain``)
    """
    fr = fronts
    fig = new_figure(figsize=(15, 4), constrained_layout=True)
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for col in [c for c in fr.columns if c.startswith("cost_alpha_")]:
        ax1.plot(fr["epsilon"], fr[col], "-", lw=1, label=f"α = {col.removeprefix('cost_alpha_')}")
    ax1.plot(fr["epsilon"], fr["cost_envelope"], "k--", lw=1.5, label="α-sweep envelope")
    ax1.plot(fr["epsilon"], fr["cost_free"], "ko", ms=4, label="free α (SCP)")
    ax1.plot(fr["epsilon"], fr["cost_grid"], "rx", ms=5, label="grid envelope")
    ax1.set_ylabel("transparency cost C [-]")
    ax2.plot(fr["epsilon"], fr["alpha_free"], "ko-", ms=4, label="free α (SCP)")
    ax2.plot(fr["epsilon"], fr["alpha_envelope"], "s", mfc="none", label="α sweep")
    ax2.plot(fr["epsilon"], fr["alpha_grid"], "rx", ms=5, label="grid")
    ax2.set_ylabel("optimal order α* [-]")
    ax3.plot(free["epsilon"], free["gain"], "s-", color="C2")
    ax3.set_ylabel(f"C(α = {reference_alpha:g}) − C(α*) [-]")
    for ax in (ax1, ax2, ax3):
        ax.set_xlabel("conservative vector margin ρ [-]")
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    return fig


def experiment_figure(series: Mapping[str, pd.DataFrame], ramp_s: float) -> Figure:
    """Interaction force F_int(t) and energy E_int(t) of each simulated design.

    Parameters
    ----------
    series : mapping label → samples with columns ``t`` [s], ``F_int`` [N], ``E_int`` [J]
    ramp_s : end of the ramp phase [s] (dotted line)
    """
    fig = new_figure(figsize=(11, 3.8))
    axes = fig.subplots(1, 2)
    for label, sub in series.items():
        axes[0].plot(sub["t"], sub["F_int"], label=label, lw=1.0)
        axes[1].plot(sub["t"], sub["E_int"], label=label, lw=1.2)
    for ax, yl in zip(axes, ("F_int [N]", "E_int [J]")):
        ax.axvline(ramp_s, color="0.5", ls=":", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig
