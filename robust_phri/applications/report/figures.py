"""Figures of the comparison report (matplotlib, Agg backend; no file I/O here).

Every function returns a :class:`matplotlib.figure.Figure`; the caller saves
it.  Axis labels carry units; ε-fronts are lines, grid and weighted-sum
fronts markers, selected designs filled markers.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # headless: the report is written by the CLI and by tests

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ...model.loop import equivalent_impedance  # noqa: E402

__all__ = ["pareto_figure", "map_figure", "cutoff_figure", "bode_figure", "nyquist_figure", "COLORS"]

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]
_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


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
    fig, ax = plt.subplots(figsize=(8.0, 5.5), layout="constrained")
    for i, (sid, fr) in enumerate(fronts.items()):
        c = _color(i)
        g = fr.get("grid")
        if g is not None and len(g):
            ax.plot(g["vector_margin"], g["transparency_cost"], ".", ms=2.5, color=c, alpha=0.5,
                    label=f"{labels[sid]}: grid front")
        ws = fr.get("weighted_sum")
        if ws is not None and len(ws):
            u = ws.drop_duplicates(["transparency_cost", "vector_margin"])
            ax.plot(u["vector_margin"], u["transparency_cost"], _MARKERS[i % 8], mfc="none", ms=5, color=c,
                    label=f"{labels[sid]}: weighted sum")
        e = fr.get("epsilon")
        if e is not None and len(e):
            e = e[np.isfinite(e["transparency_cost"]) & np.isfinite(e["vector_margin"])].sort_values("vector_margin")
            ax.plot(e["vector_margin"], e["transparency_cost"], "-", lw=1.6, color=c, label=f"{labels[sid]}: ε-front")
        if selected and sid in selected and len(selected[sid]):
            s = selected[sid]
            ax.plot(s["vector_margin"], s["transparency_cost"], _MARKERS[i % 8], ms=9, color=c, mec="k",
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
    fig, axes = plt.subplots(nrow, ncol, figsize=(width * ncol, height * nrow), layout="constrained", squeeze=False)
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
    what = "transparency cost C [-]" if value == "transparency_cost" else "conservative ρ [-]"
    cmap = "viridis" if value == "transparency_cost" else "magma"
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
        lo = float(np.nanpercentile(z, 2)) if value == "transparency_cost" else None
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
    fig, ax = plt.subplots(figsize=(8.0, 5.0), layout="constrained")
    ls = ["-", "--", ":", "-."]
    for i, (sid, d) in enumerate(data.items()):
        d = d.sort_values("vector_margin")
        for j, k in enumerate(stiffness):
            ax.plot(d["vector_margin"], d[cutoff_column(k)], ls[j % 4], color=_color(i), lw=1.4,
                    label=f"{labels[sid]}, k_e = {k:g} N/m")
        if selected and sid in selected and len(selected[sid]):
            s = selected[sid]
            ax.plot(s["vector_margin"], s[cutoff_column(stiffness[0])], _MARKERS[i % 8], ms=9, color=_color(i),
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


def bode_figure(problem, designs: Sequence[tuple[str, Mapping[str, float], str]], f_hz: np.ndarray) -> Figure:
    """|ΔZ(jω)| = |Z_c| / |P| of each design (parasitic impedance felt by the human).

    Parameters
    ----------
    problem : Problem
    designs : sequence of (structure, params, label)
    f_hz : frequencies [Hz]
    """
    fig, ax = plt.subplots(figsize=(8.0, 5.0), layout="constrained")
    s = 2j * np.pi * f_hz
    p_abs = np.abs(problem.plant(s))
    for i, (sid, params, lab) in enumerate(designs):
        spec = problem.structure(sid)
        theta = np.array([[params[n] for n in spec.param_names]])
        dz = np.abs(spec.structure.impedance(s, theta)[0]) / p_abs
        ax.loglog(f_hz, dz, color=_color(i), lw=1.5, label=lab)
    tr = problem.transparency
    ax.axvspan(tr.f_min_hz, tr.f_max_hz, color="0.94", zorder=0, label=f"cost band {tr.f_min_hz:g}–{tr.f_max_hz:g} Hz")
    ax.axvline(tr.weight_cutoff_hz, color="0.5", ls=":", lw=1, label=f"weight cut-off {tr.weight_cutoff_hz:g} Hz")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("parasitic impedance |ΔZ| = |Z_c|/|P| [N s/m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def nyquist_figure(problem, designs: Sequence[tuple[str, Mapping[str, float], str, float]], omega: np.ndarray) -> Figure:
    """Nyquist plots of L = P Z_eq / Z_c at the robustness corners, with the circle |1 + L| = ρ.

    Parameters
    ----------
    designs : sequence of (structure, params, label, ρ)
    omega : frequencies [rad/s] (positive; the mirror image is drawn dotted)
    """
    fig, axes = _panel_grid(len(designs), 4.2, 4.0, max_cols=3)
    s = 1j * omega
    corners = problem.robustness_corners()
    p = problem.plant(s)
    t = np.linspace(0, 2 * np.pi, 400)
    for ax, (sid, params, lab, rho) in zip(axes, designs):
        spec = problem.structure(sid)
        theta = np.array([[params[n] for n in spec.param_names]])
        zc = spec.structure.impedance(s, theta)[0]
        for j, (m, b, k) in enumerate(corners):
            L = p * equivalent_impedance(s, m, b, k) / zc
            ax.plot(L.real, L.imag, color=_color(j), lw=1.2, label=f"m_eq={m:g} kg, b_eq={b:g} N s/m")
            ax.plot(L.real, -L.imag, color=_color(j), lw=0.6, ls=":")
        ax.plot(-1 + rho * np.cos(t), rho * np.sin(t), "k--", lw=1, label="|1 + L| = ρ (selected design's margin)")
        ax.plot([-1], [0], "k+", ms=10)
        ax.set_xlim(-2.6, 1.0)
        ax.set_ylim(-1.8, 1.8)
        ax.set_aspect("equal")
        ax.set_xlabel("Re L [-]")
        ax.set_ylabel("Im L [-]")
        ax.set_title(f"{lab}\n(k_eq = {corners[0, 2]:g} N/m)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.annotate(f"ρ = {rho:.3f}", (-1, rho), xytext=(0, 3), textcoords="offset points", ha="center",
                    va="bottom", fontsize=8)
    # one legend for all panels (the corners are the same), below them: no curve is hidden
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=3, fontsize=8)
    return fig
