"""The ε-front's constraint points over plant sets (issue 18) and the BLAS-free c + B θ.

Checks: ``linear_term`` has the bits of ``theta @ B.T`` on the paper problem's
constraint grid (1-D and 2-D θ), so single-model fronts are unchanged; in a
plant set every model's rows have points only at the stride grid and at that
model's own minima of |1 + L| (so the points grow linearly with the models);
the per-point ratio is the dense ratio wherever a row has a point; a set of
one model has a point at every (row, frequency); in box mode each model's one row has the
zonotope ratio of its own plant at its own frequencies.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from robust_phri.methods.epsilon import EpsilonSolver, most_robust_design
from robust_phri.methods.epsilon.models import linear_term
from robust_phri.methods.problem import parse_problem

from conftest import PAPER, paper_dict

SID = "foac-0.4"


def _problem(delays=(), **robustness):
    """The paper problem (one structure), plus one latency model per entry of ``delays`` [s]."""
    d = paper_dict({SID: paper_dict()["structures"][SID]})
    d.pop("simulation")
    d.pop("report")
    d["robustness"].update(robustness)
    if delays:
        d["plants"] = {f"latency_{i}": {"like": "nominal", "G": {"delay": t}} for i, t in enumerate(delays)}
    return parse_problem(d, source=str(PAPER), base_dir=PAPER.parent)


@pytest.fixture(scope="module")
def single():
    solver = EpsilonSolver(_problem(), SID)
    theta0, _, _ = most_robust_design(solver.ev, solver.bounds, zooms=0)
    solver.init_constraint_grid(theta0)
    return solver, theta0


@pytest.fixture(scope="module")
def plant_set():
    solver = EpsilonSolver(_problem((0.012, 0.019)), SID)
    theta0, _, _ = most_robust_design(solver.ev, solver.bounds, zooms=0)
    solver.init_constraint_grid(theta0)
    return solver, theta0


def test_linear_term_has_the_bits_of_matmul(single):
    solver, theta0 = single
    c, B = solver.grid.con_model
    thetas = solver.bounds[:, 0] + np.random.default_rng(3).random((5, 2)) * np.ptp(solver.bounds, axis=1)
    for theta in (theta0, *thetas):
        assert_array_equal(c + linear_term(B, theta), c + theta @ B.T)
    assert_array_equal(linear_term(B, thetas), thetas @ B.T)


def test_single_model_has_every_point(single):
    solver, theta0 = single
    g = solver.grid
    assert g.n_points == g.kappa.size * g.omega_con.size
    # row-major (row, then column): the order of the dense grid's rows and columns
    assert_array_equal(g.point_row, np.repeat(np.arange(g.kappa.size), g.omega_con.size))
    assert_array_equal(g.point_col, np.tile(np.arange(g.omega_con.size), g.kappa.size))
    z = g.z_con(theta0)
    assert_array_equal(g.ratio(theta0), np.abs(z[None, :] + g.dense(g.point_g, np.nan)) / np.abs(z)[None, :])


def test_plant_set_points_per_model(plant_set):
    solver, theta0 = plant_set
    g = solver.grid
    assert g.n_models == 3
    stride = set(g.omega_dense[:: g.stride])
    own = g.offending_frequencies(theta0, np.inf)
    for m, rows in enumerate(g.model_rows):
        cols = np.unique(g.point_col[np.isin(g.point_row, rows)])
        assert set(g.omega_con[cols]) == stride | set(own[m])
        # every row of the model at every one of its frequencies
        assert np.isin(g.point_row, rows).sum() == rows.size * cols.size
    assert g.n_points < g.kappa.size * g.omega_con.size
    # growing one model's rows leaves the others' alone
    before = [np.isin(g.point_row, r).sum() for r in g.model_rows]
    w = g.omega_dense[1 : 40 : g.stride]
    assert g.add_frequencies([np.empty(0), w, np.empty(0)]) == w.size
    after = [np.isin(g.point_row, r).sum() for r in g.model_rows]
    assert after == [before[0], before[1] + g.model_rows[1].size * w.size, before[2]]
    assert g.add_frequencies([np.empty(0), w, np.empty(0)]) == 0
    with pytest.raises(ValueError, match="2 frequency arrays for 3 plant models"):
        g.add_frequencies([w, w])


def test_point_ratio_is_the_dense_ratio_where_a_row_has_a_point(plant_set):
    solver, theta0 = plant_set
    g = solver.grid
    r = g.point_ratio(theta0)
    assert_array_equal(g.ratio(theta0)[g.point_row, g.point_col], r)
    # every point's |1 + L| is that of its row at its frequency, from the model's own plant
    z = g.structure.impedance(1j * g.omega_con, theta0)
    full = np.abs(1.0 + g.g(1j * g.omega_con) / z[None, :])
    np.testing.assert_allclose(r, full[g.point_row, g.point_col], rtol=1e-12)
    assert np.isinf(g.ratio(theta0)).sum() == g.kappa.size * g.omega_con.size - g.n_points


def test_per_model_offending_frequencies_compiled_match_numpy(plant_set):
    """Each model's minima: the compiled pass (per model's rows) returns exactly the numpy path's frequencies."""
    solver, theta0 = plant_set
    g = solver.grid
    rng = np.random.default_rng(11)
    lo, up = solver.bounds[:, 0], solver.bounds[:, 1]
    for theta in (theta0, *(lo + rng.random((4, 2)) * (up - lo))):
        for level in (np.inf, 0.5, 0.9):
            fast = g.offending_frequencies(theta, level)
            basis, g.dense_basis = g.dense_basis, None  # forces the numpy path
            try:
                ref = g.offending_frequencies(theta, level)
            finally:
                g.dense_basis = basis
            assert len(fast) == len(ref) == 3
            for a, b in zip(fast, ref):
                assert_array_equal(a, b)


