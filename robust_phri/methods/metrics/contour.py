"""Winding numbers the robustness grid's contour cannot decide, decided on refined contours.

A (design, corner) pair whose sampled winding number is untrusted is
re-sampled on denser grids; a closed-loop root or a zero of Z_c inside the
grid's indentation gets a deeper indentation (the plant's low-frequency
model, :mod:`robust_phri.model.lowfreq`); a zero of Z_c next to the
imaginary axis gets a cluster of samples around it.  :class:`ContourWindings`
does this for :class:`~robust_phri.methods.metrics.evaluator.DesignEvaluator`.
"""

from __future__ import annotations

import math

import numpy as np

from ...model.loop import equivalent_impedance
from ...model.lowfreq import EPS_FLOOR, indentation_radii, low_frequency_plant
from ...model.stability import TRUST_RATIO, contour_path, winding_from_samples
from .kernels import affine_contour_metrics

__all__ = ["ContourWindings"]


class ContourWindings:
    """Refined winding numbers of :class:`~robust_phri.methods.metrics.evaluator.DesignEvaluator` (a mixin).

    Uses the evaluator's plant, structure, corners, grids (``omega``,
    ``robustness_grid``, ``n_arc``), ``_basis``, ``_g``, ``dense_factors``
    and its caches ``_low``, ``_dense`` and ``_ext_cache``, all set by its
    constructor.
    """

    def _low_frequency(self):
        """The plant's low-frequency model (:func:`~robust_phri.model.lowfreq.low_frequency_plant`), or None.

        None also where the structure does not give ``impedance_terms``: then
        every contour keeps the grid's indentation ε.
        """
        if self._low is None:
            has_terms = self.structure.has_impedance_terms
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
        (or none was proved) stay undecided.  Z_c on a contour does not depend
        on the corner: it is computed once per chunk of designs for every
        corner that needs it.
        """
        eps = float(self.omega[0])
        todo = {}  # (corner, decades below ε) -> designs still to decide
        for c in np.flatnonzero(deep.any(axis=0)):
            rows = np.flatnonzero(deep[:, c])
            e2 = eps_ext[rows, c]
            fine = e2 >= EPS_FLOOR
            wind[rows[~fine], c], ok[rows[~fine], c] = 0, False
            rows, e2 = rows[fine], e2[fine]
            decades = np.ceil(np.log10(eps / e2) - 1e-12).astype(int)
            for d in np.unique(decades):
                todo[(int(c), int(d))] = rows[decades == d]
        for factor, d, pairs, union in self._refined_contours(todo):
            path, p = self._deep_path(d, factor)
            gs = {c: p * equivalent_impedance(path, *self.corners[c]) for c, _ in pairs}
            chunk = max(1, 2_000_000 // path.size)
            for i in range(0, union.size, chunk):
                sel = union[i : i + chunk]
                with np.errstate(all="ignore"):
                    zc = self.structure.impedance(path, theta[sel])
                for c, t in pairs:
                    mine = np.isin(sel, t)
                    if not mine.any():
                        continue
                    with np.errstate(all="ignore"):
                        f = 1.0 + gs[c][None, :] / zc[mine]
                    wind[sel[mine], c], ok[sel[mine], c] = winding_from_samples(f)
            for c, t in pairs:
                todo[(c, d)] = t[~ok[t, c]]

    def _refined_contours(self, todo):
        """(factor, decades, [(corner, designs)], their union) for each refined contour with designs left, in order.

        ``todo`` maps (corner, decades below ε) to the designs still to
        decide; the caller removes the decided ones after each contour, so
        the dense grids see only what the coarser ones left.
        """
        for factor in (1, *self.dense_factors):
            for d in sorted({d for _, d in todo}):
                pairs = [(c, t) for (c, dd), t in todo.items() if dd == d and t.size]
                if pairs:
                    yield factor, d, pairs, np.unique(np.concatenate([t for _, t in pairs]))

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
        The samples, P and Z_c on them do not depend on the corner: they are
        made once per chunk of designs for every corner that needs them.
        """
        rows_all = np.flatnonzero(np.isfinite(near).any(axis=1))
        eps = float(self.omega[0])
        zr = near[rows_all]
        todo = {}  # (corner, decades below ε) -> indices into rows_all still to decide
        for c in np.flatnonzero(stab):
            e2 = eps_ext[rows_all, c]
            dcol = deep[rows_all, c]
            fine = ~dcol | (e2 >= EPS_FLOOR)
            decades = np.where(dcol & fine, np.ceil(np.log10(eps / np.where(fine, e2, eps)) - 1e-12), 0).astype(int)
            for d in np.unique(decades[fine]):
                todo[(int(c), int(d))] = np.flatnonzero(fine & (decades == d))
        for factor, d, pairs, union in self._refined_contours(todo):
            path, p, ratio = self._axis_path(d, factor)
            n_u = self.AXIS_CLUSTER if factor == 1 else self.AXIS_DENSE
            chunk = max(1, 2_000_000 // (path.size + n_u * zr.shape[1]))
            for i in range(0, union.size, chunk):
                sel = union[i : i + chunk]
                s_all, p_all, zc = self._axis_samples(theta[rows_all[sel]], zr[sel], path, p, ratio, n_u)
                for c, t in pairs:
                    mine = np.isin(sel, t)
                    if not mine.any():
                        continue
                    rows = rows_all[sel[mine]]
                    s_c = s_all[mine]
                    with np.errstate(all="ignore"):
                        g = p_all[mine] * equivalent_impedance(s_c.ravel(), *self.corners[c]).reshape(s_c.shape)
                        f = 1.0 + g / zc[mine]
                    wind[rows, c], ok[rows, c] = winding_from_samples(f)
            for c, t in pairs:
                todo[(c, d)] = t[~ok[rows_all[t], c]]

    def _axis_samples(self, theta, zr, path, p, ratio, n_u):
        """The contour ``path`` with each design's clusters merged in order: s, P(s) and Z_c(s), shape (n, n_s)."""
        wz, sz, valid = np.abs(zr.imag), np.abs(zr.real), np.isfinite(zr)  # (k, n_zeros)
        wz, sz = np.where(valid, wz, 1.0), np.where(valid, sz, 1.0)
        span = self.AXIS_SPAN * (ratio - 1.0) * wz
        u_max = np.arcsinh(span / sz)
        u = np.linspace(-1.0, 1.0, n_u)
        om = wz[:, :, None] + sz[:, :, None] * np.sinh(u_max[:, :, None] * u)
        # zeros not next to the axis (NaN): their samples repeat ω_max, the contour's end
        om = np.where(valid[:, :, None], om, path[-1].imag)
        om = np.clip(om, abs(path[0]), path[-1].imag)  # inside the contour's axis part
        om = om.reshape(theta.shape[0], -1)
        s_cl = 1j * om
        p_cl = self.plant(s_cl)
        s_all = np.concatenate([np.broadcast_to(path, (theta.shape[0], path.size)), s_cl], axis=1)
        p_all = np.concatenate([np.broadcast_to(p, (theta.shape[0], p.size)), p_cl], axis=1)
        order = np.argsort(s_all.imag, axis=1, kind="stable")
        s_all = np.take_along_axis(s_all, order, axis=1)
        p_all = np.take_along_axis(p_all, order, axis=1)
        n_s = s_all.shape[1]
        th = np.repeat(theta, n_s, axis=0)
        with np.errstate(all="ignore"):
            zc = self.structure.impedance_pairwise(s_all.ravel(), th).reshape(theta.shape[0], n_s)
        return s_all, p_all, zc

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
