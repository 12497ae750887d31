"""Plant sets (issue 18): several plant models, one controller robust for all of them.

Checks: the example problem parses to its six models; a set of one is the
single plant (same evaluator, same fingerprint); the set's metrics are the
minimum / conjunction of each model's own (random designs, negative, tiny and
huge parameters, 2- to 3-parameter structures, two stability scenarios); the
worst-model C; the robust ε-front is at or above every single-model front,
never above the robust grid front, each point verified on every model alone;
a denser family sampling changes ρ by < 1e-3; bad input gets one line.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import tomllib

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import robust_phri as rp
from robust_phri.applications.cli import main
from robust_phri.methods.metrics import DesignEvaluator, PlantSetEvaluator, model_column
from robust_phri.methods.problem import ProblemError, parse_problem
from robust_phri.methods.scan.fingerprint import fingerprint_parts
from robust_phri.model.frd import write_frd_csv

from conftest import PAPER, ROOT, paper_dict

EXAMPLE = ROOT / "problems" / "aydin2020_plants.toml"
#: Tolerance of ρ ≥ ε of a verified ε-front point (the solver's, as selection.MARGIN_TOLERANCE)
RHO_TOL = 1e-6


def _example_dict() -> dict:
    with open(EXAMPLE, "rb") as fh:
        return tomllib.load(fh)


def _parse(d: dict, tmp_path=None):
    return parse_problem(d, source=str((tmp_path or ROOT / "problems") / "t.toml"),
                         base_dir=tmp_path or ROOT / "problems")


@pytest.fixture(scope="module")
def example():
    return rp.load_problem(EXAMPLE)


def _set_problem(structures: dict, scenarios=("S1",), extra_scenarios: dict | None = None,
                 models=("slow", "soft")) -> rp.Problem:
    """The paper's plant plus a latency and a slower variant (``models``), with the given structures."""
    d = paper_dict(structures)
    d.pop("simulation")
    d.pop("report")
    d["plants"] = {
        "slow": {"like": "nominal", "G": {"delay": 0.019}},
        "soft": {"like": "nominal", "G": {"num": [586.41466], "den": [1.0, 32.323517, 586.41466]}},
    }
    d["plants"] = {k: v for k, v in d["plants"].items() if k in models}
    if extra_scenarios:
        d["scenarios"].update(extra_scenarios)
    d["stability"] = {"scenarios": list(scenarios)}
    return _parse(d)


def test_example_models_and_family(example):
    assert list(example.plant_models) == ["reference", "latency_1", "latency_2", "latency_3", "heavy_pose", "measured"]
    assert example.nominal_model == "reference"
    delays = [example.plant_models[f"latency_{i}"].G.delay for i in (1, 2, 3)]
    assert_allclose(delays, [0.0114, 0.0152, 0.0190], rtol=1e-12)
    assert "G.delay = 0.0114" in example.model_descriptions["latency_1"]
    # one settings row for the range, not one per member of the family
    rows = [r for r in example.settings if r[0].startswith("plants.latency.G.delay")]
    assert len(rows) == 1 and "3 samples" in rows[0][1]
    assert isinstance(example.evaluator("ioac"), PlantSetEvaluator)


def test_set_of_one_is_the_single_plant():
    single = rp.load_problem(PAPER)
    d = paper_dict()
    d["plant_set"] = {"samples": 5}  # a set table without further models: still one plant
    one = _parse(d)
    assert not one.is_plant_set and isinstance(one.evaluator("ioac"), DesignEvaluator)
    th = np.array([[3.2, 90.0], [15.4, 49.0], [-1.0, 20.0], [1e-3, 1e-3], [99.0, 499.0]])
    a, b = single.evaluator("foac-0.4").evaluate(th), one.evaluator("foac-0.4").evaluate(th)
    assert a.keys() == b.keys()
    for k in a:
        assert_array_equal(a[k], b[k])
    # a problem without a plant set keeps the digest of its chunks and stored results
    parts = fingerprint_parts(single, "ioac", 1000, 10)
    assert not {"plant_variants", "nominal_model", "cost_over"} & set(parts)


