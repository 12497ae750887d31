"""Oustaloup's recursive approximation of s^α on a band, discretised by Tustin with prewarping.

s^α ≈ ω_h^α Π_{k=−N..N} (s + ω'_k)/(s + ω_k),
ω'_k = ω_b (ω_h/ω_b)^{(k + N + (1 − α)/2)/(2N + 1)},
ω_k  = ω_b (ω_h/ω_b)^{(k + N + (1 + α)/2)/(2N + 1)}
(Oustaloup et al., IEEE TCAS-I 47(1), 2000; FOMCON ``oustapp``), 2N + 1
pole–zero pairs, exact at the band's geometric centre.  The admittance
Y = 1/(m_F s^α + b_F) is then rational, Y(s) = D(s)/(m_F ω_h^α N(s) + b_F D(s)),
and is discretised by the bilinear map with prewarping at ω_p,
s = (ω_p / tan(ω_p T/2)) (z − 1)/(z + 1), exact at ω = ω_p.
"""

from __future__ import annotations

import numpy as np

from .filters import DiscreteFilter

__all__ = ["oustaloup_zpk", "oustaloup_filter"]


def oustaloup_zpk(alpha: float, order: int, band: tuple[float, float]):
    """(zeros, poles, gain) in s of the approximation of s^α of order N on band (ω_b, ω_h) [rad/s]."""
    wb, wh = map(float, band)
    k = np.arange(-order, order + 1)
    n = 2 * order + 1
    wz = wb * (wh / wb) ** ((k + order + 0.5 * (1 - alpha)) / n)
    wp = wb * (wh / wb) ** ((k + order + 0.5 * (1 + alpha)) / n)
    return -wz, -wp, wh**alpha


def oustaloup_filter(sample_time: float, alpha: float, m_F: float, b_F: float, order: int,
                     band: tuple[float, float], prewarp: float | None = None) -> DiscreteFilter:
    """Y_d of Y = 1/(m_F s^α + b_F) through Oustaloup of ``order`` on ``band`` [rad/s] and prewarped Tustin.

    ``prewarp`` [rad/s] defaults to the band's geometric centre, capped at
    0.8 × the Nyquist frequency π/T.
    """
    from scipy import signal

    T = float(sample_time)
    zs, ps, ks = oustaloup_zpk(alpha, order, band)
    # Y(s) = D/(m K N + b D); N, D monic of degree 2N+1 with roots zs, ps
    n_poly, d_poly = np.poly(zs), np.poly(ps)
    y_poles = np.roots(m_F * ks * n_poly + b_F * d_poly)
    y_gain = 1.0 / (m_F * ks + b_F)
    wp = prewarp if prewarp is not None else min(np.sqrt(band[0] * band[1]), 0.8 * np.pi / T)
    fs = wp / (2.0 * np.tan(wp * T / 2.0))
    zd, pd, kd = signal.bilinear_zpk(ps, y_poles, y_gain, fs)
    b, a = signal.zpk2tf(zd, pd, kd)
    info = (("alpha", float(alpha)), ("band_rad_s", [float(band[0]), float(band[1])]), ("prewarp_rad_s", float(wp)))
    return DiscreteFilter.from_polynomials("oustaloup", order, T, np.real(b), np.real(a),
                                           (tuple(zd), tuple(pd), float(np.real(kd))), info)
