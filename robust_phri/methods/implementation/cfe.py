"""Continued-fraction (CFE) discretisation of s^α with the Tustin or the Al-Alaoui generating function.

A generating function s ≈ g (1 − z⁻¹)/(1 + r z⁻¹) raised to α,

    s^α ≈ g^α ((1 − x)/(1 + r x))^α ≈ g^α P_n(x)/Q_n(x),  x = z⁻¹,

is replaced by the n-th convergent of the continued-fraction expansion of
((1 − x)/(1 + r x))^α (Chen & Vinagre, 2003; Chen, Vinagre & Podlubny,
"Continued fraction expansion approaches to discretizing fractional order
derivatives — an expository review", Nonlinear Dynamics 38, 2004).  The
convergents of that (regular C-fraction) expansion are the diagonal Padé
approximants [n/n] of its Taylor series, computed here with
:func:`scipy.interpolate.pade`.  Generating functions:

* Tustin (``cfe``): g = 2/T, r = 1; exact phase απ/2, magnitude warped
  towards the Nyquist frequency;
* Al-Alaoui (``cfe_al_alaoui``): g = 8/(7T), r = 1/7, the 3/4 – 1/4
  weighting of the rectangular and trapezoidal integrators (Al-Alaoui,
  "Novel digital integrator and differentiator", Electronics Letters 29(4),
  1993; with CFE: Chen & Moore, IEEE TCAS-I 49(3), 2002).  Its magnitude is
  accurate closer to Nyquist, its phase lags απ/2 more as ω grows (0 at
  Nyquist); no pole of the operator on the unit circle (r < 1), so the
  convergents hold at high frequency too.
"""

from __future__ import annotations

import numpy as np

from .filters import DiscreteFilter
from .grunwald import gl_weights

__all__ = ["GENERATING_FUNCTIONS", "cfe_coefficients", "cfe_filter", "tustin_cfe"]

#: name → (g T, r) of the generating function s ≈ g (1 − z⁻¹)/(1 + r z⁻¹).
GENERATING_FUNCTIONS = {"tustin": (2.0, 1.0), "al_alaoui": (8.0 / 7.0, 1.0 / 7.0)}


def cfe_coefficients(alpha: float, order: int, generating_function: str = "tustin") -> tuple[np.ndarray, np.ndarray]:
    """(P, Q) in ascending powers of x = z⁻¹ with ((1 − x)/(1 + r x))^α ≈ P/Q to order 2n, Q(0) = 1."""
    from scipy.interpolate import pade

    r = GENERATING_FUNCTIONS[generating_function][1]
    m = 2 * order
    minus = gl_weights(alpha, m)  # (1 − x)^α
    plus = gl_weights(-alpha, m) * (-r) ** np.arange(m + 1)  # (1 + r x)^{−α}
    taylor = np.convolve(minus, plus)[: m + 1]
    p, q = pade(taylor, order, order)
    return p.coeffs[::-1] / q.coeffs[-1], q.coeffs[::-1] / q.coeffs[-1]


def tustin_cfe(alpha: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, Q) of the Tustin generating function (:func:`cfe_coefficients`)."""
    return cfe_coefficients(alpha, order, "tustin")


def cfe_filter(sample_time: float, alpha: float, m_F: float, b_F: float, order: int,
               generating_function: str = "tustin") -> DiscreteFilter:
    """Y_d = Q/(m_F g^α P + b_F Q) [m/(N s)]; method ``cfe`` (Tustin) or ``cfe_al_alaoui``."""
    T = float(sample_time)
    g = GENERATING_FUNCTIONS[generating_function][0] / T
    p, q = cfe_coefficients(alpha, order, generating_function)
    info = (("alpha", float(alpha)), ("generating_function", generating_function))
    method = "cfe" if generating_function == "tustin" else f"cfe_{generating_function}"
    return DiscreteFilter.from_polynomials(method, order, T, q, m_F * g**alpha * p + b_F * q, info=info)
