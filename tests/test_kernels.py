"""The compiled affine kernel agrees with the general numpy path."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from robust_phri.methods.metrics import DesignEvaluator


@pytest.mark.parametrize("sid", ["ioac", "foac-0.7", "foac-0.05"])
def test_kernel_matches_numpy_path(paper, sid):
    """Stability, winding decisions and C identical; ρ within 1e-6 where ρ ≥ 0.01 and 2e-5
    below (the kernel refines on a 64× finer sample grid, the numpy path by continuous
    golden-section search, both over one coarse step around every corner's sampled minimum)."""
    spec = paper.structures[sid]
    rng = np.random.default_rng(5)
    theta = np.column_stack([rng.uniform(0.2, 100.0, 3000), rng.uniform(0.001, 500.0, 3000)])
    args = (spec.structure, paper.plant, paper.robustness_corners(), paper.stability_corners(), paper.robustness.grid, paper.transparency)
    fast = DesignEvaluator(*args).evaluate(theta)
    slow = DesignEvaluator(*args, use_kernel=False).evaluate(theta)
    for key in ("stable", "marginal", "rhp_poles"):
        assert np.array_equal(fast[key], slow[key]), key
    assert_allclose(fast["transparency_cost"], slow["transparency_cost"], rtol=1e-12)
    rf, rs = fast["min_return_difference"], slow["min_return_difference"]
    big = rs >= 0.01
    assert_allclose(rf[big], rs[big], rtol=0, atol=1e-6)
    # near-marginal designs have minima narrower than the fine grid's step
    assert_allclose(rf[~big], rs[~big], rtol=0, atol=2e-5)


@pytest.mark.parametrize("sid", ["ioac", "foac-0.4", "foac-0.05"])
def test_box_kernels_match_numpy_path(paper, sid):
    """worst_case = "box": the compiled box margin equals the numpy path's to 1e-12 (same
    samples, same candidates, rounding only) and the compiled zero exclusion gives identical
    hit/proved verdicts (3000 random designs, including unstable ones)."""
    box = dict(worst_case="box", robustness_box=paper.robustness_box(),
               stability_boxes=[paper.scenarios[s] for s in paper.stability_scenarios])
    spec = paper.structures[sid]
    rng = np.random.default_rng(7)
    theta = np.column_stack([rng.uniform(0.2, 100.0, 3000), rng.uniform(0.001, 500.0, 3000)])
    args = (spec.structure, paper.plant, paper.robustness_corners(), paper.stability_corners(), paper.robustness.grid, paper.transparency)
    fast = DesignEvaluator(*args, **box)
    slow = DesignEvaluator(*args, use_kernel=False, **box)
    assert_allclose(fast._box_margin(theta), slow._box_margin(theta), rtol=0, atol=1e-12)
    hit_f, ok_f = fast._box_stability(theta)
    hit_s, ok_s = slow._box_stability(theta)
    assert np.array_equal(hit_f, hit_s) and np.array_equal(ok_f, ok_s)
    # both outcomes occur, so the comparison is not vacuous
    assert hit_f.any() and ok_f.any()
