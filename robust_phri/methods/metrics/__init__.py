"""The paper's design metrics: transparency cost C, vector margin ρ, stability, cut-off.

One concept per module: :mod:`.grids` (frequency grids), :mod:`.transparency`
(C), :mod:`.worst_case` (the exact worst case over an impedance box),
:mod:`.contour` (winding numbers on refined contours), :mod:`.evaluator`
(:class:`DesignEvaluator`, all metrics of arrays of designs), :mod:`.cutoff`
(the closed-loop cut-off), :mod:`.plant_set` (the metrics over several
plant models), :mod:`.kernels` (the compiled inner loops) and
:mod:`.names` (metric and column names, level statuses).
"""

from .evaluator import DesignEvaluator
from .grids import FrequencyGrid
from .plant_set import PlantSetEvaluator, model_column
from .transparency import TransparencySettings, butterworth_weight, transparency_cost
from .worst_case import WORST_CASES, box_terms, zonotope_distance, zonotope_distance_compiled, zonotope_nearest

__all__ = [
    "FrequencyGrid",
    "TransparencySettings",
    "DesignEvaluator",
    "PlantSetEvaluator",
    "model_column",
    "butterworth_weight",
    "transparency_cost",
    "zonotope_distance",
    "zonotope_distance_compiled",
    "zonotope_nearest",
    "box_terms",
    "WORST_CASES",
]
