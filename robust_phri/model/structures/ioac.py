"""Integer-order admittance controller (IOAC), Y(s) = 1 / (m_F s + b_F)."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure
from .foac import power_law_rhp_zero_pair, power_law_rhp_zeros

__all__ = ["IOAC"]


class IOAC(Structure):
    """Integer-order admittance: a virtual mass m_F and damper b_F.

    Z_c(s) = m_F s + b_F, affine in θ = (m_F, b_F) with basis (s, 1).
    Default ranges are the paper's (Aydin et al., 2020, Sec. III-E).

    >>> IOAC().impedance([1j], [2.0, 3.0])
    array([3.+2.j])
    """

    name = "ioac"
    description = "integer-order admittance 1/(m_F s + b_F)"
    is_affine = True
    has_impedance_terms = True
    has_time_domain_form = True
    parameters = (
        Parameter("m_F", "kg", 0.2, 100.0, 0.1),
        Parameter("b_F", "N s/m", 0.001, 500.0, 1.0),
    )

    def time_domain_form(self, params):
        return 1.0, float(params["m_F"]), float(params["b_F"]), 0.0

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([s, np.ones_like(s)])

    def impedance_terms(self, theta):
        """m_F s + b_F: coefficients (m_F, b_F), exponents (1, 0)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        expo = np.zeros((theta.shape[0], 2))
        expo[:, 0] = 1.0
        return theta[:, :2].copy(), expo

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """RHP zeros of m_F s + b_F: one (s = −b_F/m_F) iff m_F b_F < 0; none for b_F = 0 (zero at s = 0)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return power_law_rhp_zeros(theta[:, 0], theta[:, 1], 1.0, radii)

    def rhp_impedance_zero_pair(self, theta, radii):
        """(:meth:`rhp_impedance_zeros` of ``theta``, the same within ``radii``) in one pass."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return power_law_rhp_zero_pair(theta[:, 0], theta[:, 1], 1.0, radii)
