"""The exact worst case over the impedance box (``robustness.worst_case = "box"``).

Checks the zonotope distance against brute force, that the box margin is
never above the corner margin and equals a brute-force minimum over a dense
sample of the box, that box-stable designs have every sampled member of the
stability box stable (zero exclusion), and the problem-file/CLI settings.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import pandas as pd

from robust_phri import DesignEvaluator, evaluate, parse_problem, scan
from robust_phri.applications.cli import main
from robust_phri.methods.epsilon import EpsilonSolver, epsilon_front
from robust_phri.model.impedance import ImpedanceBounds
from robust_phri.methods.metrics import box_terms, zonotope_distance, zonotope_nearest
from robust_phri.methods.fronts.pareto import min_cost_at_margin
from robust_phri.methods.problem import ProblemError

from conftest import PAPER, coarse_problem, paper_dict


def _pair():
    d = paper_dict()
    corners = parse_problem(copy.deepcopy(d), source="corners")
    d["robustness"]["worst_case"] = "box"
    return corners, parse_problem(d, source="box")


@pytest.fixture(scope="module")
def problems():
    return _pair()


def test_zonotope_distance_matches_brute_force():
    """zonotope_distance and zonotope_nearest against sampled members of the set."""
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
        t = np.stack(np.meshgrid(*[np.linspace(-1, 1, 121)] * n, indexing="ij"), axis=-1).reshape(-1, n)
        members = c + t @ g
        brute = np.abs(members).min()
        # exact ≤ any sampled member; the sample grid is 1/60 of each half-width fine
        assert d <= brute + 1e-12
        assert d >= brute - np.abs(g).sum() / 60 - 1e-12
        # the nearest point: |z*| = d, and on the set (within the sample spacing of a member)
        z = complex(zonotope_nearest(np.array(c), g.reshape(n)))
        np.testing.assert_allclose(abs(z), d, rtol=1e-12, atol=1e-15)
        if d > 0:
            assert np.abs(members - z).min() <= np.abs(g).sum() / 60 + 1e-12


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


def test_default_is_corners(problems):
    pc, _ = problems
    assert pc.robustness.worst_case == "corners"
    assert pc.evaluator("ioac").worst_case == "corners"
    assert ImpedanceBounds((0.0, 5.0), (0.0, 41.0), (600.0, 600.0)) == _pair()[1].robustness_box()


def test_report_box_comparison_on_a_coarse_front():
    """The report's corners-vs-box table: box ρ never above the corner ρ, verdicts counted."""
    from conftest import coarse_problem

    import robust_phri as rp
    from robust_phri.applications.report import box_comparison

    pb = coarse_problem(m_step=10.0, b_step=50.0)
    fronts = {sid: rp.grid_front(rp.scan(pb, sid)) for sid in ("ioac", "foac-0.4")}
    table = box_comparison(pb, {"grid": fronts})
    assert list(table["structure"]) == ["ioac", "foac-0.4"]
    assert (table["rho_diff_max"] >= 0).all()
    assert (table["designs"] == [len(fronts["ioac"]), len(fronts["foac-0.4"])]).all()
    assert table["stability_disagree"].between(0, table["designs"]).all()


# ------------------------------------------------------------------ ε-constraint in box mode
LEVELS = [0.65, 0.55, 0.45]


@pytest.fixture(scope="module")
def fronts(problems):
    pc, pb = problems
    return {sid: (epsilon_front(pc, sid, levels=LEVELS).to_frame(), epsilon_front(pb, sid, levels=LEVELS).to_frame())
            for sid in ("ioac", "foac-0.4")}


@pytest.mark.parametrize("sid", ["ioac", "foac-0.4"])
def test_box_epsilon_front_equals_corner_front_on_the_paper_problem(fronts, sid):
    """Box ρ = corner ρ on the paper problem (the nearest point at the minimising frequency is
    a corner), so both ε-fronts have the same C; tolerance 2e-4 · max(1, |C|), the CCP stopping
    noise where C is flat along ρ = ε (see test_epsilon.test_not_worse_than_grid)."""
    fc, fb = fronts[sid]
    assert set(fb["status"]) <= {"optimal", "refined"}
    c, b = fc["transparency_cost"].to_numpy(), fb["transparency_cost"].to_numpy()
    np.testing.assert_allclose(b, c, rtol=0, atol=2e-4 * max(1.0, np.abs(c).max()))


