"""The optimal fractional order α*(ρ): α sweep of exact ε-fronts, free-α SCP front, grid envelope."""

from __future__ import annotations

import numpy as np
import pytest

from robust_phri.epsilon import EpsilonSolver, epsilon_front
from robust_phri.metrics import DesignEvaluator
from robust_phri.order import (FREE_ID, _free_problem, _problem_with, free_alpha_front, grid_order, optimal_order,
                               order_study)
from robust_phri.problem import ProblemError
from robust_phri.scan import evaluate
from robust_phri.structures.foac import FOAC

ALPHAS = [0.15, 0.2, 0.25, 0.4]
LEVELS = [0.5, 0.55, 0.6]


@pytest.fixture(scope="module")
def study(paper):
    # coarse grid check: 26 × 26 (m_F, b_F) per α (steps ≈ 4 and 20)
    return order_study(paper, "foac-0.4", ALPHAS, LEVELS, ALPHAS, n_m=26, n_b=26)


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


@pytest.mark.parametrize("func", [optimal_order, grid_order])
def test_order_needs_a_foac_structure(paper, func):
    with pytest.raises(ProblemError, match="not a FOAC"):
        func(paper, "ioac", [0.4], [0.5])


@pytest.mark.parametrize("alpha", [0.1, 0.4, 0.9])
def test_free_alpha_evaluator_is_the_fixed_alpha_evaluator(paper, alpha):
    """foac-free-alpha designs are evaluated by the compiled FOAC(α) kernel per α: the same numbers
    as FOAC(α) bit for bit, and within the numpy path's refinement accuracy of it."""
    free = _free_problem(paper, "foac-0.4", (0.05, 1.0))
    spec = free.structure(FREE_ID)
    rng = np.random.default_rng(1)
    mb = np.column_stack([rng.uniform(0.2, 100.0, 40), rng.uniform(0.001, 500.0, 40)])
    # mixed orders in one call: the groups are scattered back in place
    alphas = np.where(np.arange(40) % 2 == 0, alpha, 0.3)
    got = free.evaluator(FREE_ID).evaluate(np.column_stack([mb, alphas]))
    args = (paper.plant, paper.robustness_corners(), paper.stability_corners(), paper.robustness.grid,
            paper.transparency)
    for a in (alpha, 0.3):
        rows = alphas == a
        want = DesignEvaluator(FOAC(a), *args).evaluate(mb[rows])
        for key, v in want.items():
            np.testing.assert_array_equal(got[key][rows], v, err_msg=key)
    slow = DesignEvaluator(spec.structure, *args, use_kernel=False).evaluate(np.column_stack([mb, alphas]))
    np.testing.assert_array_equal(slow["stable"], got["stable"])
    # golden section (numpy) vs the compiled fine-grid refinement: README's 1e-6-level agreement
    np.testing.assert_allclose(slow["vector_margin"], got["vector_margin"], rtol=0, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(slow["transparency_cost"], got["transparency_cost"], rtol=1e-12)


def test_free_alpha_front_beats_the_sweep_and_is_verified(paper, study):
    free, sweep = study.free, study.sweep
    assert free["status"].isin(["optimal", "refined"]).all()
    # SCP starts from the sweep's best design and accepts only steps that lower the true C
    tol = 1e-9 * np.maximum(1.0, np.abs(sweep["cost_opt"]))
    assert (free["transparency_cost"].to_numpy() <= sweep["cost_opt"].to_numpy() + tol).all()
    assert (free["vector_margin"] >= free["epsilon"] - 1e-6).all() and free["stable"].all()
    fp = _free_problem(paper, "foac-0.4", (min(ALPHAS), max(ALPHAS)))
    for _, row in free.iterrows():
        e = evaluate(fp, FREE_ID, {k: row[k] for k in ("m_F", "b_F", "alpha")})
        np.testing.assert_allclose([e.transparency_cost, e.vector_margin],
                                   [row["transparency_cost"], row["vector_margin"]], rtol=0, atol=1e-9)
        assert e.stable
    np.testing.assert_allclose(free["gain"], free["cost_reference"] - free["transparency_cost"], rtol=0, atol=0)


def test_free_alpha_optimum_is_optimal_in_alpha(paper, study):
    """At α* the fixed-α exact front gives the free-α C (same point), and α* ± 0.01 give more."""
    row = study.free.set_index("epsilon").loc[0.55]
    a = float(row["alpha"])
    base = paper.raw["structures"]["foac-0.4"]
    pb = _problem_with(paper, {f"a{i}": {**base, "alpha": x} for i, x in enumerate((a - 0.01, a, a + 0.01))})
    c = [float(epsilon_front(pb, f"a{i}", levels=[0.55])["transparency_cost"][0]) for i in range(3)]
    # both stop at a relative C change of 1e-6 per step: 1e-4 absolute on C ≈ 8.5
    np.testing.assert_allclose(c[1], row["transparency_cost"], rtol=0, atol=1e-4)
    assert c[0] > row["transparency_cost"] + 1e-3 and c[2] > row["transparency_cost"] + 1e-3


def test_grid_check_agrees_with_the_sweep_within_the_grid_step(paper, study):
    """The ε-front at fixed α is the exact optimum, so the grid's best C is never below it, and above it
    by at most the first-order C change over one grid cell, 2 (|∂C/∂m_F| Δm_F + |∂C/∂b_F| Δb_F) at the
    front's design: from the optimum, the grid corner of its cell on the side where ρ grows is feasible
    to first order (the factor 2 allows one more cell for the curvature of ρ)."""
    sweep, grid = study.sweep, study.grid
    dm, db = grid.attrs["steps"]
    args = (paper.plant, paper.robustness_corners(), paper.stability_corners(), paper.robustness.grid,
            paper.transparency)
    for i, a in enumerate(sweep.attrs["alphas"]):
        j = int(np.flatnonzero(np.isclose(grid.attrs["alphas"], a))[0])
        th = sweep.attrs["params"][i]
        ev = DesignEvaluator(FOAC(a), *args)
        h = 1e-4
        dc_m = (ev.transparency_cost(th + [h, 0]) - ev.transparency_cost(th - [h, 0])) / (2 * h)
        dc_b = (ev.transparency_cost(th + [0, h]) - ev.transparency_cost(th - [0, h])) / (2 * h)
        excess = grid.attrs["cost"][j] - sweep.attrs["cost"][i]
        assert (excess >= -1e-6).all(), (a, excess)
        assert (excess <= 2 * (np.abs(dc_m) * dm + np.abs(dc_b) * db)).all(), (a, excess)


def test_order_study_claims(study):
    """The report's claims: α* below the reference 0.4 and a gain over it at every level, the free-α
    front at or below the sweep envelope and (same α list) the grid envelope, summary = tables."""
    s, free = study.summary, study.free
    assert s["reference_alpha"] == 0.4 and s["n_failed"] == 0
    assert (free["alpha"] < 0.4).all() and (free["gain"] > 0).all()
    assert s["gain_over_sweep_max"] >= 0 and s["grid_minus_sweep_min"] >= -1e-6 and s["free_minus_grid_max"] <= 1e-9
    row = free.set_index("epsilon").loc[0.55]
    assert s["at_epsilon"] == 0.55
    np.testing.assert_allclose([s["at_alpha"], s["at_cost"], s["at_gain"]],
                               [row["alpha"], row["transparency_cost"], row["gain"]], rtol=0, atol=0)
    np.testing.assert_allclose([s["gain_min"], s["gain_max"]], [free["gain"].min(), free["gain"].max()], rtol=0)
    # range-limited optimum: b_F on its lower bound at these levels, as the report states
    assert (free["on_bound"] == "b_F=lower").all()
    fr = study.fronts
    np.testing.assert_allclose(fr["cost_alpha_0.4"], free["cost_reference"], rtol=0, atol=0)
    assert (fr["cost_free"] <= fr["cost_envelope"] + 1e-9).all()


def test_scp_reaches_the_free_alpha_optimum_where_m_F_b_F_and_alpha_all_move(paper):
    """At ρ = 0.75 the sweep's best design (α = 0.2) is far from the free-α optimum (m_F on its upper
    bound, α ≈ 0.16).  The SCP step ends on the linearised constraint, which the curvature in α makes
    the true one miss: without the second-order correction steps were rejected, the trust region
    collapsed and the level ended short or stalled with C ≈ 21.4."""
    free = _free_problem(paper, "foac-0.4", (0.05, 1.0))
    solver = EpsilonSolver(free, FREE_ID, method="scp")
    theta0 = np.array([70.6838, 49.8306, 0.2])
    c0 = float(solver.ev.evaluate(theta0[None, :])["transparency_cost"][0])
    res = solver.solve_level(0.75, theta0)
    assert res.status in ("optimal", "refined")
    assert res.stable and res.vector_margin >= 0.75 - 1e-6
    assert np.all(np.diff(res.cost_history) <= 0)
    assert res.transparency_cost < c0 - 0.3
    np.testing.assert_allclose(res.theta[0], 100.0, rtol=0, atol=1e-6)


def test_free_alpha_front_without_a_sweep_start_reports_the_level(paper):
    """A level the sweep did not reach (NaN row) and no previous optimum: the row says so, nothing is invented."""
    sweep = optimal_order(paper, "foac-0.4", [0.4], [0.55])
    sweep.loc[:, ["alpha_opt", "cost_opt", "m_F", "b_F"]] = np.nan
    out = free_alpha_front(paper, "foac-0.4", sweep)
    assert out["status"].tolist() == ["no_start"] and out["transparency_cost"].isna().all()
