"""Compiled search of the minima of the box worst-case |1 + L| for the constraint grid (box mode).

The box form of :func:`robust_phri.methods.metrics.kernels.affine_offending`
(which the corners use): one pass over the dense grid and the fine windows
around its minima instead of some twenty numpy calls, which took four times
the corners' time in the box ε-front.  The distances are those of
:func:`~robust_phri.methods.metrics.kernels.zonotope_support` and the sums
of Z_c those of the numpy path
(:meth:`~robust_phri.methods.epsilon.grid.ConstraintGrid._offending`), so
both return the same frequencies (``tests/test_epsilon_models.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..metrics.kernels import zonotope_support

__all__ = ["box_offending"]


@njit(cache=True, fastmath=False, error_model="numpy")
def _box_ratio2(theta, phi0, phi, g0, gr, gi, lo, hi):  # pragma: no cover - compiled
    """(min over the box |1 + L|)² at the samples lo … hi − 1 of one grid, as the numpy path computes it.

    Z_c = phi0 + (θ_0 phi_0 + θ_1 phi_1 + …) (the order of ``linear_term``),
    then d(Z_c + g0, G) / |Z_c|, squared.
    """
    n = hi - lo
    z = np.empty(n, dtype=np.complex128)
    cr = np.empty(n)
    ci = np.empty(n)
    for j in range(n):
        acc = theta[0] * phi[0, lo + j]
        for k in range(1, theta.shape[0]):
            acc = acc + theta[k] * phi[k, lo + j]
        z[j] = phi0[lo + j] + acc
        c = z[j] + g0[lo + j]
        cr[j] = c.real
        ci[j] = c.imag
    d = zonotope_support(cr, ci, gr[:, lo:hi], gi[:, lo:hi])[0]
    y = np.empty(n)
    for j in range(n):
        r = d[j] / abs(z[j])
        y[j] = r * r
    return y


@njit(cache=True, fastmath=False, error_model="numpy")
def box_offending(theta, phi0, phi, g0, gr, gi, phi0_f, phi_f, g0_f, gr_f, gi_f, q, level2):  # pragma: no cover
    """Samples around the local minima of the box |1 + L|² below ``level2`` for one design and one plant model.

    Parameters
    ----------
    theta : float64 (p,)
        The design, in the structure's units.
    phi0, phi : complex128 (n,), (p, n)
        Affine form of Z_c on the dense grid [N s/m]: Z_c = phi0 + Σ_k θ_k phi[k].
    g0 : complex128 (n,)
        Centre of the value set of P Z_eq over the box on that grid [N s/m].
    gr, gi : float64 (n_gen, n)
        Real and imaginary parts of its generators [N s/m].
    phi0_f, phi_f, g0_f, gr_f, gi_f
        The same on the fine grid (fine index = ``q`` · dense index).
    q : int
        Fine samples per dense step.
    level2 : float
        Threshold on |1 + L|² (the global minimum is always included; ``inf``: only it).

    Returns
    -------
    dense, fine : int64 (k,), (m,)
        As :func:`~robust_phri.methods.metrics.kernels.affine_offending`'s:
        the minima's dense indices with their neighbours, and the fine
        indices of the smallest fine samples around the inner ones.
    """
    n = phi0.shape[0]
    n_f = phi0_f.shape[0]
    y = _box_ratio2(theta, phi0, phi, g0, gr, gi, 0, n)
    hits = _minima(y, level2)
    dense = np.empty(3 * hits.size, dtype=np.int64)
    fine = np.empty(3 * hits.size, dtype=np.int64)
    nf = 0
    for i, j in enumerate(hits):
        dense[3 * i : 3 * i + 3] = (j, max(j - 1, 0), min(j + 1, n - 1))
        if 0 < j < n - 1:
            # an inner minimum's window j q − q … j q + q lies inside the fine grid
            jb = j * q - q + np.argmin(_box_ratio2(theta, phi0_f, phi_f, g0_f, gr_f, gi_f, j * q - q, j * q + q + 1))
            fine[nf : nf + 3] = (max(jb - 1, 0), jb, min(jb + 1, n_f - 1))
            nf += 3
    return dense, fine[:nf]


@njit(cache=True, fastmath=False)
def _minima(y, level2):  # pragma: no cover - compiled
    """Indices of the global minimum of ``y`` and of its local minima below ``level2`` (ends: one neighbour), sorted."""
    jbest = np.argmin(y)
    n = y.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    for j in range(n):
        keep[j] = j == jbest or (level2 < np.inf and y[j] < level2 and (j == 0 or y[j] <= y[j - 1])
                                 and (j == n - 1 or y[j] <= y[j + 1]))
    return np.flatnonzero(keep)
