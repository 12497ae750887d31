"""CLI and scan/evaluate consistency on coarse grids."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

import robust_phri as rp
from robust_phri.applications.cli import main

from conftest import PAPER, coarse_problem, coarse_problem_file


def test_scan_equals_point_evaluation():
    """Every row of a coarse scan equals `evaluate` at its parameters (1e-12)."""
    pb = coarse_problem(m_step=10.0, b_step=50.0)
    table = rp.scan(pb, "foac-0.7")
    for row in table.sample(40, random_state=1).itertuples():
        e = rp.evaluate(pb, "foac-0.7", {"m_F": row.m_F, "b_F": row.b_F})
        assert e.stable == row.stable
        assert_allclose(e.transparency_cost, row.transparency_cost, rtol=1e-12)
        if row.stable:
            assert_allclose(e.vector_margin, row.vector_margin, rtol=1e-12)
        else:
            assert np.isnan(e.vector_margin) and np.isnan(row.vector_margin)


def test_evaluate_json(capsys):
    assert main(["evaluate", str(PAPER), "--structure", "foac-0.7", "--param", "m_F=6.0", "--param", "b_F=74", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) >= {"structure", "params", "stable", "vector_margin", "transparency_cost", "cutoff_hz"}
    assert d["params"] == {"m_F": 6.0, "b_F": 74.0}
    assert d["stable"] is True
    assert abs(d["vector_margin"] - 0.5678) < 5e-4 and abs(d["transparency_cost"] - 14.61) < 5e-3
    assert abs(d["cutoff_hz"] - 2.34) < 0.01


def test_evaluate_table_output(capsys):
    assert main(["evaluate", str(PAPER), "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90"]) == 0
    out = capsys.readouterr().out
    assert "vector_margin" in out and "0.552" in out


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["evaluate", str(PAPER), "--structure", "nope", "--param", "m_F=1"], "nope"),
        (["evaluate", str(PAPER), "--structure", "ioac", "--param", "m_F=abc", "--param", "b_F=1"], "m_F"),
        (["evaluate", str(PAPER), "--structure", "ioac", "--param", "m_F=nan", "--param", "b_F=1"], "m_F"),
        (["evaluate", str(PAPER), "--structure", "ioac", "--param", "m_F=1"], "b_F"),
        (["evaluate", "missing.toml", "--structure", "ioac", "--param", "m_F=1"], "missing.toml"),
        # the value a structure rejects, by option and value, with the allowed range, as plain numbers
        (["evaluate", str(PAPER), "--structure", "foac-free-alpha", "--param", "m_F=10", "--param", "b_F=50",
          "--param", "alpha=2.5"], "--param alpha=2.5: structure 'foac-free-alpha': alpha = 2.5 is outside (0, 2)"),
        (["simulate", str(PAPER), "--structure", "foac-free-alpha", "--param", "m_F=10", "--param", "b_F=50",
          "--param", "alpha=0"], "--param alpha=0: structure 'foac-free-alpha': alpha = 0 is outside (0, 2)"),
        (["front", str(PAPER), "--structure", "ioac", "--levels", "0.5,abc", "--out", "x.csv"], "--levels: not a number: 'abc'"),
        (["front", str(PAPER), "--structure", "ioac", "--levels", "nan", "--out", "x.csv"], "--levels: each level must be finite and > 0, got nan"),
        (["front", str(PAPER), "--structure", "ioac", "--levels", "0.5, -1", "--out", "x.csv"], "--levels: each level must be finite and > 0, got -1"),
        (["front", str(PAPER), "--structure", "ioac", "--levels", "0", "--out", "x.csv"], "got 0"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing is written, but never into the worktree
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err and "np.float64" not in err
    assert not list(tmp_path.iterdir())


def test_scan_writes_files(tmp_path, monkeypatch, capsys):
    pb_path = coarse_problem_file(tmp_path)
    out = tmp_path / "out"
    assert main(["scan", str(pb_path), "--structure", "ioac", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "scan ioac" in err  # the progress bar
    grid = pd.read_parquet(out / "grid.parquet")
    assert list(grid.columns)[:5] == ["m_F", "b_F", "stable", "vector_margin", "transparency_cost"]
    front = pd.read_csv(out / "front_grid.csv")
    assert rp.nondominated_mask(front["transparency_cost"], front["vector_margin"]).all()
    ws = pd.read_csv(out / "front_weighted_sum.csv")
    assert list(ws.columns) == ["w", "m_F", "b_F", "transparency_cost", "vector_margin", "cost_normalised", "margin_normalised"]
    assert len(ws) == 1001 and ws["w"].iloc[-1] == 1.0
    # the weighted-sum minimisers are grid-front points
    key = set(zip(front["m_F"], front["b_F"]))
    assert all((m, b) in key for m, b in zip(ws["m_F"], ws["b_F"]))


def test_run_writes_every_structure_and_is_deterministic(tmp_path):
    pb_path = coarse_problem_file(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    # the report has its own tests (test_report.py); here the baselines only
    assert main(["run", str(pb_path), "--out", str(a), "--quiet", "--no-report"]) == 0
    assert main(["run", str(pb_path), "--out", str(b), "--quiet", "--no-report"]) == 0
    for sid in ["ioac", "foac-0.7", "foac-0.4", "foac-0.05"]:
        for name in ["front_grid.csv", "front_weighted_sum.csv"]:
            assert (a / sid / name).read_bytes() == (b / sid / name).read_bytes()
        assert (a / sid / "grid.parquet").exists()


def test_structures_lists_builtins(capsys):
    assert main(["structures"]) == 0
    out = capsys.readouterr().out
    for name in ["ioac", "foac", "foac-free-alpha"]:
        assert name in out


def test_weighted_sum_matches_brute_force():
    """Scanning weights over the front equals scanning them over every stable grid point."""
    pb = coarse_problem(m_step=5.0, b_step=25.0)
    table = rp.scan(pb, "ioac")
    ws = rp.weighted_sum_front(table, ["m_F", "b_F"], 0.01)
    st = table[table["stable"]]
    cn = st["transparency_cost"].to_numpy() / st["transparency_cost"].max()
    rn = st["vector_margin"].to_numpy() / st["vector_margin"].max()
    for w, c in zip(ws["w"], ws["cost_normalised"]):
        j = w * cn - (1 - w) * rn
        assert_allclose(w * c - (1 - w) * ws.loc[ws["w"] == w, "margin_normalised"].iloc[0], j.min(), rtol=1e-12, atol=1e-15)


def test_front_epsilon_cli(tmp_path, capsys):
    out = tmp_path / "front.csv"
    assert main(["front", str(PAPER), "--structure", "ioac", "--method", "epsilon", "--levels", "0.6,0.553", "--out", str(out), "--quiet"]) == 0
    fr = pd.read_csv(out)
    assert list(fr.columns) == ["structure", "epsilon", "m_F", "b_F", "transparency_cost", "vector_margin", "stable", "certificate", "optimality_residual", "iterations", "solve_time_s", "status"]
    assert fr["stable"].all() and (fr["vector_margin"] >= fr["epsilon"] - 1e-6).all()
    # at the IOAC table design's robustness the continuous optimum is no worse than the published design
    assert fr.loc[fr["epsilon"] == 0.553, "transparency_cost"].iloc[0] <= 16.77 + 1e-6
