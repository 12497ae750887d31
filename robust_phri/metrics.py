"""The paper's design metrics: transparency cost C, vector margin ρ, stability, cut-off.

* Transparency (Aydin et al. 2020, eq. 6–7):
  C = Σ_k W(ω_k) log_base(|ΔZ(jω_k)| / Z_ref),  |ΔZ| = 1/|G Y H| = |Z_c| / |P|,
  on a log-spaced grid, W = |B(jω)| of an analog Butterworth low-pass.
* Robustness (eq. 8): ρ = min_ω |1 + L(jω)| (the vector margin 1/‖S‖∞),
  minimised over the impedance corners (the paper's *conservative* ρ), and
  given only to parameter sets that are closed-loop stable.
* Stability: argument principle (:mod:`robust_phri.stability`) at every
  corner of the stability scenario(s).
* Cut-off (Sec. III-F): first frequency where |T_disp|, T_disp = X/F_h =
  1/(s Z_disp), Z_disp = 1/(G Y H) + k_e/s, is 3 dB below its DC gain.

Everything is vectorised over parameter sets and frequencies; there is no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kernels import affine_contour_metrics, affine_refine_minima
from .loop import Plant, equivalent_impedance
from .stability import TRUST_RATIO, contour_path, winding_from_samples
from .structures.base import Structure

__all__ = [
    "FrequencyGrid",
    "TransparencySettings",
    "DesignEvaluator",
    "butterworth_weight",
    "transparency_cost",
]


@dataclass(frozen=True)
class FrequencyGrid:
    """Log-spaced frequency grid.

    Parameters
    ----------
    f_min_hz, f_max_hz : float
        Range [Hz], 0 < f_min_hz < f_max_hz.
    points_per_decade : int
        Density [1/decade].
    """

    f_min_hz: float
    f_max_hz: float
    points_per_decade: int

    def hz(self) -> np.ndarray:
        """Grid frequencies [Hz]."""
        decades = math.log10(self.f_max_hz / self.f_min_hz)
        n = max(int(round(decades * self.points_per_decade)) + 1, 2)
        return np.logspace(math.log10(self.f_min_hz), math.log10(self.f_max_hz), n)

    def omega(self) -> np.ndarray:
        """Grid frequencies [rad/s]."""
        return 2 * np.pi * self.hz()

    def denser(self, factor: int) -> "FrequencyGrid":
        """The same range with ``factor`` times the density."""
        return FrequencyGrid(self.f_min_hz, self.f_max_hz, self.points_per_decade * factor)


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
    w = settings.weights()
    offset = np.log(p_abs * settings.z_ref) @ w  # the θ-independent part, once
    return (np.log(z_c_abs) @ w - offset) / math.log(settings.log_base)


class DesignEvaluator:
    """Evaluates stability, ρ and C of one structure for arrays of parameter sets.

    All frequency-dependent quantities that do not depend on θ (P, Z_eq at
    every corner, the Butterworth weights) are computed once here.

    Parameters
    ----------
    structure : Structure
        Controller structure.
    plant : Plant
        G and H.
    robustness_corners : ndarray, shape (n_r, 3)
        (m_eq, b_eq, k_eq) corners over which ρ is minimised.
    stability_corners : ndarray, shape (n_s, 3)
        Corners at which the loop must be stable for ``stable``.
    robustness_grid : FrequencyGrid
        Grid for ρ (refined around each sampled minimum by golden-section
        search, see :meth:`_refine_margin`) and for the argument principle.
    transparency : TransparencySettings
        Settings of C.
    dense_factors : tuple of int
        Density multipliers of the fallback grids, tried in turn for the
        contours the coarser grid could not decide.
    use_kernel : bool
        Use the compiled kernel for affine structures (False: numpy path,
        which the tests use as the cross-check).
    """

    def __init__(
        self,
        structure: Structure,
        plant: Plant,
        robustness_corners: np.ndarray,
        stability_corners: np.ndarray,
        robustness_grid: FrequencyGrid,
        transparency: TransparencySettings,
        dense_factors: tuple[int, ...] = (16, 256),
        use_kernel: bool = True,
    ) -> None:
        self.structure = structure
        self.plant = plant
        self.robustness_grid = robustness_grid
        self.transparency = transparency
        self.dense_factors = tuple(dense_factors)
        rob = np.atleast_2d(np.asarray(robustness_corners, dtype=float))
        stab = np.atleast_2d(np.asarray(stability_corners, dtype=float))
        corners = np.unique(np.vstack([rob, stab]), axis=0)
        # a corner with Z_eq ≡ 0 gives L ≡ 0: always stable, |1 + L| = 1
        self.corners = corners
        self.rob_idx = np.array([_row_index(corners, c) for c in rob])
        self.stab_idx = np.array([_row_index(corners, c) for c in stab if np.any(c != 0)], dtype=int)
        # at the corner Z_eq ≡ 0 there is no feedback: the loop is stable iff open-loop stable
        self.stab_zero = bool(np.any(np.all(stab == 0, axis=1)))
        self.rob_trivial = bool(np.any(np.all(rob == 0, axis=1)))

        omega = robustness_grid.omega()
        self.omega = omega
        self.path = contour_path(omega)
        self.n_arc = self.path.shape[0] - omega.shape[0]
        self.g_path = self._g(self.path)
        self.p_rhp = plant.rhp_poles()
        self._basis = structure.affine_basis(self.path) if structure.is_affine and use_kernel else None
        self._dense: dict[int, tuple] = {}
        self._fine = None
        self.refine_factor = 64

        self.s_cost = 1j * transparency.omega()
        self.p_cost_abs = np.abs(plant(self.s_cost))
        self._cost_basis = structure.affine_basis(self.s_cost) if structure.is_affine else None

    # ------------------------------------------------------------------ parts
    def _g(self, s: np.ndarray) -> np.ndarray:
        """P(s) Z_eq(s) for every corner, shape (n_corners, n_s)."""
        c = self.corners
        return self.plant(s)[None, :] * equivalent_impedance(s, c[:, 0], c[:, 1], c[:, 2])

    def transparency_cost(self, theta) -> np.ndarray:
        """C for parameter sets ``theta`` (n_sets, n_params) [-]."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if self._cost_basis is not None:
            # real arithmetic, one parameter at a time: several times faster than a
            # complex theta @ phi with its inner dimension of 2 or 3
            b = self._cost_basis
            zr = np.broadcast_to(b.phi0.real, (theta.shape[0], b.phi0.size)).copy()
            zi = np.broadcast_to(b.phi0.imag, (theta.shape[0], b.phi0.size)).copy()
            for k in range(theta.shape[1]):
                zr += theta[:, k : k + 1] * b.phi[k].real
                zi += theta[:, k : k + 1] * b.phi[k].imag
            z_abs = np.hypot(zr, zi)
        else:
            z_abs = np.abs(self.structure.impedance(self.s_cost, theta))
        return transparency_cost(z_abs, self.p_cost_abs, self.transparency)

    def evaluate(self, theta) -> dict[str, np.ndarray]:
        """Stability, ρ and C of every parameter set.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)

        Returns
        -------
        dict of ndarray, each of shape (n_sets,)
            ``stable`` (bool, stable at every stability corner and decided
            with trusted samples), ``vector_margin`` (conservative ρ, NaN
            where not stable), ``min_return_difference`` (the same minimum of
            |1 + L| before masking by stability), ``transparency_cost`` (C),
            ``rhp_poles`` (largest count of closed-loop RHP poles over the
            decided corners, −1 where undecided), ``marginal`` (bool: no
            corner proves instability but one stays undecided even on the
            dense grid, i.e. the design is on or next to the stability
            boundary; reported not stable).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        n = theta.shape[0]
        n_c = self.corners.shape[0]
        rob = np.zeros(n_c, dtype=bool)
        rob[self.rob_idx] = True
        stab = np.zeros(n_c, dtype=bool)
        stab[self.stab_idx] = True
        if self._basis is not None:
            ymin, jmin, wind, ok = affine_contour_metrics(
                theta, self._basis.phi0, self._basis.phi, self.g_path, self.n_arc, rob, stab, TRUST_RATIO
            )
        else:
            ymin, jmin, wind, ok = self._contour_metrics_numpy(theta, rob, stab)
        if self._basis is not None:
            rho2 = np.minimum(ymin.min(axis=1), self._refine_margin_fine(theta, jmin, rob))
        else:
            # every corner: a golden-section search per pair is cheap next to a numpy contour pass
            rho2 = self._refine_margin(theta, ymin, jmin, rob, candidate_ratio=np.inf)
        if self.rob_trivial:
            rho2 = np.minimum(rho2, 1.0)
        for c in np.flatnonzero(stab):
            for factor in self.dense_factors:
                bad = np.flatnonzero(~ok[:, c])
                if not bad.size:
                    break
                wind[bad, c], ok[bad, c] = self._dense_winding(theta[bad], c, factor)
        p_ol = (self.p_rhp + self.structure.rhp_impedance_zeros(theta))[:, None]
        z = p_ol - wind[:, stab]
        decided = ok[:, stab] & (z >= 0)
        unstable = (decided & (z > 0)).any(axis=1)
        # undecided only when no corner already proves instability
        undecided = ~decided.all(axis=1) & ~unstable
        rhp = np.where(decided, z, 0).max(axis=1, initial=0)
        if self.stab_zero:
            rhp = np.maximum(rhp, p_ol[:, 0])
            unstable |= p_ol[:, 0] > 0
            undecided &= ~unstable
        rho = np.sqrt(rho2)
        stable = (rhp == 0) & ~undecided
        return {
            "stable": stable,
            "vector_margin": np.where(stable, rho, np.nan),
            "min_return_difference": rho,
            "transparency_cost": self.transparency_cost(theta),
            "rhp_poles": np.where(undecided, -1, rhp),
            "marginal": undecided,
        }

    def _contour_metrics_numpy(self, theta, rob, stab):
        """The same as the compiled kernel, with numpy arrays (any structure)."""
        n, n_c = theta.shape[0], self.corners.shape[0]
        zc = self.structure.impedance(self.path, theta)
        ymin = np.full((n, n_c), np.inf)
        jmin = np.zeros((n, n_c), dtype=int)
        wind = np.zeros((n, n_c), dtype=int)
        ok = np.ones((n, n_c), dtype=bool)
        for c in np.flatnonzero(rob | stab):
            f = 1.0 + self.g_path[c][None, :] / zc
            if rob[c]:
                axis = f[:, self.n_arc :]
                y = axis.real**2 + axis.imag**2
                jmin[:, c] = np.argmin(y, axis=1)
                ymin[:, c] = y[np.arange(n), jmin[:, c]]
            if stab[c]:
                wind[:, c], ok[:, c] = winding_from_samples(f)
        return ymin, jmin, wind, ok

    def _refine_margin_fine(self, theta, jmin, rob):
        """Affine structures: min |1 + L|² on a grid ``refine_factor`` times denser, near the coarse minima.

        Each robustness corner is searched within one coarse step on either
        side of its sampled minimum (ternary search over the fine samples),
        so a dip narrower than the coarse step is still found when it lies
        next to the corner's best sample.
        """
        if self._fine is None:
            omega = self.robustness_grid.denser(self.refine_factor).omega()
            s = 1j * omega
            self._fine = (self.structure.affine_basis(s), self._g(s))
        basis, g = self._fine
        center = jmin * self.refine_factor
        return affine_refine_minima(theta, basis.phi0, basis.phi, g, center, rob, self.refine_factor)

    def _refine_margin(self, theta, ymin, jmin, rob, candidate_ratio: float = 1.25, n_golden: int = 24):
        """Refine min |1 + L|² around the sampled minima by golden-section search.

        Every (set, corner) whose parabolic estimate of its minimum (through
        the best sample and its neighbours) is within ``candidate_ratio`` of
        the set's best sample is refined over the bracket ±h around its best
        sample (h the grid step in ln ω), where |1 + L| is taken to be
        unimodal; ``n_golden`` steps shrink the bracket to 0.618^n_golden of
        2h.  The result is the smallest value evaluated, so refinement can
        only lower a sampled value and never reports a value not attained.
        """
        best = ymin.min(axis=1)
        x_lo, x_hi = np.log(self.omega[0]), np.log(self.omega[-1])
        h = float(np.log(self.omega[1] / self.omega[0]))

        def mag2(xx, th, cm):
            s = 1j * np.exp(xx)
            f = 1.0 + self.plant(s) * (cm[:, 0] * s + cm[:, 1] + cm[:, 2] / s) / self.structure.impedance_pairwise(s, th)
            return f.real**2 + f.imag**2

        # a sharp dip can hide between samples: rank the corners by the vertex of
        # the parabola through their three samples around the sampled minimum
        sets, corners = np.nonzero(np.broadcast_to(rob[None, :], ymin.shape))
        xc = np.log(self.omega[jmin[sets, corners]])
        th, cm = theta[sets], self.corners[corners]
        y0 = ymin[sets, corners]
        ym = mag2(np.maximum(xc - h, x_lo), th, cm)
        yp = mag2(np.minimum(xc + h, x_hi), th, cm)
        curv = ym - 2 * y0 + yp
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(curv > 0, y0 - (ym - yp) ** 2 / (8 * curv), y0)
        vertex = np.clip(vertex, 0.0, y0)
        np.minimum.at(best, sets, np.minimum(ym, yp))
        keep = (vertex <= candidate_ratio * best[sets] + 1e-300) | (candidate_ratio == np.inf)
        y_seen = np.minimum(np.minimum(y0, ym), yp)
        sets, corners, xc, th, cm = sets[keep], corners[keep], xc[keep], th[keep], cm[keep]
        if sets.size == 0:
            return best

        a = np.maximum(xc - h, x_lo)
        b = np.minimum(xc + h, x_hi)
        r = 0.5 * (np.sqrt(5.0) - 1.0)
        x1, x2 = b - r * (b - a), a + r * (b - a)
        y1, y2 = mag2(x1, th, cm), mag2(x2, th, cm)
        y = np.minimum(y_seen[keep], np.minimum(y1, y2))
        for _ in range(n_golden):
            left = y1 < y2  # the minimum is in [a, x2]
            b = np.where(left, x2, b)
            a = np.where(left, a, x1)
            x2n = np.where(left, x1, a + r * (b - a))
            x1n = np.where(left, b - r * (b - a), x2)
            y2n = np.where(left, y1, np.nan)
            y1n = np.where(left, np.nan, y2)
            new_x = np.where(left, x1n, x2n)
            y_new = mag2(new_x, th, cm)
            x1, x2 = x1n, x2n
            y1 = np.where(left, y_new, y1n)
            y2 = np.where(left, y2n, y_new)
            y = np.minimum(y, y_new)
        out = best.copy()
        np.minimum.at(out, sets, y)
        return out

    def _dense_winding(self, theta: np.ndarray, corner: int, factor: int):
        """Winding numbers on a ``factor`` times denser contour, for a subset of sets."""
        if factor not in self._dense:
            omega = self.robustness_grid.denser(factor).omega()
            path = contour_path(omega)
            basis = self.structure.affine_basis(path) if self._basis is not None else None
            self._dense[factor] = (path, self._g(path), basis)
        path, g, basis = self._dense[factor]
        if basis is not None:
            one = np.zeros(g.shape[0], dtype=bool)
            stab = one.copy()
            stab[corner] = True
            _, _, w, ok = affine_contour_metrics(theta, basis.phi0, basis.phi, g, self.n_arc, one, stab, TRUST_RATIO)
            return w[:, corner], ok[:, corner]
        w_all = np.empty(theta.shape[0], dtype=int)
        ok_all = np.empty(theta.shape[0], dtype=bool)
        chunk = max(1, 2_000_000 // path.size)  # about 32 MB of complex samples at a time
        for i in range(0, theta.shape[0], chunk):
            zc = self.structure.impedance(path, theta[i : i + chunk])
            w_all[i : i + chunk], ok_all[i : i + chunk] = winding_from_samples(1.0 + g[corner][None, :] / zc)
        return w_all, ok_all

    def cutoff_hz(self, theta, k_e: float, grid: FrequencyGrid | None = None) -> np.ndarray:
        """Cut-off frequency ω_c of T_disp at environment stiffness ``k_e`` [Hz].

        The first grid frequency where |T_disp| < |T_disp(0)|/√2, refined by
        linear interpolation of ln|T_disp| in ln f.  NaN when |T_disp| never
        falls 3 dB on the grid.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)
        k_e : float
            Environment stiffness [N/m], > 0.
        grid : FrequencyGrid, optional
            Search grid; default 1e-3–1e3 Hz, 200 points per decade.
        """
        if not k_e > 0:
            raise ValueError(f"cut-off stiffness k_e must be > 0 N/m, got {k_e!r}")
        grid = grid or FrequencyGrid(1e-3, 1e3, 200)
        f = grid.hz()
        s = 2j * np.pi * f
        zc = self.structure.impedance(s, np.atleast_2d(theta))
        # |T_disp| = 1/|s Z_c/P + k_e|, DC gain 1/k_e; 3 dB down ⇔ |s Z_c/P + k_e|² > 2 k_e²
        d = np.abs(s[None, :] * zc / self.plant(s)[None, :] + k_e)
        # DC gain from the lowest grid frequency, not 1/k_e: a controller with a
        # spring (s Z_c → k_F at s = 0) changes it
        dc = d[:, :1]
        below = d > np.sqrt(2.0) * dc
        first = np.argmax(below, axis=1)
        found = below[np.arange(below.shape[0]), first] & (first > 0)
        i = np.clip(first, 1, f.size - 1)
        rows = np.arange(d.shape[0])
        y0 = np.log(d[rows, i - 1])
        y1 = np.log(d[rows, i])
        target = np.log(np.sqrt(2.0) * dc[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip((target - y0) / (y1 - y0), 0.0, 1.0)
        lf = np.log(f[i - 1]) + t * np.log(f[i] / f[i - 1])
        return np.where(found, np.exp(lf), np.nan)


def _row_index(rows: np.ndarray, row: np.ndarray) -> int:
    return int(np.flatnonzero(np.all(rows == row, axis=1))[0])
