"""ε-constraint front (robust_phri.methods.epsilon): optimality against the grid, verification,
monotone CCP, dominance, weighted-sum gap, paper designs, failures, CCP vs SCP."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

import robust_phri.methods.epsilon as eps_mod
from robust_phri import evaluate, parse_problem, scan
from robust_phri.methods.epsilon import backend as backends
from robust_phri.methods.epsilon import (ClarabelBackend, EpsilonSolver, LevelStatus, SubproblemError, epsilon_front,
                                         most_robust_design, solve_level)
from robust_phri.methods.fronts.pareto import grid_front, hypervolume, min_cost_at_margin, weighted_sum_front

PAPER = Path(__file__).resolve().parents[1] / "problems" / "aydin2020.toml"
SID = "foac-0.4"
COLUMNS = ["structure", "epsilon", "m_F", "b_F", "transparency_cost", "vector_margin", "stable",
           "certificate", "optimality_residual", "iterations", "solve_time_s", "status"]


def _paper_dict() -> dict:
    with open(PAPER, "rb") as fh:
        return tomllib.load(fh)


def _coarse():
    """The paper problem with grid steps m_F 1.0, b_F 10 and 50 points/decade for ρ."""
    d = copy.deepcopy(_paper_dict())
    for st in d["structures"].values():
        st["m_F"]["step"] = 1.0
        st["b_F"]["step"] = 10.0
    d["robustness"]["points_per_decade"] = 50
    return parse_problem(d, source="coarse-aydin2020")


@pytest.fixture(scope="module")
def paper():
    return parse_problem(_paper_dict(), source=str(PAPER))


@pytest.fixture(scope="module")
def coarse():
    return _coarse()


@pytest.fixture(scope="module")
def grid(coarse):
    table = scan(coarse, SID)
    return table, grid_front(table)


@pytest.fixture(scope="module")
def front(coarse, grid):
    """ε-front at 24 of the grid front's own ρ values ≥ 0.3 (evenly picked by index)."""
    _, gf = grid
    rho = gf["vector_margin"].to_numpy()
    rho = rho[rho >= 0.3]
    rho = rho[np.unique(np.linspace(0, rho.size - 1, min(24, rho.size)).round().astype(int))]
    return epsilon_front(coarse, SID, levels=rho).to_frame()


def test_columns_and_statuses(front):
    assert list(front.columns) == COLUMNS
    assert np.all(np.diff(front["epsilon"]) < 0)
    # every level is a verified point meeting its ε (no failure, nothing short)
    assert set(front["status"]) <= {"optimal", "refined"}
    assert front["stable"].all()
    assert np.all(front["vector_margin"] >= front["epsilon"] - 1e-6)


def test_not_worse_than_grid(front, grid):
    """C_ε(ε) ≤ min C over stable grid points with ρ ≥ ε, plus tol.

    Grid points with ρ ≥ ε are feasible for the continuous problem, so no
    allowance for the grid step is needed; tol = 2e-4 · max(1, |C|) covers
    only the CCP stopping rule (relative change of C < 1e-6 per iteration):
    near ε ≈ 0.49 C is flat along ρ = ε to ~1e-4 relative over Δm_F ≈ 2
    (e.g. C = 8.5437 at (14.2, 40.0) and 8.5445 at (15.2, 38.8), both at
    ρ = 0.49124), where the CCP creeps and stops early.  Elsewhere the gap
    goes the other way and is far larger: the grid step (1 in m_F, 10 in
    b_F) costs the grid designs C.
    """
    table, _ = grid
    best = min_cost_at_margin(table[table["stable"]], front["epsilon"].to_numpy())
    c = front["transparency_cost"].to_numpy()
    tol = 2e-4 * np.maximum(1.0, np.abs(best))
    assert np.all(c <= best + tol), np.c_[front["epsilon"], c, best]
    assert np.median(best - c) > 0.01  # the continuous optimum beats the grid


