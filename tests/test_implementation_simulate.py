"""The implemented controller in the virtual experiment (issue 17): simulate(..., implementation=...) and
robust-phri simulate --implementation controller.json."""

import dataclasses
import json

import numpy as np
import pytest

from robust_phri.applications.cli import main
from robust_phri.applications.codegen import write_implementation
from robust_phri.methods.implementation import implement
from robust_phri.methods.problem import ProblemError
from robust_phri.methods.problem.parse import load_problem
from robust_phri.methods.simulation import corner_response, simulate
from robust_phri.methods.simulation.discrete import discretise

PAPER = "problems/aydin2020.toml"
IOAC = {"m_F": 3.2, "b_F": 90.0}
FOAC07 = {"m_F": 5.8, "b_F": 71.0}


@pytest.fixture(scope="module")
def problem():
    return load_problem(PAPER)


@pytest.mark.parametrize("method,order", [("oustaloup_refined", 4), ("grunwald", 1250), ("cfe", 5)])
def test_simulated_filter_matches_its_frequency_response(problem, method, order):
    """A sine force through the open loop (corner 0, 0, 0: F_int = force) of the simulation's time loop.

    v_ref at the control instants kT must be |Y_d H_d| sin(ω kT + ∠(Y_d H_d)), with Y_d(e^{jωT}) the
    filter's computed response and H_d(e^{jω dt}) that of the force filter H as the loop discretises it
    (zero-order hold on dt): within 2e-4 of the amplitude over the last 5 s of 20 s at 0.5 to 40 Hz
    (what is left is the start-up transient of the filter's slowest pole; band from 0.01 Hz).
    """
    r = implement(problem, "foac-0.7", FOAC07, method=method, order=order, band_hz=(0.01, 50.0))
    dt = 0.0004
    *_, phi_h, gam_h, c_h, d_h = discretise(problem, dt)
    t = np.arange(int(20.0 / dt)) * dt
    stride = int(round(r.filter.sample_time / dt))
    tail = np.arange(0, t.size, stride)[-int(5.0 / r.filter.sample_time):]
    for f_hz in (0.5, 10.0, 40.0):
        w = 2 * np.pi * f_hz
        run = corner_response(problem, r, np.sin(w * t), dt)
        z = np.exp(1j * w * dt)
        h_d = c_h @ np.linalg.solve(z * np.eye(c_h.size) - phi_h, gam_h) + d_h
        h = r.filter.response(np.array([1j * w]))[0] * h_d
        ref = np.abs(h) * np.sin(w * t[tail] + np.angle(h))
        assert np.max(np.abs(run.v_ref[tail] - ref)) < 2e-4 * np.abs(h), (method, f_hz)


def test_implementation_at_the_problems_rate_keeps_the_trial(problem):
    # Tustin at 125 Hz, hold in the plant's dead time: the trial's metrics within 1 % of the continuous design's
    ideal = simulate(problem, "ioac", IOAC)
    res = simulate(problem, None, None, implementation=implement(problem, "ioac", IOAC, method="tustin"))
    assert not res.diverged and res.implementation["rate_hz"] == 125.0 and res.implementation["hold"] == "in_plant"
    for k in ("F_int_ramp_mean", "F_h_ramp_mean", "E_int_total", "W_h"):
        assert res.metrics[k] == pytest.approx(ideal.metrics[k], rel=0.01), k
    r = implement(problem, "ioac", IOAC, method="tustin")
    with pytest.raises(ProblemError, match="structure 'foac-0.4' is not the implementation's"):
        simulate(problem, "foac-0.4", None, implementation=r)
    with pytest.raises(ProblemError, match="implementation: made for problem 'other'"):
        simulate(problem, None, None, implementation=dataclasses.replace(r, problem_name="other"))


def test_destabilising_implementation_unstable_and_trial_diverges(problem, tmp_path, capsys):
    # IOAC 3.2/90 by its zero-order-hold equivalent with the hold added: at 10 Hz implement finds the loop stable
    # (S1) and the trial runs to the end; at 6.25 Hz (T = 160 ms) implement reports it unstable and the trial
    # diverges, in Python and through controller.json and the CLI (exit status 1); so does 12.5 Hz with
    # 3 periods of computation delay
    ok = implement(problem, "ioac", IOAC, method="zoh", rate_hz=10.0, hold="zoh")
    slow = implement(problem, "ioac", IOAC, method="zoh", rate_hz=6.25, hold="zoh")
    late = implement(problem, "ioac", IOAC, method="tustin", rate_hz=12.5, hold="zoh", delay_samples=3)
    assert ok.verification.stable and not simulate(problem, None, None, implementation=ok).diverged
    for bad in (slow, late):
        assert not bad.verification.stable and not bad.within
        assert simulate(problem, None, None, implementation=bad).diverged
    write_implementation(slow, tmp_path)
    capsys.readouterr()
    assert main(["simulate", PAPER, "--implementation", str(tmp_path / "controller.json"), "--json"]) == 1
    out = capsys.readouterr()
    assert "diverged" in out.err and json.loads(out.out)["implementation"]["rate_hz"] == 6.25


