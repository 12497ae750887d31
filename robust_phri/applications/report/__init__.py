"""Comparison report of the structures of a problem: fronts, maps, selection, reproduction.

:func:`compare` computes everything (grid baselines, ε-fronts, stability
boundaries; no I/O); the ``*_table`` functions turn it into DataFrames; the
figures come from :mod:`robust_phri.applications.report.figures`; :func:`write_report` writes

``report.md`` / ``report.html``
    The same content; the HTML embeds the PNGs (base64), so it is self-contained.
``figures/*.png``
    Every figure of the report.
``data/*.csv``
    Every table of the report exactly as shown (rounded to 4 significant
    digits in the text, full precision in the CSV) and the data behind every
    figure (the maps' data is each structure's ``grid.parquet``).
``<structure>/``
    ``grid.parquet``, ``front_grid.csv``, ``front_weighted_sum.csv`` (the
    baseline, :mod:`robust_phri.methods.studies.baseline`) and ``front_epsilon.csv``.

Settings come from the problem file's optional ``[report]`` table, validated
(and every file it names read) by :func:`validate_report_settings` before any
computation; every list holds at most :data:`~robust_phri.methods.problem.MAX_LIST`
entries:

``paper``
    ``"aydin2020"``: the report cites the paper (figure and section
    references, the paper's wording of the virtual-experiment verdicts).
    Without it the report's text is generated from the problem alone.
``published``
    File (relative to the problem file, inside its folder unless trusted) of
    published values to compare with (e.g. ``aydin2020_published.toml``); the
    reproduction section is shown only with it.
``optimal_order``
    Table; when present (FOAC problems only) the section "Optimal fractional
    order" runs.  Keys, all optional: ``base`` (a ``foac`` structure, default
    the first), ``levels`` (ε list; default ``n_levels`` = 13 levels inside the
    ρ range of the base's own front), ``alphas`` and ``grid_alphas`` (orders of
    the α sweep and of the grid check), ``compared_alphas`` (the
    ``cost_alpha_<α>`` columns; default the α of the problem's FOAC structures
    and 1 for an IOAC), ``at`` (level of the headline numbers; default the
    middle level).
``cutoff_stiffness``
    Environment stiffnesses k_e of the ω_c-vs-ρ figure [N/m]
    (default: the problem's ``selection.stiffness``).
``boundary_scenarios``
    Scenarios whose upper k_eq stability boundary is drawn on the maps
    (default: every scenario other than the robustness scenario).
``epsilon_levels``
    ε levels per structure (default 100, at most :data:`~robust_phri.methods.problem.MAX_LEVELS`).
``selection.<name>``
    Selection rules: ``title``, ``cost_max``, ``rho_min`` or
    ``rho_min_from = "<rule>.<structure>"`` (the ρ of the design another
    rule selected for that structure on its grid front, used for both fronts), ``cutoff_min_hz``
    with ``stiffness`` [N/m] (default ``selection.stiffness``),
    ``objective`` (``"maximize_margin"`` or ``"minimize_cost"``).

Robustness: a section (or figure) that fails is named in the report with its
one-line reason and listed under "Failures"; the other sections and every
computed file are still written.  Maps of structures with more than two
parameters are 2-D slices through the selected (else the most robust) grid
design, stated in the caption.  A structure without a stable grid design is
a stated result.

A plant given as frequency-response data (:mod:`robust_phri.model.frd`): every
section needs only P(jω) and is computed from the data, except the plant
table (the data's file, range, RHP poles and interpolation instead of G, H
and their delays) and the virtual experiment, which is marked skipped (no
time-domain model; :func:`robust_phri.methods.simulation.no_time_domain_model`).

Which front the tables use: the selection is applied to the grid front
(the non-dominated stable grid points: the paper's tables come from its
grid) *and* to the ε-front; both are shown, the grid front first.  The
weights w are those at which the paper's weighted-sum scan picks the
selected grid design (:func:`robust_phri.methods.fronts.selection.weight_of_design`).
"""

from __future__ import annotations

import base64
import html
import math
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from ... import __version__
from ...methods.epsilon import OK_STATUSES
from ..files import write_csv, write_figure, write_text
from ...model.loop import Plant
from ...methods.fronts.pareto import min_cost_at_margin
from ...methods.problem import MAX_LEVELS, MAX_LIST, Problem, ProblemError, memory_budget, memory_message, read_published
from ...methods.studies.baseline import EMPTY_FRONT
from ..study import output_path
from ...methods.fronts.selection import (
    add_cutoff,
    best_intervals,
    dominance_intervals,
    hypervolumes,
    largest_gap,
    select_design,
    verdicts,
    weight_of_design,
)

__all__ = [
    "SelectionRule",
    "ReportSettings",
    "Comparison",
    "OrderSettings",
    "PAPERS",
    "report_settings",
    "validate_report_settings",
    "load_published",
    "compare",
    "problem_tables",
    "selection_table",
    "comparison_tables",
    "reproduction_table",
    "report_figures",
    "write_report",
    "build_report",
    "outcome_messages",
    "settings_table",
    "map_tables",
]



# ------------------------------------------------------------------ settings
@dataclass(frozen=True)
class SelectionRule:
    """A design-selection rule applied after the fact to every front.

    Attributes
    ----------
    name, title : str
    cost_max : float or None
        C upper bound [-].
    rho_min : float or None
        ρ lower bound [-].
    rho_min_from : (rule, structure) or None
        Take ρ_min from the design ``rule`` selected for ``structure``.
    cutoff_min_hz : float or None
        ω_c lower bound [Hz] at ``stiffness`` [N/m].
    stiffness : float
    objective : {"maximize_margin", "minimize_cost"}
    """

    name: str
    title: str
    cost_max: float | None = None
    rho_min: float | None = None
    rho_min_from: tuple[str, str] | None = None
    cutoff_min_hz: float | None = None
    stiffness: float = 610.0
    objective: str = "maximize_margin"


#: Papers whose captions, lines and tables a problem can ask for with ``[report] paper = "<key>"``.
PAPERS = {"aydin2020": "Aydin, Tokatli, Patoglu, Basdogan, IEEE T-RO 2020"}

#: Keys of ``[report.optimal_order]``.
ORDER_KEYS = ("base", "levels", "n_levels", "alphas", "grid_alphas", "compared_alphas", "at")


@dataclass(frozen=True)
class OrderSettings:
    """The ``[report.optimal_order]`` table: the optimal-order section is run only when it is present.

    Attributes
    ----------
    base : str
        FOAC structure whose (m_F, b_F) ranges are used and whose α is the reference.
    levels : tuple of float or None
        Robustness levels ε [-]; None: ``n_levels`` inside the ρ range of the base's own front.
    n_levels : int
    alphas, grid_alphas : tuple of float
        Orders of the fixed-α ε-sweep and of the grid check [-].
    compared_alphas : tuple of float
        Orders whose fronts get a ``cost_alpha_<α>`` column (default: the α of the
        problem's FOAC structures, and 1 for an IOAC).
    at : float or None
        Level of the headline numbers [-] (None: the middle level).
    """

    base: str
    levels: tuple[float, ...] | None
    n_levels: int
    alphas: tuple[float, ...]
    grid_alphas: tuple[float, ...]
    compared_alphas: tuple[float, ...]
    at: float | None


@dataclass(frozen=True)
class ReportSettings:
    """The ``[report]`` table of a problem file, validated (see the module docstring).

    ``published_data`` is the published file, already read and parsed;
    ``defaulted`` the ``report.*`` keys that took their default.
    """

    published: Path | None
    cutoff_stiffness: tuple[float, ...]
    boundary_scenarios: tuple[str, ...]
    epsilon_levels: int
    rules: tuple[SelectionRule, ...]
    paper: str | None = None
    published_data: dict | None = None
    optimal_order: OrderSettings | None = None
    defaulted: frozenset = frozenset()