def test_reported_metrics_equal_evaluate(coarse, front):
    for _, row in front.iterrows():
        e = evaluate(coarse, SID, {"m_F": row["m_F"], "b_F": row["b_F"]})
        assert e.stable
        np.testing.assert_allclose(row["transparency_cost"], e.transparency_cost, rtol=1e-9)
        np.testing.assert_allclose(row["vector_margin"], e.vector_margin, rtol=1e-9)


def test_dominates_grid_front_and_hypervolume(front, grid):
    """Like for like: the grid-front points at the ε levels (the levels are
    grid-front ρ values) are each weakly dominated by the ε-front, and the
    hypervolume of the ε-front is ≥ that of those grid-front points.

    (The 24-level ε-front is a sample of the continuous front; against all
    ~400 grid-front points of the overlap its staircase would miss the area
    between levels, which says nothing about optimality.)
    """
    _, gf = grid
    levels = front["epsilon"].to_numpy()
    g = gf[np.isin(gf["vector_margin"].to_numpy(), levels)]
    assert len(g) == len(levels)
    c_e, r_e = front["transparency_cost"].to_numpy(), front["vector_margin"].to_numpy()
    for c, r in zip(g["transparency_cost"], g["vector_margin"]):
        tol = 2e-4 * max(1.0, abs(c))  # see test_not_worse_than_grid
        assert np.any((c_e <= c + tol) & (r_e >= r - 1e-6)), (c, r)
    # reference point: worst C of both + 1, lowest level − 0.01
    ref = (max(c_e.max(), g["transparency_cost"].max()) + 1.0, levels.min() - 0.01)
    hv_e = hypervolume(c_e, r_e, ref)
    hv_g = hypervolume(g["transparency_cost"], g["vector_margin"], ref)
    assert hv_e >= hv_g, (hv_e, hv_g)


def test_weighted_sum_misses_nonconvex_part(front):
    """The paper's weighted sum (eq. 9) reaches only convex-hull points of a front.

    Applied to the ε-front itself, some non-dominated ε-front points are
    reached by no weight in [0, 1] (step 0.001): the front is not convex
    there (for foac-0.4 around ρ ≈ 0.4–0.55, where b_F drops to its bound).
    """
    ws = weighted_sum_front(front, ["m_F", "b_F"], w_step=0.001)
    reached = {(round(m, 9), round(b, 9)) for m, b in zip(ws["m_F"], ws["b_F"])}
    missed = [i for i, (m, b) in enumerate(zip(front["m_F"], front["b_F"])) if (round(m, 9), round(b, 9)) not in reached]
    assert len(missed) >= 2, missed
    # each missed point lies above the chord of its reached neighbours (non-convex part)
    c, r = front["transparency_cost"].to_numpy(), front["vector_margin"].to_numpy()
    hit = np.setdiff1d(np.arange(len(front)), missed)
    for i in missed:
        above, below = hit[r[hit] > r[i]], hit[r[hit] < r[i]]
        if above.size and below.size:
            a, b = above[np.argmin(r[above])], below[np.argmax(r[below])]
            chord = c[b] + (c[a] - c[b]) * (r[i] - r[b]) / (r[a] - r[b])
            assert c[i] >= chord - 1e-9


def test_ccp_cost_decreases_monotonically(coarse):
    solver = EpsilonSolver(coarse, SID)
    theta0, rho0, _ = most_robust_design(solver.ev, solver.bounds)
    res = solver.solve_level(0.6, theta0)
    h = np.asarray(res.cost_history)
    assert h.size >= 3 and res.success
    assert np.all(np.diff(h) <= 0.0)
    assert h[-1] == pytest.approx(res.transparency_cost, rel=1e-12)


# the published designs (Aydin et al. 2020, Table/Sec. III-F) at ρ = 0.553
PUBLISHED = [("ioac", 3.2, 90.0, 16.77, 0.3), ("foac-0.7", 5.8, 71.0, 13.95, 0.3), ("foac-0.4", 15.4, 49.0, 11.30, None)]


