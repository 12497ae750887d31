"""Selection rules, weights, dominance intervals and the select CLI (synthetic fronts; fast)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from robust_phri import evaluate
from robust_phri.applications.cli import main
from robust_phri.methods.fronts.pareto import weighted_sum_front
from robust_phri.methods.fronts.selection import (
    add_cutoff,
    best_intervals,
    dominance_intervals,
    envelope,
    hypervolumes,
    largest_gap,
    select_design,
    verdicts,
    weight_of_design,
)

from conftest import PAPER


def line_front(slope, offset, rho=None):
    rho = np.linspace(0.0, 1.0, 21) if rho is None else np.asarray(rho)
    return pd.DataFrame({"m_F": rho, "b_F": 1 + rho, "vector_margin": rho, "transparency_cost": offset + slope * rho,
                         "stable": True})


def test_envelope_interpolates_and_is_nan_outside():
    fr = line_front(2.0, 0.0, [0.2, 0.4, 0.6])
    got = envelope(fr, [0.1, 0.2, 0.3, 0.6, 0.7])
    assert np.isnan(got[0]) and np.isnan(got[-1])
    np.testing.assert_allclose(got[1:4], [0.4, 0.6, 1.2])


def test_dominance_interval_crossing_located():
    a, b = line_front(2.0, 0.0), line_front(1.0, 0.5)  # C_a = 2ρ, C_b = 0.5 + ρ: cross at ρ = 0.5
    d = dominance_intervals(a, b, n=101, names=("a", "b"))
    assert list(d["better"]) == ["a", "b"]
    assert d["rho_from"].iloc[0] == 0.0 and d["rho_to"].iloc[-1] == 1.0
    assert abs(d["rho_to"].iloc[0] - 0.5) < 1e-12 and abs(d["rho_from"].iloc[1] - 0.5) < 1e-12
    # largest gaps: 0.5 at ρ = 0 (b worse) and 0.5 at ρ = 1 (a worse)
    np.testing.assert_allclose(d["max_gap"], [0.5, 0.5])
    g = largest_gap(a, b)
    assert abs(g["gap"] - 0.5) < 1e-12


def test_crossing_off_grid_is_interpolated():
    # C_a = 3ρ, C_b = 0.37 + 2ρ cross at ρ = 0.37, between grid points of a 12-point grid
    d = dominance_intervals(line_front(3.0, 0.0), line_front(2.0, 0.37), n=12)
    assert abs(d["rho_to"].iloc[0] - 0.37) < 1e-9


def test_best_intervals_three_fronts_and_verdicts():
    fronts = {"x": line_front(2.0, 0.0), "y": line_front(1.0, 0.5), "z": line_front(0.1, 1.13)}
    # x best on [0, 0.5], y on [0.5, 0.7], z on [0.7, 1]
    b = best_intervals(fronts, n=1001)
    assert list(b["best"]) == ["x", "y", "z"]
    np.testing.assert_allclose(b["rho_to"].iloc[:2], [0.5, 0.7], atol=1e-9)
    lines = verdicts(b, {"x": "FOAC α=0.4"})
    assert lines[0].startswith("FOAC α=0.4 is best for rho in [0.000, 0.500]")


def test_hypervolume_common_reference():
    fronts = {"a": line_front(2.0, 0.0, [0.0, 0.5, 1.0]), "b": line_front(1.0, 0.5, [0.0, 0.5, 1.0])}
    hv, ref = hypervolumes(fronts)
    assert ref == (2.0, 0.0)
    # a: points (0,0),(1,.5),(2,1) → widths 1,1,0 × heights 0,.5,1 = 0.5; b: (0.5,0),(1,.5),(1.5,1) → 0.5·0.5 + 0.5·1 = 0.75
    np.testing.assert_allclose(hv["hypervolume"], [0.5, 0.75])


def test_select_maximize_and_minimize_rules():
    fr = line_front(2.0, 0.0)
    s = select_design(fr, cost_max=1.0, objective="maximize_margin")
    assert s.ok and s.design["vector_margin"] == 0.5
    s = select_design(fr, rho_min=0.52, objective="minimize_cost")
    assert s.ok and abs(s.design["vector_margin"] - 0.55) < 1e-12
    fr["cutoff_hz"] = 3.0 - 2.0 * fr["vector_margin"]
    s = select_design(fr, rho_min=0.3, cutoff_min_hz=2.3)
    assert abs(s.design["vector_margin"] - 0.35) < 1e-12
    assert [n for _, n in s.remaining] == [21, 15, 2]


def test_select_names_the_constraint_that_emptied_the_set():
    fr = line_front(2.0, 0.0)
    s = select_design(fr, cost_max=0.5, rho_min=0.6)
    assert not s.ok and s.emptied_by == "rho >= 0.6"
    assert "rho >= 0.6" in s.message() and "left no design" in s.message()
    fr["stable"] = False
    assert select_design(fr, cost_max=0.5).emptied_by == "stable"
    with pytest.raises(ValueError, match="cutoff_hz"):
        select_design(line_front(1, 0), cutoff_min_hz=2.0)


def test_weight_of_design_exact_and_nearest():
    fr = pd.DataFrame({"m_F": np.arange(5.0), "b_F": 0.0, "stable": True,
                       "transparency_cost": [1.0, 2.0, 3.0, 5.0, 8.0], "vector_margin": [0.1, 0.5, 0.7, 0.8, 0.85]})
    ws = weighted_sum_front(fr, ["m_F", "b_F"], 0.01)
    picked = ws.iloc[40]
    w = weight_of_design(ws, picked["transparency_cost"], picked["vector_margin"])
    assert w["exact"] and w["w_min"] <= 0.40 <= w["w_max"]
    rows = ws[ws["transparency_cost"] == picked["transparency_cost"]]
    assert (w["w_min"], w["w_max"]) == (rows["w"].min(), rows["w"].max())
    w2 = weight_of_design(ws, 2.01, 0.5)
    assert not w2["exact"] and w2["distance"] > 0


def test_add_cutoff_equals_point_evaluation(paper):
    fr = pd.DataFrame({"m_F": [3.2, 5.0], "b_F": [90.0, np.nan], "transparency_cost": [1.0, 2.0], "vector_margin": [0.5, 0.6]})
    got = add_cutoff(fr, paper, "ioac", paper.selection_stiffness)
    assert abs(got["cutoff_hz"].iloc[0] - evaluate(paper, "ioac", {"m_F": 3.2, "b_F": 90.0}).cutoff_hz) < 1e-12
    assert np.isnan(got["cutoff_hz"].iloc[1])


# ---------------------------------------------------------------- select CLI
@pytest.fixture
def front_csv(tmp_path):
    p = tmp_path / "front.csv"
    fr = pd.DataFrame({"m_F": [3.0, 3.2, 4.0, 6.0], "b_F": [80.0, 90.0, 110.0, 150.0],
                       "transparency_cost": [15.0, 16.8, 19.0, 24.0], "vector_margin": [0.52, 0.552, 0.6, 0.7],
                       "stable": True})
    fr.to_csv(p, index=False)
    return p


def test_select_cli_table_and_json(front_csv, capsys):
    assert main(["select", str(front_csv), "--rho-min", "0.55", "--cost-max", "20", "--maximize", "vector_margin"]) == 0
    out = capsys.readouterr().out
    assert "0.6" in out and "19" in out
    assert main(["select", str(front_csv), "--rho-min", "0.55", "--minimize", "transparency_cost", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["selected"][0]["m_F"] == 3.2 and d["infeasible"] == []


def test_select_cli_cutoff_needs_problem_and_computes_it(front_csv, capsys):
    assert main(["select", str(front_csv), "--cutoff-min-hz", "2.3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--problem" in err
    assert main(["select", str(front_csv), "--problem", str(PAPER), "--structure", "ioac", "--rho-min", "0.55",
                 "--cutoff-min-hz", "2.29", "--stiffness", "610", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    sel = d["selected"][0]
    assert (sel["m_F"], sel["b_F"]) == (3.2, 90.0)  # ω_c(3.2, 90) = 2.297 Hz; the ρ = 0.6 design is slower
    assert abs(sel["cutoff_hz"] - 2.297) < 0.005


def test_select_cli_infeasible_names_constraint(front_csv, capsys):
    assert main(["select", str(front_csv), "--rho-min", "0.55", "--cost-max", "11"]) == 1
    err = capsys.readouterr().err
    assert "C <= 11" in err and "left no design" in err


@pytest.mark.parametrize("argv,needle", [
    (["select", "missing.csv", "--rho-min", "0.5"], "missing.csv"),
    (["select", "{csv}", "--rho-min", "nan"], "--rho-min"),
    (["select", "{csv}", "--stiffness", "-1"], "--stiffness"),
    (["select", "{csv}", "--problem", "missing.toml"], "missing.toml"),
])
def test_select_cli_bad_input(front_csv, capsys, argv, needle):
    argv = [a.replace("{csv}", str(front_csv)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_select_cli_missing_column(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    pd.DataFrame({"a": [1]}).to_csv(p, index=False)
    assert main(["select", str(p)]) == 2
    assert "transparency_cost" in capsys.readouterr().err


# ------------------------------------------------ issue 13 items 3, 4, 5, 8; issue 14
def test_margin_tolerance_a_level_row_passes_its_own_level():
    """Item 5: front's row at ε = 0.5 has ρ = 0.49999954 (within the solver's rho_tol); select at 0.5 keeps it."""
    from robust_phri.methods.epsilon import EpsilonSolver
    from robust_phri.methods.fronts.selection import MARGIN_TOLERANCE

    assert MARGIN_TOLERANCE == 1e-6
    fr = pd.DataFrame({"transparency_cost": [10.0, 9.0], "vector_margin": [0.49999954, 0.5 - 2e-6], "stable": True})
    sel = select_design(fr, rho_min=0.5)
    assert sel.ok and sel.design["vector_margin"] == 0.49999954 and len(sel.feasible) == 1
    # the ε-solver's default shortfall is the same tolerance
    import inspect

    assert inspect.signature(EpsilonSolver).parameters["rho_tol"].default == MARGIN_TOLERANCE


def test_select_json_and_text_exit_codes_agree(front_csv, capsys):
    """Item 8: nothing feasible is exit 1 with and without --json; something feasible 0 with both."""
    for extra in ([], ["--json"]):
        assert main(["select", str(front_csv), "--rho-min", "0.9", *extra]) == 1
        assert main(["select", str(front_csv), "--rho-min", "0.5", *extra]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("column,value", [("vector_margin", "abc"), ("transparency_cost", "high"),
                                          ("stable", "maybe"), ("stable_S1", "yes please")])
def test_select_cli_text_in_a_column_is_exit_2(tmp_path, capsys, column, value):
    """Issue 14: text in a numeric or boolean column: exit 2, one line naming the column and the value."""
    fr = pd.DataFrame({"m_F": [3.0, 4.0], "b_F": [80.0, 90.0], "transparency_cost": [15.0, 16.0],
                       "vector_margin": [0.5, 0.6], "stable": [True, True], "stable_S1": [True, True]})
    fr[column] = fr[column].astype(object)
    fr.loc[1, column] = value
    p = tmp_path / "f.csv"
    fr.to_csv(p, index=False)
    assert main(["select", str(p), "--rho-min", "0.5"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and column in err and value in err


def test_select_rho_min_negative_is_exit_2(front_csv, capsys):
    assert main(["select", str(front_csv), "--rho-min", "-0.1"]) == 2
    assert "--rho-min" in capsys.readouterr().err


def test_select_unstable_tdisp_loop_is_infeasible_with_the_reason(tmp_path, capsys, paper):
    """Item 4: IOAC (3.2, 90) of the paper is stable in S1, but T_disp at k_e = 3000 N/m is unstable
    (the old cut-off read 4.39 Hz off the magnitude); select names the reason."""
    p = tmp_path / "f.csv"
    pd.DataFrame({"m_F": [3.2], "b_F": [90.0], "transparency_cost": [16.8], "vector_margin": [0.552],
                  "stable": [True]}).to_csv(p, index=False)
    argv = ["select", str(p), "--problem", str(PAPER), "--structure", "ioac", "--cutoff-min-hz", "1"]
    assert main([*argv, "--stiffness", "3000"]) == 1
    err = capsys.readouterr().err
    assert "closed loop unstable at k_e = 3000 N/m" in err
    assert main([*argv, "--stiffness", "610", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["selected"][0]
    assert d["cutoff_stable"] is True and abs(d["cutoff_hz"] - 2.297) < 0.005
    fr = add_cutoff(pd.read_csv(p), paper, "ioac", 3000.0)
    assert np.isnan(fr["cutoff_hz"].iloc[0]) and not fr["cutoff_stable"].iloc[0]


def test_select_shows_each_scenario_verdict(tmp_path, capsys):
    """Item 3 (selection): with --problem, stable_<scenario> columns; a contact-unstable row is dropped, named."""
    from conftest import ROOT

    p = tmp_path / "f.csv"
    # IOAC (2.2, 34.5) on the contact problem: stable in free motion, unstable in contact; (10, 100) stable in both
    pd.DataFrame({"structure": "ioac", "m_F": [2.2, 10.0], "b_F": [34.5, 100.0], "transparency_cost": [22.2, 40.9],
                  "vector_margin": [0.6, 0.729], "stable": [True, True]}).to_csv(p, index=False)
    problem = str(ROOT / "problems" / "franka_contact.toml")
    assert main(["select", str(p), "--problem", problem, "--minimize", "transparency_cost", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["selected"][0]
    assert (d["m_F"], d["stable_free"], d["stable_contact"]) == (10.0, True, True)
    pd.read_csv(p).iloc[:1].to_csv(p, index=False)
    assert main(["select", str(p), "--problem", problem]) == 1
    assert "constraint 'stable_contact' left no design" in capsys.readouterr().err
