"""Compiled inner loop of the metrics for structures with an affine Z_c.

One pass over the sampled contour per (parameter set, corner) gives what
:class:`robust_phri.metrics.DesignEvaluator` otherwise computes with numpy
temporaries: the smallest sample of |1 + L|² on the imaginary axis and
where it is (for the refinement), the signed crossings of the
negative real axis (winding number) and the step-length trust test.  The
arithmetic is the same as the numpy path (no fastmath), so both agree to
rounding; ``tests/test_kernels.py`` checks it.

numba is used because this loop, about 2×10⁹ complex operations for the
paper's grid, is 10–20× faster compiled and fused than as numpy temporaries.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["affine_contour_metrics"]


@njit(parallel=True, cache=True, fastmath=False)
def affine_contour_metrics(theta, phi0, phi, g, n_arc, rob, stab, trust_ratio):  # pragma: no cover - compiled
    """Contour metrics of an affine structure.

    Parameters
    ----------
    theta : float64 (n, p)
    phi0 : complex128 (n_path,)
    phi : complex128 (p, n_path)
    g : complex128 (n_c, n_path)
        P Z_eq per corner on the contour path.
    n_arc : int
        Number of leading path samples on the indentation arc.
    rob, stab : bool (n_c,)
        Corners used for ρ, and for stability.
    trust_ratio : float

    Returns
    -------
    ymin : float64 (n, n_c)
        Smallest sampled |1 + L|² on the imaginary axis (inf for corners not in ``rob``).
    jmin : int64 (n, n_c)
        Its index into the axis samples (path index − n_arc).
    winding : int64 (n, n_c)
        Winding number W (0 for corners not in ``stab``).
    trusted : bool (n, n_c)
    """
    n = theta.shape[0]
    p = theta.shape[1]
    n_c = g.shape[0]
    n_path = phi0.shape[0]
    ymin_out = np.full((n, n_c), np.inf)
    jmin_out = np.zeros((n, n_c), dtype=np.int64)
    winding = np.zeros((n, n_c), dtype=np.int64)
    trusted = np.ones((n, n_c), dtype=np.bool_)
    k2 = trust_ratio * trust_ratio
    for i in prange(n):
        for c in range(n_c):
            if not (rob[c] or stab[c]):
                continue
            w = 0
            ok = True
            ppre = 0.0
            ppim = 0.0
            pre = 0.0
            pim = 0.0
            pm2 = 0.0
            cl_prev = 0.0
            ymin = np.inf
            jmin = 0
            for j in range(n_path):
                zc = phi0[j]
                for k in range(p):
                    zc += theta[i, k] * phi[k, j]
                f = 1.0 + g[c, j] / zc
                re = f.real
                im = f.imag
                m2 = re * re + im * im
                if j > 0 and stab[c]:
                    up0 = pim > 0
                    up1 = im > 0
                    dre = re - pre
                    dim = im - pim
                    if up0 != up1:
                        x = pre - dre * pim / dim
                        if x < 0:
                            w += 1 if up0 else -1
                    d2 = dre * dre + dim * dim
                    near = m2 if m2 < pm2 else pm2
                    if d2 <= near:
                        # every chord point is within |d|/2 of an end: clearance ≥ min|f|/2
                        cl = 0.25 * near
                    else:
                        t = -(pre * dre + pim * dim) / d2
                        t = min(max(t, 0.0), 1.0)
                        cx = pre + t * dre
                        cy = pim + t * dim
                        cl = cx * cx + cy * cy
                    if not (cl > 0):
                        ok = False
                    if j > 1:
                        sre = re - 2.0 * pre + ppre
                        sim = im - 2.0 * pim + ppim
                        lim = cl if cl < cl_prev else cl_prev
                        if sre * sre + sim * sim > k2 * lim:
                            ok = False
                    cl_prev = cl
                if j >= n_arc and rob[c] and m2 < ymin:
                    ymin = m2
                    jmin = j - n_arc
                ppre = pre
                ppim = pim
                pre = re
                pim = im
                pm2 = m2
            if stab[c]:
                winding[i, c] = 2 * w
                # f(ε) on the positive real axis and f settled near 1 at ω_max
                f0 = 1.0 + g[c, 0] / (phi0[0] + _dot(theta, phi, i, 0))
                if not (f0.real > 0):
                    ok = False
                dl = (pre - 1.0) * (pre - 1.0) + pim * pim
                if not (dl < 0.25):
                    ok = False
                trusted[i, c] = ok
            if rob[c]:
                ymin_out[i, c] = ymin
                jmin_out[i, c] = jmin
    return ymin_out, jmin_out, winding, trusted


@njit(cache=True)
def _dot(theta, phi, i, j):  # pragma: no cover - compiled
    acc = 0.0 + 0.0j
    for k in range(theta.shape[1]):
        acc += theta[i, k] * phi[k, j]
    return acc
