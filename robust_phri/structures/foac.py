"""Fractional-order admittance controller (FOAC), Y(s) = 1 / (m_F s^α + b_F)."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure

__all__ = ["FOAC", "fractional_power"]

#: α range in which the argument-principle test of robust_phri is valid:
#: for 0 < α < 2 the zeros of m_F s^α + b_F (m_F, b_F > 0) lie off the
#: principal sheet's right half-plane, so Y adds no unstable open-loop pole
#: and |Z_c| grows without bound along the imaginary axis.
ALPHA_RANGE = (0.0, 2.0)


def fractional_power(s: np.ndarray, alpha: float) -> np.ndarray:
    """s^α on the principal branch (arg s in (-π, π]), exact, no approximation."""
    s = np.asarray(s, dtype=complex)
    return np.power(s, alpha)


class FOAC(Structure):
    """Fractional-order admittance with fixed integration order α.

    Z_c(s) = m_F s^α + b_F on the principal branch, affine in θ = (m_F, b_F)
    with basis (s^α, 1).  The paper studies 0 < α ≤ 1; robust_phri accepts
    0 < α < 2, where its stability test holds (see ``ALPHA_RANGE``).  m_F is
    in kg s^(α-1).

    Parameters
    ----------
    alpha : float
        Integration order α, 0 < α < 2 [-].

    >>> FOAC(alpha=1.0).impedance([1j], [2.0, 3.0])
    array([3.+2.j])
    """

    name = "foac"
    description = "fractional-order admittance 1/(m_F s^alpha + b_F), alpha fixed"
    parameters = (
        Parameter("m_F", "kg s^(alpha-1)", 0.2, 100.0, 0.1),
        Parameter("b_F", "N s/m", 0.001, 500.0, 1.0),
    )

    def __init__(self, alpha: float) -> None:
        alpha = float(alpha)
        lo, hi = ALPHA_RANGE
        if not (lo < alpha < hi):
            raise ValueError(f"alpha = {alpha!r} is outside ({lo:g}, {hi:g}), where the stability test holds")
        self.settings = {"alpha": alpha}

    @property
    def alpha(self) -> float:
        """Integration order α [-]."""
        return self.settings["alpha"]

    def label(self) -> str:
        return f"FOAC α={self.alpha:g}" if self.alpha != 1.0 else "FOAC α=1"

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([fractional_power(s, self.alpha), np.ones_like(s)])
