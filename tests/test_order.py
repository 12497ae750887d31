"""The optimal fractional order α*(ρ): α sweep of exact ε-fronts, free-α SCP front, grid envelope."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robust_phri.methods.epsilon import ClarabelBackend, EpsilonFront, EpsilonSolver, epsilon_front
from robust_phri.methods.epsilon.descent import Work
from robust_phri.methods.metrics import DesignEvaluator
from robust_phri.methods.studies.order import (FREE_ID, _foac_at, _free_problem, _problem_with, free_alpha_front, grid_order,
                               optimal_order, order_study)
from robust_phri.model.frd import MeasuredPlant
from robust_phri.methods.problem import ProblemError, parse_problem
from robust_phri.methods.scan import evaluate
from robust_phri.model.structures.foac import FOAC

from conftest import paper_dict

ALPHAS = [0.15, 0.2, 0.25, 0.4]
LEVELS = [0.5, 0.55, 0.6]


@pytest.fixture(scope="module")
def study(paper):
    # coarse grid check: 26 × 26 (m_F, b_F) per α (steps ≈ 4 and 20)
    return order_study(paper, "foac-0.4", ALPHAS, LEVELS, ALPHAS, n_m=26, n_b=26)


def test_optimal_order_is_the_envelope_of_the_fixed_order_fronts(paper):
    alphas = [0.1, 0.2, 0.3, 0.4, 0.7, 1.0]
    levels = [0.45, 0.55, 0.65]
    sweep = optimal_order(paper, "foac-0.4", alphas, levels)
    table = sweep.table
    cost = sweep.cost  # (alphas, levels as the table's rows)
    envelope = np.nanmin(cost, axis=0)
    np.testing.assert_allclose(table["cost_opt"], envelope, rtol=0, atol=0)
    # the reference order is one of the swept orders, so the optimum is never worse
    assert (table["gain"] >= 0).all()
    # the paper's comparison: α = 0.4 beats α = 0.7 and 1 at these levels (grid fronts, test_paper.py)
    a = list(sweep.alphas)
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
    free, sweep = study.free, study.sweep.table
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
    base = paper.structure("foac-0.4")
    pb = _problem_with(paper, {f"a{i}": _foac_at(base, x, f"a{i}") for i, x in enumerate((a - 0.01, a, a + 0.01))})
    c = [epsilon_front(pb, f"a{i}", levels=[0.55]).levels[0].transparency_cost for i in range(3)]
    # both stop at a relative C change of 1e-6 per step: 1e-4 absolute on C ≈ 8.5
    np.testing.assert_allclose(c[1], row["transparency_cost"], rtol=0, atol=1e-4)
    assert c[0] > row["transparency_cost"] + 1e-3 and c[2] > row["transparency_cost"] + 1e-3


def test_grid_check_agrees_with_the_sweep_within_the_grid_step(paper, study):
    """The ε-front at fixed α is the exact optimum, so the grid's best C is never below it, and above it
    by at most the first-order C change over one grid cell, 2 (|∂C/∂m_F| Δm_F + |∂C/∂b_F| Δb_F) at the
    front's design: from the optimum, the grid corner of its cell on the side where ρ grows is feasible
    to first order (the factor 2 allows one more cell for the curvature of ρ)."""
    sweep, grid = study.sweep, study.grid
    dm, db = grid.steps
    args = (paper.plant, paper.robustness_corners(), paper.stability_corners(), paper.robustness.grid,
            paper.transparency)
    for i, a in enumerate(sweep.alphas):
        j = int(np.flatnonzero(np.isclose(grid.alphas, a))[0])
        th = sweep.params[i]
        ev = DesignEvaluator(FOAC(a), *args)
        h = 1e-4
        dc_m = (ev.transparency_cost(th + [h, 0]) - ev.transparency_cost(th - [h, 0])) / (2 * h)
        dc_b = (ev.transparency_cost(th + [0, h]) - ev.transparency_cost(th - [0, h])) / (2 * h)
        excess = grid.cost[j] - sweep.cost[i]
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


class Recording(ClarabelBackend):
    """Clarabel, recording the role of every problem solved (``"descent"`` or ``"correction"``)."""

    def __init__(self) -> None:
        self.roles = []

    def solve(self, problem):
        self.roles.append(problem.role)
        return super().solve(problem)


def test_scp_reaches_the_free_alpha_optimum_where_m_F_b_F_and_alpha_all_move(paper):
    """At ρ = 0.75 the sweep's best design (α = 0.2) is far from the free-α optimum (m_F on its upper
    bound, α ≈ 0.16).  The SCP step ends on the linearised constraint, which the curvature in α makes
    the true one miss: without the second-order correction steps were rejected, the trust region
    collapsed and the level ended short or stalled with C ≈ 21.4."""
    free = _free_problem(paper, "foac-0.4", (0.05, 1.0))
    rec = Recording()
    solver = EpsilonSolver(free, FREE_ID, method="scp", backend=rec)
    theta0 = np.array([70.6838, 49.8306, 0.2])
    c0 = float(solver.ev.evaluate(theta0[None, :])["transparency_cost"][0])
    res = solver.solve_level(0.75, theta0)
    # every convex solve is a subproblem, the correction's too (the module docstring's 44 = 16 + 28)
    assert "correction" in rec.roles and res.iterations == len(rec.roles)
    assert res.status in ("optimal", "refined")
    assert res.stable and res.vector_margin >= 0.75 - 1e-6
    assert np.all(np.diff(res.cost_history) <= 0)
    assert res.transparency_cost < c0 - 0.3
    np.testing.assert_allclose(res.theta[0], 100.0, rtol=0, atol=1e-6)


def test_free_alpha_front_without_a_sweep_start_reports_the_level(paper):
    """A level the sweep did not reach (NaN row) and no previous optimum: the row says so, nothing is invented."""
    sweep = optimal_order(paper, "foac-0.4", [0.4], [0.55])
    sweep.table.loc[:, ["alpha_opt", "cost_opt", "m_F", "b_F"]] = np.nan
    out = free_alpha_front(paper, "foac-0.4", sweep)
    assert out["status"].tolist() == ["no_start"] and out["transparency_cost"].isna().all()


def test_order_study_of_a_foac_with_the_default_ranges():
    """A FOAC structure without m_F/b_F tables has the structure's default ranges: the derived
    problems take them from the structure spec (was: KeyError 'm_F' from the problem's raw dict)."""
    d = paper_dict()
    d.pop("report", None)
    d.pop("simulation", None)
    d["structures"] = {"foac-0.4": {"type": "foac", "alpha": 0.4}}
    p = parse_problem(d, source="default-ranges")
    free = _free_problem(p, "foac-0.4", (0.2, 0.6)).structure(FREE_ID)
    np.testing.assert_array_equal(free.bounds(), [*([q.lower, q.upper] for q in FOAC.parameters), [0.2, 0.6]])
    grid = grid_order(p, "foac-0.4", [0.4], [0.5], n_m=6, n_b=6)
    assert np.isfinite(grid.table["cost_opt"]).all()
    sweep = optimal_order(p, "foac-0.4", [0.4], [0.5])
    assert np.isfinite(sweep.table["cost_opt"]).all()


def test_order_study_keeps_a_plant_changed_in_python(paper):
    """A Problem changed in Python (here: its plant replaced by a measured FRD of twice its gain) keeps the
    change in the order study's derived problems (was: re-parsed from the raw file, the file's plant)."""
    f = np.logspace(-4, 4, 8001)  # dense enough for the delay's phase turn between samples (< 150 deg)
    plant = MeasuredPlant(f, 2.0 * paper.plant(2j * np.pi * f), paper.plant.rhp_poles())
    changed = dataclasses.replace(paper, plant=plant)
    assert _free_problem(changed, "foac-0.4", (0.3, 0.5)).plant is plant
    theta = np.array([[15.4, 49.0, 0.4], [30.0, 100.0, 0.4]])
    got = _free_problem(changed, "foac-0.4", (0.3, 0.5)).evaluator(FREE_ID).evaluate(theta)
    want = changed.evaluator("foac-0.4").evaluate(theta[:, :2])
    for key in ("transparency_cost", "min_return_difference"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-12, err_msg=key)
    # log(2) less transparency cost per unit weight than the file's plant: the change is visible
    before = paper.evaluator("foac-0.4").evaluate(theta[:, :2])["transparency_cost"]
    assert np.all(np.abs(got["transparency_cost"] - before) > 1e-3)


@pytest.mark.parametrize("fixed", ["m_F", "b_F"])
def test_grid_order_with_a_fixed_parameter(paper, fixed):
    """A parameter fixed by its range (lower == upper) has one grid value (was: ValueError n_b = 1)."""
    value = {"m_F": 15.0, "b_F": 50.0}[fixed]
    d = paper_dict()
    d.pop("report", None)
    d.pop("simulation", None)
    d["structures"] = {"foac-0.4": {**d["structures"]["foac-0.4"], fixed: {"lower": value, "upper": value, "step": 1.0}}}
    p = parse_problem(d, source="fixed")
    n_m, n_b = (1 if fixed == "m_F" else 6), (1 if fixed == "b_F" else 6)
    grid = grid_order(p, "foac-0.4", [0.3, 0.4], [0.3, 0.5], n_m=n_m, n_b=n_b)
    assert np.isfinite(grid.table["cost_opt"]).all()
    np.testing.assert_array_equal(grid.table[fixed], value)
    assert grid.n == (n_m, n_b) and grid.steps[["m_F", "b_F"].index(fixed)] == 0.0
    with pytest.raises(ValueError, match="n_m must be at least 2"):
        grid_order(paper, "foac-0.4", [0.4], [0.5], n_m=1, n_b=6)
    if fixed == "b_F":
        # the free-α front keeps it fixed, and does not call it range-limited (on its "bound")
        free = free_alpha_front(p, "foac-0.4", optimal_order(p, "foac-0.4", [0.3, 0.4], [0.5]))
        assert free["status"].isin(["optimal", "refined"]).all() and (free["b_F"] == value).all()
        assert not free["on_bound"].str.contains("b_F").any()


#: foac-free-alpha designs (m_F, b_F, α) next to the stability edge: undecided on the contour grid and
#: its 16x re-sampling only without the dense re-sampling (``dense_factors = ()``), decided with it
EDGE = np.array([[15.17, 12.500975, 0.2], [2.695, 37.500925, 0.2]])


def test_free_alpha_sections_follow_the_evaluators_dense_factors(paper):
    """The front evaluates its restart candidates with ``dense_factors = ()`` (``candidate_dense_factors``) on an
    evaluator of their own that shares the solver's section cache; the per-α section evaluators cached meanwhile
    must use the solver's ones afterwards (were left at (), so designs near the stability edge came out marginal
    for good)."""
    # α = 0.2 the top of the range: the last α of the candidate grid, still cached after the front
    fp = _free_problem(paper, "foac-0.4", (0.05, 0.2))
    front = EpsilonFront(fp, FREE_ID, levels=[0.6, 0.55], start={"m_F": 15.4, "b_F": 49.0, "alpha": 0.2})
    front.run()
    ev = front.solver.ev
    assert ev.dense_factors == (16, 256) and 0.2 in ev._sections  # the candidate grid's α = 0.2 section
    got, want = ev.evaluate(EDGE), fp.evaluator(FREE_ID).evaluate(EDGE)
    for key, v in want.items():
        np.testing.assert_array_equal(got[key], v, err_msg=key)
    assert not got["marginal"].any()
    ev.dense_factors = ()
    assert ev.evaluate(EDGE)["marginal"].all()


def test_free_alpha_evaluator_of_no_design(paper):
    """Zero designs: the same keys and dtypes as the fixed-α evaluator's, empty (was: {})."""
    got = _free_problem(paper, "foac-0.4", (0.2, 0.6)).evaluator(FREE_ID).evaluate(np.empty((0, 3)))
    want = paper.evaluator("foac-0.4").evaluate(np.empty((0, 2)))
    assert list(got) == list(want)
    for key, v in want.items():
        assert got[key].shape == (0,) and got[key].dtype == v.dtype, key


SCP_START = {"m_F": 70.6838, "b_F": 49.8306, "alpha": 0.2}


@pytest.mark.parametrize("steps", [1, 3])
def test_scp_correction_solves_once_per_checked_step(paper, steps):
    """``_correct(steps=k)`` checks k + 1 points, the last one the k-th solve's result: k solves (was k + 1,
    the last result never looked at).  Here each solve is made to move nothing, so the target is never met."""
    calls = []

    class Still:
        def solve(self, problem):
            calls.append(1)
            return np.zeros(problem.q.size)

    solver = EpsilonSolver(_free_problem(paper, "foac-0.4", (0.05, 1.0)), FREE_ID, method="scp", backend=Still())
    theta = np.array(list(SCP_START.values()))
    solver.init_constraint_grid(theta)
    target = float(solver.ratio(theta).min()) + 0.1
    work = Work()  # as a level solve starts
    assert solver._correct(theta, target, work, steps=steps) is None
    assert len(calls) == steps and work.iterations == steps


def test_scp_correction_crash_is_a_level_status(paper):
    """A solver crash inside the second-order correction is recorded as the level's ``solver_error`` status,
    as in the main subproblem, and the front goes on to the next levels (was: the exception escaped)."""
    crashes = []

    class CrashOnceInCorrection(ClarabelBackend):
        def solve(self, problem):
            if problem.role == "correction" and not crashes:
                crashes.append(1)
                raise RuntimeError("boom")
            return super().solve(problem)

    free = _free_problem(paper, "foac-0.4", (0.05, 1.0))
    result = epsilon_front(free, FREE_ID, levels=[0.75, 0.7], start=SCP_START, restarts=False,
                           backend=CrashOnceInCorrection())
    assert result.levels[0].message == "RuntimeError: boom"
    fr = result.to_frame()
    assert crashes and fr["status"].tolist() == ["solver_error: RuntimeError: boom", "refined"]
    assert fr["iterations"].iloc[0] > 0 and np.isnan(fr["transparency_cost"].iloc[0])
    assert fr["stable"].iloc[1] and fr["vector_margin"].iloc[1] >= 0.7 - 1e-6


def test_scp_with_a_fixed_parameter_is_not_trust_region_limited(paper):
    """α fixed by its range (lower == upper): its trust radius is 0 and |Δα| = 0 meets it, which made
    every step count as trust-region limited (73 subproblems); SCP then needs about CCP's number and
    reaches FOAC(0.4)'s exact front point."""
    solver = EpsilonSolver(_free_problem(paper, "foac-0.4", (0.4, 0.4)), FREE_ID, method="scp")
    res = solver.solve_level(0.55, np.array([15.4, 49.0, 0.4]))
    ccp = epsilon_front(paper, "foac-0.4", levels=[0.55]).to_frame()
    assert res.status in ("optimal", "refined") and res.theta[2] == 0.4
    assert res.iterations <= 3 * int(ccp["iterations"][0])
    # both stop at a relative C change of 1e-6 per step
    np.testing.assert_allclose(res.transparency_cost, ccp["transparency_cost"][0], rtol=1e-5)