@pytest.mark.parametrize("sid,m_F,b_F,cost,dm", PUBLISHED)
def test_paper_designs(paper, sid, m_F, b_F, cost, dm):
    res = solve_level(paper, sid, 0.553)
    assert res.success and res.stable
    assert res.vector_margin >= 0.553 - 1e-6
    e = evaluate(paper, sid, {"m_F": res.theta[0], "b_F": res.theta[1]})
    assert e.transparency_cost == pytest.approx(res.transparency_cost, rel=1e-9)
    # within the published design's tolerance, or better: lower C at ρ ≥ 0.553
    assert res.transparency_cost <= cost + 0.3
    assert abs(res.theta[1] - b_F) <= 3.0
    if dm is not None:
        assert abs(res.theta[0] - m_F) <= dm
    else:  # FOAC 0.4: the C criterion above decides
        assert abs(res.theta[0] - m_F) <= 1.0


class _Flaky(ClarabelBackend):
    """Clarabel, failing every subproblem while ``level`` is 0.8."""

    level = None

    def solve(self, problem):
        if self.level == 0.8:
            raise SubproblemError(LevelStatus.SOLVER_ERROR, "injected")
        return super().solve(problem)


def test_failure_is_recorded_and_trace_continues(coarse, monkeypatch):
    levels = [0.85, 0.8, 0.75, 0.7]
    flaky = _Flaky()

    orig = EpsilonSolver.solve_level

    def tagged(self, epsilon, theta0, **kw):
        flaky.level = epsilon
        return orig(self, epsilon, theta0, **kw)

    monkeypatch.setattr(EpsilonSolver, "solve_level", tagged)
    result = epsilon_front(coarse, "ioac", levels=levels, backend=flaky)
    df = result.to_frame()
    assert len(df) == 4
    failed = result.levels[1]
    assert failed.status == LevelStatus.SOLVER_ERROR and failed.message == "injected" and not failed.success
    st = dict(zip(df["epsilon"], df["status"]))
    assert st[0.8] == "solver_error: injected"
    assert df.loc[df["epsilon"] == 0.8, ["m_F", "b_F"]].isna().all(axis=None)
    for e in (0.85, 0.75, 0.7):
        assert st[e] in ("optimal", "refined")
    assert df["transparency_cost"].dropna().is_monotonic_decreasing


class _Infeasible:
    """A backend whose every subproblem is infeasible."""

    def solve(self, problem):
        raise SubproblemError(LevelStatus.INFEASIBLE)


def test_infeasible_status_from_solver(coarse):
    df = epsilon_front(coarse, "ioac", levels=[0.8, 0.7], backend=_Infeasible()).to_frame()
    assert list(df["status"]) == ["infeasible", "infeasible"]
    assert not df["stable"].any()


def test_scp_matches_ccp_for_ioac(coarse):
    """The Jacobian/trust-region path (method="scp") and the affine CCP give the
    same front for IOAC: C within 1e-4 relative, θ within 1 % (both stop on a
    relative change of C below 1e-6, on a flat valley of C along ρ = ε)."""
    levels = [0.8, 0.65, 0.553]
    a = epsilon_front(coarse, "ioac", levels=levels, method="ccp").to_frame()
    # a trust region as large as the box: with an exact (affine) model every
    # SCP step is then the CCP step; smaller regions may steer the descent
    # into another local minimum (at ε = 0.8 IOAC has one at m_F = 0.2)
    b = epsilon_front(coarse, "ioac", levels=levels, method="scp", trust_radius=1.0).to_frame()
    assert set(a["status"]) <= {"optimal", "refined"} and set(b["status"]) <= {"optimal", "refined"}
    np.testing.assert_allclose(b["transparency_cost"], a["transparency_cost"], rtol=1e-4)
    np.testing.assert_allclose(b[["m_F", "b_F"]].to_numpy(), a[["m_F", "b_F"]].to_numpy(), rtol=1e-2)