def test_box_mode_plant_set_points():
    """Box mode: one row per model, its points at its own frequencies, the zonotope ratio of its own plant."""
    solver = EpsilonSolver(_problem((0.019,), worst_case="box"), SID)
    theta0, _, _ = most_robust_design(solver.ev, solver.bounds, n=7, zooms=0)
    g = solver.grid
    g.init(theta0)
    assert g.box and g.n_models == 2 and g.point_g.shape == (g.g_dense.shape[0] // 2, g.n_points)
    own = g.offending_frequencies(theta0, np.inf)
    for m in range(2):
        assert set(g.omega_con[g.point_col[g.point_row == m]]) == set(g.omega_dense[:: g.stride]) | set(own[m])
    z = g.z_con(theta0)
    dense = g.box_rows(z, g.g(1j * g.omega_con))
    assert_array_equal(g.point_ratio(theta0), dense[g.point_row, g.point_col])
    anchor = g.anchor_points(z)
    assert anchor.shape == (g.n_points,) and np.all(np.isfinite(anchor))


@pytest.mark.parametrize("delays", [(), (0.019,)])
def test_box_offending_frequencies_compiled_match_numpy(delays, monkeypatch):
    """Box mode: the compiled minima search (box_offending) returns exactly the numpy path's frequencies."""
    solver = EpsilonSolver(_problem(delays, worst_case="box"), SID)
    g = solver.grid
    assert g.box and g._compiled_offending
    rng = np.random.default_rng(5)
    lo, up = solver.bounds[:, 0], solver.bounds[:, 1]
    thetas = [*(lo + rng.random((4, 2)) * (up - lo))]
    fast = [g.offending_frequencies(t, level) for t in thetas for level in (np.inf, 0.5, 0.9)]
    monkeypatch.setattr(type(g), "_compiled_offending", property(lambda self: False))
    ref = [g.offending_frequencies(t, level) for t in thetas for level in (np.inf, 0.5, 0.9)]
    for a, b in zip(fast, ref):
        assert len(a) == len(b) == 1 + len(delays)
        for x, y in zip(a, b):
            assert_array_equal(x, y)
