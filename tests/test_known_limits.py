"""Known limits of the evaluator's ρ, found by an independent check (2026-12-18), kept as strict xfails.

Each test states what a correct evaluator must give; it fails today, so it is
marked ``xfail(strict=True)``: the day the limit is lifted the test passes,
pytest reports XPASS as a failure, and the marker must go.  Both cases come
from the robustness grid: ρ is the minimum of |1 + L| on the problem's
log-spaced grid, refined around each corner's smallest coarse sample only.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import robust_phri as rp
from robust_phri.methods.metrics.evaluator import DesignEvaluator

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _cobot(points_per_decade=None):
    path = PROBLEMS / "cobot_resonance.toml"
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    if points_per_decade is not None:
        data["robustness"]["points_per_decade"] = points_per_decade
    return rp.parse_problem(data, source=str(path))


def _rho_and_direct(pb):
    """ρ of the cobot design and min |1 + L| over the robustness corners on 200,000 samples of 115–135 rad/s."""
    ev = pb.evaluator("foac-0.5")
    theta = np.array([[24.07261940120532, 124.2546363653855]])
    rho = float(ev.evaluate(theta)["min_return_difference"][0])
    s = 1j * np.geomspace(115.0, 135.0, 200_000)
    zc = ev.structure.impedance(s, theta)[0]
    p = ev.plant(s)
    # the robustness box "pinch" at k_eq = 800 N/m: its four (m_eq, b_eq) corners
    direct = min(np.abs(1 + p * (m * s + b + 800.0 / s) / zc).min() for m in (0.0, 1.0) for b in (0.0, 8.0))
    return rho, float(direct)


@pytest.mark.xfail(strict=True, reason="a resonance dip between coarse samples, away from the coarse minimum, is "
                   "not refined: rho 0.73984 against 0.73200 at 123.5 rad/s (1.07 % too high)")
def test_rho_sees_a_narrow_resonance_dip():
    """cobot_resonance foac-0.5 (50 points per decade): ρ must not exceed |1 + L| at any frequency (to 1e-6)."""
    rho, direct = _rho_and_direct(_cobot())
    assert rho <= direct + 1e-6


def test_denser_robustness_grid_sees_the_resonance_dip():
    """With 100 points per decade (docs/problem-files.md: about 3/ζ) the same design's ρ is the dip's 0.73200."""
    rho, direct = _rho_and_direct(_cobot(100))
    assert rho <= direct + 1e-6
    np.testing.assert_allclose(rho, 0.73200, atol=5e-6)


@pytest.mark.xfail(strict=True, reason="the compiled refinement's parabola vertex undershoots on an FRD plant's "
                   "interpolated (kinked) response: 0.30000006 against the numpy path's 0.30014548")
def test_compiled_refinement_matches_numpy_on_frd_plant():
    """gantry_frd ioac at the corner (4 kg, 40 N s/m, 500 N/m): compiled and numpy ρ agree to 1e-6 relative."""
    pb = rp.load_problem(PROBLEMS / "gantry_frd.toml")
    ev = pb.evaluator("ioac")
    theta = np.array([[1.4679123690000024, 67.80552640530493]])
    corner = np.array([[4.0, 40.0, 500.0]])
    rho = [DesignEvaluator(ev.structure, ev.plant, corner, corner, ev.robustness_grid, ev.transparency,
                           use_kernel=k).evaluate(theta)["min_return_difference"][0] for k in (True, False)]
    np.testing.assert_allclose(rho[0], rho[1], rtol=1e-6)
