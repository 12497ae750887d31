"""Fractional mass-spring-damper admittance, Y(s) = 1 / (m_F s^α + b_F + k_F / s), α a design variable."""

from __future__ import annotations

import numpy as np

from .base import Parameter, Structure
from .foac import fractional_power
from .foac_free_alpha import FOACFreeAlpha

__all__ = ["MSDFreeAlpha", "FractionalMSD"]

#: Orders α accepted by :class:`MSDFreeAlpha`: (0, 1], where Z_c has no zero
#: in the closed right half-plane for m_F, k_F ≥ 0, b_F > 0 (see its Notes).
MSD_ALPHA_RANGE = (0.0, 1.0)


class MSDFreeAlpha(Structure):
    """The mass-spring-damper admittance with a fractional mass term of free order: four parameters.

    Z_c(s; m_F, b_F, k_F, α) = m_F s^α + b_F + k_F / s on the principal
    branch of s^α.  It joins :class:`~robust_phri.model.structures.msd.MassSpringDamper`
    (α = 1) and :class:`~robust_phri.model.structures.foac_free_alpha.FOACFreeAlpha`
    (k_F = 0), and shows how the methods scale with the number of design
    variables (2: IOAC/FOAC, 3: msd or FOAC free α, 4: this one).  Z_c is not
    affine in θ (α), so the ε-constraint solver is SCP (:meth:`_jacobian` is
    analytic); at fixed α it is the affine :class:`FractionalMSD` in
    (m_F, b_F, k_F), so the metrics group designs by α and use the compiled
    kernel per group (:meth:`affine_sections`).

    Parameters (columns of θ)
    -------------------------
    m_F : kg s^(α-1)
        Virtual fractional mass (≥ 0).
    b_F : N s/m
        Virtual damper (> 0).
    k_F : N/m
        Virtual spring to the reference position (≥ 0).
    alpha : -
        Order of the mass term, in (0, 1].

    Notes
    -----
    Stability test.  Z_c = (m_F s^(α+1) + b_F s + k_F)/s.  For s = r e^(jφ)
    in the closed right half-plane, s ≠ 0, φ ∈ [−π/2, π/2]: the three terms
    have arguments (α+1)φ, φ and 0, all within [0, π] (φ > 0) or [−π, 0]
    (φ < 0) since α + 1 ≤ 2, and b_F s has an imaginary part of the sign of
    φ strictly; for φ = 0 all are ≥ 0 and b_F r > 0.  So the numerator has
    no zero there for m_F, k_F ≥ 0, b_F > 0 and 0 < α ≤ 1, and Z_c's pole
    at s = 0 cancels Z_eq's, as for msd: :meth:`rhp_impedance_zeros` is 0,
    and :meth:`impedance` refuses designs outside that set instead of
    returning a silently wrong stability verdict.

    >>> z = MSDFreeAlpha().impedance([1j], [2.0, 3.0, 4.0, 1.0])
    >>> np.allclose(z, [3.0 - 2.0j])
    True
    """

    name = "msd-free-alpha"
    description = "fractional mass-spring-damper admittance 1/(m_F s^alpha + b_F + k_F/s), alpha a design variable"
    has_impedance_terms = True
    has_time_domain_form = True
    has_affine_sections = True
    # coarse default grid: four axes multiply (40 × 40 × 11 × 10 ≈ 1.8·10⁵ points)
    parameters = (
        Parameter("m_F", "kg s^(alpha-1)", 0.2, 100.0, 2.5),
        Parameter("b_F", "N s/m", 0.001, 500.0, 12.5),
        Parameter("k_F", "N/m", 0.0, 500.0, 50.0),
        Parameter("alpha", "-", 0.1, 1.0, 0.1),
    )

    def time_domain_form(self, params):
        return float(params["alpha"]), float(params["m_F"]), float(params["b_F"]), float(params["k_F"])

    def label(self) -> str:
        return "MSD free α"

    @staticmethod
    def _check_design(theta: np.ndarray) -> None:
        lo, hi = MSD_ALPHA_RANGE
        checks = (("alpha", theta[:, 3], (theta[:, 3] > lo) & (theta[:, 3] <= hi), f"outside ({lo:g}, {hi:g}]"),
                  ("m_F", theta[:, 0], theta[:, 0] >= 0, "negative"),
                  ("b_F", theta[:, 1], theta[:, 1] > 0, "not positive"),
                  ("k_F", theta[:, 2], theta[:, 2] >= 0, "negative"))
        for name, value, ok, what in checks:
            if not np.all(ok):
                raise ValueError(f"structure 'msd-free-alpha': {name} = {float(value[~ok][0]):.15g} is {what}, "
                                 "where the stability test holds")

    def affine_sections(self, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Group designs by α, within which Z_c is affine in (m_F, b_F, k_F).

        Returns
        -------
        keys : ndarray, shape (n_keys,)
            The distinct α [-], for :meth:`section_structure`.
        inverse : ndarray of int, shape (n_sets,)
            Index into ``keys`` of each design.
        reduced : ndarray, shape (n_sets, 3)
            (m_F, b_F, k_F) of each design, FractionalMSD(α)'s parameters.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self._check_design(theta)
        keys, inverse = np.unique(theta[:, 3], return_inverse=True)
        return keys, inverse.ravel(), theta[:, :3]

    @staticmethod
    def section_structure(alpha: float) -> "FractionalMSD":
        """The fixed-order :class:`FractionalMSD` (α) of the designs with order ``alpha``."""
        return FractionalMSD(alpha=float(alpha))

    @staticmethod
    def section_bases(keys, s) -> tuple[np.ndarray, np.ndarray]:
        """Affine bases of many sections at once: row i is ``section_structure(keys[i]).affine_basis(s_i)``.

        One np.power call for every α (the values of FractionalMSD(α)'s basis),
        for the evaluator's fused small-batch path.

        Parameters
        ----------
        keys : array_like, shape (m,)
            α of each row [-].
        s : array_like of complex, shape (n_s,) or (m, n_s)
            The points, shared or one row per key [rad/s].

        Returns
        -------
        phi0 : ndarray of complex, shape (m, n_s)
        phi : ndarray of complex, shape (m, 3, n_s)
            Bases (s^α, 1, 1/s) of (m_F, b_F, k_F).
        """
        # FOAC free α's bases (s^α, 1), and the spring's 1/s
        phi0, phi2 = FOACFreeAlpha.section_bases(keys, s)
        phi = np.empty((phi2.shape[0], 3, phi2.shape[2]), dtype=complex)
        phi[:, :2] = phi2
        phi[:, 2] = 1.0 / np.broadcast_to(np.asarray(s, dtype=complex), phi0.shape)
        return phi0, phi

    def impedance_terms(self, theta):
        """m_F s^α + b_F + k_F/s: coefficients (m_F, b_F, k_F), exponents (α, 0, −1), α per row."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        n = theta.shape[0]
        return theta[:, :3].copy(), np.stack([theta[:, 3], np.zeros(n), -np.ones(n)], axis=1)

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """None in the accepted parameter set (see the Notes)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self._check_design(theta)
        return np.zeros(theta.shape[0], dtype=int)

    def _impedance(self, s, theta):
        self._check_design(theta)
        m, b, k, alpha = theta[:, 0:1], theta[:, 1:2], theta[:, 2:3], theta[:, 3:4]
        return m * fractional_power(s[None, :], alpha) + b + k / s[None, :]

    def _impedance_pairwise(self, s, theta):
        # Z_c(s_i; θ_i), one frequency per parameter set (ρ refinement), without the n × n block
        self._check_design(theta)
        return theta[:, 0] * fractional_power(s, theta[:, 3]) + theta[:, 1] + theta[:, 2] / s

    def _jacobian(self, s, theta):
        self._check_design(theta)
        m, alpha = theta[:, 0:1], theta[:, 3:4]
        s_a = fractional_power(s[None, :], alpha)
        with np.errstate(divide="ignore", invalid="ignore"):
            # d s^α / dα = s^α log s (principal log)
            d_alpha = np.where(s[None, :] == 0, 0.0, m * s_a * np.log(np.where(s == 0, 1.0, s))[None, :])
        jac = np.empty((theta.shape[0], 4, s.shape[0]), dtype=complex)
        jac[:, 0, :] = s_a
        jac[:, 1, :] = 1.0
        jac[:, 2, :] = 1.0 / s[None, :]
        jac[:, 3, :] = d_alpha
        return jac


class FractionalMSD(Structure):
    """Fractional mass-spring-damper of fixed order, Z_c = m_F s^α + b_F + k_F/s, affine in (m_F, b_F, k_F).

    The section of :class:`MSDFreeAlpha` at one α (its compiled evaluation
    path); usable on its own as ``type = "fmsd"`` with ``alpha`` set.  Its
    designs are those of :class:`MSDFreeAlpha`'s stability argument
    (m_F, k_F ≥ 0, b_F > 0, 0 < α ≤ 1: no RHP zero of Z_c).

    >>> z = FractionalMSD(alpha=1.0).impedance([1j], [2.0, 3.0, 4.0])
    >>> np.allclose(z, [3.0 - 2.0j])
    True
    """

    name = "fmsd"
    description = "fractional mass-spring-damper admittance 1/(m_F s^alpha + b_F + k_F/s) of fixed order alpha"
    is_affine = True
    has_impedance_terms = True
    has_time_domain_form = True
    parameters = MSDFreeAlpha.parameters[:3]

    def __init__(self, alpha: float) -> None:
        alpha = float(alpha)
        lo, hi = MSD_ALPHA_RANGE
        if not (lo < alpha <= hi):
            raise ValueError(f"alpha = {alpha!r} is outside ({lo:g}, {hi:g}], where the stability test holds")
        self.settings = {"alpha": alpha}

    @property
    def alpha(self) -> float:
        """Order of the mass term α [-]."""
        return self.settings["alpha"]

    def label(self) -> str:
        return f"MSD α={self.alpha:g}"

    def time_domain_form(self, params):
        return float(self.alpha), float(params["m_F"]), float(params["b_F"]), float(params["k_F"])

    def _with_alpha(self, theta) -> np.ndarray:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return np.column_stack([theta[:, :3], np.full(theta.shape[0], self.alpha)])

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([fractional_power(s, self.alpha), np.ones_like(s), 1.0 / s])

    def impedance_terms(self, theta):
        """m_F s^α + b_F + k_F/s: coefficients (m_F, b_F, k_F), exponents (α, 0, −1)."""
        return MSDFreeAlpha().impedance_terms(self._with_alpha(theta))

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """None in the accepted parameter set (:class:`MSDFreeAlpha`'s Notes); other designs are refused."""
        return MSDFreeAlpha().rhp_impedance_zeros(self._with_alpha(theta))

