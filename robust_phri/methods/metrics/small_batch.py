"""The evaluator's fused path for small batches of an affine structure (issue 16).

One design costs about 0.02 ms of compiled work, but the general path of
:meth:`~robust_phri.methods.metrics.evaluator.DesignEvaluator.evaluate`
spends some ten times that on numpy calls over arrays of one row.  Here the
contour pass, the refinement of ρ, the indentation radii and Z_c on the cost
grid run in one compiled call (:func:`contour_part`), the stability verdicts
of every scenario and the weighted sum of C in a second one
(:func:`verdict_part`), with the arithmetic of the general path in the same
order, so the numbers are the same bits (``tests/test_small_batch.py``).

The designs that need the general path's rarer machinery (a winding number
the grid leaves untrusted, an indentation below ε, a zero of Z_c next to the
imaginary axis) are handed back to it: :func:`evaluate_small` returns their
rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...model.lowfreq import _indentation_rows
from ...model.stability import TRUST_RATIO
from . import names
from .kernels import affine_box_margin, affine_box_stability, affine_contour_metrics, affine_refine_minima, serial_twin

__all__ = ["evaluate_small", "evaluate_sections_small", "contour_part", "window_refine", "verdict_part", "box_part",
           "box_verdicts"]

_contour = affine_contour_metrics.serial
_refine = affine_refine_minima.serial
_box_margin = affine_box_margin.serial
_box_stability = affine_box_stability.serial
_indentation = serial_twin(_indentation_rows)


@njit(cache=True, fastmath=False, error_model="numpy")
def contour_part(theta, rows, phi0, phi, g, n_arc, rob, stab, trust_ratio, refine, phi0_f, phi_f, g_f, r,
                 p0r, p0i, pr, pi, indent, coef, expo1, corners, p0, p1, kappa2, radius,
                 eps):  # pragma: no cover - compiled
    """Contour metrics, refined minima, indentation radii and Z_c on the cost grid.

    Parameters
    ----------
    theta : float64 (n, p)
    rows : int64 (n,)
        Each design's row of the bases (an affine section; all 0 for an affine structure).
    phi0, phi : complex128 (k, n_path), (k, p, n_path)
        Affine bases of Z_c on the contour path, one row per section.
    g, n_arc, rob, stab, trust_ratio
        As :func:`~.kernels.affine_contour_metrics`.
    refine : bool
        Refine the minima on the fine grid ``phi0_f, phi_f, g_f`` (``r``
        fine samples per coarse step; one basis, k = 1) as
        :func:`~.kernels.affine_refine_minima`; False: the caller does
        (:func:`window_refine`).
    p0r, p0i, pr, pi : float64 (k, n_k), (k, n_k), (k, p, n_k), (k, p, n_k)
        Real and imaginary parts of the affine bases on the cost grid.
    indent : bool
        Compute the indentation radii (the plant has a low-frequency model).
    coef, expo1 : float64 (n, T)
        Z_c's monomials and their exponents plus one (s Z_c).
    corners, p0, p1, kappa2, radius, eps
        As ``robust_phri.model.lowfreq.indentation_radii``.

    Returns
    -------
    ymin, jmin, wind, ok
        As :func:`~.kernels.affine_contour_metrics`.
    refined : float64 (n,)
        The refined minimum (inf when not ``refine``).
    slow : bool (n,)
        Designs with an untrusted winding number or an indentation below
        ``eps`` at a stability corner: the general path decides them.
    zr, zi : float64 (n, n_k)
        Z_c on the cost grid [N s/m].
    """
    n = theta.shape[0]
    n_c = g.shape[0]
    if phi0.shape[0] == 1:
        ymin, jmin, wind, ok = _contour(theta, phi0[0], phi[0], g, n_arc, rob, stab, trust_ratio)
    else:
        # one design at a time with its section's basis: the kernel's bits for each
        ymin = np.empty((n, n_c))
        jmin = np.empty((n, n_c), dtype=np.int64)
        wind = np.empty((n, n_c), dtype=np.int64)
        ok = np.empty((n, n_c), dtype=np.bool_)
        for i in range(n):
            a, b, c, d = _contour(theta[i:i + 1], phi0[rows[i]], phi[rows[i]], g, n_arc, rob, stab, trust_ratio)
            ymin[i] = a[0]
            jmin[i] = b[0]
            wind[i] = c[0]
            ok[i] = d[0]
    if refine:
        refined = _refine(theta, phi0_f, phi_f, g_f, jmin * r, rob, r)
    else:
        refined = np.full(n, np.inf)
    slow = np.zeros(n, dtype=np.bool_)
    ext = np.empty((n, n_c))
    if indent:
        _indentation(coef, expo1, corners, stab, p0, p1, kappa2, radius, eps, ext)
    for i in range(n):
        for c in range(n_c):
            if stab[c] and (not ok[i, c] or (indent and ext[i, c] < eps)):
                slow[i] = True
    n_k = p0r.shape[1]
    zr = np.empty((n, n_k))
    zi = np.empty((n, n_k))
    for i in range(n):
        q = rows[i]
        for j in range(n_k):
            # the general path's order: offset plus θ_0 φ_0, then the other parameters
            a = p0r[q, j] + theta[i, 0] * pr[q, 0, j]
            b = p0i[q, j] + theta[i, 0] * pi[q, 0, j]
            for k in range(1, theta.shape[1]):
                a += theta[i, k] * pr[q, k, j]
                b += theta[i, k] * pi[q, k, j]
            zr[i, j] = a
            zi[i, j] = b
    return ymin, jmin, wind, ok, refined, slow, zr, zi


@njit(cache=True, fastmath=False, error_model="numpy")
def window_refine(theta, phi0_w, phi_w, g_f, design, corner, lo, off, length, center, r):  # pragma: no cover - compiled
    """:func:`~.kernels.affine_refine_minima` on windows of the fine grid, one per (design, corner).

    Window k (of design ``design[k]``, corner ``corner[k]``, in the order of
    the corners) covers the fine samples ``lo[k] … lo[k] + length[k] − 1``,
    where the basis is ``phi0_w[off[k]:off[k] + length[k]]`` (and the same
    columns of ``phi_w``); it reaches one sample beyond the search on each
    side, so the values are those of the whole fine grid, and the minimum
    over a design's corners is taken as the kernel takes it.
    """
    n = theta.shape[0]
    n_c = g_f.shape[0]
    out = np.full(n, np.inf)
    one = np.zeros(n_c, dtype=np.bool_)
    for k in range(design.shape[0]):
        i = design[k]
        c = corner[k]
        a = off[k]
        e = a + length[k]
        one[c] = True
        res = _refine(theta[i:i + 1], phi0_w[a:e], phi_w[:, a:e], g_f[:, lo[k]:lo[k] + length[k]],
                      center[i:i + 1] - lo[k], one, r)
        one[c] = False
        if res[0] < out[i]:
            out[i] = res[0]
    return out


@njit(cache=True, fastmath=False)
def verdict_part(wind, ok, p_all, p_in, masks, zero, lx, w, offset, ln_base):  # pragma: no cover - compiled
    """Stability verdicts of every corner group and C, as ``DesignEvaluator._verdict`` and ``cost_from_terms``.

    Parameters
    ----------
    wind : int64 (n, n_c)
    ok : bool (n, n_c)
    p_all, p_in : int64 (n,)
        Open-loop RHP poles of L, all and inside the contour (−1: a zero of
        Z_c on the imaginary axis).
    masks : bool (n_g, n_c)
        The contour corners of each group (the first: every stability corner).
    zero : bool (n_g,)
        The group has the corner Z_eq ≡ 0.
    lx : float64 (n, n_k)
        ln |Z_c| on the cost grid.
    w, offset, ln_base
        The weights, offset and ln(base) of :func:`~.transparency.cost_terms`.

    Returns
    -------
    stable, undecided : bool (n_g, n)
    rhp : int64 (n_g, n)
    cost : float64 (n,)
    """
    n, n_c = wind.shape
    n_g = masks.shape[0]
    stable = np.empty((n_g, n), dtype=np.bool_)
    undecided = np.empty((n_g, n), dtype=np.bool_)
    rhp = np.empty((n_g, n), dtype=np.int64)
    for i in range(n):
        pa = p_all[i]
        pn = p_in[i]
        axis = pa < 0 or pn < 0
        exact = pa == pn
        for q in range(n_g):
            unstable = False
            all_decided = True
            worst = 0
            for c in range(n_c):
                if not masks[q, c]:
                    continue
                z = pa - wind[i, c]
                z_lo = pn - wind[i, c]
                good = ok[i, c] and not axis
                decided = (good and exact and z >= 0) or (good and z_lo > 0)
                zz = z if exact else z_lo
                if decided:
                    if zz > 0:
                        unstable = True
                    if zz > worst:
                        worst = zz
                else:
                    all_decided = False
            und = (not all_decided or axis) and not unstable
            if zero[q]:
                # no feedback: every unstable pole of P and Y counts, wherever it lies
                worst = max(worst, pa)
                unstable = unstable or pa > 0
                und = und and not unstable
            stable[q, i] = worst == 0 and not und
            undecided[q, i] = und
            rhp[q, i] = worst
    n_k = w.shape[0]
    cost = np.empty(n)
    for i in range(n):
        acc = lx[i, 0] * w[0]
        for k in range(1, n_k):  # the order of ``weighted_log_sum``
            acc += lx[i, k] * w[k]
        cost[i] = (acc - offset) / ln_base
    return stable, undecided, rhp, cost


def evaluate_small(ev, theta: np.ndarray):
    """:meth:`DesignEvaluator.evaluate` of an affine evaluator, fused (in box mode with the general path's box step).

    Parameters
    ----------
    ev : DesignEvaluator
        With an affine basis (``ev._basis``).
    theta : ndarray, shape (n, p)

    Returns
    -------
    out : dict of ndarray
        The metrics of every design (those in ``rows`` still to be filled).
    rows : ndarray of int
        The designs the general path must evaluate (their entries in ``out``
        are placeholders).
    """
    rob, _ = ev._corner_masks()
    basis = ev._basis
    n = theta.shape[0]
    # an affine section meeting a few designs refines on windows of the fine grid (the caller's method)
    windowed = ev._fine is None and ev._fine_g is not None and n <= ev.WINDOW_DESIGNS and rob.any()
    fine = None if windowed else ev._fine_terms()
    p0r, p0i, pr, pi = ev._cost_real_parts()
    parts = _contour_parts(ev, theta, _ZERO_ROWS[:n] if n <= _ZERO_ROWS.size else np.zeros(n, dtype=np.int64),
                           basis.phi0[None], basis.phi[None], fine,
                           (p0r[None], p0i[None], pr[None], pi[None]), ev.structure)
    if windowed:
        parts[4] = ev._refine_margin_fine(theta, parts[1], rob)
    return _finish(ev, theta, ev.structure, parts)


def evaluate_sections_small(ev, theta: np.ndarray):
    """:func:`evaluate_small` of a structure with affine sections, every section in one pass.

    The structure's ``section_bases(keys, s)`` gives the bases of all the
    batch's sections at once (for foac-free-alpha one np.power call, the
    values of FOAC(α)'s basis), so designs with their own α pay no per-α
    evaluator; ρ is refined on each design's window of the fine grid.
    Returns ``(out, rows)`` as :func:`evaluate_small`.
    """
    st = ev.structure
    keys, inverse, reduced = st.affine_sections(theta)
    reduced = np.ascontiguousarray(reduced, dtype=float)  # the kernels' one compiled signature
    rob, _ = ev._corner_masks()
    phi0, phi = st.section_bases(keys, ev.path)
    c0, c = st.section_bases(keys, ev.s_cost)
    cost = tuple(np.ascontiguousarray(x) for x in (c0.real, c0.imag, c.real, c.imag))
    rows = np.asarray(inverse, dtype=np.int64)  # each design's section (all 0 for one section)
    parts = _contour_parts(ev, reduced, rows, phi0, phi, None, cost, st, theta)
    if rob.any():
        r = ev.refine_factor
        if ev._fine_g is None:
            s_f = 1j * ev.robustness_grid.denser(r).omega()
            ev._fine_g = (s_f, ev._g(s_f))
        s_f, g_f = ev._fine_g
        center = parts[1] * r
        # a window per (design, robustness corner): one coarse step (plus a sample) around its minimum
        design, corner = (np.ascontiguousarray(x) for x in np.nonzero(np.broadcast_to(rob, center.shape)))
        mid = center[design, corner]
        lo = np.maximum(mid - r - 1, 0)
        hi = np.minimum(mid + r + 1, s_f.size - 1)
        off, idx, owner = _merged_windows(design, lo, hi)
        w0, w = st.section_bases(keys[rows[owner]], s_f[idx][:, None])
        parts[4] = window_refine(reduced, w0[:, 0].copy(), np.ascontiguousarray(w[:, :, 0].T), g_f,
                                 design, corner, lo, off, hi - lo + 1, center, r)
    return _finish(ev, reduced, st, parts, theta)


def _merged_windows(design, lo, hi):
    """Fine samples of every window, overlapping windows of one design merged (s^α once per sample).

    Returns ``(off, idx, owner)``: window k's first sample is ``off[k]`` in
    the flat arrays, ``idx`` the fine index and ``owner`` the design of each
    flat sample.  A window starting beyond the previous one's end (in the
    order of starts) begins a new run; each window lies inside its run.
    """
    order = np.lexsort((lo, design))
    d, a, b = design[order], lo[order], hi[order]
    new = np.ones(d.size, dtype=bool)
    new[1:] = (d[1:] != d[:-1]) | (a[1:] > b[:-1])
    first = np.flatnonzero(new)
    gid = np.cumsum(new) - 1
    g_lo = a[first]
    g_len = np.maximum.reduceat(b, first) - g_lo + 1
    g_off = np.concatenate([[0], np.cumsum(g_len)[:-1]])
    off = np.empty_like(lo)
    off[order] = g_off[gid] + (a - g_lo[gid])
    idx = np.arange(g_len.sum()) + np.repeat(g_lo - g_off, g_len)
    return off, idx, np.repeat(d[first], g_len)


def _contour_parts(ev, theta, rows, phi0, phi, fine, cost, structure, theta_full=None):
    """The arguments of :func:`contour_part` from the evaluator (as a list, for the caller to amend)."""
    rob, stab = ev._corner_masks()
    lf = ev._low_frequency()
    if lf is not None:
        coef, expo = structure.impedance_terms(theta if theta_full is None else theta_full)
        coef = np.ascontiguousarray(coef, dtype=float)
        expo = np.asarray(expo, dtype=float)
        expo1 = (expo if expo.shape == coef.shape else np.broadcast_to(expo, coef.shape)) + 1.0
        lfp = (float(lf.p0), float(lf.p1), float(lf.kappa2), float(lf.radius))
    else:
        coef = expo1 = _EMPTY
        lfp = (0.0, 0.0, 0.0, 0.0)
    if fine is None:  # no refinement in the kernel: placeholders of the right types
        fphi0, fphi, fg = phi0[0], phi[0], ev.g_path
    else:
        fphi0, fphi, fg = fine[0].phi0, fine[0].phi, fine[1]
    return list(contour_part(theta, rows, phi0, phi, ev.g_path, ev.n_arc, rob, stab, TRUST_RATIO,
                             fine is not None, fphi0, fphi, fg, ev.refine_factor, *cost,
                             lf is not None, coef, expo1, ev.corners, *lfp, float(ev.omega[0])))


def _finish(ev, theta, structure, parts, theta_full=None):
    """The metrics from :func:`contour_part`'s results: open-loop poles, verdicts, C; (out, slow rows)."""
    ymin, jmin, wind, ok, refined, slow, zr, zi = parts
    full = theta if theta_full is None else theta_full
    rho2 = np.minimum(ymin.min(axis=1), refined)
    if ev.rob_trivial:
        rho2 = np.minimum(rho2, 1.0)
    if structure.has_impedance_zeros:
        near = ev._axis_zeros(full)
        if near is not None:
            slow |= np.isfinite(near).any(axis=1)
    p_all, p_in = ev._open_loop_poles(full)
    masks, zero = ev._group_masks()
    w, offset, ln_base = ev._cost_terms_once()
    lx = np.log(np.hypot(zr, zi))
    stable, undecided, rhp, cost = verdict_part(wind, ok, np.asarray(p_all, dtype=np.int64),
                                                np.asarray(p_in, dtype=np.int64), masks, zero, lx, w,
                                                float(offset), float(ln_base))
    rho = np.sqrt(rho2)
    if ev.worst_case == "box":
        rho = _box_step(ev, full, rho, stable, undecided, rhp, slow)
    out = {
        names.STABLE: stable[0],
        names.VECTOR_MARGIN: np.where(stable[0], rho, np.nan),
        "min_return_difference": rho,
        names.TRANSPARENCY_COST: cost,
        "rhp_poles": np.where(undecided[0], -1, rhp[0]),
        names.MARGINAL: undecided[0],
    }
    for q, name in enumerate(ev.stability_groups, start=1):
        out[names.stable_column(name)] = stable[q]
    return out, np.flatnonzero(slow)


