"""Issue 13 item 3 (ε part): the ε-front enforces every stability scenario (problems/franka_contact.toml).

The contact scenario (k_eq up to 3000 N/m) is a stability scenario but not the
robustness one: ρ is taken in free motion.  On the old code every level from
ρ ≈ 0.73 down came back ``unstable``.  A few levels only (each test < ~5 s).
"""

from __future__ import annotations

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import EpsilonSolver, epsilon_front, most_robust_design

from conftest import PAPER, ROOT

CONTACT = ROOT / "problems" / "franka_contact.toml"
SID = "ioac"


@pytest.fixture(scope="module")
def contact():
    return load_problem(CONTACT)


@pytest.fixture(scope="module")
def free_only(contact):
    """The same problem with stability in free motion only (the unconstrained optimum of each level)."""
    from robust_phri import parse_problem

    raw = dict(contact.raw)
    raw["stability"] = {"scenarios": ["free"]}
    return parse_problem(raw, source="franka-free-only")


LEVELS = [0.8, 0.75, 0.7, 0.6]


@pytest.fixture(scope="module")
def front(contact):
    return epsilon_front(contact, SID, levels=LEVELS, restarts=False).to_frame()


def _stable_in(problem, scenario, theta):
    return problem.evaluator(SID, (scenario,)).evaluate(np.atleast_2d(theta))["stable"]


def test_problem_file_is_the_issue_problem(contact):
    assert contact.stability_scenarios == ("free", "contact")
    assert contact.robustness.scenario == "free" and contact.robustness.k_eq == 400.0
    assert contact.scenarios["contact"].k_eq == (500.0, 3000.0)
    assert contact.transparency.z_ref == 12.0 and contact.selection_stiffness == 500.0
    assert set(contact.structures) == {"ioac", "foac-0.5"}


def test_start_design_is_stable_in_every_scenario(contact):
    solver = EpsilonSolver(contact, SID)
    theta, rho, _ = most_robust_design(solver.ev, solver.bounds)
    assert np.isfinite(rho)
    for name in ("free", "contact"):
        assert _stable_in(contact, name, theta).all(), name


def test_levels_are_stable_in_both_scenarios(front, contact):
    # (on the old code: status "unstable" from ε = 0.7 down)
    assert set(front["status"]) <= {"optimal", "refined"}, front["status"].tolist()
    theta = front[["m_F", "b_F"]].to_numpy()
    for name in ("free", "contact"):
        assert _stable_in(contact, name, theta).all(), name
    assert np.all(front["vector_margin"] >= front["epsilon"] - 1e-6)


def test_contact_unstable_optimum_is_replaced_by_the_best_stable_design(front, contact, free_only):
    """At ε = 0.7 the free-only optimum is unstable in contact; the front returns a stable design, costing more C."""
    free = epsilon_front(free_only, SID, levels=[0.8, 0.75, 0.7], restarts=False).to_frame()
    row_free = free.iloc[-1]
    assert row_free["status"] in ("optimal", "refined")
    assert not _stable_in(contact, "contact", row_free[["m_F", "b_F"]].to_numpy(float)).any()
    row = front[front["epsilon"] == 0.7].iloc[0]
    assert row["transparency_cost"] >= row_free["transparency_cost"] - 1e-9
    # and no stable grid design beats it (the grid's contact-stable designs, ρ ≥ 0.7): a coarse grid around it
    m, b = np.meshgrid(np.linspace(0.2, 30, 60), np.linspace(0.001, 200, 60))
    theta = np.column_stack([m.ravel(), b.ravel()])
    r = contact.evaluator(SID).evaluate(theta)
    ok = r["stable"] & (r["vector_margin"] >= 0.7)
    assert row["transparency_cost"] <= r["transparency_cost"][ok].min() + 1e-6


def test_paper_problem_has_no_stability_rows():
    """The paper problem (stability S1 = the robustness scenario): no extra rows, so its fronts are unchanged."""
    solver = EpsilonSolver(load_problem(PAPER), "ioac")
    assert solver.stab_rows.shape == (0, 3)
    assert EpsilonSolver(load_problem(CONTACT), SID).stab_rows.shape == (8, 3)


def test_scp_path_enforces_contact_too(contact):
    """The SCP linearisation (any structure) carries the stability rows as well (κ in the correction steps)."""
    fr = epsilon_front(contact, "foac-0.5", levels=[0.8, 0.75, 0.7], method="scp", restarts=False).to_frame()
    assert set(fr["status"]) <= {"optimal", "refined"}
    theta = fr[["m_F", "b_F"]].to_numpy()
    for name in ("free", "contact"):
        assert contact.evaluator("foac-0.5", (name,)).evaluate(theta)["stable"].all(), name
