"""FOAC with a free integration order, Y(s) = 1 / (m_F s^α + b_F), α a design variable."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure
from .foac import ALPHA_RANGE, FOAC, fractional_power, power_law_rhp_zero_pair, power_law_rhp_zeros

__all__ = ["FOACFreeAlpha"]


class FOACFreeAlpha(Structure):
    """Fractional-order admittance with the order α as a third design variable.

    Z_c(s; m_F, b_F, α) = m_F s^α + b_F on the principal branch of s^α
    (arg s in (-π, π]).  Z_c is not affine in θ = (m_F, b_F, α), so the
    metrics use the numpy path and the ε-constraint solver its generic
    (non-convex) formulation; :meth:`_jacobian` is analytic.  For fixed α,
    Z_c is FOAC(α)'s affine form in (m_F, b_F): :meth:`affine_sections` and
    :meth:`section_structure` let :class:`~robust_phri.methods.metrics.DesignEvaluator`
    evaluate the designs of each distinct α with the compiled affine kernel.

    Parameters (columns of θ)
    -------------------------
    m_F : kg s^(α-1)
        Virtual fractional mass.  Its unit depends on α: kg for α = 1,
        N s/m (a damper) for α → 0.
    b_F : N s/m
        Virtual damper.
    alpha : -
        Integration order, strictly inside ``ALPHA_RANGE`` = (0, 2).  There
        the right-half-plane zeros of m_F s^α + b_F are counted exactly
        (:meth:`rhp_impedance_zeros`: one iff m_F b_F < 0, none on the
        imaginary axis unless b_F = 0), as the argument-principle test of
        :mod:`robust_phri.model.stability` needs.  :meth:`impedance` rejects
        α outside that interval instead of returning a silently wrong
        stability verdict.

    Notes
    -----
    The default grid is coarser in m_F and b_F than the paper's FOAC grid
    (Sec. III-E, steps 0.1 and 1) because the third axis multiplies the
    number of points: 100 × 100 × 20 = 2·10⁵ points by default.  A problem
    file can refine any range.

    >>> z = FOACFreeAlpha().impedance([1j], [2.0, 3.0, 1.0])
    >>> np.allclose(z, [3.0 + 2.0j])
    True
    """

    name = "foac-free-alpha"
    description = "fractional-order admittance 1/(m_F s^alpha + b_F), alpha a design variable"
    has_impedance_terms = True
    has_time_domain_form = True
    has_affine_sections = True
    parameters = (
        Parameter("m_F", "kg s^(alpha-1)", 0.2, 100.0, 1.0),
        Parameter("b_F", "N s/m", 0.001, 500.0, 5.0),
        Parameter("alpha", "-", 0.05, 1.0, 0.05),
    )

    def time_domain_form(self, params):
        return float(params["alpha"]), float(params["m_F"]), float(params["b_F"]), 0.0

    def label(self) -> str:
        return "FOAC free α"

    @staticmethod
    def _check_alpha(alpha: np.ndarray) -> None:
        lo, hi = ALPHA_RANGE
        bad = ~((alpha > lo) & (alpha < hi))
        if np.any(bad):
            raise ValueError(
                f"structure 'foac-free-alpha': alpha = {float(alpha[bad][0]):.15g} is outside "
                f"({lo:g}, {hi:g}), where the stability test holds"
            )

    def affine_sections(self, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Group designs by α, within which Z_c is affine in (m_F, b_F).

        Parameters
        ----------
        theta : array_like, shape (n_sets, 3)
            (m_F, b_F, α) [kg s^(α-1), N s/m, -].

        Returns
        -------
        keys : ndarray, shape (n_keys,)
            The distinct α [-], for :meth:`section_structure`.
        inverse : ndarray of int, shape (n_sets,)
            Index into ``keys`` of each design.
        reduced : ndarray, shape (n_sets, 2)
            (m_F, b_F) of each design, FOAC(α)'s parameters.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self._check_alpha(theta[:, 2])
        keys, inverse = np.unique(theta[:, 2], return_inverse=True)
        return keys, inverse.ravel(), theta[:, :2]

    @staticmethod
    def section_structure(alpha: float) -> FOAC:
        """The fixed-order FOAC(α) of the designs with order ``alpha``.

        Parameters
        ----------
        alpha : float
            Integration order α, a key of :meth:`affine_sections` [-].

        Returns
        -------
        FOAC
            Z_c = m_F s^α + b_F, affine in its parameters (m_F, b_F).
        """
        return FOAC(alpha=float(alpha))

    @staticmethod
    def section_bases(keys, s) -> tuple[np.ndarray, np.ndarray]:
        """Affine bases of many sections at once: row i is ``section_structure(keys[i]).affine_basis(s_i)``.

        One np.power call for every α (the same values as FOAC(α)'s basis,
        computed α by α), so a batch of designs with their own α pays no
        per-α Python work.

        Parameters
        ----------
        keys : array_like, shape (m,)
            α of each row [-].
        s : array_like of complex, shape (n_s,) or (m, n_s)
            The points, shared or one row per key [rad/s].

        Returns
        -------
        phi0 : ndarray of complex, shape (m, n_s)
        phi : ndarray of complex, shape (m, 2, n_s)
            Bases (s^α, 1) of (m_F, b_F).
        """
        keys = np.asarray(keys, dtype=float)
        s = np.asarray(s, dtype=complex)
        shape = (keys.shape[0], s.shape[-1])
        phi = np.empty((shape[0], 2, shape[1]), dtype=complex)
        phi[:, 0] = fractional_power(np.broadcast_to(s, shape), keys[:, None])
        phi[:, 1] = 1.0
        return np.zeros(shape, dtype=complex), phi

    def impedance_terms(self, theta):
        """m_F s^α + b_F: coefficients (m_F, b_F), exponents (α, 0), α per row."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return theta[:, :2].copy(), np.stack([theta[:, 2], np.zeros(theta.shape[0])], axis=1)

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """RHP zeros of m_F s^α + b_F, α per row (:func:`~robust_phri.model.structures.foac.power_law_rhp_zeros`)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self._check_alpha(theta[:, 2])
        return power_law_rhp_zeros(theta[:, 0], theta[:, 1], theta[:, 2], radii)

    def rhp_impedance_zero_pair(self, theta, radii):
        """(:meth:`rhp_impedance_zeros` of ``theta``, the same within ``radii``) in one pass."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self._check_alpha(theta[:, 2])
        return power_law_rhp_zero_pair(theta[:, 0], theta[:, 1], theta[:, 2], radii)

    def _impedance(self, s, theta):
        m, b, alpha = theta[:, 0:1], theta[:, 1:2], theta[:, 2:3]
        self._check_alpha(alpha)
        # s[None, :] ** alpha[:, None] broadcasts one α per parameter set
        return m * fractional_power(s[None, :], alpha) + b

    def _impedance_pairwise(self, s, theta):
        # Z_c(s_i; θ_i), one frequency per parameter set (ρ refinement), without the n × n block
        self._check_alpha(theta[:, 2])
        return theta[:, 0] * fractional_power(s, theta[:, 2]) + theta[:, 1]

    def _jacobian(self, s, theta):
        m, alpha = theta[:, 0:1], theta[:, 2:3]
        self._check_alpha(alpha)
        s_a = fractional_power(s[None, :], alpha)
        with np.errstate(divide="ignore", invalid="ignore"):
            # d s^α / dα = s^α log s (principal log); its limit at s = 0 is 0 for α > 0
            d_alpha = np.where(s[None, :] == 0, 0.0, m * s_a * np.log(np.where(s == 0, 1.0, s))[None, :])
        jac = np.empty((theta.shape[0], 3, s.shape[0]), dtype=complex)
        jac[:, 0, :] = s_a
        jac[:, 1, :] = 1.0
        jac[:, 2, :] = d_alpha
        return jac
