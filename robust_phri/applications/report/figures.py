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
from matplotlib.lines import Line2D

from ...methods.metrics.names import OK_STATUSES, STABLE, TRANSPARENCY_COST, VECTOR_MARGIN
from .styles import EXTRA_COLORS, MARKERS, PALETTE, UNSTABLE_COLOR, Style

__all__ = ["pareto_figure", "map_figure", "cutoff_figure", "bode_figure", "nyquist_figure", "order_figure",
           "experiment_figure", "front_file_figure", "nyquist_frame", "log_axis", "cutoff_column", "new_figure", "thin", "COLORS",
           "MAX_GRID_POINTS"]

COLORS = list(PALETTE)
_MARKERS = list(MARKERS)
#: Most grid-front points drawn per structure (the rest thinned evenly along ρ: a legible cloud, the CSV keeps all).
MAX_GRID_POINTS = 150


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def _style(styles: Mapping[str, Style] | None, sid: str, i: int) -> Style:
    """The report's style of ``sid``; by position when no style map is given (figures drawn alone)."""
    if styles and sid in styles:
        return styles[sid]
    return Style(_color(i), _MARKERS[i % len(_MARKERS)])


def new_figure(**options) -> Figure:
    """A :class:`~matplotlib.figure.Figure` (``options`` as its constructor's) on its own Agg canvas."""
    fig = Figure(**options)
    FigureCanvasAgg(fig)
    return fig


def thin(front: pd.DataFrame, n: int = MAX_GRID_POINTS) -> pd.DataFrame:
    """At most ``n`` rows of ``front``, evenly spaced along ρ (the extremes kept)."""
    if len(front) <= n:
        return front
    f = front.sort_values(VECTOR_MARGIN)
    return f.iloc[np.unique(np.linspace(0, len(f) - 1, n).round().astype(int))]


def _finite_front(e: pd.DataFrame) -> pd.DataFrame:
    """Rows with finite ρ and C (and an accepted status, where the table has one), by increasing ρ."""
    if "status" in e:
        e = e[e["status"].isin(OK_STATUSES)]
    if STABLE in e:
        e = e[e[STABLE].astype(bool)]
    return e[np.isfinite(e[TRANSPARENCY_COST]) & np.isfinite(e[VECTOR_MARGIN])].sort_values(VECTOR_MARGIN)


def _selection_marks(ax, marks, styles, order, x=VECTOR_MARGIN, y=TRANSPARENCY_COST) -> None:
    """Filled markers with a word (the rule's name) at every selected design: ``marks`` = (structure, row, word).

    The words stand in a column right of the markers, highest C on top, each
    joined to its marker by a thin line: close designs keep legible labels.
    """
    pts = [(sid, row, word) for sid, row, word in marks or () if np.isfinite(row[x]) and np.isfinite(row[y])]
    pts.sort(key=lambda m: -float(m[1][y]))
    for k, (sid, row, word) in enumerate(pts):
        st = _style(styles, sid, order.get(sid, 0))
        ax.plot([row[x]], [row[y]], st.marker, ms=10, color=st.color, mec="k", mew=1.2, zorder=6)
        ax.annotate(word, (row[x], row[y]), xytext=(0.72, 0.42 - 0.065 * k), textcoords="axes fraction", fontsize=7.5,
                    color=st.color, zorder=7, va="center",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec=st.color, lw=0.6, alpha=0.9),
                    arrowprops=dict(arrowstyle="-", color=st.color, lw=0.6, shrinkB=6))


def _constraint_lines(ax, cost_max, rho_min) -> None:
    if cost_max is not None:
        ax.axhline(cost_max, ls="--", color="0.3", lw=1)
        ax.annotate(f"C = {cost_max:g}", (0.01, cost_max), xycoords=("axes fraction", "data"),
                    va="bottom", fontsize=8, color="0.3")
    for r in ([rho_min] if isinstance(rho_min, (int, float)) else rho_min or []):
        ax.axvline(r, ls="--", color="0.3", lw=1)
        ax.annotate(f"ρ ≥ {r:g}", (r, 0.98), xycoords=("data", "axes fraction"), ha="right",
                    va="top", rotation=90, fontsize=8, color="0.3")


