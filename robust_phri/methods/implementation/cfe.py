"""Continued-fraction (CFE) discretisation of s^α with the Tustin generating function.

s^α ≈ (2/T)^α ((1 − z⁻¹)/(1 + z⁻¹))^α ≈ (2/T)^α P_n(z⁻¹)/Q_n(z⁻¹),
the n-th convergent of the continued-fraction expansion of
((1 − x)/(1 + x))^α in x = z⁻¹ (Chen & Vinagre, 2003).  The convergents of
that (regular C-fraction) expansion are the diagonal Padé approximants
[n/n], computed here from the Taylor coefficients with
:func:`scipy.interpolate.pade`.
"""

from __future__ import annotations

import numpy as np

from .filters import DiscreteFilter
from .grunwald import gl_weights

__all__ = ["cfe_filter", "tustin_cfe"]


def tustin_cfe(alpha: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, Q) in ascending powers of x = z⁻¹ with ((1 − x)/(1 + x))^α ≈ P/Q to order 2n."""
    from scipy.interpolate import pade

    m = 2 * order
    minus = gl_weights(alpha, m)  # (1 − x)^α
    plus = gl_weights(-alpha, m) * (-1.0) ** np.arange(m + 1)  # (1 + x)^{−α}
    taylor = np.convolve(minus, plus)[: m + 1]
    p, q = pade(taylor, order, order)
    return p.coeffs[::-1] / q.coeffs[-1], q.coeffs[::-1] / q.coeffs[-1]


def cfe_filter(sample_time: float, alpha: float, m_F: float, b_F: float, order: int) -> DiscreteFilter:
    """Y_d = Q/(m_F (2/T)^α P + b_F Q) [m/(N s)]."""
    T = float(sample_time)
    p, q = tustin_cfe(alpha, order)
    info = (("alpha", float(alpha)), ("generating_function", "tustin"))
    return DiscreteFilter.from_polynomials("cfe", order, T, q, m_F * (2.0 / T) ** alpha * p + b_F * q, info=info)
