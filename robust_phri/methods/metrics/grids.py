"""Log-spaced frequency grids (the robustness grid of ρ and of the argument principle)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FrequencyGrid"]


@dataclass(frozen=True)
class FrequencyGrid:
    """Log-spaced frequency grid.

    Parameters
    ----------
    f_min_hz, f_max_hz : float
        Range [Hz], 0 < f_min_hz < f_max_hz.
    points_per_decade : int
        Density [1/decade].
    """

    f_min_hz: float
    f_max_hz: float
    points_per_decade: int

    def hz(self) -> np.ndarray:
        """Grid frequencies [Hz]."""
        decades = math.log10(self.f_max_hz / self.f_min_hz)
        n = max(int(round(decades * self.points_per_decade)) + 1, 2)
        return np.logspace(math.log10(self.f_min_hz), math.log10(self.f_max_hz), n)

    def omega(self) -> np.ndarray:
        """Grid frequencies [rad/s]."""
        return 2 * np.pi * self.hz()

    def denser(self, factor: int) -> "FrequencyGrid":
        """The same range with ``factor`` times the density."""
        return FrequencyGrid(self.f_min_hz, self.f_max_hz, self.points_per_decade * factor)

