"""How small the indentation of the Nyquist contour around s = 0 must be.

The contour of :mod:`robust_phri.model.stability` is indented around s = 0 by a
quarter circle of radius ε (the first frequency of the robustness grid).
Closed-loop roots and zeros of Z_c inside that half-disc are not enclosed.
This module bounds, per design and corner, a radius r below which the
closed right half-disc {0 < |s| < r, Re s ≥ 0} holds no zero of

    h(s) = s Z_c(s) + P(s) (m_eq s² + b_eq s + k_eq)

(the numerator of 1 + L, L = P Z_eq / Z_c) and, separately, no zero of
s Z_c(s).  Where r < ε the stability test re-samples the contour with its
indentation below r (see ``DesignEvaluator``); elsewhere the contour is
unchanged.

Near s = 0, h is a sum of monomials a_j s^(e_j) (Z_c from
``Structure.impedance_terms``, P = P0 + P1 s + R(s) with |R| ≤ κ₂ |P0| |s|²
on |s| ≤ R_P) plus terms known only by a bound.  :func:`root_free_radius`
proves h ≠ 0 pointwise: one dominant term (or the two lowest terms, when
their sum has no zero in the right half-plane) exceeds the sum of all the
others.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit, prange

__all__ = ["LowFrequencyPlant", "low_frequency_plant", "root_free_radius", "indentation_radii", "EPS_FLOOR"]

#: Smallest indentation radius [rad/s] used; a design that needs a smaller one is undecided.
EPS_FLOOR = 1e-150


@dataclass(frozen=True)
class LowFrequencyPlant:
    """P near s = 0: P(s) = p0 + p1 s + R(s), |R(s)| ≤ kappa2 |p0| |s|² for |s| ≤ radius.

    Attributes
    ----------
    p0, p1 : float
        P(0) [-] (nonzero, finite) and P'(0) [s].
    kappa2 : float
        Bound of the remainder [s²]; 0 where ``model`` is exactly linear.
    radius : float
        Where the bound holds [rad/s].
    model : callable
        P(s) for |s| below the robustness grid (the exact plant, or the
        linear low-frequency model of measured data).
    """

    p0: float
    p1: float
    kappa2: float
    radius: float
    model: Callable[[np.ndarray], np.ndarray]


def low_frequency_plant(plant, eps: float) -> LowFrequencyPlant | None:
    """The low-frequency model of ``plant`` for an indentation of radius ``eps``, or None.

    A transfer-function :class:`~robust_phri.model.loop.Plant` is exact at every s;
    measured data (:class:`~robust_phri.model.frd.MeasuredPlant`) use, below the
    grid, the linear model P(s) = Re P(jε) + s Im P(jε)/ε that the
    indentation already uses.  None (the contour stays as it is) where P(0)
    is 0 or infinite, a pole lies within 2ε of s = 0, or the plant is of
    another kind.
    """
    from .frd import MeasuredPlant
    from .loop import DelayedTransferFunction, Plant

    if isinstance(plant, Plant) and all(isinstance(x, DelayedTransferFunction) for x in (plant.G, plant.H)):
        p0, dlog = 1.0, 0.0
        for tf in (plant.G, plant.H):
            num, den = np.asarray(tf.num, float), np.asarray(tf.den, float)
            n0, d0 = np.polyval(num, 0.0), np.polyval(den, 0.0)
            if n0 == 0 or d0 == 0:
                return None
            n1 = np.polyval(np.polyder(num), 0.0) if num.size > 1 else 0.0
            d1 = np.polyval(np.polyder(den), 0.0) if den.size > 1 else 0.0
            p0 *= n0 / d0
            dlog += n1 / n0 - d1 / d0 - tf.delay  # (ln P)'(0)
        poles = np.concatenate([plant.G.poles(), plant.H.poles()])
        r_pole = float(np.min(np.abs(poles))) if poles.size else np.inf
        if not r_pole > 2.0 * eps:
            return None
        p1 = p0 * dlog
        # max modulus principle: (P − p0 − p1 s)/(p0 s²) is analytic on |s| < r_pole, so
        # its maximum over |s| ≤ eps is on the circle; sampled densely, with a factor 2
        # against the samples' gaps (the circle is at most half-way to the nearest pole)
        s = eps * np.exp(1j * np.linspace(0.0, 2 * np.pi, 257)[:-1])
        rem = (plant(s) - p0 - p1 * s) / (p0 * s * s)
        kappa2 = 2.0 * float(np.max(np.abs(rem)))
        return LowFrequencyPlant(float(p0), float(p1), kappa2, float(eps), plant)
    if isinstance(plant, MeasuredPlant):
        pe = complex(plant(np.array([1j * eps]))[0])
        if pe.real == 0:
            return None
        a, b = pe.real, pe.imag / eps

        def model(s, a=a, b=b):
            return a + b * np.asarray(s, dtype=complex)

        return LowFrequencyPlant(a, b, 0.0, np.inf, model)
    return None


def root_free_radius(coef, expo, bound=None, bound_expo=None) -> np.ndarray:
    """Radius r with Σ_j coef_j s^expo_j + (bounded terms) ≠ 0 for 0 < |s| < r, Re s ≥ 0.

    Parameters
    ----------
    coef, expo : ndarray, shape (n, T)
        Real coefficients and exponents (principal branch) of the exactly
        known monomials, one row per function.
    bound, bound_expo : ndarray, shape (n, U), optional
        Terms known only by |t_u(s)| ≤ bound_u |s|^bound_expo_u.

    Returns
    -------
    ndarray, shape (n,)
        r ≥ 0 (inf when the lowest term alone is left); 0 where no term is
        nonzero or a bounded term is not of higher order than the lowest.

    Notes
    -----
    With a_0 s^e0 the lowest nonzero monomial, h ≠ 0 wherever every other
    term is below |a_0| |s|^e0 / N (N other terms).  Sharper when the two
    lowest, a_0 s^e0 + a_1 s^e1 with c = a_1/a_0 > 0 and d = e1 − e0 < 2,
    have no zero in Re s ≥ 0: there |arg(c s^d)| ≤ dπ/2 < π, so
    |a_0 s^e0 + a_1 s^e1| ≥ γ max(|a_0||s|^e0, |a_1||s|^e1) with γ = 1 for
    d ≤ 1 and γ² = 1 − |cos(dπ/2)| otherwise.  The larger radius is returned.
    """
    c = np.ascontiguousarray(coef, dtype=float)
    e = np.ascontiguousarray(np.broadcast_to(expo, c.shape), dtype=float)
    if bound is None:
        bound = np.zeros((c.shape[0], 0))
        bound_expo = np.zeros((c.shape[0], 0))
    bm = np.ascontiguousarray(bound, dtype=float)
    be = np.ascontiguousarray(np.broadcast_to(bound_expo, bm.shape), dtype=float)
    out = np.empty(c.shape[0])
    _radius_rows(c, e, bm, be, out)
    return out


@njit(parallel=True, cache=True, fastmath=False)
def _radius_rows(c, e, bm, be, out):  # pragma: no cover - compiled
    for i in prange(c.shape[0]):
        out[i] = _radius_row(c[i].copy(), e[i], bm[i], be[i])


@njit(cache=True, fastmath=False)
def _radius_row(c, e, bm, be):  # pragma: no cover - compiled
    """:func:`root_free_radius` of one function (``c`` is modified)."""
    t, u = c.shape[0], bm.shape[0]
    # equal exponents are one monomial: merge them (a cancellation is exact)
    for a in range(t):
        for b in range(a + 1, t):
            if e[b] == e[a] and c[b] != 0.0:
                c[a] += c[b]
                c[b] = 0.0
    i0, i1 = -1, -1
    for j in range(t):
        if c[j] != 0.0 and (i0 < 0 or e[j] < e[i0]):
            i0 = j
    if i0 < 0:
        return 0.0
    e0, la0 = e[i0], np.log(abs(c[i0]))
    for j in range(t):
        if c[j] != 0.0 and e[j] > e0 and (i1 < 0 or e[j] < e[i1]):
            i1 = j
    n_a = 0
    for j in range(t):
        n_a += (c[j] != 0.0) and j != i0
    for j in range(u):
        n_a += bm[j] > 0.0
    # one dominant term: every other |a_j| r^(e_j − e0) ≤ |a0| / N
    log_ra = np.inf
    for j in range(t + u):
        m = abs(c[j]) if j < t else bm[j - t]
        x = e[j] if j < t else be[j - t]
        if m == 0.0 or j == i0:
            continue
        if x <= e0:
            log_ra = -np.inf
            break
        log_ra = min(log_ra, (la0 - np.log(n_a * m)) / (x - e0))
    log_rb = -np.inf
    if i1 >= 0 and c[i1] / c[i0] > 0.0 and e[i1] - e0 < 2.0:
        d = e[i1] - e0
        e1, la1 = e[i1], np.log(abs(c[i1]))
        lg = 0.0 if d <= 1.0 else 0.5 * np.log(max(1.0 - abs(np.cos(d * np.pi / 2)), 0.0))
        n_b = n_a - 1
        log_rb = np.inf
        for j in range(t + u):
            m = abs(c[j]) if j < t else bm[j - t]
            x = e[j] if j < t else be[j - t]
            if m == 0.0 or j == i0 or j == i1:
                continue
            if x > e1:
                v = (lg + la1 - np.log(n_b * m)) / (x - e1)
            elif x > e0:
                v = (lg + la0 - np.log(n_b * m)) / (x - e0)
            else:
                v = -np.inf
            log_rb = min(log_rb, v)
    return np.exp(max(log_ra, log_rb))


def indentation_radii(coef, expo, corners, mask, lf: LowFrequencyPlant, eps: float) -> np.ndarray:
    """Indentation radius per (design, corner) [rad/s], shape (n, n_corners).

    Parameters
    ----------
    coef, expo : ndarray, shape (n, T)
        Z_c = Σ coef s^expo (``Structure.impedance_terms``).
    corners : ndarray, shape (n_corners, 3)
        (m_eq, b_eq, k_eq).
    mask : ndarray of bool, shape (n_corners,)
        Corners to compute; the others get ``eps``.
    lf : LowFrequencyPlant
    eps : float
        The grid's indentation [rad/s].

    Returns
    -------
    ndarray, shape (n, n_corners)
        ``eps`` where the closed right half-disc of radius ``eps`` provably
        holds no zero of h = s Z_c + P E and no zero of Z_c is within 2 eps;
        otherwise a quarter of the smaller proved radius (0: none proved).
    """
    c = np.ascontiguousarray(coef, dtype=float)
    e = np.ascontiguousarray(np.broadcast_to(expo, c.shape), dtype=float) + 1.0  # s Z_c
    out = np.empty((c.shape[0], corners.shape[0]))
    _indentation_rows(c, e, np.ascontiguousarray(corners, dtype=float), np.asarray(mask, dtype=np.bool_),
                      float(lf.p0), float(lf.p1), float(lf.kappa2), float(lf.radius), float(eps), out)
    return out


@njit(cache=True, fastmath=False)
def _dominated(cf, ex, pw, bm, bpw, be):  # pragma: no cover - compiled
    """True when the monomials provably have no zero for 0 < |s| < r, Re s ≥ 0 (no logarithms).

    ``pw`` = r^ex and ``bpw`` = r^be; the terms must have distinct exponents.
    The sum of the other terms, each increasing in |s|, is checked at |s| = ε
    against the lead term (or, as in :func:`root_free_radius`, the two-term head).
    """
    t, u = cf.shape[0], bm.shape[0]
    i0, i1 = -1, -1
    for j in range(t):
        if cf[j] != 0.0 and (i0 < 0 or ex[j] < ex[i0]):
            i0 = j
    if i0 < 0:
        return False
    e0 = ex[i0]
    for j in range(t):
        if cf[j] != 0.0 and ex[j] > e0 and (i1 < 0 or ex[j] < ex[i1]):
            i1 = j
    lead = abs(cf[i0]) * pw[i0]
    total = 0.0
    ok_a = True
    for j in range(t + u):
        m = abs(cf[j]) if j < t else bm[j - t]
        if m == 0.0 or j == i0:
            continue
        x = ex[j] if j < t else be[j - t]
        if x <= e0:
            ok_a = False
            break
        total += m * (pw[j] if j < t else bpw[j - t])
    if ok_a and total < lead:
        return True
    if i1 < 0 or not (cf[i1] / cf[i0] > 0.0) or ex[i1] - e0 >= 2.0:
        return False
    d, e1 = ex[i1] - e0, ex[i1]
    gamma = 1.0 if d <= 1.0 else np.sqrt(max(1.0 - abs(np.cos(d * np.pi / 2)), 0.0))
    head1 = abs(cf[i1]) * pw[i1]
    s0, s1 = 0.0, 0.0
    for j in range(t + u):
        m = abs(cf[j]) if j < t else bm[j - t]
        if m == 0.0 or j == i0 or j == i1:
            continue
        x = ex[j] if j < t else be[j - t]
        v = m * (pw[j] if j < t else bpw[j - t])
        if x > e1:
            s1 += v
        elif x > e0:
            s0 += v
        else:
            return False
    # each half below half the head's bound: Σ ≤ γ (|a0| r^e0 + |a1| r^e1)/2 ≤ γ max(...)
    return s1 < 0.5 * gamma * head1 and s0 < 0.5 * gamma * lead


@njit(parallel=True, cache=True, fastmath=False)
def _indentation_rows(c, e, corners, mask, p0, p1, kappa2, radius, eps, out):  # pragma: no cover - compiled
    n, t = c.shape
    n_b = 3 if kappa2 > 0.0 else 0
    ipw = np.array([1.0, eps, eps * eps, eps ** 3, eps ** 4])
    be = np.array([2.0, 3.0, 4.0])[:n_b].copy()
    bpw = ipw[2:2 + n_b].copy()
    nob = np.zeros(0)
    n_chunks = min(n, 256)
    # workspaces per chunk of rows, not per row: allocation dominated the cost
    for ch in prange(n_chunks):
        cs, es, pws, pw2 = np.empty(t), np.empty(t), np.empty(t), np.empty(t)
        slot = np.empty(t, dtype=np.int64)
        cc, ee, pw = np.empty(t + 4), np.empty(t + 4), np.empty(t + 4)
        bm = np.empty(n_b)
        for q in range(4):
            ee[t + q] = q
            pw[t + q] = ipw[q]
        for i in range(ch * n // n_chunks, (ch + 1) * n // n_chunks):
            cs[:] = c[i]
            es[:] = e[i]
            # equal exponents are one monomial: merge them (a cancellation is exact)
            for a in range(t):
                for b in range(a + 1, t):
                    if es[b] == es[a] and cs[b] != 0.0:
                        cs[a] += cs[b]
                        cs[b] = 0.0
            for j in range(t):
                if i == ch * n // n_chunks or es[j] != ee[j]:  # the exponents rarely change between rows
                    pws[j] = eps ** es[j]
                    pw2[j] = (2.0 * eps) ** es[j]
                slot[j] = -1
                for q in range(4):
                    if es[j] == q:
                        slot[j] = q
            if _dominated(cs, es, pw2, nob, nob, nob):
                e_z = eps
            else:
                r_z = _radius_row(cs.copy(), es, nob, nob)
                # a zero of Z_c within 2 eps: every corner's contour must pass below it (VISIBLE_RADII)
                e_z = 0.25 * r_z if r_z < 2.0 * eps else eps
            for j in range(t):
                ee[j], pw[j] = es[j], pws[j]
            for k in range(corners.shape[0]):
                if not mask[k]:
                    out[i, k] = eps
                    continue
                m, b, kk = corners[k, 0], corners[k, 1], corners[k, 2]
                # (p0 + p1 s)(k + b s + m s²) exactly; the remainder of P only by its bound
                cc[t], cc[t + 1], cc[t + 2], cc[t + 3] = p0 * kk, p0 * b + p1 * kk, p0 * m + p1 * b, p1 * m
                for j in range(t):
                    if slot[j] >= 0:
                        cc[t + slot[j]] += cs[j]
                        cc[j] = 0.0
                    else:
                        cc[j] = cs[j]
                if n_b:
                    bm[0], bm[1], bm[2] = kappa2 * abs(p0) * abs(kk), kappa2 * abs(p0) * abs(b), kappa2 * abs(p0) * abs(m)
                if (n_b == 0 or radius >= eps) and _dominated(cc, ee, pw, bm, bpw, be):
                    out[i, k] = e_z
                    continue
                r_h = _radius_row(cc.copy(), ee, bm, be)
                if n_b:
                    r_h = min(r_h, radius)
                e_h = 0.25 * r_h if r_h < eps else eps
                out[i, k] = min(e_z, e_h)
