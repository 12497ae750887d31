"""Evaluation of single designs and tables of designs (the paper's Step 1-3 at given parameters).

:func:`evaluate` and the grid scan share one code path
(:meth:`robust_phri.methods.metrics.DesignEvaluator.evaluate`), so a scan row
equals the evaluation of its parameters exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd

from ..metrics import names
from ..problem import Problem
from .grid import scan_columns

__all__ = ["Evaluation", "evaluate", "evaluate_table"]


@dataclass(frozen=True)
class Evaluation:
    """Metrics of one design.

    Attributes
    ----------
    structure : str
        Structure id.
    params : dict
        Parameter name → value.
    stable : bool
    vector_margin : float
        Conservative ρ [-], NaN when unstable.
    transparency_cost : float
        C [-].
    cutoff_hz : float
        ω_c of T_disp at the problem's selection stiffness [Hz].
    marginal : bool
    models : dict, optional
        A plant set's per-model breakdown: model name → dict with ``stable``,
        ``vector_margin``, ``transparency_cost``, ``cutoff_hz``, ``marginal``
        and ``stable_<scenario>`` of that model alone (None for one plant).
    worst_model : str, optional
        The model with the smallest ρ (an unstable one first; None for one plant).
    """

    structure: str
    params: dict
    stable: bool
    vector_margin: float
    transparency_cost: float
    cutoff_hz: float
    marginal: bool
    models: dict | None = None
    worst_model: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN → None)."""
        def clean(x):
            return None if isinstance(x, float) and not np.isfinite(x) else x

        return {
            "structure": self.structure,
            "params": {k: float(v) for k, v in self.params.items()},
            names.STABLE: bool(self.stable),
            names.VECTOR_MARGIN: clean(float(self.vector_margin)),
            names.TRANSPARENCY_COST: clean(float(self.transparency_cost)),
            names.CUTOFF_HZ: clean(float(self.cutoff_hz)),
            names.MARGINAL: bool(self.marginal),
            **({"worst_model": self.worst_model,
                "models": {m: {k: clean(v) for k, v in d.items()} for m, d in self.models.items()}}
               if self.models is not None else {}),
        }


def evaluate(problem: Problem, structure: str, params: Mapping[str, float]) -> Evaluation:
    """Stability, ρ, C and ω_c of one design (for a plant set: over every model, with the per-model breakdown).

    Parameters
    ----------
    problem : Problem
    structure : str
        Structure id of the problem (or a registered name).
    params : mapping
        Parameter name → value, e.g. ``{"m_F": 6.0, "b_F": 74.0}``.

    >>> from robust_phri import load_problem
    >>> e = evaluate(load_problem("problems/aydin2020.toml"), "ioac", {"m_F": 3.2, "b_F": 90})
    >>> round(e.vector_margin, 3), round(e.transparency_cost, 2)
    (0.552, 16.77)
    """
    spec = problem.structure(structure)
    theta = spec.theta(params)
    ev = problem.evaluator(structure)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # undefined metrics are NaN, not warnings
        r = ev.evaluate(theta[None, :])
        wc = ev.cutoff_hz(theta[None, :], problem.selection_stiffness)
        models = worst = None
        if problem.is_plant_set:
            per = ev.evaluate_models(theta[None, :])
            wc_m = ev.cutoff_by_model(theta[None, :], problem.selection_stiffness)
            models = {m: {**{k: (bool(v[0]) if v.dtype == bool else float(v[0])) for k, v in x.items()
                             if k in (names.STABLE, names.VECTOR_MARGIN, names.TRANSPARENCY_COST, names.MARGINAL)
                             or k.startswith(names.STABLE_PREFIX)},
                          names.CUTOFF_HZ: float(wc_m[m][0])}
                      for m, x in per.items()}
            worst = str(ev.worst_model(r)[0])
    return Evaluation(
        structure=spec.id,
        params=dict(zip(spec.param_names, theta.tolist())),
        stable=bool(r[names.STABLE][0]),
        vector_margin=float(r[names.VECTOR_MARGIN][0]),
        transparency_cost=float(r[names.TRANSPARENCY_COST][0]),
        cutoff_hz=float(wc[0]),
        marginal=bool(r[names.MARGINAL][0]),
        models=models,
        worst_model=worst,
    )


def evaluate_table(problem: Problem, structure: str, theta, cutoff: bool = False) -> pd.DataFrame:
    """Metrics of many designs as a table (scan columns, plus ``cutoff_hz`` if asked).

    Parameters
    ----------
    theta : array_like, shape (n, n_params)
    cutoff : bool
        Also compute ω_c at the problem's selection stiffness [Hz].
    """
    spec = problem.structure(structure)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    ev = problem.evaluator(structure)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # undefined metrics are NaN, not warnings
        r = ev.evaluate(theta)
        wc = ev.cutoff_hz(theta, problem.selection_stiffness) if cutoff else None
    out = pd.DataFrame(theta, columns=list(spec.param_names))
    for k in scan_columns(r):
        out[k] = r[k]
    if cutoff:
        out[names.CUTOFF_HZ] = wc
    return out
