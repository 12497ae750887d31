"""Integer-order discretisation of Y(s) = s / (m_F s² + b_F s + k_F) (IOAC: k_F = 0, Y = 1/(m_F s + b_F)).

Methods (T the sample time):

* ``zoh``: zero-order-hold equivalent, Y_d(z) = (1 − z⁻¹) Z{Y(s)/s}
  (the exact sampled response to a staircase force);
* ``tustin``: s = (2/T)(z − 1)/(z + 1);
* ``backward_euler``: s = (1 − z⁻¹)/T (implicit);
* ``euler``: the update most robot code uses, explicit in the damping,
  v[k] = v[k−1] + T/m_F (F[k] − b_F v[k−1] − k_F x[k−1]), x[k] = x[k−1] + T v[k];
  stable only while b_F T/m_F < 2 (for k_F = 0).

The coefficients are those of :func:`scipy.signal.cont2discrete` (``zoh``,
``bilinear``, ``backward_diff``).
"""

from __future__ import annotations

import numpy as np

from .filters import DiscreteFilter

__all__ = ["INTEGER_METHODS", "integer_filter"]

INTEGER_METHODS = ("zoh", "tustin", "backward_euler", "euler")


def continuous_admittance(m_F: float, b_F: float, k_F: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of Y(s) in descending powers of s, the s of k_F/s cancelled when k_F = 0."""
    if k_F == 0.0:
        return np.array([1.0]), np.array([m_F, b_F])
    return np.array([1.0, 0.0]), np.array([m_F, b_F, k_F])


def integer_filter(method: str, sample_time: float, m_F: float, b_F: float, k_F: float = 0.0) -> DiscreteFilter:
    """Discretise Y(s) = 1/(m_F s + b_F + k_F/s) [m/(N s)] at sample time T [s] by ``method``."""
    from scipy import signal

    num, den = continuous_admittance(m_F, b_F, k_F)
    T = float(sample_time)
    if method == "euler":
        if k_F == 0.0:
            b, a = [T / m_F, 0.0], [1.0, -(1.0 - b_F * T / m_F)]
        else:
            # v[k](1) = v[k−1](1 − b T/m) + T/m F[k] − (k T/m) x[k−1],  x[k] = x[k−1] + T v[k]
            # ⇒ (1 − z⁻¹)[(1 − c z⁻¹)] v + (kT²/m) z⁻¹ v = (T/m)(1 − z⁻¹) F,  c = 1 − bT/m
            c = 1.0 - b_F * T / m_F
            b = [T / m_F, -T / m_F, 0.0]
            a = [1.0, -(1.0 + c) + k_F * T * T / m_F, c]
        return DiscreteFilter.from_polynomials(method, len(a) - 1, T, b, a)
    scipy_name = {"zoh": "zoh", "tustin": "bilinear", "backward_euler": "backward_diff"}.get(method)
    if scipy_name is None:
        raise ValueError(f"method: unknown integer-order method {method!r} (known: {', '.join(INTEGER_METHODS)})")
    bd, ad, _ = signal.cont2discrete((num, den), T, method=scipy_name)
    bd = np.atleast_1d(np.squeeze(bd))
    ad = np.atleast_1d(np.squeeze(ad))
    # cont2discrete returns b, a in descending z of equal length = ascending z⁻¹
    return DiscreteFilter.from_polynomials(method, len(ad) - 1, T, bd, ad)
