"""The ``[report]`` table of a problem: parsed and validated into a :class:`ReportSettings`.

Numbers and names in, a frozen value or a one-line :class:`ProblemError` out;
the only file read is the published-values file the table names (parsed by
:func:`~robust_phri.methods.problem.read_published`, so that its errors come
before any computation).  Every list holds at most :data:`MAX_LIST` entries.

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
    ε levels per structure (default 100, at most :data:`MAX_LEVELS`).
``selection.<name>``
    Selection rules: ``title``, ``cost_max``, ``rho_min`` or
    ``rho_min_from = "<rule>.<structure>"`` (the ρ of the design another
    rule selected for that structure on its grid front, used for both fronts), ``cutoff_min_hz``
    with ``stiffness`` [N/m] (default ``selection.stiffness``),
    ``objective`` (``"maximize_margin"`` or ``"minimize_cost"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from . import MAX_LEVELS, MAX_LIST, Problem, ProblemError, memory_budget, memory_message, read_published

__all__ = [
    "SelectionRule", "OrderSettings", "ReportSettings", "PAPERS", "ORDER_KEYS", "OBJECTIVES",
    "parse_report_settings", "validate_report_settings", "report_paper", "check_n_levels",
]


#: Objectives of a selection rule: maximise ρ (ties to lower C) or minimise C (ties to higher ρ).
OBJECTIVES = ("maximize_margin", "minimize_cost")

#: Keys of ``[report.selection.<name>]``.
RULE_KEYS = ("title", "cost_max", "rho_min", "rho_min_from", "cutoff_min_hz", "stiffness", "objective")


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
    objective: str = OBJECTIVES[0]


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
    (at most 80 × 81, as the report's optimal-order section asks) at once, then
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




def parse_report_settings(table: Mapping[str, Any], problem: Problem) -> ReportSettings:
    """The ``[report]`` table ``table`` of ``problem`` as :class:`ReportSettings`.

    ``problem`` gives the names the table may refer to (structures,
    scenarios), the defaults (``selection.stiffness``) and the folder of the
    published file, which is read here.

    Raises
    ------
    ProblemError
        One line naming the field and the value (a published file that is
        missing or does not parse as TOML included).
    """
    src = problem.path or problem.name
    r = dict(table)
    paper = _paper(r, src)
    pub, pub_data = r.get("published"), None
    if pub is not None:
        pub = _published_file(problem, pub, src)
        # the reader and schema of the load-time check again: a problem may come from a dict without its folder
        pub_data = read_published(pub, src, problem.structures, problem.scenarios)
    ks = _list(r.get("cutoff_stiffness", [problem.selection_stiffness]), "report.cutoff_stiffness", src,
               "stiffnesses [N/m]")
    ks = tuple(_num(k, f"report.cutoff_stiffness[{i}]", src, lo=1e-12) for i, k in enumerate(ks))
    bs = _boundary_scenarios(r, problem, src)
    n = _count(r.get("epsilon_levels", 100), "report.epsilon_levels", src, MAX_LEVELS)
    rules = _rules(r.get("selection", {}), problem, src)
    order = None if r.get("optimal_order") is None else _order_settings(problem, r["optimal_order"], src)
    defaulted = frozenset(f"report.{k}" for k in ("cutoff_stiffness", "boundary_scenarios", "epsilon_levels") if k not in r)
    return ReportSettings(pub, ks, bs, int(n), rules, paper, pub_data, order, defaulted)


def validate_report_settings(problem: Problem) -> ReportSettings:
    """The ``[report]`` table of ``problem`` (read from ``problem.raw``), validated, every file it names read.

    Raises
    ------
    ProblemError
        As :func:`parse_report_settings`.
    """
    return parse_report_settings(problem.raw.get("report", {}), problem)


def report_paper(problem: Problem) -> str | None:
    """``[report] paper`` of ``problem`` alone (validated), without reading any file."""
    return _paper(dict((problem.raw or {}).get("report", {})), problem.path or problem.name)


def check_n_levels(problem: Problem, n_levels) -> None:
    """The ``n_levels`` override (``--n-levels``), refused before any computation."""
    if n_levels is not None:
        _count(n_levels, "n_levels (--n-levels)", problem.path or problem.name, MAX_LEVELS)


def _paper(r: Mapping, src: str) -> str | None:
    paper = r.get("paper")
    if paper is not None and paper not in PAPERS:
        raise ProblemError(f"{src}: report.paper: must be one of {', '.join(map(repr, PAPERS))} (got {paper!r})")
    return paper


def _boundary_scenarios(r: Mapping, problem: Problem, src: str) -> tuple[str, ...]:
    default_b = [s for s in problem.scenarios if s != problem.robustness.scenario]
    bs = r.get("boundary_scenarios", default_b)
    if isinstance(bs, list) and len(bs) > MAX_LIST:
        raise ProblemError(f"{src}: report.boundary_scenarios: has {len(bs)} entries (at most {MAX_LIST})")
    if not isinstance(bs, list) or any(not isinstance(s, str) or s not in problem.scenarios for s in bs):
        raise ProblemError(f"{src}: report.boundary_scenarios: must list scenarios of {', '.join(problem.scenarios)} "
                           f"(got {_short(bs)})")
    return tuple(dict.fromkeys(bs))  # a repeated scenario would recompute the same boundaries


def _rules(sel: Any, problem: Problem, src: str) -> tuple[SelectionRule, ...]:
    if not isinstance(sel, dict):
        raise ProblemError(f"{src}: report.selection: must be a table of rules (got {_short(sel)})")
    if len(sel) > MAX_LIST:
        raise ProblemError(f"{src}: report.selection: has {len(sel)} rules (at most {MAX_LIST})")
    return tuple(_rule(name, t, list(sel), problem, src) for name, t in sel.items())


def _rule(name: str, t: Any, order: list[str], problem: Problem, src: str) -> SelectionRule:
    """Rule ``name`` (table ``t``); ``order``: every rule's name, in the file's order."""
    p = f"report.selection.{name}"
    if not isinstance(t, dict):
        raise ProblemError(f"{src}: {p}: must be a table (got {t!r})")
    bad = set(t) - set(RULE_KEYS)
    if bad:
        raise ProblemError(f"{src}: {p}.{sorted(bad)[0]}: unknown key; allowed: {', '.join(sorted(RULE_KEYS))}")
    obj = t.get("objective", OBJECTIVES[0])
    if obj not in OBJECTIVES:
        raise ProblemError(f"{src}: {p}.objective: must be 'maximize_margin' or 'minimize_cost' (got {obj!r})")
    frm = t.get("rho_min_from")
    if frm is not None:
        parts = frm.split(".", 1) if isinstance(frm, str) else []
        if len(parts) != 2 or parts[0] not in order or parts[0] == name or parts[1] not in problem.structures:
            raise ProblemError(f"{src}: {p}.rho_min_from: must be '<earlier rule>.<structure>' (got {frm!r})")
        if order.index(parts[0]) > order.index(name):
            raise ProblemError(f"{src}: {p}.rho_min_from: rule {parts[0]!r} must come before {name!r}")
        frm = (parts[0], parts[1])

    def opt(k, lo=None):
        return None if k not in t else _num(t[k], f"{p}.{k}", src, lo)

    return SelectionRule(
        name=name, title=str(t.get("title", name)), cost_max=opt("cost_max"), rho_min=opt("rho_min"),
        rho_min_from=frm, cutoff_min_hz=opt("cutoff_min_hz", 0.0),
        stiffness=opt("stiffness", 1e-12) or problem.selection_stiffness, objective=obj,
    )
