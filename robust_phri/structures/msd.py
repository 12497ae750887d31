"""Mass-spring-damper admittance, Y(s) = 1 / (m_F s + b_F + k_F / s)."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure

__all__ = ["MassSpringDamper"]


class MassSpringDamper(Structure):
    """Integer-order admittance with a virtual spring to the reference position.

    Z_c(s) = m_F s + b_F + k_F / s, the full target impedance of Hogan's
    impedance control rendered as an admittance: the controller turns the
    measured force into a velocity reference as if it pushed a virtual mass
    m_F tied to the reference position by a spring k_F and a damper b_F.
    It is the standard mass-spring-damper admittance of the pHRI literature
    (Keemink, van der Kooij & Stienen, "Admittance control for physical
    human–robot interaction", Int. J. Robotics Research 37(11):1421–1444,
    2018; Hogan, "Impedance control: an approach to manipulation", ASME
    J. Dyn. Syst. Meas. Control 107(1):1–24, 1985).  For k_F = 0 it is the
    IOAC; for k_F > 0 it is not an FOAC (Z_c has a pole at s = 0), so it
    shows what a centring spring costs in transparency and buys in ρ.

    Z_c is affine in θ = (m_F, b_F, k_F) with basis (s, 1, 1/s), so the
    metrics use the compiled kernel.

    Parameters (columns of θ)
    -------------------------
    m_F : kg
        Virtual mass.
    b_F : N s/m
        Virtual damper.
    k_F : N/m
        Virtual spring (0 gives the IOAC).

    Notes
    -----
    Stability test.  L = P Z_eq / Z_c = P s Z_eq / (m_F s² + b_F s + k_F):
    the pole of Z_c at s = 0 cancels the pole of Z_eq there, so L is finite
    on the indentation around s = 0 and the argument principle needs no
    special case.  The open-loop poles of Y = s / (m_F s² + b_F s + k_F)
    are counted by :meth:`rhp_impedance_zeros` (none for m_F, b_F, k_F > 0).

    Cut-off frequency.  With k_F > 0 the DC gain of T_disp is
    1/(k_F/P(0) + k_e) instead of 1/k_e; the cut-off of
    :meth:`robust_phri.metrics.DesignEvaluator.cutoff_hz` assumes the latter.

    >>> MassSpringDamper().impedance([1j], [2.0, 3.0, 4.0])
    array([3.-2.j])
    """

    name = "msd"
    description = "mass-spring-damper admittance 1/(m_F s + b_F + k_F/s)"
    # coarser than the paper's IOAC grid: the third axis multiplies the size
    # (100 × 100 × 21 ≈ 2·10⁵ points by default)
    parameters = (
        Parameter("m_F", "kg", 0.2, 100.0, 1.0),
        Parameter("b_F", "N s/m", 0.001, 500.0, 5.0),
        Parameter("k_F", "N/m", 0.0, 500.0, 25.0),
    )

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([s, np.ones_like(s), 1.0 / s])

    def rhp_impedance_zeros(self, theta) -> np.ndarray:
        """RHP zeros of Z_c = roots of m_F s² + b_F s + k_F in Re s > 0.

        By the Routh criterion for a quadratic: the number of sign changes
        in (m_F, b_F, k_F) (zeros counted as positive; those cases put roots
        on the imaginary axis, which the winding test flags as marginal).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        sign = np.where(theta >= 0, 1, -1)
        return np.sum(sign[:, 1:] != sign[:, :-1], axis=1).astype(int)
