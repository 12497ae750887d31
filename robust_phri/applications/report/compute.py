"""Every table and array the report shows, computed from a :class:`~.comparison.Comparison` before anything is rendered.

:func:`compute_report` fills a :class:`ReportData`; a part that fails keeps
its exception, re-raised by :meth:`ReportData.get` when its section is
rendered (so that the section is named as failed with its one-line reason,
and the others are still shown).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import pandas as pd

from .box import box_comparison
from .results import Comparison, one_line
from .experiment import Experiment, experiment
from .fair_comparison import comparison_tables
from .figure_data import FigureData, figure_data
from .maps import boundary_summary
from .order import OrderResult, order_plan, order_result, order_study_of
from .implementation import ImplementationData, implementation_data
from .plant_set import PlantSetData, plant_set_data, single_model_levels
from .problem_tables import problem_tables, settings_table
from .reproduction import reproduction_table
from .selection import selection_table
from .stored_parts import PartStore, box_fingerprint, order_fingerprint, plant_set_fingerprint

__all__ = ["ReportData", "compute_report", "FRONT_KINDS"]

#: The fronts the comparison and selection tables are made of, in the report's order.
FRONT_KINDS = ("epsilon", "grid")


@dataclass
class ReportData:
    """What the report shows, computed (see :func:`compute_report`).

    Attributes
    ----------
    comp : Comparison
        The fronts, boundaries, failures, timings and notes.
    selections : dict rule → {"grid" | "epsilon" → selection table}
        Rules whose table failed are left out (named in ``comp.failures``).
    problem_tables : dict
        :func:`~.problem_tables.problem_tables`.
    settings_table : DataFrame
    comparison : dict front kind → :func:`~.fair_comparison.comparison_tables`, None where no structure has such a front
    boundary_summary : DataFrame
    figures : dict name → FigureData
        The figures of :data:`~.figure_data.FIGURES` (those of the order and
        the experiment are in ``order`` and ``experiment``).
    box : DataFrame
        :func:`~.box.box_comparison` (empty when not applicable).
    order : OrderResult or None
        Without ``[report.optimal_order]``: None.
    experiment : Experiment or None
        Without ``[simulation]``: None.
    reproduction : DataFrame or None
        Without a published file: None.
    plant_set : PlantSetData or None
        One plant model: None.
    implementation : ImplementationData or None
        Without ``[implementation]``: None.
    errors : dict part → exception
        The parts that failed.
    """

    comp: Comparison
    selections: dict = field(default_factory=dict)
    problem_tables: dict | None = None
    settings_table: pd.DataFrame | None = None
    comparison: dict | None = None
    boundary_summary: pd.DataFrame | None = None
    figures: dict = field(default_factory=dict)
    box: pd.DataFrame | None = None
    order: OrderResult | None = None
    experiment: Experiment | None = None
    reproduction: pd.DataFrame | None = None
    plant_set: PlantSetData | None = None
    implementation: ImplementationData | None = None
    errors: dict = field(default_factory=dict)

    def get(self, part: str):
        """Attribute ``part``; the exception it failed with, raised again."""
        if part in self.errors:
            raise self.errors[part]
        return getattr(self, part)

    def all_figures(self) -> dict[str, FigureData]:
        """Every figure to draw, in the report's order: name → FigureData."""
        out = dict(self.figures)
        if self.order is not None:
            out["optimal_order"] = self.order.figure
        if self.experiment is not None:
            out.update(self.experiment.figures)
        if self.plant_set is not None:
            out.update(self.plant_set.figures)
        if self.implementation is not None:
            out.update(self.implementation.figures)
        return out

    def grid_selections(self) -> dict[str, pd.DataFrame]:
        """rule → grid-front selection table."""
        return {r: s["grid"] for r, s in self.selections.items()}


def _selections(comp: Comparison) -> dict:
    """rule → {front kind → selection table}; a rule that fails is recorded and left out."""
    out = {}
    for r in comp.settings.rules:
        try:
            out[r.name] = {k: selection_table(comp, r, k, comp.settings.published_data) for k in ("grid", "epsilon")}
        except Exception as exc:
            comp.failures[f"selection {r.name}"] = one_line(exc)
    return out


