"""The transparency cost C (Aydin et al. 2020, eq. 6–7), written once.

C = Σ_k W(ω_k) log_base(|ΔZ(jω_k)| / Z_ref),  |ΔZ| = 1/|G Y H| = |Z_c| / |P|,
on a log-spaced grid, W = |B(jω)| of an analog Butterworth low-pass.
:class:`~robust_phri.methods.metrics.evaluator.DesignEvaluator` and the
ε-constraint solver both take C from :func:`cost_terms` and :func:`cost_from_terms`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TransparencySettings", "butterworth_weight", "transparency_cost", "cost_terms", "cost_from_terms",
           "weighted_log_sum"]


@dataclass(frozen=True)
class TransparencySettings:
    """Settings of the transparency cost C.

    Parameters
    ----------
    f_min_hz, f_max_hz : float
        Range of the cost's log-spaced grid [Hz] (paper: 0.01–30 Hz).
    n_points : int
        Number of grid points (the paper does not state it).
    log_base : float
        Base of the logarithm (``math.e`` for the natural log).
    z_ref : float
        Reference impedance that makes the log argument dimensionless [N s/m].
    weight_order : int
        Order of the Butterworth weighting (paper: 5).
    weight_cutoff_hz : float
        Its cut-off frequency [Hz] (paper: 5 Hz).
    """

    f_min_hz: float = 0.01
    f_max_hz: float = 30.0
    n_points: int = 21
    log_base: float = math.e
    z_ref: float = 1.0
    weight_order: int = 5
    weight_cutoff_hz: float = 5.0

    def hz(self) -> np.ndarray:
        """Cost grid [Hz]."""
        return np.logspace(math.log10(self.f_min_hz), math.log10(self.f_max_hz), self.n_points)

    def omega(self) -> np.ndarray:
        """Cost grid [rad/s]."""
        return 2 * np.pi * self.hz()

    def weights(self) -> np.ndarray:
        """W(ω_k) on the cost grid [-]."""
        return butterworth_weight(self.hz(), self.weight_order, self.weight_cutoff_hz)


def butterworth_weight(f_hz, order: int, cutoff_hz: float) -> np.ndarray:
    """|B(j 2π f)| of an analog Butterworth low-pass, 1/sqrt(1 + (f/f_c)^(2n)) [-]."""
    return 1.0 / np.sqrt(1.0 + (np.asarray(f_hz, dtype=float) / cutoff_hz) ** (2 * order))


def transparency_cost(z_c_abs: np.ndarray, p_abs: np.ndarray, settings: TransparencySettings) -> np.ndarray:
    """C from |Z_c| of shape (n_sets, n_points) and |P| of shape (n_points,).

    Returns
    -------
    ndarray, shape (n_sets,)
        Σ_k W_k log_base(|Z_c| / (|P| Z_ref)) [-].
    """
    return cost_from_terms(z_c_abs, cost_terms(p_abs, settings))


def cost_terms(p_abs: np.ndarray, settings: TransparencySettings) -> tuple[np.ndarray, np.ndarray, float]:
    """The θ-independent parts of C: (W_k, Σ_k W_k ln(|P_k| Z_ref), ln base).

    Computed once per plant and settings; :func:`cost_from_terms` adds the θ part.
    """
    w = settings.weights()
    return w, weighted_log_sum(p_abs * settings.z_ref, w), math.log(settings.log_base)


def cost_from_terms(z_c_abs: np.ndarray, terms: tuple[np.ndarray, np.ndarray, float]) -> np.ndarray:
    """C of |Z_c| (n_sets, n_points) from the :func:`cost_terms` of its plant and settings [-]."""
    w, offset, ln_base = terms
    return (weighted_log_sum(z_c_abs, w) - offset) / ln_base


def weighted_log_sum(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Σ_k w_k ln x[..., k], summed in the order k = 0, 1, … [-].

    Not ``np.log(x) @ w``: BLAS splits a matrix product across its threads,
    and the rounding of the sum then depends on the thread count (C differed
    by 1.4e-14 between OPENBLAS_NUM_THREADS=1 and 2).  The fixed order makes
    C bit-identical however many threads BLAS or numba use, locally or on Dask.
    """
    lx = np.log(x)
    acc = lx[..., 0] * w[0]
    for k in range(1, w.shape[0]):  # over the few cost frequencies, vectorised over designs
        acc += lx[..., k] * w[k]
    return acc
