"""The problem value: a validated design study (plant, scenarios, metric settings, structures).

A :class:`Problem` is a frozen, picklable value; TOML
(:func:`~robust_phri.methods.problem.parse.load_problem`) is one way to build
it, ``dataclasses.replace`` and :meth:`Problem.with_worst_case` others.  Its
identity is its values: ``raw`` (the parsed TOML, which the report reads) and
the other labels take no part in equality, and nothing that computes a
number reads them.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ...model.impedance import ImpedanceBounds
from ...model.loop import Plant
from ...model.structures import Parameter, Structure, StructureLoadError, get_structure_class
from ..metrics import WORST_CASES, DesignEvaluator, FrequencyGrid, PlantSetEvaluator, TransparencySettings

__all__ = ["ProblemError", "StructureSpec", "RobustnessSettings", "Problem", "structure_settings", "COST_OVER"]

#: ``transparency.over``: C on the nominal plant model, or the largest C over the models.
COST_OVER = ("nominal", "worst")


class ProblemError(ValueError):
    """A problem file that cannot be used; the message is one line."""


@dataclass(frozen=True)
class StructureSpec:
    """A structure instance of a problem, with its parameter grid.

    Attributes
    ----------
    id : str
        Name in the problem file (``"foac-0.7"``).
    structure : Structure
        The configured structure (fixed settings applied).
    parameters : tuple of Parameter
        Search ranges and grid steps, in the structure's column order.
    type : str
        Registry name or ``"module:Class"`` the structure was made from.
    """

    id: str
    structure: Structure
    parameters: tuple[Parameter, ...]
    type: str = ""

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def bounds(self) -> np.ndarray:
        """(n_params, 2) array of [lower, upper]."""
        return np.array([[p.lower, p.upper] for p in self.parameters], dtype=float)

    def grid_axes(self) -> list[np.ndarray]:
        """Grid values per parameter."""
        return [p.grid() for p in self.parameters]

    def grid_size(self) -> int:
        return int(np.prod([a.size for a in self.grid_axes()]))

    def label(self) -> str:
        return self.structure.label()

    def theta(self, params: Mapping[str, float]) -> np.ndarray:
        """Parameter vector θ (columns as :attr:`param_names`) of a design given by name.

        Raises
        ------
        ProblemError
            A name that is not a parameter, a missing parameter or a value that is not finite.
        """
        names = self.param_names
        unknown = set(params) - set(names)
        if unknown:
            k = sorted(unknown)[0]
            raise ProblemError(f"parameter {k!r} is not a parameter of structure {self.id!r} ({', '.join(names)})")
        missing = [n for n in names if n not in params]
        if missing:
            raise ProblemError(f"structure {self.id!r} needs parameter {missing[0]!r} ({', '.join(names)})")
        theta = np.array([float(params[n]) for n in names])
        for n, v in zip(names, theta):
            if not np.isfinite(v):
                raise ProblemError(f"parameter {n} must be finite (got {v!r})")
        return theta


@dataclass(frozen=True)
class RobustnessSettings:
    """Where and how ρ is computed.

    Attributes
    ----------
    scenario : str
        Scenario whose (m_eq, b_eq) corners are used.
    k_eq : float
        Stiffness of those corners [N/m] (paper: 600).
    grid : FrequencyGrid
        Frequency grid of ρ and of the argument principle.
    worst_case : str
        ``"corners"`` (the paper's conservative ρ at the four (m_eq, b_eq)
        corners, stability at the scenario corners) or ``"box"`` (the exact
        minimum of |1 + L| over the whole (m_eq, b_eq) box at ``k_eq``, and
        stability of every member of the stability scenarios' boxes, m_eq,
        b_eq and k_eq all in their ranges, by zero exclusion).
    """

    scenario: str
    k_eq: float
    grid: FrequencyGrid
    worst_case: str = "corners"


@dataclass(frozen=True)
class Problem:
    """A validated design study (a frozen value; see the module docstring on ``raw``)."""

    name: str
    title: str
    source: str
    plant: Plant
    scenarios: Mapping[str, ImpedanceBounds]
    scenario_descriptions: Mapping[str, str]
    robustness: RobustnessSettings
    stability_scenarios: tuple[str, ...]
    transparency: TransparencySettings
    selection_stiffness: float
    w_step: float
    structures: Mapping[str, StructureSpec]
    #: further plant models of a plant set (name -> Plant or MeasuredPlant), after the nominal ``plant``;
    #: empty for one model (``plants.*`` of the problem file, families expanded)
    plant_variants: Mapping[str, Any] = field(default_factory=dict)
    #: name of the nominal model ``plant``
    nominal_model: str = "nominal"
    #: ``transparency.over``: C of the nominal model (``"nominal"``) or the worst over the models (``"worst"``)
    cost_over: str = "nominal"
    #: text of each model (its description, or a family member's values), by name
    model_descriptions: Mapping[str, str] = field(default_factory=dict, repr=False, compare=False)
    path: str = ""
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    #: [simulation] table (robust_phri.methods.problem.simulation.SimulationSettings), None when absent
    simulation: Any = field(default=None, repr=False, compare=False)
    #: [implementation] table (robust_phri.methods.problem.implementation.ImplementationSettings), None when absent
    implementation: Any = field(default=None, repr=False, compare=False)
    #: every setting that changes a number: (field_path, value, defaulted) rows, in file order
    settings: tuple = field(default=(), repr=False, compare=False)
    #: True when loaded with the opt-in for module:Class structures and data files outside the folder
    trusted: bool = False
    #: data files the problem reads, by field path ("plant.frd", "report.published"), resolved
    data_files: Mapping[str, Path] = field(default_factory=dict, repr=False, compare=False)
    #: how a derived default was obtained, by field path (e.g. "selection.stiffness")
    default_rules: Mapping[str, str] = field(default_factory=dict, repr=False, compare=False)

    @property
    def plant_models(self) -> dict[str, Any]:
        """Every plant model by name, the nominal first (one entry for a single plant)."""
        return {self.nominal_model: self.plant, **self.plant_variants}

    @property
    def is_plant_set(self) -> bool:
        """More than one plant model."""
        return bool(self.plant_variants)

    def model_problem(self, name: str) -> "Problem":
        """This problem with plant model ``name`` as its only plant (the single-model study of that model).

        Raises
        ------
        ProblemError
            ``name`` is not one of :attr:`plant_models`.
        """
        models = self.plant_models
        if name not in models:
            raise ProblemError(f"{self.path or self.name}: plant model {name!r} is not in the problem "
                               f"(it has: {', '.join(models)})")
        if not self.plant_variants:
            return self
        return dataclasses.replace(self, plant=models[name], plant_variants={}, nominal_model=name,
                                   cost_over="nominal",
                                   model_descriptions={name: self.model_descriptions.get(name, "")})

    @property
    def defaulted(self) -> frozenset:
        """Field paths of the settings that took a default (rows of :attr:`settings`)."""
        return frozenset(p for p, _, d in self.settings if d)

    def robustness_corners(self) -> np.ndarray:
        """(m_eq, b_eq, k_eq) corners over which ρ is minimised, shape (n, 3)."""
        return self.scenarios[self.robustness.scenario].corners_at_stiffness(self.robustness.k_eq)

    def stability_corners(self, scenarios: tuple[str, ...] | None = None) -> np.ndarray:
        """All corners of the stability scenarios, shape (n, 3)."""
        names = scenarios or self.stability_scenarios
        return np.unique(np.vstack([self.scenarios[s].corners() for s in names]), axis=0)

    def structure(self, name: str) -> StructureSpec:
        """The structure ``name`` of this problem, or a registered one with default ranges.

        Raises
        ------
        ProblemError
            When ``name`` is neither in the problem nor a known structure.
        """
        if name in self.structures:
            return self.structures[name]
        try:
            cls = get_structure_class(name, trusted=self.trusted)
            struct = cls()
        except TypeError as exc:
            req = sorted(structure_settings(cls)[0])
            hint = (f"it needs the setting {', '.join(req)}: add a [structures.<id>] entry with type = {name!r} and "
                    f"{req[0]} = <value> to the problem" if req else str(exc))
            raise ProblemError(f"{self.path or self.name}: structure {name!r} is not in the problem "
                               f"(it has: {', '.join(self.structures)}); {hint}") from None
        except (StructureLoadError, ValueError) as exc:
            raise ProblemError(
                f"{self.path or self.name}: structure {name!r} is not in the problem "
                f"(it has: {', '.join(self.structures)}) and cannot be made from the registry: {exc}"
            ) from None
        return StructureSpec(name, struct, tuple(struct.parameters), name)

    def evaluator(self, name: str, stability_scenarios: tuple[str, ...] | None = None) -> DesignEvaluator:
        """A :class:`DesignEvaluator` of structure ``name`` with this problem's settings.

        One stability group per stability scenario, so that ``evaluate``
        also returns ``stable_<scenario>`` for each.  A plant set gives a
        :class:`~robust_phri.methods.metrics.PlantSetEvaluator` over its models.
        """
        spec = self.structure(name)
        if self.plant_variants:
            # one evaluator per model, combined (ρ the minimum, stable on every model)
            return PlantSetEvaluator({m: self.model_problem(m).evaluator(name, stability_scenarios)
                                      for m in self.plant_models}, self.nominal_model, self.cost_over)
        names = tuple(dict.fromkeys(stability_scenarios or self.stability_scenarios))
        return DesignEvaluator(
            spec.structure,
            self.plant,
            self.robustness_corners(),
            self.stability_corners(stability_scenarios),
            self.robustness.grid,
            self.transparency,
            worst_case=self.robustness.worst_case,
            robustness_box=self.robustness_box(),
            stability_boxes=[self.scenarios[s] for s in names],
            stability_groups={s: self.scenarios[s].corners() for s in names},
        )

    def robustness_box(self) -> ImpedanceBounds:
        """The (m_eq, b_eq) box of the robustness scenario at stiffness k_eq (``worst_case="box"``)."""
        k = self.robustness.k_eq
        return self.scenarios[self.robustness.scenario].with_stiffness(k, k)

    def with_worst_case(self, mode: str) -> "Problem":
        """This problem with ``robustness.worst_case = mode`` (the same value as a file stating it).

        Raises
        ------
        ProblemError
            ``mode`` is not one of :data:`~robust_phri.methods.metrics.WORST_CASES`.
        """
        if mode not in WORST_CASES:
            raise ProblemError(f"{self.path or self.name}: robustness.worst_case: must be 'corners' or 'box' "
                               f"(got {mode!r})")
        if mode == self.robustness.worst_case:
            return self
        # the settings row and the raw table as parsing the changed file gives them
        key = "robustness.worst_case"
        settings = tuple((p, mode, False) if p == key else (p, v, d) for p, v, d in self.settings)
        raw = dict(self.raw)
        if "robustness" in raw:
            raw["robustness"] = {**raw["robustness"], "worst_case": mode}
        return dataclasses.replace(self, robustness=dataclasses.replace(self.robustness, worst_case=mode),
                                   settings=settings, raw=raw)


def structure_settings(cls) -> tuple[set[str], set[str], bool]:
    """(required, optional, accepts_any) keyword settings of a structure class."""
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):
        return set(), set(), True
    req, opt, anyk = set(), set(), False
    for i, (pname, p) in enumerate(sig.parameters.items()):
        if i == 0 and pname == "self":
            continue
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            anyk = True
        elif p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY):
            (opt if p.default is not inspect.Parameter.empty else req).add(pname)
    return req, opt, anyk
