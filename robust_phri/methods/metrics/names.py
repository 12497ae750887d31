"""Names of the metrics, the result columns and the ε-level statuses: defined once, used everywhere.

A new metric is one module of :mod:`robust_phri.methods.metrics` plus one line
here (its column name and unit in :data:`UNITS`).
"""

from __future__ import annotations

from enum import Enum

__all__ = [
    "VECTOR_MARGIN", "TRANSPARENCY_COST", "STABLE", "MARGINAL", "CUTOFF_HZ", "STABLE_PREFIX",
    "stable_column", "UNITS", "LevelStatus", "OK_STATUSES",
]

#: ρ = min_ω |1 + L(jω)| over the impedance bounds [-]; NaN where not stable.
VECTOR_MARGIN = "vector_margin"
#: C = Σ_k W(ω_k) log|ΔZ(jω_k)| [-].
TRANSPARENCY_COST = "transparency_cost"
#: Closed-loop stable in every stability scenario (bool).
STABLE = "stable"
#: The stability test could not decide on its dense contour (bool; such rows are not stable).
MARGINAL = "marginal"
#: Closed-loop cut-off frequency of the displacement transfer [Hz].
CUTOFF_HZ = "cutoff_hz"
#: Prefix of the per-scenario stability columns, ``stable_<scenario>``.
STABLE_PREFIX = "stable_"

#: Column name → unit of the metric columns.
UNITS = {VECTOR_MARGIN: "-", TRANSPARENCY_COST: "-", STABLE: "bool", MARGINAL: "bool", CUTOFF_HZ: "Hz"}


def stable_column(scenario: str) -> str:
    """Column of the stability verdict in one scenario, e.g. ``stable_contact``."""
    return f"{STABLE_PREFIX}{scenario}"


class LevelStatus(str, Enum):
    """Outcome of one ε-level of the ε-constraint front.

    A ``str`` enum: a status compares equal to its value and is written as it
    (``LevelStatus.OPTIMAL == "optimal"``), so CSV files hold plain words.
    """

    #: Converged convex-concave iteration, verified by the evaluator.
    OPTIMAL = "optimal"
    #: Converged after a refinement of the constraint grid.
    REFINED = "refined"
    #: Iteration limit reached; the last verified design is returned.
    MAX_ITERATIONS = "max_iterations"
    #: The lowest-C verified design met on the level's path (the solve itself failed or was costlier).
    PATH_BEST = "path_best"
    #: A convex subproblem was infeasible.
    INFEASIBLE = "infeasible"
    #: The conic solver failed (the message names its status).
    SOLVER_ERROR = "solver_error"
    #: The design found is not closed-loop stable.
    UNSTABLE = "unstable"
    #: Stable, but ρ < ε − tolerance.
    SHORT = "short"
    #: The descent gave up (no progress).
    ABANDONED = "abandoned"
    #: ε above the most robust design found: no design reaches it.
    UNREACHABLE = "unreachable"

    def __str__(self) -> str:  # as its value in f-strings and tables
        return self.value

    @property
    def ok(self) -> bool:
        """A verified design with ρ ≥ ε − tolerance."""
        return self in OK_STATUSES


#: Statuses of a verified design with ρ ≥ ε − rho_tol; every other status is a failed level.
OK_STATUSES = frozenset({LevelStatus.OPTIMAL, LevelStatus.REFINED, LevelStatus.MAX_ITERATIONS, LevelStatus.PATH_BEST})
