"""The Grünwald–Letnikov (GL) operator, the simulator's s^α.

The admittance Z_c(D) v_ref = H F_int, with Z_c = m_F s^α + b_F (+ k_F/s),
uses the GL derivative
D^α y(t_n) ≈ dt^(−α) Σ_{j=0}^{L} w_j y(t_{n−j}),  w_0 = 1,
w_j = w_{j−1} (1 − (α+1)/j), with a memory of L = gl_memory_s/dt samples
(the whole trial by default: no short-memory truncation).  Its frequency
response is dt^(−α) Σ_j w_j e^(−jωj dt), i.e. ((1 − e^(−jω dt))/dt)^α for
full memory: (jω)^α with a phase lag α ω dt/2 and a magnitude factor
sinc(ω dt/2)^α (:func:`gl_frequency_response`).  For α = 1 it is the
backward-Euler derivative.
"""

from __future__ import annotations

import numpy as np

__all__ = ["gl_weights", "gl_frequency_response"]


def gl_weights(alpha: float, n: int) -> np.ndarray:
    """Grünwald–Letnikov weights w_j = (−1)^j C(α, j), j = 0 … n−1.

    Recurrence w_0 = 1, w_j = w_{j−1} (1 − (α+1)/j) (no factorials, no overflow).
    """
    j = np.arange(1, n, dtype=float)
    return np.concatenate([[1.0], np.cumprod(1.0 - (alpha + 1.0) / j)]) if n > 1 else np.ones(min(n, 1))


def gl_frequency_response(alpha: float, dt: float, memory: int, omega) -> np.ndarray:
    """Frequency response of the truncated GL operator, dt^(−α) Σ_{j=0}^{memory} w_j e^(−jω j dt).

    Parameters
    ----------
    alpha : float
        Order [-].
    dt : float
        Step [s].
    memory : int
        Number of past samples L of the sum.
    omega : array_like
        Angular frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        To compare with the exact (jω)^α.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    w = gl_weights(alpha, memory + 1)
    # Horner evaluation of the polynomial in z^-1 keeps memory O(len(omega)) for long memories
    z = np.exp(-1j * omega * dt)
    acc = np.zeros_like(z)
    for wj in w[::-1]:
        acc = acc * z + wj
    return acc * dt ** (-alpha)
