"""Fractional-order admittance controller (FOAC), Y(s) = 1 / (m_F s^α + b_F)."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure

__all__ = ["FOAC", "fractional_power", "power_law_rhp_zeros", "power_law_rhp_zero_pair"]

#: α range in which the argument-principle test of robust_phri is valid:
#: for 0 < α < 2 the zeros of m_F s^α + b_F are counted exactly by
#: :func:`power_law_rhp_zeros` (none for m_F b_F > 0, so Y adds no unstable
#: open-loop pole) and none lies on the imaginary axis except s = 0 for b_F = 0.
ALPHA_RANGE = (0.0, 2.0)


def power_law_rhp_zeros(m, b, alpha, radii=None) -> np.ndarray:
    """Zeros of m s^α + b (principal branch, 0 < α < 2) in the open right half-plane.

    s^α = −b/m needs α arg s = arg(−b/m) + 2πk with |arg s| < π.  For
    m b < 0 (arg 0) only k = 0 fits: one zero, s = |b/m|^(1/α) > 0.  For
    m b > 0 (arg π) the candidates have |arg s| = π/α·|2k + 1| ≥ π/α > π/2
    (α < 2): in the left half-plane or off the principal sheet.  b = 0 puts
    the zero at s = 0, outside the open half-plane (the contour's
    indentation passes to its right): none; m = b = 0 makes Z_c ≡ 0: −1.
    m = 0, b ≠ 0 is a constant: no zero.

    Parameters
    ----------
    m, b : array_like, shape (n,)
        m_F [kg s^(α-1)] and b_F [N s/m].
    alpha : float or array_like of shape (n,)
        Order α, 0 < α < 2 [-].
    radii : (float, float), optional
        Count only zeros with r_min < |s| < r_max [rad/s]; a zero on either
        circle gives −1.

    Returns
    -------
    ndarray of int, shape (n,)
        0 or 1; −1 where Z_c ≡ 0 or a zero is on a circle of ``radii``.
    """
    total, inner = _power_law_counts(m, b, alpha, radii)
    return total if radii is None else inner


def power_law_rhp_zero_pair(m, b, alpha, radii) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`power_law_rhp_zeros` without ``radii``, with ``radii``) in one pass (the evaluator needs both)."""
    return _power_law_counts(m, b, alpha, radii)


def _power_law_counts(m, b, alpha, radii):
    """The counts of :func:`power_law_rhp_zeros` in the whole half-plane and within ``radii`` (None without)."""
    # (no np.broadcast_arrays: the elementwise operations broadcast, and it cost a third of the call)
    m, b, alpha = (np.asarray(x, dtype=float) for x in (m, b, alpha))
    neg = (m * b) < 0
    count = neg.astype(int)
    b0 = b == 0
    dead = b0 & (m == 0)
    total = _widen(np.where(dead, -1, np.where(b0, 0, count)), alpha)
    if radii is None:
        return total, None
    if not neg.any():  # the radii only move the zeros of m b < 0 (the common case: no logarithms)
        return total, total.copy()
    with np.errstate(all="ignore"):
        # compare in logs: |b/m|^(1/α) over- or underflows for tiny α
        log_r = (np.log(np.abs(b)) - np.log(np.abs(m))) / alpha
    lo, hi = np.log(radii[0]), np.log(radii[1])
    count = np.where(neg & ~((log_r > lo) & (log_r < hi)), 0, count)
    count = np.where(neg & ((log_r == lo) | (log_r == hi)), -1, count)
    return total, _widen(np.where(dead, -1, np.where(b0, 0, count)), alpha)


def _widen(count: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``count`` with one entry per α where α is an array and m, b are scalars."""
    if count.shape != alpha.shape and alpha.ndim:
        return np.broadcast_to(count, np.broadcast_shapes(count.shape, alpha.shape)).copy()
    return count


def fractional_power(s: np.ndarray, alpha: float) -> np.ndarray:
    """s^α on the principal branch (arg s in (-π, π]), exact, no approximation."""
    s = np.asarray(s, dtype=complex)
    return np.power(s, alpha)


class FOAC(Structure):
    """Fractional-order admittance with fixed integration order α.

    Z_c(s) = m_F s^α + b_F on the principal branch, affine in θ = (m_F, b_F)
    with basis (s^α, 1).  The paper studies 0 < α ≤ 1; robust_phri accepts
    0 < α < 2, where its stability test holds (see ``ALPHA_RANGE``).  m_F is
    in kg s^(α-1).

    Parameters
    ----------
    alpha : float
        Integration order α, 0 < α < 2 [-].

    >>> FOAC(alpha=1.0).impedance([1j], [2.0, 3.0])
    array([3.+2.j])
    """

    name = "foac"
    description = "fractional-order admittance 1/(m_F s^alpha + b_F), alpha fixed"
    is_affine = True
    has_impedance_terms = True
    has_time_domain_form = True
    parameters = (
        Parameter("m_F", "kg s^(alpha-1)", 0.2, 100.0, 0.1),
        Parameter("b_F", "N s/m", 0.001, 500.0, 1.0),
    )

    def __init__(self, alpha: float) -> None:
        alpha = float(alpha)
        lo, hi = ALPHA_RANGE
        if not (lo < alpha < hi):
            raise ValueError(f"alpha = {alpha!r} is outside ({lo:g}, {hi:g}), where the stability test holds")
        self.settings = {"alpha": alpha}

    @property
    def alpha(self) -> float:
        """Integration order α [-]."""
        return self.settings["alpha"]

    def label(self) -> str:
        return f"FOAC α={self.alpha:g}" if self.alpha != 1.0 else "FOAC α=1"

    def time_domain_form(self, params):
        return float(self.alpha), float(params["m_F"]), float(params["b_F"]), 0.0

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([fractional_power(s, self.alpha), np.ones_like(s)])

    def impedance_terms(self, theta):
        """m_F s^α + b_F: coefficients (m_F, b_F), exponents (α, 0)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        expo = np.zeros((theta.shape[0], 2))
        expo[:, 0] = self.alpha
        return theta[:, :2].copy(), expo

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """RHP zeros of m_F s^α + b_F (:func:`power_law_rhp_zeros`): one iff m_F b_F < 0, none for b_F = 0."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return power_law_rhp_zeros(theta[:, 0], theta[:, 1], self.alpha, radii)

    def rhp_impedance_zero_pair(self, theta, radii):
        """(:meth:`rhp_impedance_zeros` of ``theta``, the same within ``radii``) in one pass."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return power_law_rhp_zero_pair(theta[:, 0], theta[:, 1], self.alpha, radii)
