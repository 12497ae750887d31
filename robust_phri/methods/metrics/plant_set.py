"""Metrics over a set of plant models: one controller, robust for every model of the robot.

* ρ = min over the models (and, within each, over the impedance corners or
  box) of min_ω |1 + L_m(jω)|, given only where the design is stable;
* stable = closed-loop stable for every model in every stability scenario
  (``stable_<scenario>``: for every model in that scenario); a design that
  one model proves unstable is unstable, else undecided (``marginal``)
  where one model cannot decide;
* C on one model: the nominal (``over = "nominal"``) or the worst
  (``"worst"``).  C_m(θ) = Σ_k W_k log(|Z_c(jω_k; θ)| / |P_m(jω_k)| / z_ref)
  differs between models only by the θ-independent Σ_k W_k log|P_m(jω_k)|,
  so the worst model is the same for every design: its C is the epigraph
  max_m C_m(θ) exactly, and its own evaluator computes it;
* ω_c: the lowest over the models (NaN where any model's T_disp loop is
  not stable, as for one model).

Each model has its own :class:`~.evaluator.DesignEvaluator`; for a batch
of an affine structure (a scan's chunk) the contour pass of all models is
one compiled kernel call over every model's corners, Z_c computed once per
sample for all of them, and each model's evaluator finishes its own
windings, refinement and verdicts.  The cost is linear in the number of
models and a set of one is exactly the single-plant evaluator.  No I/O.
"""

from __future__ import annotations

import copy
from typing import Mapping

import numpy as np

from . import names
from .evaluator import DesignEvaluator
from .kernels import threads_for

__all__ = ["PlantSetEvaluator", "model_column"]


def model_column(metric: str, model: str) -> str:
    """Column of one model's value of a metric in a plant-set result, e.g. ``vector_margin@heavy_pose``."""
    return f"{metric}@{model}"


