"""The paper's design metrics: transparency cost C, vector margin ρ, stability, cut-off.

* Transparency (Aydin et al. 2020, eq. 6–7):
  C = Σ_k W(ω_k) log_base(|ΔZ(jω_k)| / Z_ref),  |ΔZ| = 1/|G Y H| = |Z_c| / |P|,
  on a log-spaced grid, W = |B(jω)| of an analog Butterworth low-pass.
* Robustness (eq. 8): ρ = min_ω |1 + L(jω)| (the vector margin 1/‖S‖∞),
  minimised over the impedance corners (the paper's *conservative* ρ), and
  given only to parameter sets that are closed-loop stable.
* Stability: argument principle (:mod:`robust_phri.model.stability`) at every
  corner of the stability scenario(s).
* Cut-off (Sec. III-F): first frequency where |T_disp|, T_disp = X/F_h =
  1/(s Z_disp), Z_disp = 1/(G Y H) + k_e/s, is 3 dB below its DC gain.
* Exact worst case over the impedance box (``worst_case="box"``): Z_eq is
  affine in (m_eq, b_eq, k_eq), so at each s the value set of 1 + L over a
  box is the zonotope c(s) + Σ_i t_i g_i(s), t_i ∈ [−1, 1] (centre at the box
  midpoint, one generator per parameter of nonzero width).  Its distance
  from 0 (:func:`zonotope_distance`) is the exact min |1 + L| over the box at
  that s; its minimum over the axis is the exact robust vector margin, and
  0 outside the value set along the whole indented contour proves every
  member of the box stable once one member is (zero exclusion).

Everything is vectorised over parameter sets and frequencies; there is no I/O.
"""

from __future__ import annotations

import copy
import inspect
import itertools
import math
from dataclasses import dataclass

import numpy as np

from .kernels import affine_box_margin, affine_box_stability, affine_contour_metrics, affine_refine_minima
from ...model.impedance import ImpedanceBounds
from ...model.loop import Plant, equivalent_impedance
from ...model.lowfreq import EPS_FLOOR, indentation_radii, low_frequency_plant
from ...model.stability import TRUST_RATIO, contour_path, winding_from_samples
from ...model.structures.base import Structure

__all__ = [
    "FrequencyGrid",
    "TransparencySettings",
    "DesignEvaluator",
    "butterworth_weight",
    "transparency_cost",
    "zonotope_distance",
    "zonotope_nearest",
    "WORST_CASES",
]

#: Values of ``worst_case``: ``"corners"`` (the paper's conservative ρ at the
#: (m_eq, b_eq) corners, stability at the scenario corners) and ``"box"`` (the
#: exact worst case over the whole boxes, see :func:`zonotope_distance`).
WORST_CASES = ("corners", "box")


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
    offset = _weighted_log_sum(p_abs * settings.z_ref, w)  # the θ-independent part, once
    return (_weighted_log_sum(z_c_abs, w) - offset) / math.log(settings.log_base)


def _weighted_log_sum(x: np.ndarray, w: np.ndarray) -> np.ndarray:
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


def zonotope_distance(center, generators) -> np.ndarray:
    """Distance from 0 to the zonotope {c + Σ_k t_k g_k : t_k ∈ [−1, 1]} in the complex plane.

    For a convex set K and h(u) = min_{z ∈ K} u·z, the distance from 0 is
    max(0, max_{|u|=1} h(u)), and the maximising u points at the nearest
    point z*: along an edge normal when z* is inside an edge, along z*
    itself when z* is a vertex.  Every candidate u gives h(u) ≤ d, so the
    maximum over the candidates, the 2 normals ±n_k of every generator and
    the directions of the 2^n points c ± g_1 ± … ± g_n (which include all
    vertices), is d exactly.  For a zonotope h(u) = u·c − Σ_k |u·g_k|.  This
    needs neither the edge order nor distinct generator directions: on the
    imaginary axis the generators of m_eq and k_eq are exactly antiparallel
    (s and 1/s), and at s = ε all are real.

    Parameters
    ----------
    center : array_like of complex, shape (...)
        c [-].
    generators : array_like of complex, shape (n_gen, ...)
        Half-widths g_k [-] (zero generators are allowed).

    Returns
    -------
    ndarray of float, shape (...)
        Distance [-], 0 where 0 lies in the set.
    """
    return _zonotope_support(center, generators, False)[0]


def zonotope_nearest(center, generators) -> np.ndarray:
    """The point of the zonotope {c + Σ_k t_k g_k : t_k ∈ [−1, 1]} nearest 0.

    d u*, with d and the maximising direction u* of :func:`zonotope_distance`
    (the same candidates); 0 where 0 lies in the set.  Units and shapes as
    :func:`zonotope_distance`.

    Returns
    -------
    ndarray of complex, shape (...)
        The nearest point z* (|z*| = d).
    """
    d, ur, ui = _zonotope_support(center, generators, True)
    return d * (ur + 1j * ui)


def _zonotope_support(center, generators, direction: bool):
    """(d, u_r, u_i): distance of :func:`zonotope_distance` and, with ``direction``, its maximising unit u."""
    c = np.asarray(center, dtype=complex)
    g = np.asarray(generators, dtype=complex)
    cr, ci = c.real, c.imag
    gr, gi = g.real, g.imag
    n = g.shape[0]

    def h(ur, ui):
        out = ur * cr + ui * ci
        for k in range(n):
            out = out - np.abs(ur * gr[k] + ui * gi[k])
        return out

    best = np.zeros(np.broadcast_shapes(c.shape, g.shape[1:]))
    best_r = best_i = None
    if direction:
        best_r, best_i = np.zeros_like(best), np.zeros_like(best)

    def keep(v, ur, ui):
        nonlocal best, best_r, best_i
        if direction:
            better = v > best
            best_r = np.where(better, ur, best_r)
            best_i = np.where(better, ui, best_i)
        best = np.fmax(best, v)

    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(n):
            # max(h(n_k), h(−n_k)) = |n_k·c| − Σ|n_k·g| with n_k ⊥ g_k
            norm = np.hypot(gr[k], gi[k])
            nr, ni = -gi[k] / norm, gr[k] / norm
            dot = nr * cr + ni * ci
            v = np.abs(dot)
            for m in range(n):
                v = v - np.abs(nr * gr[m] + ni * gi[m])
            sign = np.where(dot < 0, -1.0, 1.0) if direction else 1.0
            keep(np.where(norm > 0, v, 0.0), sign * nr, sign * ni)
        for signs in itertools.product((1.0, -1.0), repeat=n):
            vr = cr + sum(s * gr[k] for k, s in enumerate(signs))
            vi = ci + sum(s * gi[k] for k, s in enumerate(signs))
            norm = np.hypot(vr, vi)
            v = h(vr / norm, vi / norm)
            keep(np.where(norm > 0, v, 0.0), vr / norm, vi / norm)
    return best, best_r, best_i


