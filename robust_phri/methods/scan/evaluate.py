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
    """

    structure: str
    params: dict
    stable: bool
    vector_margin: float
    transparency_cost: float
    cutoff_hz: float
    marginal: bool

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN → None)."""
        def clean(x):
            return None if isinstance(x, float) and not np.isfinite(x) else x

        return {
            "structure": self.structure,
            "params": {k: float(v) for k, v in self.params.items()},
            "stable": bool(self.stable),
            "vector_margin": clean(float(self.vector_margin)),
            "transparency_cost": clean(float(self.transparency_cost)),
            "cutoff_hz": clean(float(self.cutoff_hz)),
            "marginal": bool(self.marginal),
        }


def evaluate(problem: Problem, structure: str, params: Mapping[str, float]) -> Evaluation:
    """Stability, ρ, C and ω_c of one design.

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
    return Evaluation(
        structure=spec.id,
        params=dict(zip(spec.param_names, theta.tolist())),
        stable=bool(r["stable"][0]),
        vector_margin=float(r["vector_margin"][0]),
        transparency_cost=float(r["transparency_cost"][0]),
        cutoff_hz=float(wc[0]),
        marginal=bool(r["marginal"][0]),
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
        out["cutoff_hz"] = wc
    return out
