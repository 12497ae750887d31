"""Standalone ε-fronts (no grid baseline) never above the grid front: issue 13's last item.

A level whose design rides a stability boundary (gantry_frd foac-0.6: the clamped scenario's) is
also descended from designs with margin (``EpsilonFront.off_boundary``), and the default levels go
on below the start grids' estimate of the low end while the front still falls (``EpsilonFront.extend``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import epsilon_front
from robust_phri.methods.fronts.selection import MARGIN_TOLERANCE

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
# The grid front of problems/gantry_frd.toml, foac-0.6 (its own grid: m_F step 0.5, b_F step 5;
# robust_phri.scan + grid_front): the cheapest stable design with ρ ≥ ε, (m_F, b_F) → (ρ, C).
GRID_FRONT = {0.405118: ((20.0, 6.0), 0.427355, 7.396427), 0.390377: ((22.5, 1.0), 0.390974, 5.789848)}
# The design the 30-level standalone front carried from ε = 0.405 to 0.390 (C 6.386, ρ 0.4099):
# on the clamped scenario's stability boundary (min |1 + L| there 2e-5 .. 8e-3).
RIDING = (20.389152, 4.040003)


@pytest.fixture(scope="module")
def gantry():
    return load_problem(PROBLEMS / "gantry_frd.toml")


def test_gantry_grid_front_numbers(gantry):
    ev = gantry.evaluator("foac-0.6")
    theta = np.array([t for t, _, _ in GRID_FRONT.values()])
    r = ev.evaluate(theta)
    assert r["stable"].all()
    np.testing.assert_allclose(r["vector_margin"], [v for _, v, _ in GRID_FRONT.values()], atol=1e-5)
    np.testing.assert_allclose(r["transparency_cost"], [c for _, _, c in GRID_FRONT.values()], atol=1e-5)


def test_level_riding_the_contact_boundary_reaches_the_grid_front(gantry):
    # before: both levels stayed at the riding design, C 6.386 > 5.790 at ε = 0.390
    levels = list(GRID_FRONT)
    front = epsilon_front(gantry, "foac-0.6", levels=levels, start=RIDING).to_frame()
    ev = gantry.evaluator("foac-0.6")
    for (_, row), eps in zip(front.iterrows(), levels):
        c_grid = GRID_FRONT[eps][2]
        assert row["transparency_cost"] <= c_grid + 1e-3 * max(1.0, abs(c_grid)), row.to_dict()
        v = ev.evaluate(row[["m_F", "b_F"]].to_numpy(float)[None, :])
        assert v["stable"][0] and v["stable_clamped"][0] and v["stable_free"][0]
        assert v["vector_margin"][0] >= eps - MARGIN_TOLERANCE
    assert front["transparency_cost"].iloc[-1] < 5.6  # 5.541: off the boundary, on ρ = ε


def test_no_boundary_restart_keeps_the_riding_design(gantry):
    # the case above really is the one the restart mends
    row = epsilon_front(gantry, "foac-0.6", levels=[0.390377], start=RIDING, boundary_starts=0).to_frame().iloc[0]
    assert row["transparency_cost"] > GRID_FRONT[0.390377][2] + 0.5


def test_level_held_by_an_unsampled_stability_boundary_reaches_the_grid_front():
    # cobot_resonance foac-0.5 at ε = 0.655: the 30-level front carried (18.917, 95.411), ρ 0.683 slack
    # above ε, C −3.102; the grid front (its own grid, m_F step 0.8, b_F step 10): (30.4, 80), ρ 0.6555,
    # C −3.1858 (evaluated below).  Reached with a quarter of the stability rows' requirement: −3.50.
    cobot = load_problem(PROBLEMS / "cobot_resonance.toml")
    grid = cobot.evaluator("foac-0.5").evaluate(np.array([[30.4, 80.0]]))
    c_grid = float(grid["transparency_cost"][0])
    assert grid["stable"][0] and grid["vector_margin"][0] >= 0.655322 and abs(c_grid + 3.185828) < 1e-5
    row = epsilon_front(cobot, "foac-0.5", levels=[0.655322], start=(18.917324, 95.410703)).to_frame().iloc[0]
    assert row["transparency_cost"] <= c_grid + 1e-3 * max(1.0, abs(c_grid))
    assert row["stable"] and row["vector_margin"] >= 0.655322 - MARGIN_TOLERANCE


@pytest.fixture(scope="module")
def paper_front():
    return epsilon_front(load_problem(PROBLEMS / "aydin2020.toml"), "foac-0.4").to_frame()


def test_default_levels_go_on_below_the_estimated_low_end(paper_front):
    f = paper_front
    rho_max, eps = f.attrs["rho_max"], f["epsilon"].to_numpy()
    # the 100 default levels unchanged, then the same spacing below the estimate (0.0202) while C falls
    assert len(f) > 100
    step = (rho_max - eps[99]) / 99
    np.testing.assert_allclose(np.diff(eps), -step, rtol=1e-9)
    assert eps[-1] < eps[99] and eps[-1] > 0
    assert "2 levels added below it" in f.attrs["coverage"]
    assert f["stable"].all() and (f["vector_margin"] >= f["epsilon"] - MARGIN_TOLERANCE).all()
    assert (np.diff(f["transparency_cost"].to_numpy()) <= 1e-9).all()


def test_given_levels_are_not_extended():
    paper = load_problem(PROBLEMS / "aydin2020.toml")
    f = epsilon_front(paper, "foac-0.4", levels=[0.5, 0.3]).to_frame()
    assert list(f["epsilon"]) == [0.5, 0.3]
