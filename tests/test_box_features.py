"""The box kernels' zonotope distance in the unscaled frame (issue 16) against the candidates' form.

``kernels.box_features`` precomputes, per sample, what does not depend on
the design (vertex offsets, 1/|a_k|², the widths across each generator, a
flag for proper polygons of moderate size); ``kernels._features_d2`` then
gives the squared distance of c + Σ s_k a_k from the vertices, the segments
and an edge-normal containment test.  Both must give
:func:`~robust_phri.methods.metrics.zonotope_distance` to rounding, also for
parallel and zero generators, centres inside, on the boundary and far away;
the samples flagged irregular are those the kernels hand to the candidates'
form.
"""

from __future__ import annotations

import numpy as np
import pytest

from robust_phri.methods.metrics import kernels, zonotope_distance


def _features_distance(c, a):
    """√ of ``_features_d2`` at every sample, NaN where ``box_features`` says irregular or the squares are unsafe."""
    c = np.asarray(c, dtype=complex)
    a = np.ascontiguousarray(a, dtype=complex)
    vs, a2inv, sx, regular = kernels.box_features(a)
    d2 = np.empty(c.size)
    outside = np.empty(c.size, dtype=bool)
    kernels._features_d2(np.ascontiguousarray(c.real), np.ascontiguousarray(c.imag), 0, a, vs, a2inv, sx, d2,
                         outside)
    d = np.sqrt(d2)
    safe = regular & (np.abs(c.real) < kernels._SAFE_BIG) & (np.abs(c.imag) < kernels._SAFE_BIG)
    safe &= ~(outside & (d2 < 1e-240))
    return np.where(safe, d, np.nan), regular


@pytest.mark.parametrize("n_gen", [2, 3])
def test_features_distance_is_the_zonotope_distance(n_gen):
    rng = np.random.default_rng(40 + n_gen)
    n = 4000
    a = rng.normal(size=(n_gen, n)) + 1j * rng.normal(size=(n_gen, n))
    scale = 10.0 ** rng.uniform(-3, 3, n)
    a *= scale
    a[1, ::5] = a[0, ::5] * rng.normal(size=a[0, ::5].size)  # parallel pairs (m_eq and k_eq on the axis)
    a[0, 3::7] = 0.0  # a box of zero width in one parameter
    # centres inside, near the boundary and far out
    c = (rng.normal(size=n) + 1j * rng.normal(size=n)) * scale * rng.choice([0.2, 1.0, 2.0, 30.0], n)
    d, regular = _features_distance(c, a)
    ref = zonotope_distance(c, a)
    assert regular.mean() > 0.6  # the comparison is not vacuous
    ok = np.isfinite(d)
    np.testing.assert_allclose(d[ok], ref[ok], rtol=1e-12, atol=1e-14 * scale[ok].max())
    assert (d[ok] == 0).sum() > 100 and (d[ok] > 0).sum() > 1000


def test_features_irregular_samples_are_degenerate_sets():
    """All generators parallel (the arc's end s = ε, where every term is real) or one alone: no polygon."""
    a = np.array([[1.0, 2.0, 1.0 + 1j, 1e-70], [-3.0, 0.0, 2.0 + 2j, 1j]])
    _, regular = _features_distance(np.ones(4), a)
    assert regular.tolist() == [False, False, False, False]
    _, regular = _features_distance(np.ones(1), np.array([[1.0 + 0.5j], [2j]]))
    assert regular.tolist() == [True]


def test_mag_is_hypot_to_an_ulp():
    x = np.array([3.0, 1e-170, 1e200, 0.0, 1e-10, np.inf, np.nan, 5e-150])
    y = np.array([4.0, 1e-171, 1e199, 0.0, 3e-11, 1.0, 1.0, 5e-150])
    got = np.array([kernels._mag(u, v) for u, v in zip(x, y)])
    np.testing.assert_allclose(got, np.hypot(x, y), rtol=2.3e-16)
    assert got[5] == np.inf and np.isnan(got[6])


def test_box_margin_of_adversarial_designs_is_the_candidates_form(paper):
    """Designs whose |Z_c|² under- or overflows take the candidates' form at every sample: finite where it is."""
    ev = paper.with_worst_case("box").evaluator("foac-0.4")
    theta = np.array([[10.0, 40.0], [1e-300, 1e-300], [1e150, 1e150], [0.0, 0.0], [np.nan, 1.0], [-5.0, 40.0]])
    got = ev._box_margin(theta)
    assert got[0] > 0 and np.isfinite(got[0])
    assert got[3] == np.inf  # Z_c = 0 on the whole grid: |1 + L| unbounded
    assert np.isfinite(got[1]) and np.isfinite(got[2])
    slow = ev.__class__.__new__(ev.__class__)
    slow.__dict__.update(ev.__dict__)
    slow._basis = None  # the numpy blocks: the candidates' form of the scaled sets
    np.testing.assert_allclose(got[[0, 1, 2, 5]], slow._box_margin(theta[[0, 1, 2, 5]]), rtol=1e-12)