@pytest.mark.parametrize("sid", ["ioac", "foac-0.4"])
def test_box_epsilon_front_is_verified_by_the_box_evaluator(problems, fronts, sid):
    """Every box ε-front point: box-stable, box ρ ≥ ε − 1e-6, C and ρ as `evaluate` gives them
    (rtol 1e-9); C not below the corner front's (the box constraint is the stronger one) and not
    above the best box grid design with ρ ≥ ε (coarse grid, tolerance 2e-4 · max(1, |C|))."""
    pc, pb = problems
    fc, fb = fronts[sid]
    for _, row in fb.iterrows():
        e = evaluate(pb, sid, {"m_F": row["m_F"], "b_F": row["b_F"]})
        assert e.stable
        assert row["vector_margin"] >= row["epsilon"] - 1e-6
        np.testing.assert_allclose(row["transparency_cost"], e.transparency_cost, rtol=1e-9)
        np.testing.assert_allclose(row["vector_margin"], e.vector_margin, rtol=1e-9)
    c = fb["transparency_cost"].to_numpy()
    tol = 2e-4 * np.maximum(1.0, np.abs(c))
    assert np.all(c >= fc["transparency_cost"].to_numpy() - tol)
    d = paper_dict()
    d["robustness"]["worst_case"] = "box"
    for st in d["structures"].values():
        st["m_F"]["step"], st["b_F"]["step"] = 2.0, 20.0
    table = scan(parse_problem(d, source="coarse-box"), sid)
    best = min_cost_at_margin(table[table["stable"]], fb["epsilon"].to_numpy())
    assert np.all(c <= best + tol), np.c_[fb["epsilon"], c, best]


def test_box_constraint_is_an_inner_approximation_exact_at_the_anchor(problems):
    """The box row Re(conj(n0)(Z_c + g*)) ≥ ε|Z_c| linearised at θ0 (g* the point of the value
    set nearest −Z_c(θ0)): its left side equals min over the box |Z_c + g| at θ0 (rtol 1e-12) and
    is below it at every other θ (support function); where the box is strictly below the
    corners at a frequency, the constraint is the box's, not a corner's."""
    _, pb = problems
    solver = EpsilonSolver(pb, "ioac")
    theta0 = np.array([3.2, 90.0])
    solver.init_constraint_grid(theta0)
    solver.grid.add_frequencies(solver.grid.omega_dense)
    z0 = solver.grid.z_con(theta0)
    g0 = solver.grid.anchor_g(z0)[0]
    n0 = (z0 + g0) / np.abs(z0 + g0)
    exact0 = solver.ratio(theta0)[0] * np.abs(z0)
    np.testing.assert_allclose(np.real(np.conj(n0) * (z0 + g0)), exact0, rtol=1e-12)
    rng = np.random.default_rng(2)
    for theta in rng.uniform([0.2, 0.001], [100.0, 500.0], size=(40, 2)):
        z = solver.grid.z_con(theta)
        lin = np.real(np.conj(n0) * (z + g0))
        true = solver.ratio(theta)[0] * np.abs(z)
        assert np.all(lin <= true + 1e-9 * np.abs(z))
    # the corners' |1 + L| at θ0 on the same grid: the box is strictly lower somewhere
    c = pb.robustness_corners()
    s = 1j * solver.grid.omega_con
    corner = np.min(np.abs(1 + pb.plant(s) * (c[:, :1] * s + c[:, 1:2] + c[:, 2:] / s) / z0), axis=0)
    assert (corner - solver.ratio(theta0)[0]).max() > 0.05


def test_cli_front_epsilon_in_box_mode(tmp_path, capsys):
    out = tmp_path / "front.csv"
    args = ["front", str(PAPER), "--structure", "ioac", "--method", "epsilon", "--levels", "0.6,0.553",
            "--worst-case", "box", "--out", str(out), "--quiet"]
    assert main(args) == 0
    fr = pd.read_csv(out)
    assert len(fr) == 2 and fr["stable"].all() and (fr["vector_margin"] >= fr["epsilon"] - 1e-6).all()
    assert set(fr["status"]) <= {"optimal", "refined"}