def _num(v, path: str, source: str, lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (lo is not None and v < lo):
        raise ProblemError(f"{source}: {path}: must be a finite number{'' if lo is None else f' >= {lo:g}'} (got {v!r})")
    return float(v)


def _count(v, path: str, source: str, hi: int, lo: int = 2) -> int:
    """An integer in [lo, hi] (a count that sizes a loop: capped up front)."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ProblemError(f"{source}: {path}: must be an integer in [{lo}, {hi}] (got {_short(v)})")
    return int(v)


def _short(v) -> str:
    """``repr(v)``, cut to one short line (a list of 10^5 entries is not echoed)."""
    r = " ".join(repr(v).split())
    return r if len(r) <= 80 else r[:77] + "..."


def _list(v, path: str, source: str, what: str) -> list:
    """A non-empty list of at most :data:`MAX_LIST` entries."""
    if not isinstance(v, list) or not v:
        raise ProblemError(f"{source}: {path}: must be a non-empty list of {what} (got {_short(v)})")
    if len(v) > MAX_LIST:
        raise ProblemError(f"{source}: {path}: has {len(v)} entries (at most {MAX_LIST})")
    return v


def _num_list(v, path: str, source: str, lo: float, hi: float) -> tuple[float, ...]:
    """A non-empty list of numbers in (lo, hi), sorted, without repeats."""
    _list(v, path, source, "numbers")
    out = [_num(x, f"{path}[{i}]", source) for i, x in enumerate(v)]
    bad = next((x for x in out if not lo < x < hi), None)
    if bad is not None:
        raise ProblemError(f"{source}: {path}: every value must lie in ({lo:g}, {hi:g}) (got {bad!r})")
    return tuple(sorted(set(out)))


def _published_file(problem: Problem, pub, src: str) -> Path:
    """The published-values file, as the problem's parser resolved it (I5: inside the problem's folder unless trusted)."""
    if not isinstance(pub, str) or not pub:
        raise ProblemError(f"{src}: report.published: must be a file name (got {pub!r})")
    path = getattr(problem, "data_files", {}).get("report.published")
    if path is None:  # a problem made without a folder: relative to its source, containment as the parser checks it
        base = Path(problem.path).parent if problem.path else Path(".")
        path = base / pub
        if not getattr(problem, "trusted", True) and base.resolve() not in path.resolve().parents:
            raise ProblemError(f"{src}: report.published: names a file outside the problem's folder "
                               f"{str(base.resolve())!r}; --trusted allows it (got {pub!r})")
    if not Path(path).is_file():
        raise ProblemError(f"{src}: report.published: file not found (got {str(path)!r})")
    return Path(path)


def _order_settings(problem: Problem, t, src: str) -> OrderSettings:
    p = "report.optimal_order"
    if t is True:
        t = {}
    if not isinstance(t, dict):
        raise ProblemError(f"{src}: {p}: must be a table (got {t!r})")
    bad = set(t) - set(ORDER_KEYS)
    if bad:
        raise ProblemError(f"{src}: {p}.{sorted(bad)[0]}: unknown key; allowed: {', '.join(ORDER_KEYS)}")
    foacs = [sid for sid, s in problem.structures.items() if s.type == "foac"]
    if not foacs:
        raise ProblemError(f"{src}: {p}: needs a structure of type 'foac' (the problem has: "
                           f"{', '.join(f'{k} ({s.type})' for k, s in problem.structures.items())})")
    base = t.get("base", foacs[0])
    if base not in foacs:
        raise ProblemError(f"{src}: {p}.base: must name a 'foac' structure of the problem ({', '.join(foacs)}) (got {base!r})")
    levels = None if "levels" not in t else _num_list(t["levels"], f"{p}.levels", src, 0.0, 2.0)
    n = _count(t.get("n_levels", 13), f"{p}.n_levels", src, MAX_LEVELS)
    own = sorted({float(s.structure.settings["alpha"]) for s in problem.structures.values() if s.type == "foac"}
                 | ({1.0} if any(s.type == "ioac" for s in problem.structures.values()) else set()), reverse=True)
    compared = tuple(sorted(_num_list(t["compared_alphas"], f"{p}.compared_alphas", src, 0.0, 2.0), reverse=True)
                     ) if "compared_alphas" in t else tuple(own)
    # the sweep always contains the compared orders: their columns come from it
    sweep = _num_list(t["alphas"], f"{p}.alphas", src, 0.0, 2.0) if "alphas" in t else tuple(np.round(np.arange(0.05, 1.0001, 0.05), 3))
    sweep = tuple(sorted(set(sweep) | set(compared)))
    grid = _num_list(t["grid_alphas"], f"{p}.grid_alphas", src, 0.0, 2.0) if "grid_alphas" in t else tuple(np.round(np.arange(0.05, 1.0001, 0.025), 3))
    at = None if "at" not in t else _num(t["at"], f"{p}.at", src, 0.0)
    lv_field = f"{p}.levels" if levels is not None else f"{p}.n_levels"
    _check_order_memory(problem, base, len(grid), len(levels) if levels is not None else n, src,
                        f"{p}.grid_alphas" if "grid_alphas" in t else lv_field, lv_field)
    return OrderSettings(base, levels, int(n), tuple(float(a) for a in sweep), tuple(float(a) for a in grid), compared, at)


def _check_order_memory(problem: Problem, base: str, n_alphas: int, n_levels: int, src: str,
                        alpha_field: str, level_field: str) -> None:
    """The grid check of the optimal-order section, refused up front over the memory budget.

    :func:`robust_phri.methods.studies.order.grid_order` evaluates every α's (m_F, b_F) grid
    (at most 80 × 81, as :func:`_write_optimal_order` asks) at once, then
    masks it per level: arrays of designs × cost frequencies and of
    α × level × design.
    """
    n_m, n_b = (min(cap, ax.size) for cap, ax in zip((80, 81), problem.structures[base].grid_axes()))
    designs = n_alphas * n_m * n_b
    n_cost = problem.transparency.n_points
    budget, stated = memory_budget(problem)
    checks = (  # float C + bool mask + float result per (α, level, design); complex samples and temporaries
        (alpha_field, f"grid check: {designs} designs x {n_cost} cost frequencies", designs * n_cost * 48),
        (level_field if n_levels > n_alphas else alpha_field,
         f"grid check: {n_alphas} orders x {n_m * n_b} designs x {n_levels} levels", designs * n_levels * 17),
    )
    for fld, what, nbytes in checks:
        msg = memory_message(what, nbytes, budget, stated)
        if msg:
            raise ProblemError(f"{src}: {fld}: {msg}")


def validate_report_settings(problem: Problem) -> ReportSettings:
    """Validate the problem's ``[report]`` table and read every file it names, before any computation.

    Raises
    ------
    ProblemError
        One line naming the field and the value (a published file that is
        missing or does not parse as TOML included).
    """
    src = problem.path or problem.name
    r = dict(problem.raw.get("report", {}))
    paper = r.get("paper")
    if paper is not None and paper not in PAPERS:
        raise ProblemError(f"{src}: report.paper: must be one of {', '.join(map(repr, PAPERS))} (got {paper!r})")
    pub, pub_data = r.get("published"), None
    if pub is not None:
        pub = _published_file(problem, pub, src)
        # the reader and schema of the load-time check again: a problem may come from a dict without its folder
        pub_data = read_published(pub, src, problem.structures, problem.scenarios)
    ks = _list(r.get("cutoff_stiffness", [problem.selection_stiffness]), "report.cutoff_stiffness", src,
               "stiffnesses [N/m]")
    ks = tuple(_num(k, f"report.cutoff_stiffness[{i}]", src, lo=1e-12) for i, k in enumerate(ks))
    default_b = [s for s in problem.scenarios if s != problem.robustness.scenario]
    bs = r.get("boundary_scenarios", default_b)
    if isinstance(bs, list) and len(bs) > MAX_LIST:
        raise ProblemError(f"{src}: report.boundary_scenarios: has {len(bs)} entries (at most {MAX_LIST})")
    if not isinstance(bs, list) or any(not isinstance(s, str) or s not in problem.scenarios for s in bs):
        raise ProblemError(f"{src}: report.boundary_scenarios: must list scenarios of {', '.join(problem.scenarios)} "
                           f"(got {_short(bs)})")
    bs = list(dict.fromkeys(bs))  # a repeated scenario would recompute the same boundaries
    n = _count(r.get("epsilon_levels", 100), "report.epsilon_levels", src, MAX_LEVELS)
    rules = []
    sel = r.get("selection", {})
    if not isinstance(sel, dict):
        raise ProblemError(f"{src}: report.selection: must be a table of rules (got {_short(sel)})")
    if len(sel) > MAX_LIST:
        raise ProblemError(f"{src}: report.selection: has {len(sel)} rules (at most {MAX_LIST})")
    allowed = {"title", "cost_max", "rho_min", "rho_min_from", "cutoff_min_hz", "stiffness", "objective"}
    for name, t in sel.items():
        p = f"report.selection.{name}"
        if not isinstance(t, dict):
            raise ProblemError(f"{src}: {p}: must be a table (got {t!r})")
        bad = set(t) - allowed
        if bad:
            raise ProblemError(f"{src}: {p}.{sorted(bad)[0]}: unknown key; allowed: {', '.join(sorted(allowed))}")
        obj = t.get("objective", "maximize_margin")
        if obj not in ("maximize_margin", "minimize_cost"):
            raise ProblemError(f"{src}: {p}.objective: must be 'maximize_margin' or 'minimize_cost' (got {obj!r})")
        frm = t.get("rho_min_from")
        if frm is not None:
            parts = frm.split(".", 1) if isinstance(frm, str) else []
            if len(parts) != 2 or parts[0] not in sel or parts[0] == name or parts[1] not in problem.structures:
                raise ProblemError(f"{src}: {p}.rho_min_from: must be '<earlier rule>.<structure>' (got {frm!r})")
            if list(sel).index(parts[0]) > list(sel).index(name):
                raise ProblemError(f"{src}: {p}.rho_min_from: rule {parts[0]!r} must come before {name!r}")
            frm = (parts[0], parts[1])
        opt = lambda k, lo=None: None if k not in t else _num(t[k], f"{p}.{k}", src, lo)  # noqa: E731
        rules.append(SelectionRule(
            name=name, title=str(t.get("title", name)), cost_max=opt("cost_max"), rho_min=opt("rho_min"),
            rho_min_from=frm, cutoff_min_hz=opt("cutoff_min_hz", 0.0),
            stiffness=opt("stiffness", 1e-12) or problem.selection_stiffness, objective=obj,
        ))
    order = None if r.get("optimal_order") is None else _order_settings(problem, r["optimal_order"], src)
    defaulted = frozenset(f"report.{k}" for k in ("cutoff_stiffness", "boundary_scenarios", "epsilon_levels") if k not in r)
    return ReportSettings(pub, ks, tuple(bs), int(n), tuple(rules), paper, pub_data, order, defaulted)


#: The former name of :func:`validate_report_settings`.
report_settings = validate_report_settings


def load_published(settings: ReportSettings) -> dict | None:
    """The published-values file as a dict (None when the problem names none); read by the validation."""
    return settings.published_data


# ------------------------------------------------------------------ computation
@dataclass
class Comparison:
    """Everything the report shows, computed by :func:`compare`.

    Attributes
    ----------
    problem : Problem
    settings : ReportSettings
    baselines : dict structure → :class:`robust_phri.methods.studies.baseline.Baseline`
    epsilon : dict structure → ε-front DataFrame (all levels, incl. failed)
    boundaries : dict (structure, scenario) → stability-boundary DataFrame at the scenario's upper k_eq
    failures : dict "what" → one-line error (a failed part is reported, the rest still shown)
    timings : dict "what" → wall time [s]
    empty : dict structure → statement, for structures without a stable grid design (a result)
    notes : dict figure name → why it is not shown
    """

    problem: Problem
    settings: ReportSettings
    baselines: dict = field(default_factory=dict)
    epsilon: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)
    failures: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    empty: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)
    report_path: Path | None = None

    def fronts(self, kind: str) -> dict[str, pd.DataFrame]:
        """Usable front of each structure: ``kind`` "grid", "weighted_sum" or "epsilon"."""
        out = {}
        for sid in self.problem.structures:
            if kind == "epsilon":
                e = self.epsilon.get(sid)
                if e is None:
                    continue
                ok = e["status"].isin(OK_STATUSES) & e["stable"].astype(bool) & np.isfinite(e["transparency_cost"])
                out[sid] = e[ok].sort_values("vector_margin").reset_index(drop=True)
            elif sid in self.baselines:
                b = self.baselines[sid]
                out[sid] = b.front_grid if kind == "grid" else b.front_weighted_sum
        return out

    def labels(self) -> dict[str, str]:
        return {sid: _label(self.problem, sid) for sid in self.problem.structures}


def _label(problem: Problem, sid: str) -> str:
    spec = problem.structures[sid]
    st = spec.structure.settings
    if "alpha" in st:
        return f"{spec.type.upper()} α={st['alpha']:g}"
    if spec.type == "ioac":
        return "IOAC α=1"
    return sid


def check_n_levels(problem: Problem, n_levels) -> None:
    """The ``n_levels`` override (``--n-levels``), refused before any computation."""
    if n_levels is not None:
        _count(n_levels, "n_levels (--n-levels)", problem.path or problem.name, MAX_LEVELS)


def compare(
    problem: Problem,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
    *,
    scan_failures: Mapping[str, str] | None = None,
    on_epsilon: Callable[[str, pd.DataFrame], None] | None = None,
    settings: ReportSettings | None = None,
) -> Comparison:
    """Compute the grid baselines (unless given), ε-fronts and stability boundaries.

    Parameters
    ----------
    problem : Problem
    baselines : mapping structure → Baseline, optional
        Already computed baselines (e.g. from :func:`robust_phri.methods.studies.baseline.run_study`).
    n_levels : int, optional
        ε levels per structure (default: the ``[report]`` setting).
    progress_factory : callable, optional
        ``progress_factory(label)`` → progress callback or None.
    scan_failures : mapping structure → one-line error, optional
        Structures whose scan already failed: recorded, not scanned again.
    on_epsilon : callable, optional
        ``on_epsilon(structure, front)`` as soon as a structure's ε-front is
        computed (the writer saves it before the next one starts).
    settings : ReportSettings, optional
        Already validated ``[report]`` settings.
    """
    from ...methods.epsilon import epsilon_front
    from ...methods.scan import stability_boundary
    from ...methods.studies.baseline import baseline

    settings = settings or validate_report_settings(problem)
    comp = Comparison(problem, settings, dict(baselines or {}))
    check_n_levels(problem, n_levels)
    n_levels = n_levels or settings.epsilon_levels
    pf = progress_factory or (lambda label: None)
    for sid, msg in (scan_failures or {}).items():
        comp.failures[f"scan {sid}"] = msg
    for sid in problem.structures:
        if sid in (scan_failures or {}):
            continue
        if sid not in comp.baselines:
            t0 = time.perf_counter()
            try:
                comp.baselines[sid] = baseline(problem, sid, pf(f"scan {sid}"))
            except Exception as exc:  # one broken structure must not lose the others
                comp.failures[f"scan {sid}"] = _one_line(exc)
            comp.timings[f"scan {sid}"] = time.perf_counter() - t0
        else:
            comp.timings[f"scan {sid}"] = comp.baselines[sid].scan_time_s
        if sid in comp.baselines and comp.baselines[sid].empty_front:
            comp.empty[sid] = EMPTY_FRONT  # a result: no ε-front can start without a stable design
            continue
        t0 = time.perf_counter()
        try:
            # down to the grid front's low end, and never above it at any level
            grid = comp.baselines[sid].front_grid if sid in comp.baselines else None
            comp.epsilon[sid] = epsilon_front(problem, sid, n_levels=n_levels, progress=pf(f"epsilon {sid}"),
                                              baseline=grid).to_frame()
            if on_epsilon is not None:
                on_epsilon(sid, comp.epsilon[sid])
        except Exception as exc:
            comp.failures[f"epsilon {sid}"] = _one_line(exc)
        comp.timings[f"epsilon {sid}"] = time.perf_counter() - t0
        spec = problem.structures[sid]
        if len(spec.parameters) == 2 and spec.structure.is_affine:
            t0 = time.perf_counter()
            for sc in settings.boundary_scenarios:
                try:
                    comp.boundaries[(sid, sc)] = stability_boundary(problem, sid, problem.scenarios[sc].k_eq[1])
                except Exception as exc:
                    comp.failures[f"boundary {sid} {sc}"] = _one_line(exc)
            comp.timings[f"boundaries {sid}"] = time.perf_counter() - t0
    try:
        _refine_epsilon_for_rules(comp, n_extra=8)
    except Exception as exc:  # the fronts computed so far are kept
        comp.failures["epsilon refinement for the selection rules"] = _one_line(exc)
    if on_epsilon is not None:
        for sid, e in comp.epsilon.items():
            on_epsilon(sid, e)
    return comp


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def _refine_epsilon_for_rules(comp: Comparison, n_extra: int = 8) -> None:
    """Add ε levels where the rules decide, so that the ε-front selection is not limited by level spacing.

    For each rule and structure: the rule's own ρ_min, and ``n_extra``
    levels between the selected level and the next higher one (where a
    cut-off or cost bound stops the selection).
    """
    from ...methods.epsilon import epsilon_front

    for _ in range(2):  # second pass: ρ_min taken from another rule's refined selection
        for rule in comp.settings.rules:
            for sid in list(comp.epsilon):
                front = comp.fronts("epsilon").get(sid)
                if front is None or front.empty:
                    continue
                rho_min = _rule_rho_min(comp, rule, "epsilon")
                levels = []
                if rho_min is not None and not np.isclose(front["epsilon"], rho_min, rtol=0, atol=1e-9).any():
                    levels.append(rho_min)
                sel = _select(comp, rule, sid, front, rho_min)
                if sel.ok and (rule.cutoff_min_hz is not None or rule.cost_max is not None) and rule.objective == "maximize_margin":
                    r0 = float(sel.design["vector_margin"])
                    above = front.loc[front["vector_margin"] > r0 + 1e-9, "vector_margin"]
                    if len(above):
                        r1 = float(above.min())
                        if r1 - r0 > 1e-4:
                            levels += list(np.linspace(r0, r1, n_extra + 2)[1:-1])
                if not levels:
                    continue
                try:
                    extra = epsilon_front(comp.problem, sid, levels=levels).to_frame()
                except Exception as exc:
                    comp.failures[f"epsilon {sid} (rule {rule.name})"] = _one_line(exc)
                    continue
                comp.epsilon[sid] = (pd.concat([comp.epsilon[sid], extra], ignore_index=True)
                                     .sort_values("epsilon", ascending=False, kind="stable").reset_index(drop=True))


# ------------------------------------------------------------------ selection
def _rule_rho_min(comp: Comparison, rule: SelectionRule, kind: str) -> float | None:
    if rule.rho_min_from is None:
        return rule.rho_min
    src_rule = next(r for r in comp.settings.rules if r.name == rule.rho_min_from[0])
    sid = rule.rho_min_from[1]
    # from the grid front whatever ``kind``: the ε-front table then answers "least C at
    # the robustness of the design the reference rule picked", comparable across fronts
    kind = "grid" if sid in comp.baselines else kind
    front = comp.fronts(kind).get(sid)
    if front is None:
        return None
    sel = _select(comp, src_rule, sid, front, _rule_rho_min(comp, src_rule, kind))
    return float(sel.design["vector_margin"]) if sel.ok else None


def _select(comp: Comparison, rule: SelectionRule, sid: str, front: pd.DataFrame, rho_min):
    if rule.cutoff_min_hz is not None:
        front = add_cutoff(front, comp.problem, sid, rule.stiffness)
    return select_design(front, cost_max=rule.cost_max, rho_min=rho_min, cutoff_min_hz=rule.cutoff_min_hz,
                         objective=rule.objective)


def selection_table(comp: Comparison, rule: SelectionRule, kind: str = "grid", published: dict | None = None) -> pd.DataFrame:
    """The design ``rule`` selects on each structure's ``kind`` front, one row per structure.

    Columns: ``structure``, ``front``, the parameters, ``vector_margin``,
    ``transparency_cost``, ``cutoff_hz`` (at the rule's stiffness, or the
    problem's selection stiffness), ``w_min``, ``w_max`` (weighted-sum
    weights picking the design, grid front only), ``note`` (why nothing is
    feasible); with ``published``, the published values (``paper_*``) and
    the differences (``d_*``) and ``pass``.
    """
    problem = comp.problem
    rho_min = _rule_rho_min(comp, rule, kind)
    fronts = comp.fronts(kind)
    pnames = list(dict.fromkeys(n for sid in problem.structures for n in problem.structures[sid].param_names))
    pub = (published or {}).get("selection", {}).get(rule.name, {})
    tol = (published or {}).get("selection_tolerance", {}).get(rule.name, {})
    rows = []
    for sid in problem.structures:
        row: dict[str, Any] = {"structure": sid, "front": kind}
        for n in pnames:
            row[n] = np.nan
        row.update(vector_margin=np.nan, transparency_cost=np.nan)
        row.update({f"stable_{sc}": np.nan for sc in problem.stability_scenarios})
        row.update(cutoff_hz=np.nan, w_min=np.nan, w_max=np.nan, note="")
        front = fronts.get(sid)
        if rho_min is None and rule.rho_min_from is not None:
            row["note"] = f"no rho_min: rule {rule.rho_min_from[0]} selected nothing for {rule.rho_min_from[1]}"
        elif front is None or front.empty:
            row["note"] = "no front"
        else:
            sel = _select(comp, rule, sid, front, rho_min)
            if not sel.ok:
                row["note"] = sel.message()
            else:
                d = sel.design
                for n in problem.structures[sid].param_names:
                    row[n] = float(d[n])
                row["vector_margin"] = float(d["vector_margin"])
                row["transparency_cost"] = float(d["transparency_cost"])
                k = rule.stiffness if rule.cutoff_min_hz is not None else problem.selection_stiffness
                th = np.array([[float(d[n]) for n in problem.structures[sid].param_names]])
                row.update(scenario_verdicts(problem, sid, th))
                hz, why = cutoff_with_reason(problem, sid, th, k)
                row["cutoff_hz"] = hz
                if why:
                    row["note"] = why
                if kind == "grid" and sid in comp.baselines:  # the scan's weights refer to grid designs
                    w = weight_of_design(comp.baselines[sid].front_weighted_sum, row["transparency_cost"], row["vector_margin"])
                    row["w_min"], row["w_max"] = w["w_min"], w["w_max"]
                    if not w["exact"]:
                        row["note"] = "; ".join(x for x in (row["note"], "not a weighted-sum minimiser; w of the nearest "
                                                            f"(distance {w['distance']:.3g})") if x)
        if pub:
            p = pub.get(sid, {})
            ok = True
            for key in [*pnames, "vector_margin", "transparency_cost", "w"]:
                if key not in p:
                    continue
                ours = row["w_min"] if key == "w" else row[key]
                row[f"paper_{key}"] = float(p[key])
                row[f"d_{key}"] = ours - float(p[key]) if key != "w" else np.nan
                if key == "w":
                    continue
                if key in tol and not (abs(ours - float(p[key])) <= float(tol[key])):
                    ok = False
            # pass/fail on the keys the published file gives a tolerance for
            row["pass"] = bool(ok) if p and any(k in tol for k in p) else np.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    if pub:
        out = out.drop(columns=[c for c in out if c.startswith("d_w")], errors="ignore")
    return out


def scenario_verdicts(problem: Problem, sid: str, theta: np.ndarray) -> dict[str, bool]:
    """``stable_<scenario>`` of one design (``theta`` shape (1, n)) for every stability scenario.

    The evaluator's own per-scenario columns (interface I1) where it gives
    them, else one evaluator per scenario.
    """
    r = problem.evaluator(sid).evaluate(theta)
    out = {}
    for sc in problem.stability_scenarios:
        key = f"stable_{sc}"
        v = r[key] if key in r else problem.evaluator(sid, stability_scenarios=(sc,)).evaluate(theta)["stable"]
        out[key] = bool(np.asarray(v)[0])
    return out


def cutoff_with_reason(problem: Problem, sid: str, theta: np.ndarray, k_e: float) -> tuple[float, str]:
    """ω_c [Hz] of T_disp at ``k_e`` [N/m] of one design, NaN with the reason where that loop is unstable (I2)."""
    from ...methods.metrics import DesignEvaluator

    ev = problem.evaluator(sid)
    corner = np.array([[0.0, 0.0, float(k_e)]])
    if hasattr(ev, "stable_at"):
        stable = bool(np.asarray(ev.stable_at(theta, corner))[0])
    else:  # before I2: the loop with Z_eq = k_e / s alone as the stability corner
        spec = problem.structure(sid)
        one = DesignEvaluator(spec.structure, problem.plant, problem.robustness_corners(), corner,
                              problem.robustness.grid, problem.transparency)
        stable = bool(one.evaluate(theta)["stable"][0])
    if not stable:
        return float("nan"), f"omega_c: none, the closed loop is unstable at k_e = {k_e:g} N/m"
    hz = float(ev.cutoff_hz(theta, k_e)[0])
    return hz, "" if math.isfinite(hz) else f"omega_c: not found at k_e = {k_e:g} N/m"


# ------------------------------------------------------------------ comparison
def comparison_tables(comp: Comparison, kind: str) -> dict[str, pd.DataFrame]:
    """Fair-comparison tables of the ``kind`` fronts.

    Returns
    -------
    dict
        ``best`` (:func:`~robust_phri.methods.fronts.selection.best_intervals`),
        ``dominance`` (each structure against the first one, ρ intervals),
        ``gaps`` (largest envelope gap of each pair), ``hypervolume`` (with
        the reference point in the columns ``c_ref``, ``rho_ref``).
    """
    fronts = {k: v for k, v in comp.fronts(kind).items() if len(v)}
    names = list(fronts)
    out: dict[str, pd.DataFrame] = {}
    out["best"] = best_intervals(fronts)
    dom = []
    if names:
        ref = names[0]
        for sid in names[1:]:
            d = dominance_intervals(fronts[sid], fronts[ref], names=(sid, ref))
            d.insert(0, "pair", f"{sid} vs {ref}")
            dom.append(d)
    out["dominance"] = pd.concat(dom, ignore_index=True) if dom else pd.DataFrame(
        columns=["pair", "rho_from", "rho_to", "better", "max_gap", "rho_at_max_gap"])
    gaps = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            g = largest_gap(fronts[a], fronts[b])
            gaps.append({"front_a": a, "front_b": b, "largest_gap": g["gap"], "rho": g["rho"],
                         "cost_a": g["cost_a"], "cost_b": g["cost_b"]})
    out["gaps"] = pd.DataFrame(gaps, columns=["front_a", "front_b", "largest_gap", "rho", "cost_a", "cost_b"])
    if fronts:
        hv, ref_pt = hypervolumes(fronts)
        hv["c_ref"], hv["rho_ref"] = ref_pt
        out["hypervolume"] = hv
    else:
        out["hypervolume"] = pd.DataFrame(columns=["front", "hypervolume", "points", "c_ref", "rho_ref"])
    return out


# ------------------------------------------------------------------ reproduction
def reproduction_table(comp: Comparison, published: dict, selections: Mapping[str, pd.DataFrame] | None = None) -> pd.DataFrame:
    """Every published number beside ours: ``item``, ``paper``, ``ours``, ``difference``, ``tolerance``, ``result``.

    ``result`` is ``pass``, ``FAIL`` or ``known gap`` (a documented
    discrepancy of the reference model, not counted as a failure).
    ``selections`` (rule → grid-front :func:`selection_table`) adds the
    selected designs' parameters.
    """
    from ...methods.scan import evaluate

    problem = comp.problem
    rows = []

    def add(item, paper, ours, tol, known_gap=False, diff=None):
        if diff is None:
            diff = ours - paper if isinstance(ours, float) and isinstance(paper, float) else np.nan
        if isinstance(tol, float):
            ok = bool(np.isfinite(diff) and abs(diff) <= tol + 1e-12)
        else:
            ok = bool(tol)
        res = "pass" if ok else ("known gap" if known_gap else "FAIL")
        rows.append({"item": item, "paper": paper, "ours": ours, "difference": diff,
                     "tolerance": tol if isinstance(tol, float) else np.nan, "result": res})

    ptol = published.get("point_tolerance", {})
    for p in published.get("point", []):
        if p["structure"] not in problem.structures:  # published for a structure this problem lacks
            continue
        e = evaluate(problem, p["structure"], p["params"])
        where = f"{p['structure']} ({', '.join(f'{v:g}' for v in p['params'].values())})"
        add(f"rho at {where}", float(p["vector_margin"]), e.vector_margin, float(ptol.get("vector_margin", 0.005)))
        add(f"C at {where}", float(p["transparency_cost"]), e.transparency_cost, float(ptol.get("transparency_cost", 0.3)))
    ctol = float(published.get("cutoff_tolerance", {}).get("hz", 0.01))
    for c in published.get("cutoff", []):
        if c["structure"] not in problem.structures:  # published for a structure this problem lacks
            continue
        e = evaluate(problem, c["structure"], c["params"])
        where = f"{c['structure']} ({', '.join(f'{v:g}' for v in c['params'].values())})"
        add(f"omega_c [Hz] at {where} vs independent value (paper: >= {c['bound_hz']:g})",
            float(c["expected_hz"]), e.cutoff_hz, ctol)
    btol = float(published.get("boundary_tolerance", {}).get("vector_margin", 0.02))
    for b in published.get("boundary", []):
        if b["structure"] not in problem.structures:  # published for a structure this problem lacks
            continue
        key = next((k for k in comp.boundaries if k[0] == b["structure"]
                    and problem.scenarios[k[1]].k_eq[1] == float(b["k_eq"])), None)
        if key is None:
            from ...methods.scan import stability_boundary
            bnd = stability_boundary(problem, b["structure"], float(b["k_eq"]))
        else:
            bnd = comp.boundaries[key]
        ours = float(bnd["vector_margin"].max()) if len(bnd) else np.nan
        add(f"{b['structure']}: max rho on the k_eq = {b['k_eq']:g} N/m boundary", float(b["vector_margin"]), ours, btol)
    grid = comp.fronts("grid")
    for cs in published.get("contact_stability", []):
        for sid in cs["structures"]:
            fr = grid.get(sid)
            if fr is None:
                continue
            th = fr.loc[fr["vector_margin"] >= cs["rho_min"], list(problem.structures[sid].param_names)].to_numpy()
            st = problem.evaluator(sid, stability_scenarios=(cs["scenario"],)).evaluate(th)["stable"] if len(th) else np.array([])
            add(f"{sid}: grid-front designs with rho >= {cs['rho_min']:g} stable in {cs['scenario']} (count stable/all)",
                float(len(th)), float(st.sum()), bool(len(th) and st.all()), diff=float(st.sum() - len(th)))
    of = published.get("on_front")
    if of:
        for p in published.get("point", []):
            fr = grid.get(p["structure"])
            if fr is None:
                continue
            e = evaluate(problem, p["structure"], p["params"])
            best = float(min_cost_at_margin(fr, e.vector_margin)[0])
            where = f"{p['structure']} ({', '.join(f'{v:g}' for v in p['params'].values())})"
            add(f"{where} on the grid front: its C vs front min C at its rho", e.transparency_cost, best, float(of["tolerance"]))
    fc = published.get("front_at_cost")
    if fc and fc["structure"] in grid:
        fr = grid[fc["structure"]]
        ours = float(fr.loc[fr["transparency_cost"] <= fc["cost"], "vector_margin"].max())
        add(f"{fc['structure']} grid front: max rho with C <= {fc['cost']:g}", float(fc["vector_margin"]), ours,
            float(fc["tolerance"]), known_gap=bool(fc.get("known_gap", False)))
    dm = published.get("dominance")
    if dm:
        levels = np.asarray(dm["rho"], dtype=float)
        for a, b in dm["order"]:
            if a in grid and b in grid:
                ca, cb = min_cost_at_margin(grid[a], levels), min_cost_at_margin(grid[b], levels)
                n_ok = int(np.sum(ca < cb))
                add(f"grid front C({a}) < C({b}) at rho = {levels[0]:g} … {levels[-1]:g} (count of levels)",
                    float(levels.size), float(n_ok), n_ok == levels.size, diff=float(n_ok - levels.size))
    for rule, tab in (selections or {}).items():
        pub = published.get("selection", {}).get(rule, {})
        tol = published.get("selection_tolerance", {}).get(rule, {})
        for _, r in tab.iterrows():
            p = pub.get(r["structure"])
            if not p:
                continue
            for key in [k for k in p if k in tab.columns and k in tol]:
                add(f"{rule}: {key} selected for {r['structure']} (grid front)", float(p[key]), float(r[key]),
                    float(tol.get(key, 0.0)))
    return pd.DataFrame(rows, columns=["item", "paper", "ours", "difference", "tolerance", "result"])


# ------------------------------------------------------------------ problem rendering
def _poly(c) -> str:
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        p = n - i
        if a == 0:
            continue
        s = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        terms.append(f"{a:g}" + (f" {s}" if s else ""))
    return " + ".join(terms) or "0"


def problem_tables(problem: Problem) -> dict[str, pd.DataFrame]:
    """The problem as tables, rendered from the parsed problem file (nothing retyped).

    Returns
    -------
    dict
        ``plant`` (G, H: numerator, denominator, delay [s]; for a plant given
        as frequency-response data one row of P: ``data`` file, ``points``,
        ``f_min_hz``, ``f_max_hz`` [Hz], ``rhp_poles``, ``interpolation``),
        ``scenarios`` (bounds of m_eq [kg], b_eq [N s/m], k_eq [N/m], role),
        ``settings`` (frequency grids and metric settings), ``structures``
        (type, fixed settings, parameter ranges and steps).
    """
    pl = problem.plant
    if isinstance(pl, Plant):
        plant = pd.DataFrame([
            {"block": n, "numerator": _poly(tf.num), "denominator": _poly(tf.den), "delay_s": tf.delay}
            for n, tf in (("G (robot velocity loop)", pl.G), ("H (force filter)", pl.H))
        ])
    else:  # measured: only P = G H is known, G, H and the dead time not separately
        lo, hi = pl.frequency_range_hz
        raw = problem.raw.get("plant", {}) if problem.raw else {}
        plant = pd.DataFrame([{"block": "P = G H (frequency-response data)",
                               "data": raw.get("frd") or getattr(pl, "source", "") or "(Python object)",
                               "points": int(pl.f_hz.size), "f_min_hz": lo, "f_max_hz": hi,
                               "rhp_poles": pl.rhp_poles(), "interpolation": pl.INTERPOLATION}])
    sc = []
    for name, b in problem.scenarios.items():
        role = []
        if name == problem.robustness.scenario:
            role.append(f"rho {'box' if problem.robustness.worst_case == 'box' else 'corners'} at k_eq = {problem.robustness.k_eq:g} N/m")
        if name in problem.stability_scenarios:
            role.append("stability")
        sc.append({"scenario": name, "description": problem.scenario_descriptions.get(name, ""),
                   "m_eq_kg": f"[{b.m_eq[0]:g}, {b.m_eq[1]:g}]", "b_eq_Ns_per_m": f"[{b.b_eq[0]:g}, {b.b_eq[1]:g}]",
                   "k_eq_N_per_m": f"[{b.k_eq[0]:g}, {b.k_eq[1]:g}]", "role": "; ".join(role)})
    g, tr = problem.robustness.grid, problem.transparency
    settings = pd.DataFrame([
        {"setting": "rho / stability grid", "value": f"{g.f_min_hz:g}–{g.f_max_hz:g} Hz, {g.points_per_decade} points/decade ({g.hz().size} points)"},
        {"setting": "transparency grid", "value": f"{tr.f_min_hz:g}–{tr.f_max_hz:g} Hz, {tr.n_points} log-spaced points"},
        {"setting": "transparency weight", "value": f"Butterworth order {tr.weight_order}, cut-off {tr.weight_cutoff_hz:g} Hz"},
        {"setting": "transparency reference", "value": f"Z_ref = {tr.z_ref:g} N s/m, log base {tr.log_base:g}"},
        {"setting": "cut-off stiffness k_e", "value": f"{problem.selection_stiffness:g} N/m"},
        {"setting": "weighted-sum step", "value": f"w step {problem.w_step:g}"},
        {"setting": "worst case", "value": "box (exact over the impedance box)" if problem.robustness.worst_case == "box"
         else ("corners (the paper's conservative rho)" if (problem.raw or {}).get("report", {}).get("paper")
               else "corners (conservative rho over the robustness corners)")},
    ])
    st = []
    for sid, spec in problem.structures.items():
        for p in spec.parameters:
            st.append({"structure": sid, "type": spec.type,
                       "settings": ", ".join(f"{k}={v:g}" for k, v in spec.structure.settings.items()),
                       "parameter": p.name, "unit": p.unit, "lower": p.lower, "upper": p.upper, "step": p.step,
                       "spacing": p.spacing, "grid_points": p.grid().size})
    return {"plant": plant, "scenarios": pd.DataFrame(sc), "settings": settings, "structures": pd.DataFrame(st)}


def _raw_has(raw: Mapping, path: str) -> bool:
    node = raw
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return True


def _problem_setting_rows(problem: Problem) -> list[tuple[str, Any, bool]]:
    """``(field path, value, defaulted)`` of every problem setting that changes a number.

    ``Problem.settings`` (interface I4) where the problem has it; else built
    from the parsed fields, "defaulted" meaning absent from the file.
    """
    rows = getattr(problem, "settings", None)
    if rows is not None:
        return [(str(f), v, bool(d)) for f, v, d in rows]
    rb, g, tr = problem.robustness, problem.robustness.grid, problem.transparency
    values = [
        ("robustness.scenario", rb.scenario), ("robustness.k_eq", rb.k_eq), ("robustness.worst_case", rb.worst_case),
        ("robustness.f_min_hz", g.f_min_hz), ("robustness.f_max_hz", g.f_max_hz),
        ("robustness.points_per_decade", g.points_per_decade),
        ("stability.scenarios", ", ".join(problem.stability_scenarios)),
        ("transparency.f_min_hz", tr.f_min_hz), ("transparency.f_max_hz", tr.f_max_hz),
        ("transparency.n_points", tr.n_points), ("transparency.log_base", tr.log_base), ("transparency.z_ref", tr.z_ref),
        ("transparency.weight_order", tr.weight_order), ("transparency.weight_cutoff_hz", tr.weight_cutoff_hz),
        ("selection.stiffness", problem.selection_stiffness), ("weighted_sum.w_step", problem.w_step),
    ]
    raw = problem.raw or {}
    return [(f, v, not _raw_has(raw, f)) for f, v in values]


def settings_table(problem: Problem, settings: ReportSettings | None = None) -> pd.DataFrame:
    """Every setting that changes a number: ``setting`` (field path), ``value``, ``default`` ("(default)" or "").

    The problem's settings (:func:`_problem_setting_rows`), then the
    ``[report]`` ones (ε levels, cut-off stiffnesses, boundary scenarios).
    """
    rows = _problem_setting_rows(problem)
    if settings is not None:
        rows += [("report.epsilon_levels", settings.epsilon_levels, "report.epsilon_levels" in settings.defaulted),
                 ("report.cutoff_stiffness", ", ".join(f"{k:g}" for k in settings.cutoff_stiffness),
                  "report.cutoff_stiffness" in settings.defaulted),
                 ("report.boundary_scenarios", ", ".join(settings.boundary_scenarios) or "(none)",
                  "report.boundary_scenarios" in settings.defaulted)]

    def fmt(v):
        if isinstance(v, float):
            return "e" if v == math.e else f"{v:g}"
        if isinstance(v, (tuple, list)):
            return ", ".join(map(str, v))
        return str(v)

    return pd.DataFrame([{"setting": f, "value": fmt(v), "default": "(default)" if d else ""} for f, v, d in rows],
                        columns=["setting", "value", "default"])


# ------------------------------------------------------------------ figures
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


def _cite(comp: Comparison, where: str) -> str:
    """``" (paper <where>)"`` when the problem asks for the paper's references (``[report] paper``), else ""."""
    return f" (paper {where})" if comp.settings.paper else ""


