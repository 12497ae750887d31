"""Comparison report of the structures of a problem: fronts, maps, selection, reproduction.

:func:`compare` computes everything (grid baselines, ε-fronts, stability
boundaries; no I/O); the ``*_table`` functions turn it into DataFrames; the
figures come from :mod:`robust_phri.figures`; :func:`write_report` writes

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
    baseline, :mod:`robust_phri.study`) and ``front_epsilon.csv``.

Settings come from the problem file's optional ``[report]`` table:

``published``
    File (relative to the problem file) of published values to compare with
    (e.g. ``aydin2020_published.toml``).
``cutoff_stiffness``
    Environment stiffnesses k_e of the ω_c-vs-ρ figure [N/m]
    (default: the problem's ``selection.stiffness``).
``boundary_scenarios``
    Scenarios whose upper k_eq stability boundary is drawn on the maps
    (default: every scenario other than the robustness scenario).
``epsilon_levels``
    ε levels per structure (default 100).
``selection.<name>``
    Selection rules: ``title``, ``cost_max``, ``rho_min`` or
    ``rho_min_from = "<rule>.<structure>"`` (the ρ of the design another
    rule selected for that structure on its grid front, used for both fronts), ``cutoff_min_hz``
    with ``stiffness`` [N/m] (default ``selection.stiffness``),
    ``objective`` (``"maximize_margin"`` or ``"minimize_cost"``).

A plant given as frequency-response data (:mod:`robust_phri.frd`): every
section needs only P(jω) and is computed from the data, except the plant
table (the data's file, range, RHP poles and interpolation instead of G, H
and their delays) and the virtual experiment, which is marked skipped (no
time-domain model; :func:`robust_phri.simulate.no_time_domain_model`).

Which front the tables use: the selection is applied to the grid front
(the non-dominated stable grid points: the paper's tables come from its
grid) *and* to the ε-front; both are shown, the grid front first.  The
weights w are those at which the paper's weighted-sum scan picks the
selected grid design (:func:`robust_phri.selection.weight_of_design`).
"""

from __future__ import annotations

import base64
import html
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from . import __version__
from .files import write_csv, write_figure, write_text
from .loop import Plant
from .pareto import min_cost_at_margin
from .problem import Problem, ProblemError
from .selection import (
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
    "report_settings",
    "load_published",
    "compare",
    "problem_tables",
    "selection_table",
    "comparison_tables",
    "reproduction_table",
    "report_figures",
    "write_report",
]

_OK_STATUS = ("optimal", "refined", "max_iterations")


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


@dataclass(frozen=True)
class ReportSettings:
    """The ``[report]`` table of a problem file, validated (see the module docstring)."""

    published: Path | None
    cutoff_stiffness: tuple[float, ...]
    boundary_scenarios: tuple[str, ...]
    epsilon_levels: int
    rules: tuple[SelectionRule, ...]


