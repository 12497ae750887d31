"""The final polish of the ε-front (robust_phri.methods.epsilon.polish): the issue-16 case at ε = 0.49, never worse, certified."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import epsilon_front, solve_level

PAPER = Path(__file__).resolve().parents[1] / "problems" / "aydin2020.toml"
# warm-started SLSQP's design of issue 16: stable, ρ = 0.4900000074
SLSQP_COST = 8.490916


@pytest.fixture(scope="module")
def paper():
    return load_problem(PAPER)


@pytest.fixture(scope="module")
def fronts(paper):
    levels = np.linspace(0.9, 0.3, 61)
    return (epsilon_front(paper, "foac-0.4", levels=levels, polish=False).to_frame(),
            epsilon_front(paper, "foac-0.4", levels=levels).to_frame())


def _at(frame, eps):
    return frame.iloc[int(np.argmin(np.abs(frame["epsilon"].to_numpy() - eps)))]


def test_issue_case_at_0_49_alone_and_in_a_front(paper, fronts):
    tol = 1e-5 * SLSQP_COST
    alone = epsilon_front(paper, "foac-0.4", levels=[0.49]).to_frame().iloc[0]
    full = _at(fronts[1], 0.49)
    for row in (alone, full):
        assert row["stable"] and row["vector_margin"] >= 0.49 - 1e-6
        assert row["transparency_cost"] <= SLSQP_COST + tol
        assert row["certificate"] == "kkt" and row["optimality_residual"] < 1e-6
    assert abs(alone["transparency_cost"] - full["transparency_cost"]) <= tol


def test_polish_never_worse_and_every_level_certified(fronts):
    raw, pol = fronts
    assert (pol["transparency_cost"] <= raw["transparency_cost"] + 1e-12).all()
    ok = pol["stable"].to_numpy()
    assert set(pol.loc[ok, "certificate"]) <= {"kkt", "trust_region"}
    assert np.isfinite(pol.loc[ok, "optimality_residual"]).all()
    assert (raw["certificate"] == "").all() and raw["optimality_residual"].isna().all()


def test_solve_level_is_polished(paper):
    res = solve_level(paper, "foac-0.4", 0.49, start={"m_F": 13.906066, "b_F": 40.170810})
    assert res.transparency_cost <= SLSQP_COST + 1e-5 * SLSQP_COST and res.certificate == "kkt"
