"""The closed-loop cut-off frequency (Sec. III-F).

The first frequency where |T_disp|, T_disp = X/F_h = 1/(s Z_disp),
Z_disp = 1/(G Y H) + k_e/s, is 3 dB below its DC gain.
"""

from __future__ import annotations

import numpy as np

from .grids import FrequencyGrid

__all__ = ["cutoff_hz"]


def cutoff_hz(ev, theta, k_e: float, grid: FrequencyGrid | None = None) -> np.ndarray:
    """Cut-off frequency ω_c of T_disp at environment stiffness ``k_e`` [Hz].

    The first grid frequency where |T_disp| < |T_disp(0)|/√2, refined by
    linear interpolation of ln|T_disp| in ln f.  NaN when |T_disp| never
    falls 3 dB on the grid, and where the loop of T_disp (Z_eq = k_e/s)
    is not closed-loop stable (:meth:`DesignEvaluator.stable_at` at ``[[0, 0, k_e]]``):
    the magnitude of an unstable T_disp is no bandwidth.

    Parameters
    ----------
    ev : DesignEvaluator
        Evaluator of the structure and plant.
    theta : array_like, shape (n_sets, n_params)
    k_e : float
        Environment stiffness [N/m], > 0.
    grid : FrequencyGrid, optional
        Search grid; default 1e-3–1e3 Hz, 200 points per decade (for a
        measured plant, clipped to its measured range).
    """
    if not k_e > 0:
        raise ValueError(f"cut-off stiffness k_e must be > 0 N/m, got {k_e!r}")
    if grid is None:
        grid = FrequencyGrid(1e-3, 1e3, 200)
        rng = getattr(ev.plant, "frequency_range_hz", None)
        if rng is not None:
            # measured plants are not extrapolated: search within their data
            grid = FrequencyGrid(max(1e-3, rng[0]), min(1e3, rng[1]), 200)
    f = grid.hz()
    s = 2j * np.pi * f
    zc = ev.structure.impedance(s, np.atleast_2d(theta))
    # |T_disp| = 1/|s Z_c/P + k_e|, DC gain 1/k_e; 3 dB down ⇔ |s Z_c/P + k_e|² > 2 k_e²
    d = np.abs(s[None, :] * zc / ev.plant(s)[None, :] + k_e)
    # DC gain from the lowest grid frequency, not 1/k_e: a controller with a
    # spring (s Z_c → k_F at s = 0) changes it
    dc = d[:, :1]
    below = d > np.sqrt(2.0) * dc
    first = np.argmax(below, axis=1)
    found = below[np.arange(below.shape[0]), first] & (first > 0)
    i = np.clip(first, 1, f.size - 1)
    rows = np.arange(d.shape[0])
    y0 = np.log(d[rows, i - 1])
    y1 = np.log(d[rows, i])
    target = np.log(np.sqrt(2.0) * dc[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((target - y0) / (y1 - y0), 0.0, 1.0)
    lf = np.log(f[i - 1]) + t * np.log(f[i] / f[i - 1])
    stable = ev.stable_at(theta, [[0.0, 0.0, float(k_e)]])
    return np.where(found & stable, np.exp(lf), np.nan)
