"""The optimal-order study of the report (``[report.optimal_order]``): its levels and results, computed before rendering."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...methods.metrics.names import VECTOR_MARGIN
from ...methods.problem.report import OrderSettings
from . import figures as F
from .results import Comparison
from .figure_data import FigureData

if TYPE_CHECKING:
    from ...methods.studies.order import OrderStudy

__all__ = ["OrderResult", "OrderPlan", "order_levels", "order_plan", "order_study_of", "order_result", "optimal_order"]

#: Largest (m_F, b_F) grid per α of the grid check: then it costs about as much as the α sweep.
GRID_CAP = (80, 81)


@dataclass
class OrderResult:
    """What the section "Optimal fractional order" shows.

    Attributes
    ----------
    settings : OrderSettings
    levels : ndarray
        ε levels [-] (:func:`order_levels`).
    at : float
        Level of the headline numbers [-].
    study : :class:`robust_phri.methods.studies.order.OrderStudy`
        Its ``summary``, ``free``, ``fronts``, ``sweep`` and ``grid``.
    figure : FigureData
    """

    settings: OrderSettings
    levels: np.ndarray
    at: float
    study: "OrderStudy"
    figure: FigureData


def order_levels(comp: Comparison) -> np.ndarray:
    """ε levels of the optimal-order section: ``[report.optimal_order].levels``, else from the base's own front.

    Without ``levels``: ``n_levels`` equally spaced levels strictly inside
    the ρ range of the base structure's ε-front (its grid front if it has
    none), where every fixed-α front of similar order has designs.

    Raises
    ------
    ValueError
        When the base structure has no front to take the range from.
    """
    o = comp.settings.optimal_order
    if o.levels is not None:
        return np.asarray(o.levels, dtype=float)
    fr = comp.fronts("epsilon").get(o.base)
    if fr is None or len(fr) < 2:
        fr = comp.fronts("grid").get(o.base)
    if fr is None or len(fr) < 2:
        raise ValueError(f"no levels: {o.base} has no front to take the rho range from "
                         "(give [report.optimal_order] levels)")
    lo, hi = float(fr[VECTOR_MARGIN].min()), float(fr[VECTOR_MARGIN].max())
    return np.round(np.linspace(lo, hi, o.n_levels + 2)[1:-1], 4)


@dataclass(frozen=True)
class OrderPlan:
    """What the optimal-order study of a report is run with (cheap to find; the study's fingerprint).

    Attributes
    ----------
    levels : ndarray
        ε levels [-] (:func:`order_levels`).
    at : float
        Level of the headline numbers [-].
    n_m, n_b : int
        (m_F, b_F) grid of the grid check: :data:`GRID_CAP`, never finer than the base's own grid.
    """

    levels: np.ndarray
    at: float
    n_m: int
    n_b: int


def order_plan(comp: Comparison) -> OrderPlan:
    """The :class:`OrderPlan` of ``comp``'s ``[report.optimal_order]`` (``ValueError`` as :func:`order_levels`)."""
    problem, o = comp.problem, comp.settings.optimal_order
    levels = order_levels(comp)
    at = o.at if o.at is not None else float(levels[len(levels) // 2])
    n_m, n_b = (min(cap, ax.size) for cap, ax in zip(GRID_CAP, problem.structures[o.base].grid_axes()))
    return OrderPlan(levels, float(at), int(n_m), int(n_b))


def order_study_of(comp: Comparison, plan: OrderPlan, progress=None) -> "OrderStudy":
    """The study (:func:`robust_phri.methods.studies.order.order_study`) of ``plan``: the slow part.

    ``progress(done, total)``, optional, as it runs.
    """
    from ...methods.studies.order import order_study

    o = comp.settings.optimal_order
    return order_study(comp.problem, o.base, np.asarray(o.alphas), plan.levels, np.asarray(o.grid_alphas),
                       n_m=plan.n_m, n_b=plan.n_b, at=plan.at, compared_alphas=o.compared_alphas, progress=progress)


def order_result(comp: Comparison, plan: OrderPlan, st: "OrderStudy") -> OrderResult:
    """What the section shows of the study ``st`` (computed, or stored by an earlier report)."""
    ref = st.summary["reference_alpha"]
    cap = (f"Left: C against ρ for fixed α, the α-sweep envelope, the free-α ε-front and the grid envelope. "
           f"Middle: optimal order α*(ρ) by the three methods. Right: gain in C of the free-α optimum over α = {ref:g}.")
    return OrderResult(comp.settings.optimal_order, plan.levels, plan.at, st,
                       FigureData(cap, F.order_figure, (st.fronts, st.free, ref, comp.alpha_styles())))


def optimal_order(comp: Comparison, progress=None) -> OrderResult:
    """α*(ρ) from the free-α ε-front, the α sweep and the grid check (:func:`robust_phri.methods.studies.order.order_study`)."""
    plan = order_plan(comp)
    return order_result(comp, plan, order_study_of(comp, plan, progress))