def test_report_states_the_worst_case(problems):
    """The report's settings table and scenario roles name the worst case."""
    from robust_phri.applications.report import problem_tables

    pc, pb = problems
    for p, word in ((pc, "corners"), (pb, "box")):
        t = problem_tables(p)
        settings = dict(zip(t["settings"]["setting"], t["settings"]["value"]))
        assert settings["worst case"].startswith(word)
        assert t["scenarios"]["role"].iloc[0].startswith(f"rho {word} at k_eq")



def _notch_pair():
    """A problem where the box ρ is below the corner ρ: a notch-like force filter
    H = (s² + 0.3 s + 9)/(s² + 4.2 s + 9) makes arg(Z_c/P) peak below 90° near 2.5 rad/s
    without crossing it, so that min over ω of the box distance sits inside an m_eq edge
    (k_eq = 45 N/m puts the nearest m_eq there inside [0, 5] kg)."""
    d = {
        "problem": {"name": "notch"},
        "plant": {"G": {"num": [100.0], "den": [1.0, 100.0]}, "H": {"num": [1.0, 0.3, 9.0], "den": [1.0, 4.2, 9.0]}},
        "scenarios": {"S": {"m_eq": [0.0, 5.0], "b_eq": [0.0, 41.0], "k_eq": [0.0, 45.0]}},
        "robustness": {"scenario": "S", "k_eq": 45.0, "f_min_hz": 0.01, "f_max_hz": 1000.0, "points_per_decade": 50},
        "transparency": {"n_points": 21, "z_ref": 1.0},
        "structures": {"ioac": {"type": "ioac", "m_F": {"lower": 0.2, "upper": 5.0, "step": 0.2},
                                "b_F": {"lower": 0.5, "upper": 30.0, "step": 1.0}}},
    }
    pc = parse_problem(copy.deepcopy(d), source="notch")
    d["robustness"]["worst_case"] = "box"
    return pc, parse_problem(d, source="notch-box")


def test_box_epsilon_front_where_box_is_below_corners():
    """Box ρ < corner ρ (up to 0.044 on the grid): every box ε-front point is verified by the box
    evaluator (stable, ρ ≥ ε − 1e-6, C and ρ as `evaluate`, rtol 1e-9); its C is ≥ the corner
    front's (the box constraint is stronger) and ≤ the best box grid design with ρ ≥ ε (tolerance
    2e-4 · max(1, |C|), the CCP stopping noise); at the low levels the corner optimum violates the
    box constraint, and the box optimum costs more."""
    pc, pb = _notch_pair()
    gb = scan(pb, "ioac")
    gc = scan(pc, "ioac")
    s = gb["stable"].to_numpy()
    assert (gc["vector_margin"].to_numpy()[s] - gb["vector_margin"].to_numpy()[s]).max() > 0.03
    levels = [0.45, 0.31, 0.25, 0.2]
    fc = epsilon_front(pc, "ioac", levels=levels).to_frame()
    fb = epsilon_front(pb, "ioac", levels=levels).to_frame()
    assert set(fb["status"]) <= {"optimal", "refined"}
    for _, row in fb.iterrows():
        e = evaluate(pb, "ioac", {"m_F": row["m_F"], "b_F": row["b_F"]})
        assert e.stable and row["vector_margin"] >= row["epsilon"] - 1e-6
        np.testing.assert_allclose(row["transparency_cost"], e.transparency_cost, rtol=1e-9)
        np.testing.assert_allclose(row["vector_margin"], e.vector_margin, rtol=1e-9)
    c_box, c_corner = fb["transparency_cost"].to_numpy(), fc["transparency_cost"].to_numpy()
    tol = 2e-4 * np.maximum(1.0, np.abs(c_box))
    assert np.all(c_box >= c_corner - tol)
    best = min_cost_at_margin(gb[gb["stable"]], fb["epsilon"].to_numpy())
    assert np.all(c_box <= best + tol), np.c_[fb["epsilon"], c_box, best]
    # the corner optima of the lowest levels are short of ε in box mode: there the fronts differ
    low = fc["epsilon"].to_numpy() <= 0.31
    rho_box_at_corner_optima = [evaluate(pb, "ioac", {"m_F": m, "b_F": b}).vector_margin
                                for m, b in zip(fc["m_F"][low], fc["b_F"][low])]
    assert np.all(np.asarray(rho_box_at_corner_optima) < fc["epsilon"].to_numpy()[low] - 1e-3)
    assert np.all(c_box[low] > c_corner[low] + 1e-3)


