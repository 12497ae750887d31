"""robust_phri: transparency–robustness design of admittance controllers for pHRI.

The method of Aydin, Tokatli, Patoglu & Basdogan (IEEE T-RO 2020): the
transparency cost C and the conservative vector margin ρ of an admittance
loop, their Pareto fronts per controller structure (weighted-sum grid
baseline and ε-constraint), and design selection.
"""

from .methods.metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from .methods.fronts.pareto import grid_front, hypervolume, nondominated_mask, weighted_sum_front
from .methods.problem import Problem, ProblemError, StructureSpec, load_problem, parse_problem
from .methods.scan import Evaluation, evaluate, evaluate_table, parameter_grid, scan
from .model.structures import FOAC, IOAC, Parameter, Structure, available_structures, make_structure

__version__ = "0.1.0"

__all__ = [
    "DesignEvaluator",
    "FrequencyGrid",
    "TransparencySettings",
    "grid_front",
    "hypervolume",
    "nondominated_mask",
    "weighted_sum_front",
    "Problem",
    "ProblemError",
    "StructureSpec",
    "load_problem",
    "parse_problem",
    "Evaluation",
    "evaluate",
    "evaluate_table",
    "parameter_grid",
    "scan",
    "FOAC",
    "IOAC",
    "Parameter",
    "Structure",
    "available_structures",
    "make_structure",
]