def test_progress_and_default_levels(coarse):
    seen = []
    df = epsilon_front(coarse, "ioac", n_levels=3, rho_min=0.7, progress=lambda d, t: seen.append((d, t))).to_frame()
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert df["epsilon"].iloc[-1] == pytest.approx(0.7)
    assert np.all(df["vector_margin"] >= df["epsilon"] - 1e-6)


@pytest.mark.parametrize("worst_case", ["corners", "box"])
def test_scp_on_non_affine_structure(coarse, worst_case):
    """foac-free-alpha (α a free parameter) has no affine form: method "auto" uses
    the Jacobian SCP; accepted steps lower the true C and keep ρ ≥ ε (in box mode
    the box ρ)."""
    if "foac-free-alpha" not in coarse.structures and "foac-free-alpha" not in __import__(
            "robust_phri").available_structures():
        pytest.skip("foac-free-alpha not registered")
    if worst_case == "box":
        d = copy.deepcopy(_paper_dict())
        d["robustness"].update(points_per_decade=50, worst_case="box")
        coarse = parse_problem(d, source="box-aydin2020")
    solver = EpsilonSolver(coarse, "foac-free-alpha", max_iter=40)
    assert solver.method == "scp" and solver.box == (worst_case == "box")
    theta0, rho0, _ = most_robust_design(solver.ev, solver.bounds, n=9, zooms=4)
    res = solver.solve_level(0.8, theta0)
    assert res.status in ("optimal", "refined", "max_iterations")
    h = np.asarray(res.cost_history)
    assert np.all(np.diff(h) <= 0.0) and h[-1] < h[0] - 1.0
    assert res.stable and res.vector_margin >= 0.8 - 1e-6


def test_internal_cost_is_the_evaluators(coarse):
    """The CCP's C (cached weights and offset) equals DesignEvaluator's bit for bit."""
    solver = EpsilonSolver(coarse, SID)
    theta = np.column_stack([np.linspace(1.0, 40.0, 7), np.linspace(0.5, 90.0, 7)])
    np.testing.assert_array_equal(solver.costs(theta), solver.ev.transparency_cost(theta))


def test_evaluator_threads_restored(coarse):
    """The front runs the numba kernels on one thread and restores the thread count."""
    import numba

    n = numba.get_num_threads()
    seen = []

    class Spy(ClarabelBackend):
        def solve(self, problem):
            seen.append(numba.get_num_threads())
            return super().solve(problem)

    epsilon_front(coarse, "ioac", levels=[0.8, 0.7], backend=Spy())
    assert seen and set(seen) == {1}
    assert numba.get_num_threads() == n


def test_predictor_and_restart_abandoning_keep_the_front(coarse):
    """Predicted anchors, deferred and abandoned restarts only save work:
    against the front without the predictor (every level warm-started from
    the last optimum) and with a restart tried at every level, C is the same
    within the CCP tolerance of test_not_worse_than_grid, or lower."""
    levels = np.linspace(0.9, 0.4, 16)
    fast = epsilon_front(coarse, SID, levels=levels).to_frame()
    slow = epsilon_front(coarse, SID, levels=levels, predict=False, restart_window=np.inf, restart_every=1).to_frame()
    assert set(fast["status"]) <= {"optimal", "refined"}
    c_f, c_s = fast["transparency_cost"].to_numpy(), slow["transparency_cost"].to_numpy()
    assert np.all(c_f <= c_s + 2e-4 * np.maximum(1.0, np.abs(c_s))), np.c_[levels, c_f, c_s]
    assert fast["iterations"].sum() <= slow["iterations"].sum()


def test_soc_constraint_option(coarse):
    """constraint="soc" (tangent cone) and the default "disc" (half-plane) reach the same C."""
    a = EpsilonSolver(coarse, SID, constraint="soc")
    b = EpsilonSolver(coarse, SID)
    assert b.constraint == "disc"
    theta0, _, _ = most_robust_design(a.ev, a.bounds)
    ra, rb = a.solve_level(0.7, theta0), b.solve_level(0.7, theta0)
    assert ra.success and rb.success
    assert ra.transparency_cost == pytest.approx(rb.transparency_cost, rel=1e-4)


