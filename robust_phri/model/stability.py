"""Closed-loop stability by the argument principle, and D-decomposition boundaries.

The characteristic function is f(s) = 1 + L(s), L = P Z_eq / Z_c.  Its
zeros in the right half-plane are the unstable closed-loop poles.  Along
the Nyquist contour (the imaginary axis, indented to the right of s = 0,
closed at infinity where L → 0):

    Z = P_ol − W,

with P_ol the open-loop RHP poles of L (plant poles plus RHP zeros of Z_c)
and W the counter-clockwise winding number of f around 0.  By conjugate
symmetry W is twice the winding of the upper half of the contour: the
quarter circle s = ε e^{jθ}, θ: 0 → π/2 (which handles the pole of Z_eq at
s = 0 and the branch point of s^α), then s = jω, ω: ε → ω_max.  W is
counted from sampled values by signed crossings of the negative real axis;
a sampled path is *trusted* only when the polygon through the samples
cannot differ from the true curve in its crossings: every chord's distance
from the origin exceeds the local second difference of the samples
(see :data:`TRUST_RATIO`); otherwise the caller re-samples it more densely.  A path that is still not trusted is marginal
(the design is on or very near the stability boundary) and is reported
unstable.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = [
    "TRUST_RATIO",
    "contour_path",
    "winding_from_samples",
    "d_decomposition",
]

#: Largest second difference |f_{j+1} − 2 f_j + f_{j−1}| allowed relative to the
#: distance of the adjacent chords from the origin.  The second difference is
#: about 8× the distance of the true curve from its chord, so 1 leaves a safety
#: factor of 8 against a crossing that the chords miss or invent.
TRUST_RATIO = 1.0

#: Number of samples on the quarter circle around s = 0.
N_ARC = 9


def contour_path(omega: np.ndarray, n_arc: int = N_ARC) -> np.ndarray:
    """Upper half of the indented Nyquist contour.

    Parameters
    ----------
    omega : ndarray, shape (n_omega,)
        Increasing positive frequencies [rad/s]; ``omega[0]`` is the radius ε
        of the indentation around s = 0.
    n_arc : int
        Samples on the quarter circle (its end point j ε is ``omega[0]``).

    Returns
    -------
    ndarray of complex, shape (n_arc - 1 + n_omega,)
        s from ε (real) along ε e^{jθ} to j ε, then up the imaginary axis.
    """
    theta = np.linspace(0.0, np.pi / 2, n_arc)[:-1]
    arc = omega[0] * np.exp(1j * theta)
    arc[0] = omega[0]  # exactly real, so f(ε) is exactly real
    return np.concatenate([arc, 1j * np.asarray(omega, dtype=float)])


def winding_from_samples(f: np.ndarray, trust_ratio: float = TRUST_RATIO) -> tuple[np.ndarray, np.ndarray]:
    """Counter-clockwise winding number of the full contour image, from the upper half.

    A compiled loop (:func:`_winding_rows`) with the arithmetic of the numpy
    form :func:`_winding_numpy`, hence its results bit for bit, without the
    temporaries (on the refined contours, 10⁴–10⁵ samples per design, the
    numpy form was most of the time of a 3-parameter ε-front).

    Parameters
    ----------
    f : ndarray of complex, shape (..., n_path)
        1 + L sampled along :func:`contour_path`.
    trust_ratio : float
        Allowed second difference relative to the chords' clearance from 0.

    Returns
    -------
    winding : ndarray of int, shape (...)
        W, the winding number of f around 0 over the whole Nyquist contour.
    trusted : ndarray of bool, shape (...)
        False where the samples cannot decide W: a chord too close to 0 for
        the local curvature, or f(jω_max) not yet settled near 1 (|L| ≥ 0.5).
    """
    f = np.asarray(f, dtype=complex)
    if f.shape[-1] < 3:
        return _winding_numpy(f, trust_ratio)
    shape = f.shape[:-1]
    w, ok = _winding_rows(np.ascontiguousarray(f.reshape(-1, f.shape[-1])), trust_ratio**2)
    return w.reshape(shape), ok.reshape(shape)


def _winding_numpy(f: np.ndarray, trust_ratio: float = TRUST_RATIO) -> tuple[np.ndarray, np.ndarray]:
    """:func:`winding_from_samples` by numpy (the reference of the compiled form; paths of fewer than 3 samples)."""
    re, im = f.real, f.imag
    up = im > 0
    cross = up[..., :-1] != up[..., 1:]
    dre = re[..., 1:] - re[..., :-1]
    dim = im[..., 1:] - im[..., :-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = re[..., :-1] - dre * im[..., :-1] / dim
    neg = cross & (x < 0)
    # leaving the upper half-plane across the negative real axis is counter-clockwise
    signed = np.where(up[..., :-1], 1, -1) * neg
    # every segment but the first stands twice in the closed image (itself and its
    # mirror); the first starts on the real axis at f(ε) and is counted with its mirror
    # explicitly, so that a start on the negative real axis (an odd number of
    # unstable open-loop poles) gives an odd winding number
    winding = 2 * signed[..., 1:].sum(axis=-1) + _first_segment(f[..., 0], f[..., 1])

    # clearance of each chord from the origin, against the local deviation of
    # the curve from its chords (second differences, ≈ 8× the deviation)
    a_re, a_im = re[..., :-1], im[..., :-1]
    d2 = dre * dre + dim * dim
    mag2 = re * re + im * im
    near = np.minimum(mag2[..., :-1], mag2[..., 1:])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(-(a_re * dre + a_im * dim) / d2, 0.0, 1.0)
    t = np.where(d2 > 0, t, 0.0)
    cx, cy = a_re + t * dre, a_im + t * dim
    # the same lower bound as the compiled kernel: a short chord stays ≥ min|f|/2 from 0
    clear2 = np.where(d2 <= near, 0.25 * near, cx * cx + cy * cy)
    sec = f[..., 2:] - 2.0 * f[..., 1:-1] + f[..., :-2]
    sec2 = sec.real**2 + sec.imag**2
    trusted = np.all(sec2 <= trust_ratio**2 * np.minimum(clear2[..., :-1], clear2[..., 1:]), axis=-1)
    trusted &= clear2.min(axis=-1) > 0
    trusted &= np.abs(f[..., -1] - 1.0) < 0.5
    return winding.astype(int), trusted


@njit(cache=True, fastmath=False, error_model="numpy")
def _nanmin(a, b):  # pragma: no cover - compiled
    """np.minimum of two floats: NaN if either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@njit(cache=True, fastmath=False, error_model="numpy")