def _box_step(ev, theta, rho, stable, undecided, rhp, slow):
    """The box worst case on the fused path's verdicts (rows (overall, groups...)), in place; ρ over the box.

    The designs handed to the general path (``slow``) are left out of the
    zero exclusion; the others have neither a deep indentation nor a zero
    of Z_c next to the axis, as the general path's box step then assumes.
    :meth:`~.worst_case.BoxWorstCase._box_worst_case`'s steps in two
    compiled calls (:func:`box_part`, :func:`box_verdicts`), the dense
    paths' zero exclusion between them for the few designs the grid's path
    leaves undecided; the same bits.
    """
    if slow.any():
        stable[:, slow] = False
    margin, stab, tests, boxes = ev._box_small_terms()
    rho, hits, oks, tested, dense = box_part(theta, rho, stable, ev.rob_trivial, margin, stab, tests)
    if dense:
        for q, bx in enumerate(boxes):
            ev._box_stability_dense(theta, np.flatnonzero(tested[q] & ~hits[q] & ~oks[q]), hits[q], oks[q], bx)
    box_verdicts(stable, undecided, hits, oks)
    return rho


@njit(cache=True, fastmath=False, error_model="numpy")
def box_part(theta, rho, stable, rob_trivial, margin, stab, tests):  # pragma: no cover - compiled
    """ρ over the robustness box and the zero exclusion on the grid's path, as ``BoxWorstCase._box_worst_case``.

    Parameters
    ----------
    theta : float64 (n, p)
    rho : float64 (n,)
        ρ at the corners [-].
    stable : bool (n_g, n)
        The corners' verdicts: overall, then per stability group.
    rob_trivial : bool
        ρ is capped at 1 (the evaluator's ``rob_trivial``).
    margin, stab, tests
        :meth:`~.worst_case.BoxWorstCase._box_small_terms`: the box margin's
        arguments, the zero exclusion's common ones and per test (every
        box; or each group's box) its boxes' rows.

    Returns
    -------
    rho : float64 (n,)
        min(ρ, the box margin) (and 1).
    hits, oks, tested : bool (n_t, n)
        Per test the zero exclusion's results of the designs it takes
        (stable overall, or in the test's group), False elsewhere.
    dense : bool
        Some tested design is undecided on the grid's path.
    """
    phi0, phi, a0, a, feat, phi0f, phif, a0f, af, featf, r = margin
    out = np.minimum(rho, _box_margin(theta, phi0, phi, a0, a, feat, phi0f, phif, a0f, af, featf, r))
    if rob_trivial:
        out = np.minimum(out, 1.0)
    b_phi0, b_phi, sp, n_arc, trust_ratio = stab
    n = theta.shape[0]
    n_t = len(tests)
    hits = np.zeros((n_t, n), dtype=np.bool_)
    oks = np.zeros((n_t, n), dtype=np.bool_)
    tested = np.zeros((n_t, n), dtype=np.bool_)
    dense = False
    for q in range(n_t):
        z0, gz, spread, gmove, gsec, features = tests[q]
        for i in range(n):
            # one test of every box: the designs stable overall; group q's box: also those stable in the group
            tested[q, i] = stable[0, i] or (stable.shape[0] > 1 and stable[q + 1, i])
        idx = np.flatnonzero(tested[q])
        if idx.size == 0:
            continue
        h, o = _box_stability(theta[idx], b_phi0, b_phi, sp, z0, gz, spread, gmove, gsec, features, n_arc,
                              trust_ratio)
        for k in range(idx.size):
            hits[q, idx[k]] = h[k]
            oks[q, idx[k]] = o[k]
            dense |= not h[k] and not o[k]
    return out, hits, oks, tested, dense


