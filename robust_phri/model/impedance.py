"""Bounds on the equivalent human + environment impedance (the pHRI scenarios).

Z_eq(s) = (m_eq s² + b_eq s + k_eq)/s with m_eq, b_eq, k_eq in boxes
(Aydin et al. 2020, Sec. III-C): S1 free motion, S2 a nominal spring, S3 a
changing spring.  The bounds live in the problem file, not in code.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["ImpedanceBounds"]


@dataclass(frozen=True)
class ImpedanceBounds:
    """Box of equivalent impedances.

    Parameters
    ----------
    m_eq : (float, float)
        Mass bounds [kg].
    b_eq : (float, float)
        Damping bounds [N s/m].
    k_eq : (float, float)
        Stiffness bounds [N/m].
    """

    m_eq: tuple[float, float]
    b_eq: tuple[float, float]
    k_eq: tuple[float, float]

    def corners(self) -> np.ndarray:
        """The distinct box corners, shape (n_corners, 3), columns (m_eq, b_eq, k_eq)."""
        axes = [sorted(set(b)) for b in (self.m_eq, self.b_eq, self.k_eq)]
        return np.array(list(itertools.product(*axes)), dtype=float)

    def corners_at_stiffness(self, k_eq: float) -> np.ndarray:
        """The (m_eq, b_eq) corners at one stiffness, shape (n_corners, 3)."""
        axes = [sorted(set(self.m_eq)), sorted(set(self.b_eq)), [float(k_eq)]]
        return np.array(list(itertools.product(*axes)), dtype=float)

    def with_stiffness(self, k_lower: float, k_upper: float) -> "ImpedanceBounds":
        """The same mass and damping bounds with other stiffness bounds."""
        return ImpedanceBounds(self.m_eq, self.b_eq, (float(k_lower), float(k_upper)))
