"""ρ, C and stability of the loop with the implemented controller, beside the ideal design.

Both evaluators are :class:`~robust_phri.methods.metrics.DesignEvaluator`
with the problem's grids, corners and worst-case mode; the implemented one
runs on :class:`~.controller.ImplementedController` (the sampled-data
approximation stated there), for any plant (transfer function or FRD) and
for a plant set (every model, :class:`~robust_phri.methods.metrics.PlantSetEvaluator`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..metrics import names
from ..metrics.evaluator import DesignEvaluator
from ..metrics.plant_set import PlantSetEvaluator
from .controller import ImplementedController
from .filters import DiscreteFilter

__all__ = ["Verification", "verify"]


@dataclass(frozen=True)
class Verification:
    """Ideal vs implemented loop.

    Attributes
    ----------
    ideal, implemented : dict
        ``vector_margin`` (ρ, NaN where unstable), ``transparency_cost``
        (C), ``stable`` (every stability scenario of the problem) and
        ``stable_<scenario>`` for every scenario of the problem.
    """

    ideal: dict
    implemented: dict

    @property
    def delta_rho(self) -> float:
        """ρ_implemented − ρ_ideal [-] (NaN when either is unstable)."""
        return self.implemented[names.VECTOR_MARGIN] - self.ideal[names.VECTOR_MARGIN]

    @property
    def delta_cost(self) -> float:
        """C_implemented − C_ideal [-]."""
        return self.implemented[names.TRANSPARENCY_COST] - self.ideal[names.TRANSPARENCY_COST]

    @property
    def stable(self) -> bool:
        """The implemented loop is stable in every stability scenario."""
        return bool(self.implemented[names.STABLE])

    def within(self, rho_tolerance: float, cost_tolerance: float) -> bool:
        """Stable and |Δρ| ≤ rho_tolerance and |ΔC| ≤ cost_tolerance."""
        return (self.stable and bool(np.isfinite(self.delta_rho)) and abs(self.delta_rho) <= rho_tolerance
                and abs(self.delta_cost) <= cost_tolerance)

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"ideal": self.ideal, "implemented": self.implemented,
                "delta_rho": _num(self.delta_rho), "delta_cost": _num(self.delta_cost)}


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _evaluator(problem, structure, plant, scen) -> DesignEvaluator:
    return DesignEvaluator(
        structure, plant, problem.robustness_corners(), problem.stability_corners(scen),
        problem.robustness.grid, problem.transparency, worst_case=problem.robustness.worst_case,
        robustness_box=problem.robustness_box(), stability_boxes=[problem.scenarios[s] for s in scen],
        stability_groups={s: problem.scenarios[s].corners() for s in scen},
    )


def _evaluate(problem, structure, theta) -> dict:
    scen = tuple(problem.scenarios)
    models = problem.plant_models
    if len(models) > 1:
        # a plant set: ρ the minimum, stable on every model, C of the nominal (or worst) model
        ev = PlantSetEvaluator({m: _evaluator(problem, structure, p, scen) for m, p in models.items()},
                               problem.nominal_model, problem.cost_over)
    else:
        ev = _evaluator(problem, structure, problem.plant, scen)
    out = ev.evaluate(theta)
    res = {names.VECTOR_MARGIN: float(out["min_return_difference"][0]),
           names.TRANSPARENCY_COST: float(out[names.TRANSPARENCY_COST][0])}
    groups = {s: bool(out[names.stable_column(s)][0]) for s in scen}
    res[names.STABLE] = all(groups[s] for s in problem.stability_scenarios)
    if not res[names.STABLE]:
        res[names.VECTOR_MARGIN] = float("nan")
    res.update({names.stable_column(s): v for s, v in groups.items()})
    return res


def verify(problem, structure_name: str, params, filt: DiscreteFilter, delay_samples: int = 0,
           hold: str = "zoh", ideal: dict | None = None) -> Verification:
    """Evaluate the ideal design and the loop with ``filt`` (``hold``, + ``delay_samples`` periods) side by side.

    ``ideal`` (a previous :attr:`Verification.ideal`) skips the ideal evaluation.
    """
    spec = problem.structure(structure_name)
    if ideal is None:
        theta = np.array([[float(params[p]) for p in spec.structure.param_names]])
        ideal = _evaluate(problem, spec.structure, theta)
    impl = _evaluate(problem, ImplementedController(filt, delay_samples, hold), np.zeros((1, 0)))
    return Verification(dict(ideal), impl)