def _grid_selection(selections, rule: str, sid: str | None = None) -> pd.DataFrame:
    """Rows of ``rule``'s grid-front selection table with a selected design (of ``sid`` only, if given)."""
    t = (selections.get(rule) or {}).get("grid")
    if t is None:
        return pd.DataFrame()
    keep = np.isfinite(t["transparency_cost"].to_numpy(float))
    if sid is not None:
        keep &= (t["structure"] == sid).to_numpy()
    return t[keep]


def _slice_design(comp: Comparison, selections, sid: str) -> tuple[pd.Series | None, str]:
    """The design a map slice of ``sid`` goes through: the first rule's grid selection, else the most robust grid design."""
    for rule in comp.settings.rules:
        t = _grid_selection(selections, rule.name, sid)
        if len(t):
            return t.iloc[0], f"design selected by rule {rule.name}"
    fr = comp.fronts("grid").get(sid)
    if fr is None or fr.empty:
        return None, "no stable grid design"
    return fr.iloc[int(np.argmax(fr["vector_margin"].to_numpy()))], "most robust stable grid design"


def map_tables(comp: Comparison, selections) -> tuple[dict[str, pd.DataFrame], dict[str, str], list[str]]:
    """The 2-D tables the maps show: the whole grid of 2-parameter structures, a slice of the others.

    A structure with more than two parameters is shown over its first two,
    the others fixed at the grid values nearest the design of
    :func:`_slice_design` (the selected, else the most robust, design).

    Returns
    -------
    tables : dict structure → scan rows of the map
    slices : dict structure → the slice, in words (structures with > 2 parameters)
    skipped : list of "structure: reason"
    """
    problem = comp.problem
    tables, slices, skipped = {}, {}, []
    for sid, b in comp.baselines.items():
        spec = problem.structures[sid]
        names = list(spec.param_names)
        if len(names) < 2:
            skipped.append(f"{sid}: one parameter, nothing to map")
            continue
        if len(names) == 2:
            tables[sid] = b.grid
            continue
        design, why = _slice_design(comp, selections, sid)
        if design is None:
            skipped.append(f"{sid}: {len(names)} parameters and {why}, so no design to slice through")
            continue
        t, keep, fixed = b.grid, np.ones(len(b.grid), bool), []
        for p in spec.parameters[2:]:
            col = t[p.name].to_numpy(float)
            axis = np.unique(col)
            v = axis[int(np.argmin(np.abs(axis - float(design[p.name]))))]
            keep &= col == v
            fixed.append(f"{p.name} = {v:.4g}" + (f" {p.unit}" if p.unit not in ("", "-") else ""))
        tables[sid] = t[keep]
        slices[sid] = (f"{sid}: slice at {', '.join(fixed)}, through the {why} "
                       f"({', '.join(f'{n} = {float(design[n]):.4g}' for n in names)})")
    return tables, slices, skipped


