"""The expensive part of the report: grid baselines, ε-fronts and stability boundaries of every structure.

:func:`compare` computes them (no I/O; a callback may save each ε-front as
soon as it exists) into a :class:`~.results.Comparison`; a part that fails is recorded
with its one-line reason and the others are still computed.
"""

from __future__ import annotations

import time
from typing import Callable, Mapping

import numpy as np
import pandas as pd

from ...methods.metrics.names import VECTOR_MARGIN
from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings, check_n_levels, validate_report_settings
from ...methods.studies.baseline import EMPTY_FRONT
from .results import Comparison, one_line
from .selection import rule_rho_min, select

__all__ = ["compare"]

ProgressFactory = Callable[[str], Callable[[int, int], None] | None]


def _epsilon(problem: Problem, sid: str, **options) -> pd.DataFrame:
    """The ε-front table of structure ``sid``: the report's only call of the ε-solver."""
    from ...methods.epsilon import epsilon_front

    return epsilon_front(problem, sid, **options).to_frame()


def compare(
    problem: Problem,
    baselines: Mapping | None = None,
    n_levels: int | None = None,
    progress_factory: ProgressFactory | None = None,
    *,
    scan_failures: Mapping[str, str] | None = None,
    on_epsilon: Callable[[str, pd.DataFrame], None] | None = None,
    settings: ReportSettings | None = None,
    epsilon: Mapping[str, pd.DataFrame] | None = None,
    boundaries: Mapping[tuple[str, str], pd.DataFrame] | None = None,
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
    epsilon : mapping structure → ε-front table, optional
        Finished ε-fronts (refined for the rules, e.g. stored by an earlier
        report): neither computed nor refined again, nor passed to ``on_epsilon``.
    boundaries : mapping (structure, scenario) → stability boundary, optional
        All the stability boundaries of the problem (stored by an earlier
        report): none is computed.
    """
    settings = settings or validate_report_settings(problem)
    comp = Comparison(problem, settings, dict(baselines or {}), dict(epsilon or {}), dict(boundaries or {}))
    given = set(comp.epsilon)
    check_n_levels(problem, n_levels)
    n_levels = n_levels or settings.epsilon_levels
    pf = progress_factory or (lambda label: None)
    for sid, msg in (scan_failures or {}).items():
        comp.failures[f"scan {sid}"] = msg
    for sid in problem.structures:
        if sid in (scan_failures or {}):
            continue
        _scan(comp, sid, pf)
        if sid in comp.baselines and comp.baselines[sid].empty_front:
            comp.empty[sid] = EMPTY_FRONT  # a result: no ε-front can start without a stable design
            continue
        if sid in given:
            comp.timings[f"epsilon {sid}"] = 0.0
        else:
            _epsilon_front(comp, sid, n_levels, pf, on_epsilon)
        if boundaries is None:
            _boundaries(comp, sid)
        elif any(s == sid for s, _ in boundaries):
            comp.timings[f"boundaries {sid}"] = 0.0
    try:
        _refine_epsilon_for_rules(comp, n_extra=8, skip=given)
    except Exception as exc:  # the fronts computed so far are kept
        comp.failures["epsilon refinement for the selection rules"] = one_line(exc)
    if on_epsilon is not None:
        for sid, e in comp.epsilon.items():
            if sid not in given:
                on_epsilon(sid, e)
    return comp


def _scan(comp: Comparison, sid: str, pf: ProgressFactory) -> None:
    """The grid baseline of ``sid``, unless given."""
    from ...methods.studies.baseline import baseline

    if sid in comp.baselines:
        comp.timings[f"scan {sid}"] = comp.baselines[sid].scan_time_s
        return
    t0 = time.perf_counter()
    try:
        comp.baselines[sid] = baseline(comp.problem, sid, pf(f"scan {sid}"))
    except Exception as exc:  # one broken structure must not lose the others
        comp.failures[f"scan {sid}"] = one_line(exc)
    comp.timings[f"scan {sid}"] = time.perf_counter() - t0


def _epsilon_front(comp: Comparison, sid: str, n_levels: int, pf: ProgressFactory, on_epsilon) -> None:
    t0 = time.perf_counter()
    try:
        # down to the grid front's low end, and never above it at any level
        grid = comp.baselines[sid].front_grid if sid in comp.baselines else None
        comp.epsilon[sid] = _epsilon(comp.problem, sid, n_levels=n_levels, progress=pf(f"epsilon {sid}"), baseline=grid)
        if on_epsilon is not None:
            on_epsilon(sid, comp.epsilon[sid])
    except Exception as exc:
        comp.failures[f"epsilon {sid}"] = one_line(exc)
    comp.timings[f"epsilon {sid}"] = time.perf_counter() - t0


def _boundaries(comp: Comparison, sid: str) -> None:
    """Stability boundaries of a 2-parameter affine structure at each boundary scenario's upper k_eq."""
    from ...methods.scan import stability_boundary

    problem = comp.problem
    spec = problem.structures[sid]
    if not (len(spec.parameters) == 2 and spec.structure.is_affine):
        return
    t0 = time.perf_counter()
    for sc in comp.settings.boundary_scenarios:
        try:
            comp.boundaries[(sid, sc)] = stability_boundary(problem, sid, problem.scenarios[sc].k_eq[1])
        except Exception as exc:
            comp.failures[f"boundary {sid} {sc}"] = one_line(exc)
    comp.timings[f"boundaries {sid}"] = time.perf_counter() - t0


def _refine_epsilon_for_rules(comp: Comparison, n_extra: int = 8, skip=frozenset()) -> None:
    """Add ε levels where the rules decide, so that the ε-front selection is not limited by level spacing.

    For each rule and structure: the rule's own ρ_min, and ``n_extra``
    levels between the selected level and the next higher one (where a
    cut-off or cost bound stops the selection).  Structures in ``skip`` (fronts
    refined before) are left as they are.
    """
    for _ in range(2):  # second pass: ρ_min taken from another rule's refined selection
        for rule in comp.settings.rules:
            for sid in [s for s in comp.epsilon if s not in skip]:
                front = comp.fronts("epsilon").get(sid)
                if front is None or front.empty:
                    continue
                levels = _rule_levels(comp, rule, sid, front, n_extra)
                if not levels:
                    continue
                try:
                    extra = _epsilon(comp.problem, sid, levels=levels)
                except Exception as exc:
                    comp.failures[f"epsilon {sid} (rule {rule.name})"] = one_line(exc)
                    continue
                comp.epsilon[sid] = (pd.concat([comp.epsilon[sid], extra], ignore_index=True)
                                     .sort_values("epsilon", ascending=False, kind="stable").reset_index(drop=True))


def _rule_levels(comp: Comparison, rule, sid: str, front: pd.DataFrame, n_extra: int) -> list[float]:
    """The ε levels :func:`_refine_epsilon_for_rules` adds for ``rule`` on the ε-front ``front`` of ``sid``."""
    rho_min = rule_rho_min(comp, rule, "epsilon")
    levels = []
    if rho_min is not None and not np.isclose(front["epsilon"], rho_min, rtol=0, atol=1e-9).any():
        levels.append(rho_min)
    sel = select(comp, rule, sid, front, rho_min)
    if sel.ok and (rule.cutoff_min_hz is not None or rule.cost_max is not None) and rule.objective == "maximize_margin":
        r0 = float(sel.design[VECTOR_MARGIN])
        above = front.loc[front[VECTOR_MARGIN] > r0 + 1e-9, VECTOR_MARGIN]
        if len(above):
            r1 = float(above.min())
            if r1 - r0 > 1e-4:
                levels += list(np.linspace(r0, r1, n_extra + 2)[1:-1])
    return levels
