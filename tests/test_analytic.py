"""Analytic references: a first-order plant P = a/(s + a) without delay and IOAC.

With Z_c = m s + b and Z_eq = (M s² + B s + K)/s the closed loop has the
characteristic polynomial

    χ(s) = s (s + a)(m s + b) + a (M s² + B s + K)
         = m s³ + (a m + b + a M) s² + a (b + B) s + a K,

so stability (Routh–Hurwitz), the stability boundary and ρ = min |χ/D|
(D = s (s + a)(m s + b)) are known in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from robust_phri.methods.metrics import TransparencySettings
from robust_phri.methods.scan import evaluate_table, stability_boundary

from conftest import first_order_problem

A = 20.0


def char_poly(m, b, M, B, K, a=A):
    return np.array([m, a * m + b + a * M, a * (b + B), a * K])


def routh_stable(m, b, M, B, K, a=A):
    c3, c2, c1, c0 = char_poly(m, b, M, B, K, a)
    if K == 0:  # χ = s (m s² + c2 s + c1): the root at 0 cancels the pole of Z_eq
        return c2 > 0 and c1 > 0
    return min(c3, c2, c1, c0) > 0 and c2 * c1 > c3 * c0


def rho_exact(m, b, M, B, K, a=A):
    """min over ω > 0 of |χ(jω)/D(jω)|, from the stationary points of a rational function of x = ω²."""
    num = np.poly1d(char_poly(m, b, M, B, K, a))
    den = np.poly1d([1.0, 0.0]) * np.poly1d([1.0, a]) * np.poly1d([m, b])
    if K == 0:
        num = np.poly1d(np.polydiv(num.coeffs, [1.0, 0.0])[0])
        den = np.poly1d(np.polydiv(den.coeffs, [1.0, 0.0])[0])

    def mag2(p):  # |p(jω)|² as a polynomial in x = ω²
        c = p.coeffs[::-1]  # ascending powers of s
        re = np.zeros(len(c))
        im = np.zeros(len(c))
        for k, ck in enumerate(c):
            (re if k % 2 == 0 else im)[k] = ck * (1j**k).real if k % 2 == 0 else ck * (1j**k).imag
        pr = np.polynomial.Polynomial(re)
        pi = np.polynomial.Polynomial(im)
        sq = pr * pr + pi * pi  # polynomial in ω with only even powers
        return np.polynomial.Polynomial(sq.coef[::2])

    n2, d2 = mag2(num), mag2(den)
    stat = (n2.deriv() * d2 - n2 * d2.deriv()).roots()
    x = stat.real[(abs(stat.imag) < 1e-9 * (1 + abs(stat.real))) & (stat.real > 0)]
    lo, hi = (2 * math.pi * 0.001) ** 2, (2 * math.pi * 1000.0) ** 2
    cands = np.concatenate([x[(x > lo) & (x < hi)], [lo, hi]])
    return float(np.sqrt(np.min(n2(cands) / d2(cands))))


CORNERS = [(0.0, 0.0, 300.0), (2.0, 10.0, 300.0), (5.0, 41.0, 600.0), (0.0, 41.0, 0.0), (5.0, 0.0, 1200.0)]


def single_corner_problem(M, B, K):
    return first_order_problem(A, corners=((M, B, K),))


def designs(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.05, 20.0, n), rng.uniform(0.5, 200.0, n)])


@pytest.mark.parametrize("corner", CORNERS)
def test_stability_matches_routh_hurwitz(corner):
    """Stable/unstable agrees with Routh–Hurwitz on random designs, including ones whose ρ-like
    minimum |1 + L| is far from 0 (instability seen only by counting encirclements)."""
    M, B, K = corner
    pb = single_corner_problem(M, B, K)
    theta = designs(400, seed=int(K + 10 * M + B))
    got = evaluate_table(pb, "ioac", theta)
    want = np.array([routh_stable(m, b, M, B, K) for m, b in theta])
    assert not got["marginal"].any()
    bad = np.flatnonzero(got["stable"].to_numpy() != want)
    assert bad.size == 0, f"disagreement at {theta[bad][:5]} (corner {corner})"
    assert want.any()


def test_unstable_with_large_return_difference_is_found():
    """An unstable design whose |1 + L| stays ≥ 0.3 on the axis: only the winding count reveals it."""
    M, B, K = 0.0, 0.0, 1200.0
    pb = single_corner_problem(M, B, K)
    ev = pb.evaluator("ioac")
    theta = designs(2000, seed=7)
    r = ev.evaluate(theta)
    want = np.array([routh_stable(m, b, M, B, K) for m, b in theta])
    far = (~want) & (r["min_return_difference"] > 0.3)
    assert far.any(), "test needs an unstable design with a large return difference"
    assert not r["stable"][far].any()


@pytest.mark.parametrize("corner", CORNERS)
def test_vector_margin_closed_form(corner):
    """ρ equals the exact minimum of the rational |χ/D| (rtol 1e-5: 100 points/decade, six
    bracket halvings and a parabola; the largest error measured was 6.5e-6 at a minimum on
    the grid's upper end, 1 kHz; atol 1e-6 covers near-marginal designs with ρ ~ 1e-4)."""
    M, B, K = corner
    pb = single_corner_problem(M, B, K)
    theta = designs(60, seed=3)
    r = pb.evaluator("ioac").evaluate(theta)
    want = np.array([rho_exact(m, b, M, B, K) for m, b in theta])
    assert_allclose(r["min_return_difference"], want, rtol=1e-5, atol=1e-6)


def test_transparency_cost_closed_form():
    """C = Σ W_k ln(|m jω + b| |jω + a| / (a z_ref)), exact (rtol 1e-12)."""
    pb = first_order_problem(A)
    tr: TransparencySettings = pb.transparency
    w = tr.omega()
    W = 1.0 / np.sqrt(1.0 + (tr.hz() / tr.weight_cutoff_hz) ** (2 * tr.weight_order))
    theta = designs(50, seed=11)
    want = [np.sum(W * np.log(np.hypot(b, m * w) * np.hypot(w, A) / (A * tr.z_ref))) for m, b in theta]
    assert_allclose(pb.evaluator("ioac").transparency_cost(theta), want, rtol=1e-12)


@pytest.mark.parametrize("K", [300.0, 1200.0])
def test_stability_boundary_closed_form(K):
    """D-decomposition boundary points satisfy the Routh equality c2 c1 = c3 c0 (rtol 1e-9)."""
    pb = first_order_problem(A, corners=((0.0, 0.0, K), (5.0, 41.0, K)))
    bnd = stability_boundary(pb, "ioac", K)
    assert len(bnd) > 10
    c = np.array([char_poly(r.m_F, r.b_F, r.m_eq, r.b_eq, K) for r in bnd.itertuples()])
    assert_allclose(c[:, 1] * c[:, 2], c[:, 0] * c[:, 3], rtol=1e-9)