def _pareto(comp, selections):
    from . import figures as F

    st, problem = comp.settings, comp.problem
    grid, ws, eps = comp.fronts("grid"), comp.fronts("weighted_sum"), comp.fronts("epsilon")
    fr = {sid: {"grid": grid.get(sid), "weighted_sum": ws.get(sid), "epsilon": eps.get(sid)} for sid in problem.structures}
    first = st.rules[0] if st.rules else None
    sel_grid = {sid: _grid_selection(selections, first.name, sid) for sid in problem.structures} if first else {}
    cmax = next((r.cost_max for r in st.rules if r.cost_max is not None), None)
    rmin = next((r.rho_min for r in st.rules if r.rho_min is not None), None)
    fig = F.pareto_figure(fr, comp.labels(), sel_grid, cmax, rmin)
    cap = ("Pareto fronts of every structure: ε-constraint fronts (lines), non-dominated grid points (dots), "
           "weighted-sum minimisers (open markers)" + (f"; filled: designs selected by rule {first.name}" if first else "")
           + _cite(comp, "Figs. 5–6") + ".")
    return {"pareto_fronts": (fig, cap, {})}


def _maps(comp, selections):
    from . import figures as F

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
    bnd = {sid: {f"boundary k_eq = {problem.scenarios[sc].k_eq[1]:g} N/m ({sc})": comp.boundaries[(sid, sc)]
                 for sc in st.boundary_scenarios if (sid, sc) in comp.boundaries} for sid in tables}
    bdata = {f"boundary_{sid}_{sc}": b for (sid, sc), b in comp.boundaries.items()}
    sl = ("; " + "; ".join(slices.values())) if slices else ""
    drawn = [sc for sc in st.boundary_scenarios if any((sid, sc) in comp.boundaries for sid in tables)]
    return {
        "transparency_maps": (F.map_figure(tables, names, units, labels, "transparency_cost"),
                              f"Transparency maps: C over the parameter grid{_cite(comp, 'Fig. 2')}{sl}; data: <structure>/grid.parquet.", {}),
        "robustness_maps": (F.map_figure(tables, names, units, labels, "vector_margin", bnd),
                            f"Conservative robustness maps: ρ at k_eq = {problem.robustness.k_eq:g} N/m, blank where unstable in "
                            f"{', '.join(problem.stability_scenarios)}"
                            + (f"; dots: stability boundaries at the upper k_eq of {', '.join(drawn)}" if drawn else "")
                            + f"{_cite(comp, 'Fig. 4')}{sl}; data: <structure>/grid.parquet"
                            + (" and the boundary CSVs." if bdata else "."), bdata),
    }


