"""The design evaluator: stability, ρ and C of arrays of parameter sets.

* Robustness (eq. 8): ρ = min_ω |1 + L(jω)| (the vector margin 1/‖S‖∞),
  minimised over the impedance corners (the paper's *conservative* ρ), and
  given only to parameter sets that are closed-loop stable.
* Stability: argument principle (:mod:`robust_phri.model.stability`) at every
  corner of the stability scenario(s); the pairs the grid's contour cannot
  decide are refined by :class:`~.contour.ContourWindings`.
* Transparency: :mod:`.transparency`; the box worst case: :mod:`.worst_case`;
  the cut-off: :mod:`.cutoff`.

Everything is vectorised over parameter sets and frequencies; there is no I/O.
"""

from __future__ import annotations

import copy
import functools
import inspect

import numpy as np

from ...model.impedance import ImpedanceBounds
from ...model.loop import Plant, equivalent_impedance
from ...model.lowfreq import EPS_FLOOR
from ...model.stability import TRUST_RATIO, contour_path, winding_from_samples
from ...model.structures.base import Structure
from . import names
from .contour import ContourWindings
from .cutoff import cutoff_hz
from .grids import FrequencyGrid
from .kernels import affine_contour_metrics, affine_refine_minima, min_designs, threads_for
from .small_batch import evaluate_sections_small, evaluate_small
from .transparency import TransparencySettings, cost_from_terms, cost_terms
from .worst_case import WORST_CASES, BoxWorstCase, bounding_box

__all__ = ["DesignEvaluator"]


