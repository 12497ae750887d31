"""The evaluator's thread choice by batch size (issue 16) leaves every number unchanged.

Each compiled kernel reduces per design sequentially, so its parallel and
serial forms give the same bits; the free-α sections' windowed fine grid
gives the values of the whole fine grid.  Timings are in
``tests/benchmarks/bench_evaluator.py``, not here.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

import robust_phri as rp
from robust_phri.methods.metrics import DesignEvaluator, kernels

PAPER = "problems/aydin2020.toml"


def _designs(ev, n, seed=0):
    params = ev.structure.parameters
    lo = np.array([p.lower for p in params])
    up = np.array([p.upper for p in params])
    return lo + (up - lo) * np.random.default_rng(seed).random((n, len(params)))


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def paper():
    return rp.load_problem(PAPER)


@pytest.mark.parametrize("worst_case, sid, n", [("corners", "foac-0.4", 200), ("box", "foac-0.4", 30),
                                                ("corners", "foac-free-alpha", 40), ("corners", "ioac", 100)])
def test_parallel_and_serial_kernels_give_the_same_bits(paper, monkeypatch, worst_case, sid, n):
    if numba.get_num_threads() < 2:
        pytest.skip("one numba thread: both forms are serial")
    ev = paper.with_worst_case(worst_case).evaluator(sid)
    theta = _designs(ev, n)
    if sid == "foac-free-alpha":
        theta[: n // 2, 2] = 0.5  # a group of designs sharing α, and designs with their own
    monkeypatch.setattr(kernels, "PARALLEL_MIN_DESIGNS", 1)
    monkeypatch.setattr(kernels, "PARALLEL_MIN_BOX_DESIGNS", 1)
    par = ev.evaluate(theta)
    monkeypatch.setattr(kernels, "PARALLEL_MIN_DESIGNS", 10**9)
    monkeypatch.setattr(kernels, "PARALLEL_MIN_BOX_DESIGNS", 10**9)
    ser = ev.evaluate(theta)
    _assert_same(par, ser)


def test_serial_twins_have_their_own_cache_entries():
    # numba's disk cache is keyed by the qualified name, not by ``parallel``
    for k in (kernels.affine_contour_metrics, kernels.affine_refine_minima, kernels.affine_box_margin,
              kernels.affine_box_stability):
        assert k.serial.py_func.__qualname__ == k.parallel.py_func.__qualname__ + "_serial"
        assert k.serial.targetoptions.get("parallel") is not True


def test_threads_for_restores_the_count():
    n = numba.get_num_threads()
    with kernels.threads_for(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == n
    with kernels.threads_for(kernels.PARALLEL_MIN_DESIGNS):
        assert numba.get_num_threads() == n


def test_section_window_matches_whole_fine_grid(paper, monkeypatch):
    ev = paper.evaluator("foac-free-alpha")
    theta = _designs(ev, 24, seed=1)
    one_by_one = [ev.evaluate(t[None]) for t in theta]  # windowed (a fresh α per call)
    monkeypatch.setattr(DesignEvaluator, "WINDOW_DESIGNS", 0)
    fresh = paper.evaluator("foac-free-alpha")
    for t, a in zip(theta, one_by_one):
        _assert_same(a, fresh.evaluate(t[None]))


@pytest.mark.parametrize("n_gen", [0, 1, 2, 3])
def test_compiled_zonotope_distance_gives_numpy_bits(n_gen):
    # the ε-solver's box rows use the compiled form: its fronts stay those of the numpy form
    from robust_phri.methods.metrics import zonotope_distance, zonotope_distance_compiled

    rng = np.random.default_rng(n_gen)
    c = rng.normal(size=(20, 300)) + 1j * rng.normal(size=(20, 300))
    scale = rng.choice([0.0, 0.1, 1.0, 3.0], size=(n_gen, 20, 300))
    g = (rng.normal(size=(n_gen, 20, 300)) + 1j * rng.normal(size=(n_gen, 20, 300))) * scale
    g[:, 0, :2] = np.conj(g[:, 0, :2])[::-1] if n_gen else g[:, 0, :2]  # antiparallel / repeated directions
    np.testing.assert_array_equal(zonotope_distance_compiled(c, g), zonotope_distance(c, g))
    z = c[0]
    np.testing.assert_array_equal(zonotope_distance_compiled(1.0 + c[1] / z, g[:, 2] / z[None]),
                                  zonotope_distance(1.0 + c[1] / z, g[:, 2] / z[None]))


@pytest.mark.parametrize("n_gen", [0, 1, 2, 3])
def test_compiled_zonotope_nearest_gives_numpy_bits(n_gen):
    from robust_phri.methods.metrics import zonotope_nearest
    from robust_phri.methods.metrics.worst_case import _zonotope_support

    rng = np.random.default_rng(10 + n_gen)
    c = rng.normal(size=(10, 300)) + 1j * rng.normal(size=(10, 300))
    g = (rng.normal(size=(n_gen, 10, 300)) + 1j * rng.normal(size=(n_gen, 10, 300))) * rng.choice(
        [0.0, 0.1, 1.0, 3.0], size=(n_gen, 10, 300))
    d, ur, ui = _zonotope_support(c, g, True)
    np.testing.assert_array_equal(zonotope_nearest(c, g), d * (ur + 1j * ui))