_LINE_STYLES = ("solid", "dashed", "dotted", "dash-dotted")


def _cutoff(comp, selections):
    from . import figures as F

    problem, st = comp.problem, comp.settings
    labels = comp.labels()
    # ω_c against ρ on the grid front, from the cut-off rule's ρ_min upwards
    rule_c = next((r for r in st.rules if r.cutoff_min_hz is not None), None)
    lo = rule_c.rho_min if rule_c and rule_c.rho_min is not None else None
    cdata = {}
    for sid, g in comp.fronts("grid").items():
        d = (g if lo is None else g[g["vector_margin"] >= lo]).copy()
        if d.empty:
            continue
        for k in st.cutoff_stiffness:
            d = add_cutoff(d, problem, sid, k, F.cutoff_column(k))
        cdata[sid] = d
    if not cdata:
        comp.notes["cutoff_vs_rho"] = "Cut-off ω_c against ρ: not drawn, no structure has a grid front."
        return {}
    sel_c = {}
    if rule_c is not None:
        for sid in cdata:
            s = _grid_selection(selections, rule_c.name, sid).copy()
            if len(s):
                s = add_cutoff(s, problem, sid, st.cutoff_stiffness[0], F.cutoff_column(st.cutoff_stiffness[0]))
            sel_c[sid] = s
    fig = F.cutoff_figure(cdata, st.cutoff_stiffness, labels, sel_c, rule_c.cutoff_min_hz if rule_c else None)
    long = pd.concat([d.assign(structure=sid) for sid, d in cdata.items()], ignore_index=True)
    cols = ["structure", *dict.fromkeys(n for sid in cdata for n in problem.structures[sid].param_names),
            "vector_margin", "transparency_cost", *[F.cutoff_column(k) for k in st.cutoff_stiffness]]
    ks = st.cutoff_stiffness
    styles = ", ".join(_LINE_STYLES[i % 4] for i in range(len(ks)))
    which = "all grid-front designs" if lo is None else f"the grid-front designs with ρ ≥ {lo:g}"
    cap = (f"Cut-off ω_c of T_disp against ρ for {which}, at k_e = {', '.join(f'{k:g}' for k in ks)} N/m "
           f"({styles}{'' if not st.paper else '; paper Fig. 7'}); gaps: the closed loop at that k_e is unstable (no ω_c)"
           + (f"; filled: designs selected by rule {rule_c.name}" if sel_c and any(len(v) for v in sel_c.values()) else "") + ".")
    return {"cutoff_vs_rho": (fig, cap, {"cutoff_vs_rho": long[cols]})}


