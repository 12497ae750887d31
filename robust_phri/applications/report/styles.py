"""One colour and marker per structure, fixed for the whole report.

Built once from the problem's structures (in their order), so a structure
looks the same in every figure: Pareto fronts, maps, ω_c, |ΔZ|, the optimal
order and the virtual experiment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

__all__ = ["Style", "style_map", "alpha_styles", "UNSTABLE_COLOR", "EXTRA_COLORS", "PALETTE", "MARKERS"]

#: Okabe–Ito colours (distinguishable with the common colour-vision deficiencies, and in grey print).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Colours for curves that are no structure of the problem (e.g. α values of the optimal-order sweep).
EXTRA_COLORS = ("#7f7f7f", "#8c564b", "#bcbd22", "#17becf", "#9edae5", "#c49c94")
#: The colour of unstable designs on the maps (outside every colour map the maps use).
UNSTABLE_COLOR = "#c8c8c8"


@dataclass(frozen=True)
class Style:
    """How one structure is drawn everywhere: ``color`` (matplotlib colour) and ``marker``."""

    color: str
    marker: str


def style_map(structure_ids: Iterable[str]) -> dict[str, Style]:
    """structure → :class:`Style`, by position in ``structure_ids`` (the problem's order)."""
    return {sid: Style(PALETTE[i % len(PALETTE)], MARKERS[i % len(MARKERS)]) for i, sid in enumerate(structure_ids)}


def alpha_styles(alphas: Mapping[str, float | None], styles: Mapping[str, Style]) -> dict[float, Style]:
    """α → the style of the structure with that fixed order (``alphas``: structure → its α, or None)."""
    out: dict[float, Style] = {}
    for sid, a in alphas.items():
        if a is not None and sid in styles:
            out.setdefault(round(float(a), 6), styles[sid])
    return out