class DesignEvaluator(BoxWorstCase, ContourWindings):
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
                                and structure.has_affine_sections) else None
        self._dense: dict[int, tuple] = {}
        self._low = None  # LowFrequencyPlant, or False where the indentation stays ε (built on first use)
        self._ext_cache: dict = {}  # (decades, factor) -> contour with a deeper indentation, P on it
        self._fine = None
        self._fine_g = None  # (s, P Z_eq) on the refinement grid, shared by the section evaluators
        self._section_low: dict = {}  # has_impedance_terms -> the sections' ``_low``
        self.refine_factor = 64

        self.s_cost = 1j * transparency.omega()
        self.p_cost_abs = np.abs(plant(self.s_cost))
        self._cost_terms = None
        self._cost_parts = None  # real and imaginary parts of the cost basis, contiguous
        self._masks = None  # (robustness, stability) corner masks, built on first use
        self._gmasks = None  # corner masks of the stability test and of each group (fused path)
        self._cost_basis = structure.affine_basis(self.s_cost) if structure.is_affine else None

        if worst_case not in WORST_CASES:
            raise ValueError(f"worst_case must be one of {WORST_CASES}, got {worst_case!r}")
        self.worst_case = worst_case
        if worst_case == "box":
            self.robustness_box = robustness_box or bounding_box(rob)
            if stability_boxes is not None:
                self.stability_boxes = tuple(stability_boxes)
            elif groups:
                self.stability_boxes = tuple(bounding_box(v) for v in groups.values())
            else:
                self.stability_boxes = (bounding_box(stab),)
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
            p0r, p0i, pr, pi = self._cost_real_parts()
            zr = p0r + theta[:, 0:1] * pr[0]
            zi = p0i + theta[:, 0:1] * pi[0]
            for k in range(1, theta.shape[1]):
                zr += theta[:, k : k + 1] * pr[k]
                zi += theta[:, k : k + 1] * pi[k]
            z_abs = np.hypot(zr, zi)
        else:
            z_abs = np.abs(self.structure.impedance(self.s_cost, theta))
        return cost_from_terms(z_abs, self._cost_terms_once())

    def _cost_real_parts(self):
        """Real and imaginary parts of the affine cost basis, contiguous (built on first use)."""
        if self._cost_parts is None:
            b = self._cost_basis
            self._cost_parts = (np.ascontiguousarray(b.phi0.real), np.ascontiguousarray(b.phi0.imag),
                                np.ascontiguousarray(b.phi.real), np.ascontiguousarray(b.phi.imag))
        return self._cost_parts

    def _cost_terms_once(self):
        """The weights and the θ-independent offset of C (:func:`~.transparency.cost_terms`, once)."""
        if self._cost_terms is None:
            self._cost_terms = cost_terms(self.p_cost_abs, self.transparency)
        return self._cost_terms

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

        Notes
        -----
        A batch the contour kernels run serially (below
        :data:`~.kernels.PARALLEL_MIN_DESIGNS`) of an affine structure, or in
        corners mode of one with ``section_bases``, takes the fused path of
        :mod:`.small_batch` (about 0.07 ms for one design instead of 0.2 ms
        in corners mode; the same bits).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        # a degenerate design (Z_c = 0 or overflowing at a sample) has NaN/inf metrics, not numpy warnings
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            if self._fused(theta.shape[0]):
                return self._evaluate_fused(theta)  # serial throughout
            # a batch too small for numba's threads runs on the calling thread (see ``kernels``)
            with threads_for(theta.shape[0], box=self.worst_case == "box"):
                return self._evaluate(theta)

    #: Take the fused path of :mod:`.small_batch` for the batches the kernels run serially
    #: (False: always the general path; the tests compare both).
    FUSED = True

    def _fused(self, n: int) -> bool:
        """The batch of ``n`` designs takes the fused small-batch path (affine, or sections in corners mode; serial sizes)."""
        if not (self.FUSED and 0 < n < min_designs() and self.structure.parameters):
            return False
        if self._sections is not None:
            return self.worst_case == "corners" and hasattr(self.structure, "section_bases")
        return self._basis is not None

    def _evaluate_fused(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`evaluate` by :mod:`.small_batch`; its hard cases by the general path."""
        if self._sections is not None:
            out, rows = evaluate_sections_small(self, theta)
            general = self._evaluate_sections
        else:
            out, rows = evaluate_small(self, theta)
            general = self._evaluate_general
        if rows.size:
            with threads_for(rows.size):
                rest = general(theta[rows])
            for name, v in rest.items():
                out[name][rows] = v
        return out

    def _evaluate(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`evaluate` of a 2-D float array."""
        if self._sections is not None and not self._fused(theta.shape[0]):
            return self._evaluate_sections(theta)
        if self._fused(theta.shape[0]):
            return self._evaluate_fused(theta)
        return self._evaluate_general(theta)

    def _evaluate_general(self, theta: np.ndarray, contour=None) -> dict[str, np.ndarray]:
        """:meth:`evaluate` of a 2-D float array by the general path (every structure and mode).

        ``contour``: the ``(rho2, wind, ok)`` of :meth:`_sampled_contour`
        already computed (a plant set's one compiled pass over all its
        models, :meth:`stacked_contour`); the arrays are modified in place.
        """
        rob, stab = self._corner_masks()
        rho2, wind, ok = self._sampled_contour(theta, rob, stab) if contour is None else contour
        deep, eps_ext, near_any = self._decide_windings(theta, stab, wind, ok)
        p_ol = self._open_loop_poles(theta)
        stable, undecided, rhp = self._verdict(wind, ok, p_ol, self.stab_idx, self.stab_zero)
        rho = np.sqrt(rho2)
        groups = {name: self._verdict(wind, ok, p_ol, idx, zero)
                  for name, (idx, zero) in self.stability_groups.items()}
        if self.worst_case == "box":
            rho = self._box_worst_case(theta, rho, stable, undecided, groups, deep, near_any)
        out = {
            names.STABLE: stable,
            names.VECTOR_MARGIN: np.where(stable, rho, np.nan),
            "min_return_difference": rho,
            names.TRANSPARENCY_COST: self.transparency_cost(theta),
            "rhp_poles": np.where(undecided, -1, rhp),
            names.MARGINAL: undecided,
        }
        for name, g in groups.items():
            out[names.stable_column(name)] = g[0]
        return out

    def _corner_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """(robustness, stability) masks over :attr:`corners` (built on first use)."""
        if self._masks is None:
            n_c = self.corners.shape[0]
            rob = np.zeros(n_c, dtype=bool)
            rob[self.rob_idx] = True
            stab = np.zeros(n_c, dtype=bool)
            stab[self.stab_idx] = True
            for idx, _ in self.stability_groups.values():
                stab[idx] = True
            self._masks = (rob, stab)
        return self._masks

    def _group_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Corner masks (n_groups + 1, n_corners) of the stability test and of each group, and their Z_eq ≡ 0 flags."""
        if self._gmasks is None:
            groups = [(self.stab_idx, self.stab_zero), *self.stability_groups.values()]
            masks = np.zeros((len(groups), self.corners.shape[0]), dtype=bool)
            for q, (idx, _) in enumerate(groups):
                masks[q, idx] = True
            self._gmasks = (masks, np.array([z for _, z in groups], dtype=bool))
        return self._gmasks

    def stackable(self, n: int) -> bool:
        """A batch of ``n`` designs whose contour pass can be one compiled pass with other plants' corners.

        Affine structures in corners mode on the general path (the batch is
        not one of the fused small-batch path's).
        """
        return self._basis is not None and self._sections is None and self.worst_case == "corners" and not self._fused(n)

    @staticmethod
    def stacked_contour(evaluators, theta) -> list:
        """``contour`` arguments of :meth:`_evaluate_general` for evaluators differing only in the plant.

        One call of the compiled contour kernel over every evaluator's
        corners (Z_c once per sample, shared by all of them); each
        evaluator then refines its own minima.  Per corner the kernel's
        results do not depend on the other corners: each slice is what the
        evaluator's own pass gives, bit for bit.
        """
        first = evaluators[0]
        masks = [ev._corner_masks() for ev in evaluators]
        g = np.vstack([ev.g_path for ev in evaluators])
        rob = np.concatenate([m[0] for m in masks])
        stab = np.concatenate([m[1] for m in masks])
        ymin, jmin, wind, ok = affine_contour_metrics(theta, first._basis.phi0, first._basis.phi, g, first.n_arc,
                                                      rob, stab, TRUST_RATIO)
        out, a = [], 0
        for ev, (rob_m, _) in zip(evaluators, masks):
            b = a + rob_m.size
            rho2 = np.minimum(ymin[:, a:b].min(axis=1), ev._refine_margin_fine(theta, jmin[:, a:b], rob_m))
            if ev.rob_trivial:
                rho2 = np.minimum(rho2, 1.0)
            out.append((rho2, np.ascontiguousarray(wind[:, a:b]), np.ascontiguousarray(ok[:, a:b])))
            a = b
        return out

    def _sampled_contour(self, theta, rob, stab):
        """(min |1 + L|² over the robustness corners, refined; winding numbers; trusted) on the grid's contour."""
        if self._basis is not None:
            ymin, jmin, wind, ok = affine_contour_metrics(
                theta, self._basis.phi0, self._basis.phi, self.g_path, self.n_arc, rob, stab, TRUST_RATIO
            )
            rho2 = np.minimum(ymin.min(axis=1), self._refine_margin_fine(theta, jmin, rob))
        else:
            ymin, jmin, wind, ok = self._contour_metrics_numpy(theta, rob, stab)
            # every corner: a golden-section search per pair is cheap next to a numpy contour pass
            rho2 = self._refine_margin(theta, ymin, jmin, rob, candidate_ratio=np.inf)
        if self.rob_trivial:
            rho2 = np.minimum(rho2, 1.0)
        return rho2, wind, ok

    def _decide_windings(self, theta, stab, wind, ok):
        """Re-sample, in place, the winding numbers the grid's contour left untrusted.

        Returns ``(deep, eps_ext, near_any)``: the (design, corner) pairs
        indented below ε and their radii, and the designs with a zero of Z_c
        next to the imaginary axis.
        """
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
        return deep, eps_ext, near_any

    def _box_worst_case(self, theta, rho, stable, undecided, groups, deep, near_any) -> np.ndarray:
        """ρ over the robustness box; the verdicts (``stable``, ``undecided``, ``groups``) over the stability boxes, in place.

        ``deep``, ``near_any``: None when no design has either (the fused path's designs).
        """
        # the corners are members of the box: the box margin is never above theirs
        rho = np.minimum(rho, self._box_margin(theta))
        if self.rob_trivial:
            rho = np.minimum(rho, 1.0)
        # zero exclusion: a family with one stable member (here: every corner) is
        # stable iff 0 is outside its value set on the whole contour
        # (and designs with a zero of Z_c next to the axis: the box's samples step over it)
        overall_deep = None if deep is None else deep[:, self.stab_idx].any(axis=1) | near_any
        if not self.stability_groups:
            self._box_verdict(stable, undecided, *self._box_stability_of(theta, stable), overall_deep)
            return rho
        # group b's box is stability_boxes[b] and the overall test takes them all: each box's
        # zero exclusion once, for the designs stable at the corners of its group or of all
        any_hit = all_ok = None
        for b, ((idx, _), g) in enumerate(zip(self.stability_groups.values(), groups.values())):
            hit, box_ok = self._box_stability_of(theta, g[0] | stable, [b])
            self._box_verdict(g[0], g[1], hit, box_ok, None if deep is None else deep[:, idx].any(axis=1) | near_any)
            any_hit = hit if any_hit is None else any_hit | hit
            all_ok = box_ok if all_ok is None else all_ok & box_ok
        self._box_verdict(stable, undecided, any_hit, all_ok & ~any_hit, overall_deep)
        return rho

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
        lo, hi = self.VISIBLE_RADII
        # with a per-design indentation (:meth:`_indentation`) every RHP zero of Z_c
        # (down to EPS_FLOOR) is at least 4 indentation radii from s = 0, so inside
        r_lo = EPS_FLOOR if self._low_frequency() is not None else lo * self.omega[0]
        radii = (r_lo, hi * self.omega[-1])
        pair = getattr(self.structure, "rhp_impedance_zero_pair", None)
        if pair is not None:  # both counts in one pass (the built-ins)
            total, inner = (np.asarray(x, dtype=int) for x in pair(theta, radii))
            return _add_counts(self.p_rhp, total), _add_counts(self.p_rhp, inner)
        total = np.asarray(count(theta), dtype=int)
        if not _takes_radii(getattr(count, "__func__", count)):
            return self.p_rhp + total, self.p_rhp + total
        inner = np.asarray(count(theta, radii=radii), dtype=int)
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
        return (out[names.STABLE], out[names.MARGINAL]) if marginal else out[names.STABLE]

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
            return self._section(self.structure.affine_sections(mid)[0][0])._evaluate(reduced)
        out: dict[str, np.ndarray] = {}
        # a loop over distinct groups (α values), each evaluated vectorised
        for k, key in enumerate(keys):
            rows = np.flatnonzero(inverse == k)
            r = self._section(key)._evaluate(reduced[rows])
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
            if self._fine_g is None:
                s_fine = 1j * self.robustness_grid.denser(self.refine_factor).omega()
                self._fine_g = (s_fine, self._g(s_fine))
            sub = copy.copy(self)
            sub.structure, sub._sections, sub._dense = st, None, {}
            sub._basis = st.affine_basis(self.path)
            sub._cost_basis = st.affine_basis(self.s_cost)
            # Z_c on the fine grid: built on first use, or only where a small batch looks
            # (:meth:`_refine_margin_fine`); the plant's low-frequency model once for all sections
            sub._fine = None
            has_terms = st.has_impedance_terms
            if has_terms not in self._section_low:
                sub._low = None
                sub._low_frequency()
                self._section_low[has_terms] = sub._low
            sub._low = self._section_low[has_terms]
            while len(self._sections) >= self.SECTION_CACHE:
                self._sections.pop(next(iter(self._sections)))
        self._sections[key] = sub  # most recently used last
        # settings the caller may change after the copy (epsilon_front switches the
        # dense re-sampling off for its candidate grid) are the parent's at every call
        sub.dense_factors = self.dense_factors
        return sub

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
        r = self.refine_factor
        center = jmin * r
        small = 0 < theta.shape[0] <= self.WINDOW_DESIGNS
        if self._fine is None and self._fine_g is not None and small and rob.any():
            # an affine section (one α of foac-free-alpha) meeting a few designs: Z_c only on
            # the fine samples the search can reach, plus one on each side so that the
            # kernel's test for the grid's ends is the full grid's; the same values
            s_f, g_f = self._fine_g
            c = center[:, rob]
            lo, hi = max(int(c.min()) - r - 1, 0), min(int(c.max()) + r + 1, s_f.size - 1)
            basis = self.structure.affine_basis(s_f[lo : hi + 1])
            g = np.ascontiguousarray(g_f[:, lo : hi + 1])
            return affine_refine_minima(theta, basis.phi0, basis.phi, g, center - lo, rob, r)
        basis, g = self._fine_terms()
        return affine_refine_minima(theta, basis.phi0, basis.phi, g, center, rob, r)

    #: Largest batch for which an affine section computes Z_c on fine windows, not the whole fine grid.
    WINDOW_DESIGNS = 16

    def _fine_terms(self):
        """Affine basis of Z_c and P Z_eq per corner on the axis grid ``refine_factor`` times denser (cached)."""
        if self._fine is None:
            if self._fine_g is None:  # (the section evaluators share their parent's)
                s = 1j * self.robustness_grid.denser(self.refine_factor).omega()
                self._fine_g = (s, self._g(s))
            s, g = self._fine_g
            self._fine = (self.structure.affine_basis(s), g)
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

    def cutoff_hz(self, theta, k_e: float, grid: FrequencyGrid | None = None) -> np.ndarray:
        """Cut-off frequency of T_disp at environment stiffness ``k_e`` [Hz] (:func:`~.cutoff.cutoff_hz`)."""
        return cutoff_hz(self, theta, k_e, grid)


@functools.lru_cache(maxsize=64)
def _takes_radii(count) -> bool:
    """``count`` (a structure's ``rhp_impedance_zeros``) takes ``radii`` (once per function: inspect is slow)."""
    try:
        return "radii" in inspect.signature(count).parameters
    except (TypeError, ValueError):
        return False


def _add_counts(p_plant: int, zeros: np.ndarray) -> np.ndarray:
    """Plant RHP poles plus RHP zeros of Z_c; −1 (a zero on the imaginary axis) stays −1."""
    return np.where(zeros < 0, -1, p_plant + zeros)


def _stab_index(corners: np.ndarray, stab: np.ndarray) -> np.ndarray:
    """Indices into ``corners`` of the rows of ``stab`` with Z_eq ≢ 0 (the zero corner needs no contour)."""
    return np.array([_row_index(corners, c) for c in stab if np.any(c != 0)], dtype=int)


def _row_index(rows: np.ndarray, row: np.ndarray) -> int:
    return int(np.flatnonzero(np.all(rows == row, axis=1))[0])
