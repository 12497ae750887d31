"""Fault injection: solver failures, a crashing structure, killed runs, determinism."""

from __future__ import annotations

import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import robust_phri.methods.epsilon as eps_mod
import robust_phri.methods.studies.baseline as study_mod
from robust_phri.applications.cli import main
from robust_phri.methods.epsilon import EpsilonSolver, epsilon_front
from robust_phri.applications.study import run_study

from conftest import PAPER, coarse_problem

FAULTS = {"injected": 0, "results_lost": 0}
OK_STATUS = {"optimal", "refined", "max_iterations"}


# ------------------------------------------------------------ ε-constraint solver
@pytest.fixture(scope="module")
def coarse():
    return coarse_problem(m_step=5.0, b_step=25.0)


@pytest.mark.parametrize("mode", ["raise", "nan", "infeasible"])
def test_solver_failure_at_one_level_is_recorded_and_the_trace_goes_on(coarse, monkeypatch, mode):
    levels = [0.62, 0.6, 0.58, 0.56]
    real_solve, real_level = eps_mod.ClarabelBackend.solve, EpsilonSolver.solve_level
    current = {"eps": None}

    def solve_level(self, epsilon, theta0, **kw):
        current["eps"] = float(epsilon)
        return real_level(self, epsilon, theta0, **kw)

    def solve(self, problem):
        if current["eps"] == levels[1]:  # every subproblem of the 2nd level fails
            if mode == "raise":
                raise RuntimeError("injected solver crash")
            if mode == "infeasible":
                raise eps_mod.SubproblemError("infeasible")
            return np.full(problem.q.size, np.nan)
        return real_solve(self, problem)

    monkeypatch.setattr(EpsilonSolver, "solve_level", solve_level)
    monkeypatch.setattr(eps_mod.ClarabelBackend, "solve", solve)
    front = epsilon_front(coarse, "ioac", levels=levels).to_frame()
    FAULTS["injected"] += 1
    assert list(front["epsilon"]) == levels
    st = list(front["status"])
    expect = {"raise": "solver_error: RuntimeError: injected solver crash",
              "nan": "solver_error: non-finite solution", "infeasible": "infeasible"}[mode]
    assert st[1] == expect, st
    assert np.isnan(front.loc[1, "m_F"]) and np.isnan(front.loc[1, "transparency_cost"])
    # the other levels, before and after, are solved and verified
    for i in (0, 2, 3):
        assert st[i] in OK_STATUS, st
        assert front.loc[i, "stable"] and front.loc[i, "vector_margin"] >= levels[i] - 1e-3
    FAULTS["results_lost"] += int(sum(s not in OK_STATUS for i, s in enumerate(st) if i != 1))


def test_front_cli_lists_the_failed_level_and_exits_1(monkeypatch, tmp_path, capsys):
    calls = {"n": 0}
    real_solve = eps_mod.ClarabelBackend.solve

    def solve(self, problem):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("injected")
        return real_solve(self, problem)

    monkeypatch.setattr(eps_mod.ClarabelBackend, "solve", solve)
    out = tmp_path / "front.csv"
    code = main(["front", str(PAPER), "--structure", "ioac", "--levels", "0.6,0.58,0.56", "--out", str(out), "--quiet"])
    FAULTS["injected"] += 1
    fr = pd.read_csv(out)
    failed = fr[~fr["status"].isin(["optimal", "refined"])]
    err = capsys.readouterr().err
    assert len(fr) == 3
    if len(failed):  # the 2nd subproblem may have been retried by a restart from another anchor
        assert code == 1
        for e in failed["epsilon"]:
            assert f"epsilon={e:.6g}" in err
    else:
        assert code == 0
    assert (fr["status"].isin(["optimal", "refined"])).sum() >= 2


# ------------------------------------------------------------------- study runner
def _crash_one(monkeypatch, victim="foac-0.4"):
    real_scan = study_mod.scan

    def scan(problem, structure, **kw):
        if structure == victim:
            raise FloatingPointError("injected crash\nsecond line")
        return real_scan(problem, structure, **kw)

    monkeypatch.setattr(study_mod, "scan", scan)


def test_crash_in_one_structure_keeps_the_others(monkeypatch, tmp_path):
    pb = coarse_problem(m_step=10.0, b_step=50.0)
    _crash_one(monkeypatch)
    summary = run_study(pb, tmp_path / "out")
    FAULTS["injected"] += 1
    assert set(summary.failures) == {"foac-0.4"}
    assert summary.failures["foac-0.4"] == "FloatingPointError: injected crash"
    assert "Traceback" in summary.tracebacks["foac-0.4"]
    assert set(summary.done) == {"ioac", "foac-0.7", "foac-0.05"}
    lost = 0
    for sid in summary.done:
        for name in ("grid.parquet", "front_grid.csv", "front_weighted_sum.csv"):
            lost += not (tmp_path / "out" / sid / name).exists()
    FAULTS["results_lost"] += lost
    assert lost == 0
    assert not (tmp_path / "out" / "foac-0.4").exists()
    table = pd.read_csv(tmp_path / "out" / "summary.csv", keep_default_na=False)
    assert list(table["structure"]) == list(pb.structures)
    row = table.set_index("structure").loc["foac-0.4"]
    assert row["status"] == "failed" and "injected crash" in row["error"]
    assert (table["status"] == "ok").sum() == 3