def box_terms(plant_response: np.ndarray, s: np.ndarray, box: ImpedanceBounds) -> tuple[np.ndarray, np.ndarray]:
    """P Z_eq at the box midpoint and P times the half-width terms, on samples ``s``.

    Returns ``(a0, a)``: 1 + L over the box at s is the zonotope with centre
    1 + a0/Z_c and generators a_k/Z_c.

    Parameters
    ----------
    plant_response : ndarray of complex, shape (n_s,)
        P(s) [-].
    s : ndarray of complex, shape (n_s,)
        Complex frequencies [rad/s].
    box : ImpedanceBounds
        The (m_eq, b_eq, k_eq) box [kg, N s/m, N/m].

    Returns
    -------
    a0 : ndarray of complex, shape (n_s,)
        P (m̄ s + b̄ + k̄/s) [N s/m].
    a : ndarray of complex, shape (n_gen, n_s)
        P s Δm/2, P Δb/2, P Δk/(2 s) for the parameters of nonzero width [N s/m].
    """
    s = np.asarray(s, dtype=complex)
    mid = [0.5 * (lo + hi) for lo, hi in (box.m_eq, box.b_eq, box.k_eq)]
    half = [0.5 * (hi - lo) for lo, hi in (box.m_eq, box.b_eq, box.k_eq)]
    a0 = plant_response * (mid[0] * s + mid[1] + mid[2] / s)
    terms = (s, np.ones_like(s), 1.0 / s)
    a = [plant_response * w * t for w, t in zip(half, terms) if w > 0]
    return a0, np.array(a, dtype=complex).reshape(len(a), s.size)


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
        Use the compiled kernel for affine structures, and for structures
        that are affine within groups of designs (``affine_sections``, see
        :meth:`_evaluate_sections`); False: numpy path, which the tests use
        as the cross-check.
    worst_case : {"corners", "box"}
        ``"corners"``: the paper's conservative ρ over ``robustness_corners``
        and stability at ``stability_corners``.  ``"box"``: ρ is the exact
        minimum of |1 + L| over the whole ``robustness_box`` (never above
        the corner value), and ``stable`` also needs 0 outside the value set
        of 1 + L over every box of ``stability_boxes`` along the whole
        contour (zero exclusion, see :meth:`_box_stability`).
    robustness_box : ImpedanceBounds, optional
        Box of ρ for ``worst_case="box"``; default the bounding box of
        ``robustness_corners``.
    stability_boxes : sequence of ImpedanceBounds, optional
        Boxes that must be stable for ``worst_case="box"``; default the
        bounding box of ``stability_corners`` (with ``stability_groups``:
        the bounding box of each group's corners).
    stability_groups : mapping of str to ndarray, optional
        Scenario name → its (m_eq, b_eq, k_eq) corners, shape (n, 3).
        :meth:`evaluate` then also returns ``stable_<name>`` per group.  In
        box mode group i's verdict takes ``stability_boxes[i]`` (same order)
        for its zero exclusion.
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
        worst_case: str = "corners",
        robustness_box: ImpedanceBounds | None = None,
        stability_boxes=None,
        stability_groups=None,
    ) -> None:
        self.structure = structure
        self.plant = plant
        self.robustness_grid = robustness_grid
        self.transparency = transparency
        self.dense_factors = tuple(dense_factors)
        rob = np.atleast_2d(np.asarray(robustness_corners, dtype=float))
        stab = np.atleast_2d(np.asarray(stability_corners, dtype=float))
        groups = {str(k): np.atleast_2d(np.asarray(v, dtype=float)) for k, v in (stability_groups or {}).items()}
        corners = np.unique(np.vstack([rob, stab, *groups.values()]), axis=0)
        # a corner with Z_eq ≡ 0 gives L ≡ 0: always stable, |1 + L| = 1
        self.corners = corners
        self.rob_idx = np.array([_row_index(corners, c) for c in rob])
        self.stab_idx = _stab_index(corners, stab)
        # at the corner Z_eq ≡ 0 there is no feedback: the loop is stable iff open-loop stable
        self.stab_zero = bool(np.any(np.all(stab == 0, axis=1)))
        self.rob_trivial = bool(np.any(np.all(rob == 0, axis=1)))
        #: name -> (corner indices, has the Z_eq ≡ 0 corner) of every stability group
        self.stability_groups = {k: (_stab_index(corners, v), bool(np.any(np.all(v == 0, axis=1))))
                                 for k, v in groups.items()}
        self._group_corners = groups

        omega = robustness_grid.omega()
        self.omega = omega
        self.path = contour_path(omega)
        self.n_arc = self.path.shape[0] - omega.shape[0]
        self.g_path = self._g(self.path)
        self.p_rhp = plant.rhp_poles()
        self._basis = structure.affine_basis(self.path) if structure.is_affine and use_kernel else None
        # non-affine structures that are affine once some parameters are fixed
        # (foac-free-alpha at fixed α): one compiled evaluator per group
        self._sections = {} if (use_kernel and not structure.is_affine
                                and hasattr(structure, "affine_sections")) else None
        self._dense: dict[int, tuple] = {}
        self._low = None  # LowFrequencyPlant, or False where the indentation stays ε (built on first use)
        self._ext_cache: dict = {}  # (decades, factor) -> contour with a deeper indentation, P on it
        self._fine = None
        self._fine_g = None  # (s, P Z_eq) on the refinement grid, shared by the section evaluators
        self.refine_factor = 64

        self.s_cost = 1j * transparency.omega()
        self.p_cost_abs = np.abs(plant(self.s_cost))
        self._cost_terms = None
        self._cost_parts = None  # real and imaginary parts of the cost basis, contiguous
        self._masks = None  # (robustness, stability) corner masks, built on first use
        self._cost_basis = structure.affine_basis(self.s_cost) if structure.is_affine else None

        if worst_case not in WORST_CASES:
            raise ValueError(f"worst_case must be one of {WORST_CASES}, got {worst_case!r}")
        self.worst_case = worst_case
        if worst_case == "box":
            self.robustness_box = robustness_box or _bounding_box(rob)
            if stability_boxes is not None:
                self.stability_boxes = tuple(stability_boxes)
            elif groups:
                self.stability_boxes = tuple(_bounding_box(v) for v in groups.values())
            else:
                self.stability_boxes = (_bounding_box(stab),)
            if groups and len(self.stability_boxes) != len(groups):
                raise ValueError(f"{len(groups)} stability groups need as many stability boxes, "
                                 f"got {len(self.stability_boxes)}")
            self._box_cache: dict = {}
        self._stable_at: dict = {}  # corners -> evaluator of stable_at (cached)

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
            if self._cost_parts is None:
                b = self._cost_basis
                self._cost_parts = (np.ascontiguousarray(b.phi0.real), np.ascontiguousarray(b.phi0.imag),
                                    np.ascontiguousarray(b.phi.real), np.ascontiguousarray(b.phi.imag))
            p0r, p0i, pr, pi = self._cost_parts
            zr = p0r + theta[:, 0:1] * pr[0]
            zi = p0i + theta[:, 0:1] * pi[0]
            for k in range(1, theta.shape[1]):
                zr += theta[:, k : k + 1] * pr[k]
                zi += theta[:, k : k + 1] * pi[k]
            z_abs = np.hypot(zr, zi)
        else:
            z_abs = np.abs(self.structure.impedance(self.s_cost, theta))
        if self._cost_terms is None:
            # the weights and the θ-independent offset, once (same operations
            # as :func:`transparency_cost`, so the same numbers)
            w = self.transparency.weights()
            self._cost_terms = (w, _weighted_log_sum(self.p_cost_abs * self.transparency.z_ref, w),
                                math.log(self.transparency.log_base))
        w, offset, ln_base = self._cost_terms
        return (_weighted_log_sum(z_abs, w) - offset) / ln_base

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
            boundary, or Z_c has a zero on the imaginary axis or one the
            contour cannot see; reported not stable), and with
            ``stability_groups`` one ``stable_<name>`` (bool) per group.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if self._sections is not None:
            return self._evaluate_sections(theta)
        if self._masks is None:
            n_c = self.corners.shape[0]
            rob = np.zeros(n_c, dtype=bool)
            rob[self.rob_idx] = True
            stab = np.zeros(n_c, dtype=bool)
            stab[self.stab_idx] = True
            for idx, _ in self.stability_groups.values():
                stab[idx] = True
            self._masks = (rob, stab)
        rob, stab = self._masks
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
        # (design, corner) pairs whose indentation must be smaller than ε: a closed-loop
        # root or a zero of Z_c may lie in the half-disc the grid's contour leaves out
        eps_ext = self._indentation(theta, stab)
        deep = eps_ext < self.omega[0]
        for c in (np.flatnonzero(stab) if not ok[:, stab].all() else ()):
            for factor in self.dense_factors:
                bad = np.flatnonzero(~ok[:, c] & ~deep[:, c])
                if not bad.size:
                    break
                wind[bad, c], ok[bad, c] = self._dense_winding(theta[bad], c, factor)
        if self._low_frequency() is not None:
            # still undecided: the dense grids do not densify the arc, so a root just outside
            # it (or a steep L there) stays unresolved; a decade smaller arc (inside the proved
            # root-free half-disc) moves that stretch onto the densely sampled axis
            still = ~ok & stab[None, :] & ~deep
            eps_ext[still] = 0.1 * self.omega[0]
            deep |= still
        if deep.any():
            self._deep_winding(theta, deep, eps_ext, wind, ok)
        # zeros of Z_c next to the imaginary axis: poles of L that the grid's samples step over
        near = self._axis_zeros(theta)
        if near is not None:
            self._axis_winding(theta, near, stab, deep, eps_ext, wind, ok)
            near_any = np.isfinite(near).any(axis=1)
        else:
            near_any = np.zeros(theta.shape[0], dtype=bool)
        p_ol = self._open_loop_poles(theta)
        stable, undecided, rhp = self._verdict(wind, ok, p_ol, self.stab_idx, self.stab_zero)
        rho = np.sqrt(rho2)
        groups = {name: self._verdict(wind, ok, p_ol, idx, zero)
                  for name, (idx, zero) in self.stability_groups.items()}
        if self.worst_case == "box":
            # the corners are members of the box: the box margin is never above theirs
            rho = np.minimum(rho, self._box_margin(theta))
            if self.rob_trivial:
                rho = np.minimum(rho, 1.0)
            # zero exclusion: a family with one stable member (here: every corner) is
            # stable iff 0 is outside its value set on the whole contour
            # (and designs with a zero of Z_c next to the axis: the box's samples step over it)
            self._box_verdict(theta, stable, undecided, None, deep[:, self.stab_idx].any(axis=1) | near_any)
            for b, ((idx, _), g) in enumerate(zip(self.stability_groups.values(), groups.values())):
                self._box_verdict(theta, g[0], g[1], [b], deep[:, idx].any(axis=1) | near_any)
        out = {
            "stable": stable,
            "vector_margin": np.where(stable, rho, np.nan),
            "min_return_difference": rho,
            "transparency_cost": self.transparency_cost(theta),
            "rhp_poles": np.where(undecided, -1, rhp),
            "marginal": undecided,
        }
        for name, g in groups.items():
            out[f"stable_{name}"] = g[0]
        return out

    #: Radii of the zeros of Z_c that the contour surely encloses, as multiples of
    #: (ε, ω_max): beyond ω_max/10 the implicit closing arc may pass near a zero.
    VISIBLE_RADII = (2.0, 0.1)

    def _open_loop_poles(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop RHP poles of L: plant poles plus RHP zeros of Z_c, (all, surely inside the contour).

        A zero of Z_c inside the indentation (|s| < ε) or beyond the grid
        is a pole of L that the contour does not enclose: counted in the
        first array, not in the second.  Structures whose
        ``rhp_impedance_zeros`` takes no ``radii`` are taken to have their
        zeros inside the contour.
        """
        count = self.structure.rhp_impedance_zeros
        total = np.asarray(count(theta), dtype=int)
        try:
            takes_radii = "radii" in inspect.signature(count).parameters
        except (TypeError, ValueError):
            takes_radii = False
        if not takes_radii:
            return self.p_rhp + total, self.p_rhp + total
        lo, hi = self.VISIBLE_RADII
        # with a per-design indentation (:meth:`_indentation`) every RHP zero of Z_c
        # (down to EPS_FLOOR) is at least 4 indentation radii from s = 0, so inside
        r_lo = EPS_FLOOR if self._low_frequency() is not None else lo * self.omega[0]
        inner = np.asarray(count(theta, radii=(r_lo, hi * self.omega[-1])), dtype=int)
        return _add_counts(self.p_rhp, total), _add_counts(self.p_rhp, inner)

    def _verdict(self, wind, ok, p_ol, idx, zero):
        """(stable, undecided, rhp) at the contour corners ``idx`` (and the Z_eq ≡ 0 corner when ``zero``).

        ``p_ol`` = (all, inside) open-loop RHP poles of L per design (see
        :meth:`_open_loop_poles`), −1 where Z_c has a zero on the imaginary
        axis: such a design is never decided stable (marginal).  With
        W the winding number, inside − W ≤ Z_enclosed ≤ all − W: a corner is
        decided unstable when the lower bound is > 0, and decided at all only
        when the bounds agree or prove instability.
        """
        p_all, p_in = p_ol
        axis = ((p_all < 0) | (p_in < 0))[:, None]
        z = p_all[:, None] - wind[:, idx]
        z_lo = p_in[:, None] - wind[:, idx]
        exact = (p_all == p_in)[:, None]
        proved = ok[:, idx] & ~axis & (z_lo > 0)
        decided = (ok[:, idx] & ~axis & exact & (z >= 0)) | proved
        z = np.where(exact, z, z_lo)
        unstable = (decided & (z > 0)).any(axis=1)
        # undecided only when no corner already proves instability
        undecided = (~decided.all(axis=1) | axis[:, 0]) & ~unstable
        rhp = np.where(decided, z, 0).max(axis=1, initial=0)
        if zero:
            # no feedback: every unstable pole of P and Y counts, wherever it lies
            rhp = np.maximum(rhp, p_all)
            unstable |= p_all > 0
            undecided &= ~unstable
        return (rhp == 0) & ~undecided, undecided, rhp

    def _box_verdict(self, theta, stable, undecided, boxes, deep=None) -> None:
        """Zero exclusion of ``boxes`` (indices, None: all) for the designs ``stable`` at their corners, in place.

        ``deep`` marks designs whose corners needed an indentation below ε: the
        zero exclusion samples the grid's contour only, so they stay undecided.
        """
        idx = np.flatnonzero(stable)
        hit, box_ok = self._box_stability(theta[idx], boxes)
        if deep is not None:
            box_ok &= ~deep[idx]
        stable[idx] = box_ok
        undecided[idx] = ~hit & ~box_ok

    def stable_at(self, theta, corners, marginal: bool = False):
        """Closed-loop stable (decided, not marginal) at every given corner.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)
        corners : array_like, shape (n, 3)
            (m_eq, b_eq, k_eq) [kg, N s/m, N/m], e.g. ``[[0, 0, k_e]]`` for
            the loop of T_disp at environment stiffness k_e.
        marginal : bool
            Also return where the verdict is undecided (not proved unstable).

        Returns
        -------
        ndarray of bool, shape (n_sets,)
            Stable; with ``marginal``, the tuple (stable, undecided).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        corners = np.atleast_2d(np.asarray(corners, dtype=float))
        key = corners.tobytes()
        ev = self._stable_at.get(key)
        if ev is None:
            # the same grids and kernel choice, the corner test only (corners mode)
            ev = DesignEvaluator(self.structure, self.plant, corners, corners, self.robustness_grid,
                                 self.transparency, self.dense_factors,
                                 use_kernel=self._basis is not None or self._sections is not None)
            self._stable_at[key] = ev
        ev.dense_factors = self.dense_factors
        out = ev.evaluate(theta)
        return (out["stable"], out["marginal"]) if marginal else out["stable"]

    #: Section evaluators kept (an SCP front meets a new α at nearly every design).
    SECTION_CACHE = 32

    def _evaluate_sections(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`evaluate` through the structure's affine sections (compiled kernel per group).

        The structure's ``affine_sections(theta)`` returns ``(keys, inverse,
        reduced)``: designs with equal ``keys[inverse]`` are designs
        ``reduced`` of the affine ``section_structure(key)`` (for
        foac-free-alpha: FOAC(α) in (m_F, b_F)).  Each group is evaluated by
        an evaluator of that structure sharing this one's θ-independent data,
        so a design gets exactly the metrics of the fixed-α structure, at the
        kernel's speed.
        """
        keys, inverse, reduced = self.structure.affine_sections(theta)
        if not keys.size:
            # no design: a section's empty result has the keys and dtypes of the other paths
            mid = np.array([[0.5 * (p.lower + p.upper) for p in self.structure.parameters]])
            return self._section(self.structure.affine_sections(mid)[0][0]).evaluate(reduced)
        out: dict[str, np.ndarray] = {}
        # a loop over distinct groups (α values), each evaluated vectorised
        for k, key in enumerate(keys):
            rows = np.flatnonzero(inverse == k)
            r = self._section(key).evaluate(reduced[rows])
            for name, v in r.items():
                if name not in out:
                    out[name] = np.empty(theta.shape[0], dtype=v.dtype)
                out[name][rows] = v
        return out

    def _section(self, key) -> "DesignEvaluator":
        """The cached evaluator of ``section_structure(key)`` (θ-independent arrays shared)."""
        sub = self._sections.pop(key, None)
        if sub is None:
            st = self.structure.section_structure(key)
            sub = copy.copy(self)
            sub.structure, sub._sections, sub._dense = st, None, {}
            sub._basis = st.affine_basis(self.path)
            sub._cost_basis = st.affine_basis(self.s_cost)
            if self._fine_g is None:
                s_fine = 1j * self.robustness_grid.denser(self.refine_factor).omega()
                self._fine_g = (s_fine, self._g(s_fine))
            sub._fine = (st.affine_basis(self._fine_g[0]), self._fine_g[1])
            while len(self._sections) >= self.SECTION_CACHE:
                self._sections.pop(next(iter(self._sections)))
        self._sections[key] = sub  # most recently used last
        # settings the caller may change after the copy (epsilon_front switches the
        # dense re-sampling off for its candidate grid) are the parent's at every call
        sub.dense_factors = self.dense_factors
        return sub

    # ------------------------------------------------------------ box worst case
    #: Largest number of (set, frequency) samples per numpy block of the box metrics.
    BOX_BLOCK = 1_000_000

    def _box_axis_terms(self, factor: int):
        """s, a0 and a of the robustness box on the axis grid ``factor`` times denser (cached)."""
        key = ("axis", factor)
        if key not in self._box_cache:
            s = 1j * self.robustness_grid.denser(factor).omega() if factor > 1 else 1j * self.omega
            self._box_cache[key] = (s, *box_terms(self.plant(s), s, self.robustness_box))
        return self._box_cache[key]

    def _box_margin(self, theta: np.ndarray) -> np.ndarray:
        """Exact min over ω and over the robustness box of |1 + L(jω)| [-], shape (n_sets,).

        The zonotope distance is sampled on the robustness grid, then on a
        grid :attr:`refine_factor` times denser within one coarse step of the
        sampled minimum (as the corner refinement does).  No parabola: the
        distance is only piecewise smooth in ω (its nearest feature switches
        between vertices and edges), and a vertex estimate through such a
        switch falls below the true minimum; every value returned is attained.
        """
        s, a0, a = self._box_axis_terms(1)
        sf, a0f, af = self._box_axis_terms(self.refine_factor)
        r = self.refine_factor
        if self._basis is not None:
            # compiled: the same samples and candidates, about 20x faster than the numpy blocks
            b, fb = self._basis, self._fine_terms()[0]
            return affine_box_margin(theta, b.phi0[self.n_arc :], b.phi[:, self.n_arc :], a0, a,
                                     fb.phi0, fb.phi, a0f, af, r)
        n_f = sf.size
        out = np.empty(theta.shape[0])
        block = max(1, self.BOX_BLOCK // max(s.size, 2 * r + 1))
        for i in range(0, theta.shape[0], block):
            th = theta[i : i + block]
            inv = 1.0 / self.structure.impedance(s, th)
            d = zonotope_distance(1.0 + a0 * inv, a[:, None, :] * inv[None])
            j = np.argmin(d, axis=1)
            # fine window of ±r fine samples around the coarse minimum, per set
            idx = np.clip(j[:, None] * r + np.arange(-r, r + 1)[None, :], 0, n_f - 1)
            rows = np.repeat(np.arange(th.shape[0]), idx.shape[1])
            invf = (1.0 / self.structure.impedance_pairwise(sf[idx.ravel()], th[rows])).reshape(idx.shape)
            df = zonotope_distance(1.0 + a0f[idx] * invf, af[:, idx] * invf[None])
            out[i : i + block] = np.minimum(df.min(axis=1), d[np.arange(th.shape[0]), j])
        return out

    def _box_path_terms(self, factor: int):
        """Contour path ``factor`` times denser, s/P on it, per stability box the polynomial terms, and the arc length (cached)."""
        key = ("path", factor)
        if key not in self._box_cache:
            # the arc is re-sampled as densely as the axis: with a small b_F, s Z_c/P is
            # small on the indentation and the polynomial plane needs fine arc steps
            n_arc = self.n_arc * factor
            path = self.path if factor == 1 else contour_path(self.robustness_grid.denser(factor).omega(), n_arc + 1)
            terms = []
            for box in self.stability_boxes:
                lo = np.array([box.m_eq[0], box.b_eq[0], box.k_eq[0]])
                hi = np.array([box.m_eq[1], box.b_eq[1], box.k_eq[1]])
                mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
                powers = (path**2, path, np.ones_like(path))
                z0 = mid[0] * powers[0] + mid[1] * powers[1] + mid[2]
                gz = np.array([h * p for h, p in zip(half, powers) if h > 0], dtype=complex).reshape(-1, path.size)
                terms.append((z0, gz))
            self._box_cache[key] = (path, path / self.plant(path), terms, n_arc)
        return self._box_cache[key]

    def _box_path_kernel_terms(self, factor: int):
        """The compiled zero exclusion's inputs on the path ``factor`` times denser (cached).

        Affine basis of Z_c on the path, s/P, and per stability box the
        midpoint polynomial (n_box, n_path) and the zero-padded generators
        (n_box, n_gen, n_path).
        """
        key = ("kernel", factor)
        if key not in self._box_cache:
            path, sp, terms, n_arc = self._box_path_terms(factor)
            z0 = np.array([t[0] for t in terms], dtype=complex)
            gz = np.zeros((len(terms), max(t[1].shape[0] for t in terms), path.size), dtype=complex)
            for b, (_, g) in enumerate(terms):
                gz[b, : g.shape[0]] = g
            self._box_cache[key] = (path, sp, z0, gz, n_arc)
        path, sp, z0, gz, n_arc = self._box_cache[key]
        # the basis belongs to this evaluator's structure (``_box_cache`` is shared with
        # the affine-section evaluators of foac-free-alpha; ``_dense`` is not)
        if factor == 1:
            return self._basis, sp, z0, gz, n_arc
        if ("box", factor) not in self._dense:
            self._dense[("box", factor)] = self.structure.affine_basis(path)
        return self._dense[("box", factor)], sp, z0, gz, n_arc

    def _box_stability(self, theta: np.ndarray, boxes=None) -> tuple[np.ndarray, np.ndarray]:
        """Zero exclusion of 1 + L over the stability boxes along the indented contour.

        For s on the contour, 0 is in the value set of 1 + L = 1 + P Z_eq/Z_c
        over a box iff it is in the value set of s Z_c/P + (m s² + b s + k),
        the same set times the box-independent, nonzero s Z_c/P.  Both are
        zonotopes (:func:`zonotope_distance`).  Between two samples the set
        moves by at most D = |Δc| + Σ|Δg_k| (Hausdorff distance of the
        chord-interpolated sets) plus the deviation of the true curves from
        their chords, taken as the local second differences S (about 8× the
        deviation, as in the winding test's :data:`TRUST_RATIO`); an interval
        is *proved* free of 0 when (d_j + d_{j+1} − D)/2 > TRUST_RATIO · S in
        either of the two planes (the f-plane suits high frequencies, where
        the delay turns s Z_c/P quickly but L is small; the polynomial plane
        suits the indentation, where k_eq/s is large).  Undecided sets are
        re-sampled on the dense grids (``dense_factors``).

        Parameters
        ----------
        theta : ndarray, shape (n_sets, n_params)
        boxes : sequence of int, optional
            Indices into ``stability_boxes`` to test; default all.

        Returns
        -------
        hit : ndarray of bool, shape (n_sets,)
            0 is in a sampled value set: some member of a box has a
            closed-loop pole on the contour (not robustly stable, decided).
        ok : ndarray of bool, shape (n_sets,)
            0 proved outside every value set along the whole contour.
        """
        n = theta.shape[0]
        hit = np.zeros(n, dtype=bool)
        ok = np.zeros(n, dtype=bool)
        todo = np.arange(n)
        for factor in (1, *self.dense_factors):
            if not todo.size:
                break
            if self._basis is not None:
                basis, sp, z0, gz, n_arc = self._box_path_kernel_terms(factor)
                if boxes is not None:
                    z0, gz = np.ascontiguousarray(z0[boxes]), np.ascontiguousarray(gz[boxes])
                hit[todo], ok[todo] = affine_box_stability(theta[todo], basis.phi0, basis.phi, sp, z0, gz, n_arc, TRUST_RATIO)
                todo = todo[~hit[todo] & ~ok[todo]]
                continue
            path, sp, terms, n_arc = self._box_path_terms(factor)
            if boxes is not None:
                terms = [terms[b] for b in boxes]
            block = max(1, self.BOX_BLOCK // path.size)
            for i in range(0, todo.size, block):
                sel = todo[i : i + block]
                w = self.structure.impedance(path, theta[sel]) * sp[None, :]  # s Z_c / P
                h_all, ok_all = np.zeros(sel.size, bool), np.ones(sel.size, bool)
                for z0, gz in terms:
                    h_b, ok_b = _zero_exclusion(w, z0, gz, n_arc)
                    h_all |= h_b
                    ok_all &= ok_b
                hit[sel] = h_all
                ok[sel] = ok_all & ~h_all
            todo = todo[~hit[todo] & ~ok[todo]]
        return hit, ok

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
        basis, g = self._fine_terms()
        center = jmin * self.refine_factor
        return affine_refine_minima(theta, basis.phi0, basis.phi, g, center, rob, self.refine_factor)

    def _fine_terms(self):
        """Affine basis of Z_c and P Z_eq per corner on the axis grid ``refine_factor`` times denser (cached)."""
        if self._fine is None:
            omega = self.robustness_grid.denser(self.refine_factor).omega()
            s = 1j * omega
            self._fine = (self.structure.affine_basis(s), self._g(s))
        return self._fine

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

    def _low_frequency(self):
        """The plant's low-frequency model (:func:`~robust_phri.model.lowfreq.low_frequency_plant`), or None.

        None also where the structure does not give ``impedance_terms``: then
        every contour keeps the grid's indentation ε.
        """
        if self._low is None:
            has_terms = type(self.structure).impedance_terms is not Structure.impedance_terms
            lf = low_frequency_plant(self.plant, float(self.omega[0])) if has_terms else None
            self._low = lf if lf is not None else False
        return self._low or None

    def _indentation(self, theta: np.ndarray, corners: np.ndarray) -> np.ndarray:
        """Indentation radius per (design, corner) [rad/s], shape (n_sets, n_corners).

        ε (the grid's first frequency) where the closed right half-disc of
        radius ε provably holds no closed-loop root (no zero of
        h = s Z_c + P E) and no zero of Z_c closer than 2ε; otherwise a quarter
        of the proved root-free radius (:func:`~robust_phri.model.lowfreq.root_free_radius`),
        0 where none could be proved.  Only the columns ``corners`` (bool mask)
        are computed.
        """
        eps = float(self.omega[0])
        lf = self._low_frequency()
        if lf is None or not theta.shape[0]:
            return np.full((theta.shape[0], self.corners.shape[0]), eps)
        coef, expo = self.structure.impedance_terms(theta)
        return indentation_radii(coef, expo, self.corners, corners, lf, eps)

    def _deep_path(self, decades: int, factor: int):
        """Contour on the grid ``factor`` times denser, extended ``decades`` below ε at the same spacing, and P on it (cached)."""
        key = (decades, factor)
        if key not in self._ext_cache:
            omega = self.omega if factor == 1 else self.robustness_grid.denser(factor).omega()
            ratio = omega[1] / omega[0]
            n_low = int(math.ceil(decades * math.log(10.0) / math.log(ratio)))
            low = omega[0] * ratio ** -np.arange(n_low, 0, -1, dtype=float)
            path = contour_path(np.concatenate([low, omega]))
            n_in = path.size - omega.size  # the arc and the axis below ε: the low-frequency model of P
            p = np.concatenate([np.asarray(self._low.model(path[:n_in]), dtype=complex), self.plant(1j * omega)])
            self._ext_cache[key] = (path, p)
        return self._ext_cache[key]

    def _deep_winding(self, theta, deep, eps_ext, wind, ok) -> None:
        """Winding numbers of the pairs ``deep`` on contours indented below ``eps_ext``, in place.

        The indentation is rounded down to whole decades below ε (designs are
        grouped by it); an untrusted count is re-sampled on the dense grids.
        Pairs whose radius is below :data:`~robust_phri.model.lowfreq.EPS_FLOOR`
        (or none was proved) stay undecided.
        """
        eps = float(self.omega[0])
        for c in np.flatnonzero(deep.any(axis=0)):
            rows = np.flatnonzero(deep[:, c])
            e2 = eps_ext[rows, c]
            fine = e2 >= EPS_FLOOR
            wind[rows[~fine], c], ok[rows[~fine], c] = 0, False
            rows, e2 = rows[fine], e2[fine]
            decades = np.ceil(np.log10(eps / e2) - 1e-12).astype(int)
            for d in np.unique(decades):
                todo = rows[decades == d]
                for factor in (1, *self.dense_factors):
                    if not todo.size:
                        break
                    path, p = self._deep_path(int(d), factor)
                    g = p * equivalent_impedance(path, *self.corners[c])
                    chunk = max(1, 2_000_000 // path.size)
                    for i in range(0, todo.size, chunk):
                        sel = todo[i : i + chunk]
                        with np.errstate(all="ignore"):
                            f = 1.0 + g[None, :] / self.structure.impedance(path, theta[sel])
                        wind[sel, c], ok[sel, c] = winding_from_samples(f)
                    todo = todo[~ok[todo, c]]

    #: A zero z of Z_c with |Re z| ≤ AXIS_RATIO |Im z| (and ε < |Im z| < ω_max) is "next to the axis".
    AXIS_RATIO = 0.05
    #: Samples of the asinh-spaced cluster around ω = |Im z| on the grid (AXIS_DENSE on the dense grids).
    AXIS_CLUSTER = 401
    AXIS_DENSE = 1601
    #: The cluster covers |ω − |Im z|| ≤ AXIS_SPAN grid steps.
    AXIS_SPAN = 4.0

    def _axis_zeros(self, theta):
        """The zeros of Z_c next to the imaginary axis, (n_sets, n_zeros) complex with NaN elsewhere, or None.

        None where the structure gives no ``impedance_zeros`` or no design has such a zero.
        """
        if not theta.shape[0]:
            return None
        z = self.structure.impedance_zeros(theta)
        if z is None:
            return None
        z = np.atleast_2d(np.asarray(z, dtype=complex))
        w0, sig = np.abs(z.imag), np.abs(z.real)
        with np.errstate(invalid="ignore"):
            near = (np.isfinite(z) & (sig <= self.AXIS_RATIO * w0)
                    & (w0 > 2.0 * self.omega[0]) & (w0 < 0.5 * self.omega[-1]))
        near &= z.imag >= 0  # one of a conjugate pair (the contour is the upper half)
        near &= z.real != 0  # on the axis: Z_c's zero count is −1, the design is undecided anyway
        if not near.any():
            return None
        return np.where(near, z, np.nan)

    def _axis_path(self, decades: int, factor: int):
        """Base contour (grid ``factor`` times denser, ``decades`` deeper indentation), P on it, grid ratio."""
        key = ("axis", decades, factor)
        if key not in self._ext_cache:
            omega = self.omega if factor == 1 else self.robustness_grid.denser(factor).omega()
            if decades == 0:
                path = contour_path(omega)
                p = self.plant(path)
            else:
                path, p = self._deep_path(decades, factor)
            self._ext_cache[key] = (path, np.asarray(p, dtype=complex), float(omega[1] / omega[0]))
        return self._ext_cache[key]

    def _axis_winding(self, theta, near, stab, deep, eps_ext, wind, ok) -> None:
        """Winding numbers, in place, of the designs with a zero of Z_c next to the axis (``near``).

        Their contour (the grid's, or the deeper one of :meth:`_deep_winding`)
        gets, around every such zero z, samples ω = |Im z| + |Re z| sinh(u) with
        u evenly spaced: the step is a fixed fraction of the distance from the
        pole of L, from |Re z| out to a few grid steps.  An untrusted count is
        re-sampled on the dense grids (and a denser cluster); still untrusted, the
        pair stays undecided.  This replaces the counts of the grid's samples.
        """
        rows_all = np.flatnonzero(np.isfinite(near).any(axis=1))
        eps = float(self.omega[0])
        zr = near[rows_all]
        w0 = np.abs(zr.imag)
        sig = np.abs(zr.real)
        for c in np.flatnonzero(stab):
            e2 = eps_ext[rows_all, c]
            dcol = deep[rows_all, c]
            fine = ~dcol | (e2 >= EPS_FLOOR)
            decades = np.where(dcol & fine, np.ceil(np.log10(eps / np.where(fine, e2, eps)) - 1e-12), 0).astype(int)
            for d in np.unique(decades[fine]):
                todo = np.flatnonzero(fine & (decades == d))
                for factor in (1, *self.dense_factors):
                    if not todo.size:
                        break
                    path, p, ratio = self._axis_path(int(d), factor)
                    n_u = self.AXIS_CLUSTER if factor == 1 else self.AXIS_DENSE
                    chunk = max(1, 2_000_000 // (path.size + n_u * zr.shape[1]))
                    for i in range(0, todo.size, chunk):
                        sel = todo[i : i + chunk]
                        rows = rows_all[sel]
                        wz, sz, valid = w0[sel], sig[sel], np.isfinite(zr[sel])  # (k, n_zeros)
                        wz, sz = np.where(valid, wz, 1.0), np.where(valid, sz, 1.0)
                        span = self.AXIS_SPAN * (ratio - 1.0) * wz
                        u_max = np.arcsinh(span / sz)
                        u = np.linspace(-1.0, 1.0, n_u)
                        om = wz[:, :, None] + sz[:, :, None] * np.sinh(u_max[:, :, None] * u)
                        # zeros not next to the axis (NaN): their samples repeat ω_max, the contour's end
                        om = np.where(valid[:, :, None], om, path[-1].imag)
                        om = np.clip(om, abs(path[0]), path[-1].imag)  # inside the contour's axis part
                        om = om.reshape(sel.size, -1)
                        s_cl = 1j * om
                        p_cl = self.plant(s_cl)
                        s_all = np.concatenate([np.broadcast_to(path, (sel.size, path.size)), s_cl], axis=1)
                        p_all = np.concatenate([np.broadcast_to(p, (sel.size, p.size)), p_cl], axis=1)
                        order = np.argsort(s_all.imag, axis=1, kind="stable")
                        s_all = np.take_along_axis(s_all, order, axis=1)
                        p_all = np.take_along_axis(p_all, order, axis=1)
                        n_s = s_all.shape[1]
                        th = np.repeat(theta[rows], n_s, axis=0)
                        with np.errstate(all="ignore"):
                            zc = self.structure.impedance_pairwise(s_all.ravel(), th).reshape(sel.size, n_s)
                            g = p_all * equivalent_impedance(s_all.ravel(), *self.corners[c]).reshape(sel.size, n_s)
                            f = 1.0 + g / zc
                        wind[rows, c], ok[rows, c] = winding_from_samples(f)
                    todo = todo[~ok[rows_all[todo], c]]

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
        falls 3 dB on the grid, and where the loop of T_disp (Z_eq = k_e/s)
        is not closed-loop stable (:meth:`stable_at` at ``[[0, 0, k_e]]``):
        the magnitude of an unstable T_disp is no bandwidth.

        Parameters
        ----------
        theta : array_like, shape (n_sets, n_params)
        k_e : float
            Environment stiffness [N/m], > 0.
        grid : FrequencyGrid, optional
            Search grid; default 1e-3–1e3 Hz, 200 points per decade (for a
            measured plant, clipped to its measured range).
        """
        if not k_e > 0:
            raise ValueError(f"cut-off stiffness k_e must be > 0 N/m, got {k_e!r}")
        if grid is None:
            grid = FrequencyGrid(1e-3, 1e3, 200)
            rng = getattr(self.plant, "frequency_range_hz", None)
            if rng is not None:
                # measured plants are not extrapolated: search within their data
                grid = FrequencyGrid(max(1e-3, rng[0]), min(1e3, rng[1]), 200)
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
        stable = self.stable_at(theta, [[0.0, 0.0, float(k_e)]])
        return np.where(found & stable, np.exp(lf), np.nan)


def _zero_exclusion(w: np.ndarray, z0: np.ndarray, gz: np.ndarray, n_arc: int) -> tuple[np.ndarray, np.ndarray]:
    """Sampled zero-exclusion test of one box (see ``DesignEvaluator._box_stability``).

    Parameters
    ----------
    w : ndarray of complex, shape (n, n_path)
        s Z_c / P along the contour [N/m].
    z0 : ndarray of complex, shape (n_path,)
        m̄ s² + b̄ s + k̄ at the box midpoint [N/m].
    gz : ndarray of complex, shape (n_gen, n_path)
        Half-width generators s² Δm/2, s Δb/2, Δk/2 [N/m].
    n_arc : int
        Index of the path sample j ε where the indentation arc meets the axis.

    Returns
    -------
    hit, ok : ndarray of bool, shape (n,)
    """
    c_z = w + z0[None, :]
    g_z = np.broadcast_to(gz[:, None, :], (gz.shape[0], *w.shape))
    d_z = zonotope_distance(c_z, g_z)
    hit = (d_z <= 0).any(axis=1)
    inv = 1.0 / w
    c_f = c_z * inv
    g_f = g_z * inv[None]
    proved = np.zeros((w.shape[0], w.shape[1] - 1), dtype=bool)
    for c, g, d in ((c_z, g_z, d_z), (c_f, g_f, d_z * np.abs(inv))):
        move = np.abs(np.diff(c, axis=-1)) + np.abs(np.diff(g, axis=-1)).sum(axis=0)
        sec = np.abs(np.diff(c, 2, axis=-1)) + np.abs(np.diff(g, 2, axis=-1)).sum(axis=0)
        sec = np.concatenate([sec[:, :1], sec, sec[:, -1:]], axis=1)  # per sample, ends repeated
        # the path has a kink at j ε (arc step ε π/16, then axis steps): there the
        # second difference measures the kink, not the curvature of either piece, so
        # each neighbouring interval takes its own piece's value
        sec[:, n_arc] = np.minimum(sec[:, n_arc - 1], sec[:, n_arc + 1])
        allow = TRUST_RATIO * np.maximum(sec[:, :-1], sec[:, 1:])
        # an interval is proved free of 0 in either plane
        proved |= 0.5 * (d[:, :-1] + d[:, 1:] - move) > allow
    ok = proved.all(axis=1)
    # beyond ω_max every member must have settled near 1 + L = 1
    settled = np.abs(c_f[:, -1] - 1.0) + np.abs(g_f[:, :, -1]).sum(axis=0) < 0.5
    return hit, ok & settled & ~hit


def _bounding_box(corners: np.ndarray) -> ImpedanceBounds:
    """The (m_eq, b_eq, k_eq) box spanned by corners, shape (n, 3)."""
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    return ImpedanceBounds((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), (float(lo[2]), float(hi[2])))


def _add_counts(p_plant: int, zeros: np.ndarray) -> np.ndarray:
    """Plant RHP poles plus RHP zeros of Z_c; −1 (a zero on the imaginary axis) stays −1."""
    return np.where(zeros < 0, -1, p_plant + zeros)


def _stab_index(corners: np.ndarray, stab: np.ndarray) -> np.ndarray:
    """Indices into ``corners`` of the rows of ``stab`` with Z_eq ≢ 0 (the zero corner needs no contour)."""
    return np.array([_row_index(corners, c) for c in stab if np.any(c != 0)], dtype=int)


def _row_index(rows: np.ndarray, row: np.ndarray) -> int:
    return int(np.flatnonzero(np.all(rows == row, axis=1))[0])
