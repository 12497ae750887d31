"""The free-α ε-front's speed-ups (issue 16): start search, SCP hand-over to the polish, lazy polish gradients.

Each change is checked for what it must keep: the same start design where the
zooms are needed, the same polish numbers, and a front no worse where SCP
hands a level over to the polish.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import EpsilonFront, EpsilonSolver, epsilon_front, most_robust_design
from robust_phri.methods.epsilon.polish import _Functions

PAPER = Path(__file__).resolve().parents[1] / "problems" / "aydin2020.toml"


class _Counting:
    """An evaluator of ρ = 1 − |θ − 0.3|₁ (all stable), counting calls and designs."""

    def __init__(self) -> None:
        self.calls, self.designs = 0, 0

    def evaluate(self, theta):
        theta = np.atleast_2d(theta)
        self.calls += 1
        self.designs += theta.shape[0]
        rho = 1.0 - np.abs(theta - 0.3).sum(axis=1)
        return {"stable": np.ones(theta.shape[0], bool), "vector_margin": rho,
                "transparency_cost": theta.sum(axis=1)}


@pytest.fixture(scope="module")
def paper():
    return load_problem(PAPER)


def test_start_search_stops_zooming_once_enough():
    bounds = np.array([[0.0, 1.0]] * 3)
    full, short = _Counting(), _Counting()
    theta, rho, _ = most_robust_design(full, bounds, n=9)
    assert full.calls == 6 and rho > 0.99
    # the first grid's best (ρ = 1 − 3 · 0.05 here) meets 0.8: no zoom
    theta2, rho2, coarse = most_robust_design(short, bounds, n=9, enough=0.8)
    assert short.calls == 1 and rho2 == pytest.approx(0.85) and coarse["theta"].shape == (729, 3)


def test_start_enough_only_for_given_levels_of_three_or_more_parameters(paper):
    assert EpsilonFront(paper, "foac-free-alpha", [0.5, 0.7])._start_enough() == 0.7
    assert EpsilonFront(paper, "foac-free-alpha")._start_enough() == np.inf
    assert EpsilonFront(paper, "foac-0.4", [0.5, 0.7])._start_enough() == np.inf


def test_handover_follows_the_polish(paper):
    assert EpsilonFront(paper, "foac-free-alpha", [0.5]).solver.handover
    assert not EpsilonFront(paper, "foac-free-alpha", [0.5], polish=False).solver.handover
    assert not EpsilonSolver(paper, "foac-free-alpha").handover


def test_lazy_polish_functions_match_the_full_stencil():
    ev = _Counting()
    theta0, scale = np.array([0.2, 0.4, 0.1]), np.array([0.2, 0.4, 0.1])
    fn = _Functions(ev, theta0, scale, 0.5, 1e-7)
    u = np.array([0.01, -0.02, 0.03])
    c, r = fn.value(u)
    assert ev.designs == 1
    gc, gr = fn.grad(u)
    assert ev.designs == 4 and ev.calls == 2  # the neighbours only
    cold = _Functions(_Counting(), theta0, scale, 0.5, 1e-7)
    gc2, gr2 = cold.grad(u)  # point and neighbours in one batch: the same numbers
    assert cold.ev.calls == 1 and cold.ev.designs == 4
    assert np.array_equal(gc, gc2) and np.array_equal(gr, gr2) and cold.value(u) == (c, r)


def test_active_minima_counts_runs_of_low_ratios(paper):
    solver = EpsilonSolver(paper, "foac-free-alpha")
    solver.init_constraint_grid(np.array([40.0, 0.001, 0.22]))
    grid = solver.grid
    r = np.full(grid.n_points, 2.0)
    assert grid.active_minima(r, 1.0) == 0
    row0 = np.flatnonzero(grid.point_row == grid.point_row[0])
    by_freq = row0[np.argsort(grid.omega_con[grid.point_col[row0]])]
    r[by_freq[10:13]] = 0.5  # three neighbouring frequencies: one minimum
    assert grid.active_minima(r, 1.0) == 1
    r[by_freq[40]] = 0.5  # another, apart: a kink
    assert grid.active_minima(r, 1.0) == 2


def test_handed_over_levels_no_worse_and_certified(paper):
    # the free-α front's low levels, where b_F sits at its bound and SCP converged slowly
    levels = [0.42, 0.41, 0.40]
    new = EpsilonFront(paper, "foac-free-alpha", levels)
    fast = new.run().to_frame()
    old = EpsilonFront(paper, "foac-free-alpha", levels)
    old.solver.handover = False
    slow = old.run().to_frame()
    assert fast["iterations"].sum() < slow["iterations"].sum()
    for a, b in zip(fast.itertuples(), slow.itertuples()):
        assert a.stable and a.vector_margin >= a.epsilon - 1e-6
        # no worse at the robustness it keeps: C against ρ falls at dC/dρ ≈ 40 here
        assert a.transparency_cost <= b.transparency_cost + 1e-6 * max(1.0, abs(b.transparency_cost)) + 50.0 * max(
            0.0, a.vector_margin - b.vector_margin)
        assert a.certificate == "kkt" and a.optimality_residual < 1e-4