@pytest.fixture(scope="module")
def controller_json(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp("impl")
    write_implementation(implement(problem, "ioac", IOAC, method="tustin"), out)
    return json.loads((out / "controller.json").read_text())


@pytest.mark.parametrize("edit,field", [
    (lambda d: "{not json", "not a JSON file"),
    (lambda d: [1, 2], "controller: must be a JSON object"),
    (lambda d: {k: v for k, v in d.items() if k != "filter"}, "filter: missing"),
    (lambda d: {**d, "problem": "other"}, "problem: controller.json was made for another problem"),
    (lambda d: {**d, "structure": "nope"}, "structure: not a structure"),
    (lambda d: {**d, "params": {"m_F": 3.2}}, "params: structure 'ioac' takes"),
    (lambda d: {**d, "hold": "foh"}, "hold: must be one of"),
    (lambda d: {**d, "rate_hz": 100.0}, "rate_hz: must be 1/filter.sample_time_s"),
    (lambda d: {**d, "filter": {**d["filter"], "den": ["x"]}}, "filter.den: must be"),
])
def test_cli_simulate_bad_controller_json(controller_json, tmp_path, capsys, edit, field):
    d = edit(controller_json)
    path = tmp_path / "bad.json"
    path.write_text(d if isinstance(d, str) else json.dumps(d))
    capsys.readouterr()
    assert main(["simulate", PAPER, "--implementation", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert field in err and "\n" not in err and str(path) in err


def test_cli_simulate_implementation_matches_python(problem, tmp_path, capsys):
    r = implement(problem, "foac-0.4", {"m_F": 15.4, "b_F": 49.0}, method="oustaloup_refined", order=4)
    write_implementation(r, tmp_path)
    capsys.readouterr()
    assert main(["simulate", PAPER, "--implementation", str(tmp_path / "controller.json"), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    ref = simulate(problem, None, None, implementation=r).metrics
    for k, v in ref.items():
        assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert main(["simulate", PAPER, "--implementation", str(tmp_path / "controller.json"),
                 "--structure", "ioac"]) == 2
    assert "foac-0.4" in capsys.readouterr().err
    assert main(["simulate", PAPER]) == 2
    assert "--structure" in capsys.readouterr().err


@pytest.mark.parametrize("structure,params,method", [
    ("ioac", IOAC, "zoh"), ("ioac", IOAC, "euler"), ("msd", {"m_F": 3.2, "b_F": 90.0, "k_F": 50.0}, "zoh"),
    ("foac-0.7", FOAC07, "oustaloup_refined"), ("foac-0.7", FOAC07, "cfe_al_alaoui"),
    ("foac-0.7", FOAC07, "grunwald")])
def test_controller_json_read_back_is_the_same_filter(problem, structure, params, method):
    # through JSON text: the response (and the simulated v_ref) of the filter read back equals the original's,
    # also where a section holds a pure delay (zero-order-hold equivalent: b0 = 0)
    from robust_phri.applications.codegen import finite_json
    from robust_phri.methods.implementation.stored import controller_from_dict

    r = implement(problem, structure, params, method=method)
    c = controller_from_dict(json.loads(json.dumps(finite_json(r.to_dict()))), problem)
    assert (c.structure, c.params, c.hold, c.delay_samples) == (r.structure, r.params, r.hold, r.delay_samples)
    w = 2 * np.pi * np.geomspace(0.01, 0.49 / r.filter.sample_time, 50)
    np.testing.assert_allclose(c.filter.response(1j * w), r.filter.response(1j * w), rtol=1e-9)
    dt = 0.0004
    force = np.random.default_rng(3).normal(size=int(2.0 / dt))
    np.testing.assert_allclose(corner_response(problem, c, force, dt).v_ref,
                               corner_response(problem, r, force, dt).v_ref, rtol=1e-8, atol=1e-14)