def _num(v, path: str, source: str, lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (lo is not None and v < lo):
        raise ProblemError(f"{source}: {path}: must be a finite number{'' if lo is None else f' >= {lo:g}'} (got {v!r})")
    return float(v)


def report_settings(problem: Problem) -> ReportSettings:
    """Validate the problem's ``[report]`` table.

    Raises
    ------
    ProblemError
        One line naming the field and the value.
    """
    src = problem.path or problem.name
    r = dict(problem.raw.get("report", {}))
    pub = r.get("published")
    if pub is not None:
        if not isinstance(pub, str) or not pub:
            raise ProblemError(f"{src}: report.published: must be a file name (got {pub!r})")
        base = Path(problem.path).parent if problem.path else Path(".")
        pub = base / pub
        if not pub.is_file():
            raise ProblemError(f"{src}: report.published: file not found (got {str(pub)!r})")
    ks = r.get("cutoff_stiffness", [problem.selection_stiffness])
    if not isinstance(ks, list) or not ks:
        raise ProblemError(f"{src}: report.cutoff_stiffness: must be a non-empty list of stiffnesses [N/m] (got {ks!r})")
    ks = tuple(_num(k, f"report.cutoff_stiffness[{i}]", src, lo=1e-12) for i, k in enumerate(ks))
    default_b = [s for s in problem.scenarios if s != problem.robustness.scenario]
    bs = r.get("boundary_scenarios", default_b)
    if not isinstance(bs, list) or any(s not in problem.scenarios for s in bs):
        raise ProblemError(f"{src}: report.boundary_scenarios: must list scenarios of {', '.join(problem.scenarios)} (got {bs!r})")
    n = r.get("epsilon_levels", 100)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ProblemError(f"{src}: report.epsilon_levels: must be an integer >= 2 (got {n!r})")
    rules = []
    sel = r.get("selection", {})
    if not isinstance(sel, dict):
        raise ProblemError(f"{src}: report.selection: must be a table of rules (got {sel!r})")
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
    return ReportSettings(pub, ks, tuple(bs), int(n), tuple(rules))


def load_published(settings: ReportSettings) -> dict | None:
    """The published-values file as a dict (None when the problem names none)."""
    if settings.published is None:
        return None
    try:
        return tomllib.loads(settings.published.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProblemError(f"{settings.published}: cannot be read as TOML: {exc}") from None


# ------------------------------------------------------------------ computation
@dataclass
class Comparison:
    """Everything the report shows, computed by :func:`compare`.

    Attributes
    ----------
    problem : Problem
    settings : ReportSettings
    baselines : dict structure → :class:`robust_phri.study.Baseline`
    epsilon : dict structure → ε-front DataFrame (all levels, incl. failed)
    boundaries : dict (structure, scenario) → stability-boundary DataFrame at the scenario's upper k_eq
    failures : dict "what" → one-line error (a failed part is reported, the rest still shown)
    timings : dict "what" → wall time [s]
    """

    problem: Problem
    settings: ReportSettings
    baselines: dict = field(default_factory=dict)
    epsilon: dict = field(default_factory=dict)
    boundaries: dict = field(default_factory=dict)
    failures: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def fronts(self, kind: str) -> dict[str, pd.DataFrame]:
        """Usable front of each structure: ``kind`` "grid", "weighted_sum" or "epsilon"."""
        out = {}
        for sid in self.problem.structures:
            if kind == "epsilon":
                e = self.epsilon.get(sid)
                if e is None:
                    continue
                ok = e["status"].isin(_OK_STATUS) & e["stable"].astype(bool) & np.isfinite(e["transparency_cost"])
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


def compare(
    problem: Problem,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> Comparison:
    """Compute the grid baselines (unless given), ε-fronts and stability boundaries.

    Parameters
    ----------
    problem : Problem
    baselines : mapping structure → Baseline, optional
        Already computed baselines (e.g. from :func:`robust_phri.study.run_study`).
    n_levels : int, optional
        ε levels per structure (default: the ``[report]`` setting).
    progress_factory : callable, optional
        ``progress_factory(label)`` → progress callback or None.
    """
    from .epsilon import epsilon_front
    from .scan import stability_boundary
    from .study import baseline

    settings = report_settings(problem)
    comp = Comparison(problem, settings, dict(baselines or {}))
    n_levels = n_levels or settings.epsilon_levels
    pf = progress_factory or (lambda label: None)
    for sid in problem.structures:
        if sid not in comp.baselines:
            t0 = time.perf_counter()
            try:
                comp.baselines[sid] = baseline(problem, sid, pf(f"scan {sid}"))
            except Exception as exc:  # one broken structure must not lose the others
                comp.failures[f"scan {sid}"] = _one_line(exc)
            comp.timings[f"scan {sid}"] = time.perf_counter() - t0
        else:
            comp.timings[f"scan {sid}"] = comp.baselines[sid].scan_time_s
        t0 = time.perf_counter()
        try:
            comp.epsilon[sid] = epsilon_front(problem, sid, n_levels=n_levels, progress=pf(f"epsilon {sid}"))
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
    _refine_epsilon_for_rules(comp, n_extra=8)
    return comp


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def _refine_epsilon_for_rules(comp: Comparison, n_extra: int = 8) -> None:
    """Add ε levels where the rules decide, so that the ε-front selection is not limited by level spacing.

    For each rule and structure: the rule's own ρ_min, and ``n_extra``
    levels between the selected level and the next higher one (where a
    cut-off or cost bound stops the selection).
    """
    from .epsilon import epsilon_front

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
                    extra = epsilon_front(comp.problem, sid, levels=levels)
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
        row.update(vector_margin=np.nan, transparency_cost=np.nan, cutoff_hz=np.nan, w_min=np.nan, w_max=np.nan, note="")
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
                row["cutoff_hz"] = float(problem.evaluator(sid).cutoff_hz(th, k)[0])
                if kind == "grid" and sid in comp.baselines:  # the scan's weights refer to grid designs
                    w = weight_of_design(comp.baselines[sid].front_weighted_sum, row["transparency_cost"], row["vector_margin"])
                    row["w_min"], row["w_max"] = w["w_min"], w["w_max"]
                    if not w["exact"]:
                        row["note"] = f"not a weighted-sum minimiser; w of the nearest (distance {w['distance']:.3g})"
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


# ------------------------------------------------------------------ comparison
def comparison_tables(comp: Comparison, kind: str) -> dict[str, pd.DataFrame]:
    """Fair-comparison tables of the ``kind`` fronts.

    Returns
    -------
    dict
        ``best`` (:func:`~robust_phri.selection.best_intervals`),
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
    from .scan import evaluate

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
            from .scan import stability_boundary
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
         else "corners (the paper's conservative rho)"},
    ])
    st = []
    for sid, spec in problem.structures.items():
        for p in spec.parameters:
            st.append({"structure": sid, "type": spec.type,
                       "settings": ", ".join(f"{k}={v:g}" for k, v in spec.structure.settings.items()),
                       "parameter": p.name, "unit": p.unit, "lower": p.lower, "upper": p.upper, "step": p.step,
                       "spacing": p.spacing, "grid_points": p.grid().size})
    return {"plant": plant, "scenarios": pd.DataFrame(sc), "settings": settings, "structures": pd.DataFrame(st)}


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


def report_figures(comp: Comparison, selections: Mapping[str, Mapping[str, pd.DataFrame]]) -> dict[str, tuple[Any, str, dict[str, pd.DataFrame]]]:
    """All figures: name → (Figure, caption, {csv name → data behind it}).

    ``selections`` maps rule → {front kind → :func:`selection_table`}.
    """
    from . import figures as F

    problem, st = comp.problem, comp.settings
    labels = comp.labels()
    out: dict[str, tuple[Any, str, dict]] = {}
    grid, ws, eps = comp.fronts("grid"), comp.fronts("weighted_sum"), comp.fronts("epsilon")
    fr = {sid: {"grid": grid.get(sid), "weighted_sum": ws.get(sid), "epsilon": eps.get(sid)} for sid in problem.structures}
    first = st.rules[0] if st.rules else None
    sel_grid = {}
    if first is not None:
        t = selections[first.name]["grid"]
        sel_grid = {sid: t[(t["structure"] == sid) & np.isfinite(t["transparency_cost"])] for sid in problem.structures}
    cmax = next((r.cost_max for r in st.rules if r.cost_max is not None), None)
    rmin = next((r.rho_min for r in st.rules if r.rho_min is not None), None)
    fig = F.pareto_figure(fr, labels, sel_grid, cmax, rmin)
    cap = ("Pareto fronts of every structure: ε-constraint fronts (lines), non-dominated grid points (dots), "
           "weighted-sum minimisers (open markers)" + (f"; filled: designs selected by rule {first.name}" if first else "") + ".")
    out["pareto_fronts"] = (fig, cap, {})

    tables = {sid: b.grid for sid, b in comp.baselines.items()}
    names = {sid: problem.structures[sid].param_names for sid in tables}
    units = {sid: [p.unit for p in problem.structures[sid].parameters] for sid in tables}
    bnd = {sid: {f"boundary k_eq = {problem.scenarios[sc].k_eq[1]:g} N/m ({sc})": comp.boundaries[(sid, sc)]
                 for sc in st.boundary_scenarios if (sid, sc) in comp.boundaries} for sid in tables}
    bdata = {}
    for (sid, sc), b in comp.boundaries.items():
        bdata[f"boundary_{sid}_{sc}"] = b
    if tables:
        out["transparency_maps"] = (F.map_figure(tables, names, units, labels, "transparency_cost"),
                                    "Transparency maps: C over the parameter grid (paper Fig. 2); data: <structure>/grid.parquet.", {})
        out["robustness_maps"] = (F.map_figure(tables, names, units, labels, "vector_margin", bnd),
                                  "Conservative robustness maps: ρ at k_eq = "
                                  f"{problem.robustness.k_eq:g} N/m, blank where unstable in "
                                  f"{', '.join(problem.stability_scenarios)}; dots: stability boundaries at the upper k_eq of "
                                  f"{', '.join(st.boundary_scenarios)} (paper Fig. 4); data: <structure>/grid.parquet and the boundary CSVs.",
                                  bdata)
    # ω_c against ρ on the grid front, from the first rule's ρ_min upwards (Fig. 7)
    rule_c = next((r for r in st.rules if r.cutoff_min_hz is not None), None)
    lo = (rule_c.rho_min if rule_c and rule_c.rho_min is not None else -np.inf)
    cdata = {}
    for sid, g in grid.items():
        d = g[g["vector_margin"] >= lo].copy()
        if d.empty:
            continue
        for k in st.cutoff_stiffness:
            d = add_cutoff(d, problem, sid, k, F.cutoff_column(k))
        cdata[sid] = d
    if cdata:
        sel_c = {}
        if rule_c is not None:
            t = selections[rule_c.name]["grid"]
            for sid in cdata:
                s = t[(t["structure"] == sid) & np.isfinite(t["transparency_cost"])].copy()
                if len(s):
                    s = add_cutoff(s, problem, sid, st.cutoff_stiffness[0], F.cutoff_column(st.cutoff_stiffness[0]))
                sel_c[sid] = s
        fig = F.cutoff_figure(cdata, st.cutoff_stiffness, labels, sel_c, rule_c.cutoff_min_hz if rule_c else None)
        long = pd.concat([d.assign(structure=sid) for sid, d in cdata.items()], ignore_index=True)
        cols = ["structure", *dict.fromkeys(n for sid in cdata for n in problem.structures[sid].param_names),
                "vector_margin", "transparency_cost", *[F.cutoff_column(k) for k in st.cutoff_stiffness]]
        out["cutoff_vs_rho"] = (fig, f"Cut-off ω_c of T_disp against ρ for the grid-front designs with ρ ≥ {lo:g}, "
                                f"at k_e = {', '.join(f'{k:g}' for k in st.cutoff_stiffness)} N/m (solid, dashed; paper Fig. 7); "
                                "filled: selected designs.", {"cutoff_vs_rho": long[cols]})
    # Bode of |ΔZ| and Nyquist of L for the selected designs of every rule (grid front)
    picked: dict[tuple, list] = {}  # one curve per distinct design, naming every rule that picked it
    for rule in st.rules:
        t = selections[rule.name]["grid"]
        for _, r in t[np.isfinite(t["transparency_cost"])].iterrows():
            sid = r["structure"]
            params = {n: float(r[n]) for n in problem.structures[sid].param_names}
            key = (sid, tuple(params.values()))
            picked.setdefault(key, [sid, params, [], float(r["vector_margin"])])[2].append(rule.name)
    designs = [(sid, params, f"{', '.join(rules)}: {labels[sid]} ({', '.join(f'{v:.4g}' for v in params.values())})", rho)
               for sid, params, rules, rho in picked.values()]
    if designs:
        f_hz = _bode_frequencies(problem.plant)
        fig = F.bode_figure(problem, [d[:3] for d in designs], f_hz)
        s = 2j * np.pi * f_hz
        bode = pd.DataFrame({"f_hz": f_hz})
        for sid, params, lab, _ in designs:
            spec = problem.structure(sid)
            th = np.array([[params[n] for n in spec.param_names]])
            bode[lab] = np.abs(spec.structure.impedance(s, th)[0]) / np.abs(problem.plant(s))
        out["parasitic_impedance"] = (fig, "Parasitic impedance |ΔZ| = |Z_c|/|P| of the selected designs; shaded: the band of the cost C.",
                                      {"parasitic_impedance": bode})
        omega = 2 * np.pi * np.logspace(math.log10(problem.robustness.grid.f_min_hz), math.log10(problem.robustness.grid.f_max_hz), 401)
        fig = F.nyquist_figure(problem, designs, omega)
        from .loop import equivalent_impedance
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
        out["nyquist"] = (fig, "Nyquist plots of L at the robustness corners for the selected designs (dotted: negative "
                          "frequencies); dashed circle: |1 + L| = ρ around −1. " + touch,
                          {"nyquist": pd.concat(rows, ignore_index=True)})
    return out


# ------------------------------------------------------------------ rendering
def _cell(x) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (float, np.floating)):
        return "nan" if not np.isfinite(x) else f"{x:.4g}"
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

    def table(self, df: pd.DataFrame, csv: str):
        self.blocks.append(("table", df, csv))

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
                lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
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
                rows = "".join("<tr>" + "".join(f"<td>{e(_cell(v)).replace(chr(92) + '|', '|')}</td>" for v in r) + "</tr>"
                               for r in df.itertuples(index=False))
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
def write_report(
    problem: Problem,
    out_dir: str | Path,
    *,
    comparison: Comparison | None = None,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: Callable[[str], Callable[[int, int], None] | None] | None = None,
    command: str | None = None,
    write_baselines: bool | None = None,
) -> Path:
    """Compute (unless given) and write the comparison report under ``out_dir``.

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
        Write ``<structure>/grid.parquet`` etc.; default: when not given ``baselines``.

    Returns
    -------
    Path
        ``out_dir / "report.md"``.
    """

    from .study import write_baseline

    t_start = time.perf_counter()
    out = Path(out_dir)
    comp = comparison or compare(problem, baselines, n_levels, progress_factory)
    if write_baselines is None:
        write_baselines = baselines is None and comparison is None
    if write_baselines:
        for b in comp.baselines.values():
            write_baseline(b, out / b.structure)
    for sid, e in comp.epsilon.items():
        write_csv(e, out / sid / "front_epsilon.csv")
    settings = comp.settings
    published = load_published(settings)
    labels = comp.labels()

    selections = {r.name: {k: selection_table(comp, r, k, published) for k in ("grid", "epsilon")} for r in settings.rules}
    t_compute = sum(comp.timings.values())

    doc = _Doc()
    doc.h(1, f"Comparison report: {problem.title}")
    cmd = command or f"robust-phri compare {problem.path or '<problem file>'} --out {out}"
    doc.p("Regenerate with:")
    doc.code(cmd)
    doc.p(f"robust_phri {__version__}. Source: {problem.source or 'not stated'}.")
    timing_i = len(doc.blocks)  # filled in at the end, when the total is known
    doc.p("")

    # problem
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
        doc.table(pt[key], f"data/problem_{key}.csv")

    # fair comparison
    doc.h(2, "Fair comparison")
    doc.p("Every structure is evaluated with the same plant, the same impedance bounds, the same frequency grids "
          "and metric settings, the same parameter bounds and grid resolution, and the same selection rules "
          "(applied after the fronts are computed). Fronts are compared through their lower envelopes "
          "C(ρ) = least C with margin ≥ ρ (piecewise linear between front points) on 4001 ρ values over the range "
          "all fronts share; crossings are located by linear interpolation.")
    figs = report_figures(comp, selections)
    _save_figures(out, figs)
    doc.fig("figures/pareto_fronts.png", figs["pareto_fronts"][1])
    for kind, what in (("epsilon", "ε-constraint fronts"), ("grid", "grid fronts")):
        ct = comparison_tables(comp, kind)
        doc.h(3, f"Verdicts on the {what}")
        lines = verdicts(ct["best"], labels)
        doc.items(lines or ["(fewer than two fronts share a ρ range)"])
        doc.table(ct["best"], f"data/best_{kind}.csv")
        doc.p(f"Dominance intervals of each structure against {next(iter(problem.structures))} "
              "(`better` has the lower C in the interval; `max_gap` the largest C difference there):")
        doc.table(ct["dominance"], f"data/dominance_{kind}.csv")
        doc.p("Largest C gap between the envelopes of each pair:")
        doc.table(ct["gaps"], f"data/gaps_{kind}.csv")
        hv = ct["hypervolume"]
        if len(hv):
            doc.p(f"Hypervolume (area of the (C, ρ) region a front dominates) with the common reference point "
                  f"(C_ref, ρ_ref) = ({hv['c_ref'].iloc[0]:.4g}, {hv['rho_ref'].iloc[0]:.4g}), the largest C and smallest ρ "
                  "over all these fronts; larger is better:")
        doc.table(hv, f"data/hypervolume_{kind}.csv")
        for key in ("best", "dominance", "gaps", "hypervolume"):
            write_csv(ct[key], out / "data" / f"{key}_{kind}.csv")

    # maps
    doc.h(2, "Transparency and robustness maps")
    for name in ("transparency_maps", "robustness_maps"):
        if name in figs:
            doc.fig(f"figures/{name}.png", figs[name][1])
    brows = []
    for (sid, sc), b in comp.boundaries.items():
        brows.append({"structure": sid, "scenario": sc, "k_eq_N_per_m": problem.scenarios[sc].k_eq[1],
                      "boundary_points": len(b), "max_rho_on_boundary": float(b["vector_margin"].max()) if len(b) else np.nan,
                      "csv": f"data/boundary_{sid}_{sc}.csv"})
    if brows:
        doc.p("Most robust design on each stability boundary (ρ at the robustness corners): a design with a larger ρ "
              "is stable at that k_eq for IOAC (paper Sec. III-E).")
        bt = pd.DataFrame(brows)
        doc.table(bt, "data/boundary_summary.csv")
        write_csv(bt, out / "data" / "boundary_summary.csv")

    # selection
    doc.h(2, "Design selection")
    doc.p("Constraints are applied after the fact, in the order: stable, C ≤ C_max, ρ ≥ ρ_min, ω_c ≥ ω_c,min "
          "(ω_c computed for the front's designs at the rule's k_e); then the rule's objective is optimised "
          "(maximise ρ, ties to lower C; or minimise C, ties to higher ρ). The first constraint that leaves no design "
          "is named in `note`. Each rule is applied to the grid front (the paper's tables come from its grid; this is "
          "the front the reproduction section checks) and to the ε-front (continuous parameters). `w_min`–`w_max`: the "
          "weights at which the weighted-sum scan picks the selected grid design.")
    for rule in settings.rules:
        doc.h(3, rule.title)
        for kind in ("grid", "epsilon"):
            t = selections[rule.name][kind]
            if kind == "epsilon":
                t = t.drop(columns=[c for c in t if c.startswith("w_")])
            doc.p(f"On the {'grid front' if kind == 'grid' else 'ε-front'}:")
            doc.table(t, f"data/selection_{rule.name}_{kind}.csv")
            write_csv(t, out / "data" / f"selection_{rule.name}_{kind}.csv")
    for name in ("cutoff_vs_rho", "parasitic_impedance", "nyquist"):
        if name in figs:
            doc.fig(f"figures/{name}.png", figs[name][1])

    # exact worst case over the box vs the paper's corners, on the fronts (issue: beyond the paper)
    t0 = time.perf_counter()
    box = box_comparison(problem, {k: comp.fronts(k) for k in ("grid", "epsilon")})
    if not box.empty:
        comp.timings["box vs corners"] = time.perf_counter() - t0
        doc.h(2, "Corners vs the exact worst case over the impedance box")
        doc.p("The paper's ρ is the minimum of |1 + L| over the four (m_eq, b_eq) corners at the robustness stiffness, "
              "and its stability is checked at the scenario's corners. Here every design of each front is re-evaluated "
              "with `worst_case = \"box\"`: ρ is the exact distance from 0 of the value set of 1 + L over the whole "
              "(m_eq, b_eq) box (a zonotope per frequency), and stability needs 0 outside the value set over the whole "
              "stability box along the contour (zero exclusion). `rho_diff_max` is the largest corner ρ − box ρ on the "
              "front and `at_*` the design where it occurs; `stability_disagree` counts designs whose verdicts differ.")
        doc.table(box, "data/box_vs_corners.csv")
        write_csv(box, out / "data" / "box_vs_corners.csv")

    # optimal fractional order α*(ρ) (the paper leaves it open)
    t0 = time.perf_counter()
    _write_optimal_order(doc, problem, out)
    comp.timings["optimal order"] = time.perf_counter() - t0

    # virtual experiment (paper Sec. IV): designs of [simulation].designs, else the last rule's grid selection
    _write_virtual_experiment(doc, problem, out, {r: s["grid"] for r, s in selections.items()})

    # reproduction
    if published is not None:
        doc.h(2, "Reproduction of the published numbers")
        doc.p(f"Published values from `{settings.published.name}` ({published.get('source', {}).get('citation', '')}) "
              "beside ours. `known gap`: a documented discrepancy of the reference model, not counted as a failure.")
        rep = reproduction_table(comp, published, {r: s["grid"] for r, s in selections.items()})
        n_fail = int((rep["result"] == "FAIL").sum())
        doc.p(f"**{int((rep['result'] == 'pass').sum())} pass, {n_fail} fail, {int((rep['result'] == 'known gap').sum())} known gap.**")
        doc.table(rep, "data/reproduction.csv")
        write_csv(rep, out / "data" / "reproduction.csv")

    if comp.failures:
        doc.h(2, "Failures")
        doc.items(f"{k}: {v}" for k, v in comp.failures.items())

    tt = pd.DataFrame([{"step": k, "time_s": round(v, 2)} for k, v in comp.timings.items()])
    doc.h(2, "Timings")
    doc.table(tt, "data/timings.csv")
    write_csv(tt, out / "data" / "timings.csv")
    for key, df in pt.items():
        write_csv(df, out / "data" / f"problem_{key}.csv")
    # scans done before this call (by the study runner) count too
    given = sum(b.scan_time_s for b in (baselines or {}).values()) if comparison is None else 0.0
    total = given + (time.perf_counter() - t_start)
    doc.blocks[timing_i] = ("p", f"Generating this report took {total:.0f} s wall time ({t_compute:.0f} s of it computing "
                                 f"scans, ε-fronts and boundaries; see Timings).")
    doc.blocks.pop(timing_i + 1)
    write_text(doc.markdown(), out / "report.md")
    write_text(doc.html(out, f"Comparison report: {problem.title}"), out / "report.html")
    return out / "report.md"


# ------------------------------------------------------------------ virtual experiment
def _save_figures(out: Path, figs: Mapping[str, tuple]) -> None:
    """Write each ``name → (figure, caption, data)`` as figures/<name>.png and its data as data/<key>.csv."""
    import matplotlib.pyplot as plt

    for name, (fig, _cap, data) in figs.items():
        write_figure(fig, out / "figures" / f"{name}.png")
        plt.close(fig)
        for dn, df in data.items():
            write_csv(df, out / "data" / f"{dn}.csv")


def _write_optimal_order(doc: "_Doc", problem: Problem, out: Path) -> None:
    """Section "Optimal fractional order": α*(ρ) from the free-α ε-front, the α sweep and the grid check (FOAC problems only)."""
    from .order import order_study

    foacs = {sid: s for sid, s in problem.structures.items() if s.type == "foac"}
    if not foacs:
        return
    # the reference is the FOAC closest to the paper's best order, 0.4
    base = min(foacs, key=lambda sid: abs(foacs[sid].structure.settings["alpha"] - 0.4))
    alphas = np.round(np.arange(0.05, 1.0001, 0.05), 3)
    grid_alphas = np.round(np.arange(0.05, 1.0001, 0.025), 3)
    levels = np.round(np.arange(0.30, 0.9001, 0.05), 2)
    # at most 80 × 81 (m_F, b_F) per α (then the grid check costs about as much as the
    # α sweep), never finer than the problem's own grid of the base structure
    n_m, n_b = (min(cap, ax.size) for cap, ax in zip((80, 81), foacs[base].grid_axes()))
    st = order_study(problem, base, alphas, levels, grid_alphas, n_m=n_m, n_b=n_b)
    sm = st.summary
    ref = sm["reference_alpha"]
    n_m, n_b = st.grid.attrs["n"]
    dm, db = st.grid.attrs["steps"]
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
    doc.table(st.free, "data/optimal_order_free.csv")
    doc.h(3, "Fronts: fixed α, the α-sweep envelope, the free-α front and the grid envelope")
    doc.table(st.fronts, "data/optimal_order_fronts.csv")
    doc.h(3, "α sweep (fixed-α ε-fronts) and grid envelope")
    doc.table(st.sweep, "data/optimal_order.csv")
    doc.table(st.grid, "data/optimal_order_grid.csv")
    for name, df in (("optimal_order_free", st.free), ("optimal_order_fronts", st.fronts),
                     ("optimal_order", st.sweep), ("optimal_order_grid", st.grid)):
        write_csv(df, out / "data" / f"{name}.csv")
    fig = _optimal_order_figure(st)
    cap = (f"Left: C against ρ for fixed α, the α-sweep envelope, the free-α ε-front and the grid envelope. "
           f"Middle: optimal order α*(ρ) by the three methods. Right: gain in C of the free-α optimum over α = {ref:g}.")
    _save_figures(out, {"optimal_order": (fig, cap, {})})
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

    from .problem import parse_problem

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
    from .simulate import SimulationDesign, admittance_form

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
        ``transparency_cost``, ``diverged`` and the metrics of :data:`robust_phri.simulate.METRIC_KEYS`
        (SI units: N, J, m).
    figures : dict
        ``"experiment_time_series"`` → (Figure of F_int(t) and E_int(t), caption, {csv name → data}).
    """
    import matplotlib.pyplot as plt

    from .scan import evaluate
    from .simulate import METRIC_KEYS, admittance_form, simulate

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


def virtual_experiment_verdicts(table: pd.DataFrame) -> list[str]:
    """Whether the simulation orders the designs as the paper's experiment does.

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
        lines.append(f"{what}: {order}; least: {least}. "
                     + ("**Agrees** with the paper (decreases as α is lowered; the lowest α needs the least)."
                        if mono else "**Does not agree** with the paper's ordering (decreasing with α)."))
    for key in ("A_F_int", "A_F_h", "A_P"):
        v = ok[key].to_numpy(dtype=float)
        lines.append(f"hold-phase {key}: max/min over the designs = {np.max(v) / np.min(v):.3g} "
                     "(the paper found no significant difference).")
    div = table[table["diverged"].astype(bool)]["design"].tolist() if len(table) else []
    if div:
        lines.append(f"diverged (unstable in the task): {', '.join(div)}")
    return lines


def _write_virtual_experiment(doc: "_Doc", problem: Problem, out: Path, selections: Mapping[str, pd.DataFrame]) -> None:
    """The report section of the virtual experiment (nothing when the problem has no [simulation] table)."""

    from .simulate import METRIC_UNITS, no_time_domain_model

    sim = problem.simulation
    if sim is None:
        return
    why = no_time_domain_model(problem)
    if why is not None:
        doc.h(2, "Virtual experiment (paper Sec. IV)")
        doc.p(f"**Skipped** ({why}). The time-domain simulation needs "
              "G and H as transfer functions with their dead times; no model is fitted to the data here.")
        return
    table, figs = virtual_experiment(problem, selections)
    doc.h(2, "Virtual experiment (paper Sec. IV)")
    doc.p(f"Time-domain simulation of the two-stage spring task: spring 1 k1 = {sim.k1:g} N/m from x = 0, spring 2 "
          f"k2 = {sim.k2:g} N/m beyond {sim.engage_mm:g} mm; the cursor ramps at {sim.speed_mm_s:g} mm/s to "
          f"{sim.target_mm:g} mm (ramp phase, {sim.ramp_s:g} s), then holds for {sim.hold_s:g} s. Loop of Fig. 1: "
          "F_int = F_h − F_e → H → Y → v_ref → G e^(−Ts) → v, x = ∫v. Human model (an assumption; the paper has none): "
          f"F_h = {'F_e(x_ref) + ' if sim.feedforward else ''}k_h (x_ref − x) + b_h (v_c − v) − m_h a with "
          f"m_h = {sim.m_h:g} kg, b_h = {sim.b_h:g} N s/m, k_h = {sim.k_h:g} N/m (inside the {sim.human_scenario} "
          f"bounds), so k_eq = {sim.k_h + sim.k1:g} … {sim.k_h + sim.k1 + sim.k2:g} N/m. Numerics: step "
          f"dt = {sim.dt:g} s, plant dead time as an exact delay buffer, G and H discretised exactly (zero-order hold), "
          f"s^α by Grünwald–Letnikov with {sim.gl_memory_s:g} s of memory (full memory for the "
          f"{sim.duration_s:g} s trial). Metrics as the paper defines them: means of |F_int|, |F_h| over the ramp, "
          "E_int and W_h = ∫ F_h v dt over the trial, FFT peak amplitudes (mean removed) in the hold phase. Units: "
          + ", ".join(f"{k} [{u}]" for k, u in METRIC_UNITS.items()) + ".")
    if not len(table):
        doc.p("No designs to simulate (neither `[simulation].designs` nor a selection).")
        return
    doc.items(virtual_experiment_verdicts(table))
    doc.table(table, "data/virtual_experiment.csv")
    write_csv(table, out / "data" / "virtual_experiment.csv")
    _save_figures(out, figs)
    for name, (fig, cap, data) in figs.items():
        doc.fig(f"figures/{name}.png", cap)
