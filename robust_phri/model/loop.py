"""The loop model: robot velocity loop G(s), force filter H(s), and the loop transfer.

L(s) = G(s) Y(s) H(s) Z_eq(s),  Y = 1/Z_c,  S = 1/(1 + L)
(Aydin et al. 2020, eq. 1 and Sec. III-D).  Only the product P = G H enters
the metrics, so the functions here take the plant P and the controller
impedance Z_c separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Allowed range of |P(s)| on the contour and on the cost grid, for a transfer-function
#: plant and for frequency-response data alike (beyond it ρ and C overflow).
PLANT_RESPONSE_LIMITS = (1e-100, 1e100)

__all__ = ["DelayedTransferFunction", "Plant", "equivalent_impedance", "loop_transfer"]


@dataclass(frozen=True)
class DelayedTransferFunction:
    """Rational transfer function with an input delay, num(s)/den(s) · e^(−T s).

    Parameters
    ----------
    num, den : tuple of float
        Polynomial coefficients, highest power first.
    delay : float
        Dead time T [s], ≥ 0.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    delay: float = 0.0

    def __call__(self, s) -> np.ndarray:
        """Frequency response at complex ``s`` [rad/s], same shape as ``s``."""
        s = np.asarray(s, dtype=complex)
        out = np.polyval(self.num, s) / np.polyval(self.den, s)
        if self.delay:
            out = out * np.exp(-self.delay * s)
        return out

    @property
    def relative_degree(self) -> int:
        """deg(den) − deg(num), leading zeros ignored."""
        return len(np.trim_zeros(self.den, "f")) - len(np.trim_zeros(self.num, "f"))

    def poles(self) -> np.ndarray:
        """Poles of the rational part."""
        return np.roots(np.trim_zeros(np.asarray(self.den, dtype=float), "f"))

    def rhp_poles(self) -> int:
        """Number of poles in the open right half-plane."""
        return int(np.sum(self.poles().real > 0))

    def dc_gain(self) -> float:
        """Value at s = 0 (inf for a pole at the origin)."""
        d = np.polyval(self.den, 0.0)
        return float(np.polyval(self.num, 0.0) / d) if d != 0 else float("inf")


@dataclass(frozen=True)
class Plant:
    """The robot velocity loop G and the force filter H; P = G H.

    Parameters
    ----------
    G : DelayedTransferFunction
        Closed velocity loop of the robot, v / v_ref [-].
    H : DelayedTransferFunction
        Force-measurement filter [-].
    """

    G: DelayedTransferFunction
    H: DelayedTransferFunction

    def __call__(self, s) -> np.ndarray:
        """P(s) = G(s) H(s) at complex ``s`` [rad/s]."""
        return self.G(s) * self.H(s)

    def rhp_poles(self) -> int:
        """Open-loop right-half-plane poles of P, counted by the stability test."""
        return self.G.rhp_poles() + self.H.rhp_poles()


def equivalent_impedance(s, m_eq, b_eq, k_eq) -> np.ndarray:
    """Z_eq(s) = (m_eq s² + b_eq s + k_eq) / s [N s/m].

    ``s`` has shape (n_s,); ``m_eq``, ``b_eq``, ``k_eq`` [kg, N s/m, N/m] are
    scalars or arrays of shape (n_corners,), giving shape (n_corners, n_s).
    """
    s = np.asarray(s, dtype=complex)
    m, b, k = (np.asarray(x, dtype=float)[..., None] for x in (m_eq, b_eq, k_eq))
    return m * s + b + k / s


def loop_transfer(plant_response, z_c, z_eq) -> np.ndarray:
    """L = P Z_eq / Z_c, broadcasting the three frequency responses."""
    return plant_response * z_eq / z_c
