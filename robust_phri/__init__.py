"""robust_phri: transparency–robustness design of admittance controllers for pHRI.

The method of Aydin, Tokatli, Patoglu & Basdogan (IEEE T-RO 2020): the
transparency cost C and the conservative vector margin ρ of an admittance
loop, their Pareto fronts per controller structure (weighted-sum grid
baseline and ε-constraint), and design selection.

The public API is this module's ``__all__``.  ``epsilon_front``,
``solve_level``, ``simulate``, ``implement``, ``compare`` and ``write_report`` are imported
on first use, so that ``import robust_phri`` loads neither the conic solver
nor matplotlib.
"""

from importlib import import_module as _import_module

from .methods.fronts.pareto import grid_front, hypervolume, nondominated_mask, weighted_sum_front
from .methods.fronts.selection import MARGIN_TOLERANCE, Selection, select_design
from .methods.metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from .methods.problem import Problem, ProblemError, StructureSpec, load_problem, parse_problem
from .methods.scan import Evaluation, evaluate, evaluate_table, parameter_grid, scan
from .model.structures import FOAC, IOAC, Parameter, Structure, available_structures, make_structure

__version__ = "0.1.0"

#: Public names imported on first access: name -> module.
_LAZY = {
    "epsilon_front": "robust_phri.methods.epsilon",
    "solve_level": "robust_phri.methods.epsilon",
    "simulate": "robust_phri.methods.simulation",
    "implement": "robust_phri.methods.implementation",
    "compare": "robust_phri.applications.report",
    "write_report": "robust_phri.applications.report",
}

__all__ = [
    # problems
    "Problem",
    "ProblemError",
    "StructureSpec",
    "load_problem",
    "parse_problem",
    # evaluation and scans
    "DesignEvaluator",
    "FrequencyGrid",
    "TransparencySettings",
    "Evaluation",
    "evaluate",
    "evaluate_table",
    "parameter_grid",
    "scan",
    # fronts and selection
    "epsilon_front",
    "solve_level",
    "grid_front",
    "weighted_sum_front",
    "hypervolume",
    "nondominated_mask",
    "select_design",
    "Selection",
    "MARGIN_TOLERANCE",
    # simulation and report
    "simulate",
    "implement",
    "compare",
    "write_report",
    # structures
    "Structure",
    "Parameter",
    "FOAC",
    "IOAC",
    "available_structures",
    "make_structure",
]


def __getattr__(name: str):
    # PEP 562: the heavy parts of the public API load when first used
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'robust_phri' has no attribute {name!r}")
    value = getattr(_import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
