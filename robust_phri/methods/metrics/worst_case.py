"""The exact worst case over an impedance box (``worst_case="box"``).

Z_eq is affine in (m_eq, b_eq, k_eq), so at each s the value set of 1 + L
over a box is the zonotope c(s) + Σ_i t_i g_i(s), t_i ∈ [−1, 1] (centre at
the box midpoint, one generator per parameter of nonzero width).  Its
distance from 0 (:func:`zonotope_distance`) is the exact min |1 + L| over the
box at that s; its minimum over the axis is the exact robust vector margin,
and 0 outside the value set along the whole indented contour proves every
member of the box stable once one member is (zero exclusion,
:func:`zero_exclusion`).  :class:`BoxWorstCase` applies both to the designs of
a :class:`~robust_phri.methods.metrics.evaluator.DesignEvaluator`.
"""

from __future__ import annotations

import itertools

import numpy as np

from ...model.impedance import ImpedanceBounds
from ...model.stability import TRUST_RATIO, contour_path
from .kernels import affine_box_margin, affine_box_stability, box_generator_terms, margin_features, zonotope_support

__all__ = ["WORST_CASES", "zonotope_distance", "zonotope_distance_compiled", "zonotope_nearest", "box_terms",
           "zero_exclusion", "bounding_box",
           "BoxWorstCase"]

#: Values of ``worst_case``: ``"corners"`` (the paper's conservative ρ at the
#: (m_eq, b_eq) corners, stability at the scenario corners) and ``"box"`` (the
#: exact worst case over the whole boxes, see :func:`zonotope_distance`).
WORST_CASES = ("corners", "box")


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


def zonotope_distance_compiled(center, generators) -> np.ndarray:
    """:func:`zonotope_distance` by a compiled loop: the same bits, without numpy's temporaries.

    Parameters and result as :func:`zonotope_distance` (``generators``
    broadcast against ``center`` along the last axes).
    """
    return _support_compiled(center, generators)[0]


def _support_compiled(center, generators):
    """(d, u_r, u_i) of ``_zonotope_support(..., direction=True)`` from the compiled loop, shaped as the sets."""
    c = np.asarray(center, dtype=complex)
    g = np.asarray(generators, dtype=complex)
    if c.ndim == 1 and g.ndim == 2 and g.shape[1] == c.size:
        # the ε-solver's rows, one set per sample: the real and imaginary views as they are (a
        # strided signature of the kernel), no broadcasting or copies; its calls are a few hundred sets
        return zonotope_support(c.real, c.imag, g.real, g.imag)
    shape = np.broadcast_shapes(c.shape, g.shape[1:])
    c = np.broadcast_to(c, shape).ravel()
    g = np.broadcast_to(g, (g.shape[0], *shape)).reshape(g.shape[0], c.size)
    out = zonotope_support(np.ascontiguousarray(c.real), np.ascontiguousarray(c.imag),
                           np.ascontiguousarray(g.real), np.ascontiguousarray(g.imag))
    return tuple(x.reshape(shape) for x in out)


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
    # compiled (the ε-solver's box rows call it at every step); the bits of the numpy form
    d, ur, ui = _support_compiled(center, generators)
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
            norm = _magnitude(gr[k], gi[k])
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
            norm = _magnitude(vr, vi)
            v = h(vr / norm, vi / norm)
            keep(np.where(norm > 0, v, 0.0), vr / norm, vi / norm)
    return best, best_r, best_i


def _magnitude(x, y):
    """|x + i y| as the compiled forms' ``kernels._mag``: √(x² + y²) where the squares are safe, hypot elsewhere (same bits)."""
    with np.errstate(over="ignore", under="ignore"):  # the squares out of range take hypot
        m2 = x * x + y * y
    return np.where((m2 > 1e-280) & (m2 < 1e280), np.sqrt(m2), np.hypot(x, y))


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