class PlantSetEvaluator:
    """Stability, ρ and C of one structure over several plant models (the interface of a DesignEvaluator).

    Parameters
    ----------
    evaluators : mapping of str to DesignEvaluator
        One evaluator per model, by model name (the same structure, grids,
        corners and settings; only the plant differs).
    nominal : str
        Name of the nominal model.
    cost_over : {"nominal", "worst"}
        Model whose C is the design's C: the nominal, or the one with the
        largest C (the same for every design, see the module docstring).
    """

    def __init__(self, evaluators: Mapping, nominal: str, cost_over: str = "nominal") -> None:
        if nominal not in evaluators:
            raise ValueError(f"nominal model {nominal!r} is not among the evaluators ({', '.join(evaluators)})")
        if cost_over not in ("nominal", "worst"):
            raise ValueError(f"cost_over must be 'nominal' or 'worst', got {cost_over!r}")
        self.evaluators = dict(evaluators)
        self.models = tuple(self.evaluators)
        self.nominal = nominal
        self.cost_over = cost_over
        nom = self.evaluators[nominal]
        self._nominal_ev = nom
        if cost_over == "worst":
            # C_m − C_nominal is θ-independent: rank the models at one design
            mid = np.array([[0.5 * (p.lower + p.upper) for p in nom.structure.parameters]])
            costs = {m: float(ev.transparency_cost(mid)[0]) for m, ev in self.evaluators.items()}
            self.cost_model = max(costs, key=lambda m: (costs[m], m == nominal))
        else:
            self.cost_model = nominal

    def __copy__(self) -> "PlantSetEvaluator":
        # a copy with settings of its own (the ε-front's candidate grid switches dense_factors off on
        # its copy): each model's evaluator copied too, sharing their θ-independent arrays
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.evaluators = {m: copy.copy(ev) for m, ev in self.evaluators.items()}
        new._nominal_ev = new.evaluators[self.nominal]
        return new

    # the geometry the ε-front's constraint grid reads: the same for every model
    @property
    def structure(self):
        return self._nominal_ev.structure

    @property
    def plant(self):
        """The nominal model's plant."""
        return self._nominal_ev.plant

    @property
    def plants(self) -> dict:
        """Every model's plant, by name (nominal first when built by a Problem)."""
        return {m: ev.plant for m, ev in self.evaluators.items()}

    def __getattr__(self, name):
        # grids, corners and settings shared by every model's evaluator (omega, corners, rob_idx,
        # robustness_grid, refine_factor, worst_case, robustness_box, transparency, s_cost, ...)
        if name.startswith("__") or name in ("evaluators", "_nominal_ev"):
            raise AttributeError(name)
        return getattr(self._nominal_ev, name)

    @property
    def dense_factors(self) -> tuple:
        return self._nominal_ev.dense_factors

    @dense_factors.setter
    def dense_factors(self, value) -> None:
        for ev in self.evaluators.values():
            ev.dense_factors = tuple(value)

    # ------------------------------------------------------------- metrics
    def transparency_cost(self, theta) -> np.ndarray:
        """C of the cost model (nominal or worst) for parameter sets ``theta`` [-]."""
        return self.evaluators[self.cost_model].transparency_cost(theta)

    def evaluate_models(self, theta) -> dict[str, dict[str, np.ndarray]]:
        """Each model's own :meth:`DesignEvaluator.evaluate`, by model name (the same numbers, bit for bit).

        For a batch of an affine structure on the general path (a scan's
        chunk) the contour pass of every model is one compiled kernel call
        over all models' corners (:meth:`DesignEvaluator.stacked_contour`);
        the models' own steps (windings the grid cannot decide, refinement,
        verdicts) follow per model.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        evs = list(self.evaluators.values())
        if theta.shape[0] and all(ev.stackable(theta.shape[0]) for ev in evs) and _same_contour(evs):
            with threads_for(theta.shape[0]):
                contours = DesignEvaluator.stacked_contour(evs, theta)
                return {m: ev._evaluate_general(theta, contour=c)
                        for (m, ev), c in zip(self.evaluators.items(), contours)}
        return {m: ev.evaluate(theta) for m, ev in self.evaluators.items()}

    def evaluate(self, theta) -> dict[str, np.ndarray]:
        """Stability, ρ and C over the set (keys of :meth:`DesignEvaluator.evaluate`).

        Also ``vector_margin@<model>`` (each model's ρ, NaN where that model
        is not stable) and ``stable@<model>`` per model.
        """
        return self.combine(self.evaluate_models(theta))

    def combine(self, per_model: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """The set's result from the models' results (see the module docstring)."""
        rs = [per_model[m] for m in self.models]
        stable_all = np.all([r[names.STABLE] for r in rs], axis=0)
        marginal_any = np.any([r[names.MARGINAL] for r in rs], axis=0)
        # proved unstable by one model: unstable, whatever the others leave undecided
        proved = np.any([~r[names.STABLE] & ~r[names.MARGINAL] for r in rs], axis=0)
        marginal = marginal_any & ~proved
        mrd = np.min([r["min_return_difference"] for r in rs], axis=0)
        rhp = np.max([r["rhp_poles"] for r in rs], axis=0)
        out = {
            names.STABLE: stable_all,
            names.VECTOR_MARGIN: np.where(stable_all, mrd, np.nan),
            "min_return_difference": mrd,
            names.TRANSPARENCY_COST: per_model[self.cost_model][names.TRANSPARENCY_COST],
            "rhp_poles": np.where(marginal, -1, rhp),
            names.MARGINAL: marginal,
        }
        for key in rs[0]:
            if key.startswith(names.STABLE_PREFIX):
                out[key] = np.all([r[key] for r in rs], axis=0)
        for m in self.models:
            r = per_model[m]
            out[model_column(names.VECTOR_MARGIN, m)] = r[names.VECTOR_MARGIN]
            out[model_column(names.STABLE, m)] = r[names.STABLE]
        return out

    def worst_model(self, result: Mapping[str, np.ndarray]) -> np.ndarray:
        """Per design, the model with the smallest ρ (among the stable ones; an unstable model first), object array."""
        rho = np.array([np.where(result[model_column(names.STABLE, m)],
                                 np.nan_to_num(result[model_column(names.VECTOR_MARGIN, m)], nan=np.inf), -np.inf)
                        for m in self.models])
        return np.asarray(self.models, dtype=object)[np.argmin(rho, axis=0)]

    def stable_at(self, theta, corners, marginal: bool = False):
        """Stable (decided) at every given corner for every model; with ``marginal`` also the undecided mask."""
        parts = [ev.stable_at(theta, corners, marginal=True) for ev in self.evaluators.values()]
        stable = np.all([p[0] for p in parts], axis=0)
        undecided = np.any([p[1] for p in parts], axis=0) & ~np.any([~p[0] & ~p[1] for p in parts], axis=0)
        return (stable, undecided) if marginal else stable

    def cutoff_hz(self, theta, k_e: float, grid=None) -> np.ndarray:
        """The lowest cut-off of T_disp at ``k_e`` over the models [Hz]; NaN where any model's loop is not stable."""
        return np.min([ev.cutoff_hz(theta, k_e, grid) for ev in self.evaluators.values()], axis=0)

    def cutoff_by_model(self, theta, k_e: float, grid=None) -> dict[str, np.ndarray]:
        """Each model's cut-off of T_disp at ``k_e`` [Hz], by name."""
        return {m: ev.cutoff_hz(theta, k_e, grid) for m, ev in self.evaluators.items()}


def _same_contour(evaluators) -> bool:
    """The evaluators share the contour path and the structure's basis on it (they differ only in the plant)."""
    first = evaluators[0]
    return all(ev.n_arc == first.n_arc and ev.path.shape == first.path.shape and ev.structure is first.structure
               for ev in evaluators[1:])

