"""Measured plants: the reference plant as a transfer function and as its own sampled FRD agree.

Tolerances: the FRD is interpolated linearly in ln f (ln|P| and unwrapped
phase) between 200 samples per decade, an error of about h²/8 · |d²/d(ln f)²|
with h = ln(10)/200; on the indentation P is its first-order low-frequency
asymptote, an O(ε²) error.  ρ and C agree within 1e-4, ω_c within 1e-3 Hz,
and stability exactly.
"""

from __future__ import annotations


import control
import numpy as np
import pytest

from robust_phri import parse_problem
from robust_phri.frd import MeasuredPlant, plant_from_control, read_frd_csv, write_frd_csv
from robust_phri.problem import ProblemError
from robust_phri.scan import evaluate

from conftest import PAPER, paper_dict

CSV = PAPER.parent / "aydin2020_reference_frd.csv"
DESIGNS = [("ioac", {"m_F": 3.2, "b_F": 90.0}), ("foac-0.7", {"m_F": 6.0, "b_F": 74.0}),
           ("foac-0.4", {"m_F": 15.4, "b_F": 49.0}), ("ioac", {"m_F": 0.5, "b_F": 5.0})]


def _frd_dict(frd=str(CSV), rhp=0):
    d = paper_dict()
    d.pop("simulation", None)  # the virtual experiment needs the plant's dead time
    d.pop("report", None)
    d["plant"] = {"frd": frd, "rhp_poles": rhp}
    return d


@pytest.fixture(scope="module")
def pair():
    d = paper_dict()
    d.pop("simulation", None)
    return parse_problem(d, source=str(PAPER)), parse_problem(_frd_dict(), source=str(PAPER))


def test_reference_csv_is_the_sampled_plant(pair, tmp_path):
    tf, _ = pair
    f = np.logspace(-2, 3, 1001)
    out = write_frd_csv(tmp_path / "frd.csv", tf.plant, f)
    a, b = read_frd_csv(out, 0), read_frd_csv(CSV, 0)
    np.testing.assert_array_equal(a.f_hz, b.f_hz)
    np.testing.assert_allclose(a.response, b.response, rtol=1e-14, atol=0)


@pytest.mark.parametrize("sid,params", DESIGNS)
def test_tf_and_frd_agree(pair, sid, params):
    tf, frd = pair
    a, b = evaluate(tf, sid, params), evaluate(frd, sid, params)
    assert a.stable == b.stable and a.marginal == b.marginal
    np.testing.assert_allclose(b.transparency_cost, a.transparency_cost, rtol=0, atol=1e-4)
    if a.stable:
        np.testing.assert_allclose(b.vector_margin, a.vector_margin, rtol=0, atol=1e-4)
        np.testing.assert_allclose(b.cutoff_hz, a.cutoff_hz, rtol=0, atol=1e-3)


def test_tf_and_frd_agree_on_random_designs(pair):
    tf, frd = pair
    rng = np.random.default_rng(2)
    th = np.column_stack([rng.uniform(0.2, 100, 300), rng.uniform(0.001, 500, 300)])
    a = tf.evaluator("foac-0.4").evaluate(th)
    b = frd.evaluator("foac-0.4").evaluate(th)
    np.testing.assert_array_equal(a["stable"], b["stable"])
    np.testing.assert_allclose(b["min_return_difference"], a["min_return_difference"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(b["transparency_cost"], a["transparency_cost"], rtol=0, atol=1e-4)


def test_python_control_systems(pair):
    tf, _ = pair
    g = control.tf([916.2729], [1.0, 40.404396, 916.2729]) * control.tf([207.0], [1.0, 207.0])
    s = 1j * 2 * np.pi * np.logspace(-2, 3, 50)
    for sys in (g, control.tf2ss(g)):
        p = plant_from_control(sys, delay=0.0152)
        np.testing.assert_allclose(p(s), tf.plant(s), rtol=1e-9)
    w = 2 * np.pi * np.logspace(-2, 3, 1001)
    p = plant_from_control(control.frd(g, w), delay=0.0152, rhp_poles=0)
    assert isinstance(p, MeasuredPlant)
    # the delay turns the phase by ~1 rad per sample near 1 kHz: interpolation error ~h²/8·ωT ≈ 2e-3
    np.testing.assert_allclose(p(s), tf.plant(s), rtol=3e-3)
    with pytest.raises(ValueError, match="rhp_poles"):
        plant_from_control(control.frd(g, w))


def test_magnitude_phase_columns(tmp_path, pair):
    tf, _ = pair
    f = np.logspace(-2, 3, 101)
    p = tf.plant(2j * np.pi * f)
    path = tmp_path / "mp.csv"
    lines = ["frequency_hz,magnitude,phase_deg"] + [f"{float(a)!r},{float(abs(b))!r},{float(np.degrees(np.angle(b)))!r}" for a, b in zip(f, p)]
    path.write_text("\n".join(lines) + "\n")
    np.testing.assert_allclose(read_frd_csv(path, 0)(2j * np.pi * f), p, rtol=1e-12)


def test_no_extrapolation(tmp_path, pair):
    tf, _ = pair
    path = write_frd_csv(tmp_path / "short.csv", tf.plant, np.logspace(-1, 3, 201))
    with pytest.raises(ProblemError, match=r"plant\.frd: does not cover the robustness grid: .*0\.01 Hz, outside the measured range \[0\.1, 1000\] Hz"):
        parse_problem(_frd_dict(str(path)), source="x")
    with pytest.raises(ValueError, match="outside the measured range"):
        read_frd_csv(path, 0)(2j * np.pi * 2000.0)


def test_frd_problem_validation():
    with pytest.raises(ProblemError, match=r"plant\.rhp_poles: missing"):
        d = _frd_dict()
        del d["plant"]["rhp_poles"]
        parse_problem(d, source="x")
    with pytest.raises(ProblemError, match=r"plant\.frd: .*cannot be read"):
        parse_problem(_frd_dict("nope.csv"), source="x")