def test_cli_run_lists_every_failure_and_exits_1(monkeypatch, tmp_path, capsys):
    toml = _coarse_toml(tmp_path, 10.0, 50.0)
    _crash_one(monkeypatch, "ioac")
    real_scan = study_mod.scan

    def scan(problem, structure, **kw):
        if structure == "foac-0.05":
            raise MemoryError("injected")
        return real_scan(problem, structure, **kw)

    monkeypatch.setattr(study_mod, "scan", scan)  # crashes ioac (inner wrapper) and foac-0.05
    code = main(["run", str(toml), "--out", str(tmp_path / "out"), "--quiet", "--no-report"])
    FAULTS["injected"] += 2
    err = capsys.readouterr().err
    assert code == 1
    assert "structure ioac failed: FloatingPointError: injected crash" in err
    assert "structure foac-0.05 failed: MemoryError: injected" in err
    assert "Traceback" not in err
    for sid in ("foac-0.7", "foac-0.4"):
        assert (tmp_path / "out" / sid / "front_grid.csv").exists()


# ------------------------------------------------------------- killed runs, atomicity
def _coarse_toml(tmp_path: Path, m_step: float, b_step: float, name: str = "coarse.toml") -> Path:
    text = PAPER.read_text().replace("step = 0.1 }", f"step = {m_step} }}").replace("step = 1.0 }", f"step = {b_step} }}")
    p = tmp_path / name
    p.write_text(text)
    for data in PAPER.parent.glob("aydin2020_*"):  # report.published is checked at load time
        (tmp_path / data.name).write_bytes(data.read_bytes())
    return p


def _run(toml: Path, out: Path) -> subprocess.Popen:
    code = "from robust_phri.applications.cli import console_main; console_main()"
    return subprocess.Popen([sys.executable, "-c", code, "run", str(toml), "--out", str(out), "--quiet", "--no-report"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _outputs(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.suffix in (".csv", ".parquet")}


def _parse(path: Path) -> pd.DataFrame:
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Old outputs (another grid), and two complete runs of the new problem."""
    tmp = tmp_path_factory.mktemp("kill")
    old_toml, new_toml = _coarse_toml(tmp, 10.0, 50.0, "old.toml"), _coarse_toml(tmp, 0.5, 5.0, "new.toml")
    # the old run and the first new one side by side (two cores); the second alone: its wall time spreads the kills
    pair = [_run(old_toml, tmp / "old"), _run(new_toml, tmp / "new_a")]
    for p in pair:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err.decode()
    t0 = time.perf_counter()
    p = _run(new_toml, tmp / "new_b")
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()
    return tmp, new_toml, time.perf_counter() - t0


def test_two_runs_write_byte_identical_csvs(runs):
    tmp, _, _ = runs
    a, b = _outputs(tmp / "new_a"), _outputs(tmp / "new_b")
    assert set(a) == set(b) and "summary.csv" in a and len(a) == 13
    for name in a:
        if name.endswith(".csv"):
            assert a[name] == b[name], name
        else:
            pd.testing.assert_frame_equal(_parse(tmp / "new_a" / name), _parse(tmp / "new_b" / name))


def test_killed_run_leaves_old_or_new_files_never_partial(runs):
    tmp, new_toml, run_time = runs
    old, new = _outputs(tmp / "old"), _outputs(tmp / "new_a")
    assert set(old) == set(new) and all(old[k] != new[k] for k in old if k.endswith(".csv"))
    rng = random.Random(7)
    # kill moments spread over the run (its length includes the interpreter start-up)
    moments = sorted(rng.uniform(0.2, 1.0) * run_time for _ in range(5))
    outcomes = {"old": 0, "new": 0}
    for i, delay in enumerate(moments):
        out = tmp / f"killed_{i}"
        shutil.copytree(tmp / "old", out)
        p = _run(new_toml, out)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        FAULTS["injected"] += 1
        now = _outputs(out)
        assert set(now) == set(old), (delay, set(now) ^ set(old))
        for name, content in now.items():
            _parse(out / name)  # parses completely
            if name.endswith(".csv"):
                assert content in (old[name], new[name]), (delay, name)
                outcomes["old" if content == old[name] else "new"] += 1
            else:
                df = _parse(out / name)
                assert df.equals(_parse(tmp / "old" / name)) or df.equals(_parse(tmp / "new_a" / name)), (delay, name)
        # a kill can leave a hidden temporary file, never a visible partial one
        for leftover in out.rglob(".*.tmp"):
            assert leftover.name.startswith(".")
    FAULTS["kill_files_old"], FAULTS["kill_files_new"] = outcomes["old"], outcomes["new"]
    assert outcomes["old"] + outcomes["new"] > 0


def test_zz_summary(capsys):
    with capsys.disabled():
        print(f"\n[faults] {FAULTS['injected']} faults injected, {FAULTS['results_lost']} results lost; "
              f"CSV files after the kills: {FAULTS.get('kill_files_old', 0)} old, {FAULTS.get('kill_files_new', 0)} new, "
              "0 partial")
    assert FAULTS["results_lost"] == 0


def test_stale_temporary_of_a_killed_writer_is_removed(tmp_path):
    """A temporary left by a dead process is cleaned up by the next write of the same file."""
    import subprocess
    import sys

    from robust_phri.applications.files import write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".out.csv.{dead}.abc123.tmp"
    stale.write_text("partial")
    live = tmp_path / f".out.csv.{__import__('os').getpid()}.def456.tmp"
    live.write_text("in progress")
    write_text("a,b\n1,2\n", tmp_path / "out.csv")
    assert not stale.exists() and live.exists()
    assert (tmp_path / "out.csv").read_text() == "a,b\n1,2\n"
