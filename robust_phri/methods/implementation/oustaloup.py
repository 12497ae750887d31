"""Oustaloup's recursive approximation of s^α on a band, discretised by Tustin with prewarping.

s^α ≈ ω_h^α Π_{k=−N..N} (s + ω'_k)/(s + ω_k),
ω'_k = ω_b (ω_h/ω_b)^{(k + N + (1 − α)/2)/(2N + 1)},
ω_k  = ω_b (ω_h/ω_b)^{(k + N + (1 + α)/2)/(2N + 1)}
(Oustaloup et al., IEEE TCAS-I 47(1), 2000; FOMCON ``oustapp``), 2N + 1
pole–zero pairs, exact at the band's geometric centre.  The admittance
Y = 1/(m_F s^α + b_F) is then rational, Y(s) = D(s)/(m_F ω_h^α N(s) + b_F D(s)),
and is discretised by the bilinear map with prewarping at ω_p,
s = (ω_p / tan(ω_p T/2)) (z − 1)/(z + 1), exact at ω = ω_p.

Refined (modified) Oustaloup (Xue, Zhao & Chen, Proc. IEEE ICMA 2006), on
the band normalised to ω_b ω_h = 1 by its centre ω_0 = √(ω_b ω_h), s̃ = s/ω_0:

    s̃^α ≈ K (d s̃² + b ω̃_h s̃)/(d(1 − α) s̃² + b ω̃_h s̃ + d α) Π_{k=−N..N} (s̃ + ω̃'_k)/(s̃ + ω̃_k),
    ω̃_k = (b ω̃_h/d)^{(α + 2k)/(2N + 1)},  ω̃'_k = (d ω̃_b/b)^{(α − 2k)/(2N + 1)},  b = 10, d = 9,

with the gain K = (b ω̃_h/d)^α that makes the mid-band gain error zero
(checked numerically: printed sources also give (d ω̃_h/b)^α, which is off by
(b/d)^{2α}, −0.73 dB at α = 0.4).  Its phase error stays within a few degrees
up to the band edges, where the plain filter's reaches tens of degrees.
"""

from __future__ import annotations

import numpy as np

from .filters import DiscreteFilter

__all__ = ["oustaloup_zpk", "oustaloup_filter", "refined_oustaloup_zpk"]

#: Xue's weighting constants of the refined filter.
REFINED_B, REFINED_D = 10.0, 9.0


def oustaloup_zpk(alpha: float, order: int, band: tuple[float, float]):
    """(zeros, poles, gain) in s of the approximation of s^α of order N on band (ω_b, ω_h) [rad/s]."""
    wb, wh = map(float, band)
    k = np.arange(-order, order + 1)
    n = 2 * order + 1
    wz = wb * (wh / wb) ** ((k + order + 0.5 * (1 - alpha)) / n)
    wp = wb * (wh / wb) ** ((k + order + 0.5 * (1 + alpha)) / n)
    return -wz, -wp, wh**alpha


def refined_oustaloup_zpk(alpha: float, order: int, band: tuple[float, float]):
    """(zeros, poles, gain) in s of the refined approximation of s^α (2N + 3 pairs) on band [rad/s]."""
    b, d = REFINED_B, REFINED_D
    w0 = float(np.sqrt(band[0] * band[1]))
    wh, wb = band[1] / w0, band[0] / w0
    k = np.arange(-order, order + 1)
    n = 2 * order + 1
    zeros = np.concatenate([-(d * wb / b) ** ((alpha - 2 * k) / n), [0.0, -b * wh / d]])
    poles = np.concatenate([-(b * wh / d) ** ((alpha + 2 * k) / n),
                            np.roots([d * (1 - alpha), b * wh, d * alpha])])
    gain = (b * wh / d) ** alpha / (1 - alpha)
    # s̃ = s/ω_0: every root scales by ω_0, and s^α = ω_0^α s̃^α
    return w0 * zeros, w0 * poles, w0**alpha * gain


def oustaloup_filter(sample_time: float, alpha: float, m_F: float, b_F: float, order: int,
                     band: tuple[float, float], prewarp: float | None = None, refined: bool = False) -> DiscreteFilter:
    """Y_d of Y = 1/(m_F s^α + b_F) through (refined) Oustaloup of ``order`` on ``band`` [rad/s], prewarped Tustin.

    ``prewarp`` [rad/s] defaults to the band's geometric centre, capped at
    0.8 × the Nyquist frequency π/T.
    """
    from scipy import signal

    T = float(sample_time)
    zs, ps, ks = (refined_oustaloup_zpk if refined else oustaloup_zpk)(alpha, order, band)
    # Y(s) = D/(m K N + b D); N, D monic of equal degree with roots zs, ps
    n_poly, d_poly = np.poly(zs), np.poly(ps)
    y_poles = np.roots(m_F * ks * n_poly + b_F * d_poly)
    y_gain = 1.0 / (m_F * ks + b_F)
    wp = prewarp if prewarp is not None else min(np.sqrt(band[0] * band[1]), 0.8 * np.pi / T)
    fs = wp / (2.0 * np.tan(wp * T / 2.0))
    zd, pd, kd = signal.bilinear_zpk(ps, y_poles, y_gain, fs)
    b, a = signal.zpk2tf(zd, pd, kd)
    info = (("alpha", float(alpha)), ("band_rad_s", [float(band[0]), float(band[1])]), ("prewarp_rad_s", float(wp)))
    return DiscreteFilter.from_polynomials("oustaloup_refined" if refined else "oustaloup", order, T,
                                           np.real(b), np.real(a),
                                           (tuple(zd), tuple(pd), float(np.real(kd))), info)