@pytest.mark.parametrize("sid", ["foac-0.4", "ioac"])
def test_compiled_offending_frequencies_match_numpy(coarse, sid):
    """The compiled offending-frequency pass returns exactly the numpy path's frequencies."""
    solver = EpsilonSolver(coarse, sid)
    rng = np.random.default_rng(7)
    lo, up = solver.bounds[:, 0], solver.bounds[:, 1]
    for theta in lo + rng.random((60, 2)) * (up - lo):
        for level in (np.inf, 0.3, 0.6, 0.9, 2.0):
            fast = solver.offending_frequencies(theta, level)
            basis, solver.grid.dense_basis = solver.grid.dense_basis, None  # forces the numpy path
            try:
                ref = solver.offending_frequencies(theta, level)
            finally:
                solver.grid.dense_basis = basis
            np.testing.assert_array_equal(fast, ref)


def test_early_stop_keeps_the_front(coarse):
    """Stopping a level after one CCP step on the measured contraction rate
    changes C by less than the CCP tolerance of test_not_worse_than_grid and
    saves subproblems."""
    levels = np.linspace(0.92, 0.35, 100)
    fast = epsilon_front(coarse, SID, levels=levels).to_frame()
    full = epsilon_front(coarse, SID, levels=levels, early_stop=False).to_frame()
    c_f, c_s = fast["transparency_cost"].to_numpy(), full["transparency_cost"].to_numpy()
    np.testing.assert_allclose(c_f, c_s, rtol=0, atol=2e-4 * max(1.0, np.abs(c_s).max()))
    assert fast["iterations"].sum() < full["iterations"].sum()
    assert fast["stable"].all()


def test_unstable_descent_is_repaired(paper):
    """foac-0.7 at ε = 0.00099 from (21.16, 0.518): the CCP path crosses −1
    between constraint samples (at 1.17 Hz) and lands on an unstable design;
    the level adds the fine samples where the path first lost stability and
    returns a verified stable design with ρ ≥ ε."""
    res = solve_level(paper, "foac-0.7", 0.00099, start={"m_F": 21.16006283, "b_F": 0.51787022})
    assert res.success and res.stable, res.status
    assert res.vector_margin >= 0.00099 - 1e-6
    assert res.status == "refined"


def test_branch_switch_is_carried_to_the_levels_above(paper):
    """foac-0.7 at low ε has two branches (m_F ≈ 2.6 and m_F ≈ 22).  Descending
    on the first, the restart at ε = 0.0288 finds the second; it is carried
    back up to ε = 0.0381, where it is also lower.  The paper-resolution grid
    scan's best design with ρ ≥ 0.0381 there, (22.1, 2.0) at C = −2.1241, is
    the reference: the ε-front must not be above it (tolerance as in
    test_not_worse_than_grid)."""
    levels = [0.04738999, 0.03811013, 0.02883026]
    front = epsilon_front(paper, "foac-0.7", levels=levels).to_frame()
    grid_best = evaluate(paper, "foac-0.7", {"m_F": 22.1, "b_F": 2.0})
    assert grid_best.stable and grid_best.vector_margin >= levels[1]
    row = front.iloc[1]
    assert row["stable"] and row["vector_margin"] >= levels[1] - 1e-6
    assert row["transparency_cost"] <= grid_best.transparency_cost + 2e-4 * max(1.0, abs(grid_best.transparency_cost))
    assert row["m_F"] > 10.0, row


def test_level_does_not_slide_below_epsilon(coarse):
    """Without the predictor and with a restart at every level, the descent
    at ε = 0.3 once let each step sit the solver's tolerance below the last
    (ε sliding to 0.2999991) and ended `short` after repeating identical
    attempts; the level is now held at ε."""
    levels = np.linspace(0.92, 0.3, 100)
    front = epsilon_front(coarse, SID, levels=levels, predict=False, restart_window=np.inf, restart_every=1).to_frame()
    assert set(front["status"]) <= {"optimal", "refined"}, front["status"].value_counts()
    assert np.all(front["vector_margin"] >= front["epsilon"] - 1e-6)