def _cross_scalar(ar, ai, br, bi):  # pragma: no cover - compiled
    """:func:`_crossing` of one segment (a → b)."""
    up0 = ai > 0
    up1 = bi > 0
    x = ar - (br - ar) * ai / (bi - ai)
    if up0 != up1 and x < 0:
        return 1 if up0 else -1
    return 0


@njit(cache=True, fastmath=False, error_model="numpy")
def _winding_rows(f, tr2):  # pragma: no cover - compiled
    """(W, trusted) of each row of f (complex, n ≥ 3 samples), in :func:`_winding_numpy`'s arithmetic.

    ``tr2`` = trust_ratio².  Every float operation is the numpy form's, in
    its order (2.0 f as the complex product numpy takes); NaN propagates
    through minima and clipping as there.
    """
    n_rows, n = f.shape
    wind = np.zeros(n_rows, dtype=np.int64)
    trusted = np.zeros(n_rows, dtype=np.bool_)
    for r in prange(n_rows):
        count = 0
        ok = True
        clear_min = np.inf
        clear_nan = False
        cl_prev = 0.0
        for j in range(n - 1):
            a_re = f[r, j].real
            a_im = f[r, j].imag
            b_re = f[r, j + 1].real
            b_im = f[r, j + 1].imag
            dre = b_re - a_re
            dim = b_im - a_im
            up0 = a_im > 0
            if j >= 1 and up0 != (b_im > 0):
                x = a_re - dre * a_im / dim
                if x < 0:
                    count += 1 if up0 else -1
            d2 = dre * dre + dim * dim
            near = _nanmin(a_re * a_re + a_im * a_im, b_re * b_re + b_im * b_im)
            t = -(a_re * dre + a_im * dim) / d2
            # np.clip(t, 0, 1) = minimum(maximum(t, 0), 1), NaN kept
            if t == t:
                t = min(max(t, 0.0), 1.0)
            if not d2 > 0:
                t = 0.0
            cx = a_re + t * dre
            cy = a_im + t * dim
            cl = 0.25 * near if d2 <= near else cx * cx + cy * cy
            if cl != cl:
                clear_nan = True
            elif cl < clear_min:
                clear_min = cl
            if j >= 1:
                # second difference at samples j−1, j, j+1: (f_{j+1} − 2.0 f_j) + f_{j−1}
                tr = 2.0 * a_re - 0.0 * a_im
                ti = 2.0 * a_im + 0.0 * a_re
                sr = (b_re - tr) + f[r, j - 1].real
                si = (b_im - ti) + f[r, j - 1].imag
                if not (sr * sr + si * si <= tr2 * _nanmin(cl_prev, cl)):
                    ok = False
            cl_prev = cl
        f0r = f[r, 0].real
        f0i = 0.0
        f1 = f[r, 1]
        w1 = _cross_scalar(f0r, f0i, f1.real, f1.imag) + _cross_scalar(f1.real, -f1.imag, f0r, f0i)
        wind[r] = 2 * count + w1
        last = np.hypot(f[r, n - 1].real - 1.0, f[r, n - 1].imag)
        trusted[r] = ok and not clear_nan and clear_min > 0 and last < 0.5
    return wind, trusted