def zero_exclusion(w: np.ndarray, z0: np.ndarray, gz: np.ndarray, n_arc: int) -> tuple[np.ndarray, np.ndarray]:
    """Sampled zero-exclusion test of one box (see :meth:`BoxWorstCase._box_stability`).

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



def bounding_box(corners: np.ndarray) -> ImpedanceBounds:
    """The (m_eq, b_eq, k_eq) box spanned by corners, shape (n, 3)."""
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    return ImpedanceBounds((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])), (float(lo[2]), float(hi[2])))


class BoxWorstCase:
    """The box worst case of :class:`~robust_phri.methods.metrics.evaluator.DesignEvaluator` (a mixin).

    Uses the evaluator's plant, structure, grids, contour (``path``,
    ``n_arc``, ``omega``), ``_basis``, ``_dense``, ``_fine_terms``,
    ``refine_factor``, ``dense_factors``, ``robustness_box``,
    ``stability_boxes`` and ``_box_cache``, all set by its constructor.
    """

    #: Largest number of (set, frequency) samples per numpy block of the box metrics.
    BOX_BLOCK = 1_000_000

    def _box_axis_terms(self, factor: int):
        """s, a0, a and the :func:`~.kernels.margin_features` of a, for the robustness box on the axis grid ``factor`` times denser (cached)."""
        key = ("axis", factor)
        if key not in self._box_cache:
            s = 1j * self.robustness_grid.denser(factor).omega() if factor > 1 else 1j * self.omega
            a0, a = box_terms(self.plant(s), s, self.robustness_box)
            self._box_cache[key] = (s, a0, a, margin_features(a))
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
        if self._basis is not None:
            # compiled: the same samples, the distance in the unscaled frame (kernels.margin_features)
            return affine_box_margin(theta, *self._box_margin_args())
        s, a0, a, feat = self._box_axis_terms(1)
        sf, a0f, af, featf = self._box_axis_terms(self.refine_factor)
        r = self.refine_factor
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

    def _box_path_kernel_terms(self, factor: int, boxes=None):
        """The compiled zero exclusion's inputs on the path ``factor`` times denser (cached).

        Affine basis of Z_c on the path, s/P, and per stability box (those
        of ``boxes``, a sequence of indices; default all) the midpoint
        polynomial (n_box, n_path), the zero-padded generators (n_box, n_gen,
        n_path) and their :func:`~.kernels.box_generator_terms`.
        """
        key = ("kernel", factor)
        if key not in self._box_cache:
            path, sp, terms, n_arc = self._box_path_terms(factor)
            z0 = np.array([t[0] for t in terms], dtype=complex)
            gz = np.zeros((len(terms), max(t[1].shape[0] for t in terms), path.size), dtype=complex)
            for b, (_, g) in enumerate(terms):
                gz[b, : g.shape[0]] = g
            self._box_cache[key] = (path, sp, z0, gz, box_generator_terms(gz), n_arc)
        if boxes is not None:
            key = ("kernel", factor, tuple(boxes))
            if key not in self._box_cache:
                # the boxes' rows, once: the ε-solver tests one group's box per call, a few designs each
                path, sp, z0, gz, gterms, n_arc = self._box_cache[("kernel", factor)]
                take = [int(b) for b in boxes]
                rows = tuple(np.ascontiguousarray(t[take]) for t in (z0, gz, *gterms[:3]))
                feats = tuple(np.ascontiguousarray(t[take]) for t in gterms[3])
                self._box_cache[key] = (path, sp, rows[0], rows[1], (*rows[2:], feats), n_arc)
        path, sp, z0, gz, gterms, n_arc = self._box_cache[key]
        # the basis belongs to this evaluator's structure (``_box_cache`` is shared with
        # the affine-section evaluators of foac-free-alpha; ``_dense`` is not)
        if factor == 1:
            return self._basis, sp, z0, gz, gterms, n_arc
        if ("box", factor) not in self._dense:
            self._dense[("box", factor)] = self.structure.affine_basis(path)
        return self._dense[("box", factor)], sp, z0, gz, gterms, n_arc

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
        if self._basis is not None:
            # the grid's path first on the whole batch (the ε-solver's few designs: no index arrays)
            basis, sp, z0, gz, gterms, n_arc = self._box_path_kernel_terms(1, boxes)
            hit, ok = affine_box_stability(theta, basis.phi0, basis.phi, sp, z0, gz, *gterms, n_arc, TRUST_RATIO)
            if not (hit.all() | ok.all()):
                self._box_stability_dense(theta, np.flatnonzero(~hit & ~ok), hit, ok, boxes)
            return hit, ok
        hit = np.zeros(n, dtype=bool)
        ok = np.zeros(n, dtype=bool)
        todo = np.arange(n)
        for factor in (1, *self.dense_factors):
            if not todo.size:
                break
            path, sp, terms, n_arc = self._box_path_terms(factor)
            if boxes is not None:
                terms = [terms[b] for b in boxes]
            block = max(1, self.BOX_BLOCK // path.size)
            for i in range(0, todo.size, block):
                sel = todo[i : i + block]
                w = self.structure.impedance(path, theta[sel]) * sp[None, :]  # s Z_c / P
                h_all, ok_all = np.zeros(sel.size, bool), np.ones(sel.size, bool)
                for z0, gz in terms:
                    h_b, ok_b = zero_exclusion(w, z0, gz, n_arc)
                    h_all |= h_b
                    ok_all &= ok_b
                hit[sel] = h_all
                ok[sel] = ok_all & ~h_all
            todo = todo[~hit[todo] & ~ok[todo]]
        return hit, ok

    def _box_margin_args(self) -> tuple:
        """The arguments of :func:`~.kernels.affine_box_margin` past θ (an affine structure): axis and fine grids' terms."""
        _, a0, a, feat = self._box_axis_terms(1)
        _, a0f, af, featf = self._box_axis_terms(self.refine_factor)
        b, fb = self._basis, self._fine_terms()[0]
        return (b.phi0[self.n_arc :], b.phi[:, self.n_arc :], a0, a, feat, fb.phi0, fb.phi, a0f, af, featf,
                self.refine_factor)

    def _box_stability_dense(self, theta, todo, hit, ok, boxes=None) -> None:
        """The compiled zero exclusion of the designs ``todo`` (indices, undecided on the grid's path) on the dense paths, into ``hit``, ``ok``."""
        for factor in self.dense_factors:
            if not todo.size:
                break
            basis, sp, z0, gz, gterms, n_arc = self._box_path_kernel_terms(factor, boxes)
            hit[todo], ok[todo] = affine_box_stability(theta[todo], basis.phi0, basis.phi, sp, z0, gz, *gterms,
                                                       n_arc, TRUST_RATIO)
            todo = todo[~hit[todo] & ~ok[todo]]

    def _box_small_terms(self):
        """The arguments of :func:`~.small_batch.box_part` past θ, ρ and the verdicts, for an affine structure (cached).

        ``(margin, stability, tests, boxes)``: those of the compiled box
        margin and zero exclusion on the grid's path (less the boxes' rows),
        per test the boxes' rows (one test of every box; with stability
        groups one per group's box), and the tests' ``boxes`` argument of
        :meth:`_box_stability_dense`.
        """
        # in ``_dense`` (per structure), not ``_box_cache`` (shared with section evaluators): it holds the basis
        if "small" not in self._dense:
            margin = self._box_margin_args()
            boxes = [None] if not self.stability_groups else [[q] for q in range(len(self.stability_boxes))]
            tests = []
            for bx in boxes:
                basis, sp, z0, gz, gterms, n_arc = self._box_path_kernel_terms(1, bx)
                tests.append((z0, gz, *gterms))
            stability = (basis.phi0, basis.phi, sp, n_arc, TRUST_RATIO)
            self._dense["small"] = (margin, stability, tuple(tests), boxes)
        return self._dense["small"]

    def _box_stability_of(self, theta, designs, boxes=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_box_stability` of the designs marked in ``designs`` (bool, shape (n_sets,)); False elsewhere."""
        if designs.all():
            return self._box_stability(theta, boxes)
        idx = np.flatnonzero(designs)
        hit = np.zeros(theta.shape[0], dtype=bool)
        ok = np.zeros(theta.shape[0], dtype=bool)
        if idx.size:
            hit[idx], ok[idx] = self._box_stability(theta[idx], boxes)
        return hit, ok

    @staticmethod
    def _box_verdict(stable, undecided, hit, box_ok, deep=None) -> None:
        """Verdicts of the designs ``stable`` at their corners from their zero exclusion (``hit``, ``box_ok``), in place.

        ``deep`` marks designs whose corners needed an indentation below ε: the
        zero exclusion samples the grid's contour only, so they stay undecided.
        """
        ok = box_ok if deep is None else box_ok & ~deep
        np.copyto(undecided, ~hit & ~ok, where=stable)
        stable &= ok
