"""The optimal fractional order α*(ρ) from ε-fronts over an α sweep."""

from __future__ import annotations

import numpy as np
import pytest

from robust_phri.order import optimal_order
from robust_phri.problem import ProblemError


def test_optimal_order_is_the_envelope_of_the_fixed_order_fronts(paper):
    alphas = [0.1, 0.2, 0.3, 0.4, 0.7, 1.0]
    levels = [0.45, 0.55, 0.65]
    table = optimal_order(paper, "foac-0.4", alphas, levels)
    cost = table.attrs["cost"]  # (alphas, levels as the table's rows)
    envelope = np.nanmin(cost, axis=0)
    np.testing.assert_allclose(table["cost_opt"], envelope, rtol=0, atol=0)
    # the reference order is one of the swept orders, so the optimum is never worse
    assert (table["gain"] >= 0).all()
    # the paper's comparison: α = 0.4 beats α = 0.7 and 1 at these levels (grid fronts, test_paper.py)
    a = list(table.attrs["alphas"])
    assert (cost[a.index(0.4)] < cost[a.index(0.7)]).all() and (cost[a.index(0.7)] < cost[a.index(1.0)]).all()
    assert table["alpha_opt"].between(0.1, 1.0).all()


def test_optimal_order_needs_a_foac_structure(paper):
    with pytest.raises(ProblemError, match="not a FOAC"):
        optimal_order(paper, "ioac", [0.4], [0.5])