@pytest.mark.parametrize("structure, params", [
    ("ioac", {"type": "ioac", "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
              "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}}),
    ("foac-0.4", {"type": "foac", "alpha": 0.4, "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
                  "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}}),
    ("msd", {"type": "msd", "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
             "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0},
             "k_F": {"lower": 0.0, "upper": 500.0, "step": 50.0}}),
    ("foac-free-alpha", {"type": "foac-free-alpha", "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
                         "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0},
                         "alpha": {"lower": 0.05, "upper": 1.0, "step": 0.05}}),
])
def test_set_metrics_are_min_and_all_of_the_models(structure, params):
    contact = {"C": {"m_eq": [0.0, 5.0], "b_eq": [0.0, 41.0], "k_eq": [610.0, 1610.0]}}
    pb = _set_problem({structure: params}, scenarios=("S1", "C"), extra_scenarios=contact)
    rng = np.random.default_rng(18)
    base = np.array([{"ioac": [3.2, 90.0], "foac-0.4": [15.4, 49.0], "msd": [3.2, 90.0, 10.0],
                      "foac-free-alpha": [3.2, 90.0, 0.5]}[structure]])
    th = np.vstack([base * rng.uniform(0.3, 3.0, (30, base.shape[1])),
                    # negative, tiny and huge values (outside the ranges: evaluated all the same)
                    base * np.array([[-1.0] + [1.0] * (base.shape[1] - 1)]),
                    np.full((1, base.shape[1]), 1e-4), base * 1e3])
    if structure == "foac-free-alpha":
        th[:, 2] = np.clip(th[:, 2], 0.05, 1.0)
    ev = pb.evaluator(structure)
    got = ev.evaluate(th)
    per = {m: pb.model_problem(m).evaluator(structure).evaluate(th) for m in pb.plant_models}
    stable = np.all([r["stable"] for r in per.values()], axis=0)
    assert_array_equal(got["stable"], stable)
    for sc in ("S1", "C"):
        assert_array_equal(got[f"stable_{sc}"], np.all([r[f"stable_{sc}"] for r in per.values()], axis=0))
    mrd = np.min([r["min_return_difference"] for r in per.values()], axis=0)
    assert_allclose(got["min_return_difference"], mrd, rtol=0, atol=0)
    assert_array_equal(np.isnan(got["vector_margin"]), ~stable)
    assert_allclose(got["transparency_cost"], per["nominal"]["transparency_cost"], rtol=0, atol=0)
    for m, r in per.items():
        assert_allclose(got[model_column("vector_margin", m)], r["vector_margin"], rtol=0, atol=0, equal_nan=True)
    # proved unstable by one model: never marginal
    proved = np.any([~r["stable"] & ~r["marginal"] for r in per.values()], axis=0)
    assert not (got["marginal"] & proved).any()
    assert stable.any() and (~stable).any()  # the sample has both kinds


@pytest.mark.parametrize("structure", ["ioac", "foac-0.4"])
def test_stacked_contour_pass_gives_each_models_own_numbers(structure):
    """A scan-sized batch: one compiled contour pass over every model's corners, the models' own numbers bit for bit."""
    from robust_phri.methods.metrics.kernels import min_designs

    params = {"type": "foac", "alpha": 0.4} if structure == "foac-0.4" else {"type": "ioac"}
    params.update({"m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0}, "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}})
    contact = {"C": {"m_eq": [0.0, 5.0], "b_eq": [0.0, 41.0], "k_eq": [610.0, 1610.0]}}
    pb = _set_problem({structure: params}, scenarios=("S1", "C"), extra_scenarios=contact)
    n = min_designs() + 200
    th = np.random.default_rng(7).uniform([-5.0, -20.0], [100.0, 500.0], (n, 2))
    ev = pb.evaluator(structure)
    assert all(e.stackable(n) for e in ev.evaluators.values())
    got = ev.evaluate_models(th)
    for m in pb.plant_models:
        alone = pb.model_problem(m).evaluator(structure).evaluate(th)
        for k, v in alone.items():
            assert_array_equal(got[m][k], v, err_msg=f"{m} {k}")


def test_a_copy_has_its_own_settings(example):
    """copy.copy of a set's evaluator (as the ε-front's candidate grid makes) leaves the original's dense_factors."""
    import copy as _copy

    ev = example.evaluator("ioac")
    before = ev.dense_factors
    other = _copy.copy(ev)
    other.dense_factors = ()
    assert ev.dense_factors == before and all(e.dense_factors == before for e in ev.evaluators.values())
    assert other.dense_factors == () and all(e.dense_factors == () for e in other.evaluators.values())


def test_worst_model_cost_is_the_largest_over_the_models():
    pb = _set_problem({"foac-0.7": {"type": "foac", "alpha": 0.7, "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
                                    "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}}})
    worst = dataclasses.replace(pb, cost_over="worst")
    th = np.random.default_rng(3).uniform([0.2, 0.001], [100.0, 500.0], (40, 2))
    costs = np.array([pb.model_problem(m).evaluator("foac-0.7").transparency_cost(th) for m in pb.plant_models])
    # the models' C differ by a design-independent constant: the worst model is one model for all designs
    assert_allclose(np.ptp(costs - costs[0], axis=1), 0.0, atol=1e-9)
    assert_allclose(worst.evaluator("foac-0.7").transparency_cost(th), costs.max(axis=0), rtol=0, atol=1e-12)
    assert_allclose(pb.evaluator("foac-0.7").transparency_cost(th), costs[0], rtol=0, atol=0)


def test_robust_front_dominated_by_single_model_fronts_and_verified(example):
    levels = [0.3, 0.45, 0.6]
    sid = "ioac"
    robust = rp.epsilon_front(example, sid, levels=levels).to_frame().set_index("epsilon")
    assert robust["stable"].all()
    th = robust[["m_F", "b_F"]].to_numpy()
    for m in example.plant_models:
        single = example.model_problem(m)
        # every robust point checked on each model alone: stable with ρ ≥ ε
        r = single.evaluator(sid).evaluate(th)
        assert r["stable"].all(), m
        assert (r["vector_margin"] >= robust.index.to_numpy() - RHO_TOL).all(), m
        # the feasible set shrinks: never cheaper than a single model's front (its local optimum, to 1e-4),
        # both measured with the robust problem's C (the model's own C differs by a design-independent constant)
        one = rp.epsilon_front(single, sid, levels=levels).to_frame().set_index("epsilon")
        c_one = example.evaluator(sid).transparency_cost(one[["m_F", "b_F"]].to_numpy())
        offset = one["transparency_cost"].to_numpy() - c_one
        assert_allclose(offset, offset[0], atol=1e-9)
        assert (robust["transparency_cost"].to_numpy() >= c_one - 1e-4).all(), m
    # never above the robust grid front by more than the grid's resolution allows (coarse grid, 1e-6)
    d = _example_dict()
    d.pop("report")
    d["structures"] = {sid: {"type": "ioac", "m_F": {"lower": 0.2, "upper": 60.0, "step": 0.4},
                             "b_F": {"lower": 0.001, "upper": 300.0, "step": 4.0}}}
    coarse = _parse(d)
    table = rp.scan(coarse, sid)
    for eps, row in robust.iterrows():
        ok = table[(table["stable"]) & (table["vector_margin"] >= eps)]
        assert row["transparency_cost"] <= ok["transparency_cost"].min() + 1e-6


def test_denser_family_sampling_changes_rho_little():
    def problem(samples):
        d = paper_dict()
        d["plants"] = {"latency": {"like": "nominal", "G": {"delay": [0.0114, 0.019]}}}
        d["plant_set"] = {"samples": samples}
        return _parse(d)

    th = np.array([[3.2, 90.0], [5.8, 71.0], [15.4, 49.0], [4.0, 80.0], [8.0, 150.0], [1.5, 60.0]])
    rho3 = problem(3).evaluator("foac-0.7").evaluate(th)["vector_margin"]
    rho9 = problem(9).evaluator("foac-0.7").evaluate(th)["vector_margin"]
    assert np.isfinite(rho3).all()
    assert np.max(np.abs(rho3 - rho9)) < 1e-3
    assert (rho9 <= rho3 + 1e-12).all()  # more models: never a larger minimum


def test_box_mode_front_on_a_plant_set():
    pb = _set_problem({"ioac": {"type": "ioac", "m_F": {"lower": 0.2, "upper": 100.0, "step": 1.0},
                                "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}}},
                      models=("slow",)).with_worst_case("box")
    f = rp.epsilon_front(pb, "ioac", levels=[0.45]).to_frame()
    assert f["stable"].all() and (f["vector_margin"] >= 0.45 - RHO_TOL).all()
    th = f[["m_F", "b_F"]].to_numpy()
    for m in pb.plant_models:
        r = pb.model_problem(m).evaluator("ioac").evaluate(th)
        assert r["stable"].all() and (r["vector_margin"] >= 0.45 - RHO_TOL).all(), m


def test_evaluate_json_has_the_per_model_breakdown(capsys):
    rc = main(["evaluate", str(EXAMPLE), "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["models"]) == {"reference", "latency_1", "latency_2", "latency_3", "heavy_pose", "measured"}
    rho = {m: x["vector_margin"] for m, x in d["models"].items()}
    assert d["worst_model"] == min(rho, key=rho.get)
    assert_allclose(d["vector_margin"], min(rho.values()), rtol=0, atol=0)
    assert_allclose(d["cutoff_hz"], min(x["cutoff_hz"] for x in d["models"].values()), rtol=0, atol=0)
    assert d["stable"] == all(x["stable"] for x in d["models"].values())


def _frd_short(tmp_path):
    """A CSV of the paper plant over 0.1-100 Hz only (the grids need 0.01-1000 Hz)."""
    pb = rp.load_problem(PAPER)
    write_frd_csv(tmp_path / "short.csv", pb.plant, np.logspace(-1, 2, 200))
    return "short.csv"


@pytest.mark.parametrize("change, field", [
    (lambda d, tmp: d.update(plants={"m": {"frd": _frd_short(tmp), "rhp_poles": 0}}), "plants.m.frd"),
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "G": {"delay": [0.02, 0.01]}}}), "plants.m.G.delay"),
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "G": {"den": [1.0, [50.0, 30.0], 916.0]}}}),
     "plants.m.G.den[1]"),
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "rhp_poles": 1}}), "plants.m.rhp_poles"),
    (lambda d, tmp: d.update(plants={"m": {"like": "other"}}), "plants.m.like"),
    (lambda d, tmp: d.update(plants={"m": {"G": {"num": [1.0], "den": [1.0, 1.0]}}}), "plants.m.H"),
    (lambda d, tmp: d.update(plants={"nominal": {"like": "nominal"}}), "plants.nominal"),
    (lambda d, tmp: d.update(plants={"m": {"frd": "x.csv"}}), "plants.m.rhp_poles"),
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "G": {"delay": [0.01, 0.02], "num": [[1.0, 2.0]]}}},
                             plant_set={"samples": 33}), "plants"),
    (lambda d, tmp: d["transparency"].update(over="mean"), "transparency.over"),
    # a family whose members have different RHP pole counts: the stated count is wrong for some of them
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "rhp_poles": 0,
                                           "G": {"den": [1.0, [-5.0, 40.0], 916.2729]}}}), "plants.m.rhp_poles"),
    (lambda d, tmp: d.update(plant_set={"samples": 1}), "plant_set.samples"),
    (lambda d, tmp: d.update(plants={"m": {"like": "nominal", "G": {"delay": [float("nan"), 0.02]}}}),
     "plants.m.G.delay[0]"),
])
def test_bad_plant_sets_fail_in_one_line(tmp_path, change, field):
    d = copy.deepcopy(paper_dict())
    d.pop("report")
    change(d, tmp_path)
    with pytest.raises(ProblemError) as exc:
        _parse(d, tmp_path)
    msg = str(exc.value)
    assert "\n" not in msg and f": {field}" in msg, msg


