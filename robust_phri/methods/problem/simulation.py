"""The [simulation] section of a problem: the virtual experiment's task, human model and designs.

The experiment itself is :mod:`robust_phri.methods.simulation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

__all__ = ["SimulationDesign", "SimulationSettings"]


@dataclass(frozen=True)
class SimulationDesign:
    """A design to simulate (and compare in the report): structure id and parameters."""

    structure: str
    params: Mapping[str, float]
    label: str = ""


@dataclass(frozen=True)
class SimulationSettings:
    """The task, the human model and the numerics of the virtual experiment.

    Attributes
    ----------
    k1, k2 : float
        Stiffness of spring 1 (engaged from x = 0) and spring 2 [N/m].
    engage_mm : float
        Compression at which spring 2 engages [mm].
    target_mm : float
        Depth of the ramp [mm].
    speed_mm_s : float
        Cursor speed during the ramp [mm/s].
    hold_s : float
        Duration of the hold phase [s].
    dt : float
        Time step [s]; the plant delays must be integer multiples of it.
    m_h, b_h, k_h : float
        Human arm mass [kg], damping [N s/m] and stiffness [N/m], inside the
        bounds of the scenario ``human_scenario``.
    feedforward : bool
        The subject adds the spring force at the cursor position (see module doc).
    gl_memory_s : float
        Memory of the Grünwald–Letnikov sum [s] (≥ trial duration: full memory).
    diverge_m : float
        |x| beyond which the run is stopped as diverged [m].
    human_scenario : str
        Scenario whose impedance box bounds (m_h, b_h, k_h).
    designs : tuple of SimulationDesign
        Designs the report compares (may be empty).
    """

    k1: float = 610.0
    k2: float = 400.0
    engage_mm: float = 45.0
    target_mm: float = 55.0
    speed_mm_s: float = 20.0
    hold_s: float = 5.0
    dt: float = 0.0004
    m_h: float = 2.0
    b_h: float = 20.0
    k_h: float = 300.0
    feedforward: bool = True
    gl_memory_s: float = 10.0
    diverge_m: float = 1.0
    human_scenario: str = "S1"
    designs: tuple[SimulationDesign, ...] = field(default_factory=tuple)

    @property
    def ramp_s(self) -> float:
        """Duration of the ramp phase, target / speed [s]."""
        return self.target_mm / self.speed_mm_s

    @property
    def duration_s(self) -> float:
        """Duration of the trial, ramp + hold [s]."""
        return self.ramp_s + self.hold_s

    def n_steps(self) -> int:
        """Number of time samples (t = 0 … duration)."""
        return int(round(self.duration_s / self.dt)) + 1

    def spring_force(self, x) -> np.ndarray:
        """F_e(x) = k1 x + k2 max(x − x_engage, 0) for x ≥ 0, 0 for x < 0 (springs only push) [N]."""
        x = np.asarray(x, dtype=float)
        xe = self.engage_mm * 1e-3
        return self.k1 * np.maximum(x, 0.0) + self.k2 * np.maximum(x - xe, 0.0)


