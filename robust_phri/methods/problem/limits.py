"""Limits of a problem: the largest values, grids and files accepted, and the memory budget.

The checks of :func:`~robust_phri.methods.problem.parse.parse_problem` use
them so that every later computation is well defined and fits in memory.
"""

from __future__ import annotations

import inspect
import os
from typing import Any, Mapping

from ...model.impedance import ImpedanceBounds
from ..metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from .fields import join_path
from .value import Problem, RobustnessSettings, StructureSpec

__all__ = ["MAX_MAGNITUDE", "MIN_MAGNITUDE", "MAX_COEFFICIENT", "FREQ_LIMITS_HZ", "MAX_DELAY_S", "MAX_GRID_POINTS",
           "MAX_FREQ_POINTS", "MAX_COST_POINTS", "MIN_W_STEP", "MAX_LEVELS", "MAX_LIST", "MAX_PUBLISHED_BYTES",
           "MAX_PROBLEM_BYTES", "MAX_SIM_STEPS", "SCAN_CHUNK_SIZE", "MEMORY_FRACTION", "FRONT_ROWS_PER_AXIS_POINT",
           "EPSILON_START_POINTS", "default_memory_gib", "memory_estimates", "memory_message", "memory_budget"]

#: Largest magnitude of a physical quantity in a problem file (masses, dampings,
#: stiffnesses, parameter bounds, settings): far beyond any pHRI loop, and small
#: enough that no product of a few of them with the grid frequencies overflows.
MAX_MAGNITUDE = 1e12
#: Smallest magnitude of a nonzero physical quantity (0 itself is allowed where
#: the field allows it): a value of 1e-300 is a typo, and it overflows a ratio.
MIN_MAGNITUDE = 1e-12
#: Largest magnitude of a plant polynomial coefficient.
MAX_COEFFICIENT = 1e150
#: Allowed frequency range of every grid [Hz].
FREQ_LIMITS_HZ = (1e-6, 1e9)
#: Largest plant dead time [s].
MAX_DELAY_S = 1e3
#: Largest number of points of a structure's parameter grid (a scan table of
#: 10^7 rows is about half a gigabyte, and hours of computation).
MAX_GRID_POINTS = 10_000_000
#: Largest number of points of the robustness (argument-principle) grid; the
#: dense fallback grid is 16 times larger.
MAX_FREQ_POINTS = 100_000
#: Largest number of points of the transparency-cost grid.
MAX_COST_POINTS = 100_000
#: Smallest weighted-sum weight step (the weight scan has 1/w_step + 1 rows).
MIN_W_STEP = 1e-6
#: Most epsilon levels of one front (``report.epsilon_levels``, ``report.optimal_order.n_levels``,
#: ``front --n-levels``): each level is an optimisation of seconds, so more is days of computation.
MAX_LEVELS = 10_000
#: Longest list of a ``[report]`` setting or of the published file (levels, orders, stiffnesses,
#: scenarios, rules, points): each entry is a computation or a figure line.
MAX_LIST = 1_000
#: Largest published-values file read [bytes]: a table of a few dozen numbers.
MAX_PUBLISHED_BYTES = 2**20
#: Largest problem file read [bytes]
MAX_PROBLEM_BYTES = 16 * 2**20
#: Largest number of time steps of a simulated trial (duration / dt).
MAX_SIM_STEPS = 5_000_000
#: Designs per chunk of a grid scan (robust_phri.methods.scan.scan's default; the memory estimates use it).
SCAN_CHUNK_SIZE = 50_000
#: Default memory budget: this fraction of the machine's physical memory.
MEMORY_FRACTION = 0.5
#: Rows of a grid-front estimate per grid-axis point (the weighted-sum array is weights x front rows;
#: the front of a 2-D grid is a curve through it, of the order of the axes' sizes).
FRONT_ROWS_PER_AXIS_POINT = 10
#: Points per parameter of the epsilon-front's start grid (robust_phri.methods.epsilon.most_robust_design's
#: default n; not imported here, which would load the solvers: a test keeps the two equal).
EPSILON_START_POINTS = 15
#: Bytes per (row, frequency) sample of the metric arrays: complex Z_c or L plus temporaries (abs, log).
_SAMPLE_BYTES = 48


