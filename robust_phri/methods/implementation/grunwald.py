"""Grünwald–Letnikov discretisation of s^α with a memory of L samples (short-memory principle).

s^α ≈ T^{−α} Σ_{j=0..L} w_j z^{−j},  w_0 = 1,  w_j = w_{j−1} (1 − (α + 1)/j)
(w_j = (−1)^j binom(α, j); Podlubny, *Fractional Differential Equations*, 1999, §7.3).
With Z_c = m_F s^α + b_F the filter is the IIR of the issue,
v[k] = (F[k] − (m_F/T^α) Σ_{j=1..L} w_j v[k−j]) / (m_F w_0/T^α + b_F).
"""

from __future__ import annotations

import numpy as np

from ..simulation.operator import gl_weights as operator_weights
from .filters import DiscreteFilter

__all__ = ["gl_weights", "grunwald_filter"]


def gl_weights(alpha: float, memory: int) -> np.ndarray:
    """w_0..w_L of (1 − z⁻¹)^α, shape (L + 1,) (the simulator's weights, :mod:`robust_phri.methods.simulation.operator`)."""
    return operator_weights(alpha, memory + 1)


def grunwald_filter(sample_time: float, alpha: float, m_F: float, b_F: float, memory: int) -> DiscreteFilter:
    """Y_d = 1/(m_F T^{−α} Σ w_j z^{−j} + b_F), memory L = ``memory`` taps."""
    T = float(sample_time)
    w = gl_weights(alpha, memory)
    a = (m_F / T**alpha) * w
    a[0] += b_F
    info = (("alpha", float(alpha)), ("gl_weights", w.tolist()),
            ("update", "v[k] = (F[k] - (m_F/T^alpha) sum_{j=1..L} w_j v[k-j]) / (m_F w_0/T^alpha + b_F)"))
    return DiscreteFilter.from_polynomials("grunwald", memory, T, [1.0], a, info=info)