def _crossing(a, b):
    """Signed crossing (+1 counter-clockwise) of the negative real axis by the segment a → b."""
    up0, up1 = a.imag > 0, b.imag > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a.real - (b.real - a.real) * a.imag / (b.imag - a.imag)
    return np.where((up0 != up1) & (x < 0), np.where(up0, 1, -1), 0)


def _first_segment(f0, f1):
    """Crossings of f(ε) → f(s_1) and of its mirror conj(f(s_1)) → f(ε)."""
    f0 = np.asarray(f0).real + 0j  # f(ε) is real: drop rounding in its imaginary part
    return _crossing(f0, f1) + _crossing(np.conj(f1), f0)


def d_decomposition(omega: np.ndarray, phi: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Parameter-plane curve where a two-parameter affine loop has a pole at s = jω.

    For Z_c(s; θ) = θ_1 φ_1(s) + θ_2 φ_2(s), the characteristic equation
    Z_c(jω; θ) + g(jω) = 0, g = P Z_eq, is two real linear equations in θ.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Frequencies [rad/s].
    phi : ndarray of complex, shape (2, n)
        Basis functions at jω.
    g : ndarray of complex, shape (n,)
        P(jω) Z_eq(jω) [N s/m].

    Returns
    -------
    ndarray, shape (n, 2)
        θ(ω) on the boundary; NaN where the system is singular.
    """
    a = np.stack([np.stack([phi[0].real, phi[1].real], -1), np.stack([phi[0].imag, phi[1].imag], -1)], -2)
    rhs = -np.stack([g.real, g.imag], -1)
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (rhs[:, 0] * a[:, 1, 1] - a[:, 0, 1] * rhs[:, 1]) / det
        t2 = (a[:, 0, 0] * rhs[:, 1] - rhs[:, 0] * a[:, 1, 0]) / det
    out = np.stack([t1, t2], -1)
    out[np.abs(det) < 1e-300] = np.nan
    return out