def default_memory_gib() -> float:
    """MEMORY_FRACTION of the physical memory [GiB] (os.sysconf); 4 GiB where it cannot be read."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 4.0
    return MEMORY_FRACTION * total / 2**30 if total > 0 else 4.0


def memory_estimates(grid: FrequencyGrid, transparency: TransparencySettings, robustness: RobustnessSettings,
                     scenarios: Mapping[str, ImpedanceBounds], structures: Mapping[str, StructureSpec],
                     w_step: float, simulation: Any = None) -> list[tuple[str, str, float]]:
    """(field, what, bytes) of the largest arrays sized from the problem, per process.

    Chunk sizes are the scan's and the ε-front's own defaults (read from their
    signatures); the estimates count a complex sample and its temporaries as
    :data:`_SAMPLE_BYTES` bytes.
    """
    chunk = SCAN_CHUNK_SIZE
    n_start = EPSILON_START_POINTS
    dense = max(inspect.signature(DesignEvaluator).parameters["dense_factors"].default)
    n_freq = grid.omega().size
    n_cost = transparency.n_points
    n_corners = 4 * len(scenarios) + 4
    out = []
    for sid, spec in structures.items():
        rows = spec.grid_size()
        c = min(chunk, rows)
        p = join_path("structures", sid)
        out.append(("transparency.n_points", f"scan of {sid}: chunk of {c} designs x {n_cost} cost frequencies",
                    c * n_cost * _SAMPLE_BYTES))
        out.append(("robustness.points_per_decade", f"scan of {sid}: chunk of {c} designs x {n_freq} robustness "
                    "frequencies", c * n_freq * _SAMPLE_BYTES))
        out.append((p, f"scan table of {sid}: {rows} rows", rows * (len(spec.parameters) + 8) * 8 * 2))
        axes = sum(a.size for a in spec.grid_axes())
        front = min(rows, FRONT_ROWS_PER_AXIS_POINT * axes)
        n_w = int(round(1.0 / w_step)) + 1
        out.append(("weighted_sum.w_step", f"weighted sum of {sid}: {n_w} weights x about {front} front rows",
                    n_w * front * 8 * 3))
        n_eps = n_start ** len(spec.parameters)
        out.append((p, f"epsilon-front start grid of {sid}: {n_eps} designs x {n_freq + n_cost} frequencies",
                    n_eps * (n_freq + n_cost) * _SAMPLE_BYTES))
    out.append(("robustness.points_per_decade", f"dense fallback contour: {dense} x {n_freq} samples at "
                f"{n_corners} corners", dense * n_freq * (n_corners + 2) * _SAMPLE_BYTES))
    if simulation is not None:
        steps = (simulation.target_mm / simulation.speed_mm_s + simulation.hold_s) / simulation.dt
        mem = simulation.gl_memory_s / simulation.dt
        # the term that dominates names the field: the memory samples come from gl_memory_s
        fld = "simulation.gl_memory_s" if mem * 4 > steps * 16 else "simulation.dt"
        out.append((fld, f"simulation: {steps:.0f} steps of dt = {simulation.dt:g} s, {mem:.3g} memory samples "
                    f"of gl_memory_s = {simulation.gl_memory_s:g} s", (steps * 16 + mem * 4) * 8))
    return out


def memory_message(what: str, nbytes: float, budget_gib: float, stated: bool) -> str | None:
    """"needs about X GiB (what), more than the memory budget ..." when ``nbytes`` exceeds it, else None."""
    if nbytes <= budget_gib * 2**30:
        return None
    origin = "limits.memory_gib" if stated else f"{MEMORY_FRACTION:g} of the physical memory; [limits] memory_gib"
    return (f"needs about {nbytes / 2**30:.3g} GiB ({what}), more than the memory budget of "
            f"{budget_gib:.3g} GiB ({origin})")


def memory_budget(problem: Problem) -> tuple[float, bool]:
    """(budget [GiB], stated in the file) of a parsed problem, from its settings rows."""
    for fld, value, defaulted in problem.settings:
        if fld == "limits.memory_gib":
            return float(value), not defaulted
    return default_memory_gib(), False

