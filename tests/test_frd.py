"""Measured plants: the reference plant as a transfer function and as its own sampled FRD agree.

Tolerances: the FRD is interpolated linearly in ln f (ln|P| and unwrapped
phase) between 200 samples per decade, an error of about h²/8 · |d²/d(ln f)²|
with h = ln(10)/200; on the indentation P is its first-order low-frequency
asymptote, an O(ε²) error.  ρ and C agree within 1e-4, ω_c within 1e-3 Hz,
and stability exactly.  The same tolerances hold for the ε- and grid fronts
(on the coarse grid used here the grid fronts hold the same designs).

The whole workflow runs with an FRD plant: ``run`` (and its report) on the
committed example problems/aydin2020_frd.toml, with the virtual experiment
skipped and ``simulate`` refused (exit 2, naming ``plant.frd``).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pandas as pd
import pytest

from robust_phri import load_problem, parse_problem
from robust_phri.applications.cli import main
from robust_phri.methods.epsilon import epsilon_front
from robust_phri.model.frd import MeasuredPlant, plant_from_control, read_frd_csv, write_frd_csv
from robust_phri.methods.problem import ProblemError
from robust_phri.methods.scan import evaluate
from robust_phri.methods.simulation import simulate
from robust_phri.methods.studies.baseline import baseline

from conftest import PAPER, coarse_problem_file, paper_dict

CSV = PAPER.parent / "aydin2020_reference_frd.csv"
DESIGNS = [("ioac", {"m_F": 3.2, "b_F": 90.0}), ("foac-0.7", {"m_F": 6.0, "b_F": 74.0}),
           ("foac-0.4", {"m_F": 15.4, "b_F": 49.0}), ("ioac", {"m_F": 0.5, "b_F": 5.0})]


def _frd_dict(frd=str(CSV), rhp=0):
    d = paper_dict()  # its [simulation] table is accepted; simulate() refuses the FRD plant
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
    control = pytest.importorskip("control")  # the robust_phri[control] extra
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
    # dense enough that the delay's phase turns < MAX_PHASE_STEP_DEG between samples (101 points: 150.6 deg, refused)
    f = np.logspace(-2, 3, 1001)
    p = tf.plant(2j * np.pi * f)
    path = tmp_path / "mp.csv"
    lines = ["frequency_hz,magnitude,phase_deg"] + [f"{float(a)!r},{float(abs(b))!r},{float(np.degrees(np.angle(b)))!r}" for a, b in zip(f, p)]
    path.write_text("\n".join(lines) + "\n")
    np.testing.assert_allclose(read_frd_csv(path, 0)(2j * np.pi * f), p, rtol=1e-12)


def test_no_extrapolation(tmp_path, pair):
    tf, _ = pair
    path = write_frd_csv(tmp_path / "short.csv", tf.plant, np.logspace(-1, 3, 801))  # dense: phase steps < MAX_PHASE_STEP_DEG
    with pytest.raises(ProblemError, match=r"plant\.frd: does not cover the robustness grid: .*0\.01 Hz, outside the measured range \[0\.1, 1000\] Hz"):
        parse_problem(_frd_dict(str(path)), source="x", base_dir=tmp_path)
    with pytest.raises(ValueError, match="outside the measured range"):
        read_frd_csv(path, 0)(2j * np.pi * 2000.0)


def test_frd_problem_validation():
    with pytest.raises(ProblemError, match=r"plant\.rhp_poles: missing"):
        d = _frd_dict()
        del d["plant"]["rhp_poles"]
        parse_problem(d, source="x")
    with pytest.raises(ProblemError, match=r"plant\.frd: file not found \(got 'nope.csv'\)"):
        parse_problem(_frd_dict("nope.csv"), source="x")


# ------------------------------------------------------------------ the whole workflow
EXAMPLE = PAPER.parent / "aydin2020_frd.toml"


def test_example_problem_is_the_paper_problem_with_frd():
    """problems/aydin2020_frd.toml: the paper problem with [plant] replaced by the committed CSV, nothing else."""
    tf, frd = load_problem(PAPER), load_problem(EXAMPLE)
    assert isinstance(frd.plant, MeasuredPlant) and frd.plant.source == str(CSV)
    a, b = dict(tf.raw), dict(frd.raw)
    for k in ("plant", "problem"):
        a.pop(k), b.pop(k)
    assert a == b
    # at its own samples the interpolant is the data, and the data is the transfer function (to rounding)
    s = 2j * np.pi * frd.plant.f_hz
    np.testing.assert_allclose(frd.plant(s), tf.plant(s), rtol=1e-12, atol=0)


def _coarse_example(folder):
    """The example problem file with IOAC only, a coarse grid and no boundaries or published values: a fast run."""
    coarse_problem_file(folder)  # copies the problem data files (the CSV) next to it
    text = EXAMPLE.read_text().replace("step = 0.1 }", "step = 5.0 }").replace("step = 1.0 }", "step = 25.0 }")
    text = re.sub(r'\[structures\."foac-[^]]*\]\n(.+\n)+', "", text)  # the FOAC tables
    text = re.sub(r"\[report\.optimal_order\]\n([^\n]+\n)*", "", text)  # needs a FOAC
    text = "\n".join(line for line in text.splitlines() if 'structure = "foac' not in line and not line.startswith("published"))
    text = text.replace('boundary_scenarios = ["S2", "S3"]', "boundary_scenarios = []")
    path = folder / "frd.toml"
    path.write_text(text + "\n")
    return path


def test_run_report_with_frd_plant(tmp_path, capsys):
    path = _coarse_example(tmp_path)
    pb = load_problem(path)
    assert list(pb.structures) == ["ioac"] and pb.simulation is not None
    out = tmp_path / "rep"
    assert main(["run", str(path), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    text = (out / "report.md").read_text()
    head, sim = text.split("## Virtual experiment (paper Sec. IV)")
    assert sim.split("\n## ")[0].strip().startswith(
        "**Skipped** (plant.frd: plant given as frequency-response data (aydin2020_reference_frd.csv): no time-domain model)")
    assert not (out / "data" / "virtual_experiment.csv").exists()
    assert not (out / "figures" / "experiment_time_series.png").exists()
    plant = pd.read_csv(out / "data" / "problem_plant.csv")
    assert plant.to_dict("records")[0] | {"interpolation": ""} == {
        "block": "P = G H (frequency-response data)", "data": "aydin2020_reference_frd.csv", "points": 1001,
        "f_min_hz": 0.01, "f_max_hz": 1000.0, "rhp_poles": 0, "interpolation": ""}
    assert "given as frequency-response data" in head.split("### Plant")[0]
    # the frequency-domain sections are all there, computed from the data
    for section in ("## Fair comparison", "## Design selection", "## Corners vs the exact worst case"):
        assert section in head
    box = pd.read_csv(out / "data" / "box_vs_corners.csv")
    assert (box["stability_disagree"] == 0).all()
    for f in ("front_grid.csv", "front_weighted_sum.csv", "front_epsilon.csv", "grid.parquet"):
        assert (out / "ioac" / f).exists()


def test_simulate_refuses_frd_plant(tmp_path, capsys):
    path = _coarse_example(tmp_path)
    assert main(["simulate", str(path), "--structure", "ioac", "--param", "m_F=3.2", "--param", "b_F=90"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"robust-phri: error: {path}: plant.frd: plant given as frequency-response data "
                   "(aydin2020_reference_frd.csv): no time-domain model; simulate needs plant.G and plant.H as "
                   "transfer functions")
    with pytest.raises(ProblemError, match=r"plant\.frd: .*no time-domain model"):
        simulate(load_problem(path), "ioac", {"m_F": 3.2, "b_F": 90.0})
    # from Python, a MeasuredPlant without a problem-file field: the message names "plant"
    frd = dataclasses.replace(parse_problem(paper_dict(), source=str(PAPER)), plant=read_frd_csv(CSV, 0))
    with pytest.raises(ProblemError, match=r": plant: plant given as frequency-response data \(.*aydin2020_reference_frd\.csv\)"):
        simulate(frd, "ioac", {"m_F": 3.2, "b_F": 90.0})


@pytest.mark.parametrize("sid", ["ioac", "foac-0.4"])
def test_epsilon_fronts_agree(pair, sid):
    """ε-fronts at the same levels: the verified ρ within 1e-4, C within 5e-4.

    C at a level moves with the point error of ρ (≤ 1e-5 here) times the front's slope dC/dρ (≤ ~50 on these
    fronts), plus the 5e-5 offset of C itself: 5e-4.  The FRD front's designs evaluated with the transfer function
    have the FRD's ρ and C within the point tolerance 1e-4.
    """
    tf, frd = pair
    levels = [0.6, 0.55, 0.45, 0.35]
    a, b = epsilon_front(tf, sid, levels=levels).to_frame(), epsilon_front(frd, sid, levels=levels).to_frame()
    ok = {"optimal", "refined"}
    assert set(a["status"]) <= ok and set(b["status"]) <= ok and a["stable"].all() and b["stable"].all()
    np.testing.assert_allclose(b["vector_margin"], a["vector_margin"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(b["transparency_cost"], a["transparency_cost"], rtol=0, atol=5e-4)
    again = tf.evaluator(sid).evaluate(b[["m_F", "b_F"]].to_numpy())
    np.testing.assert_allclose(again["min_return_difference"], b["vector_margin"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(again["transparency_cost"], b["transparency_cost"], rtol=0, atol=1e-4)


@pytest.mark.parametrize("sid", ["ioac", "foac-0.4"])
def test_grid_fronts_agree(sid):
    """Grid and weighted-sum fronts on a coarse grid: the same designs, ρ and C within 1e-4."""
    d = paper_dict()
    d.pop("simulation")
    for st in d["structures"].values():
        st["m_F"]["step"], st["b_F"]["step"] = 2.0, 10.0
    tf = parse_problem(d, source=str(PAPER))
    d["plant"] = {"frd": str(CSV), "rhp_poles": 0}
    frd = parse_problem(d, source=str(PAPER))
    a, b = baseline(tf, sid), baseline(frd, sid)
    assert len(a.front_grid) > 20
    for fa, fb in ((a.front_grid, b.front_grid), (a.front_weighted_sum, b.front_weighted_sum)):
        np.testing.assert_array_equal(fb[["m_F", "b_F"]].to_numpy(), fa[["m_F", "b_F"]].to_numpy())
        np.testing.assert_allclose(fb["transparency_cost"], fa["transparency_cost"], rtol=0, atol=1e-4)
        np.testing.assert_allclose(fb["vector_margin"], fa["vector_margin"], rtol=0, atol=1e-4)
    np.testing.assert_array_equal(b.grid["stable"], a.grid["stable"])


@pytest.mark.parametrize("f_data,robustness,transparency", [
    ((0.01, 50.0), {"f_max_hz": 50.0}, {}),
    # all data above the figure's default 0.01–100 Hz (was: a reversed frequency range, ValueError)
    ((150.0, 2000.0), {"f_min_hz": 150.0, "f_max_hz": 2000.0}, {"f_min_hz": 200.0, "f_max_hz": 1000.0}),
], ids=["0.01-50 Hz", "150-2000 Hz"])
def test_report_keeps_to_a_narrow_measured_range(tmp_path, pair, f_data, robustness, transparency):
    """Data over a narrow range only: the report's figures stay inside it (no extrapolation), nothing fails;
    the parasitic-impedance figure spans the data within 0.01–100 Hz, or the data range when outside it."""
    from robust_phri.applications.report import write_report

    tf, _ = pair
    csv = write_frd_csv(tmp_path / "narrow.csv", tf.plant, np.logspace(*np.log10(f_data), 741))
    d = _frd_dict(str(csv))
    d["structures"] = {"ioac": d["structures"]["ioac"]}
    d["structures"]["ioac"]["m_F"]["step"], d["structures"]["ioac"]["b_F"]["step"] = 5.0, 25.0
    d["simulation"]["designs"] = d["simulation"]["designs"][:1]
    d["robustness"].update(robustness)
    d["transparency"].update(transparency)
    d["report"] = {"boundary_scenarios": [], "selection": {"r": {"rho_min": 0.3, "objective": "minimize_cost"}}}
    pb = parse_problem(d, source=str(tmp_path / "narrow.toml"), base_dir=tmp_path)
    out = write_report(pb, tmp_path / "rep", n_levels=3).parent
    bode = pd.read_csv(out / "data" / "parasitic_impedance.csv")
    np.testing.assert_allclose(bode["f_hz"].iloc[[0, -1]], f_data, rtol=1e-12)
    assert (out / "figures" / "nyquist.png").exists()
    assert "**Skipped** (plant.frd: plant given as frequency-response data" in (out / "report.md").read_text()