def test_fast_solve_falls_back_to_refined_solve(coarse, monkeypatch):
    """Subproblems are solved without iterative refinement first; a solution
    whose residual leaves a cone by more than RESIDUAL_TOL is solved again with
    refinement.  Both give the same ξ (to the solver's accuracy), and a
    perturbed solution fails the residual check."""
    solver = EpsilonSolver(coarse, SID)
    theta0, _, _ = most_robust_design(solver.ev, solver.bounds)
    solver.init_constraint_grid(theta0)
    prob = solver.build(theta0, 0.7, solver.bounds[:, 0], solver.bounds[:, 1]).conic()
    x_fast = ClarabelBackend().solve(prob)
    assert backends.residual_ok(prob, x_fast)
    bad = x_fast.copy()
    bad[: solver.n_p] += 10.0  # far outside the box rows 0 ≤ ξ ≤ 1
    assert not backends.residual_ok(prob, bad)
    calls = []
    monkeypatch.setattr(backends, "residual_ok", lambda p, x: calls.append(1) and False)
    x_refined = ClarabelBackend().solve(prob)
    assert calls
    np.testing.assert_allclose(x_refined[: solver.n_p], x_fast[: solver.n_p], atol=1e-5)


def test_tangent_cones_solved_with_smaller_regularization(coarse, monkeypatch):
    """Box mode's subproblems (tangent margin cones) go to Clarabel with TANGENT_REGULARIZATION, fast and
    refined; the corners' disc rows with Clarabel's default (their fronts unchanged)."""
    seen, refine = [], [False]
    real_solver, real_ok = backends.clarabel.DefaultSolver, backends.residual_ok

    def spy(P, q, A, b, cones, settings):
        seen.append((settings.static_regularization_constant, settings.iterative_refinement_enable))
        return real_solver(P, q, A, b, cones, settings)

    monkeypatch.setattr(backends.clarabel, "DefaultSolver", spy)
    monkeypatch.setattr(backends, "residual_ok", lambda p, x: real_ok(p, x) and not refine[0])
    default = backends.clarabel.DefaultSettings().static_regularization_constant
    for problem, reg in ((coarse.with_worst_case("box"), backends.TANGENT_REGULARIZATION), (coarse, None)):
        solver = EpsilonSolver(problem, SID)
        theta0, _, _ = most_robust_design(solver.ev, solver.bounds, n=7, zooms=2)
        solver.init_constraint_grid(theta0)
        prob = solver.build(theta0, 0.5, solver.bounds[:, 0], solver.bounds[:, 1]).conic()
        assert prob.static_regularization == reg
        used = default if reg is None else reg
        for refine[0], calls in ((False, [(used, False)]), (True, [(used, False), (used, True)])):
            seen.clear()
            x = ClarabelBackend().solve(prob)
            assert seen == calls and real_ok(prob, x)
    # a solver that fails with the smaller regularisation: Clarabel's default has the last word
    monkeypatch.setattr(backends.clarabel, "DefaultSolver", lambda P, q, A, b, cones, settings: (
        spy(P, q, A, b, cones, settings) if settings.static_regularization_constant == default
        else type("Failed", (), {"solve": lambda self: type("Sol", (), {"status": "NumericalError"})()})()))
    seen.clear()
    box = EpsilonSolver(coarse.with_worst_case("box"), SID)
    theta0, _, _ = most_robust_design(box.ev, box.bounds, n=7, zooms=2)
    box.init_constraint_grid(theta0)
    x = ClarabelBackend().solve(box.build(theta0, 0.5, box.bounds[:, 0], box.bounds[:, 1]))
    assert seen == [(default, True)] and np.all(np.isfinite(x))