def test_box_kernels_match_numpy_path_where_edges_are_nearest():
    """On the notch problem (box ρ below the corners' because an edge is nearest): the compiled
    box margin equals the numpy path's to 1e-12 and the zero-exclusion verdicts are identical."""
    pc, pb = _notch_pair()
    fast = pb.evaluator("ioac")
    slow = DesignEvaluator(fast.structure, pb.plant, pb.robustness_corners(), pb.stability_corners(),
                           pb.robustness.grid, pb.transparency, use_kernel=False, worst_case="box",
                           robustness_box=pb.robustness_box(), stability_boxes=fast.stability_boxes)
    rng = np.random.default_rng(4)
    theta = np.column_stack([rng.uniform(0.2, 5.0, 800), rng.uniform(0.5, 30.0, 800)])
    margin = fast._box_margin(theta)
    np.testing.assert_allclose(margin, slow._box_margin(theta), rtol=0, atol=1e-12)
    # not vacuous: for some designs an edge, not a corner, is nearest at the minimum
    assert (pc.evaluator("ioac").evaluate(theta)["min_return_difference"] - margin).max() > 0.01
    hit_f, ok_f = fast._box_stability(theta)
    hit_s, ok_s = slow._box_stability(theta)
    assert np.array_equal(hit_f, hit_s) and np.array_equal(ok_f, ok_s) and ok_f.any()


def test_box_free_alpha_sections_are_the_fixed_alpha_box_evaluators(problems):
    """foac-free-alpha in box mode: each α group is evaluated by a FOAC(α) section evaluator that
    shares the θ-independent box terms but uses its own basis in the compiled box kernels: the
    same numbers as the FOAC(α) box evaluator bit for bit, and the numpy path's verdicts."""
    from robust_phri.methods.studies.order import FREE_ID, _free_problem
    from robust_phri.model.structures.foac import FOAC

    _, pb = problems
    free = _free_problem(pb, "foac-0.4", (0.05, 1.0))
    rng = np.random.default_rng(3)
    mb = np.column_stack([rng.uniform(0.2, 100.0, 60), rng.uniform(0.001, 500.0, 60)])
    alphas = np.array([0.2, 0.5, 0.9])[np.arange(60) % 3]
    ev = free.evaluator(FREE_ID)
    got = ev.evaluate(np.column_stack([mb, alphas]))
    again = ev.evaluate(np.column_stack([mb, alphas])[::-1])  # cached sections, another order
    box = dict(worst_case="box", robustness_box=pb.robustness_box(), stability_boxes=ev.stability_boxes)
    args = (pb.plant, pb.robustness_corners(), pb.stability_corners(), pb.robustness.grid, pb.transparency)
    for a in (0.2, 0.5, 0.9):
        rows = alphas == a
        want = DesignEvaluator(FOAC(a), *args, **box).evaluate(mb[rows])
        for key, v in want.items():
            np.testing.assert_array_equal(got[key][rows], v, err_msg=key)
            np.testing.assert_array_equal(again[key][::-1][rows], v, err_msg=key)
        # the compiled zero exclusion's bases are the section's own (on the axis path and on a dense one)
        sub = ev._section(next(k for k in ev._sections if np.isclose(k, a)))
        for factor in (1, 16):
            basis = sub._box_path_kernel_terms(factor)[0]
            path = sub._box_path_terms(factor)[0]
            np.testing.assert_allclose(basis.phi, FOAC(a).affine_basis(path).phi, rtol=1e-14)
    slow = DesignEvaluator(free.structure(FREE_ID).structure, *args, use_kernel=False, **box).evaluate(
        np.column_stack([mb, alphas]))
    np.testing.assert_array_equal(slow["stable"], got["stable"])
    np.testing.assert_allclose(slow["vector_margin"], got["vector_margin"], rtol=0, atol=1e-6, equal_nan=True)


def test_box_front_at_small_epsilon_stays_verified_and_bounded():
    """ioac in box mode at ε = 0.01: a tracked sample can fall inside the value
    set of 1 + L (box ratio 0); the descent then keeps its last iterate instead
    of going on at ε = 0 (which took 946 subproblems and ended unstable)."""
    problem = coarse_problem(worst_case="box")
    front = epsilon_front(problem, "ioac", levels=[0.3, 0.01]).to_frame()
    assert front["stable"].all(), front
    assert np.all(front["vector_margin"] >= front["epsilon"] - 1e-6)
    assert front["iterations"].sum() < 200
