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
from .kernels import affine_contour_metrics, affine_refine_minima, serial_twin

__all__ = ["evaluate_small", "contour_part", "verdict_part"]

_contour = affine_contour_metrics.serial
_refine = affine_refine_minima.serial
_indentation = serial_twin(_indentation_rows)


@njit(cache=True, fastmath=False, error_model="numpy")
def contour_part(theta, phi0, phi, g, n_arc, rob, stab, trust_ratio, refine, phi0_f, phi_f, g_f, r,
                 p0r, p0i, pr, pi, indent, coef, expo1, corners, p0, p1, kappa2, radius,
                 eps):  # pragma: no cover - compiled
    """Contour metrics, refined minima, indentation radii and the real parts of Z_c on the cost grid.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0, phi, g, n_arc, rob, stab, trust_ratio
        As :func:`~.kernels.affine_contour_metrics`.
    refine : bool
        Refine the minima on the fine grid ``phi0_f, phi_f, g_f`` (``r``
        fine samples per coarse step) as :func:`~.kernels.affine_refine_minima`;
        False: the caller does (the windowed fine grid of an affine section).
    p0r, p0i, pr, pi : float64 (n_k,), (n_k,), (p, n_k), (p, n_k)
        Real and imaginary parts of the affine basis on the cost grid.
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
    ymin, jmin, wind, ok = _contour(theta, phi0, phi, g, n_arc, rob, stab, trust_ratio)
    n, n_c = ymin.shape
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
    n_k = p0r.shape[0]
    zr = np.empty((n, n_k))
    zi = np.empty((n, n_k))
    for i in range(n):
        for j in range(n_k):
            # the general path's order: offset plus θ_0 φ_0, then the other parameters
            a = p0r[j] + theta[i, 0] * pr[0, j]
            b = p0i[j] + theta[i, 0] * pi[0, j]
            for k in range(1, theta.shape[1]):
                a += theta[i, k] * pr[k, j]
                b += theta[i, k] * pi[k, j]
            zr[i, j] = a
            zi[i, j] = b
    return ymin, jmin, wind, ok, refined, slow, zr, zi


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
    """:meth:`DesignEvaluator.evaluate` of an affine evaluator in corners mode, fused.

    Parameters
    ----------
    ev : DesignEvaluator
        With an affine basis (``ev._basis``) and ``worst_case="corners"``.
    theta : ndarray, shape (n, p)

    Returns
    -------
    out : dict of ndarray
        The metrics of every design (those in ``rows`` still to be filled).
    rows : ndarray of int
        The designs the general path must evaluate (their entries in ``out``
        are placeholders).
    """
    rob, stab = ev._corner_masks()
    basis = ev._basis
    n = theta.shape[0]
    # an affine section meeting a few designs refines on windows of the fine grid (the caller's method)
    windowed = ev._fine is None and ev._fine_g is not None and n <= ev.WINDOW_DESIGNS and rob.any()
    if windowed:
        fb, fg = basis, ev.g_path  # unused placeholders of the right types
    else:
        fb, fg = ev._fine_terms()
    p0r, p0i, pr, pi = ev._cost_real_parts()
    lf = ev._low_frequency()
    if lf is not None:
        coef, expo = ev.structure.impedance_terms(theta)
        coef = np.ascontiguousarray(coef, dtype=float)
        expo1 = np.ascontiguousarray(np.broadcast_to(expo, coef.shape), dtype=float) + 1.0
        lfp = (float(lf.p0), float(lf.p1), float(lf.kappa2), float(lf.radius))
    else:
        coef = expo1 = _EMPTY
        lfp = (0.0, 0.0, 0.0, 0.0)
    eps = float(ev.omega[0])
    ymin, jmin, wind, ok, refined, slow, zr, zi = contour_part(
        theta, basis.phi0, basis.phi, ev.g_path, ev.n_arc, rob, stab, TRUST_RATIO,
        not windowed, fb.phi0, fb.phi, fg, ev.refine_factor, p0r, p0i, pr, pi,
        lf is not None, coef, expo1, ev.corners, *lfp, eps)
    if windowed:
        refined = ev._refine_margin_fine(theta, jmin, rob)
    rho2 = np.minimum(ymin.min(axis=1), refined)
    if ev.rob_trivial:
        rho2 = np.minimum(rho2, 1.0)
    if ev.structure.has_impedance_zeros:
        near = ev._axis_zeros(theta)
        if near is not None:
            slow |= np.isfinite(near).any(axis=1)
    p_all, p_in = ev._open_loop_poles(theta)
    masks, zero = ev._group_masks()
    w, offset, ln_base = ev._cost_terms_once()
    lx = np.log(np.hypot(zr, zi))
    stable, undecided, rhp, cost = verdict_part(wind, ok, np.asarray(p_all, dtype=np.int64),
                                                np.asarray(p_in, dtype=np.int64), masks, zero, lx, w,
                                                float(offset), float(ln_base))
    rho = np.sqrt(rho2)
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


_EMPTY = np.zeros((0, 0))