def test_low_end_levels_never_fail(paper):
    """IOAC near the stability boundary (ε down to 0.002, the grid front's low end): the descent leaves the
    stable region between constraint samples; the level returns the lowest-C verified design on its path
    (status path_best) instead of failing (was: 3 of the 100 levels of --rho-min 0.002 'unstable')."""
    levels = [0.05, 0.03, 0.02, 0.011, 0.002]
    front = epsilon_front(paper, "ioac", levels=levels).to_frame()
    assert front["status"].isin(eps_mod.OK_STATUSES).all(), front["status"].tolist()
    assert front["status"].eq("path_best").any()  # the case this guards is still exercised
    check = paper.evaluator("ioac").evaluate(front[["m_F", "b_F"]].to_numpy())
    assert check["stable"].all()
    np.testing.assert_array_equal(check["vector_margin"], front["vector_margin"])
    assert (front["vector_margin"] >= front["epsilon"] - 1e-6).all()
    # C never rises as ε falls (each level's anchor is feasible for the next)
    assert (np.diff(front["transparency_cost"]) <= 1e-9).all()


@pytest.mark.parametrize("sid", ["ioac", "foac-0.7"])
def test_front_with_a_baseline_covers_it_and_is_never_above_it(coarse, sid):
    """epsilon_front(baseline=grid front), as run/compare call it: the default levels reach the grid front's
    smallest ρ, and at every level C is at most the grid's best C with ρ ≥ ε (issue 13 item 6)."""
    gf = grid_front(scan(coarse, sid))
    front = epsilon_front(coarse, sid, n_levels=30, baseline=gf).to_frame()
    assert front["status"].isin(eps_mod.OK_STATUSES).all(), front["status"].value_counts().to_dict()
    np.testing.assert_allclose(front["epsilon"].min(), gf["vector_margin"].min(), rtol=0, atol=0)
    assert front["transparency_cost"].min() <= gf["transparency_cost"].min() + 1e-12  # the low end reached
    g_rho, g_cost = gf["vector_margin"].to_numpy(), gf["transparency_cost"].to_numpy()
    for e, c in zip(front["epsilon"], front["transparency_cost"]):
        if (g_rho >= e).any():
            assert c <= g_cost[g_rho >= e].min() + 1e-12, (e, c)
    assert "the smallest rho of the baseline front" in front.attrs["coverage"]


def test_front_result_levels_frame_and_plot(coarse):
    """epsilon_front returns an EpsilonFrontResult: LevelResults (scipy-style success/status/message), the
    table from them, and a plot of the verified levels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = epsilon_front(coarse, "ioac", levels=[0.95, 0.8, 0.7], kind="front")
    assert [r.epsilon for r in result.levels] == [0.95, 0.8, 0.7]
    first = result.levels[0]  # above the most robust design
    assert first.status == LevelStatus.UNREACHABLE and not first.success and first.label == "unreachable"
    assert all(r.success and r.status in (LevelStatus.OPTIMAL, LevelStatus.REFINED) for r in result.levels[1:])
    df = result.to_frame()
    assert list(df.columns) == [*COLUMNS, "kind"] and list(df["status"]) == [r.label for r in result.levels]
    assert df.attrs["rho_max"] == result.rho_max and "covers rho" in df.attrs["coverage"]
    fig, ax = plt.subplots()
    assert result.plot(ax) is ax and len(ax.lines[0].get_xdata()) == 2
    plt.close(fig)


def test_a_constraint_whose_check_fails_makes_the_level_short(coarse):
    """A further constraint's check decides on the verified design: failed, the level is ``short`` and says why."""
    from robust_phri.methods.epsilon import EpsilonConstraint, LinearBlock

    class Nothing(LinearBlock):
        A, b = np.zeros((0, 2)), np.zeros(0)

    class Never(EpsilonConstraint):
        name = "never"

        def block(self, anchor):
            return Nothing()

        def check(self, theta):
            return False

    res = solve_level(coarse, "ioac", 0.7, constraints=[Never()])
    assert res.status == LevelStatus.SHORT and res.message == "fails never" and not res.success