def _selected_designs(comp, selections) -> list:
    """(structure, params, label, ρ) of every distinct design a rule selected on a grid front."""
    problem, labels = comp.problem, comp.labels()
    picked: dict[tuple, list] = {}  # one curve per distinct design, naming every rule that picked it
    for rule in comp.settings.rules:
        for _, r in _grid_selection(selections, rule.name).iterrows():
            sid = r["structure"]
            params = {n: float(r[n]) for n in problem.structures[sid].param_names}
            key = (sid, tuple(params.values()))
            picked.setdefault(key, [sid, params, [], float(r["vector_margin"])])[2].append(rule.name)
    return [(sid, params, f"{', '.join(rules)}: {labels[sid]} ({', '.join(f'{v:.4g}' for v in params.values())})", rho)
            for sid, params, rules, rho in picked.values()]


def _designs_or_note(comp, selections, name: str, what: str) -> list:
    """:func:`_selected_designs`; when there are none, ``comp.notes[name]`` says why ``what`` is not drawn."""
    designs = _selected_designs(comp, selections)
    if not designs:
        why = ("the problem has no selection rule ([report.selection.<name>])" if not comp.settings.rules else
               f"no rule ({', '.join(r.name for r in comp.settings.rules)}) selected a design on a grid front")
        comp.notes[name] = f"{what} of the selected designs: not drawn, {why}."
    return designs


def _bode(comp, selections):
    from . import figures as F

    problem = comp.problem
    designs = _designs_or_note(comp, selections, "parasitic_impedance", "Parasitic impedance |ΔZ|")
    if not designs:
        return {}
    f_hz = _bode_frequencies(problem.plant)
    fig = F.bode_figure(problem, [d[:3] for d in designs], f_hz)
    s = 2j * np.pi * f_hz
    bode = pd.DataFrame({"f_hz": f_hz})
    for sid, params, lab, _ in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        bode[lab] = np.abs(spec.structure.impedance(s, th)[0]) / np.abs(problem.plant(s))
    return {"parasitic_impedance": (fig, "Parasitic impedance |ΔZ| = |Z_c|/|P| of the selected designs; shaded: the band of the cost C.",
                                    {"parasitic_impedance": bode})}


def _nyquist(comp, selections):
    from . import figures as F
    from ...model.loop import equivalent_impedance

    problem = comp.problem
    designs = _designs_or_note(comp, selections, "nyquist", "Nyquist plots")
    if not designs:
        return {}
    omega = 2 * np.pi * np.logspace(math.log10(problem.robustness.grid.f_min_hz), math.log10(problem.robustness.grid.f_max_hz), 401)
    fig = F.nyquist_figure(problem, designs, omega)
    rows = []
    for sid, params, lab, rho in designs:
        spec = problem.structure(sid)
        th = np.array([[params[n] for n in spec.param_names]])
        zc = spec.structure.impedance(1j * omega, th)[0]
        for m, b, k in problem.robustness_corners():
            L = problem.plant(1j * omega) * equivalent_impedance(1j * omega, m, b, k) / zc
            rows.append(pd.DataFrame({"design": lab, "m_eq": m, "b_eq": b, "k_eq": k, "omega": omega,
                                      "re_L": L.real, "im_L": L.imag, "rho": rho}))
    touch = ("The curves touch the circle at the worst corner." if problem.robustness.worst_case == "corners" else
             "ρ is the exact worst case over the whole box (worst_case = \"box\"): the corner curves touch the "
             "circle only where a corner is the box's nearest point.")
    return {"nyquist": (fig, "Nyquist plots of L at the robustness corners for the selected designs (dotted: negative "
                        "frequencies); dashed circle: |1 + L| = ρ around −1. " + touch,
                        {"nyquist": pd.concat(rows, ignore_index=True)})}


#: Figure builders of :func:`report_figures`, in the report's order: name(s) → builder.
FIGURE_BUILDERS = {
    "pareto_fronts": _pareto,
    "maps": _maps,
    "cutoff_vs_rho": _cutoff,
    "parasitic_impedance": _bode,
    "nyquist": _nyquist,
}


def report_figures(comp: Comparison, selections: Mapping[str, Mapping[str, pd.DataFrame]]) -> dict[str, tuple[Any, str, dict[str, pd.DataFrame]]]:
    """All figures: name → (Figure, caption, {csv name → data behind it}).

    ``selections`` maps rule → {front kind → :func:`selection_table`}.  A
    figure that fails is recorded in ``comp.failures`` (``figure <name>``)
    and the others are still made; one that is not drawn says why in
    ``comp.notes``.
    """
    out: dict[str, tuple[Any, str, dict]] = {}
    for name, build in FIGURE_BUILDERS.items():
        try:
            out.update(build(comp, selections))
        except Exception as exc:  # one broken figure must not lose the others
            comp.failures[f"figure {name}"] = _one_line(exc)
    return out


# ------------------------------------------------------------------ rendering
def _cell(x, dash: bool = False) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (float, np.floating)):
        return ("—" if dash else "nan") if not np.isfinite(x) else f"{x:.4g}"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return str(x).replace("|", "\\|").replace("\n", " ")