@njit(cache=True, fastmath=False)
def box_verdicts(stable, undecided, hits, oks):  # pragma: no cover - compiled
    """The verdicts from the zero exclusion, in place, as ``BoxWorstCase._box_verdict`` (no deep indentation).

    Rows of ``stable``, ``undecided``: overall, then per group; of
    ``hits``, ``oks``: per test (:func:`box_part`).  Without groups the one
    test decides the overall verdict; with groups test q decides group q,
    and the overall verdict takes every test (a hit in any, proved in all).
    """
    n_g, n = stable.shape
    for i in range(n):
        if n_g == 1:
            any_hit = hits[0, i]
            all_ok = oks[0, i]
        else:
            any_hit = False
            all_ok = True
            for q in range(n_g - 1):
                if stable[q + 1, i]:
                    undecided[q + 1, i] = not hits[q, i] and not oks[q, i]
                stable[q + 1, i] = stable[q + 1, i] and oks[q, i]
                any_hit = any_hit or hits[q, i]
                all_ok = all_ok and oks[q, i]
            all_ok = all_ok and not any_hit
        if stable[0, i]:
            undecided[0, i] = not any_hit and not all_ok
        stable[0, i] = stable[0, i] and all_ok


_EMPTY = np.zeros((0, 0))
_ZERO_ROWS = np.zeros(1024, dtype=np.int64)
