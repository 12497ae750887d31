"""The implemented controller as a structure: the sampled-data loop seen from the continuous plant.

Sampled-data approximation.  The force is sampled every T, filtered by
Y_d and the result held (zero-order hold) and delayed by d periods; from the
continuous plant's side this is, keeping only the fundamental of the
sampler's spectrum (aliases dropped),

    Y_eq(s) = Y_d(e^{sT}) · (1 − e^{−sT})/(sT) · e^{−d s T},

(``hold="in_plant"``: the plant's measured dead time already holds the
hold's mean delay T/2 and the sampler, Y_eq(s) = Y_d(e^{sT}) e^{−d s T}),
which is exact for the response to inputs below the Nyquist frequency π/T
whose aliases the loop attenuates (here: the force filter H and the
robot's velocity loop G roll off well below π/T), and is only an
approximation near and above π/T.  ρ, C and the argument-principle
stability test of :class:`~robust_phri.methods.metrics.DesignEvaluator`
then run unchanged on Z_eq = 1/Y_eq.
"""

from __future__ import annotations

import numpy as np

from ...model.structures.base import Structure
from .filters import DiscreteFilter, unstable_pole_count

__all__ = ["HOLDS", "ImplementedController", "hold_response"]

#: Hold models: the zero-order hold added to the loop, or already inside the plant's dead time.
HOLDS = ("zoh", "in_plant")


def hold_response(s, sample_time: float, delay_samples: int = 0) -> np.ndarray:
    """(1 − e^{−sT})/(sT) · e^{−d s T} at complex ``s`` [rad/s] (sampler 1/T times zero-order hold)."""
    s = np.asarray(s, dtype=complex)
    x = s * sample_time
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.where(np.abs(x) < 1e-8, 1.0 - x / 2.0, -np.expm1(-x) / np.where(x == 0, 1.0, x))
    return h * np.exp(-delay_samples * x)


class ImplementedController(Structure):
    """Z_eq(s) = 1/Y_eq(s) of a discrete filter with hold and delay; no design parameters (θ of width 0).

    Parameters
    ----------
    filt : DiscreteFilter
    delay_samples : int
        Computation delay d [periods].
    hold : {"zoh", "in_plant"}
        Add the zero-order hold, or take it to be part of the plant's
        identified dead time (then it is not counted twice).
    """

    name = "implemented"
    description = "discrete controller with zero-order hold (sampled-data approximation)"
    parameters = ()

    def __init__(self, filt: DiscreteFilter, delay_samples: int = 0, hold: str = "zoh") -> None:
        super().__init__()
        if hold not in HOLDS:
            raise ValueError(f"hold: must be one of {', '.join(HOLDS)} (got {hold!r})")
        self.filter = filt
        self.delay_samples = int(delay_samples)
        self.hold = hold
        self._unstable = unstable_pole_count(filt)

    def admittance(self, s) -> np.ndarray:
        """Y_eq(s) [m/(N s)]."""
        T = self.filter.sample_time
        if self.hold == "in_plant":
            return self.filter.response(s) * np.exp(-self.delay_samples * T * np.asarray(s, dtype=complex))
        return self.filter.response(s) * hold_response(s, T, self.delay_samples)

    def _impedance(self, s, theta):
        with np.errstate(divide="ignore", invalid="ignore"):
            z = 1.0 / self.admittance(s)
        # a zero of the hold (ω = 2πk/T exactly): no feedback there, |Z| huge
        z = np.where(np.isfinite(z), z, 1e300)
        return np.broadcast_to(z, (theta.shape[0], s.shape[0]))

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """RHP poles of Y_eq: each pole z_p of Y_d with |z_p| > 1 at s = (ln z_p + 2πjk)/T.

        Only the copies with |Im s| below the radius the contour reaches
        count (with ``radii``: r_min < |s| < r_max); −1 (marginal) where a
        pole lies on the unit circle.
        """
        n = np.atleast_2d(np.asarray(theta, dtype=float)).shape[0]
        count, decided = self._unstable
        if not decided:
            return np.full(n, -1)
        if count == 0:
            return np.zeros(n, dtype=int)
        T = self.filter.sample_time
        r_lo, r_hi = radii if radii is not None else (0.0, 2 * np.pi * 1e4)
        total = 0
        for p in self.filter.poles():
            if abs(p) <= 1.0:
                continue
            k = np.arange(-int(r_hi * T / (2 * np.pi)) - 2, int(r_hi * T / (2 * np.pi)) + 3)
            s = (np.log(complex(p)) + 2j * np.pi * k) / T
            total += int(np.sum((np.abs(s) > r_lo) & (np.abs(s) < r_hi)))
        return np.full(n, total)
