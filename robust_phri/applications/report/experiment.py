"""The virtual experiment of the report (paper Sec. IV): the designs to simulate, their simulation and its verdicts."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ...methods.metrics.names import TRANSPARENCY_COST, VECTOR_MARGIN
from ...methods.problem import Problem
from . import figures as F
from .styles import style_map
from .results import label as _label
from .figure_data import FigureData

__all__ = ["Experiment", "experiment", "virtual_experiment", "virtual_experiment_verdicts"]


@dataclass
class Experiment:
    """What the section "Virtual experiment" shows (the problem has a ``[simulation]`` table).

    Attributes
    ----------
    simulation : the problem's :class:`~robust_phri.methods.problem.simulation.SimulationSettings`
    skipped : str or None
        Why nothing is simulated (a plant without a time-domain model).
    table : DataFrame or None
        :func:`virtual_experiment`'s table.
    figures : dict name → FigureData
    """

    simulation: Any
    skipped: str | None = None
    table: pd.DataFrame | None = None
    figures: dict = field(default_factory=dict)


def experiment(problem: Problem, selections: Mapping[str, pd.DataFrame] | None) -> Experiment | None:
    """The virtual experiment of ``problem`` (None without a ``[simulation]`` table); ``selections`` as :func:`virtual_experiment`'s."""
    from ...methods.simulation import no_time_domain_model

    if problem.simulation is None:
        return None
    why = no_time_domain_model(problem)
    if why is not None:
        return Experiment(problem.simulation, skipped=why)
    table, figs = virtual_experiment(problem, selections)
    return Experiment(problem.simulation, None, table, figs)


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
                       ) -> tuple[pd.DataFrame, dict[str, FigureData]]:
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
        ``"experiment_time_series"`` → :class:`~.figure_data.FigureData` of F_int(t) and E_int(t) (sampled at 5 ms).
    """
    from ...methods.scan import evaluate
    from ...methods.simulation import METRIC_KEYS, admittance_form, simulate

    designs = _experiment_designs(problem, selections)
    rows, series, by_label = [], {}, {}
    styles = style_map(problem.structures)
    for d in designs:
        spec = problem.structure(d.structure)
        label = d.label or f"{_label(problem, d.structure)} {'/'.join(f'{v:g}' for v in d.params.values())}"
        if label in series:  # the time-series CSV has one column per label
            label = f"{label} ({len(rows) + 1})"
        alpha = admittance_form(spec, d.params)[0]
        e = evaluate(problem, d.structure, d.params)
        r = simulate(problem, d.structure, d.params)
        rows.append({"design": label, "structure": d.structure, "alpha": alpha, **d.params,
                     VECTOR_MARGIN: e.vector_margin, TRANSPARENCY_COST: e.transparency_cost,
                     "diverged": r.diverged, **r.metrics})
        series[label] = r.data
        by_label[label] = styles.get(d.structure)
    table = pd.DataFrame(rows, columns=None if rows else ["design", "structure", "alpha", *METRIC_KEYS])
    figs: dict[str, FigureData] = {}
    if series:
        step = max(1, int(round(0.005 / problem.simulation.dt)))  # the CSV and the plot at 5 ms
        subs = {label: df.iloc[::step] for label, df in series.items()}
        data = None
        for label, sub in subs.items():
            cols = sub[["t", "F_int", "E_int"]].rename(columns={"F_int": f"F_int {label}", "E_int": f"E_int {label}"})
            data = cols if data is None else data.merge(cols, on="t")
        ramp = problem.simulation.ramp_s
        cap = ("Virtual experiment: interaction force F_int(t) and energy E_int(t) = ∫ F_int v dt of the compared "
               f"designs; the dotted line ends the ramp phase (t = {ramp:g} s).")
        figs["experiment_time_series"] = FigureData(cap, F.experiment_figure, (subs, ramp, by_label),
                                                    {"experiment_time_series": data})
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
