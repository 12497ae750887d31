"""The compiled winding count gives the numpy form's results bit for bit (issue 16: 3-parameter fronts)."""

from __future__ import annotations

import numpy as np
import pytest

from robust_phri.model.stability import _winding_numpy, contour_path, winding_from_samples


def _paths(seed: int) -> np.ndarray:
    """Rows of 1 + L-like samples: circles around and past 0, near misses, repeats, zeros, NaN and inf."""
    rng = np.random.default_rng(seed)
    n = 257
    t = np.linspace(0.0, 1.0, n)
    rows = []
    for _ in range(60):
        turns = rng.choice([0.5, 1.0, 2.0, 3.5])
        centre = rng.normal() * rng.choice([0.01, 1.0, 3.0])
        radius = rng.choice([0.2, 1.0, 5.0])
        rows.append(1.0 + (centre + radius * np.exp(2j * np.pi * turns * t)) * (1.0 - t) ** 2)
    f = np.array(rows)
    f[0, :5] = f[0, 5]  # repeated samples (chords of length 0)
    f[1, 100] = 0.0  # a sample at the origin
    f[2, 50] = np.nan
    f[3, 60] = np.inf
    f[4, 70] = complex(np.inf, -np.inf)
    f[5] = f[5].real + 0j  # on the real axis throughout
    f[6, 0] = -2.0 + 1e-17j  # starts on the negative real axis
    f[7] *= 1e160  # squares overflow
    f[8] *= 1e-170  # squares underflow
    f[9, -1] = 1.6  # not settled at the end
    f[10] += rng.normal(scale=1e-3, size=n) * (1 + 1j)  # rough
    return f


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_winding_is_the_numpy_forms(seed):
    f = _paths(seed)
    w, ok = winding_from_samples(f)
    with np.errstate(all="ignore"):  # the numpy form warns on the NaN, inf and overflowing rows
        w_ref, ok_ref = _winding_numpy(f)
    np.testing.assert_array_equal(w, w_ref)
    np.testing.assert_array_equal(ok, ok_ref)
    assert ok.any() and (~ok).any() and np.unique(w).size > 2  # the cases decide both ways


def test_compiled_winding_on_a_real_loop_and_shapes():
    path = contour_path(np.logspace(-1, 3, 400))
    f = 1.0 + (30.0 / (path**2 + 2.0 * path + 25.0))[None, :] * np.array([[1.0], [-1.0], [4.0]])
    w, ok = winding_from_samples(f)
    np.testing.assert_array_equal(w, _winding_numpy(f)[0])
    np.testing.assert_array_equal(ok, _winding_numpy(f)[1])
    w3, ok3 = winding_from_samples(f.reshape(3, 1, -1))
    assert w3.shape == (3, 1) and np.array_equal(w3[:, 0], w)
    short = f[:, :2]  # fewer than three samples: the numpy form
    np.testing.assert_array_equal(winding_from_samples(short)[0], _winding_numpy(short)[0])