@pytest.mark.parametrize("scale", [1e-200, 1e-150, 1e150, 1e200])
def test_candidates_distance_is_scale_invariant_beyond_safe_squares(scale):
    """The candidates' norms are √(x² + y²) only where the squares are safe, hypot elsewhere: d(λc, λg) = λ d(c, g)."""
    from robust_phri.methods.metrics import zonotope_distance_compiled, zonotope_nearest

    rng = np.random.default_rng(7)
    c = rng.normal(size=300) + 1j * rng.normal(size=300)
    g = (rng.normal(size=(3, 300)) + 1j * rng.normal(size=(3, 300))) * 0.4
    ref = zonotope_distance(c, g)
    assert (ref > 0).sum() > 50 and (ref == 0).sum() > 50
    for f in (zonotope_distance, zonotope_distance_compiled):
        np.testing.assert_allclose(f(c * scale, g * scale) / scale, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(zonotope_nearest(c * scale, g * scale) / scale, zonotope_nearest(c, g),
                               rtol=1e-13, atol=1e-15)


def _margin_windows(ev, theta, a0, a, feat, phi0, phi):
    """Both forms of the box margin's distances on the whole grid, per design: (rectangle or None, general)."""
    n = phi0.shape[0]
    work = (np.empty((5, n)), np.empty(n, dtype=bool), np.empty(a.shape[0]), np.empty(a.shape[0]))
    rect, general = [], []
    for i in range(theta.shape[0]):
        d = np.empty(n)
        rect.append(d.copy() if kernels._rect_window(theta, i, phi0, phi, a0, feat, 0, n, d, work) else None)
        kernels._zonotope_window(theta, i, phi0, phi, a0, a, feat, 0, n, d, work)
        general.append(d.copy())
    return rect, general


def test_margin_rectangle_form_is_the_zonotope_distance():
    """On the imaginary axis the robustness box's set is a rectangle: its distance is the general form's to rounding."""
    import robust_phri as rp

    pb = rp.load_problem("problems/aydin2020.toml").with_worst_case("box")
    ev = pb.evaluator("foac-0.4")
    _, a0, a, feat = ev._box_axis_terms(1)
    assert feat[-1].all()  # every sample of the axis grid is a rectangle
    rng = np.random.default_rng(7)
    theta = np.array([[p.lower for p in pb.structure("foac-0.4").parameters]]) + rng.random((40, 2)) * 60.0
    theta[:3] = [[0.0, 0.0], [1e-300, 1e-300], [1e200, 1.0]]  # Z_c = 0, |Z_c|² underflowing, overflowing
    b = ev._basis
    rect, general = _margin_windows(ev, theta, a0, a, feat, b.phi0[ev.n_arc:], b.phi[:, ev.n_arc:])
    assert all(r is None for r in rect[:3])  # the general form decides the degenerate designs
    assert all(r is not None for r in rect[3:])
    for r, g in zip(rect[3:], general[3:]):
        np.testing.assert_allclose(r, g, rtol=1e-13, atol=0)


def test_margin_rectangle_form_declines_other_sets():
    """Generators neither parallel nor perpendicular (off the axis): no rectangle, the general form."""
    a = np.array([[1.0 + 0.0j, 2.0], [1.0 + 1.0j, 0.0 + 3.0j]])
    feat = kernels.margin_features(a)
    assert feat[-1].tolist() == [False, True]
    assert feat[6][1] == 3.0 and feat[7][1] == 2.0  # half-widths along the largest generator and across it


def test_zero_exclusion_rectangle_form_gives_the_general_forms_verdicts():
    """The zero exclusion's rectangles on the axis (polynomial plane) against the general form everywhere."""
    import robust_phri as rp
    from robust_phri.model.stability import TRUST_RATIO

    pb = rp.load_problem("problems/aydin2020.toml").with_worst_case("box")
    ev = pb.evaluator("foac-0.4")
    basis, sp, z0, gz, (spread, move, sec, feats), n_arc = ev._box_path_kernel_terms(1)
    assert feats[9][0] == n_arc  # the rectangles begin where the indentation meets the axis
    general = (*feats[:9], np.full_like(feats[9], sp.size), feats[10])
    spec = pb.structure("foac-0.4")
    lo = np.array([p.lower for p in spec.parameters])
    up = np.array([p.upper for p in spec.parameters])
    theta = lo + (up - lo) * np.random.default_rng(9).random((3000, lo.size))
    theta[:2] = [[0.0, 0.0], [-0.7, 4.6e-4]]
    args = (basis.phi0, basis.phi, sp, z0, gz)
    got = kernels.affine_box_stability(theta, *args, spread, move, sec, feats, n_arc, TRUST_RATIO)
    ref = kernels.affine_box_stability(theta, *args, spread, move, sec, general, n_arc, TRUST_RATIO)
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g, r)
    assert got[0].any() and got[1].any() and (~got[0] & ~got[1]).any()  # hits, proofs and undecided
