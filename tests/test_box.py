"""The exact worst case over the impedance box (``robustness.worst_case = "box"``).

Checks the zonotope distance against brute force, that the box margin is
never above the corner margin and equals a brute-force minimum over a dense
sample of the box, that box-stable designs have every sampled member of the
stability box stable (zero exclusion), and the problem-file/CLI settings.
"""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pytest

from robust_phri import DesignEvaluator, parse_problem
from robust_phri.cli import main
from robust_phri.impedance import ImpedanceBounds
from robust_phri.metrics import box_terms, zonotope_distance
from robust_phri.problem import ProblemError

from conftest import PAPER, paper_dict


def _pair():
    d = paper_dict()
    corners = parse_problem(copy.deepcopy(d), source="corners")
    d["robustness"]["worst_case"] = "box"
    return corners, parse_problem(d, source="box")


@pytest.fixture(scope="module")
def problems():
    return _pair()


def test_zonotope_distance_matches_brute_force():
    rng = np.random.default_rng(3)
    for trial in range(150):
        n = int(rng.integers(1, 4))
        c = complex(rng.normal(0, 2), rng.normal(0, 2))
        g = rng.normal(size=n) + 1j * rng.normal(size=n)
        if n >= 2 and trial % 3 == 0:
            g[1] = g[0] * rng.normal()  # antiparallel/parallel generators (m_eq and k_eq on the axis)
        if n >= 1 and trial % 7 == 0:
            g[0] = 0.0  # a box of zero width in one parameter
        d = zonotope_distance(np.array(c), g.reshape(n))
        t = np.array(list(itertools.product(np.linspace(-1, 1, 121), repeat=n))).reshape(-1, n)
        brute = np.abs(c + t @ g).min()
        # exact ≤ any sampled member; the sample grid is 1/60 of each half-width fine
        assert d <= brute + 1e-12
        assert d >= brute - np.abs(g).sum() / 60 - 1e-12


def test_zonotope_distance_zero_inside():
    assert zonotope_distance(np.array(0.1 + 0.1j), np.array([1.0, 1j])) == 0.0
    assert zonotope_distance(np.array(3.0 + 0j), np.array([1.0, 1j])) == pytest.approx(2.0)
    assert zonotope_distance(np.array(3.0 + 3j), np.array([1.0, 1j])) == pytest.approx(2 * np.sqrt(2))


@pytest.mark.parametrize("sid", ["ioac", "foac-0.7", "foac-0.4"])
def test_box_margin_never_above_corners(problems, sid):
    pc, pb = problems
    rng = np.random.default_rng(11)
    th = np.column_stack([rng.uniform(0.2, 100, 400), rng.uniform(0.001, 500, 400)])
    rc = pc.evaluator(sid).evaluate(th)
    rb = pb.evaluator(sid).evaluate(th)
    assert np.all(rb["min_return_difference"] <= rc["min_return_difference"])
    # box stability is stricter: never stable where a corner is not
    assert not np.any(rb["stable"] & ~rc["stable"])
    s = rb["stable"]
    # the paper problem: the nearest point of the value set at the minimising
    # frequency is a corner for every stable design found (see README)
    np.testing.assert_allclose(rb["vector_margin"][s], rc["vector_margin"][s], rtol=0, atol=1e-12)


def test_box_margin_is_the_brute_force_minimum_over_the_box(problems):
    pc, pb = problems
    ev = pb.evaluator("foac-0.4")
    th = np.array([[15.4, 49.0], [40.0, 20.0], [5.0, 300.0]])
    rho = ev.evaluate(th)["vector_margin"]
    w = 2 * np.pi * np.logspace(-2, 3, 20001)
    s = 1j * w
    zc = ev.structure.impedance(s, th)
    p = pb.plant(s)
    best = np.full(th.shape[0], np.inf)
    for m in np.linspace(0, 5, 11):
        for b in np.linspace(0, 41, 11):
            f = 1 + p * (m * s + b + 600.0 / s) / zc
            best = np.minimum(best, np.abs(f).min(axis=1))
    assert np.all(rho <= best + 1e-9)
    assert np.all(rho >= best - 2e-3)


