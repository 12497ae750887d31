"""The final polish of the ε-front (robust_phri.methods.epsilon.polish): the issue-16 case at ε = 0.49, never worse, certified."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import EpsilonSolver, epsilon_front, solve_level
from robust_phri.methods.epsilon.polish import CERT_STEPS, certify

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


# foac-free-alpha at ε = 0.41: the standalone front's design before the ripple-proof kink test (b_F at its
# bound; certified "trust_region" with nothing cheaper at radii 1e-4, 1e-3), and warm SLSQP's cheaper one
FREE_ALPHA_STUCK = {"m_F": 36.27248623482876, "b_F": 0.001, "alpha": 0.24936883613862515}
FREE_ALPHA_SLSQP_COST = 2.363223  # θ = (36.280524, 0.001, 0.248657), ρ = 0.41000000


def test_ripple_of_rho_is_not_a_kink(paper):
    # ρ is a minimum over sampled frequencies: at a step of 1e-6 its one-sided slopes in α differ by 1 %
    # (the sample holding the minimum changes), at 1e-4 by 0.01 %; the KKT residual then shows the design
    # is not stationary on ρ = ε, and the polish finds SLSQP's design
    solver = EpsilonSolver(paper, "foac-free-alpha")
    theta = np.array(list(FREE_ALPHA_STUCK.values()))
    cert = certify(solver, theta, 0.41)
    assert cert.kind == "kkt" and cert.residual > 1e-3
    res = solve_level(paper, "foac-free-alpha", 0.41, start=FREE_ALPHA_STUCK)
    assert res.stable and res.vector_margin >= 0.41 - 1e-6
    assert res.transparency_cost <= FREE_ALPHA_SLSQP_COST + 1e-5 * FREE_ALPHA_SLSQP_COST
    assert res.certificate == "kkt" and res.optimality_residual < 1e-6


@pytest.mark.parametrize("sid, theta, eps", [("ioac", (7.301680, 246.226623), 0.820307),
                                             ("foac-0.7", (8.633404, 131.811155), 0.7341)])
def test_a_kink_of_rho_stays_a_kink(paper, sid, theta, eps):
    # two frequencies active at once on the paper fronts' upper part: the one-sided slopes disagree at every step
    solver = EpsilonSolver(paper, sid)
    theta = np.asarray(theta)
    r = solver.ev.evaluate(theta[None, :])
    for h in CERT_STEPS:
        scale = np.abs(theta)
        pts = theta + np.vstack([np.zeros(2), h * np.eye(2), -h * np.eye(2)]) * scale
        rho = solver.ev.evaluate(pts)["vector_margin"]
        slope_p, slope_m = (rho[1:3] - rho[0]) / h, (rho[0] - rho[3:]) / h
        assert np.max(np.abs(slope_p - slope_m) / (np.abs(slope_p) + np.abs(slope_m))) > 1e-2
    assert certify(solver, theta, float(r["vector_margin"][0])).kind == "trust_region"
