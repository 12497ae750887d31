"""The controller-structure interface.

A *structure* is a family of admittance controllers Y(s; θ) = 1 / Z_c(s; θ)
with a few real design parameters θ.  Everything in robust_phri (evaluation,
grid scans, ε-constraint fronts, reports) talks to a structure only through
this interface, so a third-party package can add one without touching the
core: subclass :class:`Structure`, implement :meth:`Structure._impedance`
and declare it under the entry-point group ``robust_phri.structures``.

Capabilities
------------
What a structure offers beyond Z_c is declared by class attributes, not
inferred from its methods: :attr:`Structure.is_affine` (``_affine_basis``),
``has_impedance_terms``, ``has_impedance_zeros``, ``has_time_domain_form``
and ``has_affine_sections``.  A class that declares a capability without
its method, or overrides the method without declaring it, is refused when
the class is created (:class:`TypeError`), so the two cannot disagree.

Shape conventions
-----------------
``s``
    complex array of shape ``(n_s,)`` (any point of the closed right
    half-plane; the metrics use ``s = jω``).
``theta``
    real array of shape ``(n_sets, n_params)``, columns in the order of
    :attr:`Structure.param_names`.  A 1-D ``theta`` of shape ``(n_params,)``
    is one parameter set.
result
    complex array of shape ``(n_sets, n_s)`` (``(n_s,)`` for a 1-D theta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar, Mapping

import numpy as np

__all__ = ["Parameter", "Structure", "AffineBasis"]


@dataclass(frozen=True)
class Parameter:
    """One design parameter of a structure and its search range.

    Parameters
    ----------
    name : str
        Name used in problem files and DataFrame columns (``m_F``, ``b_F``).
    unit : str
        Physical unit, e.g. ``"N s/m"``.
    lower, upper : float
        Bounds of the search range [unit].
    step : float
        Grid step [unit] for ``spacing="linear"``; ratio between neighbours
        (> 1) for ``spacing="log"``.
    spacing : {"linear", "log"}
        How the grid scan discretises the range.
    """

    name: str
    unit: str
    lower: float
    upper: float
    step: float
    spacing: str = "linear"

    def grid(self) -> np.ndarray:
        """Grid values of this parameter, ``lower`` first, never above ``upper``."""
        if self.spacing == "log":
            n = int(math.floor(math.log(self.upper / self.lower) / math.log(self.step) + 1e-9)) + 1
            return self.lower * self.step ** np.arange(n)
        n = int(math.floor((self.upper - self.lower) / self.step + 1e-9)) + 1
        # rounding removes the representation noise of lower + k*step (0.30000000000000004)
        return np.round(self.lower + self.step * np.arange(n), 12)

    def with_range(self, **changes) -> "Parameter":
        """A copy with some of ``lower``, ``upper``, ``step``, ``spacing`` replaced."""
        return replace(self, **changes)


@dataclass(frozen=True)
class AffineBasis:
    """Z_c(s; θ) = phi0(s) + Σ_i θ_i phi[i](s).

    Attributes
    ----------
    phi0 : ndarray, shape (n_s,)
        Constant part [N s/m].
    phi : ndarray, shape (n_params, n_s)
        Basis functions, one row per parameter [N s/m per parameter unit].
    """

    phi0: np.ndarray
    phi: np.ndarray

    def impedance(self, theta: np.ndarray) -> np.ndarray:
        """Evaluate the affine form for ``theta`` of shape (n_sets, n_params)."""
        return self.phi0[None, :] + np.asarray(theta, dtype=float) @ self.phi


class Structure:
    """Base class of controller structures (template method).

    Subclasses set the class attributes and implement :meth:`_impedance`;
    they may also implement :meth:`_affine_basis` (exact convex-concave
    ε-constraint formulation; declare ``is_affine = True``), :meth:`_jacobian`
    and :meth:`rhp_impedance_zeros` (open-loop RHP poles of Y).

    Attributes
    ----------
    name : str
        Registry name (``"ioac"``, ``"foac"``).
    parameters : tuple of Parameter
        Design parameters with their default search ranges.
    is_affine : bool
        Z_c = φ0 + Σ θ_i φ_i is given by :meth:`_affine_basis` (compiled scan
        kernel, exact ε-constraint formulation).
    has_impedance_terms, has_impedance_zeros : bool
        :meth:`impedance_terms` / :meth:`impedance_zeros` give Z_c as a sum of
        powers of s / its zeros (exact low-frequency stability verdicts).
    has_time_domain_form : bool
        :meth:`time_domain_form` gives the simulator's form of Z_c.
    has_affine_sections : bool
        The structure has ``affine_sections(theta)`` (affine within groups of
        designs, e.g. fixed α).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    parameters: tuple[Parameter, ...] = ()
    is_affine: ClassVar[bool] = False
    has_impedance_terms: ClassVar[bool] = False
    has_impedance_zeros: ClassVar[bool] = False
    has_time_domain_form: ClassVar[bool] = False
    has_affine_sections: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        for flag, method in _CAPABILITIES.items():
            given = getattr(cls, method, None) is not getattr(Structure, method, None)
            if bool(getattr(cls, flag)) != given:
                raise TypeError(
                    f"structure class {cls.__name__}: {flag} = {getattr(cls, flag)!r} but it "
                    f"{'overrides' if given else 'does not define'} {method}; declare the capability "
                    "together with its method"
                )

    def __init__(self, **settings: float) -> None:
        if settings:
            raise TypeError(f"structure {self.name!r} takes no settings, got {sorted(settings)}")
        self.settings: Mapping[str, float] = {}

    # ------------------------------------------------------------------ public
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the design parameters, in column order."""
        return tuple(p.name for p in self.parameters)

    def time_domain_form(self, params: Mapping[str, float]) -> tuple[float, float, float, float]:
        """(α, m_F, b_F, k_F) of Z_c = m_F s^α + b_F + k_F/s, the form the time-domain simulator runs.

        Structures with a time-domain model override it and declare
        ``has_time_domain_form = True``; the base raises.

        Raises
        ------
        ValueError
            The structure has no time-domain model.
        KeyError
            A parameter is missing from ``params``.
        """
        raise ValueError(f"structure {self.name!r} ({type(self).__name__}) has no time-domain model "
                         "(supported: Z_c = m_F s^alpha + b_F (+ k_F/s))")

    def label(self) -> str:
        """Short human-readable name with the fixed settings, for plots and tables."""
        if not self.settings:
            return self.name
        extra = ", ".join(f"{k}={v:g}" for k, v in self.settings.items())
        return f"{self.name} ({extra})"

    def impedance(self, s, theta) -> np.ndarray:
        """Controller impedance Z_c(s; θ) = 1 / Y(s; θ) [N s/m].

        Parameters
        ----------
        s : array_like of complex, shape (n_s,)
            Laplace variable [rad/s].
        theta : array_like, shape (n_sets, n_params) or (n_params,)
            Parameter sets, columns as :attr:`param_names`.

        Returns
        -------
        ndarray of complex, shape (n_sets, n_s) or (n_s,)
        """
        s, theta2, squeeze = self._check(s, theta)
        out = np.asarray(self._impedance(s, theta2), dtype=complex)
        if out.shape != (theta2.shape[0], s.shape[0]):
            raise ValueError(
                f"structure {self.name!r}: _impedance returned shape {out.shape}, "
                f"expected {(theta2.shape[0], s.shape[0])}"
            )
        return out[0] if squeeze else out

    def affine_basis(self, s) -> AffineBasis | None:
        """Basis functions of the affine form at ``s``, or None when not affine."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        basis = self._affine_basis(s)
        if basis is None:
            return None
        phi0 = np.broadcast_to(np.asarray(basis[0], dtype=complex), s.shape).copy()
        phi = np.asarray(basis[1], dtype=complex).reshape(len(self.parameters), s.shape[0])
        return AffineBasis(phi0, phi)

    def jacobian(self, s, theta) -> np.ndarray:
        """∂Z_c/∂θ at ``theta`` [N s/m per parameter unit].

        Returns
        -------
        ndarray of complex, shape (n_sets, n_params, n_s)
            Exact for affine structures and for structures that implement
            :meth:`_jacobian`; central finite differences otherwise.
        """
        s, theta2, squeeze = self._check(s, theta)
        basis = self._affine_basis(s)
        if basis is not None:
            phi = np.asarray(basis[1], dtype=complex).reshape(len(self.parameters), s.shape[0])
            jac = np.broadcast_to(phi, (theta2.shape[0],) + phi.shape).copy()
        else:
            jac = self._jacobian(s, theta2)
            if jac is None:
                jac = self._finite_difference_jacobian(s, theta2)
        return jac[0] if squeeze else jac

    def impedance_pairwise(self, s, theta) -> np.ndarray:
        """Z_c(s_i; θ_i) for paired rows: ``s`` shape (n,), ``theta`` shape (n, n_params) → (n,).

        Used to refine ρ at a different frequency for every parameter set.
        Affine structures use their basis; others evaluate small diagonal
        blocks of :meth:`_impedance` unless they override
        :meth:`_impedance_pairwise`.
        """
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape != (s.shape[0], len(self.parameters)):
            raise ValueError(f"structure {self.name!r}: pairwise theta shape {theta.shape} does not match s {s.shape}")
        basis = self._affine_basis(s)
        if basis is not None:
            phi = np.asarray(basis[1], dtype=complex).reshape(len(self.parameters), s.shape[0])
            return np.asarray(basis[0], dtype=complex) + np.einsum("ij,ji->i", theta, phi)
        out = self._impedance_pairwise(s, theta)
        if out is not None:
            return np.asarray(out, dtype=complex)
        res = np.empty(s.shape[0], dtype=complex)
        block = 64
        for i in range(0, s.shape[0], block):
            res[i : i + block] = np.diagonal(self._impedance(s[i : i + block], theta[i : i + block]))
        return res

    def _impedance_pairwise(self, s: np.ndarray, theta: np.ndarray):
        """Optional vectorised Z_c(s_i; θ_i), shape (n,); None to use diagonal blocks."""
        return None

    def impedance_terms(self, theta):
        """Z_c as a sum of monomials, Z_c(s) = Σ_t coef[:, t] s^expo[:, t] (principal branch), or None.

        The stability test uses it to size the contour's indentation around
        s = 0 per design (:mod:`robust_phri.model.lowfreq`); a structure without it
        keeps the grid's indentation.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)

        Returns
        -------
        (coef, expo) : tuple of ndarray, shape (n_sets, n_terms), or None
            Real coefficients and exponents (≥ −1).
        """
        return None

    def impedance_zeros(self, theta):
        """Zeros of Z_c (poles of Y) off s = 0, one row per set, or None where not known analytically.

        The stability test clusters contour samples around ω = |Im z| for
        zeros next to the imaginary axis (lightly damped poles of Y), which
        the grid's samples would step over.  A structure without it keeps the
        grid's samples.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)

        Returns
        -------
        ndarray of complex, shape (n_sets, n_zeros), or None
            NaN pads rows with fewer zeros.
        """
        return None

    def rhp_impedance_zeros(self, theta, radii=None) -> np.ndarray:
        """Number of zeros of Z_c (poles of Y) in the open right half-plane.

        The argument-principle stability test adds these to the plant's
        unstable poles.  This default counts them numerically: the argument
        principle on Z_c itself along the boundary of the half-annulus
        {r_min < |s| < r_max, Re s > 0} (the imaginary axis indented around
        s = 0, closed by a large semicircle), sampled as
        :func:`robust_phri.model.stability.winding_from_samples` samples the
        Nyquist contour and trusted on the same test; without ``radii`` the
        count is that of the widest half-annulus, 1e-12 < |s| < 1e13 rad/s,
        kept when widening it from 1e-9 < |s| < 1e10 did not change it (zeros
        beyond those radii are not seen; a zero at s = 0 is detected by
        |Z_c(r)| still falling as r → 0).  It assumes that Z_c is analytic in the open
        right half-plane (no RHP poles) and has real coefficients
        (Z_c(s̄) = conj Z_c(s)), which every structure built from s^α on the
        principal branch, polynomials and 1/s satisfies.  Structures that
        know their zeros should override it (the built-ins do).

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params) or (n_params,)
        radii : (float, float), optional
            Count only zeros with r_min < |s| < r_max [rad/s] (the region a
            sampled Nyquist contour can see); default the whole half-plane.

        Returns
        -------
        ndarray of int, shape (n_sets,)
            The count; −1 where Z_c has a zero on the imaginary axis
            (including s = 0) or on a circle of ``radii``, or the samples
            cannot decide the count: such designs are marginal, never stable.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if radii is not None:
            return _zero_count(self, theta, float(radii[0]), float(radii[1]))
        # the widest half-annulus, trusted when the last widening left the count unchanged
        inner, outer = (_zero_count(self, theta, *r) for r in _RADII[-2:])
        count = np.where((inner == outer) & (outer >= 0), outer, -1)
        # a zero at s = 0 hides inside every indentation: |Z_c(r)| still falling as r → 0
        small = np.array([_RADII[-1][0], 10.0 * _RADII[-1][0]], dtype=complex)
        with np.errstate(all="ignore"):
            z = np.abs(self.impedance(small, theta))
            slope = np.log10(z[:, 1] / z[:, 0])
        count[~(slope < 1e-2) | ~np.isfinite(slope)] = -1
        return count

    # ------------------------------------------------------- for subclasses
    def _impedance(self, s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        basis = self._affine_basis(s)
        if basis is None:
            raise NotImplementedError(f"structure {self.name!r} implements neither _impedance nor _affine_basis")
        phi = np.asarray(basis[1], dtype=complex).reshape(len(self.parameters), s.shape[0])
        return np.asarray(basis[0], dtype=complex)[None, :] + theta @ phi

    def _affine_basis(self, s: np.ndarray):
        """Return ``(phi0, phi)`` with shapes (n_s,) and (n_params, n_s), or None."""
        return None

    def _jacobian(self, s: np.ndarray, theta: np.ndarray):
        """Return ∂Z_c/∂θ with shape (n_sets, n_params, n_s), or None for finite differences."""
        return None

    # --------------------------------------------------------------- helpers
    def _finite_difference_jacobian(self, s, theta):
        jac = np.empty((theta.shape[0], theta.shape[1], s.shape[0]), dtype=complex)
        for i in range(theta.shape[1]):
            h = 1e-6 * np.maximum(np.abs(theta[:, i]), 1e-3)
            tp, tm = theta.copy(), theta.copy()
            tp[:, i] += h
            tm[:, i] -= h
            jac[:, i, :] = (self._impedance(s, tp) - self._impedance(s, tm)) / (2 * h[:, None])
        return jac

    def _check(self, s, theta):
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        if s.ndim != 1:
            raise ValueError(f"s must be 1-D, got shape {s.shape}")
        theta = np.asarray(theta, dtype=float)
        squeeze = theta.ndim == 1
        theta2 = np.atleast_2d(theta)
        if theta2.ndim != 2 or theta2.shape[1] != len(self.parameters):
            raise ValueError(
                f"structure {self.name!r}: theta must have {len(self.parameters)} columns "
                f"{self.param_names}, got shape {theta.shape}"
            )
        return s, theta2, squeeze

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.settings.items())
        return f"{type(self).__name__}({args})"


#: Capability flag -> the method it declares (checked at class creation).
_CAPABILITIES = {
    "is_affine": "_affine_basis",
    "has_impedance_terms": "impedance_terms",
    "has_impedance_zeros": "impedance_zeros",
    "has_time_domain_form": "time_domain_form",
    "has_affine_sections": "affine_sections",
}

#: Radii (r_min, r_max) [rad/s] of the half-annuli of the numerical zero count, growing.
_RADII = ((1e-9, 1e10), (1e-12, 1e13))
#: Samples per decade along the axis and per quarter circle, and the density factors tried in turn.
_PER_DECADE, _PER_ARC, _REFINE = 12, 16, (1, 8)


def _half_annulus(r_min: float, r_max: float, density: int) -> np.ndarray:
    """Upper half of the boundary of {r_min < |s| < r_max, Re s > 0}, counter-clockwise.

    From r_max (real) along the large quarter circle to j r_max, down the
    imaginary axis to j r_min, back along the small quarter circle to r_min.
    """
    n_arc = _PER_ARC * density
    n_axis = max(int(np.ceil(np.log10(r_max / r_min) * _PER_DECADE * density)), 2)
    t = np.linspace(0.0, np.pi / 2, n_arc + 1)
    big = r_max * np.exp(1j * t)
    axis = 1j * np.geomspace(r_max, r_min, n_axis)[1:-1]
    small = r_min * np.exp(1j * t[::-1])
    big[0], big[-1], small[0], small[-1] = r_max, 1j * r_max, 1j * r_min, r_min
    return np.concatenate([big, axis, small])


def _zero_count(struct: Structure, theta: np.ndarray, r_min: float, r_max: float) -> np.ndarray:
    """Zeros of Z_c in the half-annulus by the argument principle, −1 where the samples cannot decide."""
    from ..stability import TRUST_RATIO  # the stability module imports nothing from here

    out = np.full(theta.shape[0], -1)
    todo = np.arange(theta.shape[0])
    for density in _REFINE:
        if not todo.size:
            break
        path = _half_annulus(r_min, r_max, density)
        chunk = max(1, 2_000_000 // path.size)
        for i in range(0, todo.size, chunk):
            rows = todo[i : i + chunk]
            with np.errstate(all="ignore"):
                z = struct.impedance(path, theta[rows])
                # the arg of Z_c along the upper half, from the ratios of successive samples;
                # with real coefficients the lower half adds the same, so N = Δarg / π
                step = np.angle(z[:, 1:] / z[:, :-1])
                total = step.sum(axis=1) / np.pi
                n = np.rint(total)
                # trusted: every step far below a half turn, the chord clear of 0 for
                # the local curvature (as the Nyquist test), and an integral count
                re, im = z.real, z.imag
                d_re, d_im = np.diff(re, axis=1), np.diff(im, axis=1)
                d2 = d_re**2 + d_im**2
                tt = np.clip(-(re[:, :-1] * d_re + im[:, :-1] * d_im) / d2, 0.0, 1.0)
                tt = np.where(d2 > 0, tt, 0.0)
                clear2 = (re[:, :-1] + tt * d_re) ** 2 + (im[:, :-1] + tt * d_im) ** 2
                sec = z[:, 2:] - 2.0 * z[:, 1:-1] + z[:, :-2]
                sec2 = sec.real**2 + sec.imag**2
                ok = np.all(np.isfinite(z), axis=1) & np.all(np.abs(step) < np.pi / 4, axis=1)
                ok &= np.all(sec2 <= TRUST_RATIO**2 * np.minimum(clear2[:, :-1], clear2[:, 1:]), axis=1)
                ok &= (clear2.min(axis=1) > 0) & (np.abs(total - n) < 0.05) & (n >= 0)
            out[rows] = np.where(ok, n, -1).astype(int)
        todo = todo[out[todo] < 0]
    return out
