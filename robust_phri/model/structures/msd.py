"""Mass-spring-damper admittance, Y(s) = 1 / (m_F s + b_F + k_F / s)."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure
from .foac import power_law_rhp_zeros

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
    are counted by :meth:`rhp_impedance_zeros` (none for m_F, b_F, k_F > 0;
    any signs allowed).

    Cut-off frequency.  With k_F > 0 the DC gain of T_disp is
    1/(k_F/P(0) + k_e) instead of 1/k_e; the cut-off of
    :meth:`robust_phri.methods.metrics.DesignEvaluator.cutoff_hz` assumes the latter.

    >>> MassSpringDamper().impedance([1j], [2.0, 3.0, 4.0])
    array([3.-2.j])
    """

    name = "msd"
    description = "mass-spring-damper admittance 1/(m_F s + b_F + k_F/s)"
    is_affine = True
    has_impedance_terms = True
    has_impedance_zeros = True
    has_time_domain_form = True
    # coarser than the paper's IOAC grid: the third axis multiplies the size
    # (100 × 100 × 21 ≈ 2·10⁵ points by default)
    parameters = (
        Parameter("m_F", "kg", 0.2, 100.0, 1.0),
        Parameter("b_F", "N s/m", 0.001, 500.0, 5.0),
        Parameter("k_F", "N/m", 0.0, 500.0, 25.0),
    )

    def time_domain_form(self, params):
        return 1.0, float(params["m_F"]), float(params["b_F"]), float(params["k_F"])

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([s, np.ones_like(s), 1.0 / s])

    def impedance_terms(self, theta):
        """m_F s + b_F + k_F/s: coefficients (m_F, b_F, k_F), exponents (1, 0, −1)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return theta[:, :3].copy(), np.broadcast_to([1.0, 0.0, -1.0], (theta.shape[0], 3)).copy()

    def impedance_zeros(self, theta):
        """Roots of m_F s² + b_F s + k_F (k_F ≠ 0), or of m_F s + b_F (k_F = 0), NaN-padded, shape (n_sets, 2)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        m, b, k = theta[:, 0], theta[:, 1], theta[:, 2]
        out = np.full((theta.shape[0], 2), np.nan + 0j)
        with np.errstate(all="ignore"):
            quad = (m != 0) & (k != 0)
            disc = (b * b - 4.0 * m * k).astype(complex)
            sq = np.sqrt(disc)
            # cancellation-free: c = −(b + sign(b)√Δ)/2, roots c/m and k/c
            c = -0.5 * (b + np.where(b < 0, -1.0, 1.0) * sq)
            out[:, 0] = np.where(quad, c / m, np.where(m != 0, -b / np.where(m == 0, 1.0, m),
                                                          np.where(b != 0, -k / np.where(b == 0, 1.0, b), np.nan)))
            out[:, 1] = np.where(quad & (c != 0), k / c, np.where(quad, c / m, np.nan))
        return out

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """RHP zeros of Z_c = (m_F s² + b_F s + k_F)/s.

        k_F = 0: the IOAC's m_F s + b_F.  Otherwise the roots of
        q = m_F s² + b_F s + k_F (none at s = 0): for m_F = 0 the root
        −k_F/b_F (none when b_F = 0 too); for m_F ≠ 0 the product of the
        roots k_F/m_F and their sum −b_F/m_F decide (Routh): product < 0,
        one; product > 0, two when −b_F/m_F > 0, none when < 0, and a pair
        ±j√(k_F/m_F) on the imaginary axis when b_F = 0 (−1, marginal).

        Parameters
        ----------
        theta : array_like, shape (n_sets, 3)
        radii : (float, float), optional
            Count only zeros with r_min < |s| < r_max [rad/s].

        Returns
        -------
        ndarray of int, shape (n_sets,)
            0, 1 or 2; −1 where a zero is on the imaginary axis (or on a
            circle of ``radii``).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        m, b, k = theta[:, 0], theta[:, 1], theta[:, 2]
        with np.errstate(all="ignore"):
            # the roots of q (for the radii): a complex pair has |s|² = k/m; real roots
            # by the cancellation-free formula r1 = c/m, r2 = k/c, c = −(b + sign(b)√Δ)/2
            disc = b * b - 4.0 * m * k
            c = -0.5 * (b + np.where(b < 0, -1.0, 1.0) * np.sqrt(np.abs(disc)))
            pair = (disc < 0) & (m != 0)
            r1 = np.where(pair, np.sqrt(np.abs(k / m)), np.where(m != 0, c / m, -k / b))
            r2 = np.where(pair, np.sqrt(np.abs(k / m)) * (-b / m > 0), np.where(m != 0, k / c, np.nan))
            re1 = np.where(pair, -b / (2 * m), r1)
            re2 = np.where(pair, -b / (2 * m), r2)
            roots = np.stack([re1, re2], axis=1), np.stack([np.abs(r1), np.abs(r2)], axis=1)
        re, mod = roots
        # m_F = b_F = 0: Z_c = k_F/s has no zero at all
        rhp = (np.nan_to_num(re, nan=-1.0) > 0) & ~((m == 0) & (b == 0))[:, None]
        if radii is not None:
            inside = (mod > radii[0]) & (mod < radii[1])
            on_circle = rhp & ((mod == radii[0]) | (mod == radii[1]))
            count = np.sum(rhp & inside, axis=1)
            count = np.where(on_circle.any(axis=1), -1, count)
        else:
            count = np.sum(rhp, axis=1)
        # k_F = 0: Z_c = m_F s + b_F; b_F = 0 and k_F/m_F > 0: the pair ±j√(k_F/m_F)
        count = np.where(k == 0, power_law_rhp_zeros(m, b, 1.0, radii), count)
        count = np.where((k != 0) & (m != 0) & (b == 0) & (k / np.where(m == 0, 1.0, m) > 0), -1, count)
        return count.astype(int)
