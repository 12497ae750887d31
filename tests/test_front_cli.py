"""``front`` CLI and the default coverage of the ε-front (issue 13 items 5, 6, 8; issue 14)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from robust_phri import load_problem
from robust_phri.applications.cli import main
from robust_phri.methods.epsilon import epsilon_front

from conftest import PAPER


@pytest.mark.parametrize("extra,needle", [
    (["--levels", ""], "--levels: no level given"),
    (["--n-levels", "0"], "--n-levels: must be a positive integer, got 0"),
    (["--n-levels", "-2"], "--n-levels: must be a positive integer, got -2"),
    (["--rho-min", "nan"], "--rho-min: must be finite and > 0, got nan"),
    (["--rho-min", "-0.1"], "--rho-min: must be finite and > 0, got -0.1"),
    (["--method", "grid", "--levels", "0.5"], "--levels: applies to --method epsilon only"),
    (["--method", "weighted-sum", "--rho-min", "0.3"], "--rho-min: applies to --method epsilon only"),
])
def test_front_bad_options_are_exit_2_one_line(tmp_path, capsys, extra, needle):
    out = tmp_path / "f.csv"
    assert main(["front", str(PAPER), "--structure", "ioac", *extra, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not out.exists()


def test_level_above_the_largest_rho_and_front_select_tolerance(tmp_path, capsys):
    """Item 8: a level above the most robust design's ρ is named in one line with that ρ (status unreachable);
    item 5: the ε = 0.5 row (ρ within MARGIN_TOLERANCE below 0.5) passes ``select --rho-min 0.5``."""
    out = tmp_path / "f.csv"
    assert main(["front", str(PAPER), "--structure", "ioac", "--levels", "0.95,0.5", "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    line = [ln for ln in err.splitlines() if "0.95" in ln]
    assert len(line) == 1 and "unreachable" in line[0] and "largest rho of ioac, 0.907" in line[0]
    fr = pd.read_csv(out)
    assert list(fr["status"]) == ["unreachable", fr["status"].iloc[1]] and fr["status"].iloc[1] in ("optimal", "refined")
    assert fr["vector_margin"].iloc[1] >= 0.5 - 1e-6
    assert main(["select", str(out), "--rho-min", "0.5"]) == 0
    assert main(["select", str(out), "--rho-min", "0.5", "--json"]) == 0


def test_default_front_covers_the_low_end():
    """Item 6: by default the levels go down to the lowest-C stable design of the 41 x 41 candidate grid
    (IOAC of the paper: 0.044; the old default stopped at 0.364, the 15 x 15 start grid's)."""
    fr = epsilon_front(load_problem(PAPER), "ioac", n_levels=3, restarts=False).to_frame()
    assert fr["epsilon"].iloc[-1] < 0.05
    np.testing.assert_allclose(fr["epsilon"].iloc[-1], 0.0443909572, rtol=1e-6)
    assert set(fr["status"]) <= {"optimal", "refined"}
    assert "covers rho in [0.04439, 0.9075]" in fr.attrs["coverage"]
    assert "41 x 41 candidate grid" in fr.attrs["coverage"]
    np.testing.assert_allclose(fr.attrs["rho_max"], fr["epsilon"].iloc[0], rtol=0)