class _Doc:
    """Blocks rendered both to Markdown and to HTML."""

    def __init__(self) -> None:
        self.blocks: list[tuple] = []

    def h(self, level: int, text: str):
        self.blocks.append(("h", level, text))

    def p(self, text: str):
        self.blocks.append(("p", text))

    def code(self, text: str):
        self.blocks.append(("code", text))

    def items(self, items):
        self.blocks.append(("ul", list(items)))

    def table(self, df: pd.DataFrame, csv: str, dash: tuple[str, ...] = ()):
        """``dash``: columns whose missing values mean "none" (shown as an em dash, empty in the CSV)."""
        self.blocks.append(("table", df, csv, tuple(dash)))

    def fig(self, png: str, caption: str):
        self.blocks.append(("fig", png, caption))

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "code":
                out.append("```\n" + b[1] + "\n```")
            elif b[0] == "ul":
                out.append("\n".join(f"- {x}" for x in b[1]))
            elif b[0] == "table":
                df, csv = b[1], b[2]
                lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
                dash = [c in b[3] for c in df.columns]
                lines += ["| " + " | ".join(_cell(v, d) for v, d in zip(row, dash)) + " |" for row in df.itertuples(index=False)]
                out.append("\n".join(lines) + f"\n\n<sub>data: [{csv}]({csv})</sub>")
            elif b[0] == "fig":
                out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        return "\n\n".join(out) + "\n"

    def html(self, root: Path, title: str) -> str:
        e = html.escape
        out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(title)}</title><style>"
               "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
               "table{border-collapse:collapse;font-size:13px;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px}"
               "th{background:#eee}img{max-width:100%}pre{background:#f4f4f4;padding:0.5em}figcaption{font-style:italic}"
               "</style></head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{_inline(b[1])}</p>")
            elif b[0] == "code":
                out.append(f"<pre>{e(b[1])}</pre>")
            elif b[0] == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in b[1]) + "</ul>")
            elif b[0] == "table":
                df, csv = b[1], b[2]
                dash = [c in b[3] for c in df.columns]
                rows = "".join("<tr>" + "".join(f"<td>{e(_cell(v, d)).replace(chr(92) + '|', '|')}</td>" for v, d in zip(r, dash))
                               + "</tr>" for r in df.itertuples(index=False))
                out.append("<table><tr>" + "".join(f"<th>{e(str(c))}</th>" for c in df.columns) + f"</tr>{rows}</table>"
                           f"<small>data: <a href='{e(csv)}'>{e(csv)}</a></small>")
            elif b[0] == "fig":
                data = base64.b64encode((root / b[1]).read_bytes()).decode("ascii")
                out.append(f"<figure><img alt='{e(b[2])}' src='data:image/png;base64,{data}'>"
                           f"<figcaption>{e(b[2])}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _inline(text: str) -> str:
    """Markdown `code` and **bold** to HTML (the only inline markup the report uses)."""
    import re

    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


# ------------------------------------------------------------------ writer
def write_report(problem: Problem, out_dir: str | Path, **options) -> Path:
    """Compute (unless given) and write the comparison report under ``out_dir``; its path.

    ``options`` are those of :func:`build_report`.
    """
    return build_report(problem, out_dir, **options).report_path


def outcome_messages(comp: Comparison, scans: bool = True) -> list[str]:
    """One line per failed part (scans too unless ``scans`` is False) and per empty front of a written report."""
    lines = [f"{what} failed: {msg}" for what, msg in comp.failures.items() if scans or not what.startswith("scan ")]
    lines += [f"structure {sid}: {msg}; everything else is written to {comp.report_path.parent}" for sid, msg in comp.empty.items()]
    return lines


def build_report(
    problem: Problem,
    out_dir: str | Path,
    *,
    comparison: Comparison | None = None,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
    command: str | None = None,
    write_baselines: bool | None = None,
    scan_failures: Mapping[str, str] | None = None,
    settings: ReportSettings | None = None,
) -> Comparison:
    """Compute (unless given) and write the comparison report under ``out_dir``; the comparison.

    Every result is on disk before the report's text is made: each
    structure's scan files as soon as its scan ends, each ε-front as soon as
    it is computed.  A section that fails is named in the report (with its
    one-line error, and under "Failures") and the other sections are still
    written.

    Parameters
    ----------
    problem : Problem
    out_dir : path
    comparison : Comparison, optional
        A finished :func:`compare` result.
    baselines : mapping, optional
        Grid baselines already computed (and written) by the study runner.
    n_levels : int, optional
        ε levels per structure.
    command : str, optional
        The command that regenerates the report (shown at its top).
    write_baselines : bool, optional
        Write ``<structure>/grid.parquet`` etc. of given baselines again; by
        default only the baselines this call computes are written (at once).
    scan_failures : mapping structure → one-line error, optional
        Structures whose scan already failed (not scanned again).
    settings : ReportSettings, optional
        Already validated ``[report]`` settings.

    Returns
    -------
    Comparison
        With ``report_path`` = ``out_dir / "report.md"``, ``failures`` (the
        failed parts and sections) and ``empty`` (structures without a
        stable grid design).
    """
    from ..study import run_study, write_baseline

    t_start = time.perf_counter()
    out = Path(out_dir)
    if comparison is not None:
        settings = comparison.settings
    settings = settings or validate_report_settings(problem)
    check_n_levels(problem, n_levels)  # before the scans below
    given_scan_s = sum(b.scan_time_s for b in (baselines or {}).values()) if comparison is None else 0.0
    if comparison is None and baselines is None:
        # scans first, each written as soon as it ends (run_study), so no report work can lose one
        study = run_study(problem, out, progress_factory)
        baselines, scan_failures = study.done, {**study.failures, **(scan_failures or {})}
    elif write_baselines:
        for b in (comparison.baselines if comparison is not None else baselines).values():
            write_baseline(b, output_path(out, b.structure))

    def save_epsilon(sid, front):
        write_csv(front, output_path(out, sid, "front_epsilon.csv"))

    comp = comparison or compare(problem, baselines, n_levels, progress_factory, scan_failures=scan_failures,
                                 on_epsilon=save_epsilon, settings=settings)
    if comparison is not None:
        for sid, e in comp.epsilon.items():
            save_epsilon(sid, e)
    ctx = _ReportContext(comp, out, time.perf_counter())
    ctx.selections = _selections(comp)
    t_compute = sum(comp.timings.values())

    doc = ctx.doc
    doc.h(1, f"Comparison report: {problem.title}")
    cmd = command or shlex.join(["robust-phri", "compare", str(problem.path or "<problem file>"), "--out", str(out)])
    doc.p("Regenerate with:")
    doc.code(cmd)
    doc.p(f"robust_phri {__version__}. Source: {problem.source or 'not stated'}.")
    timing_i = len(doc.blocks)  # a placeholder, filled in at the end when the total is known
    doc.p("")
    if comp.empty:
        doc.p("**No stable design on the grid** of " + ", ".join(f"`{sid}`" for sid in comp.empty)
              + ": its fronts are empty (a result of the problem, not a failure); the sections below show the others.")

    for title, section in SECTIONS:
        ctx.run(title, section)

    if comp.failures:
        doc.h(2, "Failures")
        doc.items(f"{k}: {v}" for k, v in comp.failures.items())
    tt = pd.DataFrame([{"step": k, "time_s": round(v, 2)} for k, v in comp.timings.items()])
    doc.h(2, "Timings")
    ctx.table(tt, "timings")
    total = given_scan_s + (time.perf_counter() - t_start)  # scans done before this call (by the study runner) count too
    doc.blocks[timing_i] = ("p", f"Generating this report took {total:.0f} s wall time ({t_compute:.0f} s of it computing "
                                 f"scans, ε-fronts and boundaries; see Timings).")
    write_text(doc.markdown(), output_path(out, "report.md"))
    write_text(doc.html(out, f"Comparison report: {problem.title}"), output_path(out, "report.html"))
    comp.report_path = out / "report.md"
    return comp


@dataclass
class _ReportContext:
    """What the sections of :func:`write_report` share: the comparison, the output folder, the document."""

    comp: Comparison
    out: Path
    t0: float
    doc: "_Doc" = field(default_factory=lambda: _Doc())
    selections: dict = field(default_factory=dict)
    figures: dict | None = None

    @property
    def problem(self) -> Problem:
        return self.comp.problem

    @property
    def settings(self) -> ReportSettings:
        return self.comp.settings

    def path(self, *parts: str) -> Path:
        """An output path, refused when it leaves the output folder."""
        return output_path(self.out, *parts)

    def table(self, df: pd.DataFrame, name: str, dash: tuple[str, ...] = ()) -> None:
        """Show ``df`` and write it as ``data/<name>.csv``."""
        self.doc.table(df, f"data/{name}.csv", dash)
        write_csv(df, self.path("data", f"{name}.csv"))

    def figs(self) -> dict:
        """The report's figures, made (and saved) once."""
        if self.figures is None:
            self.figures = report_figures(self.comp, self.selections)
            _save_figures(self.out, self.figures)
        return self.figures

    def fig(self, name: str) -> None:
        """Show figure ``name``, or why it is not drawn."""
        f = self.figs()
        if name in f:
            self.doc.fig(f"figures/{name}.png", f[name][1])
        elif name in self.comp.notes:
            self.doc.p(self.comp.notes[name])
        elif f"figure {name}" in self.comp.failures:
            self.doc.p(f"**Figure {name} failed**: {self.comp.failures[f'figure {name}']}")

    def run(self, title: str, section: Callable[["_ReportContext"], None]) -> None:
        """Run one section; on an error, replace what it wrote by its name and the one-line reason."""
        n = len(self.doc.blocks)
        t0 = time.perf_counter()
        try:
            section(self)
        except Exception as exc:  # a failing section never loses the others
            del self.doc.blocks[n:]
            msg = _one_line(exc)
            self.comp.failures[f"section {title}"] = msg
            self.doc.h(2, title)
            self.doc.p(f"**This section failed**: {msg}")
        if title in _TIMED_SECTIONS and len(self.doc.blocks) > n:
            self.comp.timings[_TIMED_SECTIONS[title]] = time.perf_counter() - t0


def _selections(comp: Comparison) -> dict:
    """rule → {front kind → :func:`selection_table`}; a rule that fails is recorded and left out."""
    out = {}
    for r in comp.settings.rules:
        try:
            out[r.name] = {k: selection_table(comp, r, k, comp.settings.published_data) for k in ("grid", "epsilon")}
        except Exception as exc:
            comp.failures[f"selection {r.name}"] = _one_line(exc)
    return out


def _section_problem(ctx: _ReportContext) -> None:
    problem, doc = ctx.problem, ctx.doc
    doc.h(2, "Problem")
    if isinstance(problem.plant, Plant):
        doc.p(f"Rendered from the problem file `{problem.path}`. Plant P = G H; delays are input dead times.")
    else:
        doc.p(f"Rendered from the problem file `{problem.path}`. Plant P = G H given as frequency-response data: "
              "only P(jω) enters the metrics, so every frequency-domain result below is computed from the data; "
              "G, H and the dead time are not known separately, and the open-loop RHP pole count is as stated.")
    pt = problem_tables(problem)
    for key, title in (("plant", "Plant"), ("scenarios", "Impedance bounds per scenario"),
                       ("settings", "Frequency grids and metric settings"), ("structures", "Structures and parameter ranges")):
        doc.h(3, title)
        ctx.table(pt[key], f"problem_{key}")
    doc.h(3, "Settings")
    doc.p("Every setting that changes a number, with its value; \"(default)\": not in the problem file, the default used.")
    ctx.table(settings_table(problem, ctx.settings), "settings")


def _section_comparison(ctx: _ReportContext) -> None:
    comp, doc, problem = ctx.comp, ctx.doc, ctx.problem
    labels = comp.labels()
    doc.h(2, "Fair comparison")
    doc.p("Every structure is evaluated with the same plant, the same impedance bounds, the same frequency grids "
          "and metric settings, the same parameter bounds and grid resolution, and the same selection rules "
          "(applied after the fronts are computed). Fronts are compared through their lower envelopes "
          "C(ρ) = least C with margin ≥ ρ (piecewise linear between front points) on 4001 ρ values over the range "
          "all fronts share; crossings are located by linear interpolation.")
    ctx.fig("pareto_fronts")
    for kind, what in (("epsilon", "ε-constraint fronts"), ("grid", "grid fronts")):
        doc.h(3, f"Verdicts on the {what}")
        if not any(len(f) for f in comp.fronts(kind).values()):
            doc.p(f"No structure has one of the {what}: nothing to compare.")
            continue
        ct = comparison_tables(comp, kind)
        lines = verdicts(ct["best"], labels)
        doc.items(lines or ["(fewer than two fronts share a ρ range)"])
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


def _section_maps(ctx: _ReportContext) -> None:
    comp, doc, problem = ctx.comp, ctx.doc, ctx.problem
    doc.h(2, "Transparency and robustness maps")
    ctx.figs()
    for line in comp.notes.get("maps", []):
        doc.p(f"Map skipped: {line}.")
    for name in ("transparency_maps", "robustness_maps"):
        ctx.fig(name)
    brows = []
    for (sid, sc), b in comp.boundaries.items():
        brows.append({"structure": sid, "scenario": sc, "k_eq_N_per_m": problem.scenarios[sc].k_eq[1],
                      "boundary_points": len(b), "max_rho_on_boundary": float(b["vector_margin"].max()) if len(b) else np.nan,
                      "csv": f"data/boundary_{sid}_{sc}.csv"})
    if brows:
        doc.p("Most robust design on each stability boundary (ρ at the robustness corners): a design with a larger ρ "
              f"is stable at that k_eq for IOAC{_cite(comp, 'Sec. III-E')}.")
        ctx.table(pd.DataFrame(brows), "boundary_summary")


def _section_selection(ctx: _ReportContext) -> None:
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
        if rule.name not in ctx.selections:
            doc.p(f"**Selection failed**: {comp.failures.get(f'selection {rule.name}', 'unknown error')}")
            continue
        for kind in ("grid", "epsilon"):
            t = ctx.selections[rule.name][kind]
            if kind == "epsilon":
                t = t.drop(columns=[c for c in t if c.startswith("w_")])
            doc.p(f"On the {'grid front' if kind == 'grid' else 'ε-front'}:")
            ctx.table(t, f"selection_{rule.name}_{kind}", dash=("cutoff_hz",))
    for name in ("cutoff_vs_rho", "parasitic_impedance", "nyquist"):
        ctx.fig(name)


def _section_box(ctx: _ReportContext) -> None:
    comp, doc = ctx.comp, ctx.doc
    box = box_comparison(ctx.problem, {k: comp.fronts(k) for k in ("grid", "epsilon")})
    if box.empty:
        return
    doc.h(2, "Corners vs the exact worst case over the impedance box")
    doc.p(("The paper's ρ" if ctx.settings.paper else "The corner ρ")
          + " is the minimum of |1 + L| over the four (m_eq, b_eq) corners at the robustness stiffness, "
          "and its stability is checked at the scenario's corners. Here every design of each front is re-evaluated "
          "with `worst_case = \"box\"`: ρ is the exact distance from 0 of the value set of 1 + L over the whole "
          "(m_eq, b_eq) box (a zonotope per frequency), and stability needs 0 outside the value set over the whole "
          "stability box along the contour (zero exclusion). `rho_diff_max` is the largest corner ρ − box ρ on the "
          "front and `at_*` the design where it occurs; `stability_disagree` counts designs whose verdicts differ.")
    ctx.table(box, "box_vs_corners")


def _section_order(ctx: _ReportContext) -> None:
    if ctx.settings.optimal_order is not None:
        _write_optimal_order(ctx)


def _section_experiment(ctx: _ReportContext) -> None:
    # designs of [simulation].designs, else the last rule's grid selection
    _write_virtual_experiment(ctx, {r: s["grid"] for r, s in ctx.selections.items()})


def _section_reproduction(ctx: _ReportContext) -> None:
    comp, doc, settings = ctx.comp, ctx.doc, ctx.settings
    published = settings.published_data
    if published is None:
        return
    doc.h(2, "Reproduction of the published numbers")
    doc.p(f"Published values from `{settings.published.name}` ({published.get('source', {}).get('citation', '')}) "
          "beside ours. `known gap`: a documented discrepancy of the reference model, not counted as a failure.")
    rep = reproduction_table(comp, published, {r: s["grid"] for r, s in ctx.selections.items()})
    n_fail = int((rep["result"] == "FAIL").sum())
    doc.p(f"**{int((rep['result'] == 'pass').sum())} pass, {n_fail} fail, {int((rep['result'] == 'known gap').sum())} known gap.**")
    ctx.table(rep, "reproduction")


#: The sections of the report, in order: (title, writer).  A writer may write nothing (not asked for).
SECTIONS = (
    ("Problem", _section_problem),
    ("Fair comparison", _section_comparison),
    ("Transparency and robustness maps", _section_maps),
    ("Design selection", _section_selection),
    ("Corners vs the exact worst case over the impedance box", _section_box),
    ("Optimal fractional order", _section_order),
    ("Virtual experiment", _section_experiment),
    ("Reproduction of the published numbers", _section_reproduction),
)

#: Sections whose own computation is listed under Timings: title → step name.
_TIMED_SECTIONS = {"Corners vs the exact worst case over the impedance box": "box vs corners",
                   "Optimal fractional order": "optimal order", "Virtual experiment": "virtual experiment"}


# ------------------------------------------------------------------ virtual experiment
def _save_figures(out: Path, figs: Mapping[str, tuple]) -> None:
    """Write each ``name → (figure, caption, data)`` as figures/<name>.png and its data as data/<key>.csv."""
    import matplotlib.pyplot as plt

    for name, (fig, _cap, data) in figs.items():
        write_figure(fig, output_path(out, "figures", f"{name}.png"))
        plt.close(fig)
        for dn, df in data.items():
            write_csv(df, output_path(out, "data", f"{dn}.csv"))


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
    lo, hi = float(fr["vector_margin"].min()), float(fr["vector_margin"].max())
    return np.round(np.linspace(lo, hi, o.n_levels + 2)[1:-1], 4)


def _write_optimal_order(ctx: "_ReportContext") -> None:
    """Section "Optimal fractional order" (``[report.optimal_order]``): α*(ρ) from the free-α ε-front, the α sweep and the grid check."""
    from ...methods.studies.order import order_study

    problem, doc, o = ctx.problem, ctx.doc, ctx.settings.optimal_order
    base = o.base
    alphas, grid_alphas = np.asarray(o.alphas), np.asarray(o.grid_alphas)
    levels = order_levels(ctx.comp)
    at = o.at if o.at is not None else float(levels[len(levels) // 2])
    # at most 80 × 81 (m_F, b_F) per α (then the grid check costs about as much as the
    # α sweep), never finer than the problem's own grid of the base structure
    n_m, n_b = (min(cap, ax.size) for cap, ax in zip((80, 81), problem.structures[base].grid_axes()))
    st = order_study(problem, base, alphas, levels, grid_alphas, n_m=n_m, n_b=n_b, at=at, compared_alphas=o.compared_alphas)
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
    fig = _optimal_order_figure(st)
    cap = (f"Left: C against ρ for fixed α, the α-sweep envelope, the free-α ε-front and the grid envelope. "
           f"Middle: optimal order α*(ρ) by the three methods. Right: gain in C of the free-α optimum over α = {ref:g}.")
    _save_figures(ctx.out, {"optimal_order": (fig, cap, {})})
    doc.fig("figures/optimal_order.png", cap)


def _optimal_order_figure(st):
    """The optimal-order figure of :func:`_write_optimal_order` (fronts, α*(ρ), gain)."""
    import matplotlib.pyplot as plt

    fr = st.fronts
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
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
    ax3.plot(st.free["epsilon"], st.free["gain"], "s-", color="C2")
    ax3.set_ylabel(f"C(α = {st.summary['reference_alpha']:g}) − C(α*) [-]")
    for ax in (ax1, ax2, ax3):
        ax.set_xlabel("conservative vector margin ρ [-]")
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    return fig


def box_comparison(problem: Problem, fronts_by_kind: Mapping[str, Mapping[str, pd.DataFrame]]) -> pd.DataFrame:
    """Corner-based ρ and stability against the exact box ones, for every design of every front.

    Returns
    -------
    DataFrame
        One row per (front kind, structure): ``designs``, ``stability_disagree``
        (designs whose corner and box verdicts differ), ``rho_diff_max``
        (largest corner ρ − box ρ, ≥ 0 by construction) with ``at_<param>``
        and ``at_rho`` where it occurs.  Empty when the problem already uses
        the box, or has no front.
    """
    import copy

    from ...methods.problem import parse_problem

    if problem.robustness.worst_case != "corners" or not problem.raw:
        return pd.DataFrame()
    raw = copy.deepcopy(dict(problem.raw))
    raw["robustness"] = {**raw["robustness"], "worst_case": "box"}
    boxed = parse_problem(raw, source=problem.path or problem.name)
    rows = []
    for kind, fronts in fronts_by_kind.items():
        for sid, fr in fronts.items():
            names = list(problem.structure(sid).param_names)
            theta = fr[names].to_numpy(dtype=float)
            theta = theta[np.all(np.isfinite(theta), axis=1)]
            if not len(theta):
                continue
            rc = problem.evaluator(sid).evaluate(theta)
            rb = boxed.evaluator(sid).evaluate(theta)
            diff = rc["min_return_difference"] - rb["min_return_difference"]
            both = rc["stable"] & rb["stable"]
            i = int(np.argmax(np.where(both, diff, -np.inf))) if both.any() else 0
            row = {"front": kind, "structure": sid, "designs": len(theta),
                   "stability_disagree": int(np.sum(rc["stable"] != rb["stable"])),
                   "rho_diff_max": float(diff[i]) if both.any() else float("nan")}
            # "where" only means something when the box is strictly worse somewhere
            where = both.any() and diff[i] > 0
            row.update({f"at_{n}": float(theta[i, k]) if where else float("nan") for k, n in enumerate(names)})
            row["at_rho"] = float(rc["vector_margin"][i]) if where else float("nan")
            rows.append(row)
    return pd.DataFrame(rows)


def _experiment_designs(problem: Problem, selections: Mapping[str, pd.DataFrame] | None):
    """The designs of ``[simulation].designs``, else those the last selection rule picks on the grid fronts."""
    from ...methods.simulation import SimulationDesign, admittance_form

    sim = problem.simulation
    if sim is not None and sim.designs:
        return list(sim.designs)
    out = []
    if selections:
        t = list(selections.values())[-1]
        for _, row in t.iterrows():
            sid = row["structure"]
            spec = problem.structures[sid]
            params = {n: float(row[n]) for n in spec.param_names}
            if not all(math.isfinite(v) for v in params.values()):
                continue
            try:
                admittance_form(spec, params)
            except (ValueError, KeyError):
                continue
            out.append(SimulationDesign(sid, params, _label(problem, sid)))
    return out


def virtual_experiment(problem: Problem, selections: Mapping[str, pd.DataFrame] | None = None
                       ) -> tuple[pd.DataFrame, dict[str, tuple[Any, str, dict[str, pd.DataFrame]]]]:
    """Simulate the two-stage spring task (paper Sec. IV) for the designs to compare.

    Parameters
    ----------
    problem : Problem
        With a ``[simulation]`` table.
    selections : mapping, optional
        Rule → grid selection table; used when ``[simulation].designs`` is empty.

    Returns
    -------
    table : DataFrame
        One row per design: ``design``, ``structure``, ``alpha``, the parameters, ``vector_margin``,
        ``transparency_cost``, ``diverged`` and the metrics of :data:`robust_phri.methods.simulation.METRIC_KEYS`
        (SI units: N, J, m).
    figures : dict
        ``"experiment_time_series"`` → (Figure of F_int(t) and E_int(t), caption, {csv name → data}).
    """
    import matplotlib.pyplot as plt

    from ...methods.scan import evaluate
    from ...methods.simulation import METRIC_KEYS, admittance_form, simulate

    designs = _experiment_designs(problem, selections)
    rows, series = [], {}
    for d in designs:
        spec = problem.structure(d.structure)
        label = d.label or f"{_label(problem, d.structure)} {'/'.join(f'{v:g}' for v in d.params.values())}"
        if label in series:  # the time-series CSV has one column per label
            label = f"{label} ({len(rows) + 1})"
        alpha = admittance_form(spec, d.params)[0]
        e = evaluate(problem, d.structure, d.params)
        r = simulate(problem, d.structure, d.params)
        rows.append({"design": label, "structure": d.structure, "alpha": alpha, **d.params,
                     "vector_margin": e.vector_margin, "transparency_cost": e.transparency_cost,
                     "diverged": r.diverged, **r.metrics})
        series[label] = r.data
    table = pd.DataFrame(rows, columns=None if rows else ["design", "structure", "alpha", *METRIC_KEYS])
    figs: dict[str, tuple[Any, str, dict]] = {}
    if series:
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
        step = max(1, int(round(0.005 / problem.simulation.dt)))  # the CSV and the plot at 5 ms
        data = None
        for label, df in series.items():
            sub = df.iloc[::step]
            axes[0].plot(sub["t"], sub["F_int"], label=label, lw=1.0)
            axes[1].plot(sub["t"], sub["E_int"], label=label, lw=1.2)
            cols = sub[["t", "F_int", "E_int"]].rename(columns={"F_int": f"F_int {label}", "E_int": f"E_int {label}"})
            data = cols if data is None else data.merge(cols, on="t")
        ramp = problem.simulation.ramp_s
        for ax, yl in zip(axes, ("F_int [N]", "E_int [J]")):
            ax.axvline(ramp, color="0.5", ls=":", lw=0.8)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        cap = ("Virtual experiment: interaction force F_int(t) and energy E_int(t) = ∫ F_int v dt of the compared "
               f"designs; the dotted line ends the ramp phase (t = {ramp:g} s).")
        figs["experiment_time_series"] = (fig, cap, {"experiment_time_series": data})
    return table, figs


def virtual_experiment_verdicts(table: pd.DataFrame, paper: bool = True) -> list[str]:
    """How the simulation orders the designs; with ``paper``, whether as the paper's experiment does.

    The paper (Sec. IV-D): the ramp-phase interaction force and the energy E_int decrease as the integration
    order α is lowered (FOAC 0.4 least); the hold-phase oscillation amplitudes do not differ significantly.
    """
    ok = table[~table["diverged"].astype(bool)] if len(table) else table
    if len(ok) < 2:
        return ["fewer than two designs simulated without divergence: no ordering to compare"]
    lines = []
    by_alpha = ok.sort_values("alpha", ascending=False)
    for key, what in (("F_int_ramp_mean", "ramp-phase mean |F_int|"), ("E_int_total", "total energy E_int")):
        vals = by_alpha[key].to_numpy()
        mono = bool(np.all(np.diff(vals) < 0))
        least = ok.loc[ok[key].idxmin(), "design"]
        order = " > ".join(f"{d} {v:.4g}" for d, v in zip(by_alpha["design"], vals))
        if not paper:
            lines.append(f"{what}: {order}; least: {least}; " + ("decreases" if mono else "does not decrease")
                         + " as α is lowered.")
            continue
        lines.append(f"{what}: {order}; least: {least}. "
                     + ("**Agrees** with the paper (decreases as α is lowered; the lowest α needs the least)."
                        if mono else "**Does not agree** with the paper's ordering (decreasing with α)."))
    for key in ("A_F_int", "A_F_h", "A_P"):
        v = ok[key].to_numpy(dtype=float)
        lines.append(f"hold-phase {key}: max/min over the designs = {np.max(v) / np.min(v):.3g}"
                     + (" (the paper found no significant difference)." if paper else "."))
    div = table[table["diverged"].astype(bool)]["design"].tolist() if len(table) else []
    if div:
        lines.append(f"diverged (unstable in the task): {', '.join(div)}")
    return lines


def _write_virtual_experiment(ctx: "_ReportContext", selections: Mapping[str, pd.DataFrame]) -> None:
    """The report section of the virtual experiment (nothing when the problem has no [simulation] table)."""

    from ...methods.simulation import METRIC_UNITS, no_time_domain_model

    problem, doc = ctx.problem, ctx.doc
    paper = bool(ctx.settings.paper)
    title = "Virtual experiment" + (" (paper Sec. IV)" if paper else "")
    sim = problem.simulation
    if sim is None:
        return
    why = no_time_domain_model(problem)
    if why is not None:
        doc.h(2, title)
        doc.p(f"**Skipped** ({why}). The time-domain simulation needs "
              "G and H as transfer functions with their dead times; no model is fitted to the data here.")
        return
    table, figs = virtual_experiment(problem, selections)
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
    _save_figures(ctx.out, figs)
    for name, (fig, cap, data) in figs.items():
        doc.fig(f"figures/{name}.png", cap)