def test_box_below_corners_at_single_frequencies(problems):
    """Per frequency the box is often strictly below the corners (an edge is nearest)."""
    _, pb = problems
    ev = pb.evaluator("ioac")
    s = 1j * ev.omega
    a0, a = box_terms(pb.plant(s), s, pb.robustness_box())
    inv = 1 / ev.structure.impedance(s, np.array([[3.2, 90.0]]))[0]
    d_box = zonotope_distance(1 + a0 * inv, a * inv)
    c = pb.robustness_corners()
    d_corner = np.min(np.abs(1 + pb.plant(s) * (c[:, :1] * s + c[:, 1:2] + c[:, 2:] / s) * inv), axis=0)
    assert np.all(d_box <= d_corner + 1e-12)
    assert (d_corner - d_box).max() > 0.05
    # ... but not where the minimum over frequency is
    j = np.argmin(d_box)
    assert d_corner[j] - d_box[j] < 1e-12


def test_box_stable_designs_have_stable_members(problems):
    """Zero exclusion: a box-stable design is stable at random interior members of the stability box."""
    pc, pb = problems
    rng = np.random.default_rng(5)
    th = np.array([[3.2, 90.0], [16.7, 56.0], [60.0, 10.0], [1.0, 5.0]])
    sid = "foac-0.4"
    rb = pb.evaluator(sid).evaluate(th)
    members = np.column_stack([rng.uniform(0, 5, 24), rng.uniform(0, 41, 24), rng.uniform(0, 600, 24)])
    spec = pc.structure(sid)
    ev = DesignEvaluator(spec.structure, pc.plant, pc.robustness_corners(), members, pc.robustness.grid, pc.transparency)
    rm = ev.evaluate(th)
    assert rb["stable"].any()
    assert np.all(rm["stable"][rb["stable"]])


def test_first_order_box_agrees_with_corners():
    """A first-order plant: box and corner stability agree, the box margin is not above the corners'."""
    d = {
        "problem": {"name": "first-order"},
        "plant": {"G": {"num": [20.0], "den": [1.0, 20.0]}, "H": {"num": [1.0], "den": [1.0]}},
        "scenarios": {"S": {"m_eq": [0.0, 5.0], "b_eq": [0.0, 41.0], "k_eq": [0.0, 600.0]}},
        "robustness": {"scenario": "S", "k_eq": 600.0, "f_min_hz": 0.001, "f_max_hz": 1000.0, "points_per_decade": 100},
        "transparency": {"n_points": 21, "z_ref": 1.0},
        "structures": {"ioac": {"type": "ioac"}},
    }
    th = np.array([[1.0, 10.0], [20.0, 200.0], [5.0, 50.0]])
    rc = parse_problem(copy.deepcopy(d), source="first-order").evaluator("ioac").evaluate(th)
    d["robustness"]["worst_case"] = "box"
    rb = parse_problem(d, source="first-order-box").evaluator("ioac").evaluate(th)
    np.testing.assert_array_equal(rb["stable"], rc["stable"])
    assert not rb["marginal"].any()
    assert np.all(rb["min_return_difference"] <= rc["min_return_difference"])


def test_worst_case_setting_validated():
    d = paper_dict()
    d["robustness"]["worst_case"] = "exact"
    with pytest.raises(ProblemError, match=r"robustness\.worst_case: must be 'corners' or 'box'"):
        parse_problem(d, source="x")


def test_cli_worst_case_option(capsys):
    args = ["evaluate", str(PAPER), "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90", "--json"]
    assert main(args + ["--worst-case", "box"]) == 0
    box = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    corners = json.loads(capsys.readouterr().out)
    assert box["stable"] and box["vector_margin"] <= corners["vector_margin"] + 1e-12
    assert main(["front", str(PAPER), "--structure", "ioac", "--out", "x.csv", "--worst-case", "box"]) == 2
    assert "epsilon" in capsys.readouterr().err


def test_default_is_corners(problems):
    pc, _ = problems
    assert pc.robustness.worst_case == "corners"
    assert pc.evaluator("ioac").worst_case == "corners"
    assert ImpedanceBounds((0.0, 5.0), (0.0, 41.0), (600.0, 600.0)) == _pair()[1].robustness_box()


def test_report_box_comparison_on_a_coarse_front():
    """The report's corners-vs-box table: box ρ never above the corner ρ, verdicts counted."""
    from conftest import coarse_problem

    import robust_phri as rp
    from robust_phri.report import box_comparison

    pb = coarse_problem(m_step=10.0, b_step=50.0)
    fronts = {sid: rp.grid_front(rp.scan(pb, sid)) for sid in ("ioac", "foac-0.4")}
    table = box_comparison(pb, {"grid": fronts})
    assert list(table["structure"]) == ["ioac", "foac-0.4"]
    assert (table["rho_diff_max"] >= 0).all()
    assert (table["designs"] == [len(fronts["ioac"]), len(fronts["foac-0.4"])]).all()
    assert table["stability_disagree"].between(0, table["designs"]).all()
