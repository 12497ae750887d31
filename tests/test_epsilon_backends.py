"""The cvxpy backend (readable constraint blocks, cp.CLARABEL) against the hand-assembled Clarabel matrices.

The same subproblems solved both ways, and the same small fronts, on every kind of structure: IOAC and
FOAC(0.4) (CCP), MSD (three parameters, CCP) and foac-free-alpha (SCP, with the second-order correction's
problems too).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robust_phri import load_problem
from robust_phri.methods.epsilon import ClarabelBackend, CvxpyBackend, EpsilonSolver, epsilon_front, most_robust_design

pytest.importorskip("cvxpy")

ROOT = Path(__file__).resolve().parents[1]

#: (problem file, structure, levels): a few levels of each structure kind
CASES = [
    ("aydin2020.toml", "ioac", [0.8, 0.65, 0.55]),
    ("aydin2020.toml", "foac-0.4", [0.7, 0.6, 0.5]),
    ("rehab_msd.toml", "msd", [0.8, 0.7, 0.6]),
    ("rehab_msd.toml", "foac-free-alpha", [0.8, 0.75]),
]

#: Both backends run Clarabel with the same gap tolerances (1e-7) on the same problem, cvxpy after its own
#: canonicalisation: their subproblem solutions agree to the interior-point accuracy, ~1e-6 in ξ ∈ [0, 1].
XI_TOL = 1e-5
#: The fronts then differ by what those differences do to the CCP/SCP iterates and their stopping rule (relative
#: change of C below tol = 1e-6 per step): measured at most 1.8e-7 in C (C ≈ 5…20) and 1.0e-7 of a parameter's
#: range in θ on these cases; asserted: C within 1e-5 · max(1, |C|), θ within 1e-4 of each parameter's range.
COST_TOL = 1e-5
THETA_TOL = 1e-4


@pytest.fixture(scope="module")
def problems():
    return {name: load_problem(ROOT / "problems" / name) for name in {c[0] for c in CASES}}


@pytest.mark.parametrize("name,sid,levels", CASES, ids=[c[1] for c in CASES])
@pytest.mark.parametrize("constraint", ["disc", "soc"])
def test_same_subproblem_solution(problems, name, sid, levels, constraint):
    """One subproblem at the most robust design, assembled once: both backends give the same ξ and cost bound."""
    solver = EpsilonSolver(problems[name], sid, constraint=constraint)
    theta0, rho0, _ = most_robust_design(solver.ev, solver.bounds, n=7, zooms=2)
    solver.init_constraint_grid(theta0)
    eps = 0.9 * rho0
    solver.set_level(eps)
    lo, up = solver.bounds[:, 0], solver.bounds[:, 1]
    if solver.method == "scp":  # the trust region of a first SCP step
        radius = solver.trust_radius * (up - lo)
        lo, up = np.maximum(lo, theta0 - radius), np.minimum(up, theta0 + radius)
    sub = solver.build(theta0, eps, lo, up)
    x_direct = ClarabelBackend().solve(sub)
    x_cvxpy = CvxpyBackend().solve(sub)
    n_p = solver.n_p
    np.testing.assert_allclose(x_cvxpy[:n_p], x_direct[:n_p], rtol=0, atol=XI_TOL)
    np.testing.assert_allclose(sub.q @ x_cvxpy, sub.q @ x_direct, rtol=1e-6)


@pytest.mark.parametrize("name,sid,levels", CASES, ids=[c[1] for c in CASES])
def test_same_front(problems, name, sid, levels):
    """A few levels solved with each backend: the same statuses, C within COST_TOL, θ within THETA_TOL."""
    p = problems[name]
    opts = dict(levels=levels, restarts=False)
    a = epsilon_front(p, sid, **opts).to_frame()
    b = epsilon_front(p, sid, backend="cvxpy", **opts).to_frame()
    assert list(a["status"]) == list(b["status"])
    assert a["status"].isin(["optimal", "refined"]).all(), a["status"].tolist()
    c = a["transparency_cost"].to_numpy()
    np.testing.assert_allclose(b["transparency_cost"], c, rtol=0, atol=COST_TOL * max(1.0, np.abs(c).max()))
    names = list(p.structure(sid).param_names)
    span = np.ptp(p.structure(sid).bounds(), axis=1)
    assert np.all(np.abs(b[names].to_numpy() - a[names].to_numpy()) <= THETA_TOL * span), np.c_[a[names], b[names]]
    assert (b["vector_margin"] >= b["epsilon"] - 1e-6).all()


def test_backend_by_name_or_object(problems):
    """``backend=`` takes a name or any object with ``solve``; anything else is refused."""
    p = problems["aydin2020.toml"]
    assert isinstance(EpsilonSolver(p, "ioac").backend, ClarabelBackend)
    assert isinstance(EpsilonSolver(p, "ioac", backend="cvxpy").backend, CvxpyBackend)
    mine = ClarabelBackend()
    assert EpsilonSolver(p, "ioac", backend=mine).backend is mine
    with pytest.raises(ValueError, match="backend must be"):
        EpsilonSolver(p, "ioac", backend="mosek")