def pareto_figure(
    fronts: Mapping[str, Mapping[str, pd.DataFrame]],
    labels: Mapping[str, str],
    selected: Mapping[str, pd.DataFrame] | Sequence | None = None,
    cost_max: float | None = None,
    rho_min: float | Sequence[float] | None = None,
    styles: Mapping[str, Style] | None = None,
) -> Figure:
    """Pareto fronts of all structures in the (ρ, C) plane (paper Figs. 5–6), on two panels.

    Left: the ε-constraint fronts (lines), the selection rules' lines and the
    selected designs (a filled marker and the rule's name each).  Right: the
    non-dominated grid points (thinned to :data:`MAX_GRID_POINTS` per
    structure) and the weighted-sum minimisers (open markers), the ε-fronts
    thin for reference.

    Parameters
    ----------
    fronts : mapping structure → {"grid": df, "weighted_sum": df, "epsilon": df}
        Any of the three may be missing.
    labels : mapping structure → legend label
    selected : sequence of (structure, design row, word), or mapping structure → DataFrame
        The selected designs; a mapping's rows are marked "selected".
    cost_max, rho_min : float (or floats for ``rho_min``), optional
        The rules' constraint lines (dashed).
    styles : mapping structure → :class:`~.styles.Style`, optional
        The report's style map (default: by position).
    """
    fig = new_figure(figsize=(12.0, 5.2), layout="constrained")
    ax, ax2 = fig.subplots(1, 2, sharex=True, sharey=True)
    order = {sid: i for i, sid in enumerate(fronts)}
    if isinstance(selected, Mapping):
        selected = [(sid, r, "selected") for sid, df in selected.items() for _, r in df.iterrows()]
    for sid, fr in fronts.items():
        st = _style(styles, sid, order[sid])
        e = fr.get("epsilon")
        has_eps = e is not None and len(e)
        if has_eps:
            e = _finite_front(e)
            # markers (a few, evenly spaced): where a front covers another, its markers still show
            ax.plot(e[VECTOR_MARGIN], e[TRANSPARENCY_COST], "-", marker=st.marker, ms=4, mfc="white", lw=1.6,
                    markevery=max(1, len(e) // 12), color=st.color, label=f"{labels[sid]}")
            ax2.plot(e[VECTOR_MARGIN], e[TRANSPARENCY_COST], "-", lw=0.8, color=st.color, alpha=0.7)
        g = fr.get("grid")
        if g is not None and len(g):
            t = thin(g)
            ax2.plot(t[VECTOR_MARGIN], t[TRANSPARENCY_COST], ".", ms=2.5, color=st.color, alpha=0.6,
                     label=f"{labels[sid]}: grid front")
            if not has_eps:  # no ε-front: the grid front is the structure's line on the left panel
                ax.plot(t[VECTOR_MARGIN], t[TRANSPARENCY_COST], ":", lw=1.2, color=st.color,
                        label=f"{labels[sid]} (grid front)")
        ws = fr.get("weighted_sum")
        if ws is not None and len(ws):
            u = thin(ws.drop_duplicates([TRANSPARENCY_COST, VECTOR_MARGIN]), MAX_GRID_POINTS // 6)
            ax2.plot(u[VECTOR_MARGIN], u[TRANSPARENCY_COST], st.marker, mfc="none", ms=5, color=st.color,
                     label=f"{labels[sid]}: weighted sum")
    _selection_marks(ax, selected, styles, order)
    _constraint_lines(ax, cost_max, rho_min)
    ax.set_title("ε-constraint fronts and selected designs", fontsize=10)
    ax2.set_title("grid fronts (dots, thinned) and weighted-sum minimisers (open)", fontsize=10)
    for a in (ax, ax2):
        a.set_xlabel("conservative vector margin ρ [-]")
        a.grid(True, alpha=0.3)
    ax.set_ylabel("transparency cost C [-]")
    if ax.get_legend_handles_labels()[0]:  # no front at all: nothing to label
        ax.legend(fontsize=8, loc="upper left")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(fontsize=7, ncol=2, loc="upper left", markerscale=1.5)
    return fig


def _panel_grid(n: int, width: float = 5.0, height: float = 4.0, max_cols: int = 2):
    ncol = min(n, max_cols)
    nrow = int(np.ceil(n / ncol))
    fig = new_figure(figsize=(width * ncol, height * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def _boundary_segments(b: pd.DataFrame, p0: str, p1: str):
    """(x, y) of each continuous piece of a boundary: per marginal corner, in ω order, broken at gaps in ω."""
    keys = [k for k in ("model", "m_eq", "b_eq") if k in b]  # (model: a plant set's boundaries, one per model)
    groups = b.groupby(keys) if keys else [((), b)]
    for _, g in groups:
        if "omega" in g:
            g = g.sort_values("omega")
            w = g["omega"].to_numpy(float)
            breaks = np.flatnonzero(np.diff(np.log(np.maximum(w, 1e-300))) > 0.05) + 1
        else:
            g = g.sort_values(p0)
            breaks = np.array([], int)
        for part in np.split(np.arange(len(g)), breaks):
            yield g[p0].to_numpy(float)[part], g[p1].to_numpy(float)[part]


def _boundary_lines(ax, boundaries: Mapping[str, pd.DataFrame], p0: str, p1: str, sides: Mapping[str, int]) -> list:
    """Draw each boundary as lines, ticked on its stable side (``sides``: label → ±1, 0 unknown); legend handles."""
    from matplotlib import patheffects

    colors = ["cyan", "lime", "white", "yellow"]  # bright: the boundaries lie in the dark (low-ρ) part
    handles = []
    for j, (lab, b) in enumerate(boundaries.items()):
        if not len(b):
            continue
        side = sides.get(lab, 0)
        # ticks on the walker's left at angle 90 (right at −90): each piece drawn towards larger p0,
        # whose left is the larger p1
        effects = [patheffects.withTickedStroke(angle=90 * side, spacing=7, length=0.7)] if side else []
        for x, y in _boundary_segments(b, p0, p1):
            if len(x) > 1 and x[-1] < x[0]:
                x, y = x[::-1], y[::-1]
            ax.plot(x, y, "-", color=colors[j % len(colors)], lw=1.6, path_effects=effects,
                    marker="o" if len(x) < 3 else None, ms=3)
        where = {1: f"stable: larger {p1}", -1: f"stable: smaller {p1}"}.get(side, "")
        handles.append(Line2D([], [], color=colors[j % len(colors)], lw=1.6,
                              label=lab + (f" ({where}, ticked side)" if where else "")))
    return handles


def _selected_stars(ax, marks, p0: str, p1: str) -> list:
    """A star and its rules' names at each selected design of one panel; the legend handle (if any)."""
    for k, (_, row, word) in enumerate(marks):
        ax.plot([row[p0]], [row[p1]], "*", ms=13, color="white", mec="k", mew=1.0, zorder=6)
        # staggered: two rules' designs a grid cell apart keep legible words
        ax.annotate(word, (row[p0], row[p1]), xytext=(9, 6 + 11 * k), textcoords="offset points", fontsize=7,
                    color="k", bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85))
    return [Line2D([], [], ls="none", marker="*", ms=10, color="white", mec="k", label="selected design")] if marks else []


def log_axis(values: np.ndarray) -> bool:
    """Whether a map axis with grid ``values`` (increasing) is drawn on a log scale: see :func:`map_figure`."""
    a = np.asarray(values, float)
    return bool(a.size > 2 and a[0] > 0 and a[-1] / a[0] >= 100 and a[1] / a[0] <= 2)


def map_figure(
    tables: Mapping[str, pd.DataFrame],
    param_names: Mapping[str, Sequence[str]],
    param_units: Mapping[str, Sequence[str]],
    labels: Mapping[str, str],
    value: str,
    boundaries: Mapping[str, Mapping[str, pd.DataFrame]] | None = None,
    selected: Sequence | None = None,
    stable_side: Mapping[tuple[str, str], int] | None = None,
    log_axes: Sequence[str] | None = None,
    vmin: float | None = None,
) -> Figure:
    """Transparency (C) or conservative robustness (ρ) maps over the parameter grid (Figs. 2, 4).

    One colour scale for all panels (the panels compare structures).
    Unstable designs (column ``stable`` False, or ρ NaN) are masked in
    :data:`~.styles.UNSTABLE_COLOR`.

    Parameters
    ----------
    tables : mapping structure → scan rows over two parameters (the first two of
        ``param_names``; any others constant: a slice, see
        :func:`robust_phri.applications.report.map_tables`)
    value : {"transparency_cost", "vector_margin"}
    boundaries : mapping structure → {legend label → :func:`robust_phri.methods.scan.stability_boundary` table}
        Drawn as lines (white, cyan, lime, ...).
    selected : sequence of (structure, design row, word), optional
        Marked with a star and the word.
    stable_side : mapping (structure, boundary label) → +1 / −1, optional
        The side of the boundary (larger / smaller second parameter) that is
        stable: ticks on the line point into it.
    log_axes : parameter names drawn on a log axis, optional
        Default :func:`log_axis`: an axis of positive values spanning two
        decades or more whose first cell is at most a factor 2 wide (m_F of
        the paper, 0.2–100 kg: the region of interest near 3 kg is no longer
        squeezed to the edge; b_F from 0.001 in steps of 1 stays linear).
    vmin : float, optional
        Lower end of the colour scale (lower values saturate, the colour bar's arrow).
    """
    from matplotlib import colormaps
    from matplotlib.patches import Patch

    fig, axes = _panel_grid(len(tables))
    what = "transparency cost C [-]" if value == TRANSPARENCY_COST else "conservative ρ [-]"
    cmap = colormaps["viridis" if value == TRANSPARENCY_COST else "magma"].with_extremes(bad=UNSTABLE_COLOR)
    grids = {}
    for sid, t in tables.items():
        p0, p1 = param_names[sid][:2]
        others = [n for n in param_names[sid][2:] if t[n].nunique() > 1]
        if others:
            raise ValueError(f"map of {sid}: {', '.join(others)} not fixed (a map shows two parameters; pass a slice)")
        z = t[value].to_numpy(float).copy()
        if "stable" in t:
            z[~t["stable"].to_numpy(bool)] = np.nan
        # pivot, not reshape: the rows may come in any order
        grids[sid] = pd.DataFrame({p0: t[p0], p1: t[p1], "z": z}).pivot(index=p0, columns=p1, values="z")
    allz = np.concatenate([g.to_numpy(float).ravel() for g in grids.values()]) if grids else np.array([np.nan])
    finite = allz[np.isfinite(allz)]
    hi = float(finite.max()) if finite.size else None
    if vmin is None and finite.size:
        # C → −∞ towards m_F, b_F → 0: a scale from the 2nd percentile keeps the contrast where the designs are
        vmin = float(np.percentile(finite, 2)) if value == TRANSPARENCY_COST else float(finite.min())
    im = None
    for ax, (sid, grid) in zip(axes, grids.items()):
        p0, p1 = param_names[sid][:2]
        grid = grid.sort_index().sort_index(axis=1)
        a0, a1 = grid.index.to_numpy(float), grid.columns.to_numpy(float)
        logs = log_axes if log_axes is not None else [n for n, a in ((p0, a0), (p1, a1)) if log_axis(a)]
        z = np.ma.masked_invalid(grid.to_numpy(float))
        im = ax.pcolormesh(a0, a1, z.T, shading="nearest", cmap=cmap, rasterized=True, vmin=vmin, vmax=hi)
        handles = [Patch(fc=UNSTABLE_COLOR, ec="0.5", label="unstable")] if np.ma.count_masked(z) else []
        handles += _boundary_lines(ax, (boundaries or {}).get(sid, {}), p0, p1,
                                   {lab: v for (s_id, lab), v in (stable_side or {}).items() if s_id == sid})
        handles += _selected_stars(ax, [m for m in selected or () if m[0] == sid], p0, p1)
        if handles:
            ax.legend(handles=handles, fontsize=6.5, loc="upper right", framealpha=0.85)
        u0, u1 = param_units[sid][:2]
        ax.set_xlabel(f"{p0} [{u0}]" + (" (log scale)" if p0 in logs else ""))
        ax.set_ylabel(f"{p1} [{u1}]" + (" (log scale)" if p1 in logs else ""))
        ax.set_title(labels[sid], fontsize=10)
        if p0 in logs:
            ax.set_xscale("log")
        if p1 in logs:
            ax.set_yscale("log")
        ax.set_xlim(a0[0], a0[-1])
        ax.set_ylim(a1[0], a1[-1])
    if im is not None:  # one colour bar: the scale is common to every panel
        fig.colorbar(im, ax=list(axes), label=what, extend="min" if value == TRANSPARENCY_COST else "neither",
                     shrink=0.9)
    return fig


def cutoff_figure(
    data: Mapping[str, pd.DataFrame],
    stiffness: Sequence[float],
    labels: Mapping[str, str],
    selected: Mapping[str, pd.DataFrame] | None = None,
    cutoff_min_hz: float | None = None,
    styles: Mapping[str, Style] | None = None,
    grid_points: Mapping[str, pd.DataFrame] | None = None,
) -> Figure:
    """ω_c of T_disp against ρ, one line style per k_e (Fig. 7).

    Parameters
    ----------
    data : mapping structure → front with columns ``vector_margin`` and
        ``cutoff_hz_k<k_e>`` for every ``stiffness`` (the ε-front: lines)
    stiffness : environment stiffnesses k_e [N/m] (first: solid, then dashed, dotted)
    selected : mapping structure → selected designs (filled markers at the first stiffness)
    cutoff_min_hz : bound drawn as a horizontal line [Hz]
    styles : mapping structure → :class:`~.styles.Style`, optional
    grid_points : mapping structure → grid-front designs with the same columns (small dots), optional
    """
    fig = new_figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    ls = ["-", "--", ":", "-."]
    for i, (sid, d) in enumerate(data.items()):
        st = _style(styles, sid, i)
        d = d.sort_values(VECTOR_MARGIN)
        for j, k in enumerate(stiffness):
            ax.plot(d[VECTOR_MARGIN], d[cutoff_column(k)], ls[j % 4], color=st.color, lw=1.4,
                    label=f"{labels[sid]}, k_e = {k:g} N/m")
            g = (grid_points or {}).get(sid)
            if g is not None and len(g):
                ax.plot(g[VECTOR_MARGIN], g[cutoff_column(k)], ".", ms=1.5, color=st.color, alpha=0.35)
        if selected and sid in selected and len(selected[sid]):
            s = selected[sid]
            ax.plot(s[VECTOR_MARGIN], s[cutoff_column(stiffness[0])], st.marker, ms=9, color=st.color,
                    mec="k", zorder=5)
    if grid_points:
        ax.plot([], [], ".", color="0.4", label="grid-front designs")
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


def bode_figure(curves: Sequence[tuple], f_hz: np.ndarray, band_hz: tuple[float, float],
                weight_cutoff_hz: float, z_ref: float | None = None) -> Figure:
    """|ΔZ(jω)| = |Z_c| / |P| of each design (parasitic impedance felt by the human).

    The y-axis spans the curves inside the cost band up to twice the weight's
    cut-off (a factor 3 of margin), where the designs differ; above it they
    leave the axes.

    Parameters
    ----------
    curves : sequence of (label, |ΔZ| at ``f_hz``[, Style]) [N s/m]
    f_hz : frequencies [Hz]
    band_hz : (f_min, f_max) of the cost C [Hz], shaded
    weight_cutoff_hz : cut-off of the cost's weight [Hz], dotted
    z_ref : reference impedance of C [N s/m] (dash-dotted line), optional
    """
    fig = new_figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.subplots()
    lo, hi = band_hz
    in_band = (f_hz >= lo) & (f_hz <= hi)
    for i, c in enumerate(curves):
        lab, dz = c[0], c[1]
        st = c[2] if len(c) > 2 and c[2] is not None else Style(_color(i), _MARKERS[i % len(_MARKERS)])
        ls = ["-", "--", "-.", ":"][sum(1 for x in curves[:i] if len(x) > 2 and x[2] == st) % 4]
        ax.loglog(f_hz, dz, color=st.color, lw=1.5, ls=ls, label=lab)
    ax.axvspan(lo, hi, color="0.94", zorder=0, label=f"cost band {lo:g}–{hi:g} Hz")
    ax.axvline(weight_cutoff_hz, color="0.5", ls=":", lw=1, label=f"weight cut-off {weight_cutoff_hz:g} Hz")
    # the y range: the curves up to twice the weight's cut-off (where the cost weighs, the designs differ)
    in_band &= f_hz <= 2 * weight_cutoff_hz
    band = [np.asarray(c[1])[in_band] for c in curves if np.any(in_band)]
    vals = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in band]) if band else np.array([])
    if z_ref is not None:
        ax.axhline(z_ref, color="k", ls="-.", lw=1, label=f"Z_ref = {z_ref:g} N s/m")
        vals = np.append(vals, z_ref)
    if vals.size:
        ax.set_ylim(vals.min() / 3, vals.max() * 3)
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("parasitic impedance |ΔZ| = |Z_c|/|P| [N s/m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def nyquist_frame(ax, title: str, fontsize: float = 9) -> None:
    """The frame of a Nyquist panel: the −1 point, the window around it, equal axes, labels and grid."""
    ax.plot([-1], [0], "k+", ms=10)
    ax.set_xlim(-2.6, 1.0)
    ax.set_ylim(-1.8, 1.8)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L [-]")
    ax.set_ylabel("Im L [-]")
    ax.set_title(title, fontsize=fontsize)
    ax.grid(True, alpha=0.3)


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
        nyquist_frame(ax, f"{lab}\n(k_eq = {k_eq:g} N/m)", 9)
        ax.annotate(f"ρ = {rho:.3f}", (-1, rho), xytext=(0, 3), textcoords="offset points", ha="center",
                    va="bottom", fontsize=8)
    # one legend for all panels (the corners are the same), below them: no curve is hidden
    handles, labs = axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def order_figure(fronts: pd.DataFrame, free: pd.DataFrame, reference_alpha: float,
                 alpha_styles: Mapping[float, Style] | None = None) -> Figure:
    """The optimal-order figure: C against ρ per method, α*(ρ), and the gain over ``reference_alpha``.

    Parameters
    ----------
    fronts : the ``fronts`` table of :func:`robust_phri.methods.studies.order.order_study`
    free : its ``free`` table (α*(ρ) of the free-α ε-front, with ``gain``)
    alpha_styles : α → the style of the report's structure with that α (others: grey tones)
    """
    fr = fronts
    fig = new_figure(figsize=(15, 4), constrained_layout=True)
    ax1, ax2, ax3 = fig.subplots(1, 3)
    k = 0  # the next extra colour, for α values no structure of the report has
    for col in [c for c in fr.columns if c.startswith("cost_alpha_")]:
        a = col.removeprefix("cost_alpha_")
        try:
            st = (alpha_styles or {}).get(round(float(a), 6))
        except ValueError:
            st = None
        color = st.color if st else EXTRA_COLORS[k % len(EXTRA_COLORS)]
        k += st is None
        ax1.plot(fr["epsilon"], fr[col], "-", lw=1, color=color, label=f"α = {a}")
    ax1.plot(fr["epsilon"], fr["cost_envelope"], "k--", lw=1.5, label="α-sweep envelope")
    ax1.plot(fr["epsilon"], fr["cost_free"], "ko", ms=4, label="free α (SCP)")
    ax1.plot(fr["epsilon"], fr["cost_grid"], "x", color="0.35", ms=5, label="grid envelope")
    ax1.set_ylabel("transparency cost C [-]")
    ax2.plot(fr["epsilon"], fr["alpha_free"], "ko-", ms=4, label="free α (SCP)")
    ax2.plot(fr["epsilon"], fr["alpha_envelope"], "s", mfc="none", color="k", label="α sweep")
    ax2.plot(fr["epsilon"], fr["alpha_grid"], "x", color="0.35", ms=5, label="grid")
    ax2.set_ylabel("optimal order α* [-]")
    ax3.plot(free["epsilon"], free["gain"], "s-", color="k")
    ax3.set_ylabel(f"C(α = {reference_alpha:g}) − C(α*) [-]")
    for ax in (ax1, ax2, ax3):
        ax.set_xlabel("conservative vector margin ρ [-]")
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    return fig


def experiment_figure(series: Mapping[str, pd.DataFrame], ramp_s: float,
                      styles: Mapping[str, Style] | None = None) -> Figure:
    """Interaction force F_int(t) and energy E_int(t) of each simulated design.

    Parameters
    ----------
    series : mapping label → samples with columns ``t`` [s], ``F_int`` [N], ``E_int`` [J]
    ramp_s : end of the ramp phase [s] (dotted line)
    styles : mapping label → :class:`~.styles.Style` (its structure's), optional
    """
    fig = new_figure(figsize=(11, 3.8), layout="constrained")
    axes = fig.subplots(1, 2)
    for i, (label, sub) in enumerate(series.items()):
        c = (styles or {}).get(label)
        color = c.color if c else _color(i)
        axes[0].plot(sub["t"], sub["F_int"], label=label, lw=1.0, color=color)
        axes[1].plot(sub["t"], sub["E_int"], label=label, lw=1.2, color=color)
    for ax, yl in zip(axes, ("F_int [N]", "E_int [J]")):
        ax.axvline(ramp_s, color="0.5", ls=":", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def front_file_figure(fronts: Mapping[str, pd.DataFrame]) -> Figure:
    """C against ρ of one or more front tables (e.g. ``front_epsilon.csv`` files): a line and markers each.

    Parameters
    ----------
    fronts : mapping label → table with columns ``vector_margin`` and ``transparency_cost``
        (rows with either missing are left out; so are failed levels and unstable designs, where the table
        has ``status`` or ``stable``).
    """
    fig = new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.subplots()
    for i, (lab, f) in enumerate(fronts.items()):
        st = Style(_color(i), _MARKERS[i % len(_MARKERS)])
        d = _finite_front(f)
        ax.plot(d[VECTOR_MARGIN], d[TRANSPARENCY_COST], "-", marker=st.marker, ms=3.5, mfc="white", color=st.color,
                label=f"{lab} ({len(d)} points)")
    ax.set_xlabel("conservative vector margin ρ [-]")
    ax.set_ylabel("transparency cost C [-]")
    ax.grid(True, alpha=0.3)
    if fronts:
        ax.legend(fontsize=8)
    return fig
