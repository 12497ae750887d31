"""What the report compares: the :class:`Comparison` value of a problem's structures, and their labels.

:func:`~.comparison.compare` fills it; the tables, figures and sections read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ...methods.metrics.names import OK_STATUSES, STABLE, TRANSPARENCY_COST, VECTOR_MARGIN
from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings
from .styles import Style, alpha_styles, style_map

__all__ = ["Comparison", "label", "one_line"]


def one_line(exc: Exception) -> str:
    """``"<class>: <message>"`` of ``exc``, its first line: how the report names a failed part."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def label(problem: Problem, sid: str) -> str:
    """Legend label of structure ``sid``, e.g. ``"FOAC α=0.4"``."""
    spec = problem.structures[sid]
    st = spec.structure.settings
    if "alpha" in st:
        return f"{spec.type.upper()} α={st['alpha']:g}"
    if spec.type == "ioac":
        return "IOAC α=1"
    return sid


@dataclass
class Comparison:
    """The fronts the report compares, computed by :func:`~.comparison.compare`.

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
    reused : list of str
        What was loaded from the output folder instead of computed (one line per structure), see :mod:`.stored`.
    report_path : Path or None
        ``report.md`` once written.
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
    reused: list = field(default_factory=list)
    report_path: Path | None = None

    def fronts(self, kind: str) -> dict[str, pd.DataFrame]:
        """Usable front of each structure: ``kind`` "grid", "weighted_sum" or "epsilon"."""
        out = {}
        for sid in self.problem.structures:
            if kind == "epsilon":
                e = self.epsilon.get(sid)
                if e is None:
                    continue
                ok = e["status"].isin(OK_STATUSES) & e[STABLE].astype(bool) & np.isfinite(e[TRANSPARENCY_COST])
                out[sid] = e[ok].sort_values(VECTOR_MARGIN).reset_index(drop=True)
            elif sid in self.baselines:
                b = self.baselines[sid]
                out[sid] = b.front_grid if kind == "grid" else b.front_weighted_sum
        return out

    def labels(self) -> dict[str, str]:
        return {sid: label(self.problem, sid) for sid in self.problem.structures}

    def styles(self) -> dict[str, Style]:
        """structure → its colour and marker, the same in every figure (:func:`~.styles.style_map`)."""
        return style_map(self.problem.structures)

    def alpha_styles(self) -> dict[float, Style]:
        """fixed order α → the style of the structure with that α (for curves drawn per α)."""
        alphas = {sid: s.structure.settings.get("alpha", 1.0 if s.type == "ioac" else None)
                  for sid, s in self.problem.structures.items()}
        return alpha_styles(alphas, self.styles())