def test_cli_refuses_a_bad_plant_set_with_exit_2(tmp_path, capsys):
    text = PAPER.read_text() + '\n[plants.m]\nlike = "nominal"\nG.delay = [0.02, 0.01]\n'
    for f in PAPER.parent.glob("aydin2020_*"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "p.toml").write_text(text)
    rc = main(["evaluate", str(tmp_path / "p.toml"), "--structure", "ioac", "--param", "m_F=3", "--param", "b_F=90"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "plants.m.G.delay" in err and "lower > upper" in err


def test_implementation_is_verified_on_every_model(example):
    params = {"m_F": 3.2, "b_F": 90.0}
    r = rp.implement(example, "ioac", params, rate_hz=1000.0, method="tustin", hold="in_plant")
    e = rp.evaluate(example, "ioac", params)
    v = r.verification
    # the ideal side is the set's own evaluation (ρ the minimum over the models)
    assert_allclose(v.ideal["vector_margin"], e.vector_margin, rtol=1e-12)
    assert v.ideal["vector_margin"] < rp.evaluate(example.model_problem("reference"), "ioac", params).vector_margin
    assert v.stable and abs(v.delta_rho) < 0.01


def test_committed_report_robust_front_is_above_every_model():
    """The committed reports/aydin2020_plants: at every level the robust ε-front is at or above each model's own."""
    path = ROOT / "reports" / "aydin2020_plants" / "data" / "plant_set_fronts.csv"
    fronts = pd.read_csv(path)
    robust = fronts[fronts["model"] == "(all models)"]
    assert len(robust) and robust["stable"].all()
    models = set(fronts["model"]) - {"(all models)"}
    assert models == {"reference", "latency_1", "latency_2", "latency_3", "heavy_pose", "measured"}
    for (sid, m), one in fronts[fronts["model"] != "(all models)"].groupby(["structure", "model"]):
        r = robust[robust["structure"] == sid].set_index("epsilon")["transparency_cost"]
        one = one.set_index("epsilon")["transparency_cost"]
        common = one.index.intersection(r.index)
        assert len(common) >= 10, (sid, m)
        # at or above, to the solvers' tolerance (each a verified local optimum; 1e-4 in C)
        assert (r[common] >= one[common] - 1e-4).all(), (sid, m, (one[common] - r[common]).max())


@pytest.mark.parametrize("structure", ["ioac", "foac-0.7", "foac-0.4"])
def test_committed_report_robust_front_never_above_the_robust_grid_front(structure):
    """reports/aydin2020_plants: at every ε-level C ≤ the robust grid front's least C with ρ ≥ ε (+ 1e-6)."""
    folder = ROOT / "reports" / "aydin2020_plants" / structure
    eps = pd.read_csv(folder / "front_epsilon.csv")
    grid = pd.read_csv(folder / "front_grid.csv")
    eps = eps[eps["stable"].astype(bool)]
    assert len(eps) >= 40
    checked = 0
    for _, r in eps.iterrows():
        ok = grid[grid["vector_margin"] >= r["epsilon"]]
        if len(ok):
            assert r["transparency_cost"] <= ok["transparency_cost"].min() + 1e-6, r["epsilon"]
            checked += 1
    assert checked >= 40