def _comparison(comp: Comparison) -> dict:
    return {kind: comparison_tables(comp, kind) if any(len(f) for f in comp.fronts(kind).values()) else None
            for kind in FRONT_KINDS}


def _order(comp: Comparison, pf, store: PartStore | None) -> OrderResult:
    """The optimal-order section's result: stored by an earlier report (same fingerprint), else computed (and stored)."""
    plan = order_plan(comp)
    key = order_fingerprint(comp.problem, comp.settings.optimal_order, plan) if store is not None else ""
    study = store.load("optimal_order", key, "optimal order") if store is not None else None
    if study is None:
        study = order_study_of(comp, plan, pf("optimal order"))
        if store is not None:
            store.save("optimal_order", key, study)
    return order_result(comp, plan, study)


def _box(comp: Comparison, pf, store: PartStore | None) -> pd.DataFrame:
    """Corners vs box: stored by an earlier report (same fingerprint), else computed (and stored when shown)."""
    fronts = {k: comp.fronts(k) for k in ("grid", "epsilon")}
    problem = comp.problem
    if store is None or problem.robustness.worst_case != "corners" or not problem.raw:  # nothing to store
        return box_comparison(problem, fronts, pf("box vs corners"))
    key = box_fingerprint(problem, fronts)
    table = store.load("box_vs_corners", key, "box vs corners")
    if table is None:
        table = box_comparison(problem, fronts, pf("box vs corners"))
        store.save("box_vs_corners", key, table)
    return table


def _plant_set(comp: Comparison, selections, pf, store: PartStore | None) -> PlantSetData | None:
    """The plant-set section's data; each model's own ε-fronts stored by an earlier report (same fingerprint) are reused."""
    key = plant_set_fingerprint(comp.problem, single_model_levels(comp)) if store is not None else ""
    fronts = store.load("plant_set_fronts", key, "single-model fronts") if store is not None else None
    data = plant_set_data(comp, selections, pf("plant models"), fronts=fronts)
    if store is not None and fronts is None:
        store.save("plant_set_fronts", key, data.fronts)
    return data


def compute_report(comp: Comparison, progress_factory=None, store: PartStore | None = None) -> ReportData:
    """Compute every part of the report from ``comp``, in the order of the sections.

    The box comparison, the optimal order and the virtual experiment, when
    they apply, add their wall time to ``comp.timings``;
    ``progress_factory(label)`` (optional, → a ``progress(done, total)`` or
    None) shows the box comparison and the optimal order as they run.
    ``store`` (optional, :class:`~.stored_parts.PartStore`): the box
    comparison and the optimal order are loaded from it when stored with the
    same fingerprint, else computed and saved into it.
    """
    pf = progress_factory or (lambda label: None)
    problem, settings = comp.problem, comp.settings
    data = ReportData(comp, _selections(comp))
    grid_sel = data.grid_selections()

    def part(name, fn, *args, timing: str | None = None):
        t0 = time.perf_counter()
        try:
            setattr(data, name, fn(*args))
        except Exception as exc:  # a failing part never loses the others
            data.errors[name] = exc
        if timing is not None:
            comp.timings[timing] = time.perf_counter() - t0

    part("problem_tables", problem_tables, problem, settings)
    part("settings_table", settings_table, problem, settings)
    data.figures = figure_data(comp, data.selections)  # records its own failures, per figure
    part("comparison", _comparison, comp)
    part("boundary_summary", boundary_summary, comp)
    if problem.is_plant_set:
        part("plant_set", _plant_set, comp, data.selections, pf, store, timing="plant models")
    t0 = time.perf_counter()
    part("box", _box, comp, pf, store)
    if "box" in data.errors or not data.box.empty:  # timed only when shown
        comp.timings["box vs corners"] = time.perf_counter() - t0
    if settings.optimal_order is not None:
        part("order", _order, comp, pf, store, timing="optimal order")
    if problem.simulation is not None:
        # designs of [simulation].designs, else the last rule's grid selection
        part("experiment", experiment, problem, grid_sel, timing="virtual experiment")
    if problem.implementation is not None:
        part("implementation", implementation_data, comp, data.selections, timing="implementation")
    if settings.published_data is not None:
        part("reproduction", reproduction_table, comp, settings.published_data, grid_sel)
    return data
